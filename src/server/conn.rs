//! The accept loop and what one connection may cost, which `axum::serve` leaves open: hyper's
//! HTTP/1 connections served by hand with
//!
//! - a **connection cap** ([`Limits::max_connections`], kept below the open-file limit, whose
//!   soft value is raised to the hard one at start: [`raise_open_file_limit`]). At the cap the
//!   connection idle the longest (no request in flight, not a WebSocket) is closed to make room;
//!   when none is idle, the newcomer gets a JSON `503 too_many_connections` and is closed — the
//!   listener never stops accepting and never runs out of descriptors;
//! - a **header-read timeout** (hyper's, from the connection's first byte on, and for the first
//!   request line our own, which also bounds the URI: over [`Limits::max_uri_bytes`] a JSON
//!   `414` — hyper's own would be an empty one);
//! - an **idle timeout**: a keep-alive connection with no request for
//!   [`Limits::idle_timeout`] is closed;
//! - a **write timeout**: a write (a reply, a WebSocket frame) that the peer does not take for
//!   [`Limits::write_timeout`] fails, which closes the connection — a client that posts and never
//!   reads pins its reply only that long.
//!
//! Every connection holds a [`Slot`] (also handed to the request, so a WebSocket keeps its place
//! after the upgrade); dropping the last handle frees the place. Shutdown stops accepting and
//! asks every connection to finish its request in flight and close (hyper's graceful shutdown).

use std::collections::HashMap;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Context, Poll, ready};
use std::time::{Duration, Instant};

use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::Sleep;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::ServiceExt;

use super::limits::Limits;
use super::metrics::Metrics;
use crate::wire::{ErrorBody, ErrorCode, ErrorDetail};

/// Descriptors kept free of connections: the listener, the store's files, logs, the runtime.
pub const RESERVED_FDS: u64 = 128;

/// Raise the soft limit on open files to the hard limit (Linux, macOS); returns the soft limit
/// in force afterwards (`None` where it cannot be read).
pub fn raise_open_file_limit() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit/setrlimit only read and write the struct passed.
        if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &raw mut limit) } != 0 {
            return None;
        }
        // macOS refuses RLIM_INFINITY for the soft limit; 1 << 20 is more than any deployment
        // here needs.
        let wanted = limit.rlim_max.min(1 << 20);
        if wanted > limit.rlim_cur {
            let raised = libc::rlimit { rlim_cur: wanted, rlim_max: limit.rlim_max };
            // SAFETY: as above.
            if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raw const raised) } == 0 {
                limit.rlim_cur = wanted;
            }
        }
        Some(limit.rlim_cur)
    }
    #[cfg(not(unix))]
    None
}

/// The connection cap in force: `configured`, lowered to leave [`RESERVED_FDS`] of the open-file
/// limit free.
pub fn effective_max_connections(configured: usize, open_file_limit: Option<u64>) -> usize {
    match open_file_limit {
        Some(limit) => {
            let room = usize::try_from(limit.saturating_sub(RESERVED_FDS)).unwrap_or(usize::MAX).max(1);
            configured.min(room)
        }
        None => configured,
    }
}

/// The peer of a request (put in its extensions): what the creation rate limit counts by.
#[derive(Clone, Copy, Debug)]
pub struct PeerAddr(pub SocketAddr);

/// One open connection's bookkeeping.
#[derive(Debug)]
struct ConnState {
    /// Requests in flight (a WebSocket counts as one for its whole life).
    busy: AtomicUsize,
    /// Upgraded to a WebSocket: never idle, never evicted.
    upgraded: AtomicBool,
    /// Milliseconds since `started` of the last time it became idle.
    idle_since_ms: AtomicU64,
    started: Instant,
    /// Cancelled to close it (eviction).
    close: CancellationToken,
}

impl ConnState {
    fn now_ms(&self) -> u64 {
        u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    /// How long it has been idle, `None` while busy.
    fn idle_for(&self) -> Option<Duration> {
        if self.busy.load(Ordering::Acquire) > 0 || self.upgraded.load(Ordering::Acquire) {
            return None;
        }
        Some(Duration::from_millis(self.now_ms().saturating_sub(self.idle_since_ms.load(Ordering::Acquire))))
    }
}

/// The connections held, and the cap.
#[derive(Debug)]
pub struct Connections {
    open: Mutex<HashMap<u64, Arc<ConnState>>>,
    next: AtomicU64,
    max: usize,
    /// Told whenever a place frees up (an evicted connection closed).
    freed: tokio::sync::Notify,
}

/// What [`Connections::admit`] decided.
enum Admission {
    /// A place, free or made by evicting an idle connection.
    Admitted(Arc<Slot>),
    /// Connections evicted earlier are still closing: a place frees up shortly.
    Wait,
    /// Every connection is busy.
    Full,
}

/// A connection's place under the cap. Shared by the connection task and its requests (a
/// WebSocket task keeps it after the upgrade); the place is free once every handle is dropped.
#[derive(Debug)]
pub struct Slot {
    id: u64,
    state: Arc<ConnState>,
    table: Arc<Connections>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.table.open.lock().unwrap_or_else(PoisonError::into_inner).remove(&self.id);
        self.table.freed.notify_waiters();
    }
}

