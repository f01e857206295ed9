//! The immersed moving boundary (IMB, Noble & Torczynski 1998, Int. J. Mod. Phys. C 9:1189)
//! building blocks: exact solid fractions of cells covered by disks ([`solid_fraction`]) and
//! the weighting of the solid collision term.

pub mod solid_fraction;

pub use solid_fraction::{cell_fraction, for_each_covered_cell};

/// Weighting of the solid collision term by the solid fraction `ε`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weighting {
    /// `B = ε (τ − ½) / ((1 − ε) + (τ − ½))` (Noble & Torczynski 1998, eq. 9); the default.
    NobleTorczynski,
    /// `B = ε` (the simpler linear weighting, used near τ = ½ where the first vanishes for
    /// partly covered cells).
    Linear,
}

impl Weighting {
    /// `B(ε, τ)` ∈ [0, 1].
    pub fn weight(self, eps: f64, tau: f64) -> f64 {
        match self {
            Weighting::NobleTorczynski => {
                let t = tau - 0.5;
                eps * t / ((1.0 - eps) + t)
            }
            Weighting::Linear => eps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_span_fluid_to_solid_monotonically() {
        for w in [Weighting::NobleTorczynski, Weighting::Linear] {
            for tau in [0.50001, 0.6, 1.0, 2.0] {
                assert_eq!(w.weight(0.0, tau), 0.0);
                assert!((w.weight(1.0, tau) - 1.0).abs() < 1e-15);
                let mut prev = 0.0;
                for k in 1..=100 {
                    let b = w.weight(k as f64 / 100.0, tau);
                    assert!(b >= prev && b <= 1.0);
                    prev = b;
                }
            }
        }
        // Near τ = ½ the Noble–Torczynski weight of a half-covered cell nearly vanishes.
        assert!(Weighting::NobleTorczynski.weight(0.5, 0.50001) < 1e-4);
    }
}
