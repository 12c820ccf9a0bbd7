//! Counters and the epoch-time histogram behind `GET /metrics`, written in the Prometheus text
//! format by hand (a dozen lines do not need a crate). Everything is an atomic or a short
//! std-mutex section, so recording never waits on anything slow.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Duration;

/// Upper bounds (s) of the epoch-processing histogram: from the 10 µs of a small local epoch to
/// the 50 ms no epoch should ever need; anything slower lands in `+Inf`.
const EPOCH_SECONDS_BUCKETS: [f64; 12] =
    [1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2];

/// Upper bounds (s) of the store-commit histogram: from a page-cache write to a slow disk's
/// fsync.
const COMMIT_SECONDS_BUCKETS: [f64; 12] = [1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2, 0.1, 0.25, 1.0];

/// A fixed-bucket histogram (both kinds here have 12 bounds).
#[derive(Debug, Default)]
struct Histogram {
    /// Non-cumulative counts; the last one is `+Inf`.
    counts: [AtomicU64; EPOCH_SECONDS_BUCKETS.len() + 1],
    sum_ns: AtomicU64,
    count: AtomicU64,
}

impl Histogram {
    /// Record `n` observations of `each`.
    fn observe_n(&self, each: Duration, n: u64) {
        self.observe_in(&EPOCH_SECONDS_BUCKETS, each, n);
    }

    fn observe_in(&self, buckets: &[f64; 12], each: Duration, n: u64) {
        let seconds = each.as_secs_f64();
        let bucket = buckets.iter().position(|b| seconds <= *b).unwrap_or(buckets.len());
        self.counts[bucket].fetch_add(n, Relaxed);
        self.sum_ns.fetch_add(u64::try_from(each.as_nanos()).unwrap_or(u64::MAX).saturating_mul(n), Relaxed);
        self.count.fetch_add(n, Relaxed);
    }
}

/// The service's metrics. One per [`super::AppState`], so tests running servers side by side do
/// not see each other's counts.
#[derive(Debug, Default)]
pub struct Metrics {
    sessions_created: AtomicU64,
    sessions_deleted: AtomicU64,
    sessions_expired: AtomicU64,
    batches: AtomicU64,
    epochs: AtomicU64,
    fixes_streamed: AtomicU64,
    ws_connections: AtomicU64,
    ws_open: AtomicU64,
    ws_lagged: AtomicU64,
    ws_missed_fixes: AtomicU64,
    ws_send_timeouts: AtomicU64,
    // Codes are a closed set, so the map stays a few entries long.
    rejected: Mutex<BTreeMap<&'static str, u64>>,
    epoch_seconds: Histogram,
    commit_seconds: Histogram,
    connections_refused: AtomicU64,
}

impl Metrics {
    /// A session was created.
    pub fn session_created(&self) {
        self.sessions_created.fetch_add(1, Relaxed);
    }

    /// A session expired (idle past `--session-idle-expiry-s`).
    pub fn session_expired(&self) {
        self.sessions_expired.fetch_add(1, Relaxed);
    }

    /// A session was deleted.
    pub fn session_deleted(&self) {
        self.sessions_deleted.fetch_add(1, Relaxed);
    }

    /// A batch of `epochs` epochs was applied in `elapsed`. Timing is per batch, so each epoch is
    /// recorded with the batch's mean time per epoch.
    pub fn batch_applied(&self, epochs: usize, elapsed: Duration) {
        let n = epochs as u64;
        self.batches.fetch_add(1, Relaxed);
        self.epochs.fetch_add(n, Relaxed);
        if n > 0 {
            self.epoch_seconds.observe_n(elapsed / u32::try_from(n).unwrap_or(u32::MAX), n);
        }
    }

    /// A batch was made durable in `elapsed` (the store's commit, group commit included).
    pub fn store_committed(&self, elapsed: Duration) {
        self.commit_seconds.observe_in(&COMMIT_SECONDS_BUCKETS, elapsed, 1);
    }

    /// A connection was refused at the cap with every connection busy.
    pub fn connection_refused(&self) {
        self.connections_refused.fetch_add(1, Relaxed);
    }

    /// A request or WebSocket message was refused with `code`.
    pub fn rejected(&self, code: crate::wire::ErrorCode) {
        let mut map = self.rejected.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        *map.entry(code.as_str()).or_default() += 1;
    }

    /// A fix was sent to one subscriber.
    pub fn fix_streamed(&self, n: u64) {
        self.fixes_streamed.fetch_add(n, Relaxed);
    }

    /// A WebSocket opened.
    pub fn ws_opened(&self) {
        self.ws_connections.fetch_add(1, Relaxed);
        self.ws_open.fetch_add(1, Relaxed);
    }

    /// A WebSocket closed.
    pub fn ws_closed(&self) {
        self.ws_open.fetch_sub(1, Relaxed);
    }

    /// A subscriber lagged and `missed` fixes were dropped for it.
    pub fn ws_lagged(&self, missed: u64) {
        self.ws_lagged.fetch_add(1, Relaxed);
        self.ws_missed_fixes.fetch_add(missed, Relaxed);
    }

