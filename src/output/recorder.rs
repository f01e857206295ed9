//! The MCAP recording of a run: an [`Observer`] that writes one file per run.
//!
//! Layout (the public contract; see the README):
//!
//! | channel | encoding | schema | when |
//! |---|---|---|---|
//! | `/particles` | json | `slurry.Particles` | every `output.every` steps |
//! | `/solver/stats` | json | `slurry.SolverStats` | every `output.every` steps |
//! | `/scene/particles` | protobuf | `foxglove.SceneUpdate` | every `output.every` steps (moving disks) |
//! | `/scene/domain` | protobuf | `foxglove.SceneUpdate` | once at t = 0 (walls, fixed disks) |
//! | `/fluid/grid` | protobuf | `foxglove.Grid` | every `output.fields_every` steps, and the last |
//! | `/log` | protobuf | `foxglove.Log` | warnings and errors, with their step |
//!
//! Log time = publish time = each message's own `timestamp` = simulated time in ns from 0.
//! Metadata `scenario` (first record) and `result` (last), attachment `scenario.json`. The file
//! is written as `NAME.mcap.partial`, then synced and renamed by [`Recorder::finish`]; a run that
//! diverges, fails or is stopped still finishes a valid file that says why in `result`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use foxglove::Encode;
use thiserror::Error;

use crate::coupling::{Control, Frame, Observer, RunReport, Stage, StageTimings};
use crate::output::fields::{self, DiskShapes};
use crate::output::messages::{
    ParticleMsg, ParticlesMsg, SolverStatsMsg, StageMs, Time, schema_of, units_of,
};
use crate::output::pipe::Pipe;
use crate::output::scene::{self, DiskView, DomainView, Level};
use crate::output::warnings::RunWarnings;
use crate::scenario::{OutputPlan, Severity, Validated};
use crate::units::UnitSystem;

/// The channels' topics (the layout above), each written once.
pub mod topic {
    /// Particle states, forces and IBM convergence (json).
    pub const PARTICLES: &str = "/particles";
    /// Solver statistics (json).
    pub const SOLVER_STATS: &str = "/solver/stats";
    /// Moving disks as scene entities (protobuf).
    pub const SCENE_PARTICLES: &str = "/scene/particles";
    /// Walls and fixed disks, once (protobuf).
    pub const SCENE_DOMAIN: &str = "/scene/domain";
    /// Fluid fields (protobuf `foxglove.Grid`).
    pub const FLUID_GRID: &str = "/fluid/grid";
    /// Warnings and errors (protobuf `foxglove.Log`).
    pub const LOG: &str = "/log";
}

/// Why the recording failed.
#[derive(Debug, Error)]
pub enum OutputError {
    /// The file could not be created, written, synced or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("writing MCAP {path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("encoding a {channel} message: {message}")]
    Encode {
        /// The channel.
        channel: &'static str,
        /// What the encoder said.
        message: String,
    },
}

