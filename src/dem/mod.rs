//! Discrete elements for disks (2D, per unit depth, SI units): the particle set, linear
//! spring–dashpot contacts with Coulomb friction against each other and the domain's walls,
//! a uniform-grid neighbour search, and velocity-Verlet integration with sub-stepping.
//!
//! Forces are per metre of depth [N/m], masses [kg/m], moments of inertia [kg·m²/m]. The
//! solver knows nothing of the fluid: hydrodynamic forces arrive as plain slices.

pub mod contact;
pub mod neighbors;
pub mod particles;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use thiserror::Error;

pub use contact::{ContactModel, WallSet, clipped_damping_ratio, restitution_damping_ratio};
pub use neighbors::CellList;
pub use particles::{Disk, ParticleId, ParticleSet};

use crate::math::Vec2;

/// Errors of the DEM solver.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum DemError {
    /// A particle's state became non-finite.
    #[error("particle {id} has a non-finite state at t = {time:.6e} s")]
    NonFinite {
        /// Particle id.
        id: u32,
        /// Simulated time [s].
        time: f64,
    },
    /// Two disks (or a disk and a wall) overlap by more than the admissible fraction of the
    /// smaller radius: the contact is too soft for the impact, or the time step too large.
    #[error(
        "overlap {overlap:.3e} m between particle {a} and {b} exceeds {limit:.0} % of the radius at t = {time:.6e} s; stiffen the contact or shorten the DEM step"
    )]
    OverlapTooDeep {
        /// First particle id.
        a: u32,
        /// Second particle id, or the wall's name.
        b: String,
        /// Overlap [m].
        overlap: f64,
        /// Limit [% of radius].
        limit: f64,
        /// Simulated time [s].
        time: f64,
    },
}

/// Settings of the DEM solver.
#[derive(Clone, Debug, PartialEq)]
pub struct DemParams {
    /// Contact law.
    pub contact: ContactModel,
    /// Gravity [m/s²] (default (0, −9.81)).
    pub gravity: Vec2,
    /// Global damping coefficient α [1/s]: a force `−α m v` and a torque `−α I ω` (the seed
    /// paper's `m a = −c v + …`; default 0).
    pub global_damping: f64,
    /// Walls of the box.
    pub walls: WallSet,
    /// Periodic lengths along x and y [m], where the domain is periodic.
    pub periodic: [Option<f64>; 2],
    /// Largest overlap accepted, as a fraction of the smaller radius (default 0.1).
    pub max_overlap_fraction: f64,
    /// Density of the surrounding fluid [kg/m³]: gravity acts on `(ρ_s − ρ_f) π r²` (the
    /// buoyancy that a fluid without a hydrostatic gradient does not supply; default 0).
    pub fluid_density: f64,
}

/// The DEM solver: the particles, their contact histories, and scratch for the neighbour
/// search.
#[derive(Clone, Debug)]
pub struct DemSolver {
    params: DemParams,
    particles: ParticleSet,
    /// Tangential spring elongation per contact, keyed `(i, j)` with `i < j`, or `(i, WALL + k)`.
    history: BTreeMap<(u32, u32), f64>,
    grid: CellList,
    time: f64,
    forces_ready: bool,
    /// Scratch: velocities at the start of the current sub-step.
    start_velocity: Vec<Vec2>,
    /// Deepest overlap seen so far, as a fraction of the smaller radius.
    deepest_overlap: f64,
}

/// Key offset for wall contacts in the history map.
const WALL: u32 = u32::MAX - 8;

impl DemSolver {
    /// A solver over `particles`.
    pub fn new(params: DemParams, particles: ParticleSet) -> Self {
        let cell = 2.0 * particles.max_radius().max(f64::MIN_POSITIVE);
        DemSolver {
            grid: CellList::new(cell),
            params,
            particles,
            history: BTreeMap::new(),
            time: 0.0,
            forces_ready: false,
            start_velocity: Vec::new(),
            deepest_overlap: 0.0,
        }
    }

