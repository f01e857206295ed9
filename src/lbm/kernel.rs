//! The fused pull stream–collide sweep (two buffers).
//!
//! For every destination cell the kernel gathers `f_i(x − c_i)` from the post-collision buffer
//! (resolving sources outside the domain with [`Edges::pull`]), collides, and writes the cell's
//! nine planes. Rows are independent outputs, so the sweep is parallel over row blocks with
//! rayon and its result does not depend on the thread count. Interior cells go through a
//! blocked path of `LANES` cells that the compiler vectorises; edge cells through the generic
//! resolver. Both call the same per-cell collision, so they agree bit for bit.

use rayon::prelude::*;

use crate::lbm::boundary::{Edges, wrap};
use crate::lbm::collision::Collide;
use crate::lbm::distributions::Distributions;
use crate::lbm::inplace::{PlaneRows, PlaneRowsMut, prefetch_planes};
use crate::lbm::lattice::{C, Q};
use crate::math::Real;

/// Runs `$body` over the cells `0..$n` of a row in blocks: `$k` is a block's first cell and
/// `$L` (a `const`) its width, [`Real::LANES`] of the storage float (one vector register) but
/// at most 8, while they fit, then halving widths, so that at most one cell goes through the
/// width-1 path (a row of 198 interior cells in f64 on AVX2: 49 blocks of 4 and one of 2).
/// Every width runs the same per-lane code, so the result does not depend on where a cell
/// falls. Sixteen f32 lanes (one AVX-512 register) compiled to spills and lane shuffles, at a
/// third of the speed of eight (`slurry bench --nx 800 --ny 100 --precision f32`, one thread:
/// 256–272 against 832 MLUPS, f64 641).
macro_rules! for_blocks {
    ($t:ty, $n:expr, |$k:ident, $L:ident| $body:block) => {{
        let n: usize = $n;
        let lanes = <$t as $crate::math::Real>::LANES;
        let mut $k = 0usize;
        if lanes >= 8 {
            while $k + 8 <= n {
                const $L: usize = 8;
                $body
                $k += 8;
            }
        }
        while $k + 4 <= n {
            const $L: usize = 4;
            $body
            $k += 4;
        }
        if $k + 2 <= n {
            const $L: usize = 2;
            $body
            $k += 2;
        }
        while $k < n {
            const $L: usize = 1;
            $body
            $k += 1;
        }
    }};
}
pub(crate) use for_blocks;

/// Where the force density on each cell comes from (lattice units).
pub(crate) trait ForceSource<T: Real>: Sync {
    /// `false` when no force acts anywhere (the forcing term is compiled out).
    const FORCED: bool;
    /// Force density on the cell with linear index `y·nx + x`.
    fn at(&self, cell: usize) -> (T, T);

    /// Covered cells per row, where the source has solids (for balancing the rows between
    /// workers). Default: none.
    fn covered_rows(&self) -> Option<&[u32]> {
        None
    }

    /// Whether [`ForceSource::post`] may change a cell (partially saturated cells); kernels
    /// skip the hook, and the copy of the pre-collision populations it needs, when not.
    const SOLIDS: bool = false;

    /// Whether row `y` may hold a covered cell (rows without any skip the hook and its copy of
    /// the pre-collision populations). Kernels ask once a row and run the row's own loop
    /// (asked once a block, from the cell's index, it was a division a block). Both together
    /// took what one settling disk adds to its lattice's fluid stage from 1.00 s to 0.35 s
    /// (`slurry run settling-disk --set coupling.method='"imb"'`, with and without
    /// `--set 'particles=[]'`).
    #[inline(always)]
    fn solid_row(&self, _y: usize) -> bool {
        Self::SOLIDS
    }

    /// Replaces `post`, the fluid collision of `pre` at `cell`, where a solid covers the cell
    /// (the Noble–Torczynski update, [`crate::lbm::psm`]). Default: nothing.
    #[inline(always)]
    fn post(&self, _cell: usize, _pre: &[T; Q], _post: &mut [T; Q]) {}

