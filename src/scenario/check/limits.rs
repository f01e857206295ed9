//! What the run may cost and how closely it is watched: the divergence monitor's settings, the
//! lattice Mach number of the peak speed against the stability and accuracy limits, and the
//! lattice's memory against the limit of whoever runs it.

use serde_json::json;

use crate::coupling::MonitorConfig;
use crate::lbm::{MACH_ACCURACY_LIMIT, MACH_STABILITY_LIMIT, MonitorLimits, Precision};
use crate::scenario::issue::Collector;
use crate::scenario::model::CheckpointPlan;
use crate::scenario::schema::{
    BoundarySpec, CheckpointSpec, CouplingMethodSpec, MonitorSpec, ParticleSpec, RadiusSpec,
    ScenarioFile,
};
use crate::units::UnitSystem;

/// Checks `/monitor`.
pub(super) fn monitor(c: &mut Collector, m: &MonitorSpec) -> MonitorConfig {
    if m.every == 0 {
        c.error("/monitor/every", "must be at least 1", json!(0), "≥ 1");
    }
    if !(m.density_min > 0.0 && m.density_min < 1.0) {
        c.error(
            "/monitor/density_min",
            "out of range",
            json!(m.density_min),
            "0 < density_min < 1",
        );
    }
    if !(m.density_max > 1.0 && m.density_max.is_finite()) {
        c.error("/monitor/density_max", "out of range", json!(m.density_max), "> 1");
    }
    if !(m.mach_max > 0.0 && m.mach_max <= 1.0) {
        c.error("/monitor/mach_max", "out of range", json!(m.mach_max), "0 < mach_max ≤ 1");
    }
    MonitorConfig {
        every: m.every.max(1),
        limits: MonitorLimits {
            density_min: m.density_min,
            density_max: m.density_max,
            mach_max: m.mach_max,
        },
    }
}

/// Checks `/checkpoint`.
pub(super) fn checkpoint(c: &mut Collector, s: &CheckpointSpec) -> CheckpointPlan {
    if s.every == Some(0) {
        c.error("/checkpoint/every", "must be at least 1", json!(0), "≥ 1");
    }
    if let Some(t) = s.interval_s
        && !(t > 0.0 && t.is_finite())
    {
        c.error("/checkpoint/interval_s", "out of range", json!(t), "> 0 s");
    }
    CheckpointPlan { every: s.every.filter(|&n| n > 0), interval_s: s.interval_s }
}

/// Where a Mach issue points and the value it names: the given peak speed, or the time step
/// the user chose (`dt` or `τ`).
pub(super) struct MachSource {
    /// The peak speed was given (`/fluid/expected_peak_velocity`).
    pub(super) given: bool,
    /// The time-step key (`/time/dt` or `/time/tau`).
    pub(super) step_pointer: &'static str,
    /// Its value.
    pub(super) step_value: f64,
}

/// Checks the lattice Mach number of `peak_velocity` [m/s]: an error beyond the stability
/// limit (or the monitor's, if lower), a warning beyond the accuracy limit. Returns it.
pub(super) fn mach(
    c: &mut Collector,
    units: &UnitSystem,
    peak_velocity: f64,
    monitor_mach: f64,
    src: &MachSource,
) -> f64 {
    let mach = units.mach(peak_velocity);
    let mach_ptr = if src.given { "/fluid/expected_peak_velocity" } else { src.step_pointer };
    let dt_for = |ma: f64| ma / 3f64.sqrt() * units.h / peak_velocity;
    if mach > monitor_mach.min(MACH_STABILITY_LIMIT) {
        c.error(
            mach_ptr,
            format!(
                "peak speed {peak_velocity:.4e} m/s gives lattice Mach {mach:.3}, beyond the stability limit"
            ),
            json!(if src.given { peak_velocity } else { src.step_value }),
            &format!("Ma ≤ {MACH_STABILITY_LIMIT}: Δt ≤ {:.3e} s", dt_for(MACH_STABILITY_LIMIT)),
        );
    } else if mach > MACH_ACCURACY_LIMIT {
        c.warn(
            mach_ptr,
            format!(
                "lattice Mach {mach:.3} exceeds the accuracy limit {MACH_ACCURACY_LIMIT} (compressibility error ~Ma²); Δt ≤ {:.3e} s keeps it below",
                dt_for(MACH_ACCURACY_LIMIT)
            ),
            json!(mach),
        );
    }
    mach
}