/// Extra facts for the `scenario` metadata (e.g. the service's job id).
#[derive(Clone, Debug, Default)]
pub struct RecorderInfo {
    /// Key–value pairs added to the `scenario` metadata record.
    pub extra: Vec<(String, String)>,
    /// Write no viewer layout beside the recording (default false: `NAME.layout.json` is
    /// written with `NAME.mcap`, see [`crate::output::layout`]).
    pub no_layout: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct Channels {
    particles: Option<u16>,
    stats: Option<u16>,
    scene: Option<u16>,
    domain: Option<u16>,
    grid: Option<u16>,
    log: u16,
}

/// Writes a run into an MCAP file; see the module documentation for the layout.
pub struct Recorder {
    /// The writer, on a thread of its own from the first message on.
    writer: Pipe,
    partial: PathBuf,
    target: PathBuf,
    plan: OutputPlan,
    ch: Channels,
    seq: BTreeMap<u16, u32>,
    units: UnitSystem,
    total_steps: u64,
    cells: f64,
    start: Instant,
    last_flush: Instant,
    last: Option<(u64, Instant, StageTimings)>,
    last_ns: u64,
    run_warnings: RunWarnings,
    buf: Vec<u8>,
    logged: Vec<LogEntry>,
    /// The scene for the layout written at the end (`None`: no layout).
    layout: Option<crate::output::layout::LayoutScene>,
    /// Smallest and largest value of the first field in the grids written.
    first_field: Option<[f32; 2]>,
}

/// `NAME.layout.json` beside the recording `NAME.mcap` (or `NAME` + `.layout.json`).
pub fn layout_path(recording: &Path) -> PathBuf {
    let s = recording.to_string_lossy();
    PathBuf::from(format!("{}.layout.json", s.strip_suffix(".mcap").unwrap_or(&s)))
}

/// A message written to `/log`, kept for other consumers (the service's event stream).
#[derive(Clone, Debug, PartialEq)]
pub struct LogEntry {
    /// Simulated time [ns].
    pub time_ns: u64,
    /// Severity.
    pub level: Level,
    /// Subsystem (`lbm`, `ibm`, `dem`, `scenario`, `run`).
    pub subsystem: String,
    /// The message.
    pub message: String,
}

/// The `/log` line a recording starts with: the scene, its lattice, its coupling and what it
/// will cost (cells × steps and the lattice's memory).
pub fn start_line(v: &Validated) -> String {
    let d = &v.derived;
    let disks = match &v.particles {
        None => "no disks".to_string(),
        Some(p) => {
            let method = if p.coupling.ibm().is_some() { "IBM" } else { "IMB" };
            let fixed = p.disks.iter().filter(|d| d.fixed).count();
            format!("{} disks ({fixed} fixed), coupled by {method}", p.disks.len())
        }
    };
    format!(
        "start: {}: {} × {} cells of {:.4e} m, {} steps of {:.4e} s ({:.4e} s), τ = {}, {} {}, {disks}; {:.3e} cell updates, {:.1} MiB of lattice",
        v.file.name.as_deref().unwrap_or("scenario"),
        d.nx,
        d.ny,
        d.h,
        d.steps,
        d.dt,
        d.steps as f64 * d.dt,
        d.tau,
        d.collision,
        d.precision,
        d.cell_updates() as f64,
        d.lattice_bytes as f64 / f64::from(1u32 << 20),
    )
}

/// The `/log` line a recording ends with: how the run ended, its steps, wall time and speed.
pub fn end_line(report: &RunReport, total_steps: u64) -> String {
    format!(
        "end: {} after {} of {total_steps} steps ({:.4e} s simulated) in {:.2} s of wall time, {:.1} MLUPS",
        report.status.name(),
        report.steps,
        report.sim_time,
        report.wall_time,
        report.mlups,
    )
}

/// Nanoseconds of simulated time after `step` steps of `dt` seconds.
pub fn step_nanos(step: u64, dt: f64) -> u64 {
    (step as f64 * dt * 1e9).round() as u64
}

impl Recorder {
    /// Starts recording `v` into `path` (written as `path.partial` until [`Recorder::finish`]).
    pub fn create(path: &Path, v: &Validated, info: &RecorderInfo) -> Result<Self, OutputError> {
        Ok(Self::open(path, v, info, None)?.0)
    }

    /// Continues the recording at `path` of a run of `v` resumed after step `step`: the
    /// messages its earlier run wrote up to that step (from `path.partial`, repaired as
    /// [`crate::output::recover`] does, or from a finished `path` of a stopped run) are copied
    /// into a new `path.partial`, which then records the rest, so the finished file has every
    /// step once, in order. Without an earlier file it starts a new recording. Returns the
    /// recorder and the messages kept.
    pub fn resume(
        path: &Path,
        v: &Validated,
        info: &RecorderInfo,
        step: u64,
    ) -> Result<(Self, u64), OutputError> {
        let earlier = [partial_path(path), path.to_path_buf()].into_iter().find(|p| p.exists());
        let Some(earlier) = earlier else { return Ok((Self::create(path, v, info)?, 0)) };
        let bytes = std::fs::read(&earlier)
            .map_err(|source| OutputError::Io { path: earlier.clone(), source })?;
        let until = step_nanos(step, v.units.dt);
        let (mut rec, kept) = Self::open(path, v, info, Some((&bytes, until)))?;
        rec.log(until, Level::Info, "run", format!("resumed from a checkpoint after step {step}"))?;
        Ok((rec, kept))
    }