    /// The particles.
    pub fn particles(&self) -> &ParticleSet {
        &self.particles
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Deepest contact overlap seen since the start, as a fraction of the smaller radius of
    /// the pair (a run fails beyond [`DemParams::max_overlap_fraction`]).
    pub fn deepest_overlap(&self) -> f64 {
        self.deepest_overlap
    }

    /// The settings.
    pub fn params(&self) -> &DemParams {
        &self.params
    }

    /// The shortest disk–disk contact duration [s] (a wall contact lasts √2 times longer):
    /// the duration of the never-attractive contact, [`ContactModel::duration`].
    pub fn contact_time(&self) -> f64 {
        let p = &self.particles;
        let mut m_min = f64::INFINITY;
        for i in 0..p.len() {
            if !p.is_fixed(i) {
                m_min = m_min.min(p.mass(i));
            }
        }
        if !m_min.is_finite() {
            return f64::INFINITY;
        }
        // The lightest pair of equal masses has m* = m/2; a wall contact has m* = m.
        let m_star = 0.5 * m_min;
        self.params.contact.duration(m_star)
    }

    /// Sub-steps per contact that the automatic rule aims at (50: the restitution is then
    /// realised within 2 %, see [`DemSolver::substep`]).
    pub const STEPS_PER_CONTACT: f64 = 50.0;

    /// DEM sub-steps needed so that each contact spans at least `per_contact` steps of a
    /// fluid step `dt` [s].
    pub fn substeps_for(&self, dt: f64, per_contact: f64) -> u32 {
        let tc = self.contact_time();
        if !tc.is_finite() {
            return 1;
        }
        ((dt * per_contact / tc).ceil() as u32).max(1)
    }

    /// Advances by `dt` [s] in `n` velocity-Verlet sub-steps with the hydrodynamic force and
    /// torque per particle held fixed (N/m, N·m/m).
    pub fn advance(
        &mut self,
        dt: f64,
        n: u32,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
    ) -> Result<(), DemError> {
        let h = dt / n.max(1) as f64;
        for _ in 0..n.max(1) {
            self.substep(h, hydro_force, hydro_torque)?;
        }
        Ok(())
    }

    /// One velocity-Verlet step of `h` [s]: half kick, drift, forces, half kick. The contact
    /// dashpots see the velocity extrapolated to the end of the step, `2 v_{n+½} − v_n`, which
    /// removes most of the O(h) lag of a half-step velocity: with 50 steps per contact the
    /// realised restitution is within 0.2 %, 1.3 % and 0.8 % of e = 0.9, 0.5, 0.1 (2.3 % low at
    /// e = 0.1 without it); with 20 steps, 0.5 %, 2.5 % and 6.6 %.
    pub fn substep(
        &mut self,
        h: f64,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
    ) -> Result<(), DemError> {
        if !self.forces_ready {
            self.compute_forces(0.0)?;
            self.forces_ready = true;
        }
        self.start_velocity.clone_from(&self.particles.velocity);
        self.kick(0.5 * h, hydro_force, hydro_torque);
        self.particles.drift(h, self.params.periodic);
        self.compute_forces(h)?;
        self.kick(0.5 * h, hydro_force, hydro_torque);
        self.time += h;
        for i in 0..self.particles.len() {
            if !self.particles.is_finite(i) {
                return Err(DemError::NonFinite { id: self.particles.id(i).0, time: self.time });
            }
        }
        Ok(())
    }

    fn kick(&mut self, h: f64, hydro_force: &[Vec2], hydro_torque: &[f64]) {
        for i in 0..self.particles.len() {
            if self.particles.fixed[i] {
                continue;
            }
            let (fl, tl) = load(&self.params, &self.particles, i);
            let p = &mut self.particles;
            let f = fl + hydro_force.get(i).copied().unwrap_or(Vec2::ZERO);
            let t = tl + hydro_torque.get(i).copied().unwrap_or(0.0);
            p.velocity[i] = p.velocity[i] + f.scale(h / p.mass(i));
            p.omega[i] += h * t / p.inertia(i);
        }
    }

    /// The force [N/m] and torque [N·m/m] on particle `i` besides the fluid's, as they stand:
    /// contacts, buoyant weight and global damping (zero for fixed particles). A coupling that
    /// predicts the particle's velocity within a fluid step reads it.
    pub fn load(&self, i: usize) -> (Vec2, f64) {
        if self.particles.fixed[i] {
            return (Vec2::ZERO, 0.0);
        }
        load(&self.params, &self.particles, i)
    }

    /// Contact forces and torques for the current positions, in a fixed pair order; the
    /// tangential springs stretch by `v_t h`.
    fn compute_forces(&mut self, h: f64) -> Result<(), DemError> {
        let n_p = self.particles.len();
        let extrapolate = self.start_velocity.len() == n_p && h > 0.0;
        let vel: Vec<Vec2> = (0..n_p)
            .map(|i| {
                let v = self.particles.velocity[i];
                if extrapolate { v.scale(2.0) - self.start_velocity[i] } else { v }
            })
            .collect();
        let p = &mut self.particles;
        for i in 0..p.len() {
            p.contact_force[i] = Vec2::ZERO;
            p.contact_torque[i] = 0.0;
        }
        let pairs = self.grid.pairs(&p.position, &p.radius, self.params.periodic);
        let model = &self.params.contact;
        let limit = self.params.max_overlap_fraction;
        let mut seen = BTreeMap::new();
        let mut deepest = self.deepest_overlap;
        for (i, j) in pairs {
            if p.fixed[i] && p.fixed[j] {
                continue;
            }
            let key = (p.id(i).0.min(p.id(j).0), p.id(i).0.max(p.id(j).0));
            let d = neighbors::separation(p.position[i], p.position[j], self.params.periodic);
            let dist = d.norm();
            let overlap = p.radius[i] + p.radius[j] - dist;
            if overlap <= 0.0 {
                continue;
            }
            let rmin = p.radius[i].min(p.radius[j]);
            deepest = deepest.max(overlap / rmin);
            if overlap > limit * rmin || dist == 0.0 {
                return Err(DemError::OverlapTooDeep {
                    a: p.id(i).0,
                    b: p.id(j).0.to_string(),
                    overlap,
                    limit: 100.0 * limit,
                    time: self.time + h,
                });
            }
            let n = d.scale(1.0 / dist);
            let m_star = contact::effective_mass(p.mass_or_inf(i), p.mass_or_inf(j));
            // The contact point sits mid-overlap: lever arms r − δ/2 add up to the distance,
            // so contact torques conserve angular momentum exactly.
            let (li, lj) = (p.radius[i] - 0.5 * overlap, p.radius[j] - 0.5 * overlap);
            // Relative velocity of the contact point (j relative to i).
            let t = Vec2::new(-n.y, n.x);
            // The normal dashpot sees the end-of-step velocity; the tangential spring stretches
            // with the half-step velocity the positions moved with.
            let vn = (vel[j] - vel[i]).dot(n);
            let vt = (p.velocity[j] - p.velocity[i]).dot(t) - (p.omega[i] * li + p.omega[j] * lj);
            let xi = self.history.get(&key).copied().unwrap_or(0.0);
            let (fn_mag, ft, xi_new) = model.force(overlap, vn, vt, xi, m_star, h);
            seen.insert(key, xi_new);
            let f = n.scale(-fn_mag) + t.scale(ft); // force on i
            p.contact_force[i] = p.contact_force[i] + f;
            p.contact_force[j] = p.contact_force[j] - f;
            p.contact_torque[i] += li * ft;
            p.contact_torque[j] += lj * ft;
        }
        // Walls.
        for i in 0..p.len() {
            if p.fixed[i] {
                continue;
            }
            for (k, (normal, overlap)) in self.params.walls.overlaps(p.position[i], p.radius[i]) {
                deepest = deepest.max(overlap / p.radius[i]);
                if overlap > limit * p.radius[i] {
                    return Err(DemError::OverlapTooDeep {
                        a: p.id(i).0,
                        b: format!("wall {}", WallSet::name(k)),
                        overlap,
                        limit: 100.0 * limit,
                        time: self.time + h,
                    });
                }
                // The wall is a resting body of infinite mass on the far side: the contact
                // normal from the disk to the wall is `n = −normal`, tangent `t = (−n_y, n_x)`.
                let n = Vec2::new(-normal.x, -normal.y);
                let t = Vec2::new(-n.y, n.x);
                let lever = p.radius[i] - 0.5 * overlap;
                let vn = -vel[i].dot(n);
                let vt = -p.velocity[i].dot(t) - p.omega[i] * lever;
                let key = (p.id(i).0, WALL + k as u32);
                let xi = self.history.get(&key).copied().unwrap_or(0.0);
                let (fn_mag, ft, xi_new) = model.force(overlap, vn, vt, xi, p.mass(i), h);
                seen.insert(key, xi_new);
                p.contact_force[i] = p.contact_force[i] + n.scale(-fn_mag) + t.scale(ft);
                p.contact_torque[i] += lever * ft;
            }
        }
        self.history = seen;
        self.deepest_overlap = deepest;
        Ok(())
    }
}

/// Contact force, buoyant weight `g (m − ρ_f π r²)` and damping `−α m v` on particle `i`, and
/// the contact and damping torque.
fn load(params: &DemParams, p: &ParticleSet, i: usize) -> (Vec2, f64) {
    let m = p.mass(i);
    let alpha = params.global_damping;
    let buoyant = m - params.fluid_density * std::f64::consts::PI * p.radius[i] * p.radius[i];
    let f = p.contact_force[i] + params.gravity.scale(buoyant) - p.velocity[i].scale(alpha * m);
    let t = p.contact_torque[i] - alpha * p.inertia(i) * p.omega[i];
    (f, t)
}
