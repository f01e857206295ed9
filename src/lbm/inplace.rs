//! In-place streaming with the AA pattern (Bailey, Myre, Walsh, Lilja & Saar 2009, "Accelerating
//! lattice Boltzmann fluid flow simulations using graphics processors", ICPP, §III): one
//! population buffer instead of two, so each update moves half the memory of a two-buffer pull.
//!
//! Steps alternate:
//! - **even** (local): cell `x` reads `f_i` from its own slot `A[x][i]`, collides, and writes
//!   `f*_i` to its own slot `A[x][ī]`;
//! - **odd** (streaming both ways): cell `x` reads `f_i = A[x − c_i][ī]`, collides, and writes
//!   `f*_i` to `A[x + c_i][i]`.
//!
//! Across a wall or inlet the odd step reads `A[x][i] + t_i` (the cell's own `f*_ī` plus the
//! moving-wall term) and writes `A[x][ī] = f*_i + t_ī`; across a periodic side it wraps. These
//! are the same IEEE operations, on the same values, as the pull kernel's bounce-back, so after
//! an odd number of steps `A[x][ī]` equals the pull kernel's `f*_i(x)` bit for bit (tested
//! below). Anti-bounce-back outlets need all of a cell's post-collision populations at once,
//! which the odd step cannot see; scenes with outlets use the pull kernel.
//!
//! This is the crate's one module with `unsafe` code. The odd step writes through raw pointers:
//! each population slot `A[z][j]` is read and written during an odd step by exactly one cell,
//! `z − c_j` (the "AA exclusivity" property), so rows can be updated in parallel without two
//! threads ever touching the same slot. And every sweep moves its blocks through [`PlaneRows`]
//! and [`PlaneRowsMut`], views of nine plane rows whose ranges are checked once, when the view
//! is made, and then once a block (`k + L ≤ len`) instead of once a plane and block: the
//! eighteen checks of nine slices whose common length the compiler cannot see.
#![allow(unsafe_code)]

use rayon::prelude::*;

use crate::lbm::boundary::{Edges, Link, wrap};
use crate::lbm::collision::Collide;
use crate::lbm::distributions::Distributions;
use crate::lbm::kernel::{
    ForceSource, collide_block_with_solids, for_blocks, row_chunks, row_ranges,
};
use crate::lbm::lattice::{C, OPPOSITE, Q};
use crate::math::Real;

/// Nine plane rows of a buffer, read in blocks: plane `i` is `data[offsets[i] .. offsets[i] +
/// len]`, all ranges checked when the view is made.
pub(crate) struct PlaneRows<'a, T> {
    base: *const T,
    offsets: [usize; Q],
    len: usize,
    _data: std::marker::PhantomData<&'a [T]>,
}

/// Whether `offsets[i] + len` lies inside a buffer of `total` values for every `i`.
fn in_bounds(offsets: &[usize; Q], len: usize, total: usize) -> bool {
    offsets.iter().all(|&o| o.checked_add(len).is_some_and(|end| end <= total))
}

impl<'a, T: Real> PlaneRows<'a, T> {
    /// The view of `data` at `offsets`, `len` values a plane. Panics if a range lies outside
    /// `data`.
    #[inline(always)]
    pub(crate) fn new(data: &'a [T], offsets: [usize; Q], len: usize) -> Self {
        assert!(in_bounds(&offsets, len, data.len()), "plane rows outside the buffer");
        PlaneRows { base: data.as_ptr(), offsets, len, _data: std::marker::PhantomData }
    }

    /// Values `k .. k + L` of each plane. Panics if `k + L > len`.
    #[inline(always)]
    pub(crate) fn load<const L: usize>(&self, k: usize) -> [[T; L]; Q] {
        assert!(k + L <= self.len);
        // SAFETY: `offsets[i] + len` is inside the borrowed buffer (checked in `new`) and
        // `k + L <= len` (checked above); the buffer is borrowed shared for `'a`, so nobody
        // writes it meanwhile.
        unsafe { gather(self.base, &self.offsets, k) }
    }
}

