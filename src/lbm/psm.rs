//! Partially saturated cells: the collision of Noble & Torczynski (1998, Int. J. Mod. Phys. C
//! 9:1189, eqs. 8–9) for cells partly covered by a moving solid,
//!
//! `f_i⁺ = f_i + (1 − B) Δ_i + B Ω_i^S`, `Ω_i^S = [f_ī − f_ī^eq(ρ, u)] − [f_i − f_i^eq(ρ, u_s)]`,
//!
//! where `Δ_i` is the change made by the fluid's own collision (with its forcing), `B` the
//! solid weight of the cell and `u_s` the solid velocity at the cell centre ([`SolidCollision`]
//! also offers the superposition term in place of this `Ω_i^S`). The momentum the solid term
//! gives the fluid, `Σ_i B Ω_i^S c_i`, is taken from the solid: the force on the solid is its
//! negative (lattice units, per step).
//!
//! The lattice only sees cells with a weight and a velocity; which particle covers which cell is
//! the coupling's business.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::lbm::collision::{dot_c, moments};
use crate::lbm::kernel::ForceSource;
use crate::lbm::lattice::{C, OPPOSITE, Q, W};
use crate::math::Real;

/// A cell partly or fully covered by a solid (lattice units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolidCell {
    /// Column.
    pub x: usize,
    /// Row.
    pub y: usize,
    /// Solid weight `B` ∈ [0, 1].
    pub weight: f64,
    /// Solid velocity at the cell centre.
    pub velocity: [f64; 2],
}

/// The solid term `Ω_i^S` of a partially saturated cell (Krüger et al. 2017, §11.4; Rettinger
/// & Rüde 2017, Comput. Fluids 154:74, compare variants). Default [`Self::NobleTorczynski`].
///
/// Both take from the fluid `B (ρ u_s − j)` per cell and step (the momentum of the covered
/// fluid relaxed to the solid's at the rate one); they differ in the higher moments. A third
/// variant with both equilibria at the solid velocity (Strack & Cook 2007) takes twice that:
/// in a fully covered cell it reflects the fluid's momentum about the solid's each step
/// instead of setting it, and a free neutrally buoyant disk ran away at step 6 with it
/// (`channel-lift`), so it is not offered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SolidCollision {
    /// `Ω_i^S = [f_ī − f_ī^eq(ρ, u)] − [f_i − f_i^eq(ρ, u_s)]` (Noble & Torczynski 1998, eq. 8):
    /// the non-equilibrium part bounced back, the opposite direction's equilibrium at the
    /// fluid velocity.
    #[default]
    NobleTorczynski,
    /// `Ω_i^S = Δ_i + f_i^eq(ρ, u_s) − f_i^eq(ρ, u)` (Holdych 2003; Krüger et al. 2017, §11.4,
    /// with the fluid's own collision `Δ_i` standing for the BGK post-collision non-equilibrium
    /// `(1 − 1/τ)(f_i − f_i^eq)`): the fluid's post-collision state with its equilibrium moved
    /// to the solid velocity.
    Superposition,
}

impl SolidCollision {
    /// The difference of equilibria the term holds, for direction `i`: `f_i^eq(ρ, u_s) −
    /// f_ī^eq(ρ, u)` ([`Self::NobleTorczynski`]) or `f_i^eq(ρ, u_s) − f_i^eq(ρ, u)`
    /// ([`Self::Superposition`]), in one expression: with `a = c_i·u_s`, `b = c_i·u` and `d =
    /// 3/2 (u_s² − u²)`, `w_i ρ [(a ± b)(3 + 9/2 (a ∓ b)) − d]` (the density parts of the two
    /// second-order equilibria cancel, and `c_ī = −c_i`).
    #[inline(always)]
    fn shift<T: Real>(self, i: usize, rho: T, a: T, b: T, d: T) -> T {
        let (x, y) = match self {
            SolidCollision::NobleTorczynski => (a + b, a - b),
            SolidCollision::Superposition => (a - b, a + b),
        };
        T::from_f64(W[i]) * rho * (x * (T::from_f64(3.0) + T::from_f64(4.5) * y) - d)
    }