    /// Whether every one of the `L` cells from `cell` is fully covered (`B = 1`), so that the
    /// fluid collision's result would be discarded by [`ForceSource::post_block`] (its weight
    /// is `1 − B = 0`): kernels then skip it, with the same result for finite populations (up
    /// to the sign of a zero). Default: no.
    #[inline(always)]
    fn covered_block<const L: usize>(&self, _cell: usize) -> bool {
        false
    }

    /// [`ForceSource::post`] for `L` consecutive cells held as planes.
    #[inline(always)]
    fn post_block<const L: usize>(&self, cell: usize, pre: &[[T; L]; Q], post: &mut [[T; L]; Q]) {
        for l in 0..L {
            let a: [T; Q] = std::array::from_fn(|i| pre[i][l]);
            let mut b: [T; Q] = std::array::from_fn(|i| post[i][l]);
            self.post(cell + l, &a, &mut b);
            for i in 0..Q {
                post[i][l] = b[i];
            }
        }
    }

    /// Force densities of the `L` cells starting at linear index `cell`, as `[fx, fy]`.
    #[inline(always)]
    fn block<const L: usize>(&self, cell: usize) -> [[T; L]; 2] {
        let mut out = [[T::ZERO; L]; 2];
        for l in 0..L {
            let (fx, fy) = self.at(cell + l);
            out[0][l] = fx;
            out[1][l] = fy;
        }
        out
    }
}

/// No force at all.
pub(crate) struct NoForce;

impl<T: Real> ForceSource<T> for NoForce {
    const FORCED: bool = false;
    #[inline(always)]
    fn at(&self, _cell: usize) -> (T, T) {
        (T::ZERO, T::ZERO)
    }
}

/// The same force density on every cell.
pub(crate) struct UniformForce<T>(pub T, pub T);

impl<T: Real> ForceSource<T> for UniformForce<T> {
    const FORCED: bool = true;
    #[inline(always)]
    fn at(&self, _cell: usize) -> (T, T) {
        (self.0, self.1)
    }
}

/// A per-cell force field plus a uniform body force.
pub(crate) struct FieldForce<'a, T> {
    pub fx: &'a [T],
    pub fy: &'a [T],
    pub body: (T, T),
}

impl<T: Real> ForceSource<T> for FieldForce<'_, T> {
    const FORCED: bool = true;
    #[inline(always)]
    fn at(&self, cell: usize) -> (T, T) {
        (self.fx[cell] + self.body.0, self.fy[cell] + self.body.1)
    }
}

/// The rows `0..ny` cut into one contiguous range per worker of the current rayon pool (a
/// static schedule: on a grid of 100 rows blocks of a fixed size leave one worker idle part of
/// the time). Without `covered` the ranges differ by at most one row; with the covered cells
/// per row (rows of `nx` cells), each range holds about the same cost, a covered cell counted
/// as [`COVERED_CELL_COST`] fluid cells: a scene whose disks crowd one part of the box would
/// otherwise leave the workers of the other parts waiting. Each cell's update is the same
/// whichever range holds it, so the result does not depend on the cut.
pub(crate) fn row_ranges(
    ny: usize,
    nx: usize,
    covered: Option<&[u32]>,
) -> Vec<std::ops::Range<usize>> {
    let tasks = rayon::current_num_threads().clamp(1, ny.max(1));
    let Some(covered) = covered.filter(|c| c.len() == ny && tasks > 1) else {
        return (0..tasks).map(move |t| t * ny / tasks..(t + 1) * ny / tasks).collect();
    };
    split_rows(ny, tasks, |y| nx as f64 + (COVERED_CELL_COST - 1.0) * covered[y] as f64)
}

