//! The implicit flexible-forcing iteration (Dash, Lee & Huang 2014, Int. J. Mod. Phys. C 25:
//! 1340014; as used by the seed paper, steps 2–7 of its IBM algorithm; a multi-direct forcing,
//! physics references §2.2–2.3):
//!
//! 1. interpolate the fluid velocity at the markers, `U_l = Σ_x u(x) δ_h(x − X_l)`;
//! 2. slip `δU_l = U_l^d − U_l` against the rigid-body velocity of the marker;
//! 3. spread it, `δu(x) = Σ_l δU_l δ_h(x − X_l) Δs_l`, and correct `u ← u + δu`;
//! 4. accumulate the force density `f(x) += 2ρ δu(x)` (Guo's half-force form) and the marker
//!    force `F_l += 2ρ_l δU_l`;
//! 5. repeat until `max_l |δU_l| <` tolerance or the iteration limit.
//!
//! Everything is in lattice units. The nodes in the markers' support are gathered once per
//! step into a compact list; the stencils index into it, so the iterations are plain gathers
//! (interpolation, parallel over markers) and a scatter in marker order (spreading).

use std::collections::HashMap;

use rayon::prelude::*;

use crate::ibm::delta::DeltaKernel;
use crate::ibm::transfer::Grid;
use crate::math::Vec2;

/// Settings of the iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForcingConfig {
    /// Delta kernel (default Peskin 4-point).
    pub kernel: DeltaKernel,
    /// Largest marker slip accepted, relative to the body's velocity scale (default 1e-5). The
    /// scale is the largest of the markers' desired speeds and the fluid speeds interpolated
    /// at them before the first correction; a relative rule does not change meaning with Δt
    /// (an absolute slip in lattice units would: at small Δt every slip is below 1e-5 and no
    /// force is ever applied).
    pub tolerance: f64,
    /// Iteration limit (default 100).
    pub max_iterations: u32,
    /// Scaling of each correction.
    pub relaxation: Relaxation,
}

/// How each marker's correction is scaled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Relaxation {
    /// None: `δU_l` spread as it is (the seed paper's algorithm). The fixed-point iteration
    /// diverges when markers are sparse (`Δs φ(0)² ≳ 2`) and crawls when they are dense.
    None,
    /// Jacobi: `δU_l / A_ll`-style scaling by the row sum `r_l = Σ_x δ_l(x) Σ_k δ_k(x) Δs_k` of
    /// the interpolation–spreading operator `A = D E`, so that the largest eigenvalue of the
    /// scaled operator is at most one (after Zhang et al. 2020's `ω ≈ 1/‖A‖∞`). The default.
    Jacobi,
}

/// A marker for one step: position, desired velocity, arc length, owner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerState {
    /// Position (lattice units from the domain corner).
    pub position: Vec2,
    /// Desired (rigid-body) velocity.
    pub velocity: Vec2,
    /// Arc length.
    pub ds: f64,
    /// Index of the body it belongs to.
    pub body: usize,
}

/// What the iteration did for one body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyConvergence {
    /// Iterations until the body's largest slip fell below the tolerance (or the limit).
    pub iterations: u32,
    /// Largest slip of its markers after the last correction (lattice velocity).
    pub residual: f64,
    /// Whether the tolerance was met.
    pub converged: bool,
}

/// The result of one forcing step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForcingResult {
    /// Nodes that received a force, with the force density (lattice units).
    pub node_force: Vec<((usize, usize), Vec2)>,
    /// Force of the markers on the fluid, summed per body (`Σ_l F_l Δs_l`).
    pub body_force: Vec<Vec2>,
    /// Torque of the markers on the fluid about each body's centre.
    pub body_torque: Vec<f64>,
    /// Per body convergence.
    pub convergence: Vec<BodyConvergence>,
    /// Iterations of the whole system.
    pub iterations: u32,
}

