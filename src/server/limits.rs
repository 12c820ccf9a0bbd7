//! The service's limits: every bound on what one request, one session or one subscriber may
//! cost, as a named default with the reason for its size. `riccati-pnt serve` exposes each as a
//! flag; `api/openapi.yaml` documents them.

use std::time::Duration;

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

/// Bodies larger than this are decoded on the blocking pool rather than on an async worker: a
/// 16 MiB batch takes tens of milliseconds to parse, which would stall every other request on
/// that worker thread; small ones are cheaper to parse than to hand over.
pub const DECODE_INLINE_MAX_BYTES: usize = 64 * 1024;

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
        if self.ws_send_timeout.is_zero() {
            return Err("ws_send_timeout must be positive".into());
        }
        Ok(())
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
    fn defaults_are_consistent_and_bad_limits_are_refused() {
        assert_eq!(Limits::DEFAULT.validate(), Ok(()));
        assert!(Limits { history_len: 0, ..Limits::DEFAULT }.validate().is_err());
        assert!(Limits { stream_capacity: 4096, ..Limits::DEFAULT }.validate().is_err());
        assert!(Limits { ws_send_timeout: Duration::ZERO, ..Limits::DEFAULT }.validate().is_err());
    }
}
