//! `slurry bench`: the kernel rates, as text or JSON.

use std::process::ExitCode;

use anyhow::{Context, Result};

use super::valid;
use crate::{BenchArgs, BenchPrecision, BenchStreaming};
use slurry::bench::{self, KernelBench};
use slurry::lbm::{CollisionModel, Precision, Streaming};
use slurry::run;
use slurry::scenario::ValidationLimits;

/// `slurry bench`.
pub(crate) fn bench(a: &BenchArgs) -> Result<ExitCode> {
    if let Some(path) = &a.scenario {
        let v = match valid(run::load(
            path,
            &a.set,
            &ValidationLimits {
                max_recording_bytes: u64::MAX,
                max_lattice_bytes: u64::MAX >> 20 << 20,
                ..Default::default()
            },
        ))? {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{e}");
                return Ok(ExitCode::from(2));
            }
        };
        let mut sim = v.build().context("building the simulation")?;
        let r = match bench::scene_kernel(&mut sim, a.steps, a.threads, a.repeat) {
            Err(bench::BenchError::NoKernel(why)) => {
                return coupled(a, &v, path, why);
            }
            r => r?,
        };
        let fluid = sim.fluid();
        let p = fluid.params();
        let (nx, ny, collision) = (p.nx, p.ny, p.collision.name());
        let (precision, streaming) = (fluid.precision().name(), fluid.streaming().name());
        let disks = sim.particles().map_or(0, |pp| pp.dem().particles().len());
        let cells = (nx * ny) as f64;
        let name = v.file.name.clone().unwrap_or_else(|| path.display().to_string());
        let (best, median, threads) = (r.best, r.median, r.threads);
        if a.json {
            let out = serde_json::json!({
                "scenario": name, "nx": nx, "ny": ny, "steps": a.steps, "repeat": a.repeat.max(1),
                "collision": collision, "threads": threads, "precision": precision,
                "streaming": streaming, "fixed_disks": disks,
                "mlups_best": best, "mlups_median": median,
                "ms_per_step_best": cells / best / 1e3, "ms_per_step_median": cells / median / 1e3,
            });
            outln!("{}", serde_json::to_string_pretty(&out)?);
        } else {
            outln!(
                "{name}: {nx}×{ny} {collision} {precision} {streaming}, {disks} fixed disks, {threads} threads: \
                 {best:.1} MLUPS best ({:.3} ms per step), {median:.1} median ({:.3} ms)",
                cells / best / 1e3,
                cells / median / 1e3,
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let b = KernelBench {
        nx: a.nx,
        ny: a.ny,
        steps: a.steps,
        collision: CollisionModel::with_defaults(&a.collision).context("--collision")?,
        precision: match a.precision {
            BenchPrecision::F64 => Precision::F64,
            BenchPrecision::F32 => Precision::F32,
        },
        streaming: match a.streaming {
            BenchStreaming::Pull => Streaming::Pull,
            BenchStreaming::InPlace => Streaming::InPlace,
        },
        threads: a.threads,
        repeat: a.repeat,
    };
    let r = bench::kernel(&b)?;
    let (nx, ny, name, float) = (b.nx, b.ny, b.collision.name(), b.precision.name());
    let (best, median, threads) = (r.best, r.median, r.threads);
    let gbs = best * 1e6 * bench::bytes_per_update(b.precision) / 1e9;
    let ceiling = (!a.no_ceiling)
        .then(|| bench::ceiling(nx, ny, b.precision, b.streaming, b.threads, b.repeat))
        .transpose()?;
    if a.json {
        let mut out = serde_json::json!({
            "nx": nx, "ny": ny, "steps": b.steps, "repeat": b.repeat, "collision": name,
            "threads": threads, "precision": float, "streaming": b.streaming.name(),
            "mlups_best": best, "mlups_median": median, "bandwidth_gbs_best": gbs,
        });
        if let Some(c) = ceiling {
            out["ceiling_mlups"] = c.mlups.into();
            out["ceiling_gbs"] = c.gbs.into();
            out["fraction_of_ceiling"] = (median / c.mlups).into();
        }
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        outln!(
            "{nx}×{ny} {name} {float} {}, {threads} threads: {best:.1} MLUPS best, {median:.1} median \
             ({gbs:.1} GB/s of populations)",
            b.streaming.name(),
        );
        if let Some(c) = ceiling {
            outln!(
                "streaming ceiling of these buffers: {:.0} MLUPS ({:.1} GB/s); the median is {:.0} % of it",
                c.mlups,
                c.gbs,
                100.0 * median / c.mlups
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `slurry bench --scenario` for a scene with no fluid kernel of its own (`why`): its whole
/// coupled step, per stage.
fn coupled(
    a: &BenchArgs,
    v: &slurry::scenario::Validated,
    path: &std::path::Path,
    why: &str,
) -> Result<ExitCode> {
    let mut sim = v.build_observed(1).context("building the simulation")?;
    let r = bench::scene_coupled(&mut sim, a.steps, a.threads, a.repeat)?;
    let p = sim.fluid().params();
    let (nx, ny, collision) = (p.nx, p.ny, p.collision.name());
    let precision = sim.fluid().precision().name();
    let disks = sim.particles().map_or(0, |pp| pp.dem().particles().len());
    let method = v.coupling().map_or("none", |c| c.name());
    let cells = (nx * ny) as f64;
    let name = v.file.name.clone().unwrap_or_else(|| path.display().to_string());
    let (best, median, threads) = (r.rates.best, r.rates.median, r.rates.threads);
    if a.json {
        let stages: serde_json::Map<String, serde_json::Value> =
            r.stage_ms.iter().map(|(k, ms)| (k.to_string(), (*ms).into())).collect();
        let out = serde_json::json!({
            "scenario": name, "nx": nx, "ny": ny, "steps": r.steps, "repeat": a.repeat.max(1),
            "collision": collision, "threads": threads, "precision": precision,
            "coupled_step": true, "why": why, "coupling": method, "disks": disks,
            "mlups_best": best, "mlups_median": median,
            "ms_per_step_best": cells / best / 1e3, "ms_per_step_median": cells / median / 1e3,
            "stage_ms_median": stages,
        });
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let stages: Vec<String> = r
            .stage_ms
            .iter()
            .filter(|(_, ms)| *ms > 0.0)
            .map(|(k, ms)| format!("{k} {ms:.3}"))
            .collect();
        outln!(
            "{name}: {nx}×{ny} {collision} {precision}, {disks} disks by {method}, {threads} threads, \
             the whole coupled step ({why}): {:.3} ms per step median ({median:.1} MLUPS), {:.3} best; \
             per stage, ms: {}",
            cells / median / 1e3,
            cells / best / 1e3,
            stages.join(", "),
        );
    }
    Ok(ExitCode::SUCCESS)
}
