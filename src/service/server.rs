//! The server loop: CoSimulation + grpc.health.v1 + reflection on one listener, token auth on every
//! call, request-size and session limits, idle-session expiry, graceful shutdown.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tokio_stream::StreamExt;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Server;

use super::auth::TokenAuth;
use super::cosim::CoSimService;
use super::proto::co_simulation_server::CoSimulationServer;
use super::proto::FILE_DESCRIPTOR_SET;
use super::status::contract_status_codes;
use crate::session::{Limits, SessionManager};

/// Everything `serve` needs besides the listener.
#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// Session limits.
    pub limits: Limits,
    /// Largest request message accepted (larger: RESOURCE_EXHAUSTED); also sizes field chunks.
    pub max_request_bytes: usize,
    /// Authentication.
    pub auth: TokenAuth,
    /// Log each session's init, import, DISCARD and end on stderr (off for the soak's thousands).
    pub log_sessions: bool,
    /// Count calls, errors, sessions, particles and step times here (`serve --metrics-addr`).
    pub metrics: Option<Arc<super::metrics::Metrics>>,
    /// Serve TLS (rustls) with this certificate chain and private key, PEM (`serve --tls-cert
    /// FILE --tls-key FILE`); plaintext when absent.
    pub tls: Option<TlsIdentity>,
}

/// A server's TLS certificate chain and private key, PEM.
#[derive(Clone)]
pub struct TlsIdentity {
    /// The certificate chain, PEM.
    pub cert_pem: Vec<u8>,
    /// The private key, PEM.
    pub key_pem: Vec<u8>,
}

impl TlsIdentity {
    /// Reads the PEM files and checks that they make a TLS server configuration (the message
    /// says what is wrong: no certificate, no key, a key that does not parse).
    pub fn from_files(cert: &std::path::Path, key: &std::path::Path) -> Result<Self, String> {
        let read = |p: &std::path::Path| {
            std::fs::read(p).map_err(|e| format!("reading {}: {e}", p.display()))
        };
        let identity = Self {
            cert_pem: read(cert)?,
            key_pem: read(key)?,
        };
        Server::builder()
            .tls_config(tonic::transport::ServerTlsConfig::new().identity(
                tonic::transport::Identity::from_pem(&identity.cert_pem, &identity.key_pem),
            ))
            .map_err(|e| {
                let why = std::error::Error::source(&e)
                    .map(|s| s.to_string())
                    .unwrap_or_default();
                format!(
                    "{} and {} do not make a TLS identity: {e} {why}",
                    cert.display(),
                    key.display()
                )
            })?;
        Ok(identity)
    }
}

impl std::fmt::Debug for TlsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The key stays out of logs.
        write!(
            f,
            "TlsIdentity {{ cert: {} bytes, key: hidden }}",
            self.cert_pem.len()
        )
    }
}

impl Default for ServerOptions {
    fn default() -> Self {
        Self {
            limits: Limits::default(),
            max_request_bytes: 256 << 20,
            auth: TokenAuth::default(),
            log_sessions: true,
            metrics: None,
            tls: None,
        }
    }
}

/// Largest response message (an exported state of a large session can be big; clients choose
/// what they accept).
const MAX_RESPONSE_BYTES: usize = 2 << 30;

/// Serves on `listener` until `shutdown` completes, then stops accepting calls and lets the calls in
/// flight finish.
pub async fn serve(
    listener: TcpListener,
    options: ServerOptions,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let manager = Arc::new(SessionManager::new(options.limits.clone()));
    let mut service = CoSimService::new(manager.clone(), options.max_request_bytes)
        .with_session_log(options.log_sessions);
    if let Some(m) = &options.metrics {
        service = service.with_metrics(m.clone());
    }

    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<CoSimulationServer<CoSimService>>()
        .await;
    let stop_steps = service.shutdown_flag();
    let shutdown = async move {
        shutdown.await;
        // Health checks see NOT_SERVING while the server drains, and steps in flight stop at their
        // next sub-step (undone, CANCELLED) so that shutdown is prompt.
        health_reporter
            .set_not_serving::<CoSimulationServer<CoSimService>>()
            .await;
        health_reporter
            .set_service_status("", tonic_health::ServingStatus::NotServing)
            .await;
        stop_steps.store(true, std::sync::atomic::Ordering::Relaxed);
    };
    // Reflection in both protocol versions: v1, and v1alpha for the clients that still speak only
    // it (grpcurl 1.8, the one pip installs, and many health-check tools).
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_v1 = reflection().build_v1();
    let reflection_v1alpha = reflection().build_v1alpha();

    let expiry = tokio::spawn(expire_idle_sessions(manager.clone()));
    let trim = tokio::spawn(release_freed_memory());

    let auth = options.auth.clone();
    let check = move |req| auth.check(req);
    let cosim = CoSimulationServer::new(service)
        .max_decoding_message_size(options.max_request_bytes)
        .max_encoding_message_size(MAX_RESPONSE_BYTES);
    let mut builder = Server::builder();
    if let Some(tls) = &options.tls {
        let identity = tonic::transport::Identity::from_pem(&tls.cert_pem, &tls.key_pem);
        builder =
            builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))?;
    }
    let mut router = builder
        .layer(tower::util::MapResponseLayer::new(contract_status_codes))
        .add_service(InterceptedService::new(cosim, check.clone()))
        .add_service(InterceptedService::new(health, check.clone()));
    match reflection_v1 {
        Ok(r) => router = router.add_service(InterceptedService::new(r, check.clone())),
        Err(e) => tracing::warn!("server reflection v1 is off: {e}"),
    }
    match reflection_v1alpha {
        Ok(r) => router = router.add_service(InterceptedService::new(r, check)),
        Err(e) => tracing::warn!("server reflection v1alpha is off: {e}"),
    }
    // Small request/response pairs: without TCP_NODELAY, Nagle's algorithm can hold a reply back.
    let incoming = TcpListenerStream::new(listener).map(|conn| {
        conn.inspect(|stream| {
            let _ = stream.set_nodelay(true);
        })
    });
    let result = router
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await;
    expiry.abort();
    trim.abort();
    result
}

