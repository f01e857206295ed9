//! Discrete elements for disks (2D, per unit depth, SI units): the particle set, linear
//! spring–dashpot contacts with Coulomb friction against each other and the domain's walls,
//! a uniform-grid neighbour search, and velocity-Verlet integration with sub-stepping.
//!
//! Forces are per metre of depth [N/m], masses [kg/m], moments of inertia [kg·m²/m]. The
//! solver knows nothing of the fluid: hydrodynamic forces arrive as plain slices.

pub mod contact;
pub mod fill;
pub mod neighbors;
pub mod particles;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use thiserror::Error;

pub use contact::{ContactModel, WallSet, clipped_damping_ratio, restitution_damping_ratio};
pub use neighbors::CellList;
pub use particles::{Disk, ParticleId, ParticleSet};

use crate::math::{Vec2, visit_vec2s};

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
    /// Scratch: velocities extrapolated to the end of the sub-step.
    end_velocity: Vec<Vec2>,
    /// Scratch: positions at the start of the fluid step.
    step_start: Vec<Vec2>,
    /// The particles at the start of the fluid step, to go back to.
    saved: ParticleSet,
    /// Deepest overlap seen so far, as a fraction of the smaller radius.
    deepest_overlap: f64,
    /// Fluid steps redone with a search every sub-step.
    full_search_steps: u64,
    /// Scale of the contact skin (1; the tests shrink it to exercise the redone steps).
    skin_scale: f64,
    /// Whether disks in free flight take the `n` sub-steps of the step one by one (false: one
    /// step of the whole `dt`; the tests' reference for it).
    substep_free: bool,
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
            end_velocity: Vec::new(),
            step_start: Vec::new(),
            saved: ParticleSet::default(),
            deepest_overlap: 0.0,
            full_search_steps: 0,
            skin_scale: 1.0,
            substep_free: false,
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
    ///
    /// The contact candidates are found once for the whole step: every pair (and wall) closer
    /// than a skin `s` at its start, `s` four times the farthest any disk would travel in `dt`
    /// under its present velocity and load (Verlet lists; Allen & Tildesley 1987, §5.3.1).
    /// While no disk has moved more than `s/2` from where the step began, no other pair can
    /// touch. The disks of no candidate pair or wall fly free: each takes one velocity-Verlet
    /// step of the whole `dt` on its own, in parallel, with no contact search (the `n`
    /// sub-steps' motion to rounding: its load does not change within the step, see
    /// `free_flight`); the others sub-step together over the candidates, through the same
    /// arithmetic as with a search every sub-step, bit for bit. A disk that outruns the bound (a
    /// collision that speeds it up more than the estimate allows) sends the step back to its
    /// start, to be redone with a search every sub-step ([`DemSolver::full_search_steps`]
    /// counts those).
    pub fn advance(
        &mut self,
        dt: f64,
        n: u32,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
    ) -> Result<(), DemError> {
        let n = n.max(1);
        let h = dt / n as f64;
        self.prepare()?;
        let skin = self.skin(dt, hydro_force);
        let mut contacts = self.candidates(skin);
        self.saved.copy_from(&self.particles);
        let (time, deepest) = (self.time, self.deepest_overlap);
        self.step_start.clone_from(&self.particles.position);
        let bound = 0.5 * skin;
        let mut ok = self.free_flight(&contacts.active, n, h, hydro_force, hydro_torque, bound)?;
        for _ in 0..n {
            if !ok {
                break;
            }
            ok = self.substep_with(h, hydro_force, hydro_torque, &mut contacts, Some(bound))?;
        }
        if !ok {
            // Back to the step's start, and every sub-step searched.
            self.particles.copy_from(&self.saved);
            (self.time, self.deepest_overlap) = (time, deepest);
            self.full_search_steps += 1;
            for _ in 0..n {
                self.substep(h, hydro_force, hydro_torque)?;
            }
            return Ok(());
        }
        self.history = contacts.into_history(&self.particles);
        Ok(())
    }

    /// Saves or restores what the disks carry between fluid steps ([`crate::state`]): their
    /// positions, velocities, angles, spins and last contact loads, the tangential springs of
    /// the open contacts (a key `i·2³² + j` and an elongation each), the simulated time, and
    /// the counters the summary reports. The radii, densities and fixed flags come from the
    /// scenario; the neighbour grid is rebuilt.
    pub fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        let p = &mut self.particles;
        visit_vec2s(v, "dem.position", &mut p.position);
        visit_vec2s(v, "dem.velocity", &mut p.velocity);
        v.f64s("dem.angle", &mut p.angle);
        v.f64s("dem.omega", &mut p.omega);
        visit_vec2s(v, "dem.contact_force", &mut p.contact_force);
        v.f64s("dem.contact_torque", &mut p.contact_torque);
        let mut keys: Vec<u64> =
            self.history.keys().map(|&(a, b)| (u64::from(a) << 32) | u64::from(b)).collect();
        let mut values: Vec<f64> = self.history.values().copied().collect();
        v.u64_vec("dem.history_key", &mut keys);
        v.f64_vec("dem.history_xi", &mut values);
        if v.restoring() {
            if keys.len() == values.len() {
                self.history = keys
                    .iter()
                    .zip(&values)
                    .map(|(&k, &x)| (((k >> 32) as u32, k as u32), x))
                    .collect();
            } else {
                let reason = format!("{} keys for {} springs", keys.len(), values.len());
                v.invalid("dem.history_key", reason);
            }
        }
        v.f64("dem.time", &mut self.time);
        v.flag("dem.forces_ready", &mut self.forces_ready);
        v.f64("dem.deepest_overlap", &mut self.deepest_overlap);
        v.u64("dem.full_search_steps", &mut self.full_search_steps);
    }

    /// Fluid steps whose DEM sub-steps had to search for contacts every sub-step, because a
    /// disk moved farther than the step's contact skin allowed (see [`DemSolver::advance`]).
    pub fn full_search_steps(&self) -> u64 {
        self.full_search_steps
    }

    /// One velocity-Verlet step of `h` [s]: half kick, drift, forces, half kick. The contact
    /// dashpots see the velocity extrapolated to the end of the step, `2 v_{n+½} − v_n`, which
    /// removes most of the O(h) lag of a half-step velocity: with 50 steps per contact the
    /// realised restitution is within 0.2 %, 1.3 % and 0.8 % of e = 0.9, 0.5, 0.1 (2.3 % low at
    /// e = 0.1 without it); with 20 steps, 0.5 %, 2.5 % and 6.6 %. Contacts are searched
    /// among all disks.
    pub fn substep(
        &mut self,
        h: f64,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
    ) -> Result<(), DemError> {
        self.prepare()?;
        // The search happens after the drift, on the positions the forces are computed at.
        let mut contacts =
            Contacts { active: (0..self.particles.len()).collect(), ..Contacts::default() };
        let stepped = self.substep_with(h, hydro_force, hydro_torque, &mut contacts, None)?;
        debug_assert!(stepped);
        Ok(())
    }

    /// The initial contact forces, once.
    fn prepare(&mut self) -> Result<(), DemError> {
        if !self.forces_ready {
            let mut contacts = self.candidates(0.0);
            self.compute_forces(0.0, &mut contacts)?;
            self.history = contacts.into_history(&self.particles);
            self.forces_ready = true;
        }
        let n = self.particles.len();
        if self.start_velocity.len() != n {
            self.start_velocity = vec![Vec2::ZERO; n];
            self.end_velocity = vec![Vec2::ZERO; n];
        }
        Ok(())
    }

    /// The contact skin of a step `dt` [s]: four times the largest `|v| dt + ½ |a| dt²` of the
    /// moving disks (their acceleration under their present load and `hydro_force`), and at
    /// least 1 % of the smallest radius.
    fn skin(&self, dt: f64, hydro_force: &[Vec2]) -> f64 {
        let p = &self.particles;
        let mut reach = 0.0f64;
        let mut r_min = f64::INFINITY;
        for i in 0..p.len() {
            r_min = r_min.min(p.radius[i]);
            if p.fixed[i] {
                continue;
            }
            let (fl, _) = load(&self.params, p, i);
            let f = fl + hydro_force.get(i).copied().unwrap_or(Vec2::ZERO);
            let a = f.norm() / p.mass(i);
            reach = reach.max(p.velocity[i].norm() * dt + 0.5 * a * dt * dt);
        }
        let s = (4.0 * reach).max(0.01 * r_min) * self.skin_scale;
        if s.is_finite() { s } else { f64::INFINITY }
    }

    /// The pairs closer than `skin` [m] (touching or overlapping for 0), with their tangential
    /// springs from the history, and the disks that take part in them or come within `skin` of
    /// a wall (every disk for 0).
    fn candidates(&self, skin: f64) -> Contacts {
        let p = &self.particles;
        let n = p.len();
        let pairs = if skin == 0.0 {
            self.grid.pairs(&p.position, &p.radius, self.params.periodic)
        } else {
            let grown: Vec<f64> = p.radius.iter().map(|r| r + 0.5 * skin).collect();
            let cell = 2.0 * p.max_radius() + skin;
            CellList::new(cell).pairs(&p.position, &grown, self.params.periodic)
        };
        let xi = pairs
            .iter()
            .map(|&(i, j)| self.history.get(&pair_key(p, i, j)).copied().unwrap_or(0.0))
            .collect();
        let mut wall_xi = vec![[0.0; 4]; n];
        for (&(a, b), &x) in self.history.range((0, WALL)..) {
            // Wall keys are (id, WALL + k); ids are indices at creation.
            if b >= WALL && (a as usize) < n {
                wall_xi[a as usize][(b - WALL) as usize] = x;
            }
        }
        let active = if skin == 0.0 {
            (0..n).collect()
        } else {
            let mut near = vec![false; n];
            for &(i, j) in &pairs {
                near[i] = true;
                near[j] = true;
            }
            for (i, flag) in near.iter_mut().enumerate() {
                if !*flag && !p.fixed[i] {
                    *flag =
                        !self.params.walls.overlaps(p.position[i], p.radius[i] + skin).is_empty();
                }
            }
            (0..n).filter(|&i| near[i]).collect()
        };
        Contacts {
            touching: vec![false; pairs.len()],
            pairs,
            xi,
            wall_xi,
            wall_touching: vec![0; n],
            active,
        }
    }

    /// The step `n h` [s] of every moving disk not in `active` (sorted), each on its own and in
    /// parallel: no contact can reach it while it stays within `bound` [m] of the step's
    /// start, which it returns `false` for leaving (the state then half stepped).
    fn free_flight(
        &mut self,
        active: &[usize],
        n: u32,
        h: f64,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
        bound: f64,
    ) -> Result<bool, DemError> {
        use rayon::prelude::*;
        let p = &self.particles;
        let mut free: Vec<usize> = Vec::with_capacity(p.len() - active.len().min(p.len()));
        let mut a = active.iter().peekable();
        for i in 0..p.len() {
            if a.peek() == Some(&&i) {
                a.next();
            } else if !p.fixed[i] {
                free.push(i);
            }
        }
        if free.is_empty() {
            return Ok(true);
        }
        let (params, periodic) = (&self.params, self.params.periodic);
        let substep_free = self.substep_free;
        let start = &self.step_start;
        // Each disk's state through its step (or, for the tests, its sub-steps): the kick, drift,
        // kick of `substep`.
        let flown: Vec<(Vec2, Vec2, f64, f64, bool)> = free
            .par_iter()
            .with_min_len(64)
            .map(|&i| {
                let mut one = Flight {
                    p,
                    params,
                    i,
                    pos: p.position[i],
                    vel: p.velocity[i],
                    angle: p.angle[i],
                    omega: p.omega[i],
                };
                let (f_h, t_h) = (
                    hydro_force.get(i).copied().unwrap_or(Vec2::ZERO),
                    hydro_torque.get(i).copied().unwrap_or(0.0),
                );
                // One kick, drift, kick over the whole step: under a load that does not change
                // within it (no contact; gravity and the hydrodynamic force held), the `n`
                // sub-steps give the same motion to rounding (velocity Verlet is exact for a
                // constant acceleration); with global damping the load follows the velocity,
                // and the one step differs from them by O((α dt)²) of the damping's change.
                let (steps, h) = if substep_free { (n, h) } else { (1, n as f64 * h) };
                let mut within = true;
                for _ in 0..steps {
                    one.kick(0.5 * h, f_h, t_h);
                    one.drift(h, periodic);
                    // A constant acceleration's path stays within its end's `|v| h + ½ |a| h²`.
                    if neighbors::separation(start[i], one.pos, periodic).norm() > bound {
                        within = false;
                        break;
                    }
                    one.kick(0.5 * h, f_h, t_h);
                }
                (one.pos, one.vel, one.angle, one.omega, within)
            })
            .collect();
        let p = &mut self.particles;
        let mut within = true;
        for (&i, &(pos, vel, angle, omega, ok)) in free.iter().zip(&flown) {
            (p.position[i], p.velocity[i], p.angle[i], p.omega[i]) = (pos, vel, angle, omega);
            within &= ok;
        }
        if !within {
            return Ok(false);
        }
        for &i in &free {
            if !p.is_finite(i) {
                return Err(DemError::NonFinite { id: p.id(i).0, time: self.time + n as f64 * h });
            }
        }
        Ok(true)
    }

    /// One sub-step of the disks `contacts.active` over the candidate `contacts`. With
    /// `bound`, it first checks that none of them has moved more than `bound` [m] from the
    /// step's start and returns `false`, with the state half stepped, when one has; without,
    /// every disk takes part and the contacts are searched after the drift.
    fn substep_with(
        &mut self,
        h: f64,
        hydro_force: &[Vec2],
        hydro_torque: &[f64],
        contacts: &mut Contacts,
        bound: Option<f64>,
    ) -> Result<bool, DemError> {
        let active = std::mem::take(&mut contacts.active);
        for &i in &active {
            self.start_velocity[i] = self.particles.velocity[i];
        }
        self.kick(&active, 0.5 * h, hydro_force, hydro_torque);
        let periodic = self.params.periodic;
        for &i in &active {
            self.particles.drift_one(i, h, periodic);
        }
        match bound {
            Some(b) => {
                let p = &self.particles;
                let outran = active.iter().any(|&i| {
                    !p.fixed[i]
                        && neighbors::separation(self.step_start[i], p.position[i], periodic).norm()
                            > b
                });
                if outran {
                    return Ok(false);
                }
                contacts.active = active;
            }
            None => *contacts = self.candidates(0.0),
        }
        self.compute_forces(h, contacts)?;
        if bound.is_none() {
            self.history = std::mem::take(contacts).into_history(&self.particles);
        }
        let active =
            if bound.is_some() { &contacts.active } else { &(0..self.particles.len()).collect() };
        self.kick(active, 0.5 * h, hydro_force, hydro_torque);
        self.time += h;
        for &i in active {
            if !self.particles.is_finite(i) {
                return Err(DemError::NonFinite { id: self.particles.id(i).0, time: self.time });
            }
        }
        Ok(true)
    }

    fn kick(&mut self, set: &[usize], h: f64, hydro_force: &[Vec2], hydro_torque: &[f64]) {
        for &i in set {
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

    /// Contact forces and torques for the current positions over the candidate `contacts`, in
    /// their pair order; the tangential springs stretch by `v_t h`.
    fn compute_forces(&mut self, h: f64, contacts: &mut Contacts) -> Result<(), DemError> {
        let n_p = self.particles.len();
        let extrapolate = self.start_velocity.len() == n_p && h > 0.0;
        let p = &mut self.particles;
        if self.end_velocity.len() != n_p {
            self.end_velocity = vec![Vec2::ZERO; n_p];
        }
        for &i in &contacts.active {
            let v = p.velocity[i];
            self.end_velocity[i] =
                if extrapolate { v.scale(2.0) - self.start_velocity[i] } else { v };
            p.contact_force[i] = Vec2::ZERO;
            p.contact_torque[i] = 0.0;
        }
        let vel = &self.end_velocity;
        let model = &self.params.contact;
        let limit = self.params.max_overlap_fraction;
        let mut deepest = self.deepest_overlap;
        for (c, &(i, j)) in contacts.pairs.iter().enumerate() {
            contacts.touching[c] = false;
            if p.fixed[i] && p.fixed[j] {
                continue;
            }
            let d = neighbors::separation(p.position[i], p.position[j], self.params.periodic);
            let dist = d.norm();
            let overlap = p.radius[i] + p.radius[j] - dist;
            if overlap <= 0.0 {
                contacts.xi[c] = 0.0;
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
            let (fn_mag, ft, xi_new) = model.force(overlap, vn, vt, contacts.xi[c], m_star, h);
            contacts.xi[c] = xi_new;
            contacts.touching[c] = true;
            let f = n.scale(-fn_mag) + t.scale(ft); // force on i
            p.contact_force[i] = p.contact_force[i] + f;
            p.contact_force[j] = p.contact_force[j] - f;
            p.contact_torque[i] += li * ft;
            p.contact_torque[j] += lj * ft;
        }
        // Walls.
        for &i in &contacts.active {
            let old = contacts.wall_xi[i];
            contacts.wall_xi[i] = [0.0; 4];
            contacts.wall_touching[i] = 0;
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
                let (fn_mag, ft, xi_new) = model.force(overlap, vn, vt, old[k], p.mass(i), h);
                contacts.wall_xi[i][k] = xi_new;
                contacts.wall_touching[i] |= 1 << k;
                p.contact_force[i] = p.contact_force[i] + n.scale(-fn_mag) + t.scale(ft);
                p.contact_torque[i] += lever * ft;
            }
        }
        self.deepest_overlap = deepest;
        Ok(())
    }
}

/// History key of the pair `(i, j)`: the smaller id first.
fn pair_key(p: &ParticleSet, i: usize, j: usize) -> (u32, u32) {
    let (a, b) = (p.id(i).0, p.id(j).0);
    (a.min(b), a.max(b))
}

/// The contact candidates of a step and their tangential springs: pairs in sorted order
/// (the order contact forces are summed in, whatever the search found), and four walls a disk.
#[derive(Clone, Debug, Default)]
struct Contacts {
    pairs: Vec<(usize, usize)>,
    /// Tangential spring elongation [m] per pair (0 when apart).
    xi: Vec<f64>,
    /// Whether the pair touched at the last force evaluation.
    touching: Vec<bool>,
    /// Spring elongation per disk and wall (left, right, bottom, top).
    wall_xi: Vec<[f64; 4]>,
    /// Walls touched at the last evaluation, one bit each.
    wall_touching: Vec<u8>,
    /// The disks the candidates involve, in increasing order (every disk when searched each
    /// sub-step).
    active: Vec<usize>,
}

/// One disk on its own through a step's sub-steps, with no contact: the arithmetic of
/// [`DemSolver::substep`]'s kicks and drift, term for term.
struct Flight<'a> {
    p: &'a ParticleSet,
    params: &'a DemParams,
    i: usize,
    pos: Vec2,
    vel: Vec2,
    angle: f64,
    omega: f64,
}

