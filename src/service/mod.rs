//! `slurry serve`: the HTTP job service. Scenarios are validated, queued, run by a bounded pool
//! of workers ([`jobs`]) whose state lives in SQLite ([`db`]), and their recordings served with
//! Range support ([`routes`]). `api/openapi.yaml` is the contract; `slurry submit` is its
//! client ([`client`]).
//!
//! tokio and axum live in this module only; the solver never runs on a tokio thread.

pub mod client;
pub mod db;
pub mod dto;
pub mod jobs;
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
}

/// How the service runs.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    /// Directory of the database and the job files (default `./slurry-data`).
    pub data_dir: PathBuf,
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
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            data_dir: PathBuf::from("slurry-data"),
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
    let jobs =
        jobs::Jobs::open(&config.data_dir, config.limits, config.queue_limit, config.threads)?;
    let workers = jobs.start_workers(config.workers);
    let cancel = config.cancel_on_shutdown;
    let app =
        routes::router(routes::AppState { jobs: Arc::clone(&jobs), config: Arc::new(config) });
    let j = Arc::clone(&jobs);
    let result = axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown.await;
            tracing::info!("shutting down: no new connections");
            // Stop the workers first, so event streams of running jobs can end.
            j.shutdown(cancel);
        })
        .await;
    jobs.shutdown(cancel);
    let joined = tokio::task::spawn_blocking(move || {
        for w in workers {
            let _ = w.join();
        }
    })
    .await;
    if let Err(e) = joined {
        tracing::error!(error = %e, "joining the workers");
    }
    result.map_err(|e| ServiceError::Bind("the listener".into(), e))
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
        started(local, &config);
        serve(listener, config, shutdown_signal()).await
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