    fn open(
        path: &Path,
        v: &Validated,
        info: &RecorderInfo,
        earlier: Option<(&[u8], u64)>,
    ) -> Result<(Self, u64), OutputError> {
        let target = path.to_path_buf();
        let partial = partial_path(path);
        // A continued recording is written beside the earlier one and renamed over it once
        // the earlier messages are in: a crash meanwhile leaves the earlier file.
        let writing = match earlier {
            Some(_) => {
                let mut w = partial.clone().into_os_string();
                w.push(".resume");
                PathBuf::from(w)
            }
            None => partial.clone(),
        };
        let io = |source| OutputError::Io { path: writing.clone(), source };
        let file = File::create(&writing).map_err(io)?;
        let mc = |source| OutputError::Mcap { path: writing.clone(), source };
        let mut writer = write_options().create(BufWriter::new(file)).map_err(mc)?;
        let mut copied = None;
        if let Some((bytes, until)) = earlier {
            // The earlier run's metadata, attachment, channels and messages up to `until`.
            copied = Some(
                crate::output::recover::copy_complete(bytes, &mut writer, Some(until))
                    .map_err(mc)?,
            );
        } else {
            // Metadata and attachment first: either closes the current chunk, and a chunk of
            // only schema and channel records is one a viewer flags as empty.
            writer.write_metadata(&scenario_metadata(v, info)).map_err(mc)?;
            let particles = v.particles.is_some();
            writer.write_metadata(&units_metadata(&v.output, particles)).map_err(mc)?;
            let json = serde_json::to_vec_pretty(&v.accepted_json()).map_err(|e| {
                OutputError::Encode { channel: "scenario.json", message: e.to_string() }
            })?;
            writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: "scenario.json".into(),
                    media_type: "application/json".into(),
                    data: json.into(),
                })
                .map_err(mc)?;
        }
        let plan = v.output.clone();
        let has_particles = v.particles.is_some();
        let mut ch = Channels::default();
        let none = BTreeMap::new();
        let json_channel = |w: &mut mcap::Writer<_>, topic: &str, schema: serde_json::Value| {
            let name = schema["title"].as_str().unwrap_or(topic).to_string();
            let data = serde_json::to_vec(&schema)
                .map_err(|e| OutputError::Encode { channel: "schema", message: e.to_string() })?;
            let id = w.add_schema(&name, "jsonschema", &data).map_err(mc)?;
            w.add_channel(id, topic, "json", &none).map_err(mc)
        };
        if plan.particles && has_particles {
            ch.particles =
                Some(json_channel(&mut writer, topic::PARTICLES, schema_of::<ParticlesMsg>())?);
        }
        if plan.stats {
            ch.stats = Some(json_channel(
                &mut writer,
                topic::SOLVER_STATS,
                schema_of::<SolverStatsMsg>(),
            )?);
        }
        let proto = |w: &mut mcap::Writer<_>, topic: &str, schema: Option<foxglove::Schema>| {
            let s = schema.ok_or(OutputError::Encode {
                channel: "schema",
                message: format!("no schema for {topic}"),
            })?;
            let id = w.add_schema(&s.name, &s.encoding, &s.data).map_err(mc)?;
            w.add_channel(id, topic, "protobuf", &none).map_err(mc)
        };
        if plan.scene {
            ch.domain = Some(proto(
                &mut writer,
                topic::SCENE_DOMAIN,
                foxglove::messages::SceneUpdate::get_schema(),
            )?);
            let moving = v.particles.as_ref().is_some_and(|p| p.disks.iter().any(|d| !d.fixed));
            if moving {
                ch.scene = Some(proto(
                    &mut writer,
                    topic::SCENE_PARTICLES,
                    foxglove::messages::SceneUpdate::get_schema(),
                )?);
            }
        }
        if !plan.fields.is_empty() {
            ch.grid = Some(proto(
                &mut writer,
                topic::FLUID_GRID,
                foxglove::messages::Grid::get_schema(),
            )?);
        }
        ch.log = proto(&mut writer, topic::LOG, foxglove::messages::Log::get_schema())?;
        let writer = Pipe::new(writer)
            .map_err(|source| OutputError::Io { path: partial.clone(), source })?;
        let mut rec = Recorder {
            writer,
            partial,
            target,
            plan,
            ch,
            seq: copied.as_ref().map(|c| c.sequence.clone()).unwrap_or_default(),
            units: v.units,
            total_steps: v.derived.steps,
            cells: (v.derived.nx * v.derived.ny) as f64,
            start: Instant::now(),
            last_flush: Instant::now(),
            last: None,
            last_ns: copied.as_ref().and_then(|c| c.last_log_time).unwrap_or(0),
            run_warnings: RunWarnings::default(),
            buf: Vec::with_capacity(4096),
            logged: Vec::new(),
            layout: (!info.no_layout).then(|| crate::output::layout::LayoutScene::of(v)),
            first_field: None,
        };
        if let Some(c) = &copied {
            // The earlier messages are in the new file: it takes the earlier one's place.
            rec.flush()?;
            std::fs::rename(&writing, &rec.partial)
                .map_err(|source| OutputError::Io { path: rec.partial.clone(), source })?;
            if rec.target.exists() {
                std::fs::remove_file(&rec.target)
                    .map_err(|source| OutputError::Io { path: rec.target.clone(), source })?;
            }
            return Ok((rec, c.messages));
        }
        rec.log(0, Level::Info, "run", start_line(v))?;
        for w in &v.warnings {
            let level = match w.severity {
                Severity::Error => Level::Error,
                Severity::Warning => Level::Warning,
            };
            rec.log(0, level, "scenario", w.to_string())?;
        }
        if let Some(id) = rec.ch.domain {
            let d = &v.file.domain;
            let b = &v.fluid.boundaries;
            let fixed: Vec<DiskView> = v
                .particles
                .iter()
                .flat_map(|p| p.disks.iter().enumerate())
                .filter(|(_, d)| d.fixed)
                .map(|(i, d)| DiskView {
                    id: i as u32,
                    position: [d.position.x, d.position.y],
                    radius: d.radius,
                    angle: d.angle,
                    force: None,
                })
                .collect();
            let view = DomainView {
                width: d.width,
                height: d.height,
                spacing: d.spacing,
                solid: [&b.left, &b.right, &b.bottom, &b.top].map(|s| !s.is_periodic()),
                fixed: &fixed,
            };
            rec.write_proto(id, 0, &scene::domain_update(&view), topic::SCENE_DOMAIN)?;
        }
        Ok((rec, 0))
    }

    /// The `/log` messages written since the last call (a bounded few per run: each kind of
    /// warning is logged once, unconverged IBM steps at most 21 times).
    pub fn take_logged(&mut self) -> Vec<LogEntry> {
        std::mem::take(&mut self.logged)
    }

    fn write_raw(&mut self, channel: u16, ns: u64, data: &[u8]) -> Result<(), OutputError> {
        let seq = self.seq.entry(channel).or_insert(0);
        *seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: ns,
            publish_time: ns,
        };
        self.last_ns = self.last_ns.max(ns);
        self.writer
            .write(header, data.to_vec())
            .map_err(|source| OutputError::Mcap { path: self.partial.clone(), source })
    }

    fn write_proto<M: Encode>(
        &mut self,
        channel: u16,
        ns: u64,
        msg: &M,
        name: &'static str,
    ) -> Result<(), OutputError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        msg.encode(&mut buf)
            .map_err(|e| OutputError::Encode { channel: name, message: e.to_string() })?;
        let r = self.write_raw(channel, ns, &buf);
        self.buf = buf;
        r
    }

    fn write_json<T: serde::Serialize>(
        &mut self,
        channel: u16,
        ns: u64,
        msg: &T,
        name: &'static str,
    ) -> Result<(), OutputError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        serde_json::to_writer(&mut buf, msg)
            .map_err(|e| OutputError::Encode { channel: name, message: e.to_string() })?;
        let r = self.write_raw(channel, ns, &buf);
        self.buf = buf;
        r
    }

    /// Writes a `/log` message at `ns` (never earlier than the last message written).
    pub fn log(
        &mut self,
        ns: u64,
        level: Level,
        subsystem: &str,
        message: String,
    ) -> Result<(), OutputError> {
        let ns = ns.max(self.last_ns);
        self.logged.push(LogEntry {
            time_ns: ns,
            level,
            subsystem: subsystem.into(),
            message: message.clone(),
        });
        let msg = scene::log(ns, level, subsystem, message);
        self.write_proto(self.ch.log, ns, &msg, topic::LOG)
    }

    /// Ends the recording: logs how the run ended, writes the `result` metadata, the summary
    /// and footer, syncs the file and renames it to its final name, which it returns.
    pub fn finish(mut self, report: &RunReport) -> Result<PathBuf, OutputError> {
        let ns = step_nanos(report.steps, self.units.dt);
        let end = end_line(report, self.total_steps);
        if let Some(reason) = report.status.reason() {
            let level = match report.status {
                crate::coupling::RunStatus::Stopped => Level::Info,
                _ => Level::Error,
            };
            let subsystem = match report.status {
                crate::coupling::RunStatus::Diverged(_) => "lbm",
                crate::coupling::RunStatus::ParticlesFailed(
                    crate::coupling::ParticleError::IbmDiverged { .. },
                ) => "ibm",
                crate::coupling::RunStatus::ParticlesFailed(
                    crate::coupling::ParticleError::Runaway { .. },
                ) => "coupling",
                crate::coupling::RunStatus::ParticlesFailed(_) => "dem",
                _ => "run",
            };
            self.log(ns, level, subsystem, reason)?;
        }
        self.log(ns, Level::Info, "run", end)?;
        let mc = |p: &Path| {
            let p = p.to_path_buf();
            move |source| OutputError::Mcap { path: p, source }
        };
        let result = result_metadata(report);
        let mut writer = self.writer.into_writer().map_err(mc(&self.partial))?;
        writer.write_metadata(&result).map_err(mc(&self.partial))?;
        writer.finish().map_err(mc(&self.partial))?;
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| OutputError::Io { path: p, source }
        };
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(io(&self.partial))?;
        file.sync_all().map_err(io(&self.partial))?;
        drop(file);
        if let Some(scene) = &self.layout {
            let l = crate::output::layout::layout(scene, self.first_field);
            let path = layout_path(&self.target);
            let text = serde_json::to_vec_pretty(&l).map_err(|e| OutputError::Encode {
                channel: "layout.json",
                message: e.to_string(),
            })?;
            std::fs::write(&path, text).map_err(io(&path))?;
        }
        std::fs::rename(&self.partial, &self.target).map_err(io(&self.target))?;
        Ok(self.target)
    }

    fn stats_message(&mut self, frame: &Frame<'_>, ns: u64) -> SolverStatsMsg {
        let now = Instant::now();
        let (prev_step, prev_t, prev_timings) =
            self.last.take().unwrap_or_else(|| (0, self.start, StageTimings::default()));
        let steps = frame.step.saturating_sub(prev_step).max(1) as f64;
        let wall = now.duration_since(prev_t).as_secs_f64();
        let per = |s: Stage| {
            1e3 * (frame.timings.get(s).saturating_sub(prev_timings.get(s))).as_secs_f64() / steps
        };
        let stage_ms = StageMs {
            map_solids: per(Stage::MapSolids),
            fluid: per(Stage::Fluid),
            hydro_forces: per(Stage::HydroForces),
            dem: per(Stage::Dem),
            monitor: per(Stage::Monitor),
            observe: per(Stage::Observe),
        };
        self.last = Some((frame.step, now, frame.timings.clone()));
        let u = &self.units;
        let c = u.h / u.dt;
        let mass_si = |m: f64| m * u.rho0 * u.h * u.h;
        let conv = frame
            .particles
            .map(|p| p.ibm_convergence())
            .filter(|c| !c.is_empty() && frame.step > 0);
        SolverStatsMsg {
            timestamp: Time::from_nanos(ns),
            step: frame.step,
            sim_time_s: frame.sim_time,
            dt_s: frame.dt,
            wall_time_s: now.duration_since(self.start).as_secs_f64(),
            step_wall_time_ms: 1e3 * wall / steps,
            mlups: if wall > 0.0 && frame.step > prev_step {
                self.cells * steps / wall / 1e6
            } else {
                0.0
            },
            stage_ms,
            max_mach: frame.stats.map(|s| s.max_mach()),
            max_velocity: frame.stats.map(|s| s.max_speed * c),
            mass: frame.stats.map(|s| mass_si(s.mass)),
            mass_drift: frame.stats.map(|s| (s.mass - frame.initial_mass) / frame.initial_mass),
            kinetic_energy: frame.stats.map(|s| mass_si(s.kinetic_energy) * c * c),
            density_range: frame.stats.map(|s| s.density_range),
            ibm_iterations: conv.map(|c| c.iter().map(|b| b.iterations).sum()),
            ibm_iterations_max: conv.map(|c| c.iter().map(|b| b.iterations).max().unwrap_or(0)),
            ibm_residual: conv.map(|c| c.iter().map(|b| b.residual).fold(0.0, f64::max)),
            ibm_unconverged: conv.map(|c| c.iter().filter(|b| !b.converged).count() as u32),
        }
    }

    fn warnings(&mut self, frame: &Frame<'_>, ns: u64) -> Result<(), OutputError> {
        for (subsystem, message) in self.run_warnings.observe(frame) {
            self.log(ns, Level::Warning, subsystem, message)?;
        }
        Ok(())
    }

    /// The run-time warnings seen so far (their list, and their state for a checkpoint:
    /// [`RunWarnings::save`]).
    pub fn warnings_state(&self) -> &RunWarnings {
        &self.run_warnings
    }

    /// Goes on from warnings a checkpoint carried (a resumed run logs no kind twice).
    pub fn set_warnings(&mut self, w: RunWarnings) {
        self.run_warnings = w;
    }

    /// Closes the current chunk and hands everything written so far to the file: a reader
    /// (or [`crate::output::recover`] after a crash) then sees every message up to here.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.last_flush = Instant::now();
        self.writer
            .flush()
            .map_err(|source| OutputError::Mcap { path: self.partial.clone(), source })
    }
    /// The length of the partial file once [`Recorder::flush`] has closed the chunk [bytes]:
    /// what a copy of the file may take (past it, the writer patches a chunk's header in
    /// place when it closes that chunk).
    pub fn flushed_len(&self) -> Result<u64, OutputError> {
        std::fs::metadata(&self.partial)
            .map(|m| m.len())
            .map_err(|source| OutputError::Io { path: self.partial.clone(), source })
    }
}

