//! [`ParticleSet`]: the one type that owns the disks' state, as a structure of arrays.

use crate::math::Vec2;

/// Stable identifier of a particle (its index at creation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ParticleId(pub u32);

/// A disk as given by a scenario (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disk {
    /// Radius [m].
    pub radius: f64,
    /// Density [kg/m³].
    pub density: f64,
    /// Centre [m].
    pub position: Vec2,
    /// Velocity [m/s] (default 0).
    pub velocity: Vec2,
    /// Angle [rad] (default 0).
    pub angle: f64,
    /// Angular velocity [rad/s], counter-clockwise (default 0).
    pub omega: f64,
    /// Held in place (never moves; default false).
    pub fixed: bool,
}

/// The disks, one array per quantity (per unit depth: mass in kg/m, forces in N/m).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleSet {
    pub(crate) id: Vec<ParticleId>,
    pub(crate) radius: Vec<f64>,
    pub(crate) density: Vec<f64>,
    pub(crate) position: Vec<Vec2>,
    pub(crate) velocity: Vec<Vec2>,
    pub(crate) angle: Vec<f64>,
    pub(crate) omega: Vec<f64>,
    pub(crate) fixed: Vec<bool>,
    pub(crate) contact_force: Vec<Vec2>,
    pub(crate) contact_torque: Vec<f64>,
}

impl ParticleSet {
    /// Adds a disk and returns its id.
    pub fn push(&mut self, d: Disk) -> ParticleId {
        let id = ParticleId(self.id.len() as u32);
        self.id.push(id);
        self.radius.push(d.radius);
        self.density.push(d.density);
        self.position.push(d.position);
        self.velocity.push(if d.fixed { Vec2::ZERO } else { d.velocity });
        self.angle.push(d.angle);
        self.omega.push(if d.fixed { 0.0 } else { d.omega });
        self.fixed.push(d.fixed);
        self.contact_force.push(Vec2::ZERO);
        self.contact_torque.push(0.0);
        id
    }

    /// Number of disks.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// `true` when there are none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Id of the disk at index `i`.
    pub fn id(&self, i: usize) -> ParticleId {
        self.id[i]
    }

    /// Radius [m].
    pub fn radius(&self, i: usize) -> f64 {
        self.radius[i]
    }

    /// Centre [m].
    pub fn position(&self, i: usize) -> Vec2 {
        self.position[i]
    }

    /// Velocity [m/s].
    pub fn velocity(&self, i: usize) -> Vec2 {
        self.velocity[i]
    }

    /// Angle [rad].
    pub fn angle(&self, i: usize) -> f64 {
        self.angle[i]
    }

    /// Angular velocity [rad/s].
    pub fn omega(&self, i: usize) -> f64 {
        self.omega[i]
    }

    /// Held in place.
    pub fn is_fixed(&self, i: usize) -> bool {
        self.fixed[i]
    }

    /// Contact force on the disk [N/m].
    pub fn contact_force(&self, i: usize) -> Vec2 {
        self.contact_force[i]
    }

    /// Contact torque on the disk [N·m/m].
    pub fn contact_torque(&self, i: usize) -> f64 {
        self.contact_torque[i]
    }

    /// Mass per unit depth `ρ π r²` [kg/m].
    pub fn mass(&self, i: usize) -> f64 {
        self.density[i] * std::f64::consts::PI * self.radius[i] * self.radius[i]
    }

    /// Mass, or infinity for a fixed disk (for effective masses).
    pub fn mass_or_inf(&self, i: usize) -> f64 {
        if self.fixed[i] { f64::INFINITY } else { self.mass(i) }
    }

    /// Moment of inertia per unit depth `m r²/2` [kg·m²/m].
    pub fn inertia(&self, i: usize) -> f64 {
        0.5 * self.mass(i) * self.radius[i] * self.radius[i]
    }

    /// Largest radius [m] (0 when empty).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Total linear momentum of the moving disks [kg·m/s per m].
    pub fn momentum(&self) -> Vec2 {
        (0..self.len())
            .filter(|&i| !self.fixed[i])
            .fold(Vec2::ZERO, |acc, i| acc + self.velocity[i].scale(self.mass(i)))
    }

    /// `true` when every state variable of disk `i` is finite.
    pub fn is_finite(&self, i: usize) -> bool {
        let p = self.position[i];
        let v = self.velocity[i];
        p.x.is_finite()
            && p.y.is_finite()
            && v.x.is_finite()
            && v.y.is_finite()
            && self.angle[i].is_finite()
            && self.omega[i].is_finite()
    }

    /// Makes `self` a copy of `other`, reusing its arrays.
    pub(crate) fn copy_from(&mut self, other: &ParticleSet) {
        self.id.clone_from(&other.id);
        self.radius.clone_from(&other.radius);
        self.density.clone_from(&other.density);
        self.position.clone_from(&other.position);
        self.velocity.clone_from(&other.velocity);
        self.angle.clone_from(&other.angle);
        self.omega.clone_from(&other.omega);
        self.fixed.clone_from(&other.fixed);
        self.contact_force.clone_from(&other.contact_force);
        self.contact_torque.clone_from(&other.contact_torque);
    }

    /// Moves disk `i`, unless fixed, by `v h` and turns it by `ω h`, wrapping periodic axes.
    pub(crate) fn drift_one(&mut self, i: usize, h: f64, periodic: [Option<f64>; 2]) {
        if self.fixed[i] {
            return;
        }
        self.position[i] = drifted(self.position[i], self.velocity[i], h, periodic);
        self.angle[i] += self.omega[i] * h;
    }
}

/// `p + v h`, wrapped onto periodic axes.
pub(crate) fn drifted(p: Vec2, v: Vec2, h: f64, periodic: [Option<f64>; 2]) -> Vec2 {
    let mut p = p + v.scale(h);
    if let Some(l) = periodic[0] {
        p.x = p.x.rem_euclid(l);
    }
    if let Some(l) = periodic[1] {
        p.y = p.y.rem_euclid(l);
    }
    p
}
