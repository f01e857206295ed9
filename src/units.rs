//! SI ↔ lattice unit conversion for a D2Q9 lattice with spacing `h` and time step `Δt`.
//!
//! Lattice units take `h = Δt = 1` and the fluid's reference density as 1. The kinematic
//! viscosity follows from the BGK relation `ν = c_s² (τ − ½) h²/Δt` with `c_s² = 1/3`
//! (Krüger et al., *The Lattice Boltzmann Method*, 2017, eq. 3.77), so fixing `h` and either `Δt`
//! or `τ` fixes the other.

/// Lattice speed of sound squared, `c_s² = 1/3` (lattice units).
pub const CS2: f64 = 1.0 / 3.0;

/// Scales between SI and lattice units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnitSystem {
    /// Lattice spacing `h` [m].
    pub h: f64,
    /// Time step `Δt` [s].
    pub dt: f64,
    /// Reference density `ρ₀` [kg/m³] that maps to lattice density 1.
    pub rho0: f64,
}

impl UnitSystem {
    /// Time step from the relaxation time: `Δt = (τ − ½) h² / (3ν)` [s], for `ν` in m²/s.
    pub fn dt_from_tau(h: f64, nu: f64, tau: f64) -> f64 {
        (tau - 0.5) * CS2 * h * h / nu
    }

    /// Relaxation time from the time step: `τ = ½ + 3 ν Δt / h²` (dimensionless).
    pub fn tau_from_dt(h: f64, nu: f64, dt: f64) -> f64 {
        0.5 + nu * dt / (CS2 * h * h)
    }

    /// Velocity [m/s] → lattice units (`u Δt / h`).
    pub fn velocity_to_lattice(&self, u: f64) -> f64 {
        u * self.dt / self.h
    }

    /// Lattice velocity → m/s.
    pub fn velocity_to_si(&self, u: f64) -> f64 {
        u * self.h / self.dt
    }

    /// Kinematic viscosity [m²/s] → lattice units (`ν Δt / h²`).
    pub fn viscosity_to_lattice(&self, nu: f64) -> f64 {
        nu * self.dt / (self.h * self.h)
    }

    /// Force density [N/m³] → lattice force density (`f Δt² / (ρ₀ h)`).
    pub fn force_density_to_lattice(&self, f: f64) -> f64 {
        f * self.dt * self.dt / (self.rho0 * self.h)
    }

    /// Acceleration [m/s²] → lattice units (`a Δt² / h`).
    pub fn acceleration_to_lattice(&self, a: f64) -> f64 {
        a * self.dt * self.dt / self.h
    }

    /// Lattice force per unit depth → N/m (2D: force on a body per metre of depth).
    pub fn force_per_depth_to_si(&self, f: f64) -> f64 {
        f * self.rho0 * self.h * self.h * self.h / (self.dt * self.dt)
    }

    /// Lattice torque per unit depth → N·m/m.
    pub fn torque_per_depth_to_si(&self, t: f64) -> f64 {
        self.force_per_depth_to_si(t) * self.h
    }

    /// Gauge pressure [Pa] → lattice density, `ρ = 1 + p / (ρ₀ c_s² (h/Δt)²)`.
    pub fn pressure_to_lattice_density(&self, p: f64) -> f64 {
        let c = self.h / self.dt;
        1.0 + p / (self.rho0 * CS2 * c * c)
    }

    /// Lattice density → gauge pressure [Pa], the inverse of
    /// [`UnitSystem::pressure_to_lattice_density`].
    pub fn lattice_density_to_pressure(&self, rho: f64) -> f64 {
        let c = self.h / self.dt;
        (rho - 1.0) * self.rho0 * CS2 * c * c
    }

    /// Lattice Mach number `Ma = u_lattice / c_s` of a speed [m/s].
    pub fn mach(&self, u: f64) -> f64 {
        self.velocity_to_lattice(u) / CS2.sqrt()
    }
}

/// Cell Reynolds number `u h / ν` of a speed [m/s] on spacing `h` [m] with viscosity `ν` [m²/s].
pub fn cell_reynolds(u: f64, h: f64, nu: f64) -> f64 {
    u * h / nu
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tau_and_dt_are_inverse() {
        // Seed settling benchmark: h = 0.1 mm, ν = 1e-5 m²/s, τ = 0.8 → Δt = 1e-4 s.
        let dt = UnitSystem::dt_from_tau(1e-4, 1e-5, 0.8);
        assert!((dt - 1e-4).abs() < 1e-16);
        let tau = UnitSystem::tau_from_dt(1e-4, 1e-5, dt);
        assert!((tau - 0.8).abs() < 1e-14);
    }

    #[test]
    fn migration_case_mach() {
        // Seed §3.3: h = 0.1 mm, Δt = 3.33e-8 s, u = 5.1 m/s → Ma ≈ 0.003.
        let u = UnitSystem { h: 1e-4, dt: 3.33e-8, rho0: 1000.0 };
        let ma = u.mach(5.1);
        assert!((ma - 5.1 * 3.33e-8 / 1e-4 * 3f64.sqrt()).abs() < 1e-12);
        assert!(ma > 0.0029 && ma < 0.0030);
    }

    #[test]
    fn pressure_round_trip() {
        let u = UnitSystem { h: 1e-4, dt: 1e-4, rho0: 1000.0 };
        let rho = u.pressure_to_lattice_density(12.5);
        assert!((u.lattice_density_to_pressure(rho) - 12.5).abs() < 1e-9);
    }
}
