//! One run of a scenario, the way `slurry run`, `slurry sweep` and the service's jobs all run
//! it:
//!
//! 1. [`load`]: a scenario file (or a bundled one, by name) with `--set` overrides, validated;
//! 2. [`Pipeline`]: the simulation built, the MCAP recording and the CSV trace attached if
//!    asked for, and the caller's [`Watch`] (progress, cancellation, measurements) called on
//!    every frame with the run's [`Progress`];
//! 3. [`Outcome`]: the report, the summary, and how the recording and the trace ended.
//!
//! Nothing here picks a thread pool: callers run [`Pipeline::run`] inside theirs.

pub mod console;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::Value;
use thiserror::Error;

use crate::coupling::{
    Control, Frame, Observer, ObserverFailure, RunReport, RunStatus, Simulation,
};
use crate::lbm::LbmError;
use crate::output::{
    Checkpoint, CheckpointError, LogEntry, OutputError, Recorder, RecorderInfo, RunSummary,
    RunWarnings, TraceWriter, Traced,
};
use crate::scenario::{
    self, CheckpointPlan, OverrideError, ScenarioError, Validated, ValidationLimits,
};
use crate::state::State;

/// Why a scenario could not be loaded.
#[derive(Debug, Error)]
pub enum LoadError {
    /// The file could not be read (and no bundled scenario has that name).
    #[error("reading {} (bundled scenarios: {bundled})", path.display())]
    Read {
        /// The path given.
        path: PathBuf,
        /// The bundled scenarios' names, comma-separated.
        bundled: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A `--set` override is malformed or does not fit the document.
    #[error(transparent)]
    Override(#[from] OverrideError),
    /// The scenario is not JSON, does not fit the schema, or is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// The text of the scenario at `path`, or of the bundled scenario of that name when no such
/// file exists.
pub fn read_text(path: &Path) -> Result<String, LoadError> {
    let bundled = path.to_str().and_then(scenario::bundled);
    match bundled {
        Some(t) if !path.exists() => Ok(t.to_string()),
        _ => std::fs::read_to_string(path).map_err(|source| LoadError::Read {
            path: path.to_path_buf(),
            bundled: scenario::BUNDLED.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            source,
        }),
    }
}

/// The scenario at `path` as JSON, with the overrides `set` (`KEY=VALUE`) applied in order.
pub fn load_value(path: &Path, set: &[String]) -> Result<Value, LoadError> {
    let mut value = scenario::parse_value(&read_text(path)?)?;
    for s in set {
        scenario::apply_override(&mut value, s)?;
    }
    Ok(value)
}

/// The scenario at `path` with the overrides `set`, validated against `limits`.
pub fn load(
    path: &Path,
    set: &[String],
    limits: &ValidationLimits,
) -> Result<Validated, LoadError> {
    Ok(scenario::from_value(load_value(path, set)?, limits)?)
}

/// Wall time a loop runs before its rate gives a time still to go (0.5 s): the first steps
/// include the set-up of caches and pools, and a rate over a few of them is noise.
pub const ETA_AFTER_S: f64 = 0.5;

/// How far a run has got, as progress displays and events report it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Steps completed.
    pub step: u64,
    /// Steps the run takes in all.
    pub total: u64,
    /// `step / total`, 0 to 1.
    pub fraction: f64,
    /// Wall time since the loop started [s].
    pub elapsed_s: f64,
    /// Million lattice-cell updates per second so far.
    pub mlups: f64,
    /// Wall time still to go at the rate so far [s]; `None` until the loop has run for
    /// [`ETA_AFTER_S`] and taken a step, before which the rate says nothing yet.
    pub eta_s: Option<f64>,
}

impl Progress {
    /// The progress at `step` of `total` on a lattice of `cells` cells, `elapsed` into the
    /// loop.
    pub fn new(step: u64, total: u64, cells: f64, elapsed: Duration) -> Self {
        Progress::resumed(step, 0, total, cells, elapsed)
    }

    /// As [`Progress::new`] for a loop that started at step `first` (a resumed run): the rate
    /// counts the steps taken since.
    pub fn resumed(step: u64, first: u64, total: u64, cells: f64, elapsed: Duration) -> Self {
        let elapsed_s = elapsed.as_secs_f64().max(1e-9);
        let rate = step.saturating_sub(first) as f64 / elapsed_s;
        Progress {
            step,
            total,
            fraction: step as f64 / total.max(1) as f64,
            elapsed_s,
            mlups: cells * rate / 1e6,
            eta_s: (elapsed_s >= ETA_AFTER_S && step > first)
                .then(|| total.saturating_sub(step) as f64 / rate),
        }
    }

    /// Whole per cent done, 0 to 100.
    pub fn percent(&self) -> u8 {
        (100 * self.step / self.total.max(1)) as u8
    }
}

/// What a caller watches of a run besides its recording and trace: progress, cancellation,
/// measurements. Both methods default to doing nothing.
pub trait Watch {
    /// Called on every frame, after the recording and the trace took it; [`Control::Stop`]
    /// ends the run cleanly (cancellation).
    fn frame(&mut self, _frame: &Frame<'_>, _progress: &Progress) -> Control {
        Control::Continue
    }

    /// The recording's new `/log` entries (warnings and errors), as they are written.
    fn logged(&mut self, _entries: Vec<LogEntry>) {}

    /// What the watch keeps across a resume, saved with each checkpoint
    /// ([`Checkpoint::extra`]; default none). A caller that resumes restores its watch from it.
    fn checkpoint_extra(&mut self) -> String {
        String::new()
    }
}

/// Watches nothing.
impl Watch for () {}

/// Why a run could not start.
#[derive(Debug, Error)]
pub enum RunError {
    /// The simulation could not be built (the cause is the error's source).
    #[error("building the simulation")]
    Build(#[from] LbmError),
    /// The trace file could not be created (the cause is the error's source).
    #[error("creating {}", path.display())]
    Trace {
        /// The trace file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The recording could not be started.
    #[error(transparent)]
    Record(#[from] OutputError),
    /// The checkpoint to resume from does not fit this scenario or build.
    #[error(transparent)]
    Resume(#[from] CheckpointError),
}

/// Why the run's own observers failed (the run then ends `failed`, its recording finished).
#[derive(Debug, Error)]
pub enum ObserveError {
    /// Writing the CSV trace failed.
    #[error("writing the trace: {0}")]
    Trace(#[from] std::io::Error),
    /// Writing the recording failed.
    #[error(transparent)]
    Record(#[from] OutputError),
    /// Writing a checkpoint failed (the previous one, if any, is intact).
    #[error("writing a checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
}

/// The checkpoints a run wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CheckpointReport {
    /// The file (each checkpoint replaced the last).
    pub path: PathBuf,
    /// Checkpoints written.
    pub written: u64,
    /// Step of the last one (0: none).
    pub last_step: u64,
    /// Size of the last one [bytes].
    pub bytes: u64,
    /// Wall time the time loop spent on checkpoints: copying the state, and waiting for the
    /// previous write when the next was due before it ended [s].
    pub blocked_s: f64,
    /// Wall time of the writes themselves (encoding, writing, syncing), done beside the time
    /// loop [s].
    pub write_s: f64,
    /// Why the last write failed, if it did after the run's last step (one that fails earlier
    /// fails the run).
    pub error: Option<String>,
}

/// How a run ended, with everything it wrote.
#[derive(Debug)]
pub struct Outcome {
    /// The solver's report.
    pub report: RunReport,
    /// The summary (`--summary`, the service's `summary.json`).
    pub summary: RunSummary,
    /// The finished recording's path, or why finishing it failed (`None`: not recorded).
    pub recording: Option<Result<PathBuf, OutputError>>,
    /// Whether the trace was flushed (`None`: no trace).
    pub trace: Option<std::io::Result<()>>,
    /// Memory the fluid holds at the end [bytes] (buffers made on first use included).
    pub memory_bytes: u64,
    /// The checkpoints written (`None`: none asked for).
    pub checkpoints: Option<CheckpointReport>,
    /// The step the run resumed from (`None`: it started at step 0).
    pub resumed_from: Option<u64>,
}

/// One run of a validated scenario, with what it writes and how it is watched.
pub struct Pipeline<'v> {
    v: &'v Validated,
    record: Option<(PathBuf, RecorderInfo)>,
    trace: Option<(PathBuf, Traced)>,
    every_step_if_moving: bool,
    checkpoint: Option<(PathBuf, CheckpointPlan)>,
    after_checkpoint: Option<AfterCheckpoint>,
    resume: Option<(PathBuf, Checkpoint)>,
}

/// Called with the step of each checkpoint and the length of the partial recording at it
/// (`None` without a recording) once the checkpoint file is written and synced, on the thread
/// that wrote it (the time loop goes on meanwhile; the next checkpoint waits for it). The
/// recording's bytes up to that length are final; past it, the writer may still patch them.
pub type AfterCheckpoint = std::sync::Arc<dyn Fn(u64, Option<u64>) + Send + Sync>;

impl<'v> Pipeline<'v> {
    /// A run of `v` that records nothing, observed every `output.every` steps.
    pub fn new(v: &'v Validated) -> Self {
        Pipeline {
            v,
            record: None,
            trace: None,
            every_step_if_moving: false,
            checkpoint: None,
            after_checkpoint: None,
            resume: None,
        }
    }

    /// Calls `f` after each checkpoint is written (a service copies it elsewhere).
    pub fn after_checkpoint(mut self, f: AfterCheckpoint) -> Self {
        self.after_checkpoint = Some(f);
        self
    }

    /// Saves the run's state to `path` on `plan`'s schedule (each checkpoint replaces the
    /// last; a plan that asks for none writes none).
    pub fn checkpoint(mut self, path: PathBuf, plan: CheckpointPlan) -> Self {
        self.checkpoint = plan.is_set().then_some((path, plan));
        self
    }

    /// Starts from `checkpoint` (read from `path`) instead of step 0: the run continues to the
    /// scenario's last step and ends as the uninterrupted run would have, bit for bit. The
    /// recording continues the earlier run's at the same path, if there is one
    /// ([`Recorder::resume`]); the trace holds the steps after the checkpoint.
    pub fn resume(mut self, path: PathBuf, checkpoint: Checkpoint) -> Self {
        self.resume = Some((path, checkpoint));
        self
    }

    /// Records the run into the MCAP file `path`, with `info` in its `scenario` metadata.
    pub fn record(mut self, path: PathBuf, info: RecorderInfo) -> Self {
        self.record = Some((path, info));
        self
    }

    /// Writes the `traced` disks of every reported frame into the CSV file `path`.
    pub fn trace(mut self, path: PathBuf, traced: Traced) -> Self {
        self.trace = Some((path, traced));
        self
    }

    /// Shows the watch every step of a scene with moving disks (a probe that measures a landing
    /// needs them all); the recording and the trace keep to `output.every`.
    pub fn watch_moving_every_step(mut self) -> Self {
        self.every_step_if_moving = true;
        self
    }

    /// Builds the simulation, attaches the trace and the recording, runs every step reporting
    /// to `watch`, and finishes the recording (whatever the run's end) and the trace.
    pub fn run<W: Watch>(self, watch: &mut W) -> Result<Outcome, RunError> {
        let v = self.v;
        let every =
            if self.every_step_if_moving && v.has_moving_particles() { 1 } else { v.observe_every };
        let mut sim = v.build_observed(every)?;
        let mut warned = RunWarnings::default();
        let resumed_from = match self.resume {
            Some((path, c)) => {
                c.check_scenario(v, &path)?;
                let step = c.step;
                sim.restore(c.state)
                    .map_err(|source| CheckpointError::State { path: path.clone(), source })?;
                warned = RunWarnings::restore(&c.warnings).unwrap_or_default();
                Some(step)
            }
            None => None,
        };
        let first = resumed_from.unwrap_or(0);
        let trace = match self.trace {
            Some((path, traced)) => Some(
                TraceWriter::create(&path, v.output.every, v.derived.steps, traced)
                    .map_err(|source| RunError::Trace { path, source })?,
            ),
            None => None,
        };
        let recorder = match (&self.record, resumed_from) {
            (Some((path, info)), Some(step)) => {
                let mut r = Recorder::resume(path, v, info, step)?.0;
                r.set_warnings(warned.clone());
                Some(r)
            }
            (Some((path, info)), None) => Some(Recorder::create(path, v, info)?),
            (None, _) => None,
        };
        let mut obs = Observers {
            recorder,
            trace,
            warnings: warned,
            watch,
            total: v.derived.steps,
            first,
            cells: (v.derived.nx * v.derived.ny) as f64,
            start: Instant::now(),
            checkpoints: self.checkpoint.map(|(path, plan)| Checkpoints {
                v,
                plan,
                last: Instant::now(),
                report: CheckpointReport { path, ..Default::default() },
                pending: None,
                then: self.after_checkpoint,
            }),
        };
        let mut report = sim.run(&mut obs);
        // A stopped run (Ctrl-C, a cancelled job) leaves a checkpoint of the step it stopped
        // after, to resume from.
        if matches!(report.status, RunStatus::Stopped)
            && report.steps < v.derived.steps
            && let Err(e) = obs.checkpoint_stopped(&mut sim, report.steps)
        {
            report.status = RunStatus::Failed(ObserverFailure::new(e));
        }
        let run_warnings = obs.warnings().list().to_vec();
        let Observers { recorder, trace, watch, checkpoints, .. } = obs;
        let recording = recorder.map(|mut r| {
            let logged = r.take_logged();
            if !logged.is_empty() {
                watch.logged(logged);
            }
            r.finish(&report)
        });
        let trace = trace.map(TraceWriter::finish);
        Ok(Outcome {
            summary: RunSummary::new(v, &report).with_run_warnings(&run_warnings),
            report,
            recording,
            trace,
            memory_bytes: sim.fluid().memory_bytes() as u64,
            checkpoints: checkpoints.map(Checkpoints::finish),
            resumed_from,
        })
    }
}

/// The checkpoint schedule and what it wrote. The time loop only copies the state; a thread
/// beside it encodes, writes and syncs the file, one write at a time (a checkpoint due while
/// the last is still being written waits for it).
struct Checkpoints<'v> {
    v: &'v Validated,
    plan: CheckpointPlan,
    /// When the last checkpoint (or the loop) started.
    last: Instant,
    report: CheckpointReport,
    /// The write in flight.
    pending: Option<std::thread::JoinHandle<Result<Written, CheckpointError>>>,
    /// Called after each write.
    then: Option<AfterCheckpoint>,
}

/// A finished write: its step, its size [bytes] and its wall time [s].
type Written = (u64, u64, f64);

impl Checkpoints<'_> {
    fn due(&self, step: u64) -> bool {
        let by_steps = self.plan.every.is_some_and(|n| step.is_multiple_of(n));
        let by_time = self.plan.interval_s.is_some_and(|t| self.last.elapsed().as_secs_f64() >= t);
        by_steps || by_time
    }

    fn write(
        &mut self,
        step: u64,
        state: State,
        (extra, warnings): (String, String),
        copy_s: f64,
        recorded: Option<u64>,
    ) -> Result<(), CheckpointError> {
        let t = Instant::now();
        self.settle()?;
        let c = Checkpoint { extra, warnings, ..Checkpoint::new(self.v, step, state) };
        let path = self.report.path.clone();
        let then = self.then.clone();
        self.pending = Some(std::thread::spawn(move || {
            let t = Instant::now();
            let bytes = c.write(&path)?;
            let secs = t.elapsed().as_secs_f64();
            if let Some(f) = then {
                f(step, recorded);
            }
            Ok((step, bytes, secs))
        }));
        self.report.blocked_s += copy_s + t.elapsed().as_secs_f64();
        self.last = Instant::now();
        Ok(())
    }

    /// Waits for the write in flight and records it.
    fn settle(&mut self) -> Result<(), CheckpointError> {
        let Some(h) = self.pending.take() else { return Ok(()) };
        let (step, bytes, secs) = h.join().unwrap_or_else(|_| {
            Err(CheckpointError::Encode { message: "the checkpoint writer panicked".into() })
        })?;
        let r = &mut self.report;
        r.written += 1;
        r.last_step = step;
        r.bytes = bytes;
        r.write_s += secs;
        Ok(())
    }

    /// The report, once the last write has ended.
    fn finish(mut self) -> CheckpointReport {
        if let Err(e) = self.settle() {
            self.report.error = Some(e.to_string());
        }
        self.report
    }
}

/// The recording, the trace and the caller's watch, as one observer.
struct Observers<'w, W> {
    recorder: Option<Recorder>,
    trace: Option<TraceWriter>,
    /// The run-time warnings, when no recording watches them.
    warnings: RunWarnings,
    watch: &'w mut W,
    total: u64,
    /// The step the loop started from.
    first: u64,
    cells: f64,
    start: Instant,
    checkpoints: Option<Checkpoints<'w>>,
}

impl<W: Watch> Observers<'_, W> {
    /// The run-time warnings: the recording's, which watches them itself, or else these.
    fn warnings(&self) -> &RunWarnings {
        self.recorder.as_ref().map_or(&self.warnings, Recorder::warnings_state)
    }

    /// After a stop at `step`: a checkpoint of that step, unless the last one is of it, and
    /// waits for it to be written.
    fn checkpoint_stopped(&mut self, sim: &mut Simulation, step: u64) -> Result<(), ObserveError> {
        let Some(c) = self.checkpoints.as_mut() else { return Ok(()) };
        c.settle()?;
        if c.report.last_step == step {
            return Ok(());
        }
        let t = Instant::now();
        let state = sim.save_state();
        self.state(step, state, t.elapsed().as_secs_f64())?;
        self.checkpoints.as_mut().map_or(Ok(()), Checkpoints::settle)?;
        Ok(())
    }
}

impl<W: Watch> Observer for Observers<'_, W> {
    type Error = ObserveError;

    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, ObserveError> {
        if let Some(r) = self.recorder.as_mut() {
            r.observe(frame)?;
            let logged = r.take_logged();
            if !logged.is_empty() {
                self.watch.logged(logged);
            }
        } else {
            let _ = self.warnings.observe(frame);
        }
        if let Some(t) = self.trace.as_mut() {
            t.observe(frame)?;
        }
        let elapsed = self.start.elapsed();
        let progress = Progress::resumed(frame.step, self.first, self.total, self.cells, elapsed);
        Ok(self.watch.frame(frame, &progress))
    }

    fn wants_state(&mut self, step: u64) -> bool {
        self.checkpoints.as_ref().is_some_and(|c| c.due(step))
    }

    fn state(&mut self, step: u64, state: State, copy_s: f64) -> Result<Control, ObserveError> {
        // The recording up to the checkpoint's step in the file first: once the checkpoint
        // exists, so does the recording it resumes.
        let mut recorded = None;
        if let Some(r) = self.recorder.as_mut() {
            r.flush()?;
            recorded = Some(r.flushed_len()?);
        }
        let warned = self.warnings().save();
        if let Some(c) = self.checkpoints.as_mut() {
            c.write(step, state, (self.watch.checkpoint_extra(), warned), copy_s, recorded)?;
        }
        Ok(Control::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_time_to_go_is_told_before_the_rate_means_something() {
        let at =
            |step, first, ms| Progress::resumed(step, first, 100, 1e6, Duration::from_millis(ms));
        // At the start, and within the first half second, no estimate.
        assert_eq!(at(0, 0, 0).eta_s, None);
        assert_eq!(at(5, 0, 400).eta_s, None);
        // A resumed loop that has taken no step of its own yet has no rate either.
        assert_eq!(at(40, 40, 2000).eta_s, None);
        // 10 steps in 1 s: 90 to go, 9 s; 1e6 cells × 10 steps/s = 10 MLUPS.
        let p = at(10, 0, 1000);
        assert_eq!(p.eta_s, Some(9.0));
        assert!((p.mlups - 10.0).abs() < 1e-12);
        // Resumed at 50, 10 steps of its own in 1 s: 40 to go, 4 s.
        assert_eq!(at(60, 50, 1000).eta_s, Some(4.0));
    }
}
