//! The service's limits: every bound on what one request, one session or one subscriber may
//! cost, as a named default with the reason for its size. `riccati-pnt serve` exposes each as a
//! flag; `api/openapi.yaml` documents them.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

/// A request body larger than this is refused with `413 body_too_large`; also the largest
/// WebSocket message. 16 MiB holds a full batch of [`DEFAULT_MAX_EPOCHS_PER_BATCH`] epochs even
/// with a hundred satellites each (≈ 10 KB per epoch), while keeping one request's buffer far
/// below the machine's memory.
pub const DEFAULT_MAX_BODY_BYTES: usize = 16 * 1024 * 1024;

/// A batch with more epochs than this is refused with `413 batch_too_large`. It bounds the CPU
/// time one request holds a session for (a few hundred milliseconds at 1000 GNSS epochs), the
/// size of its reply (≈ 3 MB), and it is below [`DEFAULT_STREAM_CAPACITY`], so one batch never
/// makes a subscriber that keeps up lag. Replaying a day of data takes a loop of posts.
pub const DEFAULT_MAX_EPOCHS_PER_BATCH: usize = 1000;

/// An epoch with more satellites than this is refused with `413 batch_too_large`. All GNSS
/// constellations together have about 130 satellites in orbit, so 256 never hurts real data while
/// bounding the per-epoch cost (O(l·N²) plus the uniqueness test's O(l·n²)).
pub const DEFAULT_MAX_SATELLITES_PER_EPOCH: usize = 256;

/// Fixes kept per session for `GET .../fixes` (a ring: the oldest is dropped first). 2048 fixes
/// are 34 minutes at 1 Hz — enough for a client that lost its socket to catch up — and twice
/// [`DEFAULT_STREAM_CAPACITY`], so the fixes a lagging subscriber missed are still here when it
/// is told. A GNSS fix with a dozen satellites and its diagnostics is ≈ 3–4 KB of JSON, so a busy
/// session holds at most ≈ 8 MB.
pub const DEFAULT_HISTORY_LEN: usize = 2048;

/// Fixes queued per session for its WebSocket subscribers (one ring shared by all of them, holding
/// handles to the same bytes as the history; tokio rounds it up to a power of two). A subscriber
/// further behind than this is told it `lagged`, how many fixes it missed and where to resync
/// from, so a slow reader never makes the server buffer more. At least
/// [`DEFAULT_MAX_EPOCHS_PER_BATCH`], so a whole batch fits.
pub const DEFAULT_STREAM_CAPACITY: usize = 1024;

/// Sessions held at once; creating one more answers `503 too_many_sessions`. A fresh session
/// costs a few kilobytes and a busy one up to its history (≈ 8 MB), so 1000 sessions stay within
/// ≈ 8 GB even if all are busy. Raise it with `--max-sessions` on a bigger machine.
pub const DEFAULT_MAX_SESSIONS: usize = 1000;

/// Most fixes one `GET .../fixes` returns (and the default `limit`): ≈ 4 MB of JSON.
pub const DEFAULT_MAX_FIXES_PER_PAGE: usize = 1000;

/// A WebSocket send that does not complete within this closes the socket: a peer that reads
/// nothing for this long is gone or stuck, and keeping its socket would pin its buffers forever.
pub const DEFAULT_WS_SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// Kernel send buffer of each accepted connection: `None` keeps the kernel's autotuning (on
/// Linux up to `net.ipv4.tcp_wmem`'s maximum, 4 MiB by default, per connection). Setting it bounds
/// what a client that stops reading can make the kernel hold for it.
pub const DEFAULT_TCP_SEND_BUFFER_BYTES: Option<usize> = None;

/// How long shutdown waits for WebSocket tasks to close after the Close frames are sent.
pub const DEFAULT_SHUTDOWN_GRACE: Duration = Duration::from_secs(5);

/// A client has this long to send a request's headers from its first byte (and the first
/// request's from the connection's start); a silent or trickling connection is closed. Real
/// clients send headers in one packet: 10 s allows for a very slow link.
pub const DEFAULT_HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);

/// A request body must arrive within this (`408 request_timeout`): 16 MiB at 4 Mbit/s takes 34 s;
/// a trickled body would otherwise hold its connection and buffer forever.
pub const DEFAULT_BODY_READ_TIMEOUT: Duration = Duration::from_secs(60);

/// A keep-alive connection with no request for this long is closed (clients reconnect freely;
/// an idle connection is a descriptor and a task held for nothing).
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);

/// A write the peer takes nothing of for this long fails and closes the connection: what bounds
/// the memory a client that posts and never reads can pin (its reply, ≤ 4 MB).
pub const DEFAULT_WRITE_TIMEOUT: Duration = Duration::from_secs(30);

