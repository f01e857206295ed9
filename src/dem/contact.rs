//! Contact laws and the domain's walls.
//!
//! Linear spring–dashpot normal force `F_n = k_n δ + γ_n δ̇` (Cundall & Strack 1979,
//! Géotechnique 29:47), never attractive, with `γ_n = 2 ζ √(m* k_n)` and the damping ratio `ζ`
//! chosen so that the never-attractive contact realises the requested restitution exactly
//! ([`clipped_damping_ratio`]; the textbook `ζ = −ln e / √(π² + ln² e)` assumes the contact
//! lasts until `δ = 0` and would rebound up to 9 % too fast at e = 0.5); a tangential spring `k_t`
//! whose force is capped by Coulomb friction `|F_t| ≤ μ F_n` (physics references §8.1).

use crate::math::Vec2;

/// Damping ratio `ζ` of a linear spring–dashpot that gives restitution `e` ∈ (0, 1].
pub fn restitution_damping_ratio(e: f64) -> f64 {
    let l = e.ln();
    -l / (std::f64::consts::PI * std::f64::consts::PI + l * l).sqrt()
}

/// Rebound speed ratio and contact duration (in units of `1/ω₀`) of a never-attractive
/// spring–dashpot with damping ratio `ζ`: `δ'' = −δ − 2ζδ'`, `δ(0) = 0`, `δ'(0) = 1`, until the
/// force `δ + 2ζδ'` falls to zero. Integrated with classical Runge–Kutta at `Δt = 10⁻³` and
/// a linear interpolation of the force zero (error ~10⁻⁷ in `e`, ~10⁻⁴ in the duration at
/// ζ = 20; far below the DEM's own time error).
fn clipped_rebound(zeta: f64) -> (f64, f64) {
    let rhs = |d: f64, v: f64| (v, -d - 2.0 * zeta * v);
    let (mut d, mut v, mut t) = (0.0f64, 1.0f64, 0.0f64);
    let h = 1e-3;
    while t < 100.0 {
        let (k1d, k1v) = rhs(d, v);
        let (k2d, k2v) = rhs(d + 0.5 * h * k1d, v + 0.5 * h * k1v);
        let (k3d, k3v) = rhs(d + 0.5 * h * k2d, v + 0.5 * h * k2v);
        let (k4d, k4v) = rhs(d + h * k3d, v + h * k3v);
        let (nd, nv) = (
            d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d),
            v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        );
        let f_old = d + 2.0 * zeta * v;
        let f_new = nd + 2.0 * zeta * nv;
        if t > 0.0 && f_new <= 0.0 {
            // Linear interpolation to the zero of the force.
            let s = f_old / (f_old - f_new);
            return ((v + s * (nv - v)).abs(), t + s * h);
        }
        (d, v, t) = (nd, nv, t + h);
    }
    (0.0, t)
}

/// Damping ratio `ζ` for which the never-attractive spring–dashpot rebounds with restitution
/// `e`, and its contact duration in units of `1/ω₀`. The contact lets go when `k δ + γ δ̇`
/// reaches zero, slightly before `δ` does, so it needs more damping than the textbook
/// `ζ = −ln e/√(π² + ln² e)` (e = 0.2 needs ζ ≈ 0.73; below e ≈ 0.135 it needs ζ > 1). The
/// realised `e(ζ)` falls monotonically on `[0, 20]`, and a bisection inverts it; targets below
/// e ≈ 6e-4 (ζ = 20) are clamped there.
pub fn clipped_damping_ratio(e: f64) -> (f64, f64) {
    if e >= 1.0 {
        return (0.0, std::f64::consts::PI);
    }
    let (mut lo, mut hi) = (0.0, 20.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if clipped_rebound(mid).0 > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let z = 0.5 * (lo + hi);
    (z, clipped_rebound(z).1)
}

/// Effective mass `m_i m_j / (m_i + m_j)`; an infinite mass (a fixed disk or a wall) gives
/// the other.
pub fn effective_mass(mi: f64, mj: f64) -> f64 {
    if mi.is_infinite() {
        mj
    } else if mj.is_infinite() {
        mi
    } else {
        mi * mj / (mi + mj)
    }
}

/// The linear spring–dashpot contact with Coulomb friction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactModel {
    stiffness: f64,
    restitution: f64,
    friction: f64,
    tangential_ratio: f64,
    zeta: f64,
    duration_w0: f64,
}

impl ContactModel {
    /// A contact with normal stiffness `k_n` per unit depth [Pa] (> 0), restitution `e`
    /// ∈ (0, 1], Coulomb friction `μ` (≥ 0), and tangential stiffness ratio `k_t/k_n` (default
    /// 1/3: equal normal and tangential periods for solid disks).
    pub fn new(stiffness: f64, restitution: f64, friction: f64, tangential_ratio: f64) -> Self {
        let (zeta, duration_w0) = clipped_damping_ratio(restitution);
        ContactModel { stiffness, restitution, friction, tangential_ratio, zeta, duration_w0 }
    }

    /// Normal stiffness [Pa].
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// Restitution coefficient.
    pub fn restitution(&self) -> f64 {
        self.restitution
    }

    /// The damping ratio used (see [`clipped_damping_ratio`]).
    pub fn damping_ratio(&self) -> f64 {
        self.zeta
    }