/// The `L` values from `base + offsets[i] + k` for each plane `i`.
///
/// # Safety
/// Each range `offsets[i] + k .. offsets[i] + k + L` must lie inside the allocation `base`
/// points into, and nothing else may write those ranges during the call.
#[inline(always)]
unsafe fn gather<T: Real, const L: usize>(
    base: *const T,
    offsets: &[usize; Q],
    k: usize,
) -> [[T; L]; Q] {
    let mut blk = [[T::ZERO; L]; Q];
    for i in 0..Q {
        // SAFETY: the caller's contract: the range is in bounds and not written meanwhile.
        unsafe {
            std::ptr::copy_nonoverlapping(base.add(offsets[i] + k), blk[i].as_mut_ptr(), L);
        }
    }
    blk
}

/// Writes `blk[i]` to the `L` values from `base + offsets[i] + k` for each plane `i`.
///
/// # Safety
/// Each range must lie inside the allocation `base` points into, and nothing else may read or
/// write those ranges during the call.
#[inline(always)]
unsafe fn scatter<T: Real, const L: usize>(
    base: *mut T,
    offsets: &[usize; Q],
    k: usize,
    blk: &[[T; L]; Q],
) {
    for i in 0..Q {
        // SAFETY: the caller's contract; `blk` is the caller's own array, apart from the buffer.
        unsafe {
            std::ptr::copy_nonoverlapping(blk[i].as_ptr(), base.add(offsets[i] + k), L);
        }
    }
}

/// Writes `blk[i]` to the `L` values from `base + slots[ī] + k` for each plane `i`: the store of
/// a cell's update in the AA pattern, whose write slots are its read slots mirrored. In both
/// steps cell `x` reads direction `i` from one slot and writes `f*_ī` back into that same slot
/// (even: `A[x][i]` holds `f_i` and receives `f*_ī`; odd: `A[x − c_i][ī]` holds `f_i` and
/// receives `f*_ī`, the slot `A[x + c_ī][ī]`; across a wall the cell's own `A[x][i]` both
/// times), so one set of nine offsets serves both, and a kernel holds nine row pointers
/// instead of eighteen.
///
/// # Safety
/// As for [`scatter`].
#[inline(always)]
unsafe fn scatter_mirrored<T: Real, const L: usize>(
    base: *mut T,
    slots: &[usize; Q],
    k: usize,
    blk: &[[T; L]; Q],
) {
    for i in 0..Q {
        // SAFETY: the caller's contract; `blk` is the caller's own array, apart from the buffer.
        unsafe {
            std::ptr::copy_nonoverlapping(blk[i].as_ptr(), base.add(slots[OPPOSITE[i]] + k), L);
        }
    }
}

/// Cache lines of each plane row that a sweep asks for before it reaches the row (4: about a
/// sixth of a 200-cell f64 plane row, 25 lines).
const PREFETCH_LINES: usize = 4;