/// Connections held at once (HTTP and WebSocket), lowered at start to leave
/// `server::conn::RESERVED_FDS` of the open-file limit free. At the cap the longest-idle
/// connection makes room; with none idle a newcomer gets `503 too_many_connections`. Each costs
/// a descriptor, a task and hyper's buffers (≈ 10–20 KB idle).
pub const DEFAULT_MAX_CONNECTIONS: usize = 4096;

/// Longest request line accepted (method, URI, version): a session id is 16 characters, the
/// longest query a few dozen; over it a JSON `414 uri_too_long`.
pub const DEFAULT_MAX_URI_BYTES: usize = 8192;

/// Bytes of fix JSON kept per session for `GET .../fixes`, besides [`DEFAULT_HISTORY_LEN`]: the
/// oldest fixes go first when either is reached. 2048 GNSS fixes are ≈ 8 MB; fixes bloated by
/// many or long ids hit this bound instead of growing the history.
pub const DEFAULT_HISTORY_MAX_BYTES: usize = 8 * 1024 * 1024;

/// Bytes of epoch JSON a session's log may hold (what a restart replays): beyond it batches are
/// refused with `507 quota_exceeded` until `POST .../reset` starts a new log. 256 MiB is about
/// 170 000 GNSS epochs — two days at 1 Hz — and ≈ 7 s of replay at start.
pub const DEFAULT_MAX_SESSION_LOG_BYTES: usize = 256 * 1024 * 1024;

/// A session with no batch, no reset and no subscriber for this long is deleted (`0`: never).
/// One day: a receiver that stops for longer starts a new session.
pub const DEFAULT_SESSION_IDLE_EXPIRY: Duration = Duration::from_secs(24 * 3600);

/// Sessions one client address may create in a burst, and per minute after it (`0`: no limit).
/// A receiver creates one session per run; ten at once and one more every six seconds is far
/// beyond any honest client and keeps a loop from filling `--max-sessions` in a second.
pub const DEFAULT_CREATE_BURST: u32 = 10;
/// See [`DEFAULT_CREATE_BURST`].
pub const DEFAULT_CREATE_PER_MINUTE: u32 = 10;

/// A session's snapshot is written once this many epochs were applied since its last one, so a
/// restart replays at most about this many epochs per session (`0`: never; every restart
/// replays each session's whole log since its last reset). A snapshot is ~10 KiB for an epochs
/// session and grows with a GNSS session's navigation data; at 1 Hz this is one every ~17 min.
pub const DEFAULT_SNAPSHOT_EVERY_EPOCHS: u64 = 1000;

/// Idempotency keys remembered per session (the newest; a retry comes within seconds).
pub const IDEMPOTENCY_KEYS_PER_SESSION: usize = 256;

/// Longest `Idempotency-Key` (visible ASCII).
pub const MAX_IDEMPOTENCY_KEY_BYTES: usize = 255;

/// Bodies larger than this are decoded on the blocking pool rather than on an async worker: a
/// 16 MiB batch takes tens of milliseconds to parse, which would stall every other request on
/// that worker thread; small ones are cheaper to parse than to hand over.
pub const DECODE_INLINE_MAX_BYTES: usize = 64 * 1024;

/// Batches of at most this many epochs, with at most [`APPLY_INLINE_MAX_SATELLITES`] satellites
/// in all, on the in-memory store, are applied on the async worker rather than the blocking
/// pool: the hand-over to a blocking thread and back costs more in wake-ups than such a batch's
/// work (`benches/server_load.rs`, `post_parallel/8x10`: +27% epochs/s). An epoch costs mostly
/// per epoch (both stages, the fix and its JSON: ~15–20 µs) and ~1 µs a satellite, so both
/// bounds hold a worker for a fraction of a millisecond (10 epochs of 12 satellites ≈ 0.2 ms
/// on this project's 2-core machine). Larger batches, and every batch of a durable store (its
/// commit waits for the disk), go to the pool.
pub const APPLY_INLINE_MAX_EPOCHS: usize = 10;

/// See [`APPLY_INLINE_MAX_EPOCHS`].
pub const APPLY_INLINE_MAX_SATELLITES: usize = 128;

// One batch fits the stream ring; the ring's fixes are all in the history.
const _: () = assert!(DEFAULT_MAX_EPOCHS_PER_BATCH <= DEFAULT_STREAM_CAPACITY);
const _: () = assert!(DEFAULT_STREAM_CAPACITY <= DEFAULT_HISTORY_LEN);

