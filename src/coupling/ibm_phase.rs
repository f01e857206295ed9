//! The immersed boundary coupling of the particles, step by step: markers from the rigid-body
//! state, the flexible-forcing iteration on the fluid's streamed velocity (with each particle's
//! velocity an unknown of the same solve, [`ParticleUpdate::Implicit`]), the force field for
//! the fluid step, and the hydrodynamic force with the internal-fluid term,
//!
//! `F_h = −Σ_l F_l Δs_l + ρ_f d/dt ∫_{V_p} u dV`, `T_h = −Σ_l (X_l − X_c) × F_l Δs_l +
//! ρ_f d/dt ∫_{V_p} (x − X_c) × u dV`
//!
//! (Shen, Chan & Lin 2009; Suzuki & Inamuro 2011; physics references §2.5), the integrals
//! taken on the grid weighted by the exact solid fraction, or in the rigid-body approximation
//! `∫ u dV ≈ V_p U_p` (Feng & Michaelides 2004), unstable for ρ_s/ρ_f below about 1.2.
//!
//! One step, in lattice units (`q = (V, ω)`, `m = diag(m_p, m_p, J_p)`, `F` the markers'
//! force and torque on the fluid, `I` the internal integrals of the momentum after forcing,
//! `I*` those of the streamed momentum before it, `L` the particle's other loads: buoyant
//! weight, last contact force, damping):
//!
//! 0. the fluid inside each moving disk's marker ring, which stands for the solid, is set to
//!    the equilibrium of its own density and momentum (see `enclosed_cells`);
//! 1. the prediction `q̂ = qⁿ + m⁻¹ (L + I* − Iⁿ − ½ Fⁿ)`;
//! 2. the forcing solve with the markers' targets `R_l qⁿ⁺¹`, `qⁿ⁺¹ = q̂ − ½ m⁻¹ Fⁿ⁺¹`
//!    (implicit; the explicit update holds the target at `qⁿ`, the seed paper's scheme);
//! 3. after the fluid step, `F_h = (Iⁿ⁺¹ − Iⁿ) − ½ (Fⁿ⁺¹ + Fⁿ)`, which the DEM integrates with
//!    its contacts. The fluid's momentum changes by the same mean `½ (Fⁿ⁺¹ + Fⁿ)` (Guo's
//!    forcing: half of a step's force is in its velocity, all of it in the next step's
//!    streamed momentum), so the particle and the fluid outside it exchange momentum exactly.
//!
//! With the explicit update the particle answers the force a step late, and the loop
//! `m Δq = −F(q)` has the gain `A/m`, `A` the fluid mass the markers drag along, comparable to
//! the disk's own fluid mass: light and neutrally buoyant disks run away (the spin first).
//! Implicit, the step's denominator is `m + A/2 > 0` whatever ρ_s/ρ_f: the strong coupling of
//! Tschisgale, Kempe & Fröhlich (2018), here solved inside the forcing iteration (tested from
//! ρ_s/ρ_f = 0.1, `tests/suite/light_disks.rs`).

use crate::dem::{DemSolver, ParticleSet};
use crate::ibm::{
    BodyConvergence, ForcingConfig, Grid, MarkerState, Markers, Mobility, solve_coupled,
};
use crate::imb::for_each_covered_cell;
use crate::lbm::Fluid;
use crate::math::{Vec2, visit_vec2s};
use crate::units::UnitSystem;

/// How the fluid inside a particle enters its hydrodynamic force.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InternalMass {
    /// `∫ u dV` summed on the grid, weighted by the solid fraction (default).
    Grid,
    /// `∫ u dV ≈ V_p U_p` (rigid-body approximation).
    Rigid,
}

/// When a particle's velocity answers the markers' force (scenario key
/// `coupling.particle_update`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParticleUpdate {
    /// Inside the forcing solve: the markers' target is the velocity at the end of the step,
    /// which the step's force itself changes (default with `relaxation = "cg"`; light and
    /// neutrally buoyant disks stay stable, tested from ρ_s/ρ_f = 0.1).
    Implicit,
    /// After it: the markers' target is the velocity at the start of the step, as in the seed
    /// paper (unstable for light and neutrally buoyant disks; the default with the `jacobi` and
    /// `none` relaxations, which cannot take the implicit update).
    Explicit,
}

