//! The accept loop: HTTP/1.1 connections with a bounded count and two timeouts, so idle and
//! slow clients cannot hold the service's sockets (and its open-file limit) forever.
//!
//! - `header_timeout` (hyper's header-read timer): a request's head must arrive within it,
//!   and a kept-alive connection waiting for its next request is closed when it runs out, since
//!   the timer starts as soon as the connection waits for a head.
//! - `idle_timeout`: a connection that moved no byte either way for that long is dropped,
//!   whatever it was doing (a stalled body, a reader that stopped reading an event stream,
//!   whose keep-alive comments move every 15 s otherwise).
//! - `max_connections`: beyond it, no new connection is accepted until one closes (they wait
//!   in the kernel's backlog), and it is lowered below the process's open-file limit.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpListener;

/// Connection limits (`slurry serve --header-timeout-s --idle-timeout-s --max-connections`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConnLimits {
    /// Time to send a request's head, and to start the next one on a kept-alive connection
    /// (default 10 s).
    pub header_timeout: Duration,
    /// Time a connection may move no byte (default 60 s).
    pub idle_timeout: Duration,
    /// Open connections at most (default 512; lowered to the open-file limit less 64).
    pub max_connections: usize,
}

impl Default for ConnLimits {
    fn default() -> Self {
        ConnLimits {
            header_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            max_connections: 512,
        }
    }
}

/// The process's soft open-file limit (Linux `/proc/self/limits`), if known.
pub fn open_file_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = text.lines().find(|l| l.starts_with("Max open files"))?;
    line.split_whitespace().nth(3)?.parse().ok()
}

/// `max` lowered so that the connections, with 64 descriptors to spare for the database,
/// job files and the solver, stay under the open-file limit `nofile`.
pub fn effective_max_connections(max: usize, nofile: Option<u64>) -> usize {
    match nofile {
        Some(n) => max.min(n.saturating_sub(64).max(1) as usize),
        None => max,
    }
}

/// A stream that notes when it last moved a byte (milliseconds since `epoch`).
struct Tracked<S> {
    inner: S,
    epoch: Instant,
    last: Arc<AtomicU64>,
}

impl<S> Tracked<S> {
    fn touch(&self) {
        self.last.store(self.epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Tracked<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.touch();
        }
        r
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Tracked<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, data);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.touch();
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.touch();
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Serves `app` on `listener` until `shutdown` resolves; then stops accepting, lets each
/// open connection finish its request in flight (graceful shutdown of HTTP/1.1), and
/// returns once every connection has closed.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnLimits,
    shutdown: impl Future<Output = ()> + Send + 'static,
) {
    let max = effective_max_connections(limits.max_connections, open_file_limit());
    if max < limits.max_connections {
        tracing::warn!(
            max,
            asked = limits.max_connections,
            "the open-file limit lowers the connection cap"
        );
    }
    let permits = Arc::new(tokio::sync::Semaphore::new(max));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut tasks = tokio::task::JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            p = Arc::clone(&permits).acquire_owned() => match p {
                Ok(p) => p,
                Err(_) => break,
            },
            _ = &mut shutdown => break,
        };
        let (stream, _peer) = tokio::select! {
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors or a connection reset before it was accepted: wait a
                    // little and go on (the closing of other connections frees descriptors).
                    tracing::warn!(error = %e, "accepting a connection");
                    drop(permit);
                    tokio::select! {
                        _ = tokio::time::sleep(Duration::from_millis(50)) => continue,
                        _ = &mut shutdown => break,
                    }
                }
            },
            _ = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        let epoch = Instant::now();
        let last = Arc::new(AtomicU64::new(0));
        let io = TokioIo::new(Tracked { inner: stream, epoch, last: Arc::clone(&last) });
        let service = TowerToHyperService::new(app.clone());
        let mut stop = stop_rx.clone();
        while tasks.try_join_next().is_some() {}
        tasks.spawn(async move {
            let _permit = permit;
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout)
                .keep_alive(true)
                .serve_connection(io, service);
            tokio::pin!(conn);
            let tick = (limits.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(5));
            let mut stopping = *stop.borrow();
            if stopping {
                conn.as_mut().graceful_shutdown();
            }
            loop {
                tokio::select! {
                    r = conn.as_mut() => {
                        if let Err(e) = r {
                            tracing::debug!(error = %e, "connection ended");
                        }
                        return;
                    }
                    changed = stop.changed(), if !stopping => {
                        stopping = true;
                        if changed.is_ok() {
                            conn.as_mut().graceful_shutdown();
                        }
                    }
                    _ = tokio::time::sleep(tick) => {
                        let idle_ms = (epoch.elapsed().as_millis() as u64).saturating_sub(last.load(Ordering::Relaxed));
                        if idle_ms >= limits.idle_timeout.as_millis() as u64 {
                            tracing::debug!(idle_ms, "closing an idle connection");
                            return; // dropping the connection closes its socket
                        }
                    }
                }
            }
        });
    }
    drop(listener);
    let _ = stop_tx.send(true);
    while tasks.join_next().await.is_some() {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_stays_under_the_open_file_limit() {
        assert_eq!(effective_max_connections(512, None), 512);
        assert_eq!(effective_max_connections(512, Some(1024)), 512);
        assert_eq!(effective_max_connections(512, Some(256)), 192);
        assert_eq!(effective_max_connections(512, Some(10)), 1);
    }

    #[test]
    fn the_open_file_limit_is_read_on_linux() {
        if cfg!(target_os = "linux") {
            assert!(open_file_limit().is_some_and(|n| n > 0));
        }
    }
}
