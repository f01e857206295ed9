//! The `slurry` command line: clap definitions and dispatch. What each command does lives in
//! the library ([`slurry::run`]: load, run, record, summarise; [`slurry::sweep`],
//! [`slurry::bench`], [`slurry::service`]); [`commands`] prints what they return.

/// `println!` for the commands' results: a reader that stopped reading (`slurry validate X |
/// head`) ends the process quietly instead of a panic.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::commands::write_out(format_args!($($arg)*))
    };
}

mod commands;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};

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
    Validate(ValidateArgs),
    /// Run a scenario. Exit 0 completed, 1 diverged or failed, 2 invalid scenario.
    Run(RunArgs),
    /// Continue a run from its checkpoint to its last step (same exit codes as run): it ends
    /// in the same state, bit for bit, as the run that wrote the checkpoint would have.
    Resume(ResumeArgs),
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
    /// Repair a recording whose run was killed (FILE.mcap.partial): keep its complete chunks,
    /// rewrite indexes and summary, and mark its result interrupted.
    Recover {
        /// The recording to repair.
        file: PathBuf,
        /// Where to write the repaired file (default: FILE without `.partial`, or
        /// FILE.recovered.mcap).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print the scenario JSON Schema (the source of api/scenario.schema.json).
    Schema,
    /// Run the HTTP job service (api/openapi.yaml), with its workers (--workers 0: the API
    /// alone).
    Serve(ServeArgs),
    /// Run jobs of a service from its job store, with no HTTP (one of many machines).
    Worker(RunnerArgs),
    /// Check that a service answers `/healthz`, and with a token that it accepts it (exit 0
    /// healthy, 1 not).
    Health {
        /// Base URL of the service.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        server: String,
        /// Bearer token to check.
        #[arg(long, env = "SLURRY_TOKEN", hide_env_values = true)]
        token: Option<String>,
    },
    /// Submit a scenario to a running service; with --wait follow it and download its MCAP.
    Submit(SubmitArgs),
    /// Make, list and revoke the service's bearer tokens (in its data dir).
    #[command(subcommand)]
    Token(TokenCommand),
}

#[derive(Subcommand)]
enum TokenCommand {
    /// Make a token for principal NAME and print it (once: only its hash is kept).
    Create {
        /// The principal: the owner of the jobs and sweeps the token makes.
        name: String,
        /// What it may do: read (its own jobs), submit (and submit, cancel), admin (everyone's
        /// jobs, no quota).
        #[arg(long, default_value = "submit", value_parser = slurry::service::auth::Scope::NAMES)]
        scope: String,
        #[command(flatten)]
        db: DbArgs,
    },
    /// List the tokens (id, principal, scope, created, revoked), never their secrets.
    List {
        #[command(flatten)]
        db: DbArgs,
    },
    /// Revoke a token by its id (the hex after `slurry_`).
    Revoke {
        /// The token's id.
        id: String,
        #[command(flatten)]
        db: DbArgs,
    },
}

#[derive(Args)]
struct ValidateArgs {
    #[command(flatten)]
    scene: Scene,
    /// Print machine-readable JSON.
    #[arg(long)]
    json: bool,
    /// Largest lattice memory accepted [MiB].
    #[arg(long, default_value_t = 4096)]
    max_memory_mib: u64,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    scene: Scene,
    /// Continue from this checkpoint of a run of the same scenario (refused if the scenario
    /// or its overrides differ; `slurry resume` takes the scenario from the checkpoint).
    #[arg(long, value_name = "FILE")]
    resume: Option<PathBuf>,
    #[command(flatten)]
    opts: RunOptions,
}

#[derive(Args)]
struct ResumeArgs {
    /// A checkpoint written by `slurry run --checkpoint` (or by the scenario's `checkpoint`
    /// keys); the run continues its scenario from the step it holds.
    checkpoint_file: PathBuf,
    #[command(flatten)]
    opts: RunOptions,
}

/// What a run writes and how it is watched (`run` and `resume`).
#[derive(Args)]
struct RunOptions {
    /// Write the MCAP recording here (default: NAME.mcap in the current directory, NAME
    /// the scenario's name or file stem).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record nothing (no MCAP file).
    #[arg(long, conflicts_with = "out")]
    no_record: bool,
    /// Write no viewer layout (by default NAME.layout.json beside NAME.mcap: a Lichtblick or
    /// Foxglove layout made for the scene; import it in the viewer's Layouts menu).
    #[arg(long, conflicts_with = "no_record")]
    no_layout: bool,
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
    /// Trace the fixed disks too (their hydrodynamic force is the drag on a fixed body).
    #[arg(long, requires = "trace")]
    trace_fixed: bool,
    /// Largest lattice memory accepted [MiB].
    #[arg(long, default_value_t = 4096)]
    max_memory_mib: u64,
    /// Save the run's state here to resume it from (`slurry resume`); each checkpoint
    /// replaces the last. Schedule: --checkpoint-every, else the scenario's `checkpoint`
    /// keys, else every 60 s of wall time. Default without this flag: none, unless the
    /// scenario asks (then NAME.checkpoint; for `resume`, the file it resumed from).
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// Steps between checkpoints (overrides the scenario's `checkpoint.every`).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    checkpoint_every: Option<u64>,
}