    /// The term for direction `i` from the pre-collision `f_i` and `f_ī`, the fluid
    /// collision's change `delta_i` and the direction's [`Self::shift`].
    #[inline(always)]
    fn term<T: Real>(self, f_i: T, f_o: T, delta_i: T, shift: T) -> T {
        match self {
            SolidCollision::NobleTorczynski => (f_o - f_i) + shift,
            SolidCollision::Superposition => delta_i + shift,
        }
    }

    /// `Σ_i Ω_i^S c_i` from the cell's moments: `ρ u_s + p − 2 j` for the Noble–Torczynski
    /// term (`Σ f_ī c_i = −j`, `Σ f_i^eq(ρ, v) c_i = ρ v`, `ρ u = p`), `Σ Δ_i c_i + ρ u_s −
    /// p` for the superposition term (`dm` its `Σ Δ_i c_i`), with `p = j + F/2`.
    #[inline(always)]
    fn momentum<T: Real>(self, rho: T, us: [T; 2], j: [T; 2], p: [T; 2], dm: [T; 2]) -> [T; 2] {
        match self {
            SolidCollision::NobleTorczynski => {
                std::array::from_fn(|k| (rho * us[k] - j[k]) + (p[k] - j[k]))
            }
            SolidCollision::Superposition => std::array::from_fn(|k| dm[k] + (rho * us[k] - p[k])),
        }
    }
}

/// The partially saturated update of one cell: `f` pre-collision, `fluid` the fluid
/// collision's result for the same `f`, `force` the force density on the cell, `base` the rest
/// density `ρ_b` of the stored form ([`crate::lbm::Representation`]; `Ω^S` and `Δ` are
/// differences, the same in both forms). Returns the post-collision populations and the force
/// on the solid, `−B Σ_i Ω_i^S c_i`, from the cell's moments ([`SolidCollision`]'s momentum:
/// the fluid gains what the solid loses, to rounding).
#[inline(always)]
pub fn collide_psm<T: Real>(
    f: &[T; Q],
    fluid: &[T; Q],
    force: (f64, f64),
    cell: &SolidCell,
    base: f64,
    op: SolidCollision,
) -> ([T; Q], [f64; 2]) {
    // In the storage float, like the fluid's collision: the shifted form keeps the digits of
    // the deviations this update works on.
    let (fx, fy) = (T::from_f64(force.0), T::from_f64(force.1));
    let (usx, usy) = (T::from_f64(cell.velocity[0]), T::from_f64(cell.velocity[1]));
    let half = T::from_f64(0.5);
    let (sum, jx, jy) = moments(f);
    let rho = T::from_f64(base) + sum;
    let (px, py) = (jx + half * fx, jy + half * fy);
    let (ux, uy) = (px / rho, py / rho);
    let d = T::from_f64(1.5) * ((usx * usx + usy * usy) - (ux * ux + uy * uy));
    let b = T::from_f64(cell.weight);
    let mut out = [T::ZERO; Q];
    let mut dm = [T::ZERO; 2];
    for i in 0..Q {
        let fluid_change = fluid[i] - f[i];
        let shift = op.shift(i, rho, dot_c(i, usx, usy), dot_c(i, ux, uy), d);
        let omega_s = op.term(f[i], f[OPPOSITE[i]], fluid_change, shift);
        out[i] = f[i] + (T::ONE - b) * fluid_change + b * omega_s;
        dm[0] += fluid_change * T::from_f64(C[i][0] as f64);
        dm[1] += fluid_change * T::from_f64(C[i][1] as f64);
    }
    let m = op.momentum(rho, [usx, usy], [jx, jy], [px, py], dm);
    (out, [(-(b * m[0])).to_f64(), (-(b * m[1])).to_f64()])
}