/// Asks the cache for the first [`PREFETCH_LINES`] lines of the nine plane rows starting at
/// `base + offsets[i]`, a row before the sweep reads them. The planes of a row sit `stride`
/// apart and the next row's `9·stride` on, so each plane row is a stream of its own, a few
/// dozen lines long; the hardware's stream prefetcher learns each anew from its first misses,
/// which cost a row about 100–150 ns (read off the speeds of grids of the same cell count on
/// one thread before this prefetch, `slurry bench --nx NX --ny NY --threads 1`: 197, 230 and
/// 256 MLUPS for 100 × 1200, 200 × 600 and 2000 × 60). Only a hint: no value changes, and where the target
/// has no prefetch instruction it does nothing.
#[inline(always)]
pub(crate) fn prefetch_planes<T>(base: *const T, offsets: &[usize; Q]) {
    #[cfg(target_arch = "x86_64")]
    for &o in offsets {
        for line in 0..PREFETCH_LINES {
            let p = base.wrapping_add(o).wrapping_byte_add(line * 64);
            // SAFETY: PREFETCHT0 is a hint: it never faults and changes no value the program
            // can observe, whatever the address (Intel SDM vol. 2B, "PREFETCHh"), so an address
            // past the buffer is harmless; SSE is part of the x86-64 baseline.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast())
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (base, offsets);
}

/// How far ahead of its block a row holding solids asks for its planes' lines, in bytes (8
/// lines). The partially saturated update makes such a row's blocks several times longer,
/// and the plane rows' loads then stalled where the plain rows' did not: 40 % of the solid
/// rows' samples at 1000 disks sat on them (`perf record`, the 1000-disk box of
/// `docs/many-particles.py`).
const SOLID_ROW_AHEAD: usize = 512;

/// Asks the cache for the line [`SOLID_ROW_AHEAD`] bytes past value `k` of each plane row
/// starting at `base + offsets[i]`: a hint, as for [`prefetch_planes`].
#[inline(always)]
fn prefetch_ahead<T>(base: *const T, offsets: &[usize; Q], k: usize) {
    #[cfg(target_arch = "x86_64")]
    for &o in offsets {
        let p = base.wrapping_add(o + k).wrapping_byte_add(SOLID_ROW_AHEAD);
        // SAFETY: as in `prefetch_planes`: PREFETCHT0 never faults and changes no value.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast()) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (base, offsets, k);
}

/// Nine plane rows of a buffer borrowed mutably, read at `reads[i]` and written at `writes[i]`
/// (the same planes, or a permutation of them, as the even AA step writes `f*_i` to `ī`), in
/// blocks.
pub(crate) struct PlaneRowsMut<'a, T> {
    base: *mut T,
    reads: [usize; Q],
    writes: [usize; Q],
    len: usize,
    _data: std::marker::PhantomData<&'a mut [T]>,
}

impl<'a, T: Real> PlaneRowsMut<'a, T> {
    /// The view of `data`; panics if a range lies outside it.
    #[inline(always)]
    pub(crate) fn new(
        data: &'a mut [T],
        reads: [usize; Q],
        writes: [usize; Q],
        len: usize,
    ) -> Self {
        let total = data.len();
        assert!(
            in_bounds(&reads, len, total) && in_bounds(&writes, len, total),
            "plane rows outside the buffer"
        );
        PlaneRowsMut {
            base: data.as_mut_ptr(),
            reads,
            writes,
            len,
            _data: std::marker::PhantomData,
        }
    }

    /// Asks for the read planes' lines [`SOLID_ROW_AHEAD`] bytes past value `k` (a hint).
    #[inline(always)]
    pub(crate) fn prefetch_ahead(&self, k: usize) {
        prefetch_ahead(self.base, &self.reads, k);
    }

    /// Values `k .. k + L` of each read plane. Panics if `k + L > len`.
    #[inline(always)]
    pub(crate) fn load<const L: usize>(&self, k: usize) -> [[T; L]; Q] {
        assert!(k + L <= self.len);
        // SAFETY: in bounds as in `PlaneRows::load`; the buffer is borrowed exclusively by
        // this view, so no other reference reads or writes it.
        unsafe { gather(self.base, &self.reads, k) }
    }

    /// Writes `blk[i]` to values `k .. k + L` of write plane `i`. Panics if `k + L > len`.
    #[inline(always)]
    pub(crate) fn store<const L: usize>(&mut self, k: usize, blk: &[[T; L]; Q]) {
        assert!(k + L <= self.len);
        // SAFETY: in bounds (checked in `new` and above); the buffer is borrowed exclusively by
        // this view (`&mut self`).
        unsafe { scatter(self.base, &self.writes, k, blk) }
    }
}

/// The buffer `A[x][i]` after streaming the post-collision `f*` once without colliding: the
/// state an even step expects. Used once, to start from an initial condition.
pub(crate) fn streamed<T: Real>(post: &Distributions<T>, edges: &Edges<T>) -> Distributions<T> {
    let (nx, ny) = (post.nx(), post.ny());
    let mut out = Distributions::zeros(nx, ny);
    let get = |x: usize, y: usize, i: usize| post.get(x, y, i);
    for y in 0..ny {
        for x in 0..nx {
            let mut own = None;
            for i in 0..Q {
                let v = edges.pull(&get, x, y, i, (T::ZERO, T::ZERO), &mut own);
                out.set(x, y, i, v);
            }
        }
    }
    out
}

/// The post-collision populations `f*_i(x, y)` held by the buffer, given whether an odd number
/// of steps has been taken. After an odd count they sit in the cell's own mirrored slots; after
/// an even count they have been pushed to the neighbours (and, across walls, back into the
/// cell with the wall term added, which is subtracted here).
pub(crate) fn post_collision<T: Real>(
    a: &Distributions<T>,
    edges: &Edges<T>,
    x: usize,
    y: usize,
    odd_count: bool,
) -> [T; Q] {
    if !odd_count && x >= 1 && x + 1 < a.nx() && edges.row_has_full_neighbours(y) {
        // An interior cell: every neighbour exists, so `link` is the plain offset `x + c_k`
        // (the monitor's scan reads the whole field this way).
        return std::array::from_fn(|k| {
            a.get((x as i64 + C[k][0] as i64) as usize, edges.source_row(y, -C[k][1]), k)
        });
    }
    std::array::from_fn(|k| {
        if odd_count {
            a.get(x, y, OPPOSITE[k])
        } else {
            match edges.link(x, y, OPPOSITE[k]) {
                Link::Cell(dx, dy) => a.get(dx, dy, k),
                Link::Bounce(term) => a.get(x, y, OPPOSITE[k]) - term,
                Link::AntiBounce(..) => unreachable!(
                    "in-place streaming has no pressure outlets (refused at construction)"
                ),
            }
        }
    })
}

/// The local half of the pattern: collide every cell in place, writing `f*_i` into slot `ī`.
pub(crate) fn even_step<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    a: &mut Distributions<T>,
    op: &Op,
    force: &F,
) {
    let (nx, ny, row_len) = (a.nx(), a.ny(), a.row_len());
    // Every row reads plane `i` and writes `f*_i` to plane `ī`.
    let stride = a.stride();
    let reads: [usize; Q] = std::array::from_fn(|i| i * stride);
    let writes: [usize; Q] = std::array::from_fn(|i| OPPOSITE[i] * stride);
    let ranges = row_ranges(ny, nx, force.covered_rows());
    row_chunks(a.as_mut_slice(), row_len, &ranges).into_par_iter().for_each(|(y0, chunk)| {
        for (r, row) in chunk.chunks_exact_mut(row_len).enumerate() {
            let base = (y0 + r) * nx;
            // The next row's planes (past the last row: a hint to nowhere, harmless).
            prefetch_planes(row.as_ptr().wrapping_add(row_len), &reads);
            let mut planes = PlaneRowsMut::new(row, reads, writes, nx);
            // Rows with and without solids in loops of their own (a test in the loop, or the
            // copy it guards, cost the loop without solids its registers: a run with one
            // settling disk took 1.7 × as long).
            if F::SOLIDS && force.solid_row(y0 + r) {
                even_row::<T, Op, F, true>(&mut planes, nx, base, op, force);
            } else {
                even_row::<T, Op, F, false>(&mut planes, nx, base, op, force);
            }
        }
    });
}

/// The `nx` cells from linear index `cell` of one row of the even step, in blocks.
#[inline(never)]
fn even_row<T: Real, Op: Collide<T>, F: ForceSource<T>, const SOLID: bool>(
    planes: &mut PlaneRowsMut<'_, T>,
    nx: usize,
    cell: usize,
    op: &Op,
    force: &F,
) {
    for_blocks!(T, nx, |k, L| {
        if SOLID {
            planes.prefetch_ahead(k);
        }
        let mut blk = planes.load::<L>(k);
        collide_block_with_solids::<T, Op, F, L, SOLID>(&mut blk, cell + k, op, force);
        planes.store(k, &blk);
    });
}

/// A raw pointer that may cross threads; see the module docs for why that is sound here.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);

// SAFETY: the pointer is only used by `odd_step`, whose callers hold `&mut` to the buffer for
// the whole sweep, and in which every slot is read and written by exactly one cell (AA
// exclusivity), hence by exactly one thread.
unsafe impl<T: Send> Send for Shared<T> {}
// SAFETY: as above; no slot is accessed from two threads, so sharing the pointer is race-free.
unsafe impl<T: Sync> Sync for Shared<T> {}

/// The streaming half of the pattern: pull from the neighbours' mirrored slots, collide, push
/// into the neighbours' slots. Scenes with pressure outlets must not use it.
pub(crate) fn odd_step<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    a: &mut Distributions<T>,
    edges: &Edges<T>,
    op: &Op,
    force: &F,
) {
    debug_assert!(!edges.has_anti_bounce(), "the AA pattern cannot apply anti-bounce-back");
    let (nx, ny) = (a.nx(), a.ny());
    let len = a.as_slice().len();
    // The layout's indexing (see `Distributions::index`), on the raw buffer.
    let stride = a.stride();
    let idx = |x: usize, y: usize, i: usize| (y * Q + i) * stride + x;
    let ptr = Shared(a.as_mut_slice().as_mut_ptr());
    let periodic_x = edges.periodic_x();
    let ranges = row_ranges(ny, nx, force.covered_rows());
    ranges.into_par_iter().for_each(|rows| {
        // Rebind so the closure captures the `Send` wrapper, not its raw-pointer field.
        #[allow(clippy::redundant_locals)]
        let ptr = ptr;
        for y in rows {
            // The planes of rows y + 1 and y + 2, ahead of the next row, which reads rows y
            // to y + 2 (past the last row: a hint to nowhere, harmless).
            let planes: [usize; Q] = std::array::from_fn(|i| idx(0, y + 1, i));
            prefetch_planes(ptr.0, &planes);
            prefetch_planes(ptr.0.wrapping_add(Q * stride), &planes);
            if nx < 3 {
                for x in 0..nx {
                    odd_cell(ptr, len, &idx, edges, x, y, op, force);
                }
                continue;
            }
            if !edges.row_has_full_neighbours(y) {
                // A row along a wall or inlet: its corners through the generic resolver, the
                // cells between them in blocks whose links across the side are the cell's own
                // slots plus the side's terms.
                odd_cell(ptr, len, &idx, edges, 0, y, op, force);
                if F::SOLIDS && force.solid_row(y) {
                    odd_wall_row::<T, Op, F, true>(ptr, len, &idx, edges, y, op, force);
                } else {
                    odd_wall_row::<T, Op, F, false>(ptr, len, &idx, edges, y, op, force);
                }
                odd_cell(ptr, len, &idx, edges, nx - 1, y, op, force);
                continue;
            }
            // Slot offsets of the interior cell x = 1 (cell 1 + k adds k): direction i is read
            // from `A[x − c_i][ī]`, and the writes go to the same slots mirrored
            // ([`scatter_mirrored`]). Every block of the row stays inside the buffer: checked
            // once here for the whole row.
            let offsets = |x: usize, wrap_x: bool| -> [usize; Q] {
                let at = |dx: i32| {
                    let sx = x as i64 + dx as i64;
                    if wrap_x { wrap(sx, nx) } else { sx as usize }
                };
                std::array::from_fn(|i| {
                    idx(at(-C[i][0]), edges.source_row(y, C[i][1]), OPPOSITE[i])
                })
            };
            let slots = offsets(1, false);
            let n = nx - 2;
            assert!(slots.iter().all(|&o| o + n <= len), "row {y} out of bounds");
            let base = y * nx + 1;
            // The two edge cells: across a periodic side their links are the wrapped offsets,
            // through the same block code; across any other side, the generic resolver.
            if periodic_x {
                let s = offsets(0, true);
                assert!(s.iter().all(|&o| o < len), "row {y} out of bounds");
                odd_block::<T, Op, F, 1, true>(ptr, &s, 0, y * nx, op, force);
            } else {
                odd_cell(ptr, len, &idx, edges, 0, y, op, force);
            }
            // Rows with and without solids in loops of their own (see `even_step`).
            if F::SOLIDS && force.solid_row(y) {
                odd_interior::<T, Op, F, true>(ptr, &slots, n, base, op, force);
            } else {
                odd_interior::<T, Op, F, false>(ptr, &slots, n, base, op, force);
            }
            if periodic_x {
                let s = offsets(nx - 1, true);
                assert!(s.iter().all(|&o| o < len), "row {y} out of bounds");
                odd_block::<T, Op, F, 1, true>(ptr, &s, 0, y * nx + nx - 1, op, force);
            } else {
                odd_cell(ptr, len, &idx, edges, nx - 1, y, op, force);
            }
        }
    });
}

