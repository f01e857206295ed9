//! Sweeps: run a scenario over the cartesian product of chosen settings and measure, for each
//! run, what it cost (wall time, MLUPS, memory, IBM sweeps) and how far it is from a reference
//! (analytic, published, or the sweep's finest run); then mark the runs no other beats on both
//! (the Pareto front) and name the cheapest within a target error.
//!
//! ```text
//! base scenario + axes ──product──▶ points ──run each──▶ PointResult ──▶ SweepReport
//!                                                                  └──▶ sweep.csv / .json / tradeoff.svg / sweep.md
//! ```
//!
//! Runs are sequential; each uses the whole rayon pool, so wall times are comparable. Nothing is
//! recorded (no MCAP) and the probe reads only what the reference needs.

mod plan;
mod reference;
mod report;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;

use crate::lbm::Precision;

pub use plan::{Axis, MAX_POINTS, Point, product};
pub use reference::{
    LANDING_GAP, Probe, Reference, ReferenceChoice, SQUARE_ARRAY_MAX_FRACTION, SquareArray,
    WAN_TUREK_LANDING_TIME, WAN_TUREK_TERMINAL_SPEED, bed_geometry, ergun_velocity, fits,
    square_array, square_array_drag, square_array_permeability,
};
pub use report::{write_all, write_csv, write_map, write_markdown, write_svg, write_views};

use crate::coupling::{Coupling, RunStatus};
use crate::run::{Pipeline, RunError};
use crate::scenario::{self, Severity, Validated, ValidationLimits};

/// Why a sweep could not be planned.
#[derive(Debug, Error)]
pub enum SweepError {
    /// A malformed `--vary`.
    #[error("--vary {spec}: {why}")]
    Axis {
        /// The text given.
        spec: String,
        /// What is wrong.
        why: String,
    },
    /// The product is too large.
    #[error("the sweep plans more than {limit} runs")]
    TooManyPoints {
        /// [`MAX_POINTS`].
        limit: usize,
    },
    /// The reference does not apply.
    #[error("reference: {0}")]
    Reference(String),
    /// The base scenario itself is invalid.
    #[error("the base scenario: {0}")]
    Base(String),
    /// Writing a report file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The failure.
        source: std::io::Error,
    },
}

/// Default target errors for the recommendations (1 %, 5 %, 10 %).
pub const DEFAULT_TARGETS: [f64; 3] = [0.01, 0.05, 0.1];

/// A planned sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The base scenario (after any fixed overrides).
    pub base: Value,
    /// Name of the scenario, for reports.
    pub name: String,
    /// What varies.
    pub axes: Vec<Axis>,
    /// The runs.
    pub points: Vec<Point>,
    /// What each run is compared with.
    pub reference: Reference,
    /// Key whose value names a run's series in the plot (default `coupling.method` if varied,
    /// else the first axis).
    pub series_key: String,
    /// Targets for the recommendations (relative errors).
    pub targets: Vec<f64>,
    /// Limits each run is validated against (the recording limit is lifted: nothing is
    /// recorded).
    pub limits: ValidationLimits,
}

impl Sweep {
    /// Plans a sweep: checks the axes, the base scenario and the reference.
    pub fn plan(
        base: Value,
        axes: Vec<Axis>,
        choice: ReferenceChoice,
        limits: ValidationLimits,
    ) -> Result<Sweep, SweepError> {
        let points = product(&axes)?;
        let mut limits = limits;
        limits.max_recording_bytes = u64::MAX;
        let v = scenario::from_value(base.clone(), &limits)
            .map_err(|e| SweepError::Base(e.to_string()))?;
        let reference = Reference::resolve(choice, &v)?;
        let name = v.file.name.clone().unwrap_or_else(|| "scenario".into());
        let series_key =
            axes.iter().find(|a| a.key == "coupling.method").unwrap_or(&axes[0]).key.clone();
        Ok(Sweep {
            base,
            name,
            axes,
            points,
            reference,
            series_key,
            targets: DEFAULT_TARGETS.to_vec(),
            limits,
        })
    }

