//! `slurry sweep` and `slurry sweep-render`: a sweep's runs, files and recommendations.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};

use super::{invalid, on_pool, valid};
use crate::SweepArgs;
use slurry::run;
use slurry::scenario::ValidationLimits;

/// `slurry sweep-render`.
pub(crate) fn render(dir: &Path, map: Option<&str>) -> Result<ExitCode> {
    let path = dir.join("sweep.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let report: slurry::sweep::SweepReport = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a sweep report", path.display()))?;
    slurry::sweep::write_views(&report, dir)?;
    if let Some(m) = map {
        write_map_files(&report, dir, m)?;
    }
    outln!("rewrote {} from sweep.json", dir.display());
    Ok(ExitCode::SUCCESS)
}

/// The command line as typed, quoted where a shell would need it.
fn command_line() -> String {
    let mut words = vec!["slurry".to_string()];
    for a in std::env::args().skip(1) {
        let plain = a.chars().all(|c| c.is_ascii_alphanumeric() || "-_.,=/:+".contains(c));
        words.push(if plain { a } else { format!("'{}'", a.replace('\'', r"'\''")) });
    }
    words.join(" ")
}

fn write_map_files(report: &slurry::sweep::SweepReport, dir: &Path, keys: &str) -> Result<()> {
    let (x, y) = keys.split_once(',').context("--map takes X_KEY,Y_KEY")?;
    let (md, svg) = slurry::sweep::write_map(report, x.trim(), y.trim())?;
    std::fs::write(dir.join("map.md"), md).context("writing map.md")?;
    std::fs::write(dir.join("map.svg"), svg).context("writing map.svg")?;
    outln!("wrote {}/{{map.md,map.svg}}", dir.display());
    Ok(())
}

/// `slurry sweep`.
pub(crate) fn sweep(a: &SweepArgs) -> Result<ExitCode> {
    use slurry::sweep::{Axis, ReferenceChoice, Sweep};
    let base = match valid(run::load_value(&a.scenario, &a.set))? {
        Ok(v) => v,
        Err(e) => return Ok(invalid(&e)),
    };
    let axes = a.vary.iter().map(|s| Axis::parse(s)).collect::<Result<Vec<_>, _>>()?;
    let limits =
        ValidationLimits { max_lattice_bytes: a.max_memory_mib << 20, ..Default::default() };
    let mut sweep = Sweep::plan(base, axes, ReferenceChoice::parse(&a.reference)?, limits)?;
    if let Some(k) = &a.series {
        sweep.series_key = k.clone();
    }
    if a.target.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
        anyhow::bail!("--target: each target must be a positive relative error (0.01 = 1 %)");
    }
    sweep.targets = a.target.clone();
    if let Some(m) = &a.map {
        let ok = m.split_once(',').is_some_and(|(x, y)| {
            let varied = |k: &str| sweep.axes.iter().any(|ax| ax.key == k.trim());
            varied(x) && varied(y)
        });
        if !ok {
            anyhow::bail!("--map {m}: give two varied keys, X_KEY,Y_KEY");
        }
    }
    let n = sweep.points.len();
    if !a.quiet {
        eprintln!(
            "sweep of {}: {n} runs, reference {} ({})",
            sweep.name,
            sweep.reference.name(),
            sweep.reference.description()
        );
    }
    let command = command_line();
    let report = on_pool(|| {
        sweep.run(&command, |r| {
            if !a.quiet {
                let err = r.error.map_or("–".to_string(), |e| format!("{:.3} %", 100.0 * e));
                eprintln!(
                    "[{}/{n}] {}: {} in {:.2} s ({:.0} MLUPS), error {err}{}",
                    r.index + 1,
                    r.label(),
                    r.status,
                    r.wall_time,
                    r.mlups,
                    r.reason.as_ref().map_or(String::new(), |m| format!(" — {m}"))
                );
            }
        })
    })?;
    slurry::sweep::write_all(&report, &a.out)?;
    if let Some(m) = &a.map {
        write_map_files(&report, &a.out, m)?;
    }
    for line in report.recommendation_lines() {
        outln!("{line}");
    }
    outln!("wrote {}/{{sweep.csv,sweep.json,tradeoff.svg,sweep.md}}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