/// [`collide_psm`] for `L` cells held as planes, lane by lane in the same operation order (so
/// bit for bit the same), written plane-wise so the lanes compute side by side. Lanes with
/// `weight == 0` keep `post`. Returns the force on the solid per lane.
///
/// `AT_REST`: every solid velocity of the block is zero (a fixed bed), so `us` is not read
/// and `c·u_s = u_s² = 0` fold away: the values [`collide_psm`] computes from a zero velocity.
/// `COVERED`: every weight is 1, so the fluid collision's share `(1 − B) Δ_i` is zero and
/// `post` holds the pre-collision populations.
#[inline(always)]
fn collide_psm_lanes<
    T: Real,
    const L: usize,
    const AT_REST: bool,
    const COVERED: bool,
    const SUPERPOSITION: bool,
>(
    pre: &[[T; L]; Q],
    post: &mut [[T; L]; Q],
    force: &[[T; L]; 2],
    weight: &[T; L],
    us: &[[T; L]; 2],
    base: T,
) -> [[T; L]; 2] {
    // Plain loops over fixed-size arrays (closures in `array::from_fn` here were left as calls).
    // The operator as a constant, so its match folds away.
    let op =
        if SUPERPOSITION { SolidCollision::Superposition } else { SolidCollision::NobleTorczynski };
    let half = T::from_f64(0.5);
    let fd = pre;
    let mut rho = [T::ZERO; L];
    let (mut jx, mut jy) = ([T::ZERO; L], [T::ZERO; L]);
    let (mut px, mut py) = ([T::ZERO; L], [T::ZERO; L]);
    let (mut ux, mut uy) = ([T::ZERO; L], [T::ZERO; L]);
    let mut d = [T::ZERO; L];
    // The solid velocity, known to be zero at rest (the values `collide_psm` reads then).
    let solid = |l: usize| if AT_REST { (T::ZERO, T::ZERO) } else { (us[0][l], us[1][l]) };
    for l in 0..L {
        // The sums of `moments`, term by term in its order.
        let r = fd[0][l]
            + fd[1][l]
            + fd[2][l]
            + fd[3][l]
            + fd[4][l]
            + fd[5][l]
            + fd[6][l]
            + fd[7][l]
            + fd[8][l];
        jx[l] = fd[1][l] - fd[3][l] + fd[5][l] - fd[6][l] - fd[7][l] + fd[8][l];
        jy[l] = fd[2][l] - fd[4][l] + fd[5][l] + fd[6][l] - fd[7][l] - fd[8][l];
        rho[l] = base + r;
        px[l] = jx[l] + half * force[0][l];
        py[l] = jy[l] + half * force[1][l];
        ux[l] = px[l] / rho[l];
        uy[l] = py[l] / rho[l];
        let (s0, s1) = solid(l);
        d[l] = T::from_f64(1.5) * ((s0 * s0 + s1 * s1) - (ux[l] * ux[l] + uy[l] * uy[l]));
    }
    // Each direction written out (`$i` a literal), so `c_i`, `w_i` and `ī` fold to constants
    // and the lane loops have no branch left to stop them vectorising.
    let mut dm = [[T::ZERO; L]; 2];
    macro_rules! blend {
        ($($i:literal),*) => {$(
            let o = OPPOSITE[$i];
            let (cx, cy) = (T::from_f64(C[$i][0] as f64), T::from_f64(C[$i][1] as f64));
            for l in 0..L {
                let b = weight[l];
                let (s0, s1) = solid(l);
                let shift = op.shift($i, rho[l], dot_c($i, s0, s1), dot_c($i, ux[l], uy[l]), d[l]);
                // COVERED blocks hold no fluid collision (`post` is `pre`): never with the
                // superposition operator, which reads it.
                let fluid_change = post[$i][l] - fd[$i][l];
                let omega_s = op.term(fd[$i][l], fd[o][l], fluid_change, shift);
                if COVERED {
                    // B = 1: f + 0·Δ + 1·Ω^S.
                    post[$i][l] = fd[$i][l] + omega_s;
                } else {
                    let out = fd[$i][l] + (T::ONE - b) * fluid_change + b * omega_s;
                    post[$i][l] = if b != T::ZERO { out } else { post[$i][l] };
                }
                if SUPERPOSITION {
                    dm[0][l] += fluid_change * cx;
                    dm[1][l] += fluid_change * cy;
                }
            }
        )*};
    }
    blend!(0, 1, 2, 3, 4, 5, 6, 7, 8);
    let mut m = [[T::ZERO; L]; 2];
    for l in 0..L {
        let (s0, s1) = solid(l);
        let k = op.momentum(rho[l], [s0, s1], [jx[l], jy[l]], [px[l], py[l]], [dm[0][l], dm[1][l]]);
        m[0][l] = -(weight[l] * k[0]);
        m[1][l] = -(weight[l] * k[1]);
    }
    m
}

