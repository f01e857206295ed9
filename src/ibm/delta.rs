//! Discrete delta kernels `φ(r)` of the immersed boundary method, in lattice units (`h = 1`):
//! `δ_h(x) = φ(x) φ(y)` (Peskin 2002, Acta Numerica 11:479, §6; Roma, Peskin & Berger 1999,
//! J. Comput. Phys. 153:509, eq. 22).

/// A regularised delta function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeltaKernel {
    /// 2-point hat `1 − |r|` (support 2 cells).
    Hat2,
    /// 3-point kernel of Roma et al. 1999 (support 3 cells).
    Roma3,
    /// 4-point kernel of Peskin 2002, eq. 6.27 (support 4 cells); the default.
    Peskin4,
    /// 4-point cosine `(1 + cos(π r/2))/4` (support 4 cells).
    Cosine4,
}

impl DeltaKernel {
    /// Half-width of the support in cells.
    pub fn half_width(self) -> f64 {
        match self {
            DeltaKernel::Hat2 => 1.0,
            DeltaKernel::Roma3 => 1.5,
            DeltaKernel::Peskin4 | DeltaKernel::Cosine4 => 2.0,
        }
    }

    /// Nodes the 1D stencil touches (2, 3 or 4).
    pub fn width(self) -> usize {
        (2.0 * self.half_width()) as usize
    }

    /// The name as in scenarios (`hat2`, `roma3`, `peskin4`, `cosine4`).
    pub fn name(self) -> &'static str {
        match self {
            DeltaKernel::Hat2 => "hat2",
            DeltaKernel::Roma3 => "roma3",
            DeltaKernel::Peskin4 => "peskin4",
            DeltaKernel::Cosine4 => "cosine4",
        }
    }

    /// `φ(r)` for a distance `r` in cells.
    pub fn phi(self, r: f64) -> f64 {
        let r = r.abs();
        match self {
            DeltaKernel::Hat2 => (1.0 - r).max(0.0),
            DeltaKernel::Roma3 => {
                if r <= 0.5 {
                    (1.0 + (1.0 - 3.0 * r * r).sqrt()) / 3.0
                } else if r <= 1.5 {
                    let s = 1.0 - 3.0 * (1.0 - r) * (1.0 - r);
                    (5.0 - 3.0 * r - s.max(0.0).sqrt()) / 6.0
                } else {
                    0.0
                }
            }
            DeltaKernel::Peskin4 => {
                if r <= 1.0 {
                    (3.0 - 2.0 * r + (1.0 + 4.0 * r - 4.0 * r * r).sqrt()) / 8.0
                } else if r <= 2.0 {
                    let s = -7.0 + 12.0 * r - 4.0 * r * r;
                    (5.0 - 2.0 * r - s.max(0.0).sqrt()) / 8.0
                } else {
                    0.0
                }
            }
            DeltaKernel::Cosine4 => {
                if r <= 2.0 {
                    0.25 * (1.0 + (std::f64::consts::PI * r / 2.0).cos())
                } else {
                    0.0
                }
            }
        }
    }

    /// The 1D stencil of a point at coordinate `s` (cell centres at integers): the first node
    /// index and the weights of `width()` consecutive nodes.
    pub fn stencil(self, s: f64) -> (i64, [f64; 4]) {
        let w = self.width();
        let first = (s - self.half_width()).floor() as i64 + 1;
        let mut out = [0.0; 4];
        for (k, o) in out.iter_mut().enumerate().take(w) {
            *o = self.phi(s - (first + k as i64) as f64);
        }
        (first, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [DeltaKernel; 4] =
        [DeltaKernel::Hat2, DeltaKernel::Roma3, DeltaKernel::Peskin4, DeltaKernel::Cosine4];

    #[test]
    fn kernels_are_partitions_of_unity_with_zero_first_moment() {
        // Σ_j φ(s − j) = 1 for every shift (all four); Σ_j (s − j) φ(s − j) = 0 (hat, Roma,
        // Peskin: the moment conditions of Peskin 2002, §6). Tolerance 1e-14.
        for k in ALL {
            for n in 0..1000 {
                let s = 10.0 + n as f64 / 997.0;
                let (first, w) = k.stencil(s);
                let sum: f64 = w.iter().sum();
                assert!((sum - 1.0).abs() < 1e-14, "{k:?} s = {s}: Σφ = {sum}");
                if k != DeltaKernel::Cosine4 {
                    let m1: f64 =
                        (0..k.width()).map(|j| (s - (first + j as i64) as f64) * w[j]).sum();
                    assert!(m1.abs() < 1e-14, "{k:?} s = {s}: first moment {m1}");
                }
                // The stencil covers the whole support.
                assert_eq!(k.phi(s - (first - 1) as f64), 0.0, "{k:?}");
                assert_eq!(k.phi(s - (first + k.width() as i64) as f64), 0.0, "{k:?}");
            }
        }
    }

    #[test]
    fn kernels_are_continuous_and_peak_at_zero() {
        for k in ALL {
            let mut prev = k.phi(-2.5);
            for n in 1..=5000 {
                let r = -2.5 + n as f64 * 1e-3;
                let v = k.phi(r);
                assert!((v - prev).abs() < 2e-3, "{k:?} jumps at r = {r}");
                assert!(v >= 0.0 && v <= k.phi(0.0) + 1e-15);
                prev = v;
            }
        }
    }
}
