//! [`Distributions`]: the one type that knows how populations are laid out in memory.
//!
//! Row-blocked structure of arrays: the nine planes of a row are contiguous, `index =
//! (y·9 + i)·nx + x`. A destination row is one disjoint `9·nx` chunk, so rows can be written in
//! parallel without locks, and reads along x are unit-stride.

use crate::lbm::lattice::Q;
use crate::math::Real;

/// Populations `f_i(x, y)` of a `nx × ny` D2Q9 lattice as stored (lattice units; `f_i` or
/// `f_i − w_i`, see [`crate::lbm::Representation`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Distributions<T> {
    nx: usize,
    ny: usize,
    data: Vec<T>,
}

impl<T: Real> Distributions<T> {
    /// A lattice filled with zeros.
    pub fn zeros(nx: usize, ny: usize) -> Self {
        Distributions { nx, ny, data: vec![T::ZERO; nx * ny * Q] }
    }

    /// Lattice width in cells.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Lattice height in cells.
    pub fn ny(&self) -> usize {
        self.ny
    }

    #[inline(always)]
    pub(crate) fn index(&self, x: usize, y: usize, i: usize) -> usize {
        (y * Q + i) * self.nx + x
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

    /// All rows as one slice, row-blocked (`9·nx` values per row).
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// Mutable rows, row-blocked (`9·nx` values per row).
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
        d.set(2, 1, 5, 7.0);
        assert_eq!(d.as_slice()[(9 + 5) * 4 + 2], 7.0);
        assert_eq!(d.plane(1, 5)[2], 7.0);
        assert_eq!(d.cell(2, 1)[5], 7.0);
        assert_eq!(d.bytes(), 4 * 3 * 9 * 8);
    }
}
