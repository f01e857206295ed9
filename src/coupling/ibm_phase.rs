//! The immersed boundary coupling of the particles, step by step: markers from the rigid-body
//! state, the flexible-forcing iteration on the fluid's streamed velocity, the force field for
//! the fluid step, and the hydrodynamic force with the internal-fluid term,
//!
//! `F_h = −Σ_l F_l Δs_l + ρ_f d/dt ∫_{V_p} u dV`, `T_h = −Σ_l (X_l − X_c) × F_l Δs_l +
//! ρ_f d/dt ∫_{V_p} (x − X_c) × u dV`
//!
//! (Shen, Chan & Lin 2009; Suzuki & Inamuro 2011; physics references §2.5), the integrals
//! taken on the grid weighted by the exact solid fraction, or in the rigid-body approximation
//! `∫ u dV ≈ V_p U_p` (Feng & Michaelides 2004), unstable for ρ_s/ρ_f below about 1.2.

use crate::dem::ParticleSet;
use crate::ibm::{BodyConvergence, ForcingConfig, Grid, MarkerState, Markers, solve};
use crate::imb::for_each_covered_cell;
use crate::lbm::Fluid;
use crate::math::Vec2;

/// How the fluid inside a particle enters its hydrodynamic force.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InternalMass {
    /// `∫ u dV` summed on the grid, weighted by the solid fraction (default).
    Grid,
    /// `∫ u dV ≈ V_p U_p` (rigid-body approximation).
    Rigid,
}

/// A cell a disk covers: column, row, solid fraction ε, cell centre minus disk centre (cells).
type CoveredCell = (usize, usize, f64, Vec2);

