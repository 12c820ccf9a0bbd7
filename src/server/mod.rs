//! The HTTP + WebSocket service (`riccati-pnt serve`): a thin axum layer over
//! [`crate::session`] and [`crate::wire`]. It holds many sessions, takes measurement batches over
//! HTTP (JSON or NDJSON) or a WebSocket, and streams every fix to the session's subscribers.
//!
//! Entry points: [`spawn`] (in-process, any port including 0; used by tests and benchmarks) and
//! [`serve_until_signal`] (the binary: runs until SIGINT/SIGTERM). Both shut down gracefully:
//! HTTP connections drain, and every WebSocket — which axum 0.8 does not wait for once upgraded —
//! gets a Close frame (1001 "going away") and is waited for, up to `Limits::shutdown_grace`.
//!
//! Codemap:
//! - [`routes`] — the router, [`ROUTES`], the HTTP handlers, the per-request log line.
//! - [`dashboard`] — the page at `/` (assets in `dashboard/`) and the offline report.
//! - [`cors`] — which browser origins may call the API; preflights.
//! - [`gnss`] — raw observations and navigation data of GNSS sessions (HTTP and WebSocket).
//! - [`stream`] — the WebSocket task of one subscriber.
//! - [`registry`] — sessions, per-session FIFO of batches on the blocking pool, history, fan-out.
//! - [`body`] — content types, body limit, decoding with error paths (JSON and NDJSON).
//! - [`error`] — [`AppError`] and the list of error codes.
//! - [`auth`] — tokens and where a request carries them.
//! - [`limits`] — every bound, with its default and why.
//! - [`metrics`] — `GET /metrics`.
//! - The JSON envelopes around the wire objects (session created, fix pages, WebSocket
//!   messages) are [`crate::wire::service`]: `wire` is the one place that derives serde.
//!
//! The contract: `api/openapi.yaml`, `api/websocket.md`; the user's guide: `docs/service.md`.

pub mod auth;
pub mod body;
pub mod cors;
pub mod dashboard;
pub mod error;
pub mod gnss;
pub mod limits;
pub mod metrics;
pub mod registry;
pub mod routes;
pub mod stream;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

pub use cors::Cors;
pub use error::AppError;
pub use limits::Limits;
pub use routes::{ROUTES, router};

use auth::Token;
use metrics::Metrics;
use registry::Registry;

/// Shortest admin token accepted: 16 characters of a random token are ≥ 64 bits even as hex;
/// anything shorter is a password, not a token.
pub const MIN_ADMIN_TOKEN_LEN: usize = 16;

/// Environment variable the binary reads the admin token from (flags would show in `ps`).
pub const ADMIN_TOKEN_ENV: &str = "RICCATI_PNT_ADMIN_TOKEN";

/// How to run the service.
#[derive(Clone, Debug)]
pub struct Config {
    /// Address to listen on, e.g. `127.0.0.1:8080`; port 0 picks a free port.
    pub addr: String,
    /// Every bound on what requests, sessions and subscribers may cost.
    pub limits: Limits,
    /// Token that may list all sessions (`GET /v1/sessions`); `None` disables the listing.
    /// Redacted in `Debug`.
    pub admin_token: Option<Token>,
    /// Browser origins besides the service's own page that may call the API (`--cors-origin`).
    pub cors: Cors,
}

impl Default for Config {
    fn default() -> Self {
        Self { addr: "127.0.0.1:8080".into(), limits: Limits::DEFAULT, admin_token: None, cors: Cors::default() }
    }
}

/// Why the service could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// A limit or the admin token is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Other I/O failure (runtime, signal handlers, accept loop).
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The server task failed.
    #[error("server task failed: {0}")]
    Task(String),
}

/// What every handler shares; cloning is one reference count.
#[derive(Clone, Debug)]
pub struct AppState(Arc<Inner>);

#[derive(Debug)]
struct Inner {
    registry: Registry,
    limits: Limits,
    metrics: Arc<Metrics>,
    shutdown: CancellationToken,
    tracker: TaskTracker,
    next_connection: AtomicU64,
    admin_token: Option<Token>,
    cors: Cors,
}

impl AppState {
    /// State for a server with these limits; `shutdown` cancels every session's sockets.
    pub fn new(limits: Limits, admin_token: Option<Token>, shutdown: CancellationToken) -> Self {
        Self::with_cors(limits, admin_token, Cors::default(), shutdown)
    }

    /// [`Self::new`] with the origins allowed to call the API.
    pub fn with_cors(limits: Limits, admin_token: Option<Token>, cors: Cors, shutdown: CancellationToken) -> Self {
        Self(Arc::new(Inner {
            registry: Registry::default(),
            limits,
            metrics: Arc::default(),
            shutdown,
            tracker: TaskTracker::new(),
            next_connection: AtomicU64::new(1),
            admin_token,
            cors,
        }))
    }

    /// The origins allowed to call the API.
    pub fn cors(&self) -> &Cors {
        &self.0.cors
    }

    /// The sessions.
    pub fn registry(&self) -> &Registry {
        &self.0.registry
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.0.limits
    }

    /// The metrics.
    pub fn metrics(&self) -> &Arc<Metrics> {
        &self.0.metrics
    }

    /// Cancelled when the server shuts down.
    pub fn shutdown(&self) -> &CancellationToken {
        &self.0.shutdown
    }