    /// Contact duration [s] for effective mass `m*` [kg/m]: the time the never-attractive
    /// contact lasts, `θ*/ω₀` with `ω₀ = √(k_n/m*)` (`θ* = π` without damping).
    pub fn duration(&self, m_star: f64) -> f64 {
        self.duration_w0 / (self.stiffness / m_star).sqrt()
    }

    /// Normal force magnitude (repulsive, ≥ 0), tangential force on the first body along the
    /// contact tangent, and the new tangential spring elongation, for overlap `δ` [m], normal
    /// relative velocity `v_n` (negative when approaching) [m/s], tangential relative velocity
    /// `v_t` [m/s], the previous elongation `ξ` [m], effective mass `m*` and step `h` [s].
    pub fn force(
        &self,
        overlap: f64,
        vn: f64,
        vt: f64,
        xi: f64,
        m_star: f64,
        h: f64,
    ) -> (f64, f64, f64) {
        let zeta = self.zeta;
        let gamma = 2.0 * zeta * (m_star * self.stiffness).sqrt();
        let fn_mag = (self.stiffness * overlap - gamma * vn).max(0.0);
        let kt = self.tangential_ratio * self.stiffness;
        let xi_trial = xi + vt * h;
        let ft_trial = kt * xi_trial;
        let cap = self.friction * fn_mag;
        if ft_trial.abs() <= cap {
            (fn_mag, ft_trial, xi_trial)
        } else {
            let ft = cap.copysign(ft_trial);
            (fn_mag, ft, if kt > 0.0 { ft / kt } else { 0.0 })
        }
    }
}

/// Positions of the straight walls of the box [m] (a side that is not a wall is `None`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WallSet {
    /// x of the left wall.
    pub left: Option<f64>,
    /// x of the right wall.
    pub right: Option<f64>,
    /// y of the bottom wall.
    pub bottom: Option<f64>,
    /// y of the top wall.
    pub top: Option<f64>,
}

impl WallSet {
    /// Name of wall `k` (0 left, 1 right, 2 bottom, 3 top).
    pub fn name(k: usize) -> &'static str {
        ["left", "right", "bottom", "top"][k.min(3)]
    }

    /// Walls that a disk at `p` with radius `r` overlaps: `(k, (inward normal, overlap))`.
    pub fn overlaps(&self, p: Vec2, r: f64) -> Vec<(usize, (Vec2, f64))> {
        let mut out = Vec::new();
        let walls = [
            (self.left, Vec2::new(1.0, 0.0), p.x),
            (self.right, Vec2::new(-1.0, 0.0), p.x),
            (self.bottom, Vec2::new(0.0, 1.0), p.y),
            (self.top, Vec2::new(0.0, -1.0), p.y),
        ];
        for (k, (pos, normal, coord)) in walls.into_iter().enumerate() {
            if let Some(w) = pos {
                let gap = (coord - w) * (normal.x + normal.y);
                let overlap = r - gap;
                if overlap > 0.0 {
                    out.push((k, (normal, overlap)));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damping_ratio_table() {
        // Physics references §8.1: e = 0.9, 0.7, 0.5, 0.1 → ζ = 0.03352, 0.11281, 0.21545, 0.59116.
        for (e, z) in [(0.9, 0.03352), (0.7, 0.11281), (0.5, 0.21545), (0.1, 0.59116)] {
            assert!((restitution_damping_ratio(e) - z).abs() < 5e-6, "e = {e}");
        }
        assert_eq!(restitution_damping_ratio(1.0), 0.0);
        // The never-attractive contact needs more damping for the same e; without damping it
        // lasts half a period.
        for e in [0.9, 0.5, 0.1] {
            let (z, _) = clipped_damping_ratio(e);
            assert!(z > restitution_damping_ratio(e));
            assert!((clipped_rebound(z).0 - e).abs() < 1e-9);
        }
        assert!((clipped_rebound(0.0).1 - std::f64::consts::PI).abs() < 1e-6);
    }

    #[test]
    fn friction_caps_the_tangential_force() {
        let m = ContactModel::new(1e5, 0.5, 0.3, 1.0 / 3.0);
        let (fn_mag, ft, xi) = m.force(1e-4, 0.0, 10.0, 0.0, 1.0, 1e-3);
        assert!((fn_mag - 10.0).abs() < 1e-12);
        assert!((ft - 3.0).abs() < 1e-12);
        assert!((xi - 3.0 / (1e5 / 3.0)).abs() < 1e-15);
        // Separating fast: no attraction.
        let (fn_mag, _, _) = m.force(1e-6, 10.0, 0.0, 0.0, 1.0, 1e-3);
        assert_eq!(fn_mag, 0.0);
    }

    #[test]
    fn walls_report_overlaps_with_inward_normals() {
        let w = WallSet { left: Some(0.0), right: Some(1.0), bottom: Some(0.0), top: None };
        let o = w.overlaps(Vec2::new(0.05, 0.02), 0.1);
        assert_eq!(o.len(), 2);
        assert_eq!(o[0].0, 0);
        assert!((o[0].1.1 - 0.05).abs() < 1e-15);
        assert_eq!(o[1].1.0, Vec2::new(0.0, 1.0));
        assert!(w.overlaps(Vec2::new(0.5, 0.5), 0.1).is_empty());
    }
}
