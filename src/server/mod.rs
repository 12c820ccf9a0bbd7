//! The HTTP + WebSocket service (`riccati-pnt serve`): a thin axum layer over
//! [`crate::session`] and [`crate::wire`]. It holds many sessions, takes measurement batches over
//! HTTP (JSON or NDJSON) or a WebSocket, and streams every fix to the session's subscribers.
//!
//! Entry points: [`spawn`] (in-process, any port including 0; used by tests and benchmarks) and
//! [`serve_until_signal`] (the binary: runs until SIGINT/SIGTERM). At start every session the
//! [`Config::store`] keeps is rebuilt (`Registry::restore`). Shutdown keeps its word, in this
//! order: stop accepting; every batch already queued is applied (or, past
//! `Limits::shutdown_grace`, refused with `503 shutting_down`) and answered, later ones are
//! refused; HTTP connections finish their request in flight and close; then every WebSocket is
//! sent every fix committed so far, and a Close frame (1001 "going away"); the store is closed.
//!
//! Codemap:
//! - [`conn`] — the accept loop: connection cap, header-read, idle and write timeouts.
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
pub mod conn;
pub mod cors;
pub mod dashboard;
pub mod error;
pub mod gnss;
pub mod limits;
pub mod metrics;
pub mod registry;
pub mod routes;
mod snapshot;
pub mod stream;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

pub use cors::Cors;
pub use error::AppError;
pub use limits::Limits;
pub use routes::{ROUTES, router};

use crate::store::{MemoryStore, Store};
use auth::Token;
use conn::Connections;
use limits::CreateRate;
use metrics::Metrics;
use registry::Registry;

/// Shortest admin token accepted: 16 characters of a random token are ≥ 64 bits even as hex;
/// anything shorter is a password, not a token.
pub const MIN_ADMIN_TOKEN_LEN: usize = 16;

/// Environment variable the binary reads the admin token from (flags would show in `ps`).
pub const ADMIN_TOKEN_ENV: &str = "RICCATI_PNT_ADMIN_TOKEN";

/// Environment variable of the creation token: when set, `POST /v1/sessions` needs it.
pub const CREATE_TOKEN_ENV: &str = "RICCATI_PNT_CREATE_TOKEN";

/// How long shutdown waits, beyond the grace, for changes that got their session's turn before
/// the deadline to commit and broadcast (a 1000-epoch batch takes well under a second; a
/// loaded machine may take several).
const IN_FLIGHT_WAIT: Duration = Duration::from_secs(30);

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
    /// Token that creating a session needs (`Authorization: Bearer`); `None`: anyone may,
    /// within the creation rate limit.
    pub create_token: Option<Token>,
    /// Where sessions outlive the process. Default: nothing does ([`MemoryStore::discarding`]);
    /// `riccati-pnt serve` opens a `SqliteStore` in its data directory unless `--ephemeral`.
    pub store: Arc<dyn Store>,
    /// Browser origins besides the service's own page that may call the API (`--cors-origin`).
    pub cors: Cors,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            addr: "127.0.0.1:8080".into(),
            limits: Limits::DEFAULT,
            admin_token: None,
            create_token: None,
            store: Arc::new(MemoryStore::discarding()),
            cors: Cors::default(),
        }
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
    /// The store could not be opened or read.
    #[error("{0}")]
    Store(String),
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
    /// Cancelled once the HTTP connections are done: every WebSocket flushes and closes.
    sockets: CancellationToken,
    tracker: TaskTracker,
    next_connection: AtomicU64,
    admin_token: Option<Token>,
    create_token: Option<Token>,
    create_rate: CreateRate,
    connections: Arc<Connections>,
    cors: Cors,
}

impl AppState {
    /// State for a server with these limits and no store; `shutdown` starts the shutdown.
    pub fn new(limits: Limits, admin_token: Option<Token>, shutdown: CancellationToken) -> Self {
        let config = Config { limits, admin_token, ..Config::default() };
        Self::from_config(&config, shutdown)
    }

    /// [`Self::new`] with the origins allowed to call the API.
    pub fn with_cors(limits: Limits, admin_token: Option<Token>, cors: Cors, shutdown: CancellationToken) -> Self {
        let config = Config { limits, admin_token, cors, ..Config::default() };
        Self::from_config(&config, shutdown)
    }

    fn from_config(config: &Config, shutdown: CancellationToken) -> Self {
        let limits = config.limits.clone();
        Self(Arc::new(Inner {
            registry: Registry::new(Arc::clone(&config.store)),
            create_rate: CreateRate::new(limits.create_burst, limits.create_per_minute),
            connections: Connections::new(limits.max_connections),
            limits,
            metrics: Arc::default(),
            shutdown,
            sockets: CancellationToken::new(),
            tracker: TaskTracker::new(),
            next_connection: AtomicU64::new(1),
            admin_token: config.admin_token.clone(),
            create_token: config.create_token.clone(),
            cors: config.cors.clone(),
        }))
    }

    /// Cancelled when every session's WebSockets must flush and close (after the HTTP
    /// connections during shutdown); each session's own token is a child.
    pub fn sockets(&self) -> &CancellationToken {
        &self.0.sockets
    }

    /// The connections held.
    pub fn connections(&self) -> &Arc<Connections> {
        &self.0.connections
    }