/// How every recording is written: zstd chunks (compressed on the thread that writes the file,
/// [`Pipe`]), the library named, no profile.
pub(crate) fn write_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("slurry ", env!("CARGO_PKG_VERSION")))
}

/// `path` with `.partial` appended: where a recording is written until it is finished.
fn partial_path(path: &Path) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(".partial");
    PathBuf::from(p)
}

/// Longest wall time between closed chunks while a run records (2 s): a killed run's
/// recording loses at most this much, plus the frame being written.
pub const CHUNK_INTERVAL: std::time::Duration = std::time::Duration::from_secs(2);

impl Observer for Recorder {
    type Error = OutputError;

    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, OutputError> {
        if self.last_flush.elapsed() >= CHUNK_INTERVAL {
            self.flush()?;
        }
        let ns = step_nanos(frame.step, frame.dt);
        // Monitor steps between reported ones carry only their statistics.
        let reported = frame.step.is_multiple_of(self.plan.every) || frame.step == self.total_steps;
        if let Some(id) = self.ch.stats {
            let msg = self.stats_message(frame, ns);
            self.write_json(id, ns, &msg, topic::SOLVER_STATS)?;
        }
        if !reported {
            return Ok(Control::Continue);
        }
        // Held apart from `self`, which the writes below borrow.
        let ids = self.plan.particle_ids.clone();
        let recorded = |id: u32| ids.as_deref().is_none_or(|ids| ids.binary_search(&id).is_ok());
        if let (Some(id), Some(pp)) = (self.ch.particles, frame.particles) {
            let p = pp.dem().particles();
            // The initial state has no IBM iteration yet.
            let conv = if frame.step == 0 { &[][..] } else { pp.ibm_convergence() };
            let f = self.plan.particle_fields;
            let msg = ParticlesMsg {
                timestamp: Time::from_nanos(ns),
                step: frame.step,
                sim_time_s: frame.sim_time,
                particles: (0..p.len())
                    .filter(|&i| recorded(p.id(i).0))
                    .map(|i| {
                        let c = conv.get(i).filter(|_| f.ibm);
                        ParticleMsg {
                            id: p.id(i).0,
                            fixed: p.is_fixed(i),
                            radius: p.radius(i),
                            position: f.position.then(|| p.position(i).into()),
                            velocity: f.velocity.then(|| p.velocity(i).into()),
                            angle: f.angle.then(|| p.angle(i)),
                            angular_velocity: f.angular_velocity.then(|| p.omega(i)),
                            hydro_force: f.hydro_force.then(|| pp.hydro_force()[i].into()),
                            hydro_torque: f.hydro_torque.then(|| pp.hydro_torque()[i]),
                            contact_force: f.contact_force.then(|| p.contact_force(i).into()),
                            ibm_iterations: c.map(|c| c.iterations),
                            ibm_residual: c.map(|c| c.residual),
                            ibm_converged: c.map(|c| c.converged),
                        }
                    })
                    .collect(),
            };
            self.write_json(id, ns, &msg, topic::PARTICLES)?;
        }
        if let (Some(id), Some(pp)) = (self.ch.scene, frame.particles) {
            let p = pp.dem().particles();
            let arrows = self.plan.force_arrows;
            let disks: Vec<DiskView> = (0..p.len())
                .filter(|&i| !p.is_fixed(i) && recorded(p.id(i).0))
                .map(|i| DiskView {
                    id: p.id(i).0,
                    position: [p.position(i).x, p.position(i).y],
                    radius: p.radius(i),
                    angle: p.angle(i),
                    force: arrows.then(|| [pp.hydro_force()[i].x, pp.hydro_force()[i].y]),
                })
                .collect();
            self.write_proto(id, ns, &scene::particles_update(ns, &disks), topic::SCENE_PARTICLES)?;
        }
        // Every `fields_every` steps, and the final state whatever the interval.
        if let Some(id) = self.ch.grid
            && (frame.step.is_multiple_of(self.plan.fields_every) || frame.step == self.total_steps)
        {
            let h = self.units.h;
            let shapes = frame.particles.map(|pp| {
                let p = pp.dem().particles();
                let centre: Vec<[f64; 2]> =
                    (0..p.len()).map(|i| [p.position(i).x / h, p.position(i).y / h]).collect();
                let radius: Vec<f64> = (0..p.len()).map(|i| p.radius(i) / h).collect();
                (centre, radius)
            });
            let stride = self.plan.fields_stride.max(1) as usize;
            let (data, cols, _) = fields::sample(
                frame.fluid,
                &self.units,
                &self.plan.fields,
                stride,
                shapes.as_ref().map(|(c, r)| DiskShapes { centre: c, radius: r }),
            );
            let names: Vec<&str> = self.plan.fields.iter().map(|f| f.name()).collect();
            let first = data
                .chunks_exact(4 * names.len().max(1))
                .filter_map(|c| c.get(..4))
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .filter(|v| v.is_finite())
                .fold(None, |r: Option<[f32; 2]>, v| {
                    Some(r.map_or([v, v], |[lo, hi]| [lo.min(v), hi.max(v)]))
                });
            if let Some([lo, hi]) = first {
                let [a, b] = self.first_field.unwrap_or([lo, hi]);
                self.first_field = Some([a.min(lo), b.max(hi)]);
            }
            let g = scene::grid(ns, &names, cols, h, stride, data);
            self.write_proto(id, ns, &g, topic::FLUID_GRID)?;
        }
        self.warnings(frame, ns)?;
        Ok(Control::Continue)
    }
}

