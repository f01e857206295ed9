//! What the run records: the channels' intervals, the fields of `/fluid/grid` and its
//! stride (each message within what a viewer reads in one chunk), and the recording's size
//! against the limit.

use serde_json::json;

use crate::scenario::issue::Collector;
use crate::scenario::plan::{
    DEFAULT_FIELD_CELLS, FieldKind, MAX_FIELD_MESSAGE_BYTES, OutputPlan, ParticleFields,
    recording_bytes,
};
use crate::scenario::schema::{FieldSpec, OutputSpec, ParticleFieldSpec};

/// The recorded field for the wire form's.
fn field_kind(f: FieldSpec) -> FieldKind {
    match f {
        FieldSpec::Speed => FieldKind::Speed,
        FieldSpec::Ux => FieldKind::Ux,
        FieldSpec::Uy => FieldKind::Uy,
        FieldSpec::Density => FieldKind::Density,
        FieldSpec::Pressure => FieldKind::Pressure,
        FieldSpec::Vorticity => FieldKind::Vorticity,
        FieldSpec::SolidFraction => FieldKind::SolidFraction,
    }
}

/// Checks `/output` on the lattice `nx × ny` (when known) for a run of `steps` steps with
/// `disks` disks, against a recording limit of `max_bytes` [bytes, uncompressed].
pub(super) fn plan(
    c: &mut Collector,
    o: &OutputSpec,
    lattice: Option<(usize, usize)>,
    steps: u64,
    disks: u64,
    max_bytes: u64,
) -> OutputPlan {
    if o.every == 0 {
        c.error("/output/every", "must be at least 1", json!(0), "≥ 1");
    }
    let every = o.every.max(1);
    let fields: Vec<FieldKind> = match &o.fields {
        None => vec![FieldKind::Speed],
        Some(list) => {
            let mut out: Vec<FieldKind> = Vec::new();
            for (k, f) in list.iter().enumerate() {
                let f = field_kind(*f);
                if out.contains(&f) {
                    c.error(
                        &format!("/output/fields/{k}"),
                        "field listed twice",
                        json!(f.name()),
                        "each field once",
                    );
                } else {
                    out.push(f);
                }
            }
            out
        }
    };
    let fields_every = match o.fields_every {
        Some(n) => {
            if n == 0 || n % every != 0 {
                c.error(
                    "/output/fields_every",
                    "must be a positive multiple of /output/every",
                    json!(n),
                    &format!("a multiple of {every}"),
                );
            }
            n.max(every)
        }
        None => (steps / 100).max(1).div_ceil(every) * every,
    };
    let (nx, ny) = lattice.unwrap_or((1, 1));
    let cells = |s: u64| (nx as u64).div_ceil(s).saturating_mul((ny as u64).div_ceil(s));
    let fields_stride = match o.fields_stride {
        Some(0) => {
            c.error("/output/fields_stride", "must be at least 1", json!(0), "≥ 1");
            1
        }
        Some(s) => s,
        None if o.fields.is_some() => 1,
        None => u32::try_from(smallest_stride(nx, ny, DEFAULT_FIELD_CELLS)).unwrap_or(u32::MAX),
    };
    let per_cell = 4 * fields.len().max(1) as u64;
    let bytes = cells(u64::from(fields_stride)).saturating_mul(per_cell);
    if lattice.is_some() && bytes > MAX_FIELD_MESSAGE_BYTES {
        let fit = smallest_stride(nx, ny, MAX_FIELD_MESSAGE_BYTES / per_cell);
        c.error(
            "/output/fields_stride",
            format!(
                "a /fluid/grid message of {} fields on {}×{} cells is {:.1} MiB, over the 4 MiB a viewer reads in one chunk; use fields_stride ≥ {fit}, or fewer fields",
                fields.len(),
                nx.div_ceil(fields_stride as usize),
                ny.div_ceil(fields_stride as usize),
                bytes as f64 / 1048576.0
            ),
            json!(fields_stride),
            &format!("≥ {fit}"),
        );
    }
    let particle_fields = particle_fields(c, o.particle_fields.as_deref());
    let particle_ids = o.particle_ids.as_ref().map(|ids| {
        let mut seen = std::collections::BTreeSet::new();
        for (k, &id) in ids.iter().enumerate() {
            let at = format!("/output/particle_ids/{k}");
            if u64::from(id) >= disks {
                let allowed = match disks {
                    0 => "none: the scenario has no disk".to_string(),
                    n => format!("0 to {}", n - 1),
                };
                c.error(&at, "no disk has this id", json!(id), &allowed);
            } else if !seen.insert(id) {
                c.error(&at, "id listed twice", json!(id), "each id once");
            }
        }
        seen.into_iter().collect::<Vec<u32>>()
    });
    let plan = OutputPlan {
        every,
        particles: o.particles,
        stats: o.stats,
        scene: o.scene,
        force_arrows: o.force_arrows,
        fields,
        fields_every,
        fields_stride,
        particle_fields,
        particle_ids,
    };
    let total = recording_bytes(&plan, nx, ny, steps, disks);
    if lattice.is_some() && total > max_bytes {
        // The intervals, scaled alike, that would fit.
        let k = total.div_ceil(max_bytes.max(1));
        c.error(
            "/output",
            format!(
                "the recording would take about {:.1} GiB uncompressed, over the {:.1} GiB limit; record every {} steps and fields every {} (or fewer fields, a larger fields_stride)",
                total as f64 / (1u64 << 30) as f64,
                max_bytes as f64 / (1u64 << 30) as f64,
                every * k,
                plan.fields_every * k
            ),
            json!({"every": every, "fields_every": plan.fields_every}),
            &format!("≤ {max_bytes} bytes"),
        );
    }
    plan
}