/// The service's limits. Construct with [`Limits::DEFAULT`] and override fields.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// See [`DEFAULT_MAX_BODY_BYTES`]; also the largest WebSocket message accepted.
    pub max_body_bytes: usize,
    /// See [`DEFAULT_MAX_EPOCHS_PER_BATCH`].
    pub max_epochs_per_batch: usize,
    /// See [`DEFAULT_MAX_SATELLITES_PER_EPOCH`]; also bounds a uniqueness query.
    pub max_satellites_per_epoch: usize,
    /// See [`DEFAULT_HISTORY_LEN`].
    pub history_len: usize,
    /// See [`DEFAULT_STREAM_CAPACITY`].
    pub stream_capacity: usize,
    /// See [`DEFAULT_MAX_SESSIONS`].
    pub max_sessions: usize,
    /// See [`DEFAULT_MAX_FIXES_PER_PAGE`].
    pub max_fixes_per_page: usize,
    /// See [`DEFAULT_WS_SEND_TIMEOUT`].
    pub ws_send_timeout: Duration,
    /// See [`DEFAULT_SHUTDOWN_GRACE`].
    pub shutdown_grace: Duration,
    /// See [`DEFAULT_TCP_SEND_BUFFER_BYTES`].
    pub tcp_send_buffer_bytes: Option<usize>,
    /// See [`DEFAULT_HEADER_READ_TIMEOUT`].
    pub header_read_timeout: Duration,
    /// See [`DEFAULT_BODY_READ_TIMEOUT`].
    pub body_read_timeout: Duration,
    /// See [`DEFAULT_IDLE_TIMEOUT`].
    pub idle_timeout: Duration,
    /// See [`DEFAULT_WRITE_TIMEOUT`].
    pub write_timeout: Duration,
    /// See [`DEFAULT_MAX_CONNECTIONS`].
    pub max_connections: usize,
    /// See [`DEFAULT_MAX_URI_BYTES`].
    pub max_uri_bytes: usize,
    /// See [`DEFAULT_HISTORY_MAX_BYTES`].
    pub history_max_bytes: usize,
    /// See [`DEFAULT_MAX_SESSION_LOG_BYTES`].
    pub max_session_log_bytes: usize,
    /// See [`DEFAULT_SESSION_IDLE_EXPIRY`]; zero: sessions never expire.
    pub session_idle_expiry: Duration,
    /// See [`DEFAULT_CREATE_BURST`]; zero: no rate limit.
    pub create_burst: u32,
    /// See [`DEFAULT_CREATE_PER_MINUTE`].
    pub create_per_minute: u32,
    /// `GET /metrics` needs the admin token (default: open, like `/healthz`).
    pub metrics_admin_only: bool,
    /// See [`DEFAULT_SNAPSHOT_EVERY_EPOCHS`].
    pub snapshot_every_epochs: u64,
}

impl Limits {
    /// The documented defaults.
    pub const DEFAULT: Self = Self {
        max_body_bytes: DEFAULT_MAX_BODY_BYTES,
        max_epochs_per_batch: DEFAULT_MAX_EPOCHS_PER_BATCH,
        max_satellites_per_epoch: DEFAULT_MAX_SATELLITES_PER_EPOCH,
        history_len: DEFAULT_HISTORY_LEN,
        stream_capacity: DEFAULT_STREAM_CAPACITY,
        max_sessions: DEFAULT_MAX_SESSIONS,
        max_fixes_per_page: DEFAULT_MAX_FIXES_PER_PAGE,
        ws_send_timeout: DEFAULT_WS_SEND_TIMEOUT,
        shutdown_grace: DEFAULT_SHUTDOWN_GRACE,
        tcp_send_buffer_bytes: DEFAULT_TCP_SEND_BUFFER_BYTES,
        header_read_timeout: DEFAULT_HEADER_READ_TIMEOUT,
        body_read_timeout: DEFAULT_BODY_READ_TIMEOUT,
        idle_timeout: DEFAULT_IDLE_TIMEOUT,
        write_timeout: DEFAULT_WRITE_TIMEOUT,
        max_connections: DEFAULT_MAX_CONNECTIONS,
        max_uri_bytes: DEFAULT_MAX_URI_BYTES,
        history_max_bytes: DEFAULT_HISTORY_MAX_BYTES,
        max_session_log_bytes: DEFAULT_MAX_SESSION_LOG_BYTES,
        session_idle_expiry: DEFAULT_SESSION_IDLE_EXPIRY,
        create_burst: DEFAULT_CREATE_BURST,
        create_per_minute: DEFAULT_CREATE_PER_MINUTE,
        metrics_admin_only: false,
        snapshot_every_epochs: DEFAULT_SNAPSHOT_EVERY_EPOCHS,
    };