/// The `n` cells from linear index `cell` of a row whose links are plain offsets, in blocks
/// ([`odd_block`]), in a function of its own: inlined into the row loop, the nine row pointers
/// competed with the row's own state for registers and were reloaded from the stack every block.
///
/// The caller has checked that `slots[i] + n` lies inside the buffer for every `i`.
#[inline(never)]
fn odd_interior<T: Real, Op: Collide<T>, F: ForceSource<T>, const SOLID: bool>(
    ptr: Shared<T>,
    slots: &[usize; Q],
    n: usize,
    cell: usize,
    op: &Op,
    force: &F,
) {
    for_blocks!(T, n, |k, L| {
        if SOLID {
            prefetch_ahead(ptr.0, slots, k);
        }
        odd_block::<T, Op, F, L, SOLID>(ptr, slots, k, cell, op, force);
    });
}

/// `L` cells of a row whose links are plain offsets: cell `cell + l` reads direction `i` from
/// slot `slots[i] + k + l` and writes `f*_ī` back into it, no boundary resolution.
///
/// The caller has checked that `slots[i] + k + L` lies inside the buffer for every `i` (once
/// per row, for the row's last block).
#[inline(always)]
fn odd_block<T: Real, Op: Collide<T>, F: ForceSource<T>, const L: usize, const SOLID: bool>(
    ptr: Shared<T>,
    slots: &[usize; Q],
    k: usize,
    cell: usize,
    op: &Op,
    force: &F,
) {
    // SAFETY: `slots[i] + k .. + L` lies inside the buffer (checked by the caller for the
    // row), and these slots `A[x − c_i][ī]` belong to cells `cell .. cell + L` (AA
    // exclusivity), which only this thread updates.
    let mut blk = unsafe { gather::<T, L>(ptr.0, slots, k) };
    collide_block_with_solids::<T, Op, F, L, SOLID>(&mut blk, cell + k, op, force);
    // SAFETY: the same slots (in bounds, checked by the caller), mirrored: `A[x + c_i][i]` is
    // the slot read for direction ī; they belong to the same cells, whose reads are all done.
    unsafe { scatter_mirrored(ptr.0, slots, k, &blk) }
}

