//! `slurry serve`: the HTTP job service. Scenarios are validated, queued, run by a bounded pool
//! of workers ([`jobs`]) whose state lives in a job store ([`db`]: SQLite on one machine,
//! PostgreSQL for many), and their recordings served with Range support ([`routes`]). The
//! same binary runs API and workers (`slurry serve`), the API alone (`--workers 0`) or
//! workers alone ([`work_until_signal`], `slurry worker`). Every `/v1` route takes a bearer token ([`auth`]) whose principal
//! owns what it makes, under per-principal quotas; connections are bounded and timed out
//! ([`net`]); old files expire ([`retention`]); `/metrics` reports it all ([`metrics`]).
//! `api/openapi.yaml` is the contract; `slurry submit` is its client ([`client`]).
//!
//! tokio and axum live in this module only; the solver never runs on a tokio thread.

pub mod auth;
pub mod client;
pub mod dashboard;
pub mod db;
pub mod dto;
pub mod jobs;
pub mod metrics;
pub mod net;
pub mod objects;
pub mod retention;
pub mod routes;
pub mod sweeps;

use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use thiserror::Error;

use crate::scenario::ValidationLimits;

/// Why the service failed.
#[derive(Debug, Error)]
pub enum ServiceError {
    /// A file or directory could not be used.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// The listening socket failed.
    #[error("listening on {0}: {1}")]
    Bind(String, std::io::Error),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] db::DbError),
    /// The recording failed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// The solver thread pool could not be built.
    #[error("solver pool: {0}")]
    Pool(String),
    /// A queued job vanished from the database.
    #[error("job {0} is no longer in the database")]
    Lost(String),
    /// A stored scenario no longer validates or builds.
    #[error("job {0}: stored scenario: {1}")]
    Stored(String, String),
    /// The configuration is unsafe or contradictory.
    #[error("{0}")]
    Config(String),
    /// The token key could not be opened.
    #[error(transparent)]
    Auth(#[from] auth::AuthError),
    /// The object store of the job files failed.
    #[error(transparent)]
    Objects(#[from] objects::ObjectsError),
}

/// How the service runs.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Directory of the database and the job files (default `./slurry-data`).
    pub data_dir: PathBuf,
    /// The job store's URL (default `sqlite://DATA_DIR/jobs.sqlite`).
    pub database: Option<String>,
    /// The job files' directory (default `DATA_DIR/jobs`), shared by every process of the
    /// service; with `objects`, this process's scratch directory.
    pub artifacts: Option<PathBuf>,
    /// The object store of the job files (`s3://BUCKET/PREFIX`; default none).
    pub objects: Option<String>,
    /// How long a job stays claimed without a heartbeat (default 10 s).
    pub lease: std::time::Duration,
    /// Jobs run at once (default 2).
    pub workers: usize,
    /// Jobs that may wait in the queue before submissions get 503 (default 64).
    pub queue_limit: usize,
    /// Solver threads shared by all running jobs (default: all cores).
    pub threads: usize,
    /// Limits every scenario is validated against.
    pub limits: ValidationLimits,
    /// Largest request body [bytes] (default 1 MiB).
    pub max_body_bytes: usize,
    /// On SIGINT/SIGTERM, cancel running jobs (their recordings end cleanly) instead of
    /// letting them finish (default false).
    pub cancel_on_shutdown: bool,
    /// Base URL clients reach the service at, for absolute links (default: from the request's
    /// `Host`).
    pub public_url: Option<String>,
    /// Require a bearer token on every `/v1` route (default true; `--no-auth` turns it off,
    /// allowed only on a loopback address).
    pub auth: bool,
    /// Per-principal limits (admins are exempt).
    pub quota: jobs::Quota,
    /// Origins a browser may call from (`--cors-origin`); `*` for any, only without auth.
    /// Default: the hosted Foxglove and Lichtblick viewers, which open job recordings.
    pub cors_origins: Vec<String>,
    /// Connection timeouts and cap.
    pub connections: net::ConnLimits,
    /// What ended jobs' files are kept (default: everything).
    pub retention: retention::Retention,
}

/// Origins of the hosted viewers that open a job's recording from its URL.
pub const VIEWER_ORIGINS: [&str; 2] =
    ["https://app.foxglove.dev", "https://lichtblick-suite.github.io"];

impl ServiceConfig {
    /// Where job state and files are kept.
    pub fn stores(&self) -> jobs::Stores {
        jobs::Stores {
            database: self.database.clone().unwrap_or_else(|| db::default_url(&self.data_dir)),
            artifacts: self.artifacts.clone().unwrap_or_else(|| self.data_dir.join("jobs")),
            objects: self.objects.clone(),
            lease: self.lease,
        }
    }

    /// Opens the job store and files (off the async threads: the stores block).
    async fn open_jobs(&self) -> Result<(Arc<jobs::Jobs>, Arc<auth::Keyring>), ServiceError> {
        let (stores, limits, queue, threads, dir) =
            (self.stores(), self.limits, self.queue_limit, self.threads, self.data_dir.clone());
        tokio::task::spawn_blocking(move || {
            let jobs = jobs::Jobs::open(&stores, limits, queue, threads)?;
            let keys = auth::Keyring::for_store(jobs.db(), &dir)?;
            Ok((jobs, Arc::new(keys)))
        })
        .await
        .map_err(|e| ServiceError::Pool(e.to_string()))?
    }