    /// Runs every point in order, calling `progress` after each; then fills in the errors
    /// against the finest run (if that is the reference), the Pareto front and the
    /// recommendations.
    pub fn run(&self, command: &str, mut progress: impl FnMut(&PointResult)) -> SweepReport {
        let mut results = Vec::with_capacity(self.points.len());
        let mut seen = Vec::new();
        for p in &self.points {
            let r = self.run_point(p, &mut seen);
            progress(&r);
            results.push(r);
        }
        self.finish(command, results)
    }

    /// Turns a list of results (one per point, in order) into the report.
    pub fn finish(&self, command: &str, mut results: Vec<PointResult>) -> SweepReport {
        let mut reference_point = None;
        let mut reference_note = None;
        if self.reference == Reference::Finest {
            let best = results
                .iter()
                .filter(|r| r.status == "completed")
                // Most cell updates, then the wider storage float, then the slowest.
                .max_by(|a, b| {
                    let wide = |r: &PointResult| u8::from(r.precision == Precision::F64.name());
                    (a.cell_updates, wide(a), a.wall_time)
                        .partial_cmp(&(b.cell_updates, wide(b), b.wall_time))
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
                .map(|r| r.index);
            reference_point = best;
            if let Some(i) = best {
                let want = results[i].quantities.clone();
                let top = results[i].cell_updates;
                let tied = results
                    .iter()
                    .filter(|r| r.status == "completed" && r.cell_updates == top)
                    .count();
                if tied > 1 {
                    reference_note = Some(format!(
                        "{tied} completed runs share the most cell updates; the slowest of them \
                         in the widest storage (run {i}) is the reference, and runs of other \
                         settings are judged against it"
                    ));
                }
                for r in results.iter_mut().filter(|r| r.status == "completed") {
                    r.error = finest_error(&r.quantities, &want);
                }
            }
        }
        mark_pareto(&mut results, reference_point);
        let recommendations = self
            .targets
            .iter()
            .map(|&target| Recommendation {
                target,
                point: results
                    .iter()
                    .filter(|r| {
                        r.error.is_some_and(|e| e <= target) && Some(r.index) != reference_point
                    })
                    .min_by(|a, b| a.wall_time.total_cmp(&b.wall_time))
                    .map(|r| r.index),
            })
            .collect();
        SweepReport {
            scenario: self.name.clone(),
            command: command.to_string(),
            reference: self.reference.name().into(),
            reference_description: self.reference.description().into(),
            reference_point,
            reference_note,
            axes: self
                .axes
                .iter()
                .map(|a| AxisReport { key: a.key.clone(), values: a.values.clone() })
                .collect(),
            series_key: self.series_key.clone(),
            threads: rayon::current_num_threads(),
            points: results,
            recommendations,
        }
    }

    /// Runs one point (validation failures and solver failures become its status). A point
    /// whose scene is the same as an earlier one's in `seen` (a setting with no effect, such as
    /// `coupling.markers` with IMB) is skipped and says which run it repeats.
    pub fn run_point(&self, p: &Point, seen: &mut Vec<(Value, usize)>) -> PointResult {
        let (v, mut out) = match self.prepare(p, seen) {
            Ok(ready) => ready,
            Err(done) => return *done,
        };
        // A moving disk's landing needs every step; a frame costs the probe nothing else. A
        // fixed bed keeps its schedule, so its forces are summed only when seen.
        let mut probe = self.probe_for(&v);
        let outcome = match Pipeline::new(&v).watch_moving_every_step().run(&mut probe) {
            Ok(o) => o,
            Err(e) => {
                out.status = PointStatus::Invalid;
                out.reason = Some(match e {
                    RunError::Build(e) => e.to_string(),
                    e => e.to_string(),
                });
                return out;
            }
        };
        let report = outcome.report;
        // After the run: buffers made on first use (the solid map) count too.
        out.memory_bytes = outcome.memory_bytes;
        let u = &v.units;
        let s = &report.final_stats;
        let facts = RunFacts {
            status: PointStatus::of_run(&report.status),
            reason: report.status.reason(),
            completed: report.status == RunStatus::Completed,
            steps: report.steps,
            wall_time: report.wall_time,
            mlups: report.mlups,
            stage_times: report
                .timings
                .seconds()
                .into_iter()
                .map(|(k, t)| (k.to_string(), t))
                .collect(),
            ibm_iterations_mean: report
                .particles
                .as_ref()
                .and_then(|p| p.ibm.map(|b| b.iterations_mean)),
            mean_velocity: [
                u.velocity_to_si(s.mean_velocity[0]),
                u.velocity_to_si(s.mean_velocity[1]),
            ],
            max_speed: u.velocity_to_si(s.max_speed),
        };
        self.complete(out, &v, &facts, &probe)
    }

    /// The probe a run of `v` needs for this sweep's reference.
    pub fn probe_for(&self, v: &Validated) -> Probe {
        Probe::new(v.derived.steps, self.reference == Reference::Poiseuille)
    }

    /// Applies a point's settings and validates them: the scene to run with its result so far
    /// (lattice, τ, Mach, warnings), or the final result of a point that will not run
    /// (`invalid`, or `skipped` when its scene repeats one in `seen`).
    pub fn prepare(
        &self,
        p: &Point,
        seen: &mut Vec<(Value, usize)>,
    ) -> Result<(Validated, PointResult), Box<PointResult>> {
        let mut out = PointResult::new(p, &self.series_key);
        let mut doc = self.base.clone();
        for a in p.assignments() {
            if let Err(e) = scenario::apply_override(&mut doc, &a) {
                out.status = PointStatus::Invalid;
                out.reason = Some(e.to_string());
                return Err(Box::new(out));
            }
        }
        let v = match scenario::from_value(doc, &self.limits) {
            Ok(v) => v,
            Err(e) => {
                out.status = PointStatus::Invalid;
                out.reason = Some(
                    e.issues()
                        .iter()
                        .filter(|i| i.severity == Severity::Error)
                        .map(|i| i.to_string())
                        .collect::<Vec<_>>()
                        .join("; "),
                );
                return Err(Box::new(out));
            }
        };
        let scene = effective_scene(&v);
        if let Some((_, k)) = seen.iter().find(|(s, _)| *s == scene) {
            out.status = PointStatus::Skipped;
            out.reason = Some(format!("the same scene as run {k}: these settings have no effect"));
            return Err(Box::new(out));
        }
        seen.push((scene, p.index));
        if let Err(e) = fits(self.reference, &v) {
            out.status = PointStatus::Invalid;
            out.reason = Some(e.to_string());
            return Err(Box::new(out));
        }
        out.series = match self.series_key.as_str() {
            "coupling.method" => v.coupling().map_or("imb", Coupling::name).into(),
            k => p.get(k).unwrap_or("").trim_matches('"').to_string(),
        };
        out.nx = v.derived.nx;
        out.ny = v.derived.ny;
        out.tau = v.derived.tau;
        out.precision = v.derived.precision.clone();
        out.mach = v.derived.mach_max;
        out.cell_reynolds = v.derived.cell_reynolds;
        out.dt = v.derived.dt;
        out.memory_bytes = v.derived.lattice_bytes;
        out.warnings = v
            .warnings
            .iter()
            .filter(|w| w.severity == Severity::Warning)
            .map(|w| w.to_string())
            .collect();
        Ok((v, out))
    }

    /// Completes a prepared point's result with what its run reported and measured.
    pub fn complete(
        &self,
        mut out: PointResult,
        v: &Validated,
        facts: &RunFacts,
        probe: &Probe,
    ) -> PointResult {
        out.status = facts.status;
        out.reason = facts.reason.clone();
        out.steps = facts.steps;
        out.cell_updates = facts.steps * (out.nx * out.ny) as u64;
        out.wall_time = facts.wall_time;
        out.mlups = facts.mlups;
        out.stage_times = facts.stage_times.clone();
        out.ibm_iterations_mean = facts.ibm_iterations_mean;
        let (qs, err) =
            reference::assess(self.reference, v, probe, facts.mean_velocity, facts.max_speed);
        out.quantities = qs;
        out.error = if facts.completed { err } else { None };
        out
    }
}

/// How a sweep's run ended, or why it did not run (`status` in `sweep.json` and `sweep.csv`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointStatus {
    /// Every step ran.
    Completed,
    /// Stopped by request (a dismissed job).
    Stopped,
    /// The monitor found the run diverging.
    Diverged,
    /// The run failed (particles, an observer, or the service).
    Failed,
    /// Refused at validation, or its reference does not fit the scene.
    Invalid,
    /// The same scene as an earlier run: its settings have no effect.
    Skipped,
    /// Its service job was deleted.
    Dismissed,
}

impl PointStatus {
    /// The name in `sweep.json`, `sweep.csv` and the reports.
    pub fn as_str(&self) -> &'static str {
        match self {
            PointStatus::Completed => "completed",
            PointStatus::Stopped => "stopped",
            PointStatus::Diverged => "diverged",
            PointStatus::Failed => "failed",
            PointStatus::Invalid => "invalid",
            PointStatus::Skipped => "skipped",
            PointStatus::Dismissed => "dismissed",
        }
    }

