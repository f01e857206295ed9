//! What each command prints and its exit code, from what the library returns.

pub(crate) mod bench;
pub(crate) mod sweep;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};

use crate::{
    DbArgs, ResumeArgs, RunArgs, RunOptions, RunnerArgs, ServeArgs, SubmitArgs, ValidateArgs,
};
use slurry::coupling::RunStatus;
use slurry::output::{Checkpoint, RecorderInfo, Traced};
use slurry::run::{self, LoadError, Pipeline, console::Console};
use slurry::scenario::{self, ScenarioError, Severity, Validated, ValidationLimits};
use slurry::service::ServiceConfig;
use slurry::service::client::{self, SubmitOptions};
use slurry::service::db::JobStatus;
use slurry::service::jobs::Quota;
use slurry::service::net::ConnLimits;
use slurry::service::retention::Retention;

/// The command line's limits: `mib` MiB of lattice, the defaults otherwise.
fn cli_limits(mib: u64) -> ValidationLimits {
    ValidationLimits { max_lattice_bytes: mib << 20, ..Default::default() }
}

/// Writes one line of a command's result to stdout. A closed pipe ends the process with
/// exit code 0 (the reader has what it wanted); another write error with 1.
pub(crate) fn write_out(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(1);
    }
}

/// `slurry validate`.
pub(crate) fn validate(a: &ValidateArgs) -> Result<ExitCode> {
    let ValidateArgs { scene, json, max_memory_mib } = a;
    let (json, max_memory_mib) = (*json, *max_memory_mib);
    let v = match valid(run::load(&scene.scenario, &scene.set, &cli_limits(max_memory_mib)))? {
        Ok(v) => v,
        Err(e) if json => {
            let out = serde_json::json!({"valid": false, "issues": e.issues()});
            outln!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(ExitCode::from(2));
        }
        Err(e) => return Ok(invalid(&e)),
    };
    if json {
        let out = serde_json::json!({"valid": true, "derived": v.derived, "warnings": v.warnings});
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        outln!("{}", run::console::describe(&scene.scenario.display().to_string(), &v));
    }
    Ok(ExitCode::SUCCESS)
}

/// `slurry run`.
pub(crate) fn run(a: &RunArgs) -> Result<ExitCode> {
    let v = match valid(run::load(&a.scene.scenario, &a.scene.set, &run_limits(&a.opts)))? {
        Ok(v) => v,
        Err(e) => return Ok(invalid(&e)),
    };
    let stem = default_stem(&a.scene.scenario, v.file.name.as_deref());
    match &a.resume {
        Some(p) => execute(&v, &a.opts, &stem, p.clone(), Some((p.clone(), Checkpoint::read(p)?))),
        None => execute(&v, &a.opts, &stem, PathBuf::from(format!("{stem}.checkpoint")), None),
    }
}

/// `slurry resume`.
pub(crate) fn resume(a: &ResumeArgs) -> Result<ExitCode> {
    let path = &a.checkpoint_file;
    let c = Checkpoint::read(path)?;
    let value = scenario::parse_value(&c.scenario)
        .with_context(|| format!("the scenario held in {}", path.display()))?;
    let v = match scenario::from_value(value, &run_limits(&a.opts)) {
        Ok(v) => v,
        Err(e) => return Ok(invalid(&e)),
    };
    let stem = default_stem(path, v.file.name.as_deref());
    execute(&v, &a.opts, &stem, path.clone(), Some((path.clone(), c)))
}

/// The command line's limits for a run with `opts` (nothing recorded: no recording-size
/// limit).
fn run_limits(opts: &RunOptions) -> ValidationLimits {
    let mut limits = cli_limits(opts.max_memory_mib);
    if opts.no_record {
        limits.max_recording_bytes = u64::MAX;
    }
    limits
}