/// A cell a disk covers: column, row, solid fraction ε, cell centre minus disk centre (cells).
type CoveredCell = (usize, usize, f64, Vec2);

/// State of the IBM coupling between steps.
#[derive(Clone, Debug)]
pub struct IbmCoupling {
    cfg: ForcingConfig,
    internal: InternalMass,
    update: ParticleUpdate,
    /// Marker offsets at angle 0 and arc lengths (lattice units), a range per particle.
    layout: Markers,
    /// Radius of each particle's marker ring (lattice units): the cells whose centres lie
    /// inside it hold the fluid that stands for the solid.
    rings: Vec<f64>,
    grid: Grid,
    /// The markers' corrections of the last two steps, oldest first.
    corrections: std::collections::VecDeque<Vec<Vec2>>,
    /// Nodes that received a force last step (zeroed before the next).
    forced: Vec<(usize, usize)>,
    /// `∫ ρu dV` and `∫ r × ρu dV` per particle at the previous step (lattice units).
    previous: Option<Vec<(Vec2, f64)>>,
    /// The same, of the streamed momentum before forcing (the implicit update's prediction).
    previous_streamed: Option<Vec<(Vec2, f64)>>,
    /// Covered cells `(x, y, ε, offset from the centre)` of each fixed particle, computed once.
    fixed_cells: Vec<Option<Vec<CoveredCell>>>,
    /// Those of each moving particle with the position (m) they were computed at: the
    /// integrals before the forcing and after the fluid step read the same step's cells.
    moving_cells: Vec<Option<(Vec2, Vec<CoveredCell>)>>,
    /// Marker force and torque of the step before the current one; zero before the first
    /// step (nothing forced the fluid before it, so the particle and the fluid, whose momentum
    /// changes by the mean of two consecutive forces, exchange the same momentum every step).
    last_marker: (Vec<Vec2>, Vec<f64>),
    /// Marker force on the fluid per particle at the last step.
    pub(crate) marker_force: Vec<Vec2>,
    pub(crate) marker_torque: Vec<f64>,
    /// Convergence of the last step, per particle.
    pub(crate) convergence: Vec<BodyConvergence>,
    /// Steps with at least one unconverged particle.
    pub(crate) unconverged_steps: u64,
    /// Sum and maximum of the iterations per step.
    pub(crate) iterations_sum: u64,
    pub(crate) iterations_max: u32,
    pub(crate) residual_max: f64,
    pub(crate) steps: u64,
}

impl IbmCoupling {
    /// A coupling for disks of radii `radii` (lattice units) with `counts` markers each.
    pub fn new(
        cfg: ForcingConfig,
        internal: InternalMass,
        update: ParticleUpdate,
        radii: &[f64],
        counts: &[usize],
        grid: Grid,
    ) -> Self {
        let n = radii.len();
        IbmCoupling {
            cfg,
            internal,
            update,
            layout: Markers::on_disks(radii, counts),
            rings: radii.to_vec(),
            grid,
            forced: Vec::new(),
            corrections: std::collections::VecDeque::new(),
            previous: None,
            previous_streamed: None,
            fixed_cells: vec![None; n],
            moving_cells: vec![None; n],
            last_marker: (vec![Vec2::ZERO; n], vec![0.0; n]),
            marker_force: vec![Vec2::ZERO; n],
            marker_torque: vec![0.0; n],
            convergence: vec![BodyConvergence::default(); n],
            unconverged_steps: 0,
            iterations_sum: 0,
            iterations_max: 0,
            residual_max: 0.0,
            steps: 0,
        }
    }