    /// The status of a run that ended as `status`.
    pub fn of_run(status: &RunStatus) -> Self {
        match status {
            RunStatus::Completed => PointStatus::Completed,
            RunStatus::Stopped => PointStatus::Stopped,
            RunStatus::Diverged(_) => PointStatus::Diverged,
            RunStatus::Failed(_) | RunStatus::ParticlesFailed(_) => PointStatus::Failed,
        }
    }

    /// The status named `name` (a run summary's `status`), if any.
    pub fn parse(name: &str) -> Option<Self> {
        [
            PointStatus::Completed,
            PointStatus::Stopped,
            PointStatus::Diverged,
            PointStatus::Failed,
            PointStatus::Invalid,
            PointStatus::Skipped,
            PointStatus::Dismissed,
        ]
        .into_iter()
        .find(|s| s.as_str() == name)
    }
}

impl std::fmt::Display for PointStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for PointStatus {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

/// What a finished run reported, as a sweep needs it (from a run report or a stored summary).
#[derive(Clone, Debug, PartialEq)]
pub struct RunFacts {
    /// `completed`, `stopped`, `diverged` or `failed`.
    pub status: PointStatus,
    /// Why it did not complete.
    pub reason: Option<String>,
    /// Whether all steps ran.
    pub completed: bool,
    /// Steps completed.
    pub steps: u64,
    /// Wall time [s].
    pub wall_time: f64,
    /// Million lattice updates per second.
    pub mlups: f64,
    /// Wall time per stage [s].
    pub stage_times: Vec<(String, f64)>,
    /// Mean IBM sweeps per step.
    pub ibm_iterations_mean: Option<f64>,
    /// Volume-mean fluid velocity at the end [m/s].
    pub mean_velocity: [f64; 2],
    /// Largest fluid speed at the end [m/s].
    pub max_speed: f64,
}

/// The accepted scenario without the keys the chosen coupling ignores (IBM settings under IMB,
/// the IMB weighting under IBM, all coupling settings without particles), so that runs differing
/// only in those compare equal.
fn effective_scene(v: &Validated) -> Value {
    let mut doc = v.accepted_json();
    if let Some(o) = doc.as_object_mut() {
        o.remove("output");
        o.remove("description");
    }
    if let Some(c) = doc.get_mut("coupling").and_then(Value::as_object_mut) {
        match v.coupling() {
            None => c.clear(),
            Some(Coupling::Ibm(_)) => {
                c.remove("weighting");
            }
            Some(Coupling::Imb { .. }) => {
                for k in [
                    "markers",
                    "kernel",
                    "tolerance",
                    "max_iterations",
                    "internal_mass",
                    "relaxation",
                    "retraction",
                ] {
                    c.remove(k);
                }
            }
        }
    }
    doc
}

/// Error of the quantities `qs` against the reference run's `want`, matched by name: the largest
/// difference, each scaled by the largest reference magnitude among the quantities sharing its
/// unit (so a velocity component near zero is judged against the run's speed scale). `None`
/// when a quantity is missing on either side.
fn finest_error(qs: &[QuantityReport], want: &[QuantityReport]) -> Option<f64> {
    if qs.len() != want.len() {
        return None;
    }
    let mut worst: f64 = 0.0;
    for b in want {
        let a = qs.iter().find(|q| q.name == b.name && q.unit == b.unit)?;
        let scale = want
            .iter()
            .filter(|r| r.unit == b.unit)
            .filter_map(|r| r.value.map(f64::abs))
            .fold(0.0, f64::max);
        match (a.value, b.value) {
            (Some(x), Some(y)) if x.is_finite() && scale > 0.0 => {
                worst = worst.max((x - y).abs() / scale)
            }
            _ => return None,
        }
    }
    Some(worst)
}

/// Marks the completed runs with an error that no other run beats on both wall time and error.
/// The reference run itself (error 0 by definition) neither joins nor dominates the front.
fn mark_pareto(results: &mut [PointResult], reference: Option<usize>) {
    let scored: Vec<(usize, f64, f64)> = results
        .iter()
        .filter(|r| Some(r.index) != reference)
        .filter_map(|r| r.error.map(|e| (r.index, r.wall_time, e)))
        .collect();
    for r in results.iter_mut() {
        r.pareto = false;
        let Some(e) = r.error else { continue };
        if Some(r.index) == reference {
            continue;
        }
        r.pareto = !scored.iter().any(|&(i, t, f)| {
            i != r.index && t <= r.wall_time && f <= e && (t < r.wall_time || f < e)
        });
    }
}

/// One measured quantity of a run and, where the reference gives one, its expected value.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct QuantityReport {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Measured value (absent if the run did not produce it).
    pub value: Option<f64>,
    /// Expected value (analytic and published references).
    pub expected: Option<f64>,
}

