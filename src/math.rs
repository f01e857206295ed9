//! Numeric primitives shared by every solver: the storage float trait [`Real`] and a small
//! 2-vector [`Vec2`]. This is the only module that decides which float types the kernels accept.

use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point type the lattice can be stored in (`f64`, or `f32` in the shifted form:
/// [`crate::lbm::Precision`]).
///
/// The arithmetic is IEEE-754, contracted only where a kernel asks for it with [`Real::fma`],
/// so results are reproducible bit for bit whatever the vector width or thread count (a build
/// for a CPU without fused multiply–add rounds those products separately: the same on every
/// run of that build, not bit for bit the same as a build with it).
pub trait Real:
    Copy
    + Send
    + Sync
    + Debug
    + Default
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Sum
    + 'static
{
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// Name of the type as users select it (`"f64"`, `"f32"`).
    const NAME: &'static str;
    /// Size of one value in bytes.
    const BYTES: usize;
    /// Converts from `f64`, rounding to nearest.
    fn from_f64(v: f64) -> Self;
    /// Widens to `f64` exactly.
    fn to_f64(self) -> f64;
    /// `true` unless NaN or infinite.
    fn is_finite(self) -> bool;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Values in one of the target's vector registers ([`VECTOR_BYTES`] / [`Real::BYTES`]):
    /// the kernels' block width, up to 8 cells (16 f32 lanes compile to spills).
    const LANES: usize = VECTOR_BYTES / Self::BYTES;
    /// `self · a + b`, fused (one rounding) where the target has fused multiply–add, else
    /// `self · a` rounded then `+ b` (a call to a software fma would cost tens of cycles).
    fn fma(self, a: Self, b: Self) -> Self;
    /// Saves or restores `data` under `name` in its own precision ([`crate::state`]).
    fn visit(v: &mut dyn crate::state::Visit, name: &str, data: &mut [Self]);
}

/// Bytes in one vector register of the build's target: 64 with AVX-512, else 32 (AVX2, and
/// the scalar fallback, whose blocks the compiler unrolls).
pub const VECTOR_BYTES: usize = if cfg!(target_feature = "avx512f") { 64 } else { 32 };

macro_rules! impl_real {
    ($t:ty, $name:literal, $visit:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAME: &'static str = $name;
            const BYTES: usize = std::mem::size_of::<$t>();
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn fma(self, a: Self, b: Self) -> Self {
                if cfg!(target_feature = "fma") { self.mul_add(a, b) } else { self * a + b }
            }
            fn visit(v: &mut dyn crate::state::Visit, name: &str, data: &mut [Self]) {
                v.$visit(name, data)
            }
        }
    };
}
impl_real!(f64, "f64", f64s);
impl_real!(f32, "f32", f32s);

/// `L` values of one float side by side, with the arithmetic applied lane by lane: a block of
/// `L` lattice cells, one value each. Every operator is a loop over a fixed-size array, which
/// the compiler turns into one vector instruction when `L` values fill a register
/// ([`Real::LANES`]); with `L = 1` it is the scalar code, so blocks and single cells execute the
/// same IEEE operations in the same order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<T, const L: usize>(pub [T; L]);

impl<T: Real, const L: usize> Lanes<T, L> {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: T) -> Self {
        Lanes([v; L])
    }

    /// The constant `v` (rounded to `T`) in every lane.
    #[inline(always)]
    pub fn of(v: f64) -> Self {
        Lanes([T::from_f64(v); L])
    }

    /// `self · a + b` lane by lane ([`Real::fma`]).
    #[inline(always)]
    pub fn fma(self, a: Self, b: Self) -> Self {
        let mut out = self.0;
        for l in 0..L {
            out[l] = self.0[l].fma(a.0[l], b.0[l]);
        }
        Lanes(out)
    }
}