impl Slot {
    /// Mark the connection as a WebSocket: busy for good, never evicted for idleness.
    pub fn upgraded(&self) {
        self.state.upgraded.store(true, Ordering::Release);
    }

    fn begin(self: &Arc<Self>) -> Busy {
        self.state.busy.fetch_add(1, Ordering::AcqRel);
        Busy(Arc::clone(&self.state))
    }
}

/// A request in flight; its drop (the reply handed to hyper, or the request cancelled) makes the
/// connection idle again if it was the last.
struct Busy(Arc<ConnState>);

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.idle_since_ms.store(self.0.now_ms(), Ordering::Release);
        self.0.busy.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Connections {
    /// A table for at most `max` connections.
    pub fn new(max: usize) -> Arc<Self> {
        Arc::new(Self { open: Mutex::default(), next: AtomicU64::new(1), max, freed: tokio::sync::Notify::new() })
    }

    /// Connections open now.
    pub fn len(&self) -> usize {
        self.open.lock().unwrap_or_else(PoisonError::into_inner).len()
    }

    /// Whether none is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A place for a new connection: free, or made by evicting the connection idle the longest.
    fn admit(self: &Arc<Self>) -> Admission {
        let mut open = self.open.lock().unwrap_or_else(PoisonError::into_inner);
        if open.len() >= self.max {
            let closing = open.values().filter(|c| c.close.is_cancelled()).count();
            // Evictions in progress still hold their descriptors: bound how far past the cap
            // they may take us.
            if open.len() >= self.max + self.max.div_ceil(8).max(1) {
                return if closing > 0 { Admission::Wait } else { Admission::Full };
            }
            let victim = open
                .values()
                .filter(|c| !c.close.is_cancelled())
                .filter_map(|c| c.idle_for().map(|idle| (idle, c)))
                .max_by_key(|(idle, _)| *idle)
                .map(|(_, c)| Arc::clone(c));
            match victim {
                Some(victim) => victim.close.cancel(),
                None if closing > 0 => return Admission::Wait,
                None => return Admission::Full,
            }
        }
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        let started = Instant::now();
        let state = Arc::new(ConnState {
            busy: AtomicUsize::new(0),
            upgraded: AtomicBool::new(false),
            idle_since_ms: AtomicU64::new(0),
            started,
            close: CancellationToken::new(),
        });
        open.insert(id, Arc::clone(&state));
        Admission::Admitted(Arc::new(Slot { id, state, table: Arc::clone(self) }))
    }

    /// [`Self::admit`], waiting (bounded) for evicted connections to finish closing.
    async fn admit_soon(self: &Arc<Self>) -> Option<Arc<Slot>> {
        for _ in 0..20 {
            let freed = self.freed.notified();
            match self.admit() {
                Admission::Admitted(slot) => return Some(slot),
                Admission::Full => return None,
                Admission::Wait => {
                    let _ = tokio::time::timeout(Duration::from_millis(25), freed).await;
                }
            }
        }
        None
    }
}

/// What the accept loop needs.
pub struct Acceptor {
    /// The bound listener.
    pub listener: TcpListener,
    /// The application.
    pub app: Router,
    /// The limits (timeouts, cap, URI size).
    pub limits: Limits,
    /// The connection table.
    pub connections: Arc<Connections>,
    /// Counts refusals and evictions.
    pub metrics: Arc<Metrics>,
    /// Cancelled: stop accepting and ask every connection to close once idle.
    pub shutdown: CancellationToken,
    /// Every connection task, for shutdown to wait on.
    pub tracker: TaskTracker,
}