/// The rows `0..ny` cut into `tasks` contiguous ranges of about equal total `cost` (per row),
/// each at least one row (`tasks ≤ ny`).
pub(crate) fn split_rows(
    ny: usize,
    tasks: usize,
    cost: impl Fn(usize) -> f64,
) -> Vec<std::ops::Range<usize>> {
    let total: f64 = (0..ny).map(&cost).sum();
    let mut out = Vec::with_capacity(tasks);
    let (mut start, mut acc) = (0, 0.0);
    for y in 0..ny {
        acc += cost(y);
        let t = out.len() + 1;
        // Close range t at the first row whose running cost reaches its share, leaving at
        // least one row for each range still to come.
        if t < tasks && acc >= total * t as f64 / tasks as f64 && ny - (y + 1) >= tasks - t {
            out.push(start..y + 1);
            start = y + 1;
        }
    }
    out.push(start..ny);
    out
}

/// Cost of a covered cell's update in fluid cells: an estimate (the partially saturated
/// collision after the fluid's is about twice a collision's arithmetic), not a measurement;
/// the cut only balances the workers and changes no result.
pub(crate) const COVERED_CELL_COST: f64 = 3.0;

/// `data`, rows of `row_len` values, split along `ranges`: each piece with its first row.
pub(crate) fn row_chunks<'a, T>(
    data: &'a mut [T],
    row_len: usize,
    ranges: &[std::ops::Range<usize>],
) -> Vec<(usize, &'a mut [T])> {
    let mut out = Vec::new();
    let mut rest = data;
    for rows in ranges {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(rows.len() * row_len);
        out.push((rows.start, head));
        rest = tail;
    }
    out
}

/// One fused pull stream–collide step from `src` into `dst`.
pub(crate) fn stream_collide<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    src: &Distributions<T>,
    dst: &mut Distributions<T>,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let ny = src.ny();
    let row_len = dst.row_len();
    let ranges = row_ranges(ny, src.nx(), force.covered_rows());
    row_chunks(dst.as_mut_slice(), row_len, &ranges).into_par_iter().for_each(|(y0, chunk)| {
        for (k, row) in chunk.chunks_exact_mut(row_len).enumerate() {
            // The next rows' planes: the destination's row y + 1, and the source's rows y + 1
            // and y + 2, which the next row reads (past the last row: a hint to nowhere,
            // harmless).
            let planes: [usize; Q] = std::array::from_fn(|i| i * src.stride());
            prefetch_planes(row.as_ptr().wrapping_add(row_len), &planes);
            let next = src.as_slice().as_ptr().wrapping_add((y0 + k + 1) * row_len);
            prefetch_planes(next, &planes);
            prefetch_planes(next.wrapping_add(row_len), &planes);
            sweep_row(src, row, y0 + k, edges, op, force);
        }
    });
}

/// The same step with every cell through the generic resolver, serially: the oracle the fast
/// kernel is tested against.
#[cfg(test)]
pub(crate) fn stream_collide_reference<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    src: &Distributions<T>,
    dst: &mut Distributions<T>,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let nx = src.nx();
    let row_len = dst.row_len();
    for (y, row) in dst.as_mut_slice().chunks_exact_mut(row_len).enumerate() {
        for x in 0..nx {
            edge_cell(src, row, x, y, edges, op, force);
        }
    }
}

#[inline(always)]
fn sweep_row<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    src: &Distributions<T>,
    row: &mut [T],
    y: usize,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let nx = src.nx();
    if nx < 3 || !edges.row_has_full_neighbours(y) {
        for x in 0..nx {
            edge_cell(src, row, x, y, edges, op, force);
        }
        return;
    }
    // Across a periodic side the edge cells' links are wrapped offsets, through the block
    // path; across any other side, the generic resolver.
    let periodic_x = edges.periodic_x();
    let edge = |row: &mut [T], x: usize| match periodic_x {
        true => wrapped_cell(src, row, x, y, edges, op, force),
        false => edge_cell(src, row, x, y, edges, op, force),
    };
    edge(row, 0);
    // Rows with and without solids in loops of their own (a test in the loop, or the copy it
    // guards, cost the loop without solids its registers).
    if F::SOLIDS && force.solid_row(y) {
        interior_row::<T, Op, F, true>(src, row, y, edges, op, force);
    } else {
        interior_row::<T, Op, F, false>(src, row, y, edges, op, force);
    }
    edge(row, nx - 1);
}