/// One run of a sweep: its settings, cost, quantities and error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PointResult {
    /// Position in the plan.
    pub index: usize,
    /// The varied settings, in axis order, as given.
    pub settings: Vec<(String, String)>,
    /// The plot series the run belongs to.
    pub series: String,
    /// How the run ended, or why it did not run.
    pub status: PointStatus,
    /// Why it did not complete.
    pub reason: Option<String>,
    /// Validation warnings.
    pub warnings: Vec<String>,
    /// Lattice cells along x.
    pub nx: usize,
    /// Lattice cells along y.
    pub ny: usize,
    /// Relaxation time.
    pub tau: f64,
    /// Storage float of the populations (`f64`, `f32`; `f64` in reports that predate it).
    #[serde(default = "default_precision")]
    pub precision: String,
    /// Time step [s].
    pub dt: f64,
    /// Mach number of the expected peak speed.
    pub mach: f64,
    /// Cell Reynolds number of the expected peak speed.
    pub cell_reynolds: f64,
    /// Steps completed.
    pub steps: u64,
    /// Cells × steps.
    pub cell_updates: u64,
    /// Wall time of the time loop [s].
    pub wall_time: f64,
    /// Million lattice updates per second.
    pub mlups: f64,
    /// Fluid memory (populations, force field or solid map) [bytes]: measured after the run,
    /// the validation estimate for a run that did not start.
    pub memory_bytes: u64,
    /// Wall time per stage [s].
    pub stage_times: Vec<(String, f64)>,
    /// Mean IBM sweeps per step (IBM runs).
    pub ibm_iterations_mean: Option<f64>,
    /// What was measured.
    pub quantities: Vec<QuantityReport>,
    /// Relative error against the reference (completed runs that produced their quantities).
    pub error: Option<f64>,
    /// On the Pareto front of error against wall time.
    pub pareto: bool,
}