    /// Refuses what would be unsafe on `addr`: no authentication on a non-loopback address,
    /// or any origin (`*`) with authentication.
    pub fn check(&self, addr: SocketAddr) -> Result<(), ServiceError> {
        if !self.auth && !addr.ip().is_loopback() {
            return Err(ServiceError::Config(format!(
                "--no-auth is allowed only on a loopback address, not {addr}: create a token with `slurry token create NAME` instead"
            )));
        }
        if self.auth && self.cors_origins.iter().any(|o| o == "*") {
            return Err(ServiceError::Config(
                "--cors-origin '*' is allowed only with --no-auth: name the origins".into(),
            ));
        }
        Ok(())
    }
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            data_dir: PathBuf::from("slurry-data"),
            database: None,
            artifacts: None,
            objects: None,
            lease: std::time::Duration::from_secs(10),
            workers: 2,
            queue_limit: 64,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            limits: ValidationLimits {
                max_lattice_bytes: 2 << 30,
                max_steps: 100_000_000,
                max_particles: 100_000,
                max_recording_bytes: 8 << 30,
            },
            max_body_bytes: 1 << 20,
            cancel_on_shutdown: false,
            public_url: None,
            auth: true,
            quota: jobs::Quota::default(),
            cors_origins: VIEWER_ORIGINS.iter().map(|o| o.to_string()).collect(),
            connections: net::ConnLimits::default(),
            retention: retention::Retention::default(),
        }
    }
}

/// A service started by [`spawn`].
pub struct RunningService {
    /// The address it listens on.
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), ServiceError>>,
}

impl RunningService {
    /// Shuts the service down as SIGTERM would, and waits until it has.
    pub async fn shutdown(mut self) -> Result<(), ServiceError> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        self.task.await.unwrap_or_else(|e| Err(ServiceError::Pool(e.to_string())))
    }
}

/// Binds `addr` and serves in the background (for tests and embedding).
pub async fn spawn(addr: &str, config: ServiceConfig) -> Result<RunningService, ServiceError> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| ServiceError::Bind(addr.into(), e))?;
    let local = listener.local_addr().map_err(|e| ServiceError::Bind(addr.into(), e))?;
    config.check(local)?;
    let (tx, rx) = tokio::sync::oneshot::channel();
    let task = tokio::spawn(serve(listener, config, async move {
        let _ = rx.await;
    }));
    Ok(RunningService { addr: local, stop: Some(tx), task })
}

/// Serves on `listener` until `shutdown` resolves: then stops accepting, stops the workers
/// (cancelling running jobs if so configured, else letting them finish) and returns.
pub async fn serve(
    listener: tokio::net::TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServiceError> {
    let local = listener.local_addr().map_err(|e| ServiceError::Bind("the listener".into(), e))?;
    config.check(local)?;
    let (jobs, keys) = config.open_jobs().await?;
    let workers = jobs.start_workers(config.workers);
    let cancel = config.cancel_on_shutdown;
    let limits = config.connections;
    let keep = config.retention;
    let app = routes::router(routes::AppState {
        jobs: Arc::clone(&jobs),
        config: Arc::new(config),
        keys,
        metrics: Arc::new(metrics::Metrics::new()),
    });
    // Retention at start and every minute, off the async threads.
    let janitor = keep.is_on().then(|| {
        let j = Arc::clone(&jobs);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(std::time::Duration::from_secs(60));
            loop {
                tick.tick().await;
                let j2 = Arc::clone(&j);
                let r = tokio::task::spawn_blocking(move || {
                    retention::apply(&j2, &keep, std::time::SystemTime::now())
                })
                .await;
                if let Ok(Err(e)) = r {
                    tracing::error!(error = %e, "retention");
                }
            }
        })
    });
    let j = Arc::clone(&jobs);
    net::serve(listener, app, limits, async move {
        shutdown.await;
        tracing::info!("shutting down: no new connections");
        // Stop the workers first, so event streams of running jobs can end.
        j.shutdown(cancel);
    })
    .await;
    if let Some(t) = janitor {
        t.abort();
    }
    jobs.shutdown(cancel);
    let joined = tokio::task::spawn_blocking(move || {
        for w in workers {
            let _ = w.join();
        }
        // The last handle on the store goes here, off the async threads.
        drop(jobs);
    })
    .await;
    if let Err(e) = joined {
        tracing::error!(error = %e, "joining the workers");
    }
    Ok(())
}

/// Serves on `addr` on a runtime of its own until SIGINT or SIGTERM (the command line's
/// `slurry serve`); `started` is told the bound address first.
pub fn serve_until_signal(
    addr: &str,
    config: ServiceConfig,
    started: impl FnOnce(SocketAddr, &ServiceConfig),
) -> Result<(), ServiceError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| ServiceError::Pool(e.to_string()))?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| ServiceError::Bind(addr.into(), e))?;
        let local = listener.local_addr().map_err(|e| ServiceError::Bind(addr.into(), e))?;
        config.check(local)?;
        started(local, &config);
        serve(listener, config, shutdown_signal()).await
    })
}

/// `slurry worker`: runs `config.workers` workers (at least one) against the job store, with no HTTP, until
/// SIGINT or SIGTERM; then stops claiming and lets running jobs end (or, with
/// `cancel_on_shutdown`, stops them cleanly). `started` is told the worker's lease name.
pub fn work_until_signal(
    config: ServiceConfig,
    started: impl FnOnce(&str, &ServiceConfig),
) -> Result<(), ServiceError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| ServiceError::Pool(e.to_string()))?;
    rt.block_on(async {
        let (jobs, _) = config.open_jobs().await?;
        let workers = jobs.start_workers(config.workers);
        started(jobs.worker_name(), &config);
        shutdown_signal().await;
        tracing::info!("stopping: no new jobs");
        jobs.shutdown(config.cancel_on_shutdown);
        tokio::task::spawn_blocking(move || {
            for w in workers {
                let _ = w.join();
            }
            drop(jobs);
        })
        .await
        .map_err(|e| ServiceError::Pool(e.to_string()))
    })
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "waiting for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "waiting for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