/// Runs `v` as `opts` say, from step 0 or from `resume`; `stem` names the default recording,
/// `checkpoint` the default checkpoint file.
fn execute(
    v: &Validated,
    opts: &RunOptions,
    stem: &str,
    checkpoint: PathBuf,
    resume: Option<(PathBuf, Checkpoint)>,
) -> Result<ExitCode> {
    let RunOptions { out, no_record, summary, quiet, trace, trace_fixed, .. } = opts;
    let (no_record, quiet) = (*no_record, *quiet);
    if !quiet {
        for w in v.warnings.iter().filter(|w| w.severity == Severity::Warning) {
            eprintln!("{w}");
        }
    }
    let mut pipeline = Pipeline::new(v);
    if let Some(t) = trace {
        let traced = if *trace_fixed { Traced::All } else { Traced::Moving };
        pipeline = pipeline.trace(t.clone(), traced);
    }
    let mut plan = v.checkpoint;
    if let Some(n) = opts.checkpoint_every {
        plan.every = Some(n);
    }
    if opts.checkpoint.is_some() {
        plan = plan.or_default_interval();
    }
    let checkpoint = opts.checkpoint.clone().unwrap_or(checkpoint);
    pipeline = pipeline.checkpoint(checkpoint, plan);
    if let Some((path, c)) = resume {
        if !quiet {
            eprintln!("resuming {} from step {} of {}", path.display(), c.step, v.derived.steps);
        }
        pipeline = pipeline.resume(path, c);
    }
    let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    if !no_record {
        let path = out.clone().unwrap_or_else(|| PathBuf::from(format!("{stem}.mcap")));
        let info = RecorderInfo { no_layout: opts.no_layout, ..RecorderInfo::default() };
        pipeline = pipeline.record(path, info);
        client::stop_on_interrupt(std::sync::Arc::clone(&interrupted));
    }
    use std::io::IsTerminal;
    let mut console = Console::new(interrupted, quiet, std::io::stderr().is_terminal());
    let outcome = on_pool(|| pipeline.run(&mut console))??;
    console.end(outcome.report.steps, v.derived.steps);
    // The summary first, whatever else failed; then every failure.
    let s = &outcome.summary;
    if let Some(p) = summary {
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
        if let Some(c) = outcome.checkpoints.as_ref().filter(|c| c.written > 0) {
            eprintln!(
                "checkpoint {} at step {} ({} written, {:.1} MB each; the run waited {:.2} s for them, the writes took {:.2} s beside it)",
                c.path.display(),
                c.last_step,
                c.written,
                c.bytes as f64 / 1e6,
                c.blocked_s,
                c.write_s
            );
        }
        if let Some(p) = &recorded {
            eprintln!("recorded {}", p.display());
        }
    }
    if let Some(e) = outcome.checkpoints.as_ref().and_then(|c| c.error.as_ref()) {
        eprintln!("error: the last checkpoint was not written: {e}");
        return Ok(ExitCode::from(1));
    }
    match &outcome.report.status {
        RunStatus::Completed | RunStatus::Stopped => Ok(ExitCode::SUCCESS),
        other => {
            eprintln!("error: {}", other.reason().unwrap_or_default());
            Ok(ExitCode::from(1))
        }
    }
}

/// `slurry recover`.
pub(crate) fn recover(file: &Path, out: Option<PathBuf>) -> Result<ExitCode> {
    let out = out.unwrap_or_else(|| {
        let name = file.to_string_lossy();
        match name.strip_suffix(".partial") {
            Some(stem) => PathBuf::from(stem),
            None => PathBuf::from(format!("{}.recovered.mcap", name.trim_end_matches(".mcap"))),
        }
    });
    let r = slurry::output::recover(file, &out)?;
    let last = r.last_log_time.map_or("none".into(), |t| format!("t = {:e} s", t as f64 * 1e-9));
    if r.was_complete {
        eprintln!("{} was complete; rewritten to {}", file.display(), out.display());
    }
    eprintln!("recovered {}: {} messages, the last at {last}", r.path.display(), r.messages);
    Ok(ExitCode::SUCCESS)
}