/// Runs the iteration. `velocity(x, y)` and `density(x, y)` give the fluid's velocity before
/// forcing and its density at a node; `centres` the bodies' centres (for torques).
#[allow(clippy::too_many_arguments)]
pub fn solve(
    grid: &Grid,
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    moments: &(impl Fn(usize, usize) -> (f64, Vec2) + Sync),
) -> ForcingResult {
    let n_bodies = centres.len();
    // Compact node list and stencils.
    let mut index: HashMap<(usize, usize), usize> = HashMap::new();
    let mut nodes: Vec<(usize, usize)> = Vec::new();
    let mut stencils: Vec<Vec<(usize, f64)>> = Vec::with_capacity(markers.len());
    for m in markers {
        let mut st = Vec::with_capacity(16);
        grid.for_each_node(cfg.kernel, m.position, |x, y, w| {
            let k = *index.entry((x, y)).or_insert_with(|| {
                nodes.push((x, y));
                nodes.len() - 1
            });
            st.push((k, w));
        });
        stencils.push(st);
    }
    let state: Vec<(f64, Vec2)> = nodes.par_iter().map(|&(x, y)| moments(x, y)).collect();
    let rho: Vec<f64> = state.iter().map(|s| s.0).collect();
    let mut u: Vec<Vec2> = state.iter().map(|s| s.1).collect();
    let mut force = vec![Vec2::ZERO; nodes.len()];
    let mut body_force = vec![Vec2::ZERO; n_bodies];
    let mut body_torque = vec![0.0; n_bodies];
    let mut conv = vec![BodyConvergence::default(); n_bodies];
    let mut iterations = 0;
    let mut du = vec![Vec2::ZERO; nodes.len()];
    let mut speed_scale = vec![0.0f64; n_bodies];
    // Row sums of A = D E for the Jacobi scaling.
    let scale: Vec<f64> = match cfg.relaxation {
        Relaxation::None => vec![1.0; markers.len()],
        Relaxation::Jacobi => {
            let mut s_node = vec![0.0; nodes.len()];
            for (m, st) in markers.iter().zip(&stencils) {
                for &(k, w) in st {
                    s_node[k] += w * m.ds;
                }
            }
            stencils
                .iter()
                .map(|st| {
                    let r: f64 = st.iter().map(|&(k, w)| w * s_node[k]).sum();
                    if r > 0.0 { 1.0 / r } else { 1.0 }
                })
                .collect()
        }
    };
    loop {
        // Interpolate and measure the slip (gather over markers).
        let slip: Vec<(Vec2, f64)> = markers
            .par_iter()
            .zip(&stencils)
            .map(|(m, st)| {
                let mut ui = Vec2::ZERO;
                let mut ri = 0.0;
                for &(k, w) in st {
                    ui = ui + u[k].scale(w);
                    ri += rho[k] * w;
                }
                (m.velocity - ui, ri)
            })
            .collect();
        let mut residual = vec![0.0f64; n_bodies];
        for (m, (s, _)) in markers.iter().zip(&slip) {
            residual[m.body] = residual[m.body].max(s.norm());
            if iterations == 0 {
                let fluid = (m.velocity - *s).norm();
                speed_scale[m.body] = speed_scale[m.body].max(m.velocity.norm()).max(fluid);
            }
        }
        for b in 0..n_bodies {
            conv[b].residual = residual[b];
            let limit = (cfg.tolerance * speed_scale[b]).max(1e-15);
            if !conv[b].converged && residual[b] <= limit {
                conv[b].converged = true;
                conv[b].iterations = iterations;
            }
        }
        if conv.iter().all(|c| c.converged) || iterations >= cfg.max_iterations {
            break;
        }
        iterations += 1;
        // Spread the slip in marker order, correct the velocity, accumulate forces.
        du.iter_mut().for_each(|d| *d = Vec2::ZERO);
        for (((m, st), (s, rl)), a) in markers.iter().zip(&stencils).zip(&slip).zip(&scale) {
            let s = s.scale(*a);
            for &(k, w) in st {
                du[k] = du[k] + s.scale(w * m.ds);
            }
            let fl = s.scale(2.0 * rl * m.ds);
            body_force[m.body] = body_force[m.body] + fl;
            body_torque[m.body] += (m.position - centres[m.body]).cross(fl);
        }
        for k in 0..nodes.len() {
            u[k] = u[k] + du[k];
            force[k] = force[k] + du[k].scale(2.0 * rho[k]);
        }
    }
    for c in conv.iter_mut().filter(|c| !c.converged) {
        c.iterations = iterations;
    }
    ForcingResult {
        node_force: nodes.into_iter().zip(force).collect(),
        body_force,
        body_torque,
        convergence: conv,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iteration_imposes_the_marker_velocity() {
        // A ring of markers moving at (0.01, 0) in fluid at rest: after convergence the
        // interpolated velocity equals the desired one to the tolerance, and the force on the
        // fluid points along the motion.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let r = 8.0;
        let n = 51;
        let markers: Vec<MarkerState> = (0..n)
            .map(|l| {
                let a = 2.0 * std::f64::consts::PI * l as f64 / n as f64;
                MarkerState {
                    position: Vec2::new(32.0 + r * a.cos(), 32.0 + r * a.sin()),
                    velocity: Vec2::new(0.01, 0.0),
                    ds: 2.0 * std::f64::consts::PI * r / n as f64,
                    body: 0,
                }
            })
            .collect();
        let cfg = ForcingConfig {
            kernel: DeltaKernel::Peskin4,
            tolerance: 1e-3,
            max_iterations: 500,
            relaxation: Relaxation::None,
        };
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        let out = solve(&grid, &cfg, &markers, &[Vec2::new(32.0, 32.0)], &rest);
        assert!(out.convergence[0].converged, "{:?}", out.convergence[0]);
        assert!(out.convergence[0].residual < 1e-5);
        assert!(out.convergence[0].iterations > 1 && out.convergence[0].iterations < 500);
        assert!(out.body_force[0].x > 0.0 && out.body_force[0].y.abs() < 1e-12);
        assert!(out.body_torque[0].abs() < 1e-12);
        // The Eulerian and Lagrangian forces agree (uniform density).
        let eul = out.node_force.iter().fold(Vec2::ZERO, |a, (_, f)| a + *f);
        assert!((eul - out.body_force[0]).norm() < 1e-12 * out.body_force[0].norm());
    }

    #[test]
    fn jacobi_scaling_converges_where_the_plain_iteration_diverges() {
        // Five markers on a ring of radius 12.5 (spacing 15.7 cells): the plain iteration
        // overshoots and diverges; the Jacobi-scaled one converges.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let (r, n) = (12.5, 5);
        let markers: Vec<MarkerState> = (0..n)
            .map(|l| {
                let a = 2.0 * std::f64::consts::PI * l as f64 / n as f64;
                MarkerState {
                    position: Vec2::new(32.0 + r * a.cos(), 32.0 + r * a.sin()),
                    velocity: Vec2::new(0.0, -0.01),
                    ds: 2.0 * std::f64::consts::PI * r / n as f64,
                    body: 0,
                }
            })
            .collect();
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        let centre = [Vec2::new(32.0, 32.0)];
        let mut cfg = ForcingConfig {
            kernel: DeltaKernel::Peskin4,
            tolerance: 1e-5,
            max_iterations: 100,
            relaxation: Relaxation::None,
        };
        let plain = solve(&grid, &cfg, &markers, &centre, &rest);
        assert!(
            !plain.convergence[0].converged && plain.convergence[0].residual > 1.0,
            "{:?}",
            plain.convergence[0]
        );
        cfg.relaxation = Relaxation::Jacobi;
        let jacobi = solve(&grid, &cfg, &markers, &centre, &rest);
        assert!(jacobi.convergence[0].converged, "{:?}", jacobi.convergence[0]);
    }
}
