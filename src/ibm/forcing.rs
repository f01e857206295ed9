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
use crate::ibm::precondition::Preconditioner;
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
    /// 1952), preconditioned by each body's own block of the system solved exactly
    /// ([`super::precondition`]): a body whose kernels share no node with another's converges
    /// in one sweep, bodies that share nodes in a few. The same fixed point as the iterations
    /// above. The default (scenario value `cg`).
    ConjugateGradient,
    /// Conjugate gradients without the preconditioner (scenario value `plain_cg`): the same
    /// fixed point in about √κ sweeps rather than κ (κ the condition number of `M`, large when
    /// markers are dense), each sweep one interpolation and one spreading; for comparison.
    PlainConjugateGradient,
}

impl Relaxation {
    /// Whether this is one of the conjugate-gradient solves (which take the implicit update).
    pub fn is_conjugate_gradient(self) -> bool {
        matches!(self, Relaxation::ConjugateGradient | Relaxation::PlainConjugateGradient)
    }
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
    /// Each marker's correction `h_l` (velocity times arc length, lattice units; the force on
    /// the fluid is `2 ρ_l h_l`), in marker order: a start for the next step's solve (empty
    /// for the fixed-point relaxations).
    pub marker_corrections: Vec<Vec2>,
}

/// How a body's rigid velocity answers the force its markers exert within the step (lattice
/// units): the target velocity of the markers is `R_l (q̂ − m⁻¹ Σ_k R_kᵀ ρ̄ h_k)`, `q = (V, ω)`,
/// `R_l q = V + ω × (X_l − X_c)`, that is `q̂ − ½ m⁻¹ F` with `F = 2ρ Σ Rᵀ h` the step's force
/// on the fluid (the body sees the mean of two steps' forces), so a light body gives way as
/// the fluid is pushed, inside the same solve. Zero for fixed bodies and for the explicit
/// update (the seed paper's: the target is the velocity at the start of the step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mobility {
    /// `1 / m` (lattice units: mass per unit depth in `ρ₀ h²`).
    pub inv_mass: f64,
    /// `1 / J` (moment of inertia per unit depth in `ρ₀ h⁴`).
    pub inv_inertia: f64,
}

/// Runs the iteration for bodies held to their markers' velocities. `moments(x, y)` gives the
/// fluid's density and velocity before forcing at a node; `centres` the bodies' centres (for
/// torques).
pub fn solve(
    grid: &Grid,
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    moments: &(impl Fn(usize, usize) -> (f64, Vec2) + Sync),
) -> ForcingResult {
    let still = vec![Mobility::default(); centres.len()];
    solve_coupled(grid, cfg, markers, centres, &still, None, moments)
}