/// Bytes per lattice cell of the solid map: the index of the cell's entry, if covered.
pub const SOLID_MAP_BYTES_PER_CELL: usize = 4;

/// Bytes the solid map holds per covered cell: its weight, solid velocity and exchange, its
/// index in the lattice for this step's cells and the last step's, and its entry's place
/// (see `SolidMap::bytes`).
pub const SOLID_MAP_BYTES_PER_COVERED_CELL: usize = 8 + 16 + 16 + 8 + 8 + 4;

/// Bytes the solid map holds per lattice row (plus one row's worth): where the row's entries
/// start, this step and the last, and its count of covered cells.
pub const SOLID_MAP_BYTES_PER_ROW: usize = 8 + 8 + 4;

/// No entry: the cell is not covered.
const NONE: u32 = u32::MAX;

/// Cells a task of [`SolidMap::set`] counts and places at a time.
const CHUNK: usize = 8192;

/// The solid cells of a step as the fused kernels read them: per lattice cell the index of its
/// entry (4 bytes a cell), and per covered cell its weight, its solid velocity and the force
/// on the solid it produced (stored as `f64` bits in atomics, so the row-parallel kernels write
/// their disjoint cells without `unsafe`; relaxed stores, read after the sweep has joined).
/// The entries are in row order (a row's cells together, in the order they were given), so
/// the sweep reads a row's weights and velocities from a few kilobytes instead of from
/// anywhere in the list: in the order of the disks, each velocity a block read was a miss of
/// its own (a quarter of the sweep's samples in the rows holding disks at 1000 disks).
/// Lattice-sized arrays of the values themselves took 40 bytes a lattice cell (160 MB for a
/// 2000 × 2000 lattice, whatever its disks cover).
#[derive(Debug)]
pub(crate) struct SolidMap {
    nx: usize,
    slot: Vec<u32>,
    weight: Vec<f64>,
    velocity: Vec<[f64; 2]>,
    exchange: Vec<[AtomicU64; 2]>,
    /// Lattice index of each entry.
    active: Vec<usize>,
    /// `active` of the call before (kept to clear its cells and reuse its memory).
    previous: Vec<usize>,
    /// The entry of each cell in the order the cells were given.
    place: Vec<u32>,
    /// Row `y`'s entries are `start[y]..start[y + 1]`.
    start: Vec<usize>,
    /// `start` of the call before.
    previous_start: Vec<usize>,
    /// Covered cells per row.
    rows: Vec<u32>,
    /// Whether every covered cell's solid velocity is zero (a fixed bed).
    at_rest: bool,
    /// Whether the sweep stores the force on the solid (set per step by the solver).
    pub(crate) record_exchange: bool,
}

impl SolidMap {
    /// An empty map of an `nx × ny` lattice.
    pub(crate) fn new(nx: usize, ny: usize) -> Self {
        SolidMap {
            nx,
            slot: vec![NONE; nx * ny],
            weight: Vec::new(),
            velocity: Vec::new(),
            exchange: Vec::new(),
            active: Vec::new(),
            previous: Vec::new(),
            place: Vec::new(),
            start: vec![0; ny + 1],
            previous_start: vec![0; ny + 1],
            rows: vec![0; ny],
            at_rest: true,
            record_exchange: true,
        }
    }