    /// Tracks WebSocket tasks so shutdown can wait for them.
    pub fn tracker(&self) -> &TaskTracker {
        &self.0.tracker
    }

    /// A fresh id for a WebSocket connection.
    pub fn next_connection_id(&self) -> u64 {
        self.0.next_connection.fetch_add(1, Ordering::Relaxed)
    }

    /// Whether `presented` is the admin token (always false when none is configured).
    pub fn is_admin(&self, presented: Option<&str>) -> bool {
        match (&self.0.admin_token, presented) {
            (Some(token), Some(presented)) => token.matches(presented),
            _ => false,
        }
    }
}

/// A running server.
#[derive(Debug)]
pub struct Running {
    addr: SocketAddr,
    shutdown: CancellationToken,
    task: JoinHandle<Result<(), ServerError>>,
}

impl Running {
    /// The address actually bound (the real port when 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Cancelling this token shuts the server down (same as [`Self::shutdown`]).
    pub fn shutdown_token(&self) -> CancellationToken {
        self.shutdown.clone()
    }

    /// Start a graceful shutdown; [`Self::join`] waits for it to finish.
    pub fn shutdown(&self) {
        self.shutdown.cancel();
    }

    /// Wait for the server to stop (after [`Self::shutdown`] or a fatal error).
    pub async fn join(self) -> Result<(), ServerError> {
        self.task.await.map_err(|e| ServerError::Task(e.to_string()))?
    }
}

/// Bind `config.addr` and serve in the background on the current tokio runtime.
pub async fn spawn(config: Config) -> Result<Running, ServerError> {
    config.limits.validate().map_err(ServerError::Config)?;
    if let Some(token) = &config.admin_token
        && token.reveal().len() < MIN_ADMIN_TOKEN_LEN
    {
        return Err(ServerError::Config(format!("the admin token needs at least {MIN_ADMIN_TOKEN_LEN} characters")));
    }
    let listener = listen(&config.addr, config.limits.tcp_send_buffer_bytes)
        .await
        .map_err(|source| ServerError::Bind { addr: config.addr.clone(), source })?;
    let addr = listener.local_addr()?;
    let shutdown = CancellationToken::new();
    let state = AppState::with_cors(config.limits.clone(), config.admin_token, config.cors, shutdown.clone());
    let app = router(state.clone());
    let grace = config.limits.shutdown_grace;
    let signal = shutdown.clone();
    let task = tokio::spawn(async move {
        let serve = axum::serve(listener, app).with_graceful_shutdown(signal.clone().cancelled_owned());
        let mut server = tokio::spawn(async move { serve.await });
        tokio::select! {
            ended = &mut server => {
                signal.cancel();
                return ended.map_err(|e| ServerError::Task(e.to_string()))?.map_err(ServerError::Io);
            }
            () = signal.cancelled() => {}
        }
        tracing::info!("shutting down");
        // Session tokens are children of `signal`: every WebSocket task is closing already.
        match tokio::time::timeout(grace, &mut server).await {
            Ok(ended) => ended.map_err(|e| ServerError::Task(e.to_string()))?.map_err(ServerError::Io)?,
            Err(_) => {
                tracing::warn!("HTTP connections still open after the grace period; closing them");
                server.abort();
            }
        }
        state.tracker().close();
        if tokio::time::timeout(grace, state.tracker().wait()).await.is_err() {
            tracing::warn!(open = state.tracker().len(), "WebSockets still open after the grace period");
        }
        tracing::info!("stopped");
        Ok(())
    });
    tracing::info!(%addr, "listening");
    Ok(Running { addr, shutdown, task })
}

/// Bind and listen on the first address `addr` resolves to; accepted connections inherit the
/// listener's send buffer size.
async fn listen(addr: &str, send_buffer: Option<usize>) -> std::io::Result<tokio::net::TcpListener> {
    let Some(bytes) = send_buffer else { return tokio::net::TcpListener::bind(addr).await };
    let resolved = tokio::net::lookup_host(addr)
        .await?
        .next()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::AddrNotAvailable, "the address resolves to nothing"))?;
    let socket = if resolved.is_ipv4() { tokio::net::TcpSocket::new_v4()? } else { tokio::net::TcpSocket::new_v6()? };
    #[cfg(unix)]
    socket.set_reuseaddr(true)?;
    socket.set_send_buffer_size(u32::try_from(bytes).unwrap_or(u32::MAX))?;
    socket.bind(resolved)?;
    socket.listen(1024)
}

/// Run the service on a new multi-threaded runtime until SIGINT or SIGTERM, then shut down
/// gracefully. Used by `riccati-pnt serve`.
pub fn serve_until_signal(config: Config) -> Result<(), ServerError> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let grace = config.limits.shutdown_grace;
    let outcome = runtime.block_on(async move {
        let running = spawn(config).await?;
        let token = running.shutdown_token();
        tokio::select! {
            signal = shutdown_signal() => {
                signal?;
                running.shutdown();
            }
            () = token.cancelled() => {}
        }
        running.join().await
    });
    // Blocking batches still running finish within the grace period or are abandoned.
    runtime.shutdown_timeout(grace);
    outcome
}

/// SIGINT (Ctrl-C) or, on Unix, SIGTERM.
async fn shutdown_signal() -> Result<(), ServerError> {
    #[cfg(unix)]
    {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        tokio::select! {
            r = tokio::signal::ctrl_c() => r?,
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    tokio::signal::ctrl_c().await?;
    tracing::info!("signal received");
    Ok(())
}
