//! The `slurry` command line: validate, run and benchmark scenarios.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use slurry::coupling::{Control, Frame, Observer, RunStatus};
use slurry::lbm::{Boundaries, CollisionModel, FluidParams, LbmSolver, MrtRates, Streaming};
use slurry::output::{Recorder, RecorderInfo, RunSummary};
use slurry::scenario::{self, ScenarioError, Severity, Validated, ValidationLimits};
use slurry::service::ServiceConfig;
use slurry::service::client::{self, SubmitOptions};

#[derive(Parser)]
#[command(
    name = "slurry",
    version,
    about = "Particles in fluid: DEM coupled with D2Q9 lattice Boltzmann"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario and print the derived lattice parameters, or every issue (exit 2).
    Validate {
        /// Scenario JSON file, or the name of a bundled scenario.
        scenario: PathBuf,
        /// Print machine-readable JSON.
        #[arg(long)]
        json: bool,
        /// Override a scenario key by dotted path, value parsed as JSON (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Largest lattice memory accepted [MiB].
        #[arg(long, default_value_t = 4096)]
        max_memory_mib: u64,
    },
    /// Run a scenario. Exit 0 completed, 1 diverged or failed, 2 invalid scenario.
    Run {
        /// Scenario JSON file, or the name of a bundled scenario.
        scenario: PathBuf,
        /// Write the MCAP recording here (default: NAME.mcap in the current directory, NAME
        /// the scenario's name or file stem).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Record nothing (no MCAP file).
        #[arg(long, conflicts_with = "out")]
        no_record: bool,
        /// Write the run summary (JSON) here.
        #[arg(long)]
        summary: Option<PathBuf>,
        /// Override a scenario key by dotted path, value parsed as JSON (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Write every reported frame's moving particles as CSV (t, id, x, y, vx, vy, omega,
        /// fx, fy; SI units).
        #[arg(long)]
        trace: Option<PathBuf>,
        /// Largest lattice memory accepted [MiB].
        #[arg(long, default_value_t = 4096)]
        max_memory_mib: u64,
    },
    /// Measure the fluid kernel's speed in MLUPS on a periodic lattice.
    Bench {
        /// Cells along x.
        #[arg(long, default_value_t = 200)]
        nx: usize,
        /// Cells along y.
        #[arg(long, default_value_t = 600)]
        ny: usize,
        /// Timed steps per repetition.
        #[arg(long, default_value_t = 1000)]
        steps: u64,
        /// Collision model.
        #[arg(long, value_enum, default_value_t = BenchCollision::Bgk)]
        collision: BenchCollision,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Streaming pattern.
        #[arg(long, value_enum, default_value_t = BenchStreaming::InPlace)]
        streaming: BenchStreaming,
        /// Repetitions (the best and the median are reported).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Storage float of the populations (f32 is stored shifted, as in scenarios).
        #[arg(long, value_enum, default_value_t = BenchPrecision::F64)]
        precision: BenchPrecision,
        /// Time a scenario's own fluid kernel instead (a file or a bundled name): its lattice,
        /// collision, precision, boundaries and body force, with a bed of fixed IMB disks mapped
        /// once, and none of a run's other stages. A run's wall time per step over this is what
        /// those stages cost.
        #[arg(long, conflicts_with_all = ["nx", "ny", "collision", "streaming", "precision"])]
        scenario: Option<PathBuf>,
        /// Override a key of the --scenario, as `run --set` does (repeatable).
        #[arg(long, value_name = "KEY=JSON", requires = "scenario")]
        set: Vec<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run a scenario over the product of varied settings; write sweep.csv, sweep.json,
    /// tradeoff.svg and sweep.md, and print the cheapest setting within each target error.
    Sweep {
        /// Scenario JSON file, or the name of a bundled scenario.
        scenario: PathBuf,
        /// A varied key and its values, parsed as --set does (repeatable; the runs are the
        /// cartesian product, the last --vary varying fastest).
        #[arg(long = "vary", value_name = "KEY=V1,V2,...", required = true)]
        vary: Vec<String>,
        /// What errors are measured against: auto, poiseuille, ergun, wan-turek, finest.
        #[arg(long, default_value = "auto")]
        reference: String,
        /// Directory for the sweep's files.
        #[arg(long, default_value = "sweep")]
        out: PathBuf,
        /// Target relative errors for the recommendations (comma-separated).
        #[arg(long, value_delimiter = ',', default_values_t = [0.01, 0.05, 0.1])]
        target: Vec<f64>,
        /// Key whose value names a run's plot series (default coupling.method if varied, else
        /// the first --vary).
        #[arg(long)]
        series: Option<String>,
        /// Also write a stability map (map.md, map.svg) of two varied keys, one panel per
        /// series value.
        #[arg(long, value_name = "X_KEY,Y_KEY")]
        map: Option<String>,
        /// Override a scenario key in every run (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No per-run lines.
        #[arg(long)]
        quiet: bool,
        /// Largest lattice memory accepted per run [MiB].
        #[arg(long, default_value_t = 4096)]
        max_memory_mib: u64,
    },
    /// Rewrite a sweep's sweep.csv, tradeoff.svg and sweep.md (and with --map its stability
    /// map) from its sweep.json, without running anything (sweep.json is left as it is).
    SweepRender {
        /// The sweep's directory (holding sweep.json).
        dir: PathBuf,
        /// Also write map.md and map.svg of two varied keys.
        #[arg(long, value_name = "X_KEY,Y_KEY")]
        map: Option<String>,
    },
    /// Print the scenario JSON Schema (the source of api/scenario.schema.json).
    Schema,
    /// Run the HTTP job service (api/openapi.yaml).
    Serve {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: String,
        /// Directory of the job database and files.
        #[arg(long, default_value = "./slurry-data")]
        data_dir: PathBuf,
        /// Jobs run at once.
        #[arg(long, default_value_t = 2)]
        workers: usize,
        /// Jobs that may wait; beyond, submissions get 503.
        #[arg(long, default_value_t = 64)]
        queue_limit: usize,
        /// Solver threads shared by the running jobs (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Largest request body [KiB].
        #[arg(long, default_value_t = 1024)]
        max_body_kib: usize,
        /// Largest lattice memory per job [MiB].
        #[arg(long, default_value_t = 2048)]
        max_memory_mib: u64,
        /// Most steps per job.
        #[arg(long, default_value_t = 100_000_000)]
        max_steps: u64,
        /// Most disks per job.
        #[arg(long, default_value_t = 100_000)]
        max_particles: u64,
        /// Largest recording per job, uncompressed [MiB].
        #[arg(long, default_value_t = 8192)]
        max_recording_mib: u64,
        /// On SIGINT/SIGTERM cancel running jobs (their recordings end cleanly) instead of
        /// letting them finish.
        #[arg(long)]
        cancel_on_shutdown: bool,
        /// Base URL clients use to reach the service, for absolute links (default: from the
        /// request's Host header).
        #[arg(long)]
        public_url: Option<String>,
    },
    /// Check that a service answers `/healthz` (exit 0 healthy, 1 not).
    Health {
        /// Base URL of the service.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        server: String,
    },
    /// Submit a scenario to a running service; with --wait follow it and download its MCAP.
    Submit {
        /// Scenario JSON file, or the name of a bundled scenario.
        scenario: PathBuf,
        /// Base URL of the service.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        server: String,
        /// Follow the job to its end (progress from its event stream) and download run.mcap.
        #[arg(long)]
        wait: bool,
        /// Where to save the recording (default JOBID.mcap).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scenario key by dotted path, value parsed as JSON (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchStreaming {
    Pull,
    InPlace,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchPrecision {
    F64,
    F32,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchCollision {
    Bgk,
    Trt,
    Mrt,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run_cli(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run_cli(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Validate { scenario, json, set, max_memory_mib } => {
            validate_cmd(&scenario, json, &set, max_memory_mib)
        }
        Command::Run { scenario, out, no_record, summary, set, quiet, trace, max_memory_mib } => {
            let opts = RunOpts { out, no_record, summary, quiet, trace, mem: max_memory_mib };
            run_cmd(&scenario, &set, &opts)
        }
        Command::Bench {
            nx,
            ny,
            steps,
            collision,
            threads,
            streaming,
            repeat,
            precision,
            scenario,
            set,
            json,
        } => {
            if let Some(path) = scenario {
                return bench_scenario_cmd(&path, &set, steps, threads, repeat, json);
            }
            let streaming = match streaming {
                BenchStreaming::Pull => Streaming::Pull,
                BenchStreaming::InPlace => Streaming::InPlace,
            };
            let args = BenchArgs { nx, ny, steps, collision, threads, streaming, repeat, json };
            match precision {
                BenchPrecision::F64 => bench_cmd::<f64>(&args),
                BenchPrecision::F32 => bench_cmd::<f32>(&args),
            }
        }
        Command::Sweep {
            scenario,
            vary,
            reference,
            out,
            target,
            series,
            map,
            set,
            quiet,
            max_memory_mib,
        } => {
            let args =
                SweepArgs { vary, reference, out, target, series, map, set, quiet, max_memory_mib };
            sweep_cmd(&scenario, &args)
        }
        Command::SweepRender { dir, map } => {
            let path = dir.join("sweep.json");
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let report: slurry::sweep::SweepReport = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a sweep report", path.display()))?;
            slurry::sweep::write_views(&report, &dir)?;
            if let Some(m) = &map {
                write_map_files(&report, &dir, m)?;
            }
            println!("rewrote {} from sweep.json", dir.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Schema => {
            println!("{}", serde_json::to_string_pretty(&scenario::json_schema())?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Serve {
            addr,
            data_dir,
            workers,
            queue_limit,
            threads,
            max_body_kib,
            max_memory_mib,
            max_steps,
            max_particles,
            max_recording_mib,
            cancel_on_shutdown,
            public_url,
        } => {
            let config = ServiceConfig {
                data_dir,
                workers,
                queue_limit,
                threads: threads
                    .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
                limits: ValidationLimits {
                    max_lattice_bytes: max_memory_mib << 20,
                    max_steps,
                    max_particles,
                    max_recording_bytes: max_recording_mib << 20,
                },
                max_body_bytes: max_body_kib << 10,
                cancel_on_shutdown,
                public_url,
            };
            serve_cmd(&addr, config)
        }
        Command::Health { server } => {
            let ok = client::block_on(client::healthy(&server))?;
            Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Submit { scenario, server, wait, out, set, quiet } => {
            submit_cmd(&scenario, &set, SubmitOptions { server, wait, out, quiet })
        }
    }
}

/// Runs `f` on a worker of a pool with one thread per core, as the service runs its jobs: a
/// time loop on an outside thread hands every step's sweep to sleeping workers and waits for
/// it, a wake-up per step (the pure fluid's stage on 200 × 400 sat 7–13 % above its kernel
/// alone that way; README, "What a scene pays for").
fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> Result<R> {
    Ok(rayon::ThreadPoolBuilder::new().build()?.install(f))
}

/// Reads, overrides and validates a scenario; `recording` false lifts the recording-size limit
/// (nothing will be recorded).
fn load(
    path: &Path,
    set: &[String],
    max_memory_mib: u64,
    recording: bool,
) -> Result<Result<Validated, ScenarioError>> {
    let value = match load_value(path, set)? {
        Ok(v) => v,
        Err(e) => return Ok(Err(e)),
    };
    let mut limits =
        ValidationLimits { max_lattice_bytes: max_memory_mib << 20, ..Default::default() };
    if !recording {
        limits.max_recording_bytes = u64::MAX;
    }
    Ok(scenario::from_value(value, &limits))
}

/// Reads a scenario file (or a bundled one) as JSON and applies the overrides.
fn load_value(path: &Path, set: &[String]) -> Result<Result<serde_json::Value, ScenarioError>> {
    let bundled = path.to_str().and_then(scenario::bundled);
    let text = match bundled {
        Some(t) if !path.exists() => t.to_string(),
        _ => std::fs::read_to_string(path).with_context(|| {
            let names: Vec<&str> = scenario::BUNDLED.iter().map(|(n, _)| *n).collect();
            format!("reading {} (bundled scenarios: {})", path.display(), names.join(", "))
        })?,
    };
    let mut value = match scenario::parse_value(&text) {
        Ok(v) => v,
        Err(e) => return Ok(Err(e)),
    };
    for s in set {
        scenario::apply_override(&mut value, s)?;
    }
    Ok(Ok(value))
}

struct SweepArgs {
    vary: Vec<String>,
    reference: String,
    out: PathBuf,
    target: Vec<f64>,
    series: Option<String>,
    map: Option<String>,
    set: Vec<String>,
    quiet: bool,
    max_memory_mib: u64,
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
    println!("wrote {}/{{map.md,map.svg}}", dir.display());
    Ok(())
}

fn sweep_cmd(path: &Path, a: &SweepArgs) -> Result<ExitCode> {
    use slurry::sweep::{Axis, ReferenceChoice, Sweep};
    let base = match load_value(path, &a.set)? {
        Ok(v) => v,
        Err(e) => {
            print_issues(&e);
            return Ok(ExitCode::from(2));
        }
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
        println!("{line}");
    }
    println!("wrote {}/{{sweep.csv,sweep.json,tradeoff.svg,sweep.md}}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

fn print_issues(e: &ScenarioError) {
    for issue in e.issues() {
        eprintln!("{issue}");
    }
}

fn validate_cmd(path: &Path, json: bool, set: &[String], mem: u64) -> Result<ExitCode> {
    match load(path, set, mem, true)? {
        Ok(v) => {
            if json {
                let out = serde_json::json!({"valid": true, "derived": v.derived, "warnings": v.warnings});
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                let d = &v.derived;
                println!("valid: {}", path.display());
                println!("  lattice      {} × {} cells, h = {:e} m", d.nx, d.ny, d.h);
                println!("  time         Δt = {:e} s, τ = {}, {} steps", d.dt, d.tau, d.steps);
                println!("  viscosity    ν = {:e} (lattice)", d.nu_lattice);
                println!(
                    "  peak speed   {:.4e} m/s ({}): Ma = {:.4}, cell Re = {:.3}, Re = {:.1}",
                    d.peak_velocity,
                    if d.peak_velocity_given { "given" } else { "estimated" },
                    d.mach_max,
                    d.cell_reynolds,
                    d.domain_reynolds
                );
                println!("  collision    {}, {} storage", d.collision, d.precision);
                println!("  memory       {:.1} MiB of lattice", d.lattice_bytes as f64 / 1048576.0);
                for w in &v.warnings {
                    println!("{w}");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            if json {
                let out = serde_json::json!({"valid": false, "issues": e.issues()});
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                print_issues(&e);
            }
            Ok(ExitCode::from(2))
        }
    }
}

/// Why the command line's observer failed.
#[derive(Debug, thiserror::Error)]
enum CliObserveError {
    #[error("writing the trace: {0}")]
    Trace(#[from] std::io::Error),
    #[error(transparent)]
    Record(#[from] slurry::output::OutputError),
}

/// Progress on stderr (a bar redrawn in place on a terminal, a line every two seconds
/// otherwise), the optional CSV trace of the moving particles, and the MCAP recording.
struct CliObserver {
    interrupted: std::sync::Arc<std::sync::atomic::AtomicBool>,
    every: u64,
    total: u64,
    start: Instant,
    last: Option<Instant>,
    cells: f64,
    quiet: bool,
    terminal: bool,
    trace: Option<std::io::BufWriter<std::fs::File>>,
    recorder: Option<Recorder>,
}

impl CliObserver {
    fn progress(&mut self, frame: &Frame<'_>) {
        let now = Instant::now();
        let gap = if self.terminal { 0.2 } else { 2.0 };
        let due = self.last.is_none_or(|l| now.duration_since(l).as_secs_f64() >= gap);
        if !due && frame.step != self.total {
            return;
        }
        self.last = Some(now);
        let el = now.duration_since(self.start).as_secs_f64();
        let rate = frame.step as f64 / el.max(1e-9);
        let eta = (self.total - frame.step) as f64 / rate.max(1e-9);
        let frac = frame.step as f64 / self.total.max(1) as f64;
        let text = format!(
            "step {}/{} ({:.1} %)  t = {:.4e} s  {:.0} MLUPS  ETA {:.0} s",
            frame.step,
            self.total,
            100.0 * frac,
            frame.sim_time,
            self.cells * rate / 1e6,
            eta
        );
        if self.terminal {
            let filled = (frac * 30.0).round() as usize;
            eprint!("\r[{}{}] {text}\x1b[K", "#".repeat(filled), "-".repeat(30 - filled.min(30)));
            if frame.step == self.total {
                eprintln!();
            }
        } else {
            eprintln!("{text}");
        }
    }
}

impl Observer for CliObserver {
    type Error = CliObserveError;
    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, Self::Error> {
        use std::io::Write;
        if let Some(r) = self.recorder.as_mut() {
            r.observe(frame)?;
        }
        let reported = frame.step.is_multiple_of(self.every) || frame.step == self.total;
        if let (Some(w), Some(pp), true) = (self.trace.as_mut(), frame.particles, reported) {
            let p = pp.dem().particles();
            for i in (0..p.len()).filter(|&i| !p.is_fixed(i)) {
                let s = pp.state(i);
                writeln!(
                    w,
                    "{:.9e},{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}",
                    frame.sim_time,
                    s.id,
                    s.position.x,
                    s.position.y,
                    s.velocity.x,
                    s.velocity.y,
                    s.omega,
                    s.hydro_force.x,
                    s.hydro_force.y
                )?;
            }
        }
        if !self.quiet {
            self.progress(frame);
        }
        if self.interrupted.load(std::sync::atomic::Ordering::SeqCst) {
            return Ok(Control::Stop);
        }
        Ok(Control::Continue)
    }
}

struct RunOpts {
    out: Option<PathBuf>,
    no_record: bool,
    summary: Option<PathBuf>,
    quiet: bool,
    trace: Option<PathBuf>,
    mem: u64,
}

fn run_cmd(path: &Path, set: &[String], o: &RunOpts) -> Result<ExitCode> {
    use std::io::IsTerminal;
    let v = match load(path, set, o.mem, !o.no_record)? {
        Ok(v) => v,
        Err(e) => {
            print_issues(&e);
            return Ok(ExitCode::from(2));
        }
    };
    if !o.quiet {
        for w in v.warnings.iter().filter(|w| w.severity == Severity::Warning) {
            eprintln!("{w}");
        }
    }
    let mut sim = v.build().context("building the simulation")?;
    let trace = match &o.trace {
        Some(t) => {
            use std::io::Write;
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(t).with_context(|| format!("creating {}", t.display()))?,
            );
            writeln!(w, "t,id,x,y,vx,vy,omega,fx,fy")?;
            Some(w)
        }
        None => None,
    };
    let recorder = if o.no_record {
        None
    } else {
        let out = o.out.clone().unwrap_or_else(|| {
            let stem = v.file.name.clone().unwrap_or_else(|| {
                path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned())
            });
            // A file name in the current directory, whatever the scenario calls itself.
            let stem: String = stem
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' })
                .collect();
            PathBuf::from(format!("{}.mcap", stem.trim_start_matches('.')))
        });
        Some(Recorder::create(&out, &v, &RecorderInfo::default())?)
    };
    let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    if recorder.is_some() {
        client::stop_on_interrupt(std::sync::Arc::clone(&interrupted));
    }
    let mut obs = CliObserver {
        interrupted,
        every: v.output.every,
        total: v.derived.steps,
        start: Instant::now(),
        last: None,
        cells: (v.derived.nx * v.derived.ny) as f64,
        quiet: o.quiet,
        terminal: std::io::stderr().is_terminal(),
        trace,
        recorder,
    };
    let report = on_pool(|| sim.run(&mut obs))?;
    if obs.terminal && !o.quiet && report.steps != v.derived.steps {
        eprintln!(); // end the progress bar's line
    }
    // Finish the recording first, whatever else fails, and report every failure.
    let recorded = obs.recorder.take().map(|r| r.finish(&report));
    let traced = obs.trace.take().map(|mut w| {
        use std::io::Write;
        w.flush()
    });
    let s = RunSummary::new(&v, &report);
    if let Some(p) = &o.summary {
        std::fs::write(p, serde_json::to_string_pretty(&s)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let recorded = recorded.transpose().context("finishing the recording")?;
    traced.transpose().context("writing the trace")?;
    if let Some(ibm) = s.particles.as_ref().and_then(|p| p.ibm.as_ref())
        && ibm.unconverged_steps > 0
    {
        eprintln!(
            "warning: /coupling/tolerance: the IBM iteration stopped at the limit without reaching the tolerance in {} of {} steps (largest slip {:.3e}); raise /coupling/max_iterations, or see /coupling/relaxation and /coupling/markers",
            ibm.unconverged_steps, s.steps, ibm.residual_max
        );
    }
    if !o.quiet {
        eprintln!(
            "{}: {} steps, {:.4e} s simulated in {:.2} s ({:.0} MLUPS), mass drift {:.2e}",
            s.status, s.steps, s.sim_time, s.wall_time, s.mlups, s.fluid.mass_drift
        );
        if let Some(p) = &recorded {
            eprintln!("recorded {}", p.display());
        }
    }
    match &report.status {
        RunStatus::Completed | RunStatus::Stopped => Ok(ExitCode::SUCCESS),
        other => {
            eprintln!("error: {}", other.reason().unwrap_or_default());
            Ok(ExitCode::from(1))
        }
    }
}

fn serve_cmd(addr: &str, config: ServiceConfig) -> Result<ExitCode> {
    slurry::service::serve_until_signal(addr, config, |local, config| {
        eprintln!(
            "slurry {} serving on http://{local} (data in {}, {} workers)",
            env!("CARGO_PKG_VERSION"),
            config.data_dir.display(),
            config.workers
        );
    })?;
    eprintln!("stopped");
    Ok(ExitCode::SUCCESS)
}

fn submit_cmd(path: &Path, set: &[String], o: SubmitOptions) -> Result<ExitCode> {
    let bundled = path.to_str().and_then(scenario::bundled);
    let text = match bundled {
        Some(t) if !path.exists() => t.to_string(),
        _ => {
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?
        }
    };
    let text = if set.is_empty() {
        text
    } else {
        let mut v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not JSON", path.display()))?;
        for s in set {
            scenario::apply_override(&mut v, s)?;
        }
        v.to_string()
    };
    let r = client::block_on(client::submit(text, &o))?;
    match r {
        Ok(done) => {
            println!("{}", done.job_id);
            if let Some(p) = &done.saved
                && !o.quiet
            {
                eprintln!("saved {}", p.display());
            }
            Ok(match done.status.as_str() {
                "accepted" | "successful" | "dismissed" => ExitCode::SUCCESS,
                _ => ExitCode::from(1),
            })
        }
        Err(client::ClientError::Problem { status: 422, title, detail }) => {
            eprintln!("{title}: {detail}");
            Ok(ExitCode::from(2))
        }
        Err(e) => Err(e.into()),
    }
}

struct BenchArgs {
    nx: usize,
    ny: usize,
    steps: u64,
    collision: BenchCollision,
    threads: Option<usize>,
    streaming: Streaming,
    repeat: usize,
    json: bool,
}

/// The rates of `repeat` timed runs of `steps` steps after a warm-up of a tenth of them,
/// sorted (MLUPS).
fn time_steps(
    pool: &rayon::ThreadPool,
    cells: f64,
    steps: u64,
    repeat: usize,
    mut step: impl FnMut() + Send,
) -> Vec<f64> {
    let mut rates: Vec<f64> = pool.install(|| {
        for _ in 0..(steps / 10).max(1) {
            step();
        }
        (0..repeat.max(1))
            .map(|_| {
                let t = Instant::now();
                for _ in 0..steps {
                    step();
                }
                cells * steps as f64 / t.elapsed().as_secs_f64() / 1e6
            })
            .collect()
    });
    rates.sort_by(|a, b| a.total_cmp(b));
    rates
}

fn thread_pool(threads: Option<usize>) -> Result<(rayon::ThreadPool, usize)> {
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    Ok((rayon::ThreadPoolBuilder::new().num_threads(threads).build()?, threads))
}

fn bench_scenario_cmd(
    path: &Path,
    set: &[String],
    steps: u64,
    threads: Option<usize>,
    repeat: usize,
    json: bool,
) -> Result<ExitCode> {
    let v = match load(path, set, u64::MAX >> 20, false)? {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{e}");
            return Ok(ExitCode::from(2));
        }
    };
    let (pool, threads) = thread_pool(threads)?;
    let mut sim = v.build().context("building the simulation")?;
    if let Err(why) = pool.install(|| sim.step_kernel()) {
        anyhow::bail!("{} has no fluid kernel of its own to time: {why}", path.display());
    }
    let fluid = sim.fluid();
    let p = fluid.params();
    let (nx, ny) = (p.nx, p.ny);
    let collision = p.collision.name();
    let (precision, streaming) = (fluid.precision(), fluid.streaming());
    let disks = sim.particles().map_or(0, |pp| pp.dem().particles().len());
    let cells = (nx * ny) as f64;
    let mut failed = None;
    let rates = time_steps(&pool, cells, steps, repeat, || {
        if let Err(why) = sim.step_kernel() {
            failed = Some(why);
        }
    });
    if let Some(why) = failed {
        anyhow::bail!("stepping the kernel failed: {why}");
    }
    let (best, median) = (rates[rates.len() - 1], rates[rates.len() / 2]);
    let name = v.file.name.clone().unwrap_or_else(|| path.display().to_string());
    if json {
        let out = serde_json::json!({
            "scenario": name, "nx": nx, "ny": ny, "steps": steps, "repeat": repeat.max(1),
            "collision": collision, "threads": threads, "precision": precision.name(),
            "streaming": streaming.name(), "fixed_disks": disks,
            "mlups_best": best, "mlups_median": median,
            "ms_per_step_best": cells / best / 1e3, "ms_per_step_median": cells / median / 1e3,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{name}: {nx}×{ny} {collision} {} {}, {disks} fixed disks, {threads} threads: \
             {best:.1} MLUPS best ({:.3} ms per step), {median:.1} median ({:.3} ms)",
            precision.name(),
            streaming.name(),
            cells / best / 1e3,
            cells / median / 1e3,
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn bench_cmd<T: slurry::math::Real>(a: &BenchArgs) -> Result<ExitCode> {
    let BenchArgs { nx, ny, steps, collision, threads, streaming, repeat, json } = *a;
    let (pool, threads) = thread_pool(threads)?;
    let model = match collision {
        BenchCollision::Bgk => CollisionModel::Bgk,
        BenchCollision::Trt => CollisionModel::Trt { magic: 3.0 / 16.0 },
        BenchCollision::Mrt => CollisionModel::Mrt(MrtRates::default()),
    };
    let params = FluidParams {
        nx,
        ny,
        tau: 0.8,
        collision: model,
        boundaries: Boundaries::periodic(),
        body_force: [0.0, 0.0],
    };
    let mut solver = LbmSolver::<T>::with_streaming(params, streaming, |x, y| {
        let kx = 2.0 * std::f64::consts::PI / nx as f64;
        let ky = 2.0 * std::f64::consts::PI / ny as f64;
        (1.0, 0.01 * (ky * y as f64).sin(), 0.01 * (kx * x as f64).sin())
    })?;
    let cells = (nx * ny) as f64;
    let rates = time_steps(&pool, cells, steps, repeat, || solver.step());
    let best = rates[rates.len() - 1];
    let median = rates[rates.len() / 2];
    // Each update reads and writes nine populations.
    let bytes_per_update = 2.0 * 9.0 * T::BYTES as f64;
    let name = match collision {
        BenchCollision::Bgk => "bgk",
        BenchCollision::Trt => "trt",
        BenchCollision::Mrt => "mrt",
    };
    if json {
        let out = serde_json::json!({
            "nx": nx, "ny": ny, "steps": steps, "repeat": repeat, "collision": name,
            "threads": threads, "precision": T::NAME, "streaming": streaming.name(),
            "mlups_best": best, "mlups_median": median,
            "bandwidth_gbs_best": best * 1e6 * bytes_per_update / 1e9,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{nx}×{ny} {name} {} {}, {threads} threads: {best:.1} MLUPS best, {median:.1} median \
             ({:.1} GB/s of populations)",
            T::NAME,
            streaming.name(),
            best * 1e6 * bytes_per_update / 1e9
        );
    }
    Ok(ExitCode::SUCCESS)
}