/// Runs the iteration with each body's velocity an unknown of the same solve, answering its
/// markers' force through `mobility` (one a body; see [`Mobility`]): the marker velocities in
/// `markers` are those of the predicted `q̂`. The system stays symmetric positive
/// (semi-)definite, `(M + R m⁻¹ ρ̄ Rᵀ) h = R q̂ − D u*`, so conjugate gradients solve it as
/// they solve `M h = δU`: the implicit particle–fluid momentum exchange that keeps light and
/// neutrally buoyant bodies stable (the strong coupling of Tschisgale, Kempe & Fröhlich 2018,
/// J. Comput. Phys. 339; here inside the multi-direct forcing solve rather than by their
/// fluid-layer estimate). Only the conjugate-gradient relaxations take a nonzero mobility; the
/// other relaxations ignore it. `start`, when it holds one value a marker, is where conjugate
/// gradients begin (a previous step's [`ForcingResult::marker_corrections`]; it costs one
/// interpolation and spreading more, and saves the sweeps that would rebuild it from zero);
/// the fixed point does not depend on it.
///
/// Bodies whose kernels reach no common node do not interact within the step: the system is
/// block diagonal, one block per cluster of bodies linked by shared nodes, and each block is
/// solved on its own, the blocks in parallel (each to its own tolerance, so a cluster that
/// converges early stops sweeping). One cluster is the whole system, solved as such. The
/// clusters and their order depend only on the markers, so the result does not depend on the
/// thread count.
pub fn solve_coupled(
    grid: &Grid,
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    mobility: &[Mobility],
    start: Option<&[Vec2]>,
    moments: &(impl Fn(usize, usize) -> (f64, Vec2) + Sync),
) -> ForcingResult {
    let clusters = clusters(grid, cfg.kernel, markers, centres.len());
    if clusters.len() <= 1 {
        return solve_system(grid, cfg, markers, centres, mobility, start, moments);
    }
    let start = start.filter(|s| s.len() == markers.len());
    // Each body's markers, and its index within its cluster.
    let mut of_body: Vec<Vec<usize>> = vec![Vec::new(); centres.len()];
    for (l, m) in markers.iter().enumerate() {
        of_body[m.body].push(l);
    }
    let mut local = vec![0usize; centres.len()];
    for bodies in &clusters {
        for (k, &b) in bodies.iter().enumerate() {
            local[b] = k;
        }
    }
    // Each cluster's markers (their bodies renumbered from zero), body by body.
    let picked: Vec<Vec<usize>> = clusters
        .iter()
        .map(|bodies| bodies.iter().flat_map(|&b| of_body[b].iter().copied()).collect())
        .collect();
    let parts: Vec<ForcingResult> = clusters
        .par_iter()
        .zip(&picked)
        .map(|(bodies, picked)| {
            let ms: Vec<MarkerState> = picked
                .iter()
                .map(|&l| MarkerState { body: local[markers[l].body], ..markers[l] })
                .collect();
            let cs: Vec<Vec2> = bodies.iter().map(|&b| centres[b]).collect();
            let mob: Vec<Mobility> = bodies.iter().map(|&b| mobility[b]).collect();
            let st: Option<Vec<Vec2>> = start.map(|s| picked.iter().map(|&l| s[l]).collect());
            solve_system(grid, cfg, &ms, &cs, &mob, st.as_deref(), moments)
        })
        .collect();
    let n_bodies = centres.len();
    let mut out = ForcingResult {
        body_force: vec![Vec2::ZERO; n_bodies],
        body_torque: vec![0.0; n_bodies],
        convergence: vec![BodyConvergence::default(); n_bodies],
        ..ForcingResult::default()
    };
    let mut corrections = vec![Vec2::ZERO; markers.len()];
    let mut any_corrections = false;
    for ((bodies, part), picked) in clusters.iter().zip(parts).zip(&picked) {
        out.node_force.extend(part.node_force);
        out.iterations = out.iterations.max(part.iterations);
        for (k, &b) in bodies.iter().enumerate() {
            out.body_force[b] = part.body_force[k];
            out.body_torque[b] = part.body_torque[k];
            out.convergence[b] = part.convergence[k];
        }
        if !part.marker_corrections.is_empty() {
            any_corrections = true;
            for (&l, c) in picked.iter().zip(part.marker_corrections) {
                corrections[l] = c;
            }
        }
    }
    if any_corrections {
        out.marker_corrections = corrections;
    }
    out
}

