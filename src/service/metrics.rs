//! `GET /metrics`: the service's state and its HTTP traffic in the OpenMetrics text format
//! (which Prometheus scrapes), through the `prometheus-client` crate.
//!
//! - `slurry_jobs{status}`: jobs by status (read from the database at scrape time).
//! - `slurry_queue_depth`: jobs waiting.
//! - `slurry_running_cell_updates_per_second`: the running jobs' summed speed.
//! - `slurry_http_requests_total{route,method,status}`, `slurry_http_request_duration_seconds
//!   {route,method}` (a histogram from 1 ms to 33 s), `slurry_http_response_bytes_total{route}`
//!   (bodies with a known length: downloads, JSON; event streams are not counted).

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use std::sync::atomic::AtomicU64;

/// Labels of one request count.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RequestLabels {
    /// The route's pattern (`/v1/jobs/{id}`), `other` for unknown paths.
    pub route: &'static str,
    /// The method.
    pub method: String,
    /// The status code.
    pub status: u16,
}

/// Labels of one latency histogram.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteLabels {
    /// The route's pattern.
    pub route: &'static str,
    /// The method.
    pub method: String,
}

/// Labels of one job count.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StatusLabels {
    /// The job status.
    pub status: String,
}

fn latency_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.001, 2.0, 16))
}

/// The registry and its metrics.
pub struct Metrics {
    registry: Registry,
    requests: Family<RequestLabels, Counter>,
    latency: Family<RouteLabels, Histogram, fn() -> Histogram>,
    bytes: Family<RouteLabels, Counter>,
    jobs: Family<StatusLabels, Gauge>,
    queue: Gauge,
    speed: Gauge<f64, AtomicU64>,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    /// Registers every metric.
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("slurry");
        let requests = Family::<RequestLabels, Counter>::default();
        let latency = Family::<RouteLabels, Histogram, fn() -> Histogram>::new_with_constructor(
            latency_histogram as fn() -> Histogram,
        );
        let bytes = Family::<RouteLabels, Counter>::default();
        let jobs = Family::<StatusLabels, Gauge>::default();
        let queue = Gauge::default();
        let speed = Gauge::<f64, AtomicU64>::default();
        registry.register("http_requests", "HTTP requests answered", requests.clone());
        registry.register(
            "http_request_duration_seconds",
            "Time to answer a request's head [s]",
            latency.clone(),
        );
        registry.register(
            "http_response_bytes",
            "Bytes of response bodies of known length",
            bytes.clone(),
        );
        registry.register("jobs", "Jobs by status", jobs.clone());
        registry.register("queue_depth", "Jobs waiting to run", queue.clone());
        registry.register(
            "running_cell_updates_per_second",
            "Summed speed of the running jobs [cell updates/s]",
            speed.clone(),
        );
        Metrics { registry, requests, latency, bytes, jobs, queue, speed }
    }

    /// Counts one answered request.
    pub fn request(&self, route: &'static str, method: &str, status: u16, secs: f64, bytes: u64) {
        let method = method.to_string();
        self.requests.get_or_create(&RequestLabels { route, method: method.clone(), status }).inc();
        let rl = RouteLabels { route, method };
        self.latency.get_or_create(&rl).observe(secs);
        if bytes > 0 {
            self.bytes.get_or_create(&rl).inc_by(bytes);
        }
    }

    /// The exposition, with the job gauges set to `jobs` (status, count), `queued` and the
    /// running jobs' `speed` [cell updates/s].
    pub fn render(&self, jobs: &[(String, u64)], queued: u64, speed: f64) -> String {
        self.jobs.clear();
        for (status, n) in jobs {
            self.jobs
                .get_or_create(&StatusLabels { status: status.clone() })
                .set(i64::try_from(*n).unwrap_or(i64::MAX));
        }
        self.queue.set(i64::try_from(queued).unwrap_or(i64::MAX));
        self.speed.set(speed);
        let mut out = String::new();
        match prometheus_client::encoding::text::encode(&mut out, &self.registry) {
            Ok(()) => out,
            Err(_) => String::from("# EOF\n"),
        }
    }
}

/// The route pattern of `path` (a small label set, whatever ids are asked for).
pub fn route_of(path: &str) -> &'static str {
    let segs: Vec<&str> = path.trim_end_matches('/').split('/').skip(1).collect();
    match segs.as_slice() {
        [""] | [] => "/",
        ["dashboard.js"] => "/dashboard.js",
        ["dashboard.css"] => "/dashboard.css",
        ["favicon.svg"] => "/favicon.svg",
        ["healthz"] => "/healthz",
        ["metrics"] => "/metrics",
        ["v1", "openapi.json"] => "/v1/openapi.json",
        ["v1", "scenarios"] => "/v1/scenarios",
        ["v1", "scenarios", "validate"] => "/v1/scenarios/validate",
        ["v1", "scenarios", _] => "/v1/scenarios/{name}",
        ["v1", "jobs"] => "/v1/jobs",
        ["v1", "jobs", _] => "/v1/jobs/{id}",
        ["v1", "jobs", _, "events"] => "/v1/jobs/{id}/events",
        ["v1", "jobs", _, "results"] => "/v1/jobs/{id}/results",
        ["v1", "jobs", _, "artifacts", _] => "/v1/jobs/{id}/artifacts/{name}",
        ["v1", "sweeps"] => "/v1/sweeps",
        ["v1", "sweeps", _] => "/v1/sweeps/{id}",
        ["v1", "sweeps", _, "artifacts", _] => "/v1/sweeps/{id}/artifacts/{name}",
        _ => "other",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_are_patterns_and_requests_are_counted() {
        assert_eq!(route_of("/v1/jobs/abc/artifacts/run.mcap"), "/v1/jobs/{id}/artifacts/{name}");
        assert_eq!(route_of("/v1/jobs/"), "/v1/jobs");
        assert_eq!(route_of("/x/../etc"), "other");
        let m = Metrics::new();
        m.request("/v1/jobs", "POST", 201, 0.004, 512);
        m.request("/v1/jobs", "POST", 201, 0.002, 512);
        let text = m.render(&[("running".into(), 2)], 3, 1.5e8);
        assert!(
            text.contains(
                r#"slurry_http_requests_total{route="/v1/jobs",method="POST",status="201"} 2"#
            ),
            "{text}"
        );
        assert!(
            text.contains(
                r#"slurry_http_response_bytes_total{route="/v1/jobs",method="POST"} 1024"#
            ),
            "{text}"
        );
        assert!(text.contains(r#"slurry_jobs{status="running"} 2"#), "{text}");
        assert!(text.contains("slurry_queue_depth 3"), "{text}");
        assert!(text.contains("slurry_running_cell_updates_per_second 150000000"), "{text}");
        assert!(text.trim_end().ends_with("# EOF"));
    }
}