/// The per-disk fields of `/particles` from their list (`None`: all), each at most once.
fn particle_fields(c: &mut Collector, list: Option<&[ParticleFieldSpec]>) -> ParticleFields {
    let Some(list) = list else { return ParticleFields::ALL };
    let mut f = ParticleFields::NONE;
    for (k, spec) in list.iter().enumerate() {
        let slot = match spec {
            ParticleFieldSpec::Position => &mut f.position,
            ParticleFieldSpec::Velocity => &mut f.velocity,
            ParticleFieldSpec::Angle => &mut f.angle,
            ParticleFieldSpec::AngularVelocity => &mut f.angular_velocity,
            ParticleFieldSpec::HydroForce => &mut f.hydro_force,
            ParticleFieldSpec::HydroTorque => &mut f.hydro_torque,
            ParticleFieldSpec::ContactForce => &mut f.contact_force,
            ParticleFieldSpec::Ibm => &mut f.ibm,
        };
        if *slot {
            c.error(
                &format!("/output/particle_fields/{k}"),
                "field listed twice",
                serde_json::to_value(spec).unwrap_or_default(),
                "each field once",
            );
        }
        *slot = true;
    }
    f
}

/// The smallest stride `s` with `⌈nx/s⌉·⌈ny/s⌉ ≤ limit` (at least 1), by bisection: the
/// count only falls as `s` grows, and a lattice of any size (validation sees it before its
/// memory is checked) takes a few dozen steps.
fn smallest_stride(nx: usize, ny: usize, limit: u64) -> u64 {
    let cells = |s: u64| (nx as u64).div_ceil(s).saturating_mul((ny as u64).div_ceil(s));
    let (mut lo, mut hi) = (1u64, (nx.max(ny) as u64).max(1));
    if cells(lo) <= limit {
        return 1;
    }
    // cells(hi) is 1 ≤ limit (when limit ≥ 1): the answer lies in (lo, hi].
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if cells(mid) <= limit { hi = mid } else { lo = mid }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stride_is_the_smallest_that_fits_whatever_the_lattice() {
        let cells = |nx: u64, ny: u64, s: u64| nx.div_ceil(s) * ny.div_ceil(s);
        for (nx, ny, limit) in [(200, 600, 10_000), (1, 1, 1), (1000, 1, 7), (513, 257, 4096)] {
            let linear = (1..).find(|&s| cells(nx, ny, s) <= limit).expect("some stride fits");
            assert_eq!(smallest_stride(nx as usize, ny as usize, limit), linear, "{nx}×{ny}");
        }
        // A lattice of 1.8e19 cells along one side (a spacing of 5e-324 m): at once.
        let s = smallest_stride(usize::MAX, 1, 1 << 20);
        assert!((usize::MAX as u64).div_ceil(s) <= 1 << 20);
        assert!((usize::MAX as u64).div_ceil(s - 1) > 1 << 20);
    }
}