/// The bodies in clusters that share no kernel node with one another, each cluster's bodies in
/// increasing order and the clusters by their first body. Two bodies are joined when the boxes
/// of nodes their markers' kernels reach overlap (on a periodic axis, overlap across it too):
/// a box holds every node a body touches, so bodies in different clusters touch none in
/// common.
fn clusters(
    grid: &Grid,
    kernel: DeltaKernel,
    markers: &[MarkerState],
    n_bodies: usize,
) -> Vec<Vec<usize>> {
    if n_bodies <= 1 {
        return vec![(0..n_bodies).collect()];
    }
    let (lo, hi) = node_boxes(kernel, markers, n_bodies, |m| m.body);
    let len = [grid.nx as i64, grid.ny as i64];
    let overlap = |a: usize, b: usize| {
        (0..2).all(|ax| {
            let shifts: &[i64] = if grid.periodic[ax] { &[-1, 0, 1] } else { &[0] };
            // A box as long as the period touches everything along it.
            let whole = grid.periodic[ax]
                && (hi[a][ax] - lo[a][ax] >= len[ax] || hi[b][ax] - lo[b][ax] >= len[ax]);
            whole
                || shifts.iter().any(|k| {
                    lo[a][ax] < hi[b][ax] + k * len[ax] && lo[b][ax] + k * len[ax] < hi[a][ax]
                })
        })
    };
    // Union–find over the pairs whose boxes share a bin (a bin is as wide as the widest box,
    // so overlapping boxes start in neighbouring bins).
    let has = |b: usize| lo[b][0] <= hi[b][0];
    let size = (0..n_bodies)
        .filter(|&b| has(b))
        .map(|b| (hi[b][0] - lo[b][0]).max(hi[b][1] - lo[b][1]))
        .max()
        .unwrap_or(1)
        .max(1);
    let bins = [(len[0] + size - 1) / size, (len[1] + size - 1) / size];
    let bin_of = |b: usize, ax: usize| lo[b][ax].div_euclid(size);
    let mut table: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for b in (0..n_bodies).filter(|&b| has(b)) {
        let key = |ax: usize| {
            let k = bin_of(b, ax);
            if grid.periodic[ax] { k.rem_euclid(bins[ax].max(1)) } else { k }
        };
        table.entry((key(0), key(1))).or_default().push(b);
    }
    let mut parent: Vec<usize> = (0..n_bodies).collect();
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let few_bins = (0..2).any(|ax| grid.periodic[ax] && bins[ax] < 3);
    for a in (0..n_bodies).filter(|&b| has(b)) {
        let mut near = Vec::new();
        if few_bins {
            near.extend((0..n_bodies).filter(|&b| has(b) && b > a));
        } else {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let key = |ax: usize, d: i64| {
                        let k = bin_of(a, ax) + d;
                        if grid.periodic[ax] { k.rem_euclid(bins[ax].max(1)) } else { k }
                    };
                    if let Some(list) = table.get(&(key(0, dx), key(1, dy))) {
                        near.extend(list.iter().copied().filter(|&b| b > a));
                    }
                }
            }
        }
        for b in near {
            if overlap(a, b) {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; n_bodies];
    for b in 0..n_bodies {
        let r = find(&mut parent, b);
        if slot[r] == usize::MAX {
            slot[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[slot[r]].push(b);
    }
    groups
}

/// A hasher for node coordinates: a multiply and a rotate a word (after the Fx hash of the
/// Rust compiler). The map's iteration order is never used, only its look-ups, so the hash
/// cannot change a result; the keys are lattice nodes, not input anyone can choose.
#[derive(Clone, Copy, Default)]
struct NodeHash;

impl std::hash::BuildHasher for NodeHash {
    type Hasher = NodeHasher;
    fn build_hasher(&self) -> NodeHasher {
        NodeHasher(0)
    }
}

struct NodeHasher(u64);

impl std::hash::Hasher for NodeHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// [`solve_coupled`] on one system, whatever its bodies' links.
/// The boxes `[lo, hi)` of nodes, per axis in unwrapped node indices, that the kernels of the
/// markers of each of `n` groups reach (`group` names a marker's; empty boxes have `lo > hi`).
fn node_boxes(
    kernel: DeltaKernel,
    markers: &[MarkerState],
    n: usize,
    group: impl Fn(&MarkerState) -> usize,
) -> (Vec<[i64; 2]>, Vec<[i64; 2]>) {
    let w = kernel.width() as i64;
    let mut lo = vec![[i64::MAX; 2]; n];
    let mut hi = vec![[i64::MIN; 2]; n];
    for m in markers {
        let (g, p) = (group(m), m.position);
        let first = [kernel.stencil(p.x - 0.5).0, kernel.stencil(p.y - 0.5).0];
        for a in 0..2 {
            lo[g][a] = lo[g][a].min(first[a]);
            hi[g][a] = hi[g][a].max(first[a] + w);
        }
    }
    (lo, hi)
}

/// Where each node the markers reach sits in the solve's compact node list: a table over the
/// box of nodes the markers' kernels span when it is shorter than a periodic side (a cluster of
/// disks), else a hash map.
enum NodeIndex {
    Table { lo: [i64; 2], width: [i64; 2], len: [i64; 2], slots: Vec<usize> },
    Hash(HashMap<(usize, usize), usize, NodeHash>),
}

impl NodeIndex {
    fn new(grid: &Grid, kernel: DeltaKernel, markers: &[MarkerState]) -> Self {
        let (lo, hi) = node_boxes(kernel, markers, 1, |_| 0);
        let (lo, hi) = (lo[0], hi[0]);
        let len = [grid.nx as i64, grid.ny as i64];
        let width = [hi[0] - lo[0], hi[1] - lo[1]];
        // About eight distinct nodes a marker when markers are a cell apart (a 4 × 4 stencil).
        let hashed =
            || NodeIndex::Hash(HashMap::with_capacity_and_hasher(8 * markers.len(), NodeHash));
        if markers.is_empty() || (0..2).any(|a| width[a] >= len[a]) {
            return hashed();
        }
        match usize::try_from(width[0] * width[1]) {
            Ok(cells) if cells <= 64 * (16 * markers.len()).max(256) => {
                NodeIndex::Table { lo, width, len, slots: vec![usize::MAX; cells] }
            }
            _ => hashed(),
        }
    }

    /// The index of node `(x, y)` (wrapped, as the kernels give it) in `nodes`, appended there
    /// on its first visit.
    fn slot(&mut self, x: usize, y: usize, nodes: &mut Vec<(usize, usize)>) -> usize {
        let mut push = || {
            nodes.push((x, y));
            nodes.len() - 1
        };
        match self {
            NodeIndex::Table { lo, width, len, slots } => {
                // A node's distance from the box's low corner along a side it may wrap across
                // (the division only for a box that does).
                let wrap = |d: i64, n: i64| if (0..n).contains(&d) { d } else { d.rem_euclid(n) };
                let dx = wrap(x as i64 - lo[0], len[0]);
                let dy = wrap(y as i64 - lo[1], len[1]);
                debug_assert!(dx < width[0] && dy < width[1], "node outside the markers' box");
                let k = (dy * width[0] + dx) as usize;
                if slots[k] == usize::MAX {
                    slots[k] = push();
                }
                slots[k]
            }
            NodeIndex::Hash(map) => *map.entry((x, y)).or_insert_with(push),
        }
    }
}

fn solve_system(
    grid: &Grid,
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    mobility: &[Mobility],
    start: Option<&[Vec2]>,
    moments: &(impl Fn(usize, usize) -> (f64, Vec2) + Sync),
) -> ForcingResult {
    let n_bodies = centres.len();
    // Compact node list (in the order the markers first reach the nodes) and stencils.
    let mut index = NodeIndex::new(grid, cfg.kernel, markers);
    let mut nodes: Vec<(usize, usize)> = Vec::with_capacity(8 * markers.len());
    let mut stencils: Vec<Vec<(usize, f64)>> = Vec::with_capacity(markers.len());
    for m in markers {
        let mut st = Vec::with_capacity(16);
        grid.for_each_node(cfg.kernel, m.position, |x, y, w| {
            st.push((index.slot(x, y, &mut nodes), w));
        });
        stencils.push(st);
    }
    // A disk's few hundred nodes are cheaper on the thread that solves its cluster.
    let state: Vec<(f64, Vec2)> = if nodes.len() < 4096 {
        nodes.iter().map(|&(x, y)| moments(x, y)).collect()
    } else {
        nodes.par_iter().map(|&(x, y)| moments(x, y)).collect()
    };
    let rho: Vec<f64> = state.iter().map(|s| s.0).collect();
    let mut u: Vec<Vec2> = state.iter().map(|s| s.1).collect();
    let mut force = vec![Vec2::ZERO; nodes.len()];
    let mut body_force = vec![Vec2::ZERO; n_bodies];
    let mut body_torque = vec![0.0; n_bodies];
    let mut conv = vec![BodyConvergence::default(); n_bodies];
    let mut iterations = 0;
    let mut du = vec![Vec2::ZERO; nodes.len()];
    let mut speed_scale = vec![0.0f64; n_bodies];
    if cfg.relaxation.is_conjugate_gradient() {
        let h = vec![Vec2::ZERO; markers.len()];
        let mut st = CgState { u, force, body_force, body_torque, conv, speed_scale, h };
        let start = start.filter(|s| s.len() == markers.len());
        let iterations =
            conjugate_gradient(cfg, markers, centres, mobility, start, &stencils, &rho, &mut st);
        return ForcingResult {
            node_force: nodes.into_iter().zip(st.force).collect(),
            body_force: st.body_force,
            body_torque: st.body_torque,
            convergence: st.conv,
            iterations,
            marker_corrections: st.h,
        };
    }
    // Row sums of A = D E for the Jacobi scaling.
    let scale: Vec<f64> = match cfg.relaxation {
        Relaxation::None | Relaxation::ConjugateGradient | Relaxation::PlainConjugateGradient => {
            vec![1.0; markers.len()]
        }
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
        marker_corrections: Vec::new(),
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
    // Squared speeds compared, one root a body (a root a node was a fifth of a solve).
    let sq = |v: Vec2| v.x * v.x + v.y * v.y;
    let mut s2 = vec![0.0f64; scale.len()];
    for (m, st) in markers.iter().zip(stencils) {
        let near = st.iter().fold(0.0f64, |a, &(k, _)| a.max(sq(u[k])));
        s2[m.body] = s2[m.body].max(sq(m.velocity)).max(near);
    }
    for (s, q) in scale.iter_mut().zip(s2) {
        *s = s.max(q.sqrt());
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
        residual[m.body] = residual[m.body].max(s.x * s.x + s.y * s.y);
    }
    for (b, c) in conv.iter_mut().enumerate() {
        c.residual = residual[b].sqrt();
        let limit = (cfg.tolerance * speed_scale[b]).max(1e-15);
        if !c.converged && c.residual <= limit {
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
    /// The markers' corrections so far.
    h: Vec<Vec2>,
}

impl CgState {
    /// Applies the corrections `alpha p` (spread onto the nodes as `du = E p`): the nodes'
    /// velocities and forces, the bodies' forces and torques (levers `arm`), the markers'
    /// corrections.
    #[allow(clippy::too_many_arguments)] // the layouts the update touches, each its own slice
    fn apply(
        &mut self,
        markers: &[MarkerState],
        arm: &[Vec2],
        rho: &[f64],
        rho_l: &[f64],
        du: &[Vec2],
        p: &[Vec2],
        alpha: f64,
    ) {
        for k in 0..du.len() {
            let d = du[k].scale(alpha);
            self.u[k] = self.u[k] + d;
            self.force[k] = self.force[k] + d.scale(2.0 * rho[k]);
        }
        for (l, m) in markers.iter().enumerate() {
            let fl = p[l].scale(2.0 * rho_l[l] * alpha);
            self.body_force[m.body] = self.body_force[m.body] + fl;
            self.body_torque[m.body] += arm[l].cross(fl);
            self.h[l] = self.h[l] + p[l].scale(alpha);
        }
    }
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
#[allow(clippy::too_many_arguments)] // the solve's inputs, each a slice of its own layout
fn conjugate_gradient(
    cfg: &ForcingConfig,
    markers: &[MarkerState],
    centres: &[Vec2],
    mobility: &[Mobility],
    start: Option<&[Vec2]>,
    stencils: &[Vec<(usize, f64)>],
    rho: &[f64],
    st: &mut CgState,
) -> u32 {
    let dot = |a: &[Vec2], b: &[Vec2]| a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum::<f64>();
    let rho_l = marker_density(stencils, rho);
    let coupled = mobility.iter().any(|m| m.inv_mass != 0.0 || m.inv_inertia != 0.0);
    // Each body's mean marker density, the weight of its rigid-mode term (one weight a body
    // keeps the operator symmetric).
    let mut rho_body = vec![(0.0, 0usize); centres.len()];
    for (m, r) in markers.iter().zip(&rho_l) {
        rho_body[m.body].0 += r;
        rho_body[m.body].1 += 1;
    }
    let rho_body: Vec<f64> =
        rho_body.iter().map(|&(s, n)| if n > 0 { s / n as f64 } else { 1.0 }).collect();
    let arm: Vec<Vec2> = markers.iter().map(|m| m.position - centres[m.body]).collect();
    velocity_scale(markers, stencils, &st.u, &mut st.speed_scale);
    let mut du = vec![Vec2::ZERO; st.u.len()];
    // The start: its corrections applied as one step of the iteration would apply them.
    let mut answer = vec![Vec2::ZERO; markers.len()];
    if let Some(h0) = start {
        spread_all(stencils, h0, &mut du);
        st.apply(markers, &arm, rho, &rho_l, &du, h0, 1.0);
        if coupled {
            rigid_response(markers, &arm, mobility, &rho_body, h0, &mut answer);
        }
    }
    let interp = interpolate_all(stencils, &st.u);
    let mut r: Vec<Vec2> = markers
        .iter()
        .zip(&interp)
        .zip(&answer)
        .map(|((m, ui), a)| m.velocity - *ui - *a)
        .collect();
    // Preconditioned (the default): `z = P⁻¹ r` with each body's block solved exactly; plain,
    // `z = r`. The residual that decides convergence is the slip `r` either way.
    let pre = (cfg.relaxation == Relaxation::ConjugateGradient).then(|| {
        let refs: Vec<&[(usize, f64)]> = stencils.iter().map(Vec::as_slice).collect();
        let bodies: Vec<usize> = markers.iter().map(|m| m.body).collect();
        // Zero for every body when none is coupled (then every mobility is zero).
        let mob: Vec<(f64, f64)> = mobility
            .iter()
            .zip(&rho_body)
            .map(|(m, r)| (m.inv_mass * r, m.inv_inertia * r))
            .collect();
        Preconditioner::new(&refs, st.u.len(), &bodies, &arm, &mob)
    });
    let mut z = r.clone();
    if let Some(pre) = &pre {
        pre.apply(&r, &mut z);
    }
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut iterations = 0;
    loop {
        let done = record_convergence(cfg, markers, &r, &st.speed_scale, iterations, &mut st.conv);
        if done || iterations >= cfg.max_iterations || rz.is_nan() || rz <= 0.0 {
            break;
        }
        iterations += 1;
        // q = M p: spread p, interpolate back.
        spread_all(stencils, &p, &mut du);
        let mut q = interpolate_all(stencils, &du);
        if coupled {
            rigid_response(markers, &arm, mobility, &rho_body, &p, &mut q);
        }
        let pq = dot(&p, &q);
        if pq.is_nan() || pq <= 0.0 {
            break; // p in the null space of M: nothing more to correct
        }
        let alpha = rz / pq;
        st.apply(markers, &arm, rho, &rho_l, &du, &p, alpha);
        for (rl, ql) in r.iter_mut().zip(&q) {
            *rl = *rl - ql.scale(alpha);
        }
        match &pre {
            Some(pre) => pre.apply(&r, &mut z),
            None => z.copy_from_slice(&r),
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for (pl, zl) in p.iter_mut().zip(&z) {
            *pl = *zl + pl.scale(beta);
        }
    }
    for c in st.conv.iter_mut().filter(|c| !c.converged) {
        c.iterations = iterations;
    }
    iterations
}

/// Adds the bodies' rigid answer to the marker values `p` onto `q`: `q_l += R_l m⁻¹ ρ̄ Σ_k
/// R_kᵀ p_k` over the markers `k` of `l`'s body, `Rᵀ p = (Σ p, Σ (X − X_c) × p)`.
fn rigid_response(
    markers: &[MarkerState],
    arm: &[Vec2],
    mobility: &[Mobility],
    rho_body: &[f64],
    p: &[Vec2],
    q: &mut [Vec2],
) {
    let mut sum = vec![(Vec2::ZERO, 0.0f64); mobility.len()];
    for ((m, r), pl) in markers.iter().zip(arm).zip(p) {
        let s = &mut sum[m.body];
        s.0 = s.0 + *pl;
        s.1 += r.cross(*pl);
    }
    for ((m, r), ql) in markers.iter().zip(arm).zip(q.iter_mut()) {
        let (b, mob) = (m.body, mobility[m.body]);
        let v = sum[b].0.scale(mob.inv_mass * rho_body[b]);
        let w = sum[b].1 * mob.inv_inertia * rho_body[b];
        *ql = *ql + v + Vec2::new(-w * r.y, w * r.x);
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
        assert!(out.convergence[0].residual < 1e-5, "{:?}", out.convergence[0]);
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
        // sweeps leave a relative slip of 7e-4, plain CG reaches 1e-5 in 66, and both head for
        // the same force.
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
        cfg.relaxation = Relaxation::PlainConjugateGradient;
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

    /// Conjugate gradients with the Peskin kernel.
    fn cg(tolerance: f64, max_iterations: u32) -> ForcingConfig {
        let relaxation = Relaxation::ConjugateGradient;
        ForcingConfig { kernel: DeltaKernel::Peskin4, tolerance, max_iterations, relaxation }
    }

    #[test]
    fn a_free_ring_gives_way_as_its_mobility_says_and_the_solve_still_meets_it() {
        // A ring predicted to move at q̂ = (0.01, 0) with spin 0.002, in fluid at rest, with the
        // mobility of a light disk: the solution's force must slow the body exactly as its
        // mobility says (q = q̂ − m⁻¹ ρ̄ Rᵀ h, the force on the fluid 2ρ Rᵀ h), and the fluid at
        // the markers must move with that q, not with q̂.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let (r, n) = (8.0, 51);
        let centre = Vec2::new(32.3, 31.8);
        let (v, w) = (Vec2::new(0.01, 0.0), 0.002);
        let markers: Vec<MarkerState> = ring(n, r, Vec2::ZERO)
            .into_iter()
            .map(|m| {
                let a = m.position - centre;
                MarkerState { velocity: v + Vec2::new(-w * a.y, w * a.x), ..m }
            })
            .collect();
        let cfg = cg(1e-9, 1000);
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        // A disk of ρ_s/ρ_f = 0.1 in lattice units: m = 0.1 π r², J = m r²/2.
        let m = 0.1 * std::f64::consts::PI * r * r;
        let mob = [Mobility { inv_mass: 1.0 / m, inv_inertia: 2.0 / (m * r * r) }];
        let out = solve_coupled(&grid, &cfg, &markers, &[centre], &mob, None, &rest);
        assert!(out.convergence[0].converged, "{:?}", out.convergence[0]);
        let q_v = v - out.body_force[0].scale(0.5 * mob[0].inv_mass);
        let q_w = w - 0.5 * out.body_torque[0] * mob[0].inv_inertia;
        // The body gave way (a light disk pushing still fluid is slowed, not held at q̂).
        assert!(q_v.x > 0.0 && q_v.x < 0.9 * v.x, "{q_v:?}");
        assert!(q_w > 0.0 && q_w < 0.9 * w, "{q_w}");
        // The corrected fluid at each marker moves with the body's final rigid velocity.
        let du: HashMap<(usize, usize), Vec2> =
            out.node_force.iter().map(|(k, f)| (*k, f.scale(0.5))).collect();
        for m in &markers {
            let mut u = Vec2::ZERO;
            grid.for_each_node(cfg.kernel, m.position, |x, y, wt| {
                u = u + du.get(&(x, y)).copied().unwrap_or(Vec2::ZERO).scale(wt);
            });
            let a = m.position - centre;
            let target = q_v + Vec2::new(-q_w * a.y, q_w * a.x);
            assert!((u - target).norm() < 1e-7, "{u:?} vs {target:?}");
        }
        // Without mobility the same solve holds the ring at q̂ and needs a larger force.
        let held = solve(&grid, &cfg, &markers, &[centre], &rest);
        assert!(held.body_force[0].x > out.body_force[0].x);
    }

    #[test]
    fn a_start_from_a_previous_solution_reaches_the_same_force_in_fewer_sweeps() {
        // The ring of the dense-marker case, solved once; a second solve started from the
        // first one's corrections, with the fluid as the first left it minus its correction
        // (the same problem), must land on the same force and take almost no sweep.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let markers = ring(79, 12.5, Vec2::new(0.0, -0.005));
        let centre = [Vec2::new(32.3, 31.8)];
        let rest = |_: usize, _: usize| (1.0, Vec2::new(0.001, 0.0));
        // Plain conjugate gradients: the preconditioned ones meet a lone ring in one sweep cold.
        let cfg = ForcingConfig { relaxation: Relaxation::PlainConjugateGradient, ..cg(1e-5, 100) };
        let still = [Mobility::default()];
        let cold = solve_coupled(&grid, &cfg, &markers, &centre, &still, None, &rest);
        let start = Some(cold.marker_corrections.as_slice());
        let warm = solve_coupled(&grid, &cfg, &markers, &centre, &still, start, &rest);
        assert!(cold.convergence[0].converged && warm.convergence[0].converged);
        assert!(
            warm.iterations <= 1 && cold.iterations > 10,
            "{} {}",
            warm.iterations,
            cold.iterations
        );
        let (a, b) = (cold.body_force[0], warm.body_force[0]);
        assert!((a - b).norm() < 1e-4 * a.norm(), "{a:?} vs {b:?}");
        // Corrections and force agree: F = 2ρ Σ h at uniform density.
        let sum = cold.marker_corrections.iter().fold(Vec2::ZERO, |s, h| s + *h);
        assert!((sum.scale(2.0) - a).norm() < 1e-12 * a.norm());
    }

    /// A ring of `n` markers of radius `r` about `c` moving with `v`, owned by `body`.
    fn ring_at(c: Vec2, n: usize, r: f64, v: Vec2, body: usize) -> Vec<MarkerState> {
        ring(n, r, v)
            .into_iter()
            .map(|m| {
                let off = m.position - Vec2::new(32.3, 31.8);
                MarkerState { position: c + off, body, ..m }
            })
            .collect()
    }

    #[test]
    fn a_lone_body_is_solved_in_one_preconditioned_sweep_with_the_plain_solves_force() {
        // The dense ring (79 markers, D/h = 25) in a shear flow, fixed and free (ρ_s/ρ_f = 0.1):
        // its own block is the whole system, so the preconditioned solve meets a tolerance of
        // 1e-10 in one sweep, where plain conjugate gradients take dozens, and both land on the
        // same force and torque.
        let grid = Grid { nx: 64, ny: 64, periodic: [true, true] };
        let centre = Vec2::new(32.3, 31.8);
        let markers = ring(79, 12.5, Vec2::new(0.002, -0.005));
        let shear = |_: usize, y: usize| (1.0, Vec2::new(1e-4 * (y as f64 - 32.0), 0.0));
        let m = 0.1 * std::f64::consts::PI * 12.5 * 12.5;
        let free = Mobility { inv_mass: 1.0 / m, inv_inertia: 2.0 / (m * 12.5 * 12.5) };
        for mob in [Mobility::default(), free] {
            let mut cfg = cg(1e-10, 2000);
            let pre = solve_coupled(&grid, &cfg, &markers, &[centre], &[mob], None, &shear);
            cfg.relaxation = Relaxation::PlainConjugateGradient;
            let plain = solve_coupled(&grid, &cfg, &markers, &[centre], &[mob], None, &shear);
            let (a, b) = (pre.convergence[0], plain.convergence[0]);
            assert!(a.converged && a.iterations == 1, "{a:?}");
            assert!(b.converged && b.iterations > 20, "{b:?}");
            let (f, g) = (pre.body_force[0], plain.body_force[0]);
            assert!((f - g).norm() < 1e-7 * g.norm(), "{f:?} vs {g:?}");
            let (t, u) = (pre.body_torque[0], plain.body_torque[0]);
            assert!((t - u).abs() < 1e-7 * g.norm() * 12.5, "{t} vs {u}");
        }
    }

    #[test]
    fn bodies_that_share_nodes_converge_in_a_few_preconditioned_sweeps() {
        // Two free rings 1.5 cells apart at the gap (their kernels share nodes: one cluster),
        // moving towards each other: block Jacobi leaves their coupling to the outer iteration,
        // which converges to 1e-10 in under twenty sweeps, less than half the plain solve's, to
        // the plain solve's forces.
        let grid = Grid { nx: 96, ny: 64, periodic: [true, true] };
        let (r, n) = (8.0, 51);
        let (c0, c1) = (Vec2::new(30.2, 31.7), Vec2::new(47.7, 32.1));
        let mut markers = ring_at(c0, n, r, Vec2::new(0.004, 0.0), 0);
        markers.extend(ring_at(c1, n, r, Vec2::new(-0.004, 0.001), 1));
        let rest = |_: usize, _: usize| (1.0, Vec2::ZERO);
        let m = 0.5 * std::f64::consts::PI * r * r;
        let mob = [Mobility { inv_mass: 1.0 / m, inv_inertia: 2.0 / (m * r * r) }; 2];
        assert_eq!(clusters(&grid, DeltaKernel::Peskin4, &markers, 2).len(), 1);
        let mut cfg = cg(1e-10, 2000);
        let pre = solve_coupled(&grid, &cfg, &markers, &[c0, c1], &mob, None, &rest);
        cfg.relaxation = Relaxation::PlainConjugateGradient;
        let plain = solve_coupled(&grid, &cfg, &markers, &[c0, c1], &mob, None, &rest);
        assert!(pre.convergence.iter().all(|c| c.converged), "{:?}", pre.convergence);
        let (a, b) = (pre.iterations, plain.iterations);
        assert!(a > 1 && a <= 20 && b > 2 * a, "{a} preconditioned sweeps against {b} plain");
        for b in 0..2 {
            let (f, g) = (pre.body_force[b], plain.body_force[b]);
            assert!((f - g).norm() < 1e-7 * g.norm(), "body {b}: {f:?} vs {g:?}");
        }
    }

    #[test]
    fn bodies_that_share_no_node_are_solved_apart_exactly_as_alone() {
        // Four rings in a shear flow on a box periodic in x: two touching (their kernels share
        // nodes: one cluster), one far, one across the periodic side from the first pair's
        // neighbour (its kernel wraps onto the same columns: joined to it). The clustered solve
        // gives each lone ring exactly (bit for bit) what solving it alone gives; the pair and
        // the wrapped ring are solved as the systems they are.
        let grid = Grid { nx: 96, ny: 64, periodic: [true, false] };
        let cfg = cg(1e-9, 1000);
        let flow = |x: usize, y: usize| (1.0 + 1e-3 * x as f64, Vec2::new(0.002 * y as f64, 0.0));
        let centres = [
            Vec2::new(20.0, 22.0),
            Vec2::new(37.5, 22.0),
            Vec2::new(60.0, 20.0),
            Vec2::new(90.5, 48.0),
        ];
        let mut markers = Vec::new();
        let velocity = [Vec2::new(0.01, 0.0), Vec2::ZERO, Vec2::new(0.0, -0.01), Vec2::ZERO];
        for (b, (&c, &v)) in centres.iter().zip(&velocity).enumerate() {
            markers.extend(ring_at(c, 51, 8.0, v, b));
        }
        // A fifth body whose ring, 8 cells from x = 0, wraps near the fourth (at x = 90.5 + 8).
        let wrapped = Vec2::new(9.0, 48.0);
        markers.extend(ring_at(wrapped, 51, 8.0, Vec2::ZERO, 4));
        let all_centres = [centres[0], centres[1], centres[2], centres[3], wrapped];
        let groups = clusters(&grid, cfg.kernel, &markers, 5);
        assert_eq!(groups, vec![vec![0, 1], vec![2], vec![3, 4]]);
        let mob = [Mobility::default(); 5];
        let out = solve_coupled(&grid, &cfg, &markers, &all_centres, &mob, None, &flow);
        let alone: Vec<MarkerState> = ring_at(centres[2], 51, 8.0, velocity[2], 0);
        let single = solve_coupled(&grid, &cfg, &alone, &[centres[2]], &mob[..1], None, &flow);
        assert_eq!(out.body_force[2], single.body_force[0]);
        assert_eq!(out.body_torque[2], single.body_torque[0]);
        assert_eq!(out.convergence[2], single.convergence[0]);
        // The pair, solved as one system, is what the clustered solve gives for it.
        let pair: Vec<MarkerState> = markers.iter().copied().filter(|m| m.body < 2).collect();
        let both = solve_system(&grid, &cfg, &pair, &centres[..2], &mob[..2], None, &flow);
        for b in 0..2 {
            assert_eq!(out.body_force[b], both.body_force[b]);
        }
        // Every body's markers meet the tolerance, and the corrections come back in marker
        // order: a start from them is already converged.
        assert!(out.convergence.iter().all(|c| c.converged));
        let again = solve_coupled(
            &grid,
            &cfg,
            &markers,
            &all_centres,
            &mob,
            Some(&out.marker_corrections),
            &flow,
        );
        assert!(again.iterations <= 1, "restart took {} sweeps", again.iterations);
        // No node is forced by two clusters.
        let mut seen = std::collections::HashSet::new();
        assert!(out.node_force.iter().all(|(k, _)| seen.insert(*k)));
    }
}