fn scenario_metadata(v: &Validated, info: &RecorderInfo) -> mcap::records::Metadata {
    let d = &v.derived;
    let mut m = BTreeMap::new();
    let mut put = |k: &str, val: String| {
        m.insert(k.to_string(), val);
    };
    put("solver_version", env!("CARGO_PKG_VERSION").into());
    put("name", v.file.name.clone().unwrap_or_default());
    put("nx", d.nx.to_string());
    put("ny", d.ny.to_string());
    put("h_m", format!("{:e}", d.h));
    put("dt_s", format!("{:e}", d.dt));
    put("tau", d.tau.to_string());
    put("collision", d.collision.clone());
    put("precision", d.precision.clone());
    put("steps", d.steps.to_string());
    let (coupling, count) = match &v.particles {
        None => ("none", 0),
        Some(p) => (p.coupling.name(), p.disks.len()),
    };
    put("coupling", coupling.into());
    put("particles", count.to_string());
    put("started_at", rfc3339(SystemTime::now()));
    for (k, val) in &info.extra {
        put(k, val.clone());
    }
    mcap::records::Metadata { name: "scenario".into(), metadata: m }
}

/// The `units` metadata: the unit of every recorded field that has one, by `TOPIC.PATH` in the
/// viewers' message-path syntax (`/particles.particles[:].velocity` → `m/s`,
/// `/fluid/grid.speed` → `m/s`), from the channels' schemas and the grid's fields; and `time`,
/// what the recording's clock means.
fn units_metadata(plan: &OutputPlan, particles: bool) -> mcap::records::Metadata {
    let mut m = BTreeMap::new();
    let mut put = |topic: &str, units: Vec<(String, String)>| {
        for (path, unit) in units {
            m.insert(format!("{topic}.{path}"), unit);
        }
    };
    if plan.particles && particles {
        put(topic::PARTICLES, units_of(&schema_of::<ParticlesMsg>()));
    }
    if plan.stats {
        put(topic::SOLVER_STATS, units_of(&schema_of::<SolverStatsMsg>()));
    }
    let fields = plan.fields.iter().map(|f| (f.name().to_string(), f.unit().to_string()));
    put(topic::FLUID_GRID, fields.collect());
    m.insert(
        "time".into(),
        "simulated seconds since t = 0, as ns in every log time, publish time and timestamp; viewers show t = 0 as 1970-01-01T00:00:00Z".into(),
    );
    mcap::records::Metadata { name: "units".into(), metadata: m }
}

