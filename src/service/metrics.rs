//! Prometheus metrics of a server (`serve --metrics-addr`): calls and errors by method and code,
//! sessions and particles held, and the wall time of `Step` and `StepMany`, in the text exposition
//! format through the `prometheus` crate, served over HTTP by `axum` at `/metrics`.

use std::sync::{Arc, OnceLock};

use prometheus::{Encoder, HistogramOpts, HistogramVec, IntCounterVec, IntGauge, Opts, Registry};

use crate::session::SessionManager;

/// The metrics of one server.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    calls: IntCounterVec,
    errors: IntCounterVec,
    step_seconds: HistogramVec,
    sessions: IntGauge,
    particles: IntGauge,
    manager: OnceLock<Arc<SessionManager>>,
}

impl Metrics {
    /// Registers the metrics (`sph_cosim_calls_total`, `sph_cosim_errors_total`,
    /// `sph_cosim_step_seconds`, `sph_cosim_sessions`, `sph_cosim_fluid_particles`).
    pub fn new() -> Result<Self, prometheus::Error> {
        let registry = Registry::new();
        let calls = IntCounterVec::new(
            Opts::new("sph_cosim_calls_total", "gRPC calls answered, by method"),
            &["method"],
        )?;
        let errors = IntCounterVec::new(
            Opts::new(
                "sph_cosim_errors_total",
                "gRPC calls refused or failed, by method and status code",
            ),
            &["method", "code"],
        )?;
        let step_seconds = HistogramVec::new(
            HistogramOpts::new(
                "sph_cosim_step_seconds",
                "wall time of Step and StepMany calls in the server, s",
            )
            .buckets(prometheus::exponential_buckets(1e-4, 4.0, 10)?),
            &["method"],
        )?;
        let sessions = IntGauge::new("sph_cosim_sessions", "sessions held")?;
        let particles = IntGauge::new(
            "sph_cosim_fluid_particles",
            "fluid particles over all sessions held",
        )?;
        registry.register(Box::new(calls.clone()))?;
        registry.register(Box::new(errors.clone()))?;
        registry.register(Box::new(step_seconds.clone()))?;
        registry.register(Box::new(sessions.clone()))?;
        registry.register(Box::new(particles.clone()))?;
        Ok(Self {
            registry,
            calls,
            errors,
            step_seconds,
            sessions,
            particles,
            manager: OnceLock::new(),
        })
    }

    /// The sessions whose count and particles the gauges report (set by the server).
    pub fn watch(&self, manager: Arc<SessionManager>) {
        let _ = self.manager.set(manager);
    }

    /// Counts one call of `method`; `code` is the status code's name for a refused one.
    pub fn record(&self, method: &str, code: Option<&str>, seconds: f64) {
        self.calls.with_label_values(&[method]).inc();
        if let Some(code) = code {
            self.errors.with_label_values(&[method, code]).inc();
        }
        if matches!(method, "Step" | "StepMany") {
            self.step_seconds
                .with_label_values(&[method])
                .observe(seconds);
        }
    }

    /// The text exposition of every metric, the gauges read now.
    pub fn render(&self) -> String {
        if let Some(m) = self.manager.get() {
            self.sessions.set(m.len() as i64);
            self.particles
                .set(i64::try_from(m.total_particles()).unwrap_or(i64::MAX));
        }
        let mut out = Vec::new();
        match prometheus::TextEncoder::new().encode(&self.registry.gather(), &mut out) {
            Ok(()) => String::from_utf8_lossy(&out).into_owned(),
            Err(e) => format!("# error encoding the metrics: {e}\n"),
        }
    }
}

/// Serves `GET /metrics` on `listener` until `shutdown` completes.
pub async fn serve_metrics(
    listener: tokio::net::TcpListener,
    metrics: Arc<Metrics>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use axum::routing::get;
    let app = axum::Router::new().route(
        "/metrics",
        get(move || {
            let metrics = metrics.clone();
            async move {
                (
                    [(
                        axum::http::header::CONTENT_TYPE,
                        "text/plain; version=0.0.4; charset=utf-8",
                    )],
                    metrics.render(),
                )
            }
        }),
    );
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}