/// How often the server gives the pages of freed sessions back to the operating system.
const TRIM_PERIOD: Duration = Duration::from_secs(2);

/// Every [`TRIM_PERIOD`], gives the heap's free pages back to the operating system
/// (glibc's `malloc_trim`). Sessions come and go with megabytes each, allocated on whichever
/// thread served their calls; glibc keeps what they free in its per-thread arenas, so the
/// resident memory of a busy server climbed to three times the heap it held (a 3-minute soak with
/// 32 sessions: heap 28–36 MiB throughout, resident 48 → 97 MiB). Elsewhere a no-op.
async fn release_freed_memory() {
    let mut tick = tokio::time::interval(TRIM_PERIOD);
    loop {
        tick.tick().await;
        trim_heap();
    }
}

/// glibc's `malloc_trim(0)`: returns the free pages of every arena to the system.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn trim_heap() {
    // SAFETY: malloc_trim takes no pointers and only releases memory malloc holds free.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Sets glibc's allocator up for a long-running server, once at its start (before its threads):
/// two arenas instead of up to eight per core, and a fixed mmap threshold of 128 KiB, so that
/// large buffers are always mapped and unmapped whole rather than, after glibc's dynamic
/// threshold has risen, carved from the arenas and left there as fragments. Measured with
/// `stress --soak` (32 sessions, the heap level at 30 MiB throughout): resident memory beyond the
/// heap grew from 20 to 30 MiB over 10 minutes with the defaults and the trimming, and its level
/// rose 1.9 % over 4 minutes with these settings (docs/stability.md). The solver's step loops do
/// not allocate, so two arenas cost no contention there. Elsewhere a no-op.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn tune_allocator_for_serving() {
    // SAFETY: mallopt only changes malloc's tunables; it takes no pointers.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

/// Without glibc there is nothing to tune.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn tune_allocator_for_serving() {}

/// Without glibc there is nothing to trim.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn trim_heap() {}

/// Every few seconds, terminates sessions idle longer than the limit.
async fn expire_idle_sessions(manager: Arc<SessionManager>) {
    let idle = manager.limits().idle_timeout;
    let period = (idle / 4).clamp(Duration::from_millis(50), Duration::from_secs(10));
    let mut tick = tokio::time::interval(period);
    loop {
        tick.tick().await;
        for id in manager.expire_idle(Instant::now()) {
            tracing::info!(session = %id, idle_s = idle.as_secs_f64(), "expired");
        }
    }
}

/// A future that completes on SIGINT or SIGTERM (Unix), or Ctrl-C elsewhere. The Unix handlers
/// are registered when this is called, not when the future is first polled, so a signal that
/// arrives between `LISTENING` and the server's first poll still shuts it down gracefully rather
/// than killing it (call it inside the runtime, before announcing the address).
pub fn shutdown_signal() -> impl Future<Output = ()> + Send {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let term = signal(SignalKind::terminate());
        let interrupt = signal(SignalKind::interrupt());
        async move {
            match (term, interrupt) {
                (Ok(mut t), Ok(mut i)) => {
                    tokio::select! {
                        _ = t.recv() => {}
                        _ = i.recv() => {}
                    }
                }
                (Ok(mut t), Err(_)) => {
                    t.recv().await;
                }
                (Err(_), Ok(mut i)) => {
                    i.recv().await;
                }
                (Err(_), Err(_)) => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}