fn result_metadata(r: &RunReport) -> mcap::records::Metadata {
    let mut m = BTreeMap::new();
    m.insert("status".into(), r.status.name().into());
    m.insert("steps".into(), r.steps.to_string());
    m.insert("sim_time_s".into(), format!("{:e}", r.sim_time));
    m.insert("wall_time_s".into(), format!("{:.3}", r.wall_time));
    m.insert("mlups".into(), format!("{:.1}", r.mlups));
    m.insert("finished_at".into(), rfc3339(SystemTime::now()));
    if let Some(reason) = r.status.reason() {
        m.insert("reason".into(), reason);
    }
    mcap::records::Metadata { name: "result".into(), metadata: m }
}

/// `t` as an RFC 3339 UTC time with seconds (`2026-12-12T10:15:00Z`).
pub fn rfc3339(t: SystemTime) -> String {
    let secs = t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant, "chrono-compatible low-level date
    // algorithms", days_from_civil inverse).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn rfc3339_dates() {
        let at = |s: u64| rfc3339(SystemTime::UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_797_070_245), "2026-12-12T10:10:45Z");
    }

    #[test]
    fn nanos_of_steps() {
        assert_eq!(step_nanos(3, 1e-4), 300_000);
        assert_eq!(step_nanos(10_000, 1e-4), 1_000_000_000);
    }
}
