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
    /// scale is the largest of the markers' desired speeds and the fluid speeds at the nodes
    /// their kernels reach, before the first correction: the flow's own speed near the body,
    /// which a fixed or resting body in a moving fluid does not make zero (the speed
    /// interpolated at the markers alone would: the last step's forcing has already brought it
    /// near the body's). A relative rule does not change meaning with Δt (an absolute slip in
    /// lattice units would: at small Δt every slip is below 1e-5 and no force is ever applied).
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
    /// scaled operator is at most one (after Zhang et al. 2020's `ω ≈ 1/‖A‖∞`).
    Jacobi,
    /// Conjugate gradients on the same system, `M h = δU` with `M_lj = Σ_x δ_l(x) δ_j(x)`
    /// symmetric positive (semi-)definite and `h_l = Δs_l × correction` (Hestenes & Stiefel
    /// 1952). It reaches the same fixed point as the iterations above in about √κ rather than
    /// κ sweeps (κ the condition number of `M`, large when markers are dense), each sweep one
    /// interpolation and one spreading as before. The default.
    ConjugateGradient,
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
    if cfg.relaxation == Relaxation::ConjugateGradient {
        let mut st = CgState { u, force, body_force, body_torque, conv, speed_scale };
        let iterations = conjugate_gradient(cfg, markers, centres, &stencils, &rho, &mut st);
        return ForcingResult {
            node_force: nodes.into_iter().zip(st.force).collect(),
            body_force: st.body_force,
            body_torque: st.body_torque,
            convergence: st.conv,
            iterations,
        };
    }
    // Row sums of A = D E for the Jacobi scaling.
    let scale: Vec<f64> = match cfg.relaxation {
        Relaxation::None | Relaxation::ConjugateGradient => vec![1.0; markers.len()],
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
    let rho_l = marker_density(&stencils, &rho);
    loop {
        // Interpolate and measure the slip (gather over markers).
        let interp = interpolate_all(&stencils, &u);
        if iterations == 0 {
            velocity_scale(markers, &stencils, &u, &mut speed_scale);
        }
        let slip: Vec<Vec2> = markers.iter().zip(&interp).map(|(m, ui)| m.velocity - *ui).collect();
        let done = record_convergence(cfg, markers, &slip, &speed_scale, iterations, &mut conv);
        if done || iterations >= cfg.max_iterations {
            break;
        }
        iterations += 1;
        // Spread the slip in marker order, correct the velocity, accumulate forces.
        du.iter_mut().for_each(|d| *d = Vec2::ZERO);
        for (((m, st), (s, rl)), a) in
            markers.iter().zip(&stencils).zip(slip.iter().zip(&rho_l)).zip(&scale)
        {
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

/// Fluid density interpolated at each marker, `ρ_l = Σ_x ρ(x) δ_l(x)` (fixed during a step).
fn marker_density(stencils: &[Vec<(usize, f64)>], rho: &[f64]) -> Vec<f64> {
    stencils.iter().map(|s| s.iter().map(|&(k, w)| rho[k] * w).sum()).collect()
}

/// Each body's velocity scale for the relative tolerance: the largest of its markers' desired
/// speeds and the fluid speeds `u` (before the first correction) at the nodes their stencils
/// reach. The interpolated speeds are weighted means of those, so they are covered too.
fn velocity_scale(
    markers: &[MarkerState],
    stencils: &[Vec<(usize, f64)>],
    u: &[Vec2],
    scale: &mut [f64],
) {
    for (m, st) in markers.iter().zip(stencils) {
        let near = st.iter().fold(0.0f64, |a, &(k, _)| a.max(u[k].norm()));
        scale[m.body] = scale[m.body].max(m.velocity.norm()).max(near);
    }
}

/// Records each body's largest slip and whether (and when) it met the tolerance; true when
/// every body has.
fn record_convergence(
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    slip: &[Vec2],
    speed_scale: &[f64],
    iterations: u32,
    conv: &mut [BodyConvergence],
) -> bool {
    let mut residual = vec![0.0f64; conv.len()];
    for (m, s) in markers.iter().zip(slip) {
        residual[m.body] = residual[m.body].max(s.norm());
    }
    for (b, c) in conv.iter_mut().enumerate() {
        c.residual = residual[b];
        let limit = (cfg.tolerance * speed_scale[b]).max(1e-15);
        if !c.converged && residual[b] <= limit {
            c.converged = true;
            c.iterations = iterations;
        }
    }
    conv.iter().all(|c| c.converged)
}

struct CgState {
    u: Vec<Vec2>,
    force: Vec<Vec2>,
    body_force: Vec<Vec2>,
    body_torque: Vec<f64>,
    conv: Vec<BodyConvergence>,
    speed_scale: Vec<f64>,
}

/// Interpolates `u` at every marker (a gather, parallel over markers).
fn interpolate_all(stencils: &[Vec<(usize, f64)>], u: &[Vec2]) -> Vec<Vec2> {
    let one = |st: &Vec<(usize, f64)>| st.iter().fold(Vec2::ZERO, |a, &(k, w)| a + u[k].scale(w));
    // A few thousand markers are cheaper on one thread than the cost of waking the others.
    if stencils.len() < 4096 {
        stencils.iter().map(one).collect()
    } else {
        stencils.par_iter().map(one).collect()
    }
}

/// Spreads marker values `p` (already weighted by arc length) onto the nodes, in marker
/// order.
fn spread_all(stencils: &[Vec<(usize, f64)>], p: &[Vec2], out: &mut [Vec2]) {
    out.iter_mut().for_each(|d| *d = Vec2::ZERO);
    for (st, v) in stencils.iter().zip(p) {
        for &(k, w) in st {
            out[k] = out[k] + v.scale(w);
        }
    }
}

/// Conjugate gradients for `M h = δU` (see [`Relaxation::ConjugateGradient`]); updates the
/// velocities, forces and convergence in `st`; returns the sweeps taken.
fn conjugate_gradient(
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    stencils: &[Vec<(usize, f64)>],
    rho: &[f64],
    st: &mut CgState,
) -> u32 {
    let dot = |a: &[Vec2], b: &[Vec2]| a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum::<f64>();
    let rho_l = marker_density(stencils, rho);
    let interp = interpolate_all(stencils, &st.u);
    let mut r: Vec<Vec2> = markers.iter().zip(&interp).map(|(m, ui)| m.velocity - *ui).collect();
    velocity_scale(markers, stencils, &st.u, &mut st.speed_scale);
    let mut p = r.clone();
    let mut rr = dot(&r, &r);
    let mut du = vec![Vec2::ZERO; st.u.len()];
    let mut iterations = 0;
    loop {
        let done = record_convergence(cfg, markers, &r, &st.speed_scale, iterations, &mut st.conv);
        if done || iterations >= cfg.max_iterations || rr == 0.0 {
            break;
        }
        iterations += 1;
        // q = M p: spread p, interpolate back.
        spread_all(stencils, &p, &mut du);
        let q = interpolate_all(stencils, &du);
        let pq = dot(&p, &q);
        if pq.is_nan() || pq <= 0.0 {
            break; // p in the null space of M: nothing more to correct
        }
        let alpha = rr / pq;
        for k in 0..du.len() {
            let d = du[k].scale(alpha);
            st.u[k] = st.u[k] + d;
            st.force[k] = st.force[k] + d.scale(2.0 * rho[k]);
        }
        for (l, m) in markers.iter().enumerate() {
            let fl = p[l].scale(2.0 * rho_l[l] * alpha);
            st.body_force[m.body] = st.body_force[m.body] + fl;
            st.body_torque[m.body] += (m.position - centres[m.body]).cross(fl);
            r[l] = r[l] - q[l].scale(alpha);
        }
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        rr = rr_new;
        for (pl, rl) in p.iter_mut().zip(&r) {
            *pl = *rl + pl.scale(beta);
        }
    }
    for c in st.conv.iter_mut().filter(|c| !c.converged) {
        c.iterations = iterations;
    }
    iterations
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

    fn ring(n: usize, r: f64, v: Vec2) -> Vec<MarkerState> {
        (0..n)
            .map(|l| {
                let a = 2.0 * std::f64::consts::PI * l as f64 / n as f64;
                MarkerState {
                    position: Vec2::new(32.3 + r * a.cos(), 31.8 + r * a.sin()),
                    velocity: v,
                    ds: 2.0 * std::f64::consts::PI * r / n as f64,
                    body: 0,
                }
            })
            .collect()
    }

    #[test]
    fn conjugate_gradients_converge_for_dense_markers_where_jacobi_stalls() {
        // D/h = 25 with ⌈πD/h⌉ = 79 markers (spacing 0.99 h), the default layout: 100 Jacobi
        // sweeps leave a relative slip of 7e-4, CG reaches 1e-5 in 66, and both head for the
        // same force.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let markers = ring(79, 12.5, Vec2::new(0.0, -0.005));
        let centre = [Vec2::new(32.3, 31.8)];
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        let mut cfg = ForcingConfig {
            kernel: DeltaKernel::Peskin4,
            tolerance: 1e-5,
            max_iterations: 100,
            relaxation: Relaxation::Jacobi,
        };
        let jacobi = solve(&grid, &cfg, &markers, &centre, &rest);
        assert!(!jacobi.convergence[0].converged, "{:?}", jacobi.convergence[0]);
        cfg.relaxation = Relaxation::ConjugateGradient;
        let cg = solve(&grid, &cfg, &markers, &centre, &rest);
        let c = cg.convergence[0];
        assert!(c.converged && c.iterations < 100, "{c:?}");
        assert!(c.residual <= 1e-5 * 0.005);
        // Reference: CG run to a far tighter tolerance; the Jacobi result is off by more.
        cfg.tolerance = 1e-10;
        cfg.max_iterations = 1000;
        let tight = solve(&grid, &cfg, &markers, &centre, &rest);
        let f = tight.body_force[0];
        assert!((cg.body_force[0] - f).norm() < 1e-3 * f.norm(), "{:?} vs {f:?}", cg.body_force[0]);
        assert!((jacobi.body_force[0] - f).norm() > (cg.body_force[0] - f).norm());
        // Lagrangian and Eulerian forces agree.
        let eul = cg.node_force.iter().fold(Vec2::ZERO, |a, (_, f)| a + *f);
        assert!((eul - cg.body_force[0]).norm() < 1e-10 * f.norm());
    }

    #[test]
    fn conjugate_gradients_match_the_converged_plain_iteration() {
        // 40 markers on r = 8 (spacing 1.26 h), where the Jacobi iteration converges given
        // enough sweeps: both reach the same force, CG in fewer sweeps.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let markers = ring(40, 8.0, Vec2::new(0.01, 0.004));
        let centre = [Vec2::new(32.3, 31.8)];
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        let mut cfg = ForcingConfig {
            kernel: DeltaKernel::Peskin4,
            tolerance: 1e-9,
            max_iterations: 20_000,
            relaxation: Relaxation::Jacobi,
        };
        let jacobi = solve(&grid, &cfg, &markers, &centre, &rest);
        assert!(jacobi.convergence[0].converged, "{:?}", jacobi.convergence[0]);
        cfg.relaxation = Relaxation::ConjugateGradient;
        let cg = solve(&grid, &cfg, &markers, &centre, &rest);
        assert!(cg.convergence[0].converged);
        assert!(cg.convergence[0].iterations < jacobi.convergence[0].iterations);
        let (a, b) = (jacobi.body_force[0], cg.body_force[0]);
        assert!((a - b).norm() < 1e-6 * a.norm(), "{a:?} vs {b:?}");
        assert!((jacobi.body_torque[0] - cg.body_torque[0]).abs() < 1e-6 * a.norm());
    }

    #[test]
    fn a_fixed_ring_in_the_flow_its_last_step_stopped_is_done_at_once() {
        // Regression: a fixed body's markers want no velocity, and the flow the last step's
        // forcing left at them is about the slip still to remove, while a few nodes away the
        // stream still moves. A scale of the markers' own speeds made the tolerance relative to
        // what is left, so it was unreachable and every step ran to the limit; against the
        // flow's speed near the ring, a step with nothing left to correct takes no sweep.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let markers = ring(79, 12.5, Vec2::ZERO);
        let centre = [Vec2::new(32.3, 31.8)];
        let stream = Vec2::new(0.01, 0.0);
        let cfg = ForcingConfig {
            kernel: DeltaKernel::Peskin4,
            tolerance: 1e-5,
            max_iterations: 100,
            relaxation: Relaxation::ConjugateGradient,
        };
        let first = solve(&grid, &cfg, &markers, &centre, &|_, _| (1.0, stream));
        assert!(first.convergence[0].converged, "{:?}", first.convergence[0]);
        // The flow as that step left it: the stream plus its correction, δu = f/(2ρ).
        let du: HashMap<(usize, usize), Vec2> =
            first.node_force.iter().map(|(k, f)| (*k, f.scale(0.5))).collect();
        let left =
            |x: usize, y: usize| (1.0, stream + du.get(&(x, y)).copied().unwrap_or(Vec2::ZERO));
        let second = solve(&grid, &cfg, &markers, &centre, &left);
        let c = second.convergence[0];
        assert!(c.converged && c.iterations == 0, "{c:?}");
        assert!(c.residual <= 1e-5 * stream.norm(), "{c:?}");
    }
}