/// `slurry serve`.
/// The service configuration of `serve` and `worker` flags (the rest default).
fn runner_config(r: RunnerArgs) -> Result<ServiceConfig> {
    let mut objects = None;
    let artifacts = match r.artifacts {
        None => None,
        Some(u) if u.starts_with("s3://") => {
            // Checked now, so a bad URL stops the process before it binds or claims.
            slurry::service::objects::parse_url(&u)
                .map_err(|reason| anyhow::anyhow!("--artifacts {u}: {reason}"))?;
            objects = Some(u);
            None
        }
        Some(u) => match u.strip_prefix("file://") {
            Some(p) if p.starts_with('/') => Some(PathBuf::from(p)),
            Some(_) => anyhow::bail!("--artifacts {u}: file:///ABSOLUTE/DIR (three slashes)"),
            None if u.contains("://") => {
                anyhow::bail!("--artifacts {u}: file:///DIR, a directory or s3://BUCKET/PREFIX")
            }
            None => Some(PathBuf::from(u)),
        },
    };
    Ok(ServiceConfig {
        data_dir: r.data_dir,
        database: r.database,
        artifacts,
        objects,
        lease: seconds("--lease-s", r.lease_s)?,
        workers: r.workers,
        threads: r
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        limits: ValidationLimits {
            max_lattice_bytes: r.max_memory_mib << 20,
            max_steps: r.max_steps,
            max_particles: r.max_particles,
            max_recording_bytes: r.max_recording_mib << 20,
        },
        cancel_on_shutdown: r.cancel_on_shutdown,
        ..ServiceConfig::default()
    })
}

/// Where a configuration keeps its jobs, for the start messages.
fn describe_stores(config: &ServiceConfig) -> String {
    let s = config.stores();
    // A database URL may carry a password: only its scheme and what follows the `@`.
    let db = match s.database.split_once("://") {
        Some((scheme, rest)) if scheme.starts_with("postgres") => {
            format!("{scheme}://{}", rest.rsplit_once('@').map_or(rest, |(_, h)| h))
        }
        _ => s.database.clone(),
    };
    match &s.objects {
        Some(url) => format!("jobs in {db}, files in {url} (scratch {})", s.artifacts.display()),
        None => format!("jobs in {db}, files in {}", s.artifacts.display()),
    }
}

/// `slurry serve`.
pub(crate) fn serve(a: ServeArgs) -> Result<ExitCode> {
    let config = ServiceConfig {
        queue_limit: a.queue_limit,
        max_body_bytes: a.max_body_kib << 10,
        public_url: a.public_url,
        auth: !a.no_auth,
        quota: Quota {
            max_active_jobs: a.quota_jobs,
            max_active_cell_updates: a.quota_cell_updates,
        },
        cors_origins: if a.cors_origin.is_empty() {
            if a.no_auth {
                vec!["*".into()]
            } else {
                slurry::service::VIEWER_ORIGINS.iter().map(|o| o.to_string()).collect()
            }
        } else {
            a.cors_origin
        },
        connections: ConnLimits {
            header_timeout: seconds("--header-timeout-s", a.header_timeout_s)?,
            idle_timeout: seconds("--idle-timeout-s", a.idle_timeout_s)?,
            max_connections: a.max_connections.max(1),
        },
        retention: Retention { max_age: a.retain, max_disk_bytes: a.max_disk_mib.map(|m| m << 20) },
        ..runner_config(a.runner)?
    };
    slurry::service::serve_until_signal(&a.addr, config, |local, config| {
        eprintln!(
            "slurry {} serving on http://{local} ({}; {} workers)",
            env!("CARGO_PKG_VERSION"),
            describe_stores(config),
            config.workers
        );
        if config.auth {
            let at = match &config.database {
                Some(_) => "--database URL".to_string(),
                None => format!("--data-dir {}", config.data_dir.display()),
            };
            eprintln!(
                "every /v1 route needs a bearer token: make one with `slurry token create NAME {at}`"
            );
        } else {
            eprintln!("no authentication (--no-auth): anyone who reaches {local} acts as admin");
        }
    })?;
    eprintln!("stopped");
    Ok(ExitCode::SUCCESS)
}

/// `slurry worker`.
pub(crate) fn worker(a: RunnerArgs) -> Result<ExitCode> {
    if a.workers == 0 {
        anyhow::bail!("--workers 0: a worker process runs at least one job at a time");
    }
    let config = runner_config(a)?;
    slurry::service::work_until_signal(config, |name, config| {
        eprintln!(
            "slurry {} worker {name} ({}; {} workers, {} solver threads)",
            env!("CARGO_PKG_VERSION"),
            describe_stores(config),
            config.workers,
            config.threads
        );
    })?;
    eprintln!("stopped");
    Ok(ExitCode::SUCCESS)
}

/// A positive, finite number of seconds from a flag.
fn seconds(flag: &str, s: f64) -> Result<std::time::Duration> {
    if !(s.is_finite() && s > 0.0 && s < 1e9) {
        anyhow::bail!("{flag} {s}: a positive number of seconds");
    }
    Ok(std::time::Duration::from_secs_f64(s))
}