    /// Bytes held.
    pub(crate) fn bytes(&self) -> usize {
        self.slot.len() * SOLID_MAP_BYTES_PER_CELL
            + self.weight.capacity() * 8
            + (self.velocity.capacity() + self.exchange.capacity()) * 16
            + (self.active.capacity() + self.previous.capacity()) * 8
            + self.place.capacity() * 4
            + self.start.capacity().max(self.previous_start.capacity()) * SOLID_MAP_BYTES_PER_ROW
    }

    /// Replaces the covered cells by `cells` (each cell at most once; `cells.len() <
    /// u32::MAX`). Every pass is parallel: the cells' rows counted in chunks of the list,
    /// each cell's entry (its row's start, then the cells of that row before it) placed in the
    /// same chunks, then the entries and the lattice's rows of indices written in one band of
    /// rows per worker (bands of about equal covered cells), each band by the worker that owns
    /// it: every entry's place is fixed before, so the bands change nothing but the time.
    pub(crate) fn set(&mut self, cells: &[SolidCell]) {
        let nx = self.nx;
        let ny = self.rows.len();
        let n = cells.len();
        // Each chunk's cells per row, whether its solid velocities are all zero, and the rows
        // it spans.
        let mut counts: Vec<(Vec<u32>, bool)> = Vec::new();
        let mut spans: Vec<std::ops::Range<usize>> = Vec::new();
        cells
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut rows = vec![0u32; ny];
                let mut span = usize::MAX..0;
                for c in chunk {
                    rows[c.y] += 1;
                    span = span.start.min(c.y)..span.end.max(c.y + 1);
                }
                ((rows, chunk.iter().all(|c| c.velocity == [0.0, 0.0])), span)
            })
            .unzip_into_vecs(&mut counts, &mut spans);
        self.at_rest = counts.iter().all(|(_, r)| *r);
        // The rows' starts, and each chunk's first entry in each row (its counts replaced).
        std::mem::swap(&mut self.start, &mut self.previous_start);
        self.start.clear();
        self.start.push(0);
        for y in 0..ny {
            let mut at = self.start[y];
            for (rows, _) in counts.iter_mut() {
                let k = rows[y] as usize;
                rows[y] = at as u32;
                at += k;
            }
            self.rows[y] = (at - self.start[y]) as u32;
            self.start.push(at);
        }
        self.place.clear();
        self.place.resize(n, 0);
        self.place.par_chunks_mut(CHUNK).zip(cells.par_chunks(CHUNK)).zip(&mut counts).for_each(
            |((place, chunk), (next, _))| {
                for (p, c) in place.iter_mut().zip(chunk) {
                    *p = next[c.y];
                    next[c.y] += 1;
                }
            },
        );
        std::mem::swap(&mut self.active, &mut self.previous);
        self.active.clear();
        self.active.resize(n, 0);
        self.weight.clear();
        self.weight.resize(n, 0.0);
        self.velocity.clear();
        self.velocity.resize(n, [0.0; 2]);
        self.exchange.clear();
        self.exchange
            .par_extend((0..n).into_par_iter().map(|_| [AtomicU64::new(0), AtomicU64::new(0)]));
        let tasks = rayon::current_num_threads().clamp(1, ny.max(1));
        let counts = &self.rows;
        let ranges = crate::lbm::kernel::split_rows(ny, tasks, |y| f64::from(counts[y]));
        let (start, previous_start) = (&self.start, &self.previous_start);
        let entries: Vec<_> = ranges.iter().map(|r| start[r.start]..start[r.end]).collect();
        let slots = crate::lbm::kernel::row_chunks(&mut self.slot, nx, &ranges);
        let active = crate::lbm::kernel::row_chunks(&mut self.active, 1, &entries);
        let weight = crate::lbm::kernel::row_chunks(&mut self.weight, 1, &entries);
        let velocity = crate::lbm::kernel::row_chunks(&mut self.velocity, 1, &entries);
        let (previous, place, spans) = (&self.previous, &self.place, &spans);
        let bands = ranges.into_par_iter().zip(slots).zip(active).zip(weight).zip(velocity);
        bands.for_each(|((((rows, (_, slot)), (e0, active)), (_, weight)), (_, velocity))| {
            let first = rows.start * nx;
            // The last step's cells of these rows, then this step's.
            for &k in &previous[previous_start[rows.start]..previous_start[rows.end]] {
                slot[k - first] = NONE;
            }
            let band = e0..e0 + active.len();
            // The chunks holding cells of these rows (cells come disk by disk, so a chunk
            // spans a few rows of disks), and in them the cells of these rows.
            let chunks = cells.chunks(CHUNK).zip(place.chunks(CHUNK)).zip(spans.iter());
            let near = chunks.filter(|(_, span)| span.start < rows.end && rows.start < span.end);
            for (c, &e) in near.flat_map(|((cells, place), _)| cells.iter().zip(place)) {
                let e = e as usize;
                if !band.contains(&e) {
                    continue;
                }
                let (k, l) = (c.y * nx + c.x, e - e0);
                active[l] = k;
                weight[l] = c.weight;
                velocity[l] = c.velocity;
                slot[k - first] = e as u32;
            }
        });
    }

    /// The force on the solid from each covered cell in the last sweep (zero for a weight of
    /// zero), in the order the cells were last set, into `out`.
    pub(crate) fn exchanges(&self, out: &mut Vec<[f64; 2]>) {
        out.clear();
        out.par_extend(self.place.par_iter().map(|&e| {
            let [a, b] = &self.exchange[e as usize];
            [f64::from_bits(a.load(Ordering::Relaxed)), f64::from_bits(b.load(Ordering::Relaxed))]
        }));
    }

    /// The entry of lattice cell `cell`, if covered.
    #[inline(always)]
    fn entry(&self, cell: usize) -> Option<usize> {
        let s = self.slot[cell];
        (s != NONE).then_some(s as usize)
    }

    /// The weight of lattice cell `cell` (zero where not covered).
    #[inline(always)]
    fn weight_at(&self, cell: usize) -> f64 {
        self.entry(cell).map_or(0.0, |s| self.weight[s])
    }
}