impl Flight<'_> {
    fn kick(&mut self, h: f64, hydro_force: Vec2, hydro_torque: f64) {
        let (p, i) = (self.p, self.i);
        let (fl, tl) = load_at(self.params, p, i, self.vel, self.omega);
        let f = fl + hydro_force;
        let t = tl + hydro_torque;
        self.vel = self.vel + f.scale(h / p.mass(i));
        self.omega += h * t / p.inertia(i);
    }

    fn drift(&mut self, h: f64, periodic: [Option<f64>; 2]) {
        self.pos = particles::drifted(self.pos, self.vel, h, periodic);
        self.angle += self.omega * h;
    }
}

impl Contacts {
    /// The springs of the contacts that touch, keyed for the next search.
    fn into_history(self, p: &ParticleSet) -> BTreeMap<(u32, u32), f64> {
        let mut out = BTreeMap::new();
        for (c, &(i, j)) in self.pairs.iter().enumerate() {
            if self.touching[c] {
                out.insert(pair_key(p, i, j), self.xi[c]);
            }
        }
        for (i, (&bits, xi)) in self.wall_touching.iter().zip(&self.wall_xi).enumerate() {
            for (k, &x) in xi.iter().enumerate() {
                if bits & (1 << k) != 0 {
                    out.insert((p.id(i).0, WALL + k as u32), x);
                }
            }
        }
        out
    }
}

/// Contact force, buoyant weight `g (m − ρ_f π r²)` and damping `−α m v` on particle `i`, and
/// the contact and damping torque.
fn load(params: &DemParams, p: &ParticleSet, i: usize) -> (Vec2, f64) {
    load_at(params, p, i, p.velocity[i], p.omega[i])
}

/// [`load`] with the disk moving at `velocity` and `omega` instead of its stored ones.
fn load_at(
    params: &DemParams,
    p: &ParticleSet,
    i: usize,
    velocity: Vec2,
    omega: f64,
) -> (Vec2, f64) {
    let m = p.mass(i);
    let alpha = params.global_damping;
    let buoyant = m - params.fluid_density * std::f64::consts::PI * p.radius[i] * p.radius[i];
    let f = p.contact_force[i] + params.gravity.scale(buoyant) - velocity.scale(alpha * m);
    let t = p.contact_torque[i] - alpha * p.inertia(i) * omega;
    (f, t)
}