macro_rules! lanes_op {
    ($tr:ident, $m:ident, $op:tt) => {
        impl<T: Real, const L: usize> $tr for Lanes<T, L> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, o: Self) -> Self {
                let mut out = self.0;
                for l in 0..L {
                    out[l] = self.0[l] $op o.0[l];
                }
                Lanes(out)
            }
        }
    };
}
lanes_op!(Add, add, +);
lanes_op!(Sub, sub, -);
lanes_op!(Mul, mul, *);
lanes_op!(Div, div, /);

impl<T: Real, const L: usize> Neg for Lanes<T, L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut out = self.0;
        for v in &mut out {
            *v = -*v;
        }
        Lanes(out)
    }
}

/// Saves or restores a fixed-length array of 2-vectors under `name` as `2n` values `x0, y0, x1,
/// …` ([`crate::state`]).
pub fn visit_vec2s(v: &mut dyn crate::state::Visit, name: &str, data: &mut [Vec2]) {
    let mut flat: Vec<f64> = data.iter().flat_map(|p| [p.x, p.y]).collect();
    v.f64s(name, &mut flat);
    if v.restoring() {
        for (p, c) in data.iter_mut().zip(flat.chunks_exact(2)) {
            *p = Vec2::new(c[0], c[1]);
        }
    }
}

/// A 2-vector of `f64` (SI or lattice units, as the holder documents).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec2 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
}

impl Vec2 {
    /// The zero vector.
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };

    /// Builds a vector from its components.
    pub const fn new(x: f64, y: f64) -> Self {
        Vec2 { x, y }
    }

    /// Euclidean norm.
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }

    /// Dot product.
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }

    /// z component of the 2D cross product `self × o`.
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    /// The vector scaled by `s`.
    pub fn scale(self, s: f64) -> Vec2 {
        Vec2::new(self.x * s, self.y * s)
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}

impl From<[f64; 2]> for Vec2 {
    fn from(a: [f64; 2]) -> Self {
        Vec2::new(a[0], a[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vec2_algebra() {
        let a = Vec2::new(3.0, 4.0);
        let b = Vec2::new(-1.0, 2.0);
        assert_eq!(a.norm(), 5.0);
        assert_eq!(a.dot(b), 5.0);
        assert_eq!(a.cross(b), 10.0);
        assert_eq!(a + b, Vec2::new(2.0, 6.0));
        assert_eq!(a - b, Vec2::new(4.0, 2.0));
    }

    #[test]
    fn lanes_compute_lane_by_lane() {
        let a = Lanes([1.0f64, 2.0, 3.0, 4.0]);
        let b = Lanes([0.5, -1.0, 2.0, 0.25]);
        assert_eq!(a + b, Lanes([1.5, 1.0, 5.0, 4.25]));
        assert_eq!(a - b, Lanes([0.5, 3.0, 1.0, 3.75]));
        assert_eq!(a * b, Lanes([0.5, -2.0, 6.0, 1.0]));
        assert_eq!(a / b, Lanes([2.0, -2.0, 1.5, 16.0]));
        assert_eq!(-a, Lanes([-1.0, -2.0, -3.0, -4.0]));
        assert_eq!(a.fma(b, Lanes::splat(1.0)), Lanes([1.5, -1.0, 7.0, 2.0]));
        // One rounding where the target fuses: (1 + 2⁻³⁰)² − 1 keeps its 2⁻⁶⁰ term.
        let x = 1.0 + 2f64.powi(-30);
        let fused = x.fma(x, -1.0);
        if cfg!(target_feature = "fma") {
            assert_eq!(fused, 2f64.powi(-29) + 2f64.powi(-60));
        } else {
            assert_eq!(fused, x * x - 1.0);
        }
    }

    #[test]
    fn real_round_trips() {
        assert_eq!(f64::from_f64(0.1).to_f64(), 0.1);
        assert_eq!(f32::from_f64(0.5).to_f64(), 0.5);
        assert!(!f64::NAN.is_finite());
    }
}