/// Cells `1..nx − 1` of row `y` whose vertical neighbours do not all exist: per direction, the
/// population comes from a cell (a plain offset, as in [`odd_block`]) or bounces back from the
/// bottom or top side (the cell's own slot `A[x][i]` plus the side's term at `x`), and goes to a
/// cell or back into the cell's own slot `A[x][ī]` plus the term of `ī`: the operations of
/// [`odd_cell`], on the same values.
#[allow(clippy::too_many_arguments)]
fn odd_wall_row<T: Real, Op: Collide<T>, F: ForceSource<T>, const SOLID: bool>(
    ptr: Shared<T>,
    len: usize,
    idx: &impl Fn(usize, usize, usize) -> usize,
    edges: &Edges<T>,
    y: usize,
    op: &Op,
    force: &F,
) {
    let nx = edges.nx;
    let n = nx - 2;
    let bounce: [Option<&[[T; Q]]>; Q] = std::array::from_fn(|i| edges.vertical_bounce(y, i));
    // Offsets of cell x = 1 (cell 1 + k adds k), read for direction i and written, mirrored,
    // with `f*_ī` ([`scatter_mirrored`]): `f*_i` goes to the cell `x + c_i`, slot `A[x + c_i][i]`,
    // the slot read for ī, or bounces back into `A[x][ī]`, also the slot read for ī.
    let slots: [usize; Q] = std::array::from_fn(|i| match bounce[i] {
        Some(_) => idx(1, y, i),
        None => idx((1 - C[i][0]) as usize, edges.source_row(y, C[i][1]), OPPOSITE[i]),
    });
    assert!(slots.iter().all(|&o| o + n <= len), "row {y} out of bounds");
    assert!(bounce.iter().flatten().all(|t| t.len() >= nx), "row {y}: terms shorter than the row");
    let cell = y * nx + 1;
    for_blocks!(T, n, |k, L| {
        // SAFETY: `slots[i] + k + L <= slots[i] + n <= len` (checked above); the slots
        // `A[x − c_i][ī]` or, across the side, `A[x][i]` belong to cells `1 + k ..` of this
        // row (AA exclusivity), which only this thread updates.
        let mut blk = unsafe { gather::<T, L>(ptr.0, &slots, k) };
        for i in 0..Q {
            if let Some(terms) = bounce[i] {
                for l in 0..L {
                    blk[i][l] += terms[1 + k + l][i];
                }
            }
        }
        collide_block_with_solids::<T, Op, F, L, SOLID>(&mut blk, cell + k, op, force);
        for i in 0..Q {
            let o = OPPOSITE[i];
            if let Some(terms) = bounce[o] {
                for l in 0..L {
                    blk[i][l] += terms[1 + k + l][o];
                }
            }
        }
        // SAFETY: the same slots mirrored (in bounds, checked above); they belong to the same
        // cells, whose reads are all done.
        unsafe { scatter_mirrored(ptr.0, &slots, k, &blk) }
    });
}