/// An edge cell of a row whose every link is a cell (vertical neighbours exist, left and right
/// periodic): the block path of width 1 with the wrapped offsets.
#[inline(always)]
fn wrapped_cell<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    src: &Distributions<T>,
    row: &mut [T],
    x: usize,
    y: usize,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let nx = src.nx();
    let offsets: [usize; Q] = std::array::from_fn(|i| {
        let sx = wrap(x as i64 - C[i][0] as i64, nx);
        src.index(sx, edges.source_row(y, C[i][1]), i)
    });
    let at: [usize; Q] = std::array::from_fn(|i| i * src.stride() + x);
    let mut blk = PlaneRows::new(src.as_slice(), offsets, 1).load::<1>(0);
    if F::SOLIDS && force.solid_row(y) {
        collide_block_with_solids::<T, Op, F, 1, true>(&mut blk, y * nx + x, op, force);
    } else {
        collide_block_with_solids::<T, Op, F, 1, false>(&mut blk, y * nx + x, op, force);
    }
    PlaneRowsMut::new(row, at, at, 1).store(0, &blk);
}

/// Cells `1..nx-1` of a row whose vertical neighbours all exist. Inlined: as a function of its
/// own (as the in-place kernel's row loops are) its loop stalled on loads and ran at half the
/// speed on one thread (86 against 185 MLUPS, 200 × 600 f64), and not on two.
#[inline(always)]
fn interior_row<T: Real, Op: Collide<T>, F: ForceSource<T>, const SOLID: bool>(
    src: &Distributions<T>,
    row: &mut [T],
    y: usize,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let nx = src.nx();
    let n = nx - 2;
    // Source planes, already shifted: cell x = 1 + k reads value k of plane i.
    let offsets: [usize; Q] = std::array::from_fn(|i| {
        let sy = edges.source_row(y, C[i][1]);
        src.index((1 - C[i][0]) as usize, sy, i)
    });
    let srcs = PlaneRows::new(src.as_slice(), offsets, n);
    // The destination row's interior cells, plane by plane.
    let stride = src.stride();
    let at: [usize; Q] = std::array::from_fn(|i| i * stride + 1);
    let mut dsts = PlaneRowsMut::new(row, at, at, n);
    let base = y * nx + 1;
    for_blocks!(T, n, |k, L| {
        let mut blk = srcs.load::<L>(k);
        collide_block_with_solids::<T, Op, F, L, SOLID>(&mut blk, base + k, op, force);
        dsts.store(k, &blk);
    });
}

/// Collides the block of `L` cells from linear index `cell` in place and, where the force
/// source has solids in its row (`SOLID_ROW`: [`ForceSource::solid_row`] of the block's row,
/// which the caller asks once a row and runs the row's loop for), applies their update to the
/// pre-collision copy (a fully covered block skips the fluid collision, whose share is zero).
/// Every kernel's blocks.
#[inline(always)]
pub(crate) fn collide_block_with_solids<
    T: Real,
    Op: Collide<T>,
    F: ForceSource<T>,
    const L: usize,
    const SOLID_ROW: bool,
>(
    blk: &mut [[T; L]; Q],
    cell: usize,
    op: &Op,
    force: &F,
) {
    let pre = if F::SOLIDS && SOLID_ROW { Some(*blk) } else { None };
    if !(pre.is_some() && force.covered_block::<L>(cell)) {
        let fb = F::FORCED.then(|| force.block::<L>(cell));
        op.collide_block(blk, fb.as_ref());
    }
    if let Some(pre) = &pre {
        force.post_block(cell, pre, blk);
    }
}