#[derive(Args)]
struct SubmitArgs {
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
    /// Bearer token (made by `slurry token create`).
    #[arg(long, env = "SLURRY_TOKEN", hide_env_values = true)]
    token: Option<String>,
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
    #[arg(long, default_value = "bgk", value_parser = slurry::lbm::CollisionModel::NAMES)]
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
    /// Skip the streaming-ceiling measurement (a STREAM-like pass over buffers of the
    /// lattice's size, by the same threads) and the kernel's fraction of it.
    #[arg(long, conflicts_with = "scenario")]
    no_ceiling: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SweepArgs {
    /// Scenario JSON file, or the name of a bundled scenario.
    scenario: PathBuf,
    /// A varied key and its values, parsed as --set does (repeatable; the runs are the
    /// cartesian product, the last --vary varying fastest).
    #[arg(long = "vary", value_name = "KEY=V1,V2,...", required = true)]
    vary: Vec<String>,
    /// What errors are measured against: auto, poiseuille, sangani-acrivos, ergun, wan-turek,
    /// finest.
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
}

/// Where a service keeps its state and files, and how its workers run (`serve`, `worker`).
#[derive(Args)]
struct RunnerArgs {
    /// Directory of the job database and files (the defaults of --database and
    /// --artifacts).
    #[arg(long, default_value = "./slurry-data")]
    data_dir: PathBuf,
    /// The job store: sqlite://PATH (default DATA_DIR/jobs.sqlite) or
    /// postgres://USER@HOST[:PORT]/DATABASE, shared by every process of one service.
    #[arg(long, env = "SLURRY_DATABASE", value_name = "URL")]
    database: Option<String>,
    /// The job files: file:///DIR or DIR (default DATA_DIR/jobs), the same directory for
    /// every process of one service, or an S3-compatible bucket, s3://BUCKET/PREFIX (endpoint,
    /// region and credentials from the AWS_* environment; DATA_DIR/jobs is then the scratch
    /// directory of the jobs this process runs).
    #[arg(long, value_name = "URL")]
    artifacts: Option<String>,
    /// Jobs run at once by this process (0: none, an API process only).
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Solver threads shared by the running jobs (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Seconds a running job stays claimed without a heartbeat: a job whose process died
    /// is resumed by another this long after.
    #[arg(long, default_value_t = 10.0)]
    lease_s: f64,
    /// On SIGINT/SIGTERM cancel running jobs (their recordings end cleanly) instead of
    /// letting them finish.
    #[arg(long)]
    cancel_on_shutdown: bool,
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
}

/// The job store a token command works on.
#[derive(Args)]
struct DbArgs {
    /// The service's data dir.
    #[arg(long, default_value = "./slurry-data")]
    data_dir: PathBuf,
    /// The service's job store (default sqlite://DATA_DIR/jobs.sqlite).
    #[arg(long, env = "SLURRY_DATABASE", value_name = "URL")]
    database: Option<String>,
}

#[derive(Args)]
struct ServeArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    #[command(flatten)]
    runner: RunnerArgs,
    /// Jobs that may wait; beyond, submissions get 503.
    #[arg(long, default_value_t = 64)]
    queue_limit: usize,
    /// Largest request body [KiB].
    #[arg(long, default_value_t = 1024)]
    max_body_kib: usize,
    /// Base URL clients use to reach the service, for absolute links (default: from the
    /// request's Host header).
    #[arg(long)]
    public_url: Option<String>,
    /// Serve without tokens: every request acts as one admin. Allowed only on a loopback
    /// address.
    #[arg(long)]
    no_auth: bool,
    /// Jobs a principal may have queued or running at once; beyond, 429.
    #[arg(long, default_value_t = 16)]
    quota_jobs: u64,
    /// Cell updates (cells × steps) a principal's queued and running jobs may ask for
    /// together; beyond, 429.
    #[arg(long, default_value_t = 1e13)]
    quota_cell_updates: f64,
    /// An origin browsers may call the API from (repeatable; `*` only with --no-auth).
    /// Default: the hosted Foxglove and Lichtblick viewers.
    #[arg(long = "cors-origin", value_name = "ORIGIN")]
    cors_origin: Vec<String>,
    /// Seconds a client has to send a request's head, and to start its next request on a
    /// kept-alive connection.
    #[arg(long, default_value_t = 10.0)]
    header_timeout_s: f64,
    /// Seconds a connection may move no byte before it is closed.
    #[arg(long, default_value_t = 60.0)]
    idle_timeout_s: f64,
    /// Open connections at most (lowered below the open-file limit).
    #[arg(long, default_value_t = 512)]
    max_connections: usize,
    /// Remove the files of jobs that ended longer ago than this (`30d`, `12h`); their status
    /// stays, marked expired.
    #[arg(long, value_parser = slurry::service::retention::parse_duration)]
    retain: Option<std::time::Duration>,
    /// Remove the files of the oldest ended jobs while the job files take more than this
    /// [MiB].
    #[arg(long)]
    max_disk_mib: Option<u64>,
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
    match cli.command {
        Command::Validate(a) => commands::validate(&a),
        Command::Run(a) => commands::run(&a),
        Command::Resume(a) => commands::resume(&a),
        Command::Bench(a) => commands::bench::bench(&a),
        Command::Sweep(a) => commands::sweep::sweep(&a),
        Command::SweepRender { dir, map } => commands::sweep::render(&dir, map.as_deref()),
        Command::Recover { file, out } => commands::recover(&file, out),
        Command::Schema => {
            outln!("{}", serde_json::to_string_pretty(&slurry::scenario::json_schema())?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Serve(a) => commands::serve(a),
        Command::Worker(a) => commands::worker(a),
        Command::Health { server, token } => {
            let ok = slurry::service::client::block_on(slurry::service::client::healthy(
                &server,
                token.as_deref(),
            ))?;
            Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Submit(a) => commands::submit(&a),
        Command::Token(t) => commands::token(t),
    }
}