fn default_precision() -> String {
    Precision::F64.name().into()
}

impl PointResult {
    fn new(p: &Point, series_key: &str) -> Self {
        PointResult {
            index: p.index,
            settings: p.settings.clone(),
            series: p.get(series_key).unwrap_or("").trim_matches('"').to_string(),
            status: PointStatus::Invalid,
            reason: None,
            warnings: Vec::new(),
            nx: 0,
            ny: 0,
            tau: 0.0,
            precision: default_precision(),
            dt: 0.0,
            mach: 0.0,
            cell_reynolds: 0.0,
            steps: 0,
            cell_updates: 0,
            wall_time: 0.0,
            mlups: 0.0,
            memory_bytes: 0,
            stage_times: Vec::new(),
            ibm_iterations_mean: None,
            quantities: Vec::new(),
            error: None,
            pareto: false,
        }
    }

    /// `k=v k=v`.
    pub fn label(&self) -> String {
        self.settings.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
    }
}

/// The cheapest run within a target error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Recommendation {
    /// Target relative error.
    pub target: f64,
    /// Index of the cheapest run within it (none if no run is).
    pub point: Option<usize>,
}

/// An axis as reported.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AxisReport {
    /// Dotted key.
    pub key: String,
    /// Values.
    pub values: Vec<String>,
}

