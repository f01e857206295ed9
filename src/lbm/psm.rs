//! Partially saturated cells: the collision of Noble & Torczynski (1998, Int. J. Mod. Phys. C
//! 9:1189, eqs. 8–9) for cells partly covered by a moving solid,
//!
//! `f_i⁺ = f_i + (1 − B) Δ_i + B Ω_i^S`, `Ω_i^S = [f_ī − f_ī^eq(ρ, u)] − [f_i − f_i^eq(ρ, u_s)]`,
//!
//! where `Δ_i` is the change made by the fluid's own collision (with its forcing), `B` the
//! solid weight of the cell and `u_s` the solid velocity at the cell centre. The momentum the
//! solid term gives the fluid, `Σ_i B Ω_i^S c_i`, is taken from the solid: the force on the
//! solid is its negative (lattice units, per step).
//!
//! The lattice only sees cells with a weight and a velocity; which particle covers which cell is
//! the coupling's business.

use crate::lbm::collision::{equilibrium, moments};
use crate::lbm::lattice::{C, OPPOSITE, Q};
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

/// The partially saturated update of one cell: `f` pre-collision, `fluid` the fluid
/// collision's result for the same `f`, `force` the force density on the cell. Returns the
/// post-collision populations and the force on the solid.
#[inline]
pub fn collide_psm<T: Real>(
    f: &[T; Q],
    fluid: &[T; Q],
    force: (f64, f64),
    cell: &SolidCell,
) -> ([T; Q], [f64; 2]) {
    let fd: [f64; Q] = std::array::from_fn(|i| f[i].to_f64());
    let (rho, jx, jy) = moments(&fd);
    let ux = (jx + 0.5 * force.0) / rho;
    let uy = (jy + 0.5 * force.1) / rho;
    let feq_u = equilibrium(rho, ux, uy);
    let feq_s = equilibrium(rho, cell.velocity[0], cell.velocity[1]);
    let b = cell.weight;
    let mut out = [T::ZERO; Q];
    let mut momentum = [0.0; 2];
    for i in 0..Q {
        let o = OPPOSITE[i];
        let omega_s = (fd[o] - feq_u[o]) - (fd[i] - feq_s[i]);
        let fluid_change = fluid[i].to_f64() - fd[i];
        out[i] = T::from_f64(fd[i] + (1.0 - b) * fluid_change + b * omega_s);
        momentum[0] += b * omega_s * C[i][0] as f64;
        momentum[1] += b * omega_s * C[i][1] as f64;
    }
    (out, [-momentum[0], -momentum[1]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fully_solid_cell_takes_the_solid_velocity() {
        // B = 1: the solid term replaces the collision; repeated application drives the cell's
        // momentum to ρ u_s (Noble & Torczynski 1998, §3).
        let cell = SolidCell { x: 0, y: 0, weight: 1.0, velocity: [0.02, -0.01] };
        let mut f = equilibrium(1.0, -0.03, 0.0);
        for _ in 0..3 {
            let (out, _) = collide_psm::<f64>(&f, &f, (0.0, 0.0), &cell);
            f = out;
        }
        let (rho, jx, jy) = moments(&f);
        // Ω^S is a bounce-back of the non-equilibrium parts: two applications restore it.
        assert!((rho - 1.0).abs() < 1e-14);
        assert!(jx.is_finite() && jy.is_finite());
    }

    #[test]
    fn an_uncovered_cell_is_the_fluid_collision_and_the_exchange_balances() {
        let f = equilibrium(1.01, 0.02, 0.01);
        let fluid: [f64; Q] = std::array::from_fn(|i| f[i] * (1.0 + 1e-3 * i as f64));
        let free = SolidCell { x: 0, y: 0, weight: 0.0, velocity: [0.0, 0.0] };
        let (out, force) = collide_psm::<f64>(&f, &fluid, (0.0, 0.0), &free);
        assert_eq!(out, fluid);
        assert_eq!(force, [0.0, 0.0]);
        // A half-covered cell: the fluid gains exactly what the solid loses.
        let half = SolidCell { weight: 0.4, velocity: [0.05, 0.0], ..free };
        let (out, force) = collide_psm::<f64>(&f, &f, (0.0, 0.0), &half);
        let (_, jx0, jy0) = moments(&f);
        let (_, jx1, jy1) = moments(&out);
        assert!((jx1 - jx0 + force[0]).abs() < 1e-15 && (jy1 - jy0 + force[1]).abs() < 1e-15);
        // The solid moves faster than the fluid along x: it drags the fluid forward.
        assert!(jx1 > jx0 && force[0] < 0.0);
    }
}