    /// A WebSocket was closed because a send timed out.
    pub fn ws_send_timeout(&self) {
        self.ws_send_timeouts.fetch_add(1, Relaxed);
    }

    /// The Prometheus text exposition (format 0.0.4).
    pub fn render(&self, sessions: usize) -> String {
        self.render_with(sessions, 0)
    }

    /// [`Self::render`] with the connections open now.
    pub fn render_with(&self, sessions: usize, connections: usize) -> String {
        let mut out = String::with_capacity(4096);
        let mut metric = |name: &str, kind: &str, help: &str, value: u64| {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}");
        };
        metric("riccati_pnt_sessions", "gauge", "Observer sessions held.", sessions as u64);
        metric(
            "riccati_pnt_connections_open",
            "gauge",
            "TCP connections held (HTTP and WebSocket).",
            connections as u64,
        );
        metric(
            "riccati_pnt_connections_refused_total",
            "counter",
            "Connections refused at the cap with none idle to close.",
            self.connections_refused.load(Relaxed),
        );
        metric(
            "riccati_pnt_sessions_created_total",
            "counter",
            "Sessions created.",
            self.sessions_created.load(Relaxed),
        );
        metric(
            "riccati_pnt_sessions_deleted_total",
            "counter",
            "Sessions deleted.",
            self.sessions_deleted.load(Relaxed),
        );
        metric(
            "riccati_pnt_sessions_expired_total",
            "counter",
            "Sessions deleted for idleness.",
            self.sessions_expired.load(Relaxed),
        );
        metric(
            "riccati_pnt_batches_processed_total",
            "counter",
            "Measurement batches applied.",
            self.batches.load(Relaxed),
        );
        metric("riccati_pnt_epochs_processed_total", "counter", "Epochs applied.", self.epochs.load(Relaxed));
        metric(
            "riccati_pnt_fixes_streamed_total",
            "counter",
            "Fixes sent over WebSockets, as fix messages or batch replies (one per fix per socket).",
            self.fixes_streamed.load(Relaxed),
        );
        metric("riccati_pnt_websockets_open", "gauge", "WebSockets open.", self.ws_open.load(Relaxed));
        metric("riccati_pnt_websockets_total", "counter", "WebSockets opened.", self.ws_connections.load(Relaxed));
        metric(
            "riccati_pnt_websocket_lagged_total",
            "counter",
            "Lag notices sent to slow subscribers.",
            self.ws_lagged.load(Relaxed),
        );
        metric(
            "riccati_pnt_websocket_missed_fixes_total",
            "counter",
            "Fixes dropped for slow subscribers.",
            self.ws_missed_fixes.load(Relaxed),
        );
        metric(
            "riccati_pnt_websocket_send_timeouts_total",
            "counter",
            "WebSockets closed because a send timed out.",
            self.ws_send_timeouts.load(Relaxed),
        );

        let _ = writeln!(
            out,
            "# HELP riccati_pnt_rejected_requests_total Requests and WebSocket messages refused, by reason."
        );
        let _ = writeln!(out, "# TYPE riccati_pnt_rejected_requests_total counter");
        for (code, n) in self.rejected.lock().unwrap_or_else(std::sync::PoisonError::into_inner).iter() {
            let _ = writeln!(out, "riccati_pnt_rejected_requests_total{{reason=\"{code}\"}} {n}");
        }

        for (name, help, h, buckets) in [
            (
                "riccati_pnt_epoch_processing_seconds",
                "Time to apply one epoch (batch time / epochs of the batch).",
                &self.epoch_seconds,
                &EPOCH_SECONDS_BUCKETS,
            ),
            (
                "riccati_pnt_store_commit_seconds",
                "Time to make one batch durable (the store's commit, fsync included).",
                &self.commit_seconds,
                &COMMIT_SECONDS_BUCKETS,
            ),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} histogram");
            let mut cumulative = 0;
            for (i, count) in h.counts.iter().enumerate() {
                cumulative += count.load(Relaxed);
                let le = buckets.get(i).map_or("+Inf".to_string(), |b| format!("{b}"));
                let _ = writeln!(out, "{name}_bucket{{le=\"{le}\"}} {cumulative}");
            }
            let _ = writeln!(out, "{name}_sum {}", h.sum_ns.load(Relaxed) as f64 * 1e-9);
            let _ = writeln!(out, "{name}_count {}", h.count.load(Relaxed));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_is_cumulative_and_counts_rejections() {
        let m = Metrics::default();
        m.batch_applied(4, Duration::from_micros(80)); // 20 µs each
        m.batch_applied(1, Duration::from_secs(1));
        m.rejected(crate::wire::ErrorCode::InvalidJson);
        m.rejected(crate::wire::ErrorCode::InvalidJson);
        let text = m.render(3);
        assert!(text.contains("riccati_pnt_sessions 3\n"));
        assert!(text.contains("riccati_pnt_epochs_processed_total 5\n"));
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"0.00001\"} 0\n"), "{text}");
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"0.000025\"} 4\n"), "{text}");
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"+Inf\"} 5\n"));
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_count 5\n"));
        assert!(text.contains("riccati_pnt_rejected_requests_total{reason=\"invalid_json\"} 2\n"));
    }
}