/// One cell of the odd step through the generic boundary resolver.
#[inline]
#[allow(clippy::too_many_arguments)]
fn odd_cell<T: Real, Op: Collide<T>, F: ForceSource<T>>(
    ptr: Shared<T>,
    len: usize,
    idx: &impl Fn(usize, usize, usize) -> usize,
    edges: &Edges<T>,
    x: usize,
    y: usize,
    op: &Op,
    force: &F,
) {
    let read = |k: usize| {
        assert!(k < len);
        // SAFETY: `k < len` (checked), and the slot belongs to cell (x, y), which only this
        // thread updates during the sweep.
        unsafe { *ptr.0.add(k) }
    };
    let write = |k: usize, v: T| {
        assert!(k < len);
        // SAFETY: as for `read`; the cell's reads are all done before its writes.
        unsafe { *ptr.0.add(k) = v }
    };
    let mut f: [T; Q] = std::array::from_fn(|i| match edges.link(x, y, i) {
        Link::Cell(sx, sy) => read(idx(sx, sy, OPPOSITE[i])),
        Link::Bounce(term) => read(idx(x, y, i)) + term,
        Link::AntiBounce(..) => {
            unreachable!("in-place streaming has no pressure outlets (refused at construction)")
        }
    });
    let pre = (F::SOLIDS && force.solid_row(y)).then_some(f);
    op.collide(&mut f, F::FORCED.then(|| force.at(y * edges.nx + x)));
    if let Some(pre) = &pre {
        force.post(y * edges.nx + x, pre, &mut f);
    }
    for i in 0..Q {
        match edges.link(x, y, OPPOSITE[i]) {
            Link::Cell(dx, dy) => write(idx(dx, dy, i), f[i]),
            Link::Bounce(term) => write(idx(x, y, OPPOSITE[i]), f[i] + term),
            Link::AntiBounce(..) => {
                unreachable!("in-place streaming has no pressure outlets (refused at construction)")
            }
        }
    }
}

