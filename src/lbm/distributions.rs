//! [`Distributions`]: the one type that knows how populations are laid out in memory.
//!
//! Row-blocked structure of arrays: the nine planes of a row are contiguous, `index =
//! (y·9 + i)·stride + x`. A destination row is one disjoint `9·stride` chunk, so rows can be
//! written in parallel without locks, and reads along x are unit-stride.
//!
//! The stride is `nx` padded to a whole, odd number of 64-byte cache lines: a sweep reads and
//! writes 27 plane rows at once (9 planes of 3 rows), and were their distance a multiple of
//! 4 KiB (`nx` = 1024 in f64, say) they would all fall in the same few sets of the L1 cache and
//! evict one another (and 4K-alias between loads and stores), at 60 % of the speed of a
//! neighbouring width. With an odd line count, any 64 consecutive plane rows fall in 64
//! different sets. The padding values are zero and no kernel reads or writes them.

use crate::lbm::lattice::Q;
use crate::math::Real;

/// Populations `f_i(x, y)` of a `nx × ny` D2Q9 lattice as stored (lattice units; `f_i` or
/// `f_i − w_i`, see [`crate::lbm::Representation`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Distributions<T> {
    nx: usize,
    ny: usize,
    stride: usize,
    data: Vec<T>,
}

/// Bytes in a cache line (64 on every x86-64 and most AArch64 cores).
const LINE_BYTES: usize = 64;

/// The plane stride for rows of `nx` values of `bytes` bytes: the least whole, odd number of
/// cache lines that holds `nx` (see the module docs).
pub(crate) fn padded_stride(nx: usize, bytes: usize) -> usize {
    let per_line = (LINE_BYTES / bytes).max(1);
    let lines = nx.div_ceil(per_line).max(1);
    (lines | 1).saturating_mul(per_line)
}

/// Bytes of one population buffer of an `nx × ny` lattice in a float of `float_bytes` bytes,
/// padding included ([`Distributions::bytes`] of such a buffer).
pub fn buffer_bytes(nx: usize, ny: usize, float_bytes: usize) -> u64 {
    // Saturating: validation asks this of any lattice, before it is known to fit.
    (padded_stride(nx, float_bytes) as u64)
        .saturating_mul(ny as u64)
        .saturating_mul((Q * float_bytes) as u64)
}

impl<T: Real> Distributions<T> {
    /// A lattice filled with zeros.
    pub fn zeros(nx: usize, ny: usize) -> Self {
        let stride = padded_stride(nx, T::BYTES);
        Distributions { nx, ny, stride, data: vec![T::ZERO; stride * ny * Q] }
    }

    /// Lattice width in cells.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Lattice height in cells.
    pub fn ny(&self) -> usize {
        self.ny
    }

    /// Values from one plane row to the next (`nx` padded, see the module docs).
    #[inline(always)]
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Values in one row of nine planes, `9·stride`.
    #[inline(always)]
    pub fn row_len(&self) -> usize {
        Q * self.stride
    }

    #[inline(always)]
    pub(crate) fn index(&self, x: usize, y: usize, i: usize) -> usize {
        (y * Q + i) * self.stride + x
    }

    /// `f_i(x, y)`.
    #[inline(always)]
    pub fn get(&self, x: usize, y: usize, i: usize) -> T {
        self.data[self.index(x, y, i)]
    }

    /// Sets `f_i(x, y)`.
    #[inline(always)]
    pub fn set(&mut self, x: usize, y: usize, i: usize, v: T) {
        let k = self.index(x, y, i);
        self.data[k] = v;
    }

    /// The nine populations of one cell.
    #[inline(always)]
    pub fn cell(&self, x: usize, y: usize) -> [T; 9] {
        std::array::from_fn(|i| self.get(x, y, i))
    }

    /// Plane `i` of row `y` (length `nx`).
    #[inline(always)]
    pub fn plane(&self, y: usize, i: usize) -> &[T] {
        let start = self.index(0, y, i);
        &self.data[start..start + self.nx]
    }

    /// All rows as one slice, row-blocked (`9·stride` values per row).
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// Mutable rows, row-blocked (`9·stride` values per row; the padding must stay zero).
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Memory held [bytes].
    pub fn bytes(&self) -> usize {
        self.data.len() * T::BYTES
    }
}

/// A lattice of equilibria with pseudo-random density and velocity (deterministic in
/// `seed`), for kernel tests.
#[cfg(test)]
pub(crate) fn noisy_lattice(nx: usize, ny: usize, seed: u64) -> Distributions<f64> {
    let mut d = Distributions::zeros(nx, ny);
    let mut s = seed;
    for y in 0..ny {
        for x in 0..nx {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let a = ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.02;
            let feq = crate::lbm::collision::equilibrium(1.0 + a, 0.03 * a.signum(), -0.5 * a);
            for i in 0..Q {
                d.set(x, y, i, feq[i]);
            }
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_row_blocked() {
        let mut d = Distributions::<f64>::zeros(4, 3);
        assert_eq!(d.stride(), 8);
        d.set(2, 1, 5, 7.0);
        assert_eq!(d.as_slice()[(9 + 5) * 8 + 2], 7.0);
        assert_eq!(d.plane(1, 5)[2], 7.0);
        assert_eq!(d.cell(2, 1)[5], 7.0);
        assert_eq!(d.bytes(), 8 * 3 * 9 * 8);
    }

    #[test]
    fn plane_rows_are_an_odd_number_of_cache_lines_apart() {
        // f64: 8 values a line; f32: 16.
        assert_eq!(padded_stride(200, 8), 200); // 25 lines
        assert_eq!(padded_stride(800, 8), 808); // 100 → 101
        assert_eq!(padded_stride(1024, 8), 1032);
        assert_eq!(padded_stride(1000, 8), 1000);
        assert_eq!(padded_stride(200, 4), 208); // 12.5 → 13
        assert_eq!(padded_stride(1, 8), 8);
        for (nx, bytes) in [(37, 8), (4096, 8), (4096, 4), (13, 4)] {
            let s = padded_stride(nx, bytes);
            assert!(
                s >= nx && (s * bytes).is_multiple_of(64) && (s * bytes / 64) % 2 == 1,
                "{nx} {bytes}"
            );
            // 27 plane rows (three rows of nine) in 27 different L1 sets (64 sets of 64 B).
            let sets: std::collections::BTreeSet<usize> =
                (0..27).map(|k| (k * s * bytes / 64) % 64).collect();
            assert_eq!(sets.len(), 27);
        }
    }
}