/// State of the IBM coupling between steps.
#[derive(Clone, Debug)]
pub struct IbmCoupling {
    cfg: ForcingConfig,
    internal: InternalMass,
    /// Marker offsets at angle 0 and arc lengths (lattice units), a range per particle.
    layout: Markers,
    grid: Grid,
    /// Nodes that received a force last step (zeroed before the next).
    forced: Vec<(usize, usize)>,
    /// `∫ u dV` and `∫ r × u dV` per particle at the previous step (lattice units).
    previous: Option<Vec<(Vec2, f64)>>,
    /// Covered cells `(x, y, ε, offset from the centre)` of each fixed particle, computed once.
    fixed_cells: Vec<Option<Vec<CoveredCell>>>,
    /// Marker force and torque of the step before the last.
    last_marker: Option<(Vec<Vec2>, Vec<f64>)>,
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
        radii: &[f64],
        counts: &[usize],
        grid: Grid,
    ) -> Self {
        let n = radii.len();
        IbmCoupling {
            cfg,
            internal,
            layout: Markers::on_disks(radii, counts),
            grid,
            forced: Vec::new(),
            previous: None,
            fixed_cells: vec![None; n],
            last_marker: None,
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

    /// Marker spacing of particle `k` in cells.
    pub(crate) fn spacing(&self, k: usize) -> f64 {
        self.layout.spacing(k)
    }

    /// Markers of the current rigid-body state (lattice units; `scale` = 1/h, `vscale` =
    /// Δt/h).
    fn markers(
        &self,
        p: &ParticleSet,
        scale: f64,
        vscale: f64,
        dt: f64,
    ) -> (Vec<MarkerState>, Vec<Vec2>) {
        let mut out = Vec::new();
        let mut centres = Vec::with_capacity(p.len());
        for i in 0..p.len() {
            let c = p.position(i).scale(scale);
            centres.push(c);
            let v = p.velocity(i).scale(vscale);
            let w = p.omega(i) * dt;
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

    /// Stages 1–2: markers, forcing iteration, and the force field for the coming fluid step.
    pub(crate) fn force(&mut self, p: &ParticleSet, fluid: &mut Fluid, h: f64, dt: f64) {
        if self.previous.is_none() {
            self.previous = Some(self.internal_integrals(p, fluid, h, dt));
        }
        let (markers, centres) = self.markers(p, 1.0 / h, dt / h, dt);
        let [bx, by] = fluid.params().body_force;
        let moments = |x: usize, y: usize| {
            let (rho, jx, jy) = fluid.streamed_moments(x, y);
            (rho, Vec2::new((jx + 0.5 * bx) / rho, (jy + 0.5 * by) / rho))
        };
        let result = solve(&self.grid, &self.cfg, &markers, &centres, &moments);
        for &(x, y) in &self.forced {
            let (fx, fy) = fluid.field_force(x, y);
            fluid.add_field_force(x, y, -fx, -fy);
        }
        self.forced.clear();
        for &((x, y), f) in &result.node_force {
            fluid.add_field_force(x, y, f.x, f.y);
            self.forced.push((x, y));
        }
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

    /// `∫ u dV` and `∫ (x − X_c) × u dV` per particle (lattice units), in parallel over the
    /// particles (each sum in a fixed cell order, so the result does not depend on threads);
    /// the covered cells of fixed particles are computed once.
    fn internal_integrals(
        &mut self,
        p: &ParticleSet,
        fluid: &Fluid,
        h: f64,
        dt: f64,
    ) -> Vec<(Vec2, f64)> {
        use rayon::prelude::*;
        let (nx, ny) = (fluid.params().nx as i64, fluid.params().ny as i64);
        if self.internal == InternalMass::Grid {
            for i in 0..p.len() {
                if p.is_fixed(i) && self.fixed_cells[i].is_none() {
                    self.fixed_cells[i] = Some(Self::covered(p, i, h, nx, ny));
                }
            }
        }
        let fixed = &self.fixed_cells;
        let internal = self.internal;
        (0..p.len())
            .into_par_iter()
            .map(|i| match internal {
                InternalMass::Rigid => {
                    let r = p.radius(i) / h;
                    let area = std::f64::consts::PI * r * r;
                    let v = p.velocity(i).scale(dt / h);
                    let w = p.omega(i) * dt;
                    // ∫ r × (ω × r) dA = ω ∫ r² dA = ω π r⁴/2.
                    (v.scale(area), w * std::f64::consts::PI * r.powi(4) / 2.0)
                }
                InternalMass::Grid => {
                    let moving;
                    let cells = match &fixed[i] {
                        Some(c) => c,
                        None => {
                            moving = Self::covered(p, i, h, nx, ny);
                            &moving
                        }
                    };
                    let mut m = Vec2::ZERO;
                    let mut l = 0.0;
                    for &(x, y, eps, r) in cells {
                        let (_, ux, uy) = fluid.macroscopic(x, y);
                        let u = Vec2::new(ux, uy);
                        m = m + u.scale(eps);
                        l += eps * r.cross(u);
                    }
                    (m, l)
                }
            })
            .collect()
    }

    /// Stage 3, after the fluid step: force and torque on each particle (lattice units).
    pub(crate) fn hydro(
        &mut self,
        p: &ParticleSet,
        fluid: &Fluid,
        h: f64,
        dt: f64,
        force: &mut [Vec2],
        torque: &mut [f64],
    ) {
        let now = self.internal_integrals(p, fluid, h, dt);
        let before = self.previous.replace(now.clone()).unwrap_or_else(|| now.clone());
        // The marker force alternates with a period of two steps: the correction sets the
        // half-force velocity `(j + F/2)/ρ` to the marker velocity, and the other half of `F`
        // carries into the next step's streamed momentum, which the next correction takes back
        // (`F_{n+1} ≈ 2ρ ΔU − F_n` for a steady body). The physical drag is the mean of two
        // consecutive steps; the particle sees that mean (the fluid still receives each step's
        // own force).
        let prev =
            self.last_marker.replace((self.marker_force.clone(), self.marker_torque.clone()));
        for i in 0..p.len() {
            let (m1, l1) = now[i];
            let (m0, l0) = before[i];
            let (fm, tm) = match &prev {
                Some((f, t)) => {
                    ((self.marker_force[i] + f[i]).scale(0.5), 0.5 * (self.marker_torque[i] + t[i]))
                }
                None => (self.marker_force[i], self.marker_torque[i]),
            };
            force[i] = (m1 - m0) - fm;
            torque[i] = (l1 - l0) - tm;
        }
    }
}