/// Checks the lattice memory of an `nx × ny` lattice against `max_bytes`; returns the
/// estimate [bytes] (see [`crate::scenario::Derived::lattice_bytes`]).
pub(super) fn memory(
    c: &mut Collector,
    file: &ScenarioFile,
    precision: Precision,
    (nx, ny): (usize, usize),
    max_bytes: u64,
) -> u64 {
    let bytes = lattice_bytes(file, precision, nx, ny);
    let h = file.domain.spacing;
    if bytes > max_bytes {
        c.error(
            "/domain/spacing",
            format!("the {nx}×{ny} lattice needs {:.1} MiB", bytes as f64 / 1048576.0),
            json!(h),
            &format!(
                "≤ {:.1} MiB of lattice: spacing ≥ {:.3e} m",
                max_bytes as f64 / 1048576.0,
                h * (bytes as f64 / max_bytes as f64).sqrt()
            ),
        );
    }
    bytes
}

/// Bytes of the fluid a scenario builds on an `nx × ny` lattice: the per-cell buffers, and for
/// IMB the solid map's lists of covered cells (their values, two lattice indices per covered
/// cell, this step's and the last's, and each cell's place, up to `π (r/h + 1)²` cells a
/// disk) and its rows' counts and starts.
fn lattice_bytes(file: &ScenarioFile, precision: Precision, nx: usize, ny: usize) -> u64 {
    let cells = (nx as u64).saturating_mul(ny as u64);
    let (buffers, per_cell) = buffers_and_bytes_per_cell(file, precision);
    let mut bytes = buffers
        .saturating_mul(crate::lbm::distributions::buffer_bytes(nx, ny, precision.bytes()))
        .saturating_add(per_cell.saturating_mul(cells));
    if file.coupling.method == CouplingMethodSpec::Imb && file.domain.spacing > 0.0 {
        let h = file.domain.spacing;
        let covered: f64 = file
            .particles
            .iter()
            .map(|p| {
                let (n, r) = match p {
                    ParticleSpec::Disk { radius, .. } => (1.0, *radius),
                    ParticleSpec::Lattice { count, radius, .. } => {
                        (f64::from(count[0]) * f64::from(count[1]), *radius)
                    }
                    ParticleSpec::Fill { count, radius, .. } => {
                        let largest = match radius {
                            RadiusSpec::Fixed(r) => *r,
                            RadiusSpec::Uniform { uniform } => uniform[1],
                            RadiusSpec::Sizes { sizes } => {
                                sizes.iter().map(|s| s[0]).fold(0.0, f64::max)
                            }
                        };
                        (f64::from(*count), largest)
                    }
                };
                n * std::f64::consts::PI * (r.max(0.0) / h + 1.0).powi(2)
            })
            .sum();
        let per_covered = crate::lbm::SOLID_MAP_BYTES_PER_COVERED_CELL as u64;
        let rows = (ny as u64)
            .saturating_add(1)
            .saturating_mul(crate::lbm::SOLID_MAP_BYTES_PER_ROW as u64);
        bytes = bytes.saturating_add(rows);
        // `as` saturates a non-finite or huge estimate; the lattice bounds it anyway.
        bytes =
            bytes.saturating_add((covered.min(cells as f64) as u64).saturating_mul(per_covered));
    }
    bytes
}

/// The population buffers of the fluid a scenario builds (one streamed in place, two with a
/// pressure outlet), and the bytes per cell of the rest: IMB's solid map or IBM's force field.
fn buffers_and_bytes_per_cell(file: &ScenarioFile, precision: Precision) -> (u64, u64) {
    let b = &file.domain.boundaries;
    let outlet = [&b.left, &b.right, &b.bottom, &b.top]
        .iter()
        .any(|s| matches!(s, BoundarySpec::PressureOutlet { .. }));
    let float = precision.bytes() as u64;
    let buffers = if outlet { 2 } else { 1 };
    let coupling = match (super::particles::disk_count(&file.particles), file.coupling.method) {
        (0, _) => 0,
        (_, CouplingMethodSpec::Imb) => crate::lbm::SOLID_MAP_BYTES_PER_CELL as u64,
        (_, CouplingMethodSpec::Ibm) => 2 * float,
    };
    (buffers, coupling)
}