    /// The creation rate limit.
    pub fn create_rate(&self) -> &CreateRate {
        &self.0.create_rate
    }

    /// Whether `presented` may create a session (always, when no creation token is set).
    pub fn may_create(&self, presented: Option<&str>) -> bool {
        match (&self.0.create_token, presented) {
            (None, _) => true,
            (Some(token), Some(presented)) => token.matches(presented),
            (Some(_), None) => false,
        }
    }

    /// Whether a creation token is configured.
    pub fn create_token_required(&self) -> bool {
        self.0.create_token.is_some()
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

/// Bind `config.addr`, rebuild the sessions the store keeps, and serve in the background on the
/// current tokio runtime.
pub async fn spawn(config: Config) -> Result<Running, ServerError> {
    config.limits.validate().map_err(ServerError::Config)?;
    for (name, token) in [("admin", &config.admin_token), ("creation", &config.create_token)] {
        if token.as_ref().is_some_and(|t| t.reveal().len() < MIN_ADMIN_TOKEN_LEN) {
            return Err(ServerError::Config(format!(
                "the {name} token needs at least {MIN_ADMIN_TOKEN_LEN} characters"
            )));
        }
    }
    let open_files = conn::raise_open_file_limit();
    let mut config = config;
    let configured = config.limits.max_connections;
    config.limits.max_connections = conn::effective_max_connections(configured, open_files);
    if config.limits.max_connections < configured {
        tracing::warn!(
            configured,
            open_files = open_files.unwrap_or(0),
            max_connections = config.limits.max_connections,
            "the connection cap is lowered to stay below the open-file limit"
        );
    }
    let listener = listen(&config.addr, config.limits.tcp_send_buffer_bytes)
        .await
        .map_err(|source| ServerError::Bind { addr: config.addr.clone(), source })?;
    let addr = listener.local_addr()?;
    let shutdown = CancellationToken::new();
    let state = AppState::from_config(&config, shutdown.clone());
    let restoring = state.clone();
    let restored =
        tokio::task::spawn_blocking(move || restoring.registry().restore(restoring.limits(), restoring.sockets()))
            .await
            .map_err(|e| ServerError::Task(e.to_string()))?
            .map_err(|e| ServerError::Store(e.to_string()))?;
    tracing::info!(
        store = %config.store.describe(),
        sessions = restored.sessions,
        epochs_replayed = restored.epochs,
        from_snapshots = restored.from_snapshots,
        failed = restored.failed,
        diverged = restored.diverged,
        elapsed_ms = restored.elapsed.as_secs_f64() * 1e3,
        "sessions restored"
    );
    let grace = config.limits.shutdown_grace;
    let connections = TaskTracker::new();
    let acceptor = conn::Acceptor {
        listener,
        app: router(state.clone()),
        limits: config.limits.clone(),
        connections: Arc::clone(state.connections()),
        metrics: Arc::clone(state.metrics()),
        shutdown: shutdown.clone(),
        tracker: connections.clone(),
    };
    let signal = shutdown.clone();
    let task = tokio::spawn(async move {
        let accepting = tokio::spawn(acceptor.run());
        let reaper = tokio::spawn(reap(state.clone()));
        signal.cancelled().await;
        tracing::info!("shutting down");
        // Queued batches are applied until the deadline, refused after it; new ones at once.
        state.registry().drain().start(Instant::now() + grace);
        let _ = accepting.await;
        reaper.abort();
        // Every connection heard the token: each finishes its request in flight and closes.
        connections.close();
        if tokio::time::timeout(grace + Duration::from_secs(1), connections.wait()).await.is_err() {
            tracing::warn!(open = connections.len(), "HTTP connections still open after the grace period");
        }
        // A change that had its turn before the deadline finishes — commits and broadcasts —
        // even when its connection is gone; wait for every one (each is bounded by the batch
        // limits), so that no committed fix misses the subscribers.
        let drain = Arc::clone(state.registry().drain());
        let limit = Instant::now() + grace + IN_FLIGHT_WAIT;
        while drain.in_flight() > 0 && Instant::now() < limit {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        if drain.in_flight() > 0 {
            tracing::warn!(in_flight = drain.in_flight(), "changes still running after the grace period");
        }
        // Every fix is committed now: the WebSockets send what they hold and close.
        state.sockets().cancel();
        state.tracker().close();
        // Each socket's flush is bounded by the send timeout; give them the grace and a margin.
        if tokio::time::timeout(grace + Duration::from_secs(2), state.tracker().wait()).await.is_err() {
            tracing::warn!(open = state.tracker().len(), "WebSockets still open after the grace period");
        }
        let store = Arc::clone(state.registry().store());
        let _ = tokio::task::spawn_blocking(move || store.close()).await;
        tracing::info!("stopped");
        Ok(())
    });
    tracing::info!(%addr, "listening");
    Ok(Running { addr, shutdown, task })
}

/// Expire idle sessions until the task is aborted.
async fn reap(state: AppState) {
    let expiry = state.limits().session_idle_expiry;
    if expiry.is_zero() {
        return;
    }
    let period = (expiry / 4).clamp(Duration::from_millis(100), Duration::from_secs(60));
    let mut ticks = tokio::time::interval(period);
    loop {
        ticks.tick().await;
        let removed = state.registry().expire(expiry).await;
        for _ in &removed {
            state.metrics().session_expired();
        }
    }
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
