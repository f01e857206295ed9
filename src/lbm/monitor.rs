//! Field statistics and the divergence monitor.
//!
//! One parallel read pass over the post-collision populations gives the total mass, kinetic
//! energy, mean velocity, peak speed and Mach number, and the first cell (in row-major order)
//! that is non-finite, outside the density band, or above the Mach limit. Per-row partials are
//! reduced in row order, so the figures do not depend on the thread count.

use rayon::prelude::*;

use crate::lbm::lattice::{C, Q};
use crate::math::Real;

/// Bounds that a healthy run stays within (lattice units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonitorLimits {
    /// Lowest admissible lattice density (default 0.5).
    pub density_min: f64,
    /// Highest admissible lattice density (default 1.5).
    pub density_max: f64,
    /// Highest admissible Mach number `|u|/c_s` (default 0.4, the stability limit).
    pub mach_max: f64,
}

impl Default for MonitorLimits {
    fn default() -> Self {
        MonitorLimits {
            density_min: 0.5,
            density_max: 1.5,
            mach_max: crate::lbm::MACH_STABILITY_LIMIT,
        }
    }
}

/// The quantity that left its admissible range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// A population, the density or the velocity is NaN or infinite.
    NonFinite,
    /// The lattice density left `[density_min, density_max]`.
    Density,
    /// The Mach number exceeded `mach_max`.
    Mach,
}

impl Quantity {
    /// Short machine-readable name (`non_finite`, `density`, `mach`).
    pub fn name(self) -> &'static str {
        match self {
            Quantity::NonFinite => "non_finite",
            Quantity::Density => "density",
            Quantity::Mach => "mach",
        }
    }
}

/// The first offending cell found by the monitor.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Cell column.
    pub x: usize,
    /// Cell row.
    pub y: usize,
    /// What went wrong.
    pub quantity: Quantity,
    /// The offending value (lattice units; NaN for non-finite).
    pub value: f64,
    /// The limit it crossed.
    pub limit: f64,
}

/// Whole-field figures at one instant (lattice units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FieldStats {
    /// Total mass `Σ ρ` (lattice units, cells × density).
    pub mass: f64,
    /// Kinetic energy `Σ ½ ρ |u|²`.
    pub kinetic_energy: f64,
    /// Volume-averaged velocity `(Σ u)/N`.
    pub mean_velocity: [f64; 2],
    /// Largest `|u|`.
    pub max_speed: f64,
    /// Smallest and largest density.
    pub density_range: [f64; 2],
}

impl FieldStats {
    /// Largest Mach number `max|u|/c_s`.
    pub fn max_mach(&self) -> f64 {
        self.max_speed * 3f64.sqrt()
    }
}

#[derive(Clone, Copy)]
struct Partial {
    mass: f64,
    ke: f64,
    ux: f64,
    uy: f64,
    max_u2: f64,
    rho_min: f64,
    rho_max: f64,
}

/// Scans a lattice given a reader of each cell's post-collision populations and a velocity
/// correction
/// `(ρ, j) → u` that removes the half force; `base` is the rest density `ρ_b` of the stored
/// form ([`crate::lbm::Representation`]). Returns the stats, and the first violation if any.
pub(crate) fn scan<T: Real>(
    cell: &(impl Fn(usize, usize) -> [T; Q] + Sync),
    base: f64,
    nx: usize,
    ny: usize,
    velocity: &(impl Fn(usize, usize, f64, f64, f64) -> (f64, f64) + Sync),
    limits: &MonitorLimits,
) -> (FieldStats, Option<Violation>) {
    let mach2_max = limits.mach_max * limits.mach_max / 3.0;
    let rows: Vec<(Partial, Option<Violation>)> = (0..ny)
        .into_par_iter()
        .map(|y| {
            let mut p = Partial {
                mass: 0.0,
                ke: 0.0,
                ux: 0.0,
                uy: 0.0,
                max_u2: 0.0,
                rho_min: f64::INFINITY,
                rho_max: f64::NEG_INFINITY,
            };
            let mut first = None;
            for x in 0..nx {
                let mut sum = 0.0;
                let mut jx = 0.0;
                let mut jy = 0.0;
                let f = cell(x, y);
                for i in 0..Q {
                    let v = f[i].to_f64();
                    sum += v;
                    jx += C[i][0] as f64 * v;
                    jy += C[i][1] as f64 * v;
                }
                let rho = base + sum;
                let (ux, uy) = velocity(x, y, rho, jx, jy);
                let u2 = ux * ux + uy * uy;
                p.mass += rho;
                p.ke += 0.5 * rho * u2;
                p.ux += ux;
                p.uy += uy;
                if u2 > p.max_u2 {
                    p.max_u2 = u2;
                }
                p.rho_min = p.rho_min.min(rho);
                p.rho_max = p.rho_max.max(rho);
                if first.is_none() {
                    first = if !(rho.is_finite() && u2.is_finite()) {
                        Some(Violation {
                            x,
                            y,
                            quantity: Quantity::NonFinite,
                            value: f64::NAN,
                            limit: f64::NAN,
                        })
                    } else if rho < limits.density_min {
                        Some(Violation {
                            x,
                            y,
                            quantity: Quantity::Density,
                            value: rho,
                            limit: limits.density_min,
                        })
                    } else if rho > limits.density_max {
                        Some(Violation {
                            x,
                            y,
                            quantity: Quantity::Density,
                            value: rho,
                            limit: limits.density_max,
                        })
                    } else if u2 > mach2_max {
                        Some(Violation {
                            x,
                            y,
                            quantity: Quantity::Mach,
                            value: (3.0 * u2).sqrt(),
                            limit: limits.mach_max,
                        })
                    } else {
                        None
                    };
                }
            }
            (p, first)
        })
        .collect();
    let n = (nx * ny) as f64;
    let mut stats =
        FieldStats { density_range: [f64::INFINITY, f64::NEG_INFINITY], ..Default::default() };
    let mut max_u2: f64 = 0.0;
    let mut violation = None;
    for (p, v) in rows {
        stats.mass += p.mass;
        stats.kinetic_energy += p.ke;
        stats.mean_velocity[0] += p.ux;
        stats.mean_velocity[1] += p.uy;
        max_u2 = max_u2.max(p.max_u2);
        stats.density_range[0] = stats.density_range[0].min(p.rho_min);
        stats.density_range[1] = stats.density_range[1].max(p.rho_max);
        if violation.is_none() {
            violation = v;
        }
    }
    stats.mean_velocity[0] /= n;
    stats.mean_velocity[1] /= n;
    stats.max_speed = max_u2.sqrt();
    (stats, violation)
}