/// One cell through the generic boundary resolver.
#[inline]
fn edge_cell<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    src: &Distributions<T>,
    row: &mut [T],
    x: usize,
    y: usize,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    let nx = src.nx();
    let get = |gx: usize, gy: usize, i: usize| src.get(gx, gy, i);
    let mut own = None;
    let here = force.at(y * nx + x);
    let mut f: [T; Q] = std::array::from_fn(|i| edges.pull(&get, x, y, i, here, &mut own));
    let pre = (F::SOLIDS && force.solid_row(y)).then_some(f);
    op.collide(&mut f, F::FORCED.then_some(here));
    if let Some(pre) = &pre {
        force.post(y * nx + x, pre, &mut f);
    }
    for i in 0..Q {
        row[i * src.stride() + x] = f[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lbm::Representation;
    use crate::lbm::boundary::{Boundaries, Boundary};
    use crate::lbm::collision::{Bgk, Mrt, MrtRates, Trt, equilibrium};
    use crate::lbm::distributions::noisy_lattice;

    fn compare<Op: Collide<f64>>(b: &Boundaries, op: &Op) {
        let (nx, ny) = (37, 11);
        let edges = Edges::<f64>::new(nx, ny, b, Representation::Raw);
        let src = noisy_lattice(nx, ny, 12345);
        let fx: Vec<f64> = (0..nx * ny).map(|k| 1e-5 * (k % 7) as f64).collect();
        let fy: Vec<f64> = (0..nx * ny).map(|k| -1e-5 * (k % 5) as f64).collect();
        let field = FieldForce { fx: &fx, fy: &fy, body: (1e-6, 0.0) };
        let mut fast = Distributions::zeros(nx, ny);
        let mut slow = Distributions::zeros(nx, ny);
        stream_collide(&src, &mut fast, &edges, op, &field);
        stream_collide_reference(&src, &mut slow, &edges, op, &field);
        assert_eq!(fast, slow);
        stream_collide(&src, &mut fast, &edges, op, &NoForce);
        stream_collide_reference(&src, &mut slow, &edges, op, &NoForce);
        assert_eq!(fast, slow);
    }

    #[test]
    fn fast_kernel_equals_generic_resolver_bit_for_bit() {
        let channel = Boundaries {
            left: Boundary::Periodic,
            right: Boundary::Periodic,
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Wall { velocity: [0.05, 0.0] },
        };
        let open = Boundaries {
            left: Boundary::VelocityInlet { profile: vec![[0.02, 0.0]; 11] },
            right: Boundary::PressureOutlet { density: 1.0 },
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Wall { velocity: [0.0, 0.0] },
        };
        for b in [Boundaries::periodic(), channel, open] {
            compare(&b, &Bgk::new(0.7));
            compare(&b, &Trt::new(0.7, 3.0 / 16.0));
            compare(&b, &Mrt::new(0.7, MrtRates::default()));
        }
    }

    #[test]
    fn uniform_periodic_state_is_steady() {
        // A uniform equilibrium in a periodic box is a fixed point of stream + collide.
        let (nx, ny) = (13, 4);
        let edges = Edges::<f64>::new(nx, ny, &Boundaries::periodic(), Representation::Raw);
        let mut src = Distributions::zeros(nx, ny);
        let feq = equilibrium(1.0, 0.05, -0.02);
        for y in 0..ny {
            for x in 0..nx {
                for i in 0..Q {
                    src.set(x, y, i, feq[i]);
                }
            }
        }
        let mut dst = Distributions::zeros(nx, ny);
        stream_collide(&src, &mut dst, &edges, &Trt::new(0.9, 0.25), &NoForce);
        for (a, b) in src.as_slice().iter().zip(dst.as_slice()) {
            assert!((a - b).abs() < 1e-16);
        }
    }
}