impl Acceptor {
    /// Accept until shutdown.
    pub async fn run(self) {
        let Self { listener, app, limits, connections, metrics, shutdown, tracker } = self;
        let limits = Arc::new(limits);
        loop {
            let accepted = tokio::select! {
                () = shutdown.cancelled() => break,
                accepted = listener.accept() => accepted,
            };
            let (stream, peer) = match accepted {
                Ok(pair) => pair,
                Err(error) => {
                    // EMFILE/ENFILE (the cap should prevent them) or a connection reset before
                    // accept: wait a little instead of spinning.
                    tracing::warn!(%error, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            };
            let _ = stream.set_nodelay(true);
            match connections.admit_soon().await {
                Some(slot) => {
                    let (app, limits, shutdown) = (app.clone(), Arc::clone(&limits), shutdown.clone());
                    tracker.spawn(serve(stream, peer, slot, app, limits, shutdown));
                }
                None => {
                    metrics.connection_refused();
                    tracker.spawn(refuse(
                        stream,
                        503,
                        ErrorCode::TooManyConnections,
                        "the server holds its maximum of connections, every one busy; retry shortly",
                        None,
                    ));
                }
            }
        }
        tracing::debug!("stopped accepting");
    }
}

/// A JSON error written straight to the socket, then closed. What the client sent first is
/// read (briefly, boundedly), so that it sees an answer to its request rather than a reply to
/// nothing.
async fn refuse(mut stream: TcpStream, status: u16, code: ErrorCode, message: &str, path: Option<&str>) {
    let mut head = [0u8; 8192];
    let _ = tokio::time::timeout(Duration::from_millis(200), stream.read(&mut head)).await;
    let mut details = serde_json::Map::new();
    if let Some(path) = path {
        details.insert("path".into(), path.into());
    }
    let body =
        ErrorBody { error: ErrorDetail { code, message: message.into(), details: serde_json::Value::Object(details) } };
    let body = serde_json::to_string(&body).unwrap_or_default();
    let reason = match status {
        414 => "URI Too Long",
        _ => "Service Unavailable",
    };
    let response = format!(
        "HTTP/1.1 {status} {reason}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let write = async {
        stream.write_all(response.as_bytes()).await?;
        stream.shutdown().await
    };
    let _ = tokio::time::timeout(Duration::from_secs(2), write).await;
}

/// Read the first request line (bounded in size and time); `Ok(None)`: the peer went away or
/// stayed silent.
async fn first_line(stream: &mut TcpStream, limits: &Limits) -> io::Result<Option<Result<Vec<u8>, Vec<u8>>>> {
    let mut prefix = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + limits.header_read_timeout;
    loop {
        let n = match tokio::time::timeout_at(deadline, stream.read(&mut chunk)).await {
            Ok(read) => read?,
            Err(_) => return Ok(None),
        };
        if n == 0 {
            return Ok(None);
        }
        prefix.extend_from_slice(&chunk[..n]);
        if prefix.windows(2).any(|w| w == b"\r\n") || prefix.contains(&b'\n') {
            return Ok(Some(Ok(prefix)));
        }
        // Request line: method, space, URI, space, version.
        if prefix.len() > limits.max_uri_bytes + 32 {
            return Ok(Some(Err(prefix)));
        }
    }
}

/// Serve one connection until it closes, is evicted, idles out, or the server shuts down.
async fn serve(
    mut stream: TcpStream,
    peer: SocketAddr,
    slot: Arc<Slot>,
    app: Router,
    limits: Arc<Limits>,
    shutdown: CancellationToken,
) {
    // Idle until the first byte, like between requests.
    slot.state.idle_since_ms.store(slot.state.now_ms(), Ordering::Release);
    let prefix = tokio::select! {
        line = first_line(&mut stream, &limits) => line,
        () = slot.state.close.cancelled() => return,
        () = shutdown.cancelled() => return,
    };
    let prefix = match prefix {
        Ok(Some(Ok(prefix))) => prefix,
        Ok(Some(Err(_))) => {
            let message = format!("the request line exceeds {} bytes (the URI is too long)", limits.max_uri_bytes);
            refuse(stream, 414, ErrorCode::UriTooLong, &message, Some("uri")).await;
            return;
        }
        Ok(None) | Err(_) => return,
    };
    let io = TokioIo::new(Timed::new(Rewind::new(prefix, stream), limits.write_timeout));
    let service_slot = Arc::clone(&slot);
    let service = hyper::service::service_fn(move |mut request: hyper::Request<Incoming>| {
        let busy = service_slot.begin();
        request.extensions_mut().insert(Arc::clone(&service_slot));
        request.extensions_mut().insert(PeerAddr(peer));
        let app = app.clone();
        async move {
            let response = app.oneshot(request.map(axum::body::Body::new)).await;
            drop(busy);
            response
        }
    });
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder.timer(TokioTimer::new()).header_read_timeout(limits.header_read_timeout).keep_alive(true);
    let connection = builder.serve_connection(io, service).with_upgrades();
    tokio::pin!(connection);
    let tick = (limits.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(5));
    let mut idle_check = tokio::time::interval(tick);
    let mut closing = false;
    loop {
        tokio::select! {
            ended = connection.as_mut() => {
                if let Err(error) = ended {
                    tracing::debug!(%error, "connection ended");
                }
                break;
            }
            () = slot.state.close.cancelled(), if !closing => {
                closing = true;
                connection.as_mut().graceful_shutdown();
            }
            () = shutdown.cancelled(), if !closing => {
                closing = true;
                connection.as_mut().graceful_shutdown();
            }
            _ = idle_check.tick(), if !closing => {
                if slot.state.idle_for().is_some_and(|idle| idle >= limits.idle_timeout) {
                    closing = true;
                    connection.as_mut().graceful_shutdown();
                }
            }
        }
    }
}

/// A stream that first yields bytes already read from it.
struct Rewind<T> {
    prefix: Vec<u8>,
    at: usize,
    inner: T,
}

impl<T> Rewind<T> {
    fn new(prefix: Vec<u8>, inner: T) -> Self {
        Self { prefix, at: 0, inner }
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Rewind<T> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        if self.at < self.prefix.len() {
            let n = (self.prefix.len() - self.at).min(buf.remaining());
            let at = self.at;
            buf.put_slice(&self.prefix[at..at + n]);
            self.at += n;
            if self.at == self.prefix.len() {
                self.prefix = Vec::new();
                self.at = 0;
            }
            return Poll::Ready(Ok(()));
        }
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Rewind<T> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// A stream whose writes fail with `TimedOut` once the peer has taken nothing for `timeout`.
struct Timed<T> {
    inner: T,
    timeout: Duration,
    /// Armed when a write first waits; disarmed when it progresses.
    deadline: Option<Pin<Box<Sleep>>>,
}

impl<T> Timed<T> {
    fn new(inner: T, timeout: Duration) -> Self {
        Self { inner, timeout, deadline: None }
    }

    /// `Pending` from the inner stream: wait, unless the deadline has passed.
    fn waiting<R>(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<R>> {
        let timeout = self.timeout;
        let deadline = self.deadline.get_or_insert_with(|| Box::pin(tokio::time::sleep(timeout)));
        ready!(deadline.as_mut().poll(cx));
        Poll::Ready(Err(io::Error::new(io::ErrorKind::TimedOut, "write timed out: the peer reads nothing")))
    }

    fn progressed<R>(&mut self, outcome: io::Result<R>) -> Poll<io::Result<R>> {
        self.deadline = None;
        Poll::Ready(outcome)
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Timed<T> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Timed<T> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        match Pin::new(&mut self.inner).poll_write(cx, buf) {
            Poll::Ready(outcome) => self.progressed(outcome),
            Poll::Pending => self.waiting(cx),
        }
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match Pin::new(&mut self.inner).poll_flush(cx) {
            Poll::Ready(outcome) => self.progressed(outcome),
            Poll::Pending => self.waiting(cx),
        }
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match Pin::new(&mut self.inner).poll_shutdown(cx) {
            Poll::Ready(outcome) => self.progressed(outcome),
            Poll::Pending => self.waiting(cx),
        }
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        match Pin::new(&mut self.inner).poll_write_vectored(cx, bufs) {
            Poll::Ready(outcome) => self.progressed(outcome),
            Poll::Pending => self.waiting(cx),
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_leaves_descriptors_free() {
        assert_eq!(effective_max_connections(4096, Some(1024)), 1024 - RESERVED_FDS as usize);
        assert_eq!(effective_max_connections(100, Some(1 << 20)), 100);
        assert_eq!(effective_max_connections(100, None), 100);
        assert_eq!(effective_max_connections(100, Some(10)), 1);
        assert!(raise_open_file_limit().is_none_or(|n| n > 0));
    }

    fn admitted(admission: Admission) -> Option<Arc<Slot>> {
        match admission {
            Admission::Admitted(slot) => Some(slot),
            Admission::Wait | Admission::Full => None,
        }
    }

    #[test]
    fn at_the_cap_the_longest_idle_connection_makes_room() {
        let table = Connections::new(2);
        let a = admitted(table.admit()).unwrap();
        let b = admitted(table.admit()).unwrap();
        let _busy = b.begin();
        let c = admitted(table.admit()).expect("a was idle: evicted");
        assert!(a.state.close.is_cancelled() && !b.state.close.is_cancelled());
        assert!(matches!(table.admit(), Admission::Wait), "a is still closing");
        let _c_busy = c.begin();
        drop(a);
        // b and c busy, a gone: no room, nothing to evict.
        assert_eq!(table.len(), 2);
        assert!(matches!(table.admit(), Admission::Full), "every connection busy");
        b.upgraded();
        drop(_busy);
        assert!(matches!(table.admit(), Admission::Full), "a WebSocket is never idle");
    }
}