/// Sets the pre-collision populations of each of `cells` (distinct, inside the lattice) to the
/// equilibrium of its own density and momentum, the cells in parallel: the in-place pattern's
/// half of [`crate::lbm::LbmSolver::relax_to_equilibrium`]. `even`: whether the coming step is
/// an even one (the populations sit in the cell's own slots) or odd (in the neighbours'
/// mirrored slots, or the cell's own across a wall). A cell with a pressure-outlet link is
/// left as it is. Each cell reads and writes only the slots its own coming step will read, and
/// those of distinct cells are distinct (AA exclusivity), so no slot is touched by two threads.
pub(crate) fn relax_cells<T: Real>(
    a: &mut Distributions<T>,
    edges: &Edges<T>,
    cells: &[(usize, usize)],
    base: T,
    even: bool,
) {
    use crate::lbm::collision::{equilibrium_stored, moments};
    let (nx, ny) = (a.nx(), a.ny());
    assert!(cells.iter().all(|&(x, y)| x < nx && y < ny), "cells outside the lattice");
    let stride = a.stride();
    let idx = |x: usize, y: usize, i: usize| (y * Q + i) * stride + x;
    let ptr = Shared(a.as_mut_slice().as_mut_ptr());
    cells.par_chunks(256).for_each(|chunk| {
        let ptr = ptr;
        for &(x, y) in chunk {
            // Where population `i` sits, and the wall term added on reading it.
            let mut slot = [0usize; Q];
            let mut term: [Option<T>; Q] = [None; Q];
            let mut outlet = false;
            for i in 0..Q {
                if even {
                    slot[i] = idx(x, y, i);
                    continue;
                }
                match edges.link(x, y, i) {
                    Link::Cell(sx, sy) => slot[i] = idx(sx, sy, OPPOSITE[i]),
                    Link::Bounce(t) => {
                        slot[i] = idx(x, y, i);
                        term[i] = Some(t);
                    }
                    Link::AntiBounce(..) => outlet = true,
                }
            }
            if outlet {
                continue;
            }
            let f: [T; Q] = std::array::from_fn(|i| {
                // SAFETY: the slot is inside the buffer (`x < nx`, `y < ny`, checked above, and
                // a link's source cell inside the lattice), and the cells are distinct, so it
                // is read and written by this cell alone (AA exclusivity).
                let v = unsafe { *ptr.0.add(slot[i]) };
                term[i].map_or(v, |t| v + t)
            });
            let (sum, jx, jy) = moments(&f);
            let rho = base + sum;
            let eq = equilibrium_stored(sum, rho, jx / rho, jy / rho);
            for i in 0..Q {
                let v = term[i].map_or(eq[i], |t| eq[i] - t);
                // SAFETY: as for the reads above.
                unsafe { *ptr.0.add(slot[i]) = v };
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lbm::Representation;
    use crate::lbm::boundary::{Boundaries, Boundary};
    use crate::lbm::collision::{Bgk, Mrt, MrtRates, Trt};
    use crate::lbm::distributions::noisy_lattice;
    use crate::lbm::kernel::{FieldForce, stream_collide};

    fn compare<Op: Collide<f64>>(b: &Boundaries, op: &Op, nx: usize, ny: usize) {
        let edges = Edges::<f64>::new(nx, ny, b, Representation::Raw);
        let start = noisy_lattice(nx, ny, 99);
        let fx: Vec<f64> = (0..nx * ny).map(|k| 1e-5 * (k % 7) as f64).collect();
        let fy: Vec<f64> = (0..nx * ny).map(|k| -1e-5 * (k % 5) as f64).collect();
        let force = FieldForce { fx: &fx, fy: &fy, body: (1e-6, 0.0) };
        let mut pull = start.clone();
        let mut scratch = Distributions::zeros(nx, ny);
        let mut aa = streamed(&start, &edges);
        for step in 1..=7u32 {
            stream_collide(&pull, &mut scratch, &edges, op, &force);
            std::mem::swap(&mut pull, &mut scratch);
            if step % 2 == 1 {
                even_step(&mut aa, op, &force);
            } else {
                odd_step(&mut aa, &edges, op, &force);
            }
            let odd = step % 2 == 1;
            for y in 0..ny {
                for x in 0..nx {
                    let got = post_collision(&aa, &edges, x, y, odd);
                    let want = pull.cell(x, y);
                    if odd {
                        assert_eq!(got, want, "step {step} cell ({x}, {y})");
                    } else {
                        for i in 0..Q {
                            assert!((got[i] - want[i]).abs() <= 1e-16, "step {step} ({x},{y}) {i}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn in_place_equals_pull_bit_for_bit() {
        let channel = Boundaries {
            left: Boundary::Periodic,
            right: Boundary::Periodic,
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Wall { velocity: [0.05, 0.0] },
        };
        let closed = Boundaries {
            left: Boundary::VelocityInlet { profile: vec![[0.02, 0.01]; 13] },
            right: Boundary::Wall { velocity: [0.0, -0.01] },
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Periodic,
        };
        let closed = Boundaries { bottom: Boundary::Periodic, ..closed };
        for b in [Boundaries::periodic(), channel, closed] {
            compare(&b, &Bgk::new(0.7), 37, 13);
            compare(&b, &Trt::new(0.7, 3.0 / 16.0), 37, 13);
            compare(&b, &Mrt::new(0.7, MrtRates::default()), 37, 13);
            compare(&b, &Trt::new(0.6, 0.25), 2, 5);
        }
    }
}