    /// Saves or restores what the forcing carries between steps ([`crate::state`]): the
    /// corrections of the last two steps (the next solve's start), the nodes forced last step,
    /// the internal integrals of the last step, the last marker forces, the last convergence
    /// and the counters the summary reports. The marker layout and the fixed disks' covered
    /// cells come from the scenario.
    pub(crate) fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        let mut count = self.corrections.len() as u64;
        v.u64("ibm.corrections", &mut count);
        if v.restoring() {
            if count > 2 {
                v.invalid("ibm.corrections", format!("{count} steps kept, at most 2"));
                return;
            }
            self.corrections = (0..count).map(|_| Vec::new()).collect();
        }
        for (k, c) in self.corrections.iter_mut().enumerate() {
            let mut flat: Vec<[f64; 2]> = c.iter().map(|p| [p.x, p.y]).collect();
            crate::state::pairs(v, &format!("ibm.corrections.{k}"), &mut flat);
            if v.restoring() {
                *c = flat.iter().map(|p| Vec2::new(p[0], p[1])).collect();
            }
        }
        let mut forced: Vec<u64> =
            self.forced.iter().flat_map(|&(x, y)| [x as u64, y as u64]).collect();
        v.u64_vec("ibm.forced", &mut forced);
        if v.restoring() {
            let (nx, ny) = (self.grid.nx as u64, self.grid.ny as u64);
            if !forced.len().is_multiple_of(2)
                || forced.chunks_exact(2).any(|c| c[0] >= nx || c[1] >= ny)
            {
                v.invalid("ibm.forced", "nodes outside the lattice".into());
            } else {
                self.forced =
                    forced.chunks_exact(2).map(|c| (c[0] as usize, c[1] as usize)).collect();
            }
        }
        let n = self.marker_force.len();
        for (name, slot) in [
            ("ibm.previous", &mut self.previous),
            ("ibm.previous_streamed", &mut self.previous_streamed),
        ] {
            let mut some = slot.is_some();
            v.flag(name, &mut some);
            if !some {
                if v.restoring() {
                    *slot = None;
                }
                continue;
            }
            let mut flat: Vec<f64> = slot
                .as_ref()
                .map(|l| l.iter().flat_map(|(m, t)| [m.x, m.y, *t]).collect())
                .unwrap_or_else(|| vec![0.0; 3 * n]);
            v.f64s(&format!("{name}.integrals"), &mut flat);
            if v.restoring() {
                *slot = Some(flat.chunks_exact(3).map(|c| (Vec2::new(c[0], c[1]), c[2])).collect());
            }
        }
        visit_vec2s(v, "ibm.last_marker_force", &mut self.last_marker.0);
        v.f64s("ibm.last_marker_torque", &mut self.last_marker.1);
        visit_vec2s(v, "ibm.marker_force", &mut self.marker_force);
        v.f64s("ibm.marker_torque", &mut self.marker_torque);
        let c = &mut self.convergence;
        let mut iterations: Vec<u64> = c.iter().map(|b| u64::from(b.iterations)).collect();
        let mut residual: Vec<f64> = c.iter().map(|b| b.residual).collect();
        let mut converged: Vec<u64> = c.iter().map(|b| u64::from(b.converged)).collect();
        v.u64s("ibm.iterations", &mut iterations);
        v.f64s("ibm.residual", &mut residual);
        v.u64s("ibm.converged", &mut converged);
        if v.restoring() {
            for (k, b) in c.iter_mut().enumerate() {
                b.iterations = iterations[k].min(u64::from(u32::MAX)) as u32;
                b.residual = residual[k];
                b.converged = converged[k] != 0;
            }
        }
        v.u64("ibm.unconverged_steps", &mut self.unconverged_steps);
        v.u64("ibm.iterations_sum", &mut self.iterations_sum);
        v.u32("ibm.iterations_max", &mut self.iterations_max);
        v.f64("ibm.residual_max", &mut self.residual_max);
        v.u64("ibm.steps", &mut self.steps);
    }

    /// Marker spacing of particle `k` in cells.
    pub(crate) fn spacing(&self, k: usize) -> f64 {
        self.layout.spacing(k)
    }

    /// Markers at the particles' current positions (lattice units; `scale` = 1/h) moving with
    /// the rigid velocities `q` (lattice units).
    fn markers(
        &self,
        p: &ParticleSet,
        scale: f64,
        q: &[(Vec2, f64)],
    ) -> (Vec<MarkerState>, Vec<Vec2>) {
        let mut out = Vec::new();
        let mut centres = Vec::with_capacity(p.len());
        for (i, &(v, w)) in q.iter().enumerate() {
            let c = p.position(i).scale(scale);
            centres.push(c);
            let (s, co) = p.angle(i).sin_cos();
            let m = &self.layout;
            for l in m.ranges[i]..m.ranges[i + 1] {
                let off = m.offset[l];
                let r = Vec2::new(co * off.x - s * off.y, s * off.x + co * off.y);
                out.push(MarkerState {
                    position: c + r,
                    velocity: Vec2::new(v.x - w * r.y, v.y + w * r.x),
                    ds: m.ds[l],
                    body: i,
                });
            }
        }
        (out, centres)
    }

    /// Stages 1–2: the predicted velocities, markers, forcing solve, and the force field for
    /// the coming fluid step. The prediction reads each particle's other loads from `dem`
    /// (buoyant weight, last contacts, damping).
    pub(crate) fn force(&mut self, dem: &DemSolver, fluid: &mut Fluid, units: &UnitSystem) {
        let p = dem.particles();
        let (h, dt) = (units.h, units.dt);
        let n = p.len();
        let enclosed = self.enclosed_cells(p, h);
        fluid.relax_to_equilibrium(&enclosed);
        // A scene of fixed disks has nothing to predict.
        let implicit = self.update == ParticleUpdate::Implicit && (0..n).any(|i| !p.is_fixed(i));
        if self.previous.is_none() {
            // Before any forcing, the momentum is the streamed one.
            self.previous = Some(self.internal_integrals(p, fluid, h, dt, Moment::Streamed));
        }
        // `I* − I*ⁿ` against the last step's streamed integrals: the internal change with the
        // last step's deposit (what its force put inside the disk) counted again, as this
        // step's will be after the fluid step (first step: against the integrals after
        // forcing).
        let (streamed, before) = if implicit {
            let now = self.internal_integrals(p, fluid, h, dt, Moment::Streamed);
            let last = self.previous_streamed.replace(now.clone());
            (now, last.or_else(|| self.previous.clone()).unwrap_or_default())
        } else {
            (Vec::new(), Vec::new())
        };
        // Lattice masses: m / (ρ₀ h²), J / (ρ₀ h⁴) per unit depth.
        let fscale = units.force_per_depth_to_si(1.0);
        let mut q = Vec::with_capacity(n);
        let mut mobility = vec![Mobility::default(); n];
        for i in 0..n {
            let v = p.velocity(i).scale(dt / h);
            let w = p.omega(i) * dt;
            if p.is_fixed(i) || !implicit {
                q.push((v, w));
                continue;
            }
            let m = p.mass(i) / (units.rho0 * h * h);
            let j = p.inertia(i) / (units.rho0 * h.powi(4));
            let (lf, lt) = dem.load(i);
            let (pf, pt) = (self.last_marker.0[i], self.last_marker.1[i]);
            let f = lf.scale(1.0 / fscale) + (streamed[i].0 - before[i].0) - pf.scale(0.5);
            let t = lt / (fscale * h) + (streamed[i].1 - before[i].1) - 0.5 * pt;
            q.push((v + f.scale(1.0 / m), w + t / j));
            // The particle answers to half of this step's force: it sees the mean of two steps.
            // The part of that force the markers' kernels put inside the disk (0.6 of the force
            // and torque at the default retraction) returns through the internal integrals
            // after the fluid step; the prediction counts it as the last step's deposit (the
            // streamed integrals' change, above). Counting this step's own deposit in the
            // solve instead is unstable below ρ_s/ρ_f ≈ 0.5 for the spin and 0.2 for the
            // drift: a deposit streams back out of the disk over the next steps.
            mobility[i] = Mobility { inv_mass: 1.0 / m, inv_inertia: 1.0 / j };
        }
        let (markers, centres) = self.markers(p, 1.0 / h, &q);
        let [bx, by] = fluid.params().body_force;
        let moments = |x: usize, y: usize| {
            let (rho, jx, jy) = fluid.streamed_moments(x, y);
            (rho, Vec2::new((jx + 0.5 * bx) / rho, (jy + 0.5 * by) / rho))
        };
        // The corrections of two steps back start the solve: the force alternates with a
        // period of two steps (see `hydro`), so those are nearer this step's than the last's.
        let start = self.corrections.front().map(Vec::as_slice);
        let mut result =
            solve_coupled(&self.grid, &self.cfg, &markers, &centres, &mobility, start, &moments);
        if self.corrections.len() == 2 {
            self.corrections.pop_front();
        }
        self.corrections.push_back(std::mem::take(&mut result.marker_corrections));
        let add: Vec<((usize, usize), [f64; 2])> =
            result.node_force.iter().map(|&(k, f)| (k, [f.x, f.y])).collect();
        fluid.replace_field_forces(&self.forced, &add);
        self.forced.clear();
        self.forced.extend(add.iter().map(|&(k, _)| k));
        self.marker_force = result.body_force;
        self.marker_torque = result.body_torque;
        self.steps += 1;
        self.iterations_sum += result.iterations as u64;
        self.iterations_max = self.iterations_max.max(result.iterations);
        if result.convergence.iter().any(|c| !c.converged) {
            self.unconverged_steps += 1;
        }
        for c in &result.convergence {
            self.residual_max = self.residual_max.max(c.residual);
        }
        self.convergence = result.convergence;
    }

    /// The cells whose centres lie inside a moving disk's marker ring (column, row), disk by
    /// disk: the fluid there stands for the solid, and [`Fluid::relax_to_equilibrium`] sets
    /// it to equilibrium before each forcing solve. The fluid inside a disk is no part of the
    /// flow, but it is part of the disk's hydrodynamic force through the internal integrals;
    /// left to the fluid's own viscosity it would need `r²/ν` steps to follow the disk's
    /// rotation (6.5e7 steps for the migration disk at τ = 0.50001, where the run has 7.5e5),
    /// and on BGK near τ = ½ it would keep the non-equilibrium moments that flip sign every
    /// step almost undamped (`|1 − 1/τ|` ≈ 1), through which the disk's spin and sideways
    /// speed start to alternate from step to step and run away (`docs/stability.md`).
    /// Relaxed, it follows the disk within about `6 r²` steps, and ρ and ρu, which the internal
    /// integrals read, are unchanged by it.
    /// Fixed disks are left alone (their force is only read).
    fn enclosed_cells(&self, p: &ParticleSet, h: f64) -> Vec<(usize, usize)> {
        use crate::lbm::lattice::wrap;
        use rayon::prelude::*;
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let [px, py] = self.grid.periodic;
        // Disk by disk in parallel, gathered in disk order.
        (0..p.len())
            .into_par_iter()
            .filter(|&i| !p.is_fixed(i))
            .flat_map_iter(|i| {
                let c = p.position(i).scale(1.0 / h);
                let r = self.rings[i];
                let mut out = Vec::new();
                for cj in (c.y - r).floor() as i64..=(c.y + r).ceil() as i64 {
                    for ci in (c.x - r).floor() as i64..=(c.x + r).ceil() as i64 {
                        let (dx, dy) = (ci as f64 + 0.5 - c.x, cj as f64 + 0.5 - c.y);
                        if dx * dx + dy * dy >= r * r {
                            continue;
                        }
                        if let (Some(x), Some(y)) = (wrap(ci, nx, px), wrap(cj, ny, py)) {
                            out.push((x, y));
                        }
                    }
                }
                out
            })
            .collect()
    }

    /// The cells a disk covers: `(x, y, ε, offset of the cell centre from the disk's)`.
    fn covered(
        p: &ParticleSet,
        i: usize,
        h: f64,
        nx: i64,
        ny: i64,
    ) -> Vec<(usize, usize, f64, Vec2)> {
        let c = p.position(i).scale(1.0 / h);
        let mut out = Vec::new();
        for_each_covered_cell(c.x, c.y, p.radius(i) / h, |ci, cj, eps| {
            let (x, y) = (ci.rem_euclid(nx) as usize, cj.rem_euclid(ny) as usize);
            out.push((x, y, eps, Vec2::new(ci as f64 + 0.5 - c.x, cj as f64 + 0.5 - c.y)));
        });
        out
    }

    /// `∫ ρu dV` and `∫ (x − X_c) × ρu dV` per particle (lattice units) of the momentum
    /// `moment` names (the rigid approximation: of the particle's own velocity), in parallel
    /// over the particles (each sum in a fixed cell order, so the result does not depend on
    /// threads); the covered cells of fixed particles are computed once, those of moving ones
    /// once a position.
    fn internal_integrals(
        &mut self,
        p: &ParticleSet,
        fluid: &Fluid,
        h: f64,
        dt: f64,
        moment: Moment,
    ) -> Vec<(Vec2, f64)> {
        use rayon::prelude::*;
        let (nx, ny) = (fluid.params().nx as i64, fluid.params().ny as i64);
        if self.internal == InternalMass::Grid {
            for i in 0..p.len() {
                if p.is_fixed(i) && self.fixed_cells[i].is_none() {
                    self.fixed_cells[i] = Some(Self::covered(p, i, h, nx, ny));
                }
            }
            let cached = &self.moving_cells;
            let stale: Vec<usize> = (0..p.len())
                .filter(|&i| !p.is_fixed(i))
                .filter(|&i| cached[i].as_ref().is_none_or(|(c, _)| *c != p.position(i)))
                .collect();
            let fresh: Vec<Vec<CoveredCell>> =
                stale.par_iter().map(|&i| Self::covered(p, i, h, nx, ny)).collect();
            for (i, cells) in stale.into_iter().zip(fresh) {
                self.moving_cells[i] = Some((p.position(i), cells));
            }
        }
        let this = &*self;
        let [bx, by] = fluid.params().body_force;
        let momentum = |x: usize, y: usize| match moment {
            Moment::Streamed => {
                let (_, jx, jy) = fluid.streamed_moments(x, y);
                Vec2::new(jx + 0.5 * bx, jy + 0.5 * by)
            }
            Moment::Current => {
                let (rho, ux, uy) = fluid.macroscopic(x, y);
                Vec2::new(ux, uy).scale(rho)
            }
        };
        (0..p.len())
            .into_par_iter()
            .map(|i| match this.internal {
                InternalMass::Rigid => {
                    let r = p.radius(i) / h;
                    let area = std::f64::consts::PI * r * r;
                    let v = p.velocity(i).scale(dt / h);
                    let w = p.omega(i) * dt;
                    // ∫ r × (ω × r) dA = ω ∫ r² dA = ω π r⁴/2.
                    let angular = w * std::f64::consts::PI * r.powi(4) / 2.0;
                    (v.scale(area), angular)
                }
                InternalMass::Grid => {
                    let moving;
                    let cells = match (&this.fixed_cells[i], &this.moving_cells[i]) {
                        (Some(c), _) | (None, Some((_, c))) => c,
                        (None, None) => {
                            moving = Self::covered(p, i, h, nx, ny);
                            &moving
                        }
                    };
                    let mut m = Vec2::ZERO;
                    let mut l = 0.0;
                    for &(x, y, eps, r) in cells {
                        let j = momentum(x, y);
                        m = m + j.scale(eps);
                        l += eps * r.cross(j);
                    }
                    (m, l)
                }
            })
            .collect()
    }

    /// Stage 3, after the fluid step: force and torque on each particle (lattice units), from
    /// the markers' force of this step and the last and the change of the internal integrals.
    pub(crate) fn hydro(
        &mut self,
        p: &ParticleSet,
        fluid: &Fluid,
        h: f64,
        dt: f64,
        force: &mut [Vec2],
        torque: &mut [f64],
    ) {
        let now = self.internal_integrals(p, fluid, h, dt, Moment::Current);
        let before = self.previous.replace(now.clone()).unwrap_or_else(|| now.clone());
        // The marker force alternates with a period of two steps: the correction sets the
        // half-force velocity `(j + F/2)/ρ` to the marker velocity, and the other half of `F`
        // carries into the next step's streamed momentum, which the next correction takes back
        // (`F_{n+1} ≈ 2ρ ΔU − F_n` for a steady body). The physical drag is the mean of two
        // consecutive steps; the particle sees that mean (the fluid still receives each step's
        // own force).
        let (pf, pt) = std::mem::replace(
            &mut self.last_marker,
            (self.marker_force.clone(), self.marker_torque.clone()),
        );
        for i in 0..p.len() {
            let (m1, l1) = now[i];
            let (m0, l0) = before[i];
            let fm = (self.marker_force[i] + pf[i]).scale(0.5);
            let tm = 0.5 * (self.marker_torque[i] + pt[i]);
            force[i] = (m1 - m0) - fm;
            torque[i] = (l1 - l0) - tm;
        }
    }
}

/// Which momentum the internal integrals sum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Moment {
    /// The streamed momentum before forcing, `j* + G/2` (before the forcing solve).
    Streamed,
    /// The momentum after forcing, `ρu = j + F/2` (after the fluid step).
    Current,
}
