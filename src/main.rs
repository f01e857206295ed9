//! The `slurry` command line: clap definitions and dispatch. What each command does lives in
//! the library: [`slurry::run`] (load, run, record, summarise), [`slurry::sweep`],
//! [`slurry::bench`] and [`slurry::service`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use slurry::bench::{self, KernelBench};
use slurry::coupling::RunStatus;
use slurry::lbm::{CollisionModel, Precision, Streaming};
use slurry::output::RecorderInfo;
use slurry::run::{self, LoadError, Pipeline, console::Console};
use slurry::scenario::{self, ScenarioError, Severity, ValidationLimits};
use slurry::service::ServiceConfig;
use slurry::service::client::{self, SubmitOptions};
use slurry::service::db::JobStatus;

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

/// A scenario and its overrides.
#[derive(Args)]
struct Scene {
    /// Scenario JSON file, or the name of a bundled scenario.
    scenario: PathBuf,
    /// Override a scenario key by dotted path, value parsed as JSON (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario and print the derived lattice parameters, or every issue (exit 2).
    Validate {
        #[command(flatten)]
        scene: Scene,
        /// Print machine-readable JSON.
        #[arg(long)]
        json: bool,
        /// Largest lattice memory accepted [MiB].
        #[arg(long, default_value_t = 4096)]
        max_memory_mib: u64,
    },
    /// Run a scenario. Exit 0 completed, 1 diverged or failed, 2 invalid scenario.
    Run {
        #[command(flatten)]
        scene: Scene,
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
    Bench(BenchArgs),
    /// Run a scenario over the product of varied settings; write sweep.csv, sweep.json,
    /// tradeoff.svg and sweep.md, and print the cheapest setting within each target error.
    Sweep(SweepArgs),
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
    Serve(ServeArgs),
    /// Check that a service answers `/healthz` (exit 0 healthy, 1 not).
    Health {
        /// Base URL of the service.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        server: String,
    },
    /// Submit a scenario to a running service; with --wait follow it and download its MCAP.
    Submit {
        #[command(flatten)]
        scene: Scene,
        /// Base URL of the service.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        server: String,
        /// Follow the job to its end (progress from its event stream) and download run.mcap.
        #[arg(long)]
        wait: bool,
        /// Where to save the recording (default JOBID.mcap).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
}

#[derive(Args)]
struct BenchArgs {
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
    #[arg(long, default_value = "bgk", value_parser = CollisionModel::NAMES)]
    collision: String,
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
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    scene: Scene,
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
    /// No per-run lines.
    #[arg(long)]
    quiet: bool,
    /// Largest lattice memory accepted per run [MiB].
    #[arg(long, default_value_t = 4096)]
    max_memory_mib: u64,
}

#[derive(Args)]
struct ServeArgs {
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
    let cli_limits =
        |mib: u64| ValidationLimits { max_lattice_bytes: mib << 20, ..Default::default() };
    match cli.command {
        Command::Validate { scene, json, max_memory_mib } => {
            let v =
                match valid(run::load(&scene.scenario, &scene.set, &cli_limits(max_memory_mib)))? {
                    Ok(v) => v,
                    Err(e) if json => {
                        let out = serde_json::json!({"valid": false, "issues": e.issues()});
                        println!("{}", serde_json::to_string_pretty(&out)?);
                        return Ok(ExitCode::from(2));
                    }
                    Err(e) => return Ok(invalid(&e)),
                };
            if json {
                let out = serde_json::json!({"valid": true, "derived": v.derived, "warnings": v.warnings});
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                println!("{}", run::console::describe(&scene.scenario.display().to_string(), &v));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Run { scene, out, no_record, summary, quiet, trace, max_memory_mib } => {
            // Nothing recorded: no recording-size limit.
            let mut limits = cli_limits(max_memory_mib);
            if no_record {
                limits.max_recording_bytes = u64::MAX;
            }
            let v = match valid(run::load(&scene.scenario, &scene.set, &limits))? {
                Ok(v) => v,
                Err(e) => return Ok(invalid(&e)),
            };
            if !quiet {
                for w in v.warnings.iter().filter(|w| w.severity == Severity::Warning) {
                    eprintln!("{w}");
                }
            }
            let mut pipeline = Pipeline::new(&v);
            if let Some(t) = trace {
                pipeline = pipeline.trace(t);
            }
            let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            if !no_record {
                let path = out
                    .unwrap_or_else(|| default_recording(&scene.scenario, v.file.name.as_deref()));
                pipeline = pipeline.record(path, RecorderInfo::default());
                client::stop_on_interrupt(std::sync::Arc::clone(&interrupted));
            }
            use std::io::IsTerminal;
            let mut console = Console::new(interrupted, quiet, std::io::stderr().is_terminal());
            let outcome = on_pool(|| pipeline.run(&mut console))??;
            console.end(outcome.report.steps, v.derived.steps);
            // The summary first, whatever else failed; then every failure.
            let s = &outcome.summary;
            if let Some(p) = &summary {
                std::fs::write(p, serde_json::to_string_pretty(s)?)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
            let recorded = outcome.recording.transpose().context("finishing the recording")?;
            outcome.trace.transpose().context("writing the trace")?;
            if let Some(ibm) = s.particles.as_ref().and_then(|p| p.ibm.as_ref())
                && ibm.unconverged_steps > 0
            {
                eprintln!(
                    "warning: /coupling/tolerance: the IBM iteration stopped at the limit without reaching the tolerance in {} of {} steps (largest slip {:.3e}); raise /coupling/max_iterations, or see /coupling/relaxation and /coupling/markers",
                    ibm.unconverged_steps, s.steps, ibm.residual_max
                );
            }
            if !quiet {
                eprintln!(
                    "{}: {} steps, {:.4e} s simulated in {:.2} s ({:.0} MLUPS), mass drift {:.2e}",
                    s.status, s.steps, s.sim_time, s.wall_time, s.mlups, s.fluid.mass_drift
                );
                if let Some(p) = &recorded {
                    eprintln!("recorded {}", p.display());
                }
            }
            match &outcome.report.status {
                RunStatus::Completed | RunStatus::Stopped => Ok(ExitCode::SUCCESS),
                other => {
                    eprintln!("error: {}", other.reason().unwrap_or_default());
                    Ok(ExitCode::from(1))
                }
            }
        }
        Command::Bench(a) => bench_cmd(&a),
        Command::Sweep(a) => sweep_cmd(&a),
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
        Command::Serve(a) => {
            let config = ServiceConfig {
                data_dir: a.data_dir,
                workers: a.workers,
                queue_limit: a.queue_limit,
                threads: a
                    .threads
                    .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
                limits: ValidationLimits {
                    max_lattice_bytes: a.max_memory_mib << 20,
                    max_steps: a.max_steps,
                    max_particles: a.max_particles,
                    max_recording_bytes: a.max_recording_mib << 20,
                },
                max_body_bytes: a.max_body_kib << 10,
                cancel_on_shutdown: a.cancel_on_shutdown,
                public_url: a.public_url,
            };
            slurry::service::serve_until_signal(&a.addr, config, |local, config| {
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
        Command::Health { server } => {
            let ok = client::block_on(client::healthy(&server))?;
            Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Submit { scene, server, wait, out, quiet } => {
            let text = if scene.set.is_empty() {
                run::read_text(&scene.scenario)?
            } else {
                run::load_value(&scene.scenario, &scene.set)?.to_string()
            };
            let o = SubmitOptions { server, wait, out, quiet };
            match client::block_on(client::submit(text, &o))? {
                Ok(done) => {
                    println!("{}", done.job_id);
                    if let Some(p) = &done.saved
                        && !o.quiet
                    {
                        eprintln!("saved {}", p.display());
                    }
                    Ok(match done.status {
                        JobStatus::Accepted | JobStatus::Successful | JobStatus::Dismissed => {
                            ExitCode::SUCCESS
                        }
                        JobStatus::Running | JobStatus::Failed => ExitCode::from(1),
                    })
                }
                Err(client::ClientError::Problem { status: 422, title, detail }) => {
                    eprintln!("{title}: {detail}");
                    Ok(ExitCode::from(2))
                }
                Err(e) => Err(e.into()),
            }
        }
    }
}

/// Splits a load's outcome: an invalid scenario (exit 2) from the errors that are not the
/// scenario's (an unreadable file, a malformed `--set`: exit 1).
fn valid<T>(r: Result<T, LoadError>) -> Result<Result<T, ScenarioError>> {
    match r {
        Ok(v) => Ok(Ok(v)),
        Err(LoadError::Scenario(e)) => Ok(Err(e)),
        Err(e) => Err(e.into()),
    }
}

/// Prints every issue of an invalid scenario; exit code 2.
fn invalid(e: &ScenarioError) -> ExitCode {
    for issue in e.issues() {
        eprintln!("{issue}");
    }
    ExitCode::from(2)
}

/// `NAME.mcap` in the current directory, NAME the scenario's name or the file's stem, with
/// the characters a file name should not hold replaced.
fn default_recording(path: &Path, name: Option<&str>) -> PathBuf {
    let stem = name.map(str::to_string).unwrap_or_else(|| {
        path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned())
    });
    let stem: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' })
        .collect();
    PathBuf::from(format!("{}.mcap", stem.trim_start_matches('.')))
}

/// Runs `f` on a worker of a pool with one thread per core, as the service runs its jobs: a
/// time loop on an outside thread hands every step's sweep to sleeping workers and waits for
/// it, a wake-up per step (the pure fluid's stage on 200 × 400 sat 7–13 % above its kernel
/// alone that way; README, "What a scene pays for").
fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> Result<R> {
    Ok(rayon::ThreadPoolBuilder::new().build()?.install(f))
}

fn bench_cmd(a: &BenchArgs) -> Result<ExitCode> {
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
                anyhow::bail!("{} has no fluid kernel of its own to time: {why}", path.display())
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
            println!("{}", serde_json::to_string_pretty(&out)?);
        } else {
            println!(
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
    if a.json {
        let out = serde_json::json!({
            "nx": nx, "ny": ny, "steps": b.steps, "repeat": b.repeat, "collision": name,
            "threads": threads, "precision": float, "streaming": b.streaming.name(),
            "mlups_best": best, "mlups_median": median, "bandwidth_gbs_best": gbs,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{nx}×{ny} {name} {float} {}, {threads} threads: {best:.1} MLUPS best, {median:.1} median \
             ({gbs:.1} GB/s of populations)",
            b.streaming.name(),
        );
    }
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
    println!("wrote {}/{{map.md,map.svg}}", dir.display());
    Ok(())
}

fn sweep_cmd(a: &SweepArgs) -> Result<ExitCode> {
    use slurry::sweep::{Axis, ReferenceChoice, Sweep};
    let base = match valid(run::load_value(&a.scene.scenario, &a.scene.set))? {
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
        println!("{line}");
    }
    println!("wrote {}/{{sweep.csv,sweep.json,tradeoff.svg,sweep.md}}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