/// `slurry token create | list | revoke`.
pub(crate) fn token(t: crate::TokenCommand) -> Result<ExitCode> {
    use slurry::service::auth::{Keyring, Scope};
    use slurry::service::db::JobStore;
    // (The store makes the data dir if it is new.)
    let open = |d: &DbArgs| -> Result<Box<dyn JobStore>> {
        let url =
            d.database.clone().unwrap_or_else(|| slurry::service::db::default_url(&d.data_dir));
        Ok(slurry::service::db::open(&url)?)
    };
    match t {
        crate::TokenCommand::Create { name, scope, db: d } => {
            let scope = Scope::parse(&scope)
                .ok_or_else(|| anyhow::anyhow!("--scope {scope}: read, submit or admin"))?;
            let db = open(&d)?;
            let keys = Keyring::for_store(db.as_ref(), &d.data_dir)?;
            let (token, id) =
                keys.create_token(db.as_ref(), &name, scope, &slurry::service::jobs::now())?;
            eprintln!(
                "token {id} for {name} ({}); it is shown once, keep it secret:",
                scope.name()
            );
            outln!("{token}");
        }
        crate::TokenCommand::List { db } => {
            for t in open(&db)?.tokens()? {
                outln!(
                    "{}  {:<20} {:<7} {}{}",
                    t.id,
                    t.name,
                    t.scope,
                    t.created,
                    if t.revoked { "  revoked" } else { "" }
                );
            }
        }
        crate::TokenCommand::Revoke { id, db } => {
            if !open(&db)?.revoke_token(&id)? {
                anyhow::bail!("no token {id}");
            }
            eprintln!("token {id} revoked");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `slurry submit`.
pub(crate) fn submit(a: &SubmitArgs) -> Result<ExitCode> {
    let SubmitArgs { scene, server, wait, out, quiet, token } = a;
    // The service validates; only `--set` needs the text to be JSON here.
    let text = if scene.set.is_empty() {
        run::read_text(&scene.scenario)?
    } else {
        match run::load_value(&scene.scenario, &scene.set) {
            Ok(v) => v.to_string(),
            Err(LoadError::Scenario(ScenarioError::Parse { message, .. })) => {
                anyhow::bail!("{} is not JSON: {message}", scene.scenario.display())
            }
            Err(e) => return Err(e.into()),
        }
    };
    let o = SubmitOptions {
        server: server.clone(),
        wait: *wait,
        out: out.clone(),
        quiet: *quiet,
        token: token.clone(),
    };
    match client::block_on(client::submit(text, &o))? {
        Ok(done) => {
            outln!("{}", done.job_id);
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

/// Splits a load's outcome: an invalid scenario (exit 2) from the errors that are not the
/// scenario's (an unreadable file, a malformed `--set`: exit 1).
pub(crate) fn valid<T>(r: Result<T, LoadError>) -> Result<Result<T, ScenarioError>> {
    match r {
        Ok(v) => Ok(Ok(v)),
        Err(LoadError::Scenario(e)) => Ok(Err(e)),
        Err(e) => Err(e.into()),
    }
}

/// Prints every issue of an invalid scenario; exit code 2.
pub(crate) fn invalid(e: &ScenarioError) -> ExitCode {
    for issue in e.issues() {
        eprintln!("{issue}");
    }
    ExitCode::from(2)
}

/// NAME for `NAME.mcap` and `NAME.checkpoint` in the current directory: the scenario's name
/// or the file's stem, with the characters a file name should not hold replaced.
fn default_stem(path: &Path, name: Option<&str>) -> String {
    let stem = name.map(str::to_string).unwrap_or_else(|| {
        path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned())
    });
    let stem: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' })
        .collect();
    stem.trim_start_matches('.').to_string()
}

/// Runs `f` on a worker of a pool with one thread per core, as the service runs its jobs: a
/// time loop on an outside thread hands every step's sweep to sleeping workers and waits for
/// it, a wake-up per step (the pure fluid's stage on 200 × 400 sat 7–13 % above its kernel
/// alone that way; README, "What a scene pays for").
pub(crate) fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> Result<R> {
    Ok(rayon::ThreadPoolBuilder::new().build()?.install(f))
}