/// Everything a sweep found (`sweep.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepReport {
    /// Scenario name.
    pub scenario: String,
    /// The command that produced it.
    pub command: String,
    /// Reference name.
    pub reference: String,
    /// What the error means, with the reference's source.
    pub reference_description: String,
    /// For the `finest` reference, the run used.
    pub reference_point: Option<usize>,
    /// How the finest run was chosen, when that was not clear-cut.
    pub reference_note: Option<String>,
    /// What varied.
    pub axes: Vec<AxisReport>,
    /// The key that names the plot's series.
    pub series_key: String,
    /// Solver threads.
    pub threads: usize,
    /// One entry per run, in plan order.
    pub points: Vec<PointResult>,
    /// The cheapest run within each target.
    pub recommendations: Vec<Recommendation>,
}

impl SweepReport {
    /// Lines naming the recommended setting per target.
    pub fn recommendation_lines(&self) -> Vec<String> {
        self.recommendations
            .iter()
            .map(|r| match r.point {
                Some(i) => {
                    let p = &self.points[i];
                    format!(
                        "within {} %: {} ({:.3} s wall, error {:.2} %)",
                        fmt_percent(r.target),
                        p.label(),
                        p.wall_time,
                        100.0 * p.error.unwrap_or(f64::NAN)
                    )
                }
                None => format!("within {} %: no run of this sweep", fmt_percent(r.target)),
            })
            .collect()
    }
}

fn fmt_percent(t: f64) -> String {
    let p = 100.0 * t;
    if (p - p.round()).abs() < 1e-9 { format!("{}", p.round()) } else { format!("{p}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(index: usize, wall: f64, error: Option<f64>) -> PointResult {
        let p = Point { index, settings: vec![("a".into(), index.to_string())] };
        let mut r = PointResult::new(&p, "a");
        r.status = PointStatus::Completed;
        r.wall_time = wall;
        r.error = error;
        r
    }

    #[test]
    fn the_pareto_front_keeps_runs_no_other_beats_on_both() {
        let mut rs = vec![
            result(0, 1.0, Some(0.10)),
            result(1, 2.0, Some(0.05)),
            result(2, 3.0, Some(0.08)), // beaten by 1
            result(3, 4.0, Some(0.01)),
            result(4, 0.5, None), // failed runs are never on it
        ];
        mark_pareto(&mut rs, None);
        let front: Vec<bool> = rs.iter().map(|r| r.pareto).collect();
        assert_eq!(front, vec![true, true, false, true, false]);
        // The reference (here run 3) neither joins the front nor pushes others off it.
        rs[3].error = Some(0.0);
        rs.push(result(5, 5.0, Some(0.005)));
        mark_pareto(&mut rs, Some(3));
        assert!(!rs[3].pareto && rs[5].pareto);
    }

    #[test]
    fn finest_errors_match_quantities_by_name_and_scale_by_the_speed() {
        let q = |name: &str, v| QuantityReport {
            name: name.into(),
            unit: "m/s".into(),
            value: Some(v),
            expected: None,
        };
        let want = [q("a", 1.0), q("b", 0.0)];
        let run = [q("b", 0.02), q("a", 0.99)];
        assert!((finest_error(&run, &want).expect("error") - 0.02).abs() < 1e-12);
        assert_eq!(finest_error(&[q("c", 1.0), q("b", 0.0)], &want), None);
        assert_eq!(finest_error(&[q("a", 1.0)], &want), None);
    }
}