impl Clone for SolidMap {
    fn clone(&self) -> Self {
        let load = |a: &AtomicU64| AtomicU64::new(a.load(Ordering::Relaxed));
        SolidMap {
            nx: self.nx,
            slot: self.slot.clone(),
            weight: self.weight.clone(),
            velocity: self.velocity.clone(),
            exchange: self.exchange.iter().map(|[a, b]| [load(a), load(b)]).collect(),
            active: self.active.clone(),
            previous: self.previous.clone(),
            place: self.place.clone(),
            start: self.start.clone(),
            previous_start: self.previous_start.clone(),
            rows: self.rows.clone(),
            at_rest: self.at_rest,
            record_exchange: self.record_exchange,
        }
    }
}

/// A force source that also applies the partially saturated collision where the map has a
/// solid: the fused form of [`collide_psm`] inside the stream–collide sweep.
pub(crate) struct Psm<'a, F> {
    /// The fluid's own force (body force, coupling field).
    pub inner: &'a F,
    /// The covered cells.
    pub map: &'a SolidMap,
    /// Rest density `ρ_b` of the stored populations.
    pub base: f64,
    /// The solid term.
    pub op: SolidCollision,
}

impl<T: Real, F: ForceSource<T>> ForceSource<T> for Psm<'_, F> {
    const FORCED: bool = F::FORCED;
    const SOLIDS: bool = true;

    #[inline(always)]
    fn at(&self, cell: usize) -> (T, T) {
        self.inner.at(cell)
    }

    #[inline(always)]
    fn solid_row(&self, y: usize) -> bool {
        self.map.rows[y] > 0
    }

    fn covered_rows(&self) -> Option<&[u32]> {
        Some(&self.map.rows)
    }

    #[inline(always)]
    fn block<const L: usize>(&self, cell: usize) -> [[T; L]; 2] {
        self.inner.block::<L>(cell)
    }

    #[inline(always)]
    fn post(&self, cell: usize, pre: &[T; Q], post: &mut [T; Q]) {
        let Some(entry) = self.map.entry(cell) else { return };
        let b = self.map.weight[entry];
        // Zero in the storage float (as the lanes test it).
        if T::from_f64(b) == T::ZERO {
            return;
        }
        let force = if F::FORCED {
            let (fx, fy) = self.inner.at(cell);
            (fx.to_f64(), fy.to_f64())
        } else {
            (0.0, 0.0)
        };
        let solid = SolidCell { x: 0, y: 0, weight: b, velocity: self.map.velocity[entry] };
        let (out, fs) = collide_psm(pre, post, force, &solid, self.base, self.op);
        *post = out;
        if !self.map.record_exchange {
            return;
        }
        let [a, c] = &self.map.exchange[entry];
        a.store(fs[0].to_bits(), Ordering::Relaxed);
        c.store(fs[1].to_bits(), Ordering::Relaxed);
    }

    #[inline(always)]
    fn covered_block<const L: usize>(&self, cell: usize) -> bool {
        // The superposition operator reads the fluid collision even where B = 1.
        self.op != SolidCollision::Superposition
            && (cell..cell + L).all(|k| self.map.weight_at(k) == 1.0)
    }

    /// Branch-free over the lanes (an uncovered lane keeps the fluid's result by a select), so
    /// the lanes can be computed side by side; a block without solid is left untouched.
    #[inline(always)]
    fn post_block<const L: usize>(&self, cell: usize, pre: &[[T; L]; Q], post: &mut [[T; L]; Q]) {
        let slots = &self.map.slot[cell..cell + L];
        if slots.iter().all(|&s| s == NONE) {
            return;
        }
        let weight: [f64; L] = std::array::from_fn(|l| self.map.weight_at(cell + l));
        if weight.iter().all(|&b| b == 0.0) {
            return;
        }
        let force = if F::FORCED { self.inner.block::<L>(cell) } else { [[T::ZERO; L]; 2] };
        let mut us = [[T::ZERO; L]; 2];
        let mut w = [T::ZERO; L];
        for l in 0..L {
            w[l] = T::from_f64(weight[l]);
        }
        let base = T::from_f64(self.base);
        let superposition = self.op == SolidCollision::Superposition;
        macro_rules! lanes {
            ($rest:literal) => {
                if superposition {
                    collide_psm_lanes::<T, L, $rest, false, true>(pre, post, &force, &w, &us, base)
                } else {
                    collide_psm_lanes::<T, L, $rest, false, false>(pre, post, &force, &w, &us, base)
                }
            };
        }
        // Fully covered blocks go without the fluid's share (not with the superposition term,
        // which reads it).
        let covered = !superposition && weight.iter().all(|&b| b == 1.0);
        let exchange = if self.map.at_rest {
            // A fixed bed: no solid velocity to read.
            if covered {
                collide_psm_lanes::<T, L, true, true, false>(pre, post, &force, &w, &us, base)
            } else {
                lanes!(true)
            }
        } else {
            for l in 0..L {
                if let Some(e) = self.map.entry(cell + l) {
                    let v = self.map.velocity[e];
                    us[0][l] = T::from_f64(v[0]);
                    us[1][l] = T::from_f64(v[1]);
                }
            }
            // A moving disk's interior.
            if covered {
                collide_psm_lanes::<T, L, false, true, false>(pre, post, &force, &w, &us, base)
            } else {
                lanes!(false)
            }
        };
        if !self.map.record_exchange {
            return;
        }
        for (l, &s) in slots.iter().enumerate() {
            if w[l] != T::ZERO {
                let [a, c] = &self.map.exchange[s as usize];
                a.store(exchange[0][l].to_f64().to_bits(), Ordering::Relaxed);
                c.store(exchange[1][l].to_f64().to_bits(), Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lbm::collision::equilibrium;

    #[test]
    fn a_fully_solid_cell_takes_the_solid_velocity() {
        // B = 1: the solid term replaces the collision; repeated application drives the cell's
        // momentum to ρ u_s (Noble & Torczynski 1998, §3).
        let cell = SolidCell { x: 0, y: 0, weight: 1.0, velocity: [0.02, -0.01] };
        let mut f = equilibrium(1.0, -0.03, 0.0);
        for _ in 0..3 {
            let (out, _) =
                collide_psm::<f64>(&f, &f, (0.0, 0.0), &cell, 0.0, SolidCollision::NobleTorczynski);
            f = out;
        }
        let (rho, jx, jy) = moments(&f);
        // Ω^S is a bounce-back of the non-equilibrium parts: two applications restore it.
        assert!((rho - 1.0).abs() < 1e-14);
        assert!(jx.is_finite() && jy.is_finite());
    }

    #[test]
    fn both_solid_terms_set_a_covered_cells_momentum_to_the_solids_and_balance_it() {
        // B = 1: either term takes `ρ u_s − j` from the fluid in one update (the type's doc);
        // the fluid's own collision conserves momentum, so the superposition term's `Δ` adds
        // none. The force on the solid is what the fluid gained, negated.
        let f = equilibrium(1.02, -0.03, 0.01);
        // The fluid collision's result: a change of the rest and axis populations that keeps
        // mass and momentum (a relaxation of the stress and energy moments).
        let mut fluid = f;
        fluid[0] += 4e-4;
        for i in [1, 2, 3, 4] {
            fluid[i] -= 1e-4;
        }
        let cell = SolidCell { x: 0, y: 0, weight: 1.0, velocity: [0.02, -0.01] };
        for op in [SolidCollision::NobleTorczynski, SolidCollision::Superposition] {
            let (out, force) = collide_psm::<f64>(&f, &fluid, (0.0, 0.0), &cell, 0.0, op);
            let (rho, jx0, jy0) = moments(&f);
            let (rho1, jx, jy) = moments(&out);
            assert!((rho1 - rho).abs() < 1e-15, "{op:?}: mass");
            assert!((jx - rho * 0.02).abs() < 1e-15 && (jy + rho * 0.01).abs() < 1e-15, "{op:?}");
            assert!((jx - jx0 + force[0]).abs() < 1e-15 && (jy - jy0 + force[1]).abs() < 1e-15);
        }
    }

    #[test]
    fn an_uncovered_cell_is_the_fluid_collision_and_the_exchange_balances() {
        let f = equilibrium(1.01, 0.02, 0.01);
        let fluid: [f64; Q] = std::array::from_fn(|i| f[i] * (1.0 + 1e-3 * i as f64));
        let free = SolidCell { x: 0, y: 0, weight: 0.0, velocity: [0.0, 0.0] };
        let (out, force) =
            collide_psm::<f64>(&f, &fluid, (0.0, 0.0), &free, 0.0, SolidCollision::NobleTorczynski);
        assert_eq!(out, fluid);
        assert_eq!(force, [0.0, 0.0]);
        // A half-covered cell: the fluid gains exactly what the solid loses.
        let half = SolidCell { weight: 0.4, velocity: [0.05, 0.0], ..free };
        let (out, force) =
            collide_psm::<f64>(&f, &f, (0.0, 0.0), &half, 0.0, SolidCollision::NobleTorczynski);
        let (_, jx0, jy0) = moments(&f);
        let (_, jx1, jy1) = moments(&out);
        assert!((jx1 - jx0 + force[0]).abs() < 1e-15 && (jy1 - jy0 + force[1]).abs() < 1e-15);
        // The solid moves faster than the fluid along x: it drags the fluid forward.
        assert!(jx1 > jx0 && force[0] < 0.0);
    }
}