    /// Zero capacities would make the service refuse everything (or panic in `broadcast`);
    /// refuse them at start-up instead.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("max_body_bytes", self.max_body_bytes),
            ("max_epochs_per_batch", self.max_epochs_per_batch),
            ("max_satellites_per_epoch", self.max_satellites_per_epoch),
            ("history_len", self.history_len),
            ("stream_capacity", self.stream_capacity),
            ("max_sessions", self.max_sessions),
            ("max_fixes_per_page", self.max_fixes_per_page),
            ("max_connections", self.max_connections),
            ("max_uri_bytes", self.max_uri_bytes),
            ("history_max_bytes", self.history_max_bytes),
            ("max_session_log_bytes", self.max_session_log_bytes),
        ];
        for (name, value) in positive {
            if value == 0 {
                return Err(format!("limit {name} must be at least 1"));
            }
        }
        // tokio's broadcast panics above usize::MAX / 2; anything near that is a typo anyway.
        if self.stream_capacity > 1 << 20 {
            return Err("limit stream_capacity must be at most 1048576".into());
        }
        // The ring holds handles to the newest fixes; when they are also in the history, the
        // ring costs no memory of its own and a lagging subscriber can fetch what it missed.
        if self.stream_capacity > self.history_len {
            return Err("limit stream_capacity must not exceed history_len".into());
        }
        if let Some(bytes) = self.tcp_send_buffer_bytes
            && !(4096..=1 << 30).contains(&bytes)
        {
            return Err("limit tcp_send_buffer_bytes must be between 4096 and 1073741824".into());
        }
        for (name, timeout) in [
            ("ws_send_timeout", self.ws_send_timeout),
            ("header_read_timeout", self.header_read_timeout),
            ("body_read_timeout", self.body_read_timeout),
            ("idle_timeout", self.idle_timeout),
            ("write_timeout", self.write_timeout),
        ] {
            if timeout.is_zero() {
                return Err(format!("{name} must be positive"));
            }
        }
        if self.create_burst > 0 && self.create_per_minute == 0 {
            return Err("create_per_minute must be at least 1 when create_burst is set (0 burst: no limit)".into());
        }
        Ok(())
    }
}

/// The creation rate limit: a token bucket per client address ([`DEFAULT_CREATE_BURST`]
/// tokens, [`DEFAULT_CREATE_PER_MINUTE`] back per minute). Behind a proxy every client shares
/// the proxy's address: set `RICCATI_PNT_CREATE_TOKEN`, or limit at the proxy.
#[derive(Debug)]
pub struct CreateRate {
    burst: f64,
    per_second: f64,
    buckets: Mutex<HashMap<IpAddr, (f64, Instant)>>,
}

/// Addresses tracked before full buckets are forgotten (a full bucket is the same as none).
const MAX_TRACKED_ADDRESSES: usize = 65_536;

impl CreateRate {
    /// `burst` creations at once, `per_minute` after; `burst == 0`: unlimited.
    pub fn new(burst: u32, per_minute: u32) -> Self {
        Self { burst: f64::from(burst), per_second: f64::from(per_minute) / 60.0, buckets: Mutex::default() }
    }

    /// Take one creation for `peer`: `Err(seconds)` until one is available.
    pub fn take(&self, peer: IpAddr) -> Result<(), u64> {
        if self.burst == 0.0 {
            return Ok(());
        }
        let now = Instant::now();
        let mut buckets = self.buckets.lock().unwrap_or_else(PoisonError::into_inner);
        if buckets.len() >= MAX_TRACKED_ADDRESSES {
            let (burst, rate) = (self.burst, self.per_second);
            buckets.retain(|_, (tokens, at)| *tokens + rate * now.duration_since(*at).as_secs_f64() < burst);
        }
        let (tokens, at) = buckets.entry(peer).or_insert((self.burst, now));
        *tokens = (*tokens + self.per_second * now.duration_since(*at).as_secs_f64()).min(self.burst);
        *at = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            Ok(())
        } else {
            Err(((1.0 - *tokens) / self.per_second).ceil().max(1.0) as u64)
        }
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn creation_is_rate_limited_per_address() {
        let rate = CreateRate::new(2, 60);
        let a: IpAddr = "127.0.0.1".parse().unwrap();
        let b: IpAddr = "127.0.0.2".parse().unwrap();
        assert_eq!((rate.take(a), rate.take(a)), (Ok(()), Ok(())));
        assert_eq!(rate.take(a), Err(1), "one back per second");
        assert_eq!(rate.take(b), Ok(()), "per address");
        let unlimited = CreateRate::new(0, 0);
        assert!((0..1000).all(|_| unlimited.take(a).is_ok()));
    }

    #[test]
    fn defaults_are_consistent_and_bad_limits_are_refused() {
        assert_eq!(Limits::DEFAULT.validate(), Ok(()));
        assert!(Limits { history_len: 0, ..Limits::DEFAULT }.validate().is_err());
        assert!(Limits { stream_capacity: 4096, ..Limits::DEFAULT }.validate().is_err());
        assert!(Limits { ws_send_timeout: Duration::ZERO, ..Limits::DEFAULT }.validate().is_err());
    }
}
