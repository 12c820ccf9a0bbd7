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
    snapshots_written: AtomicU64,
    snapshot_bytes: AtomicU64,
    snapshots_failed: AtomicU64,
    gnss: GnssCounters,
}

/// What GNSS sessions' raw observations and navigation data brought, over all sessions.
#[derive(Debug, Default)]
struct GnssCounters {
    rtcm_bytes: AtomicU64,
    rtcm_frames: AtomicU64,
    rtcm_crc_errors: AtomicU64,
    rtcm_bytes_skipped: AtomicU64,
    rtcm_unknown_messages: AtomicU64,
    rtcm_rejected_messages: AtomicU64,
    rtcm_undated_messages: AtomicU64,
    rtcm_stale_messages: AtomicU64,
    epochs_reduced: AtomicU64,
    // Drop reasons are a closed set too.
    epochs_dropped: Mutex<BTreeMap<&'static str, u64>>,
    ephemerides_accepted: AtomicU64,
    ephemerides_rejected: AtomicU64,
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

    /// A session's snapshot of `bytes` was made durable.
    pub fn snapshot_written(&self, bytes: usize) {
        self.snapshots_written.fetch_add(1, Relaxed);
        self.snapshot_bytes.fetch_add(bytes as u64, Relaxed);
    }

    /// A session's snapshot could not be written (its log still has everything).
    pub fn snapshot_failed(&self) {
        self.snapshots_failed.fetch_add(1, Relaxed);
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

    /// What one request of raw observations or navigation data brought: its RTCM counters,
    /// epochs reduced into fixes, epochs dropped (by reason), ephemerides taken and refused.
    pub fn gnss(
        &self,
        rtcm: Option<&crate::wire::RtcmCounts>,
        reduced: usize,
        dropped: &[crate::wire::DroppedEpoch],
        ephemerides_accepted: u64,
        ephemerides_rejected: u64,
    ) {
        let g = &self.gnss;
        if let Some(c) = rtcm {
            g.rtcm_bytes.fetch_add(c.bytes, Relaxed);
            g.rtcm_frames.fetch_add(c.frames, Relaxed);
            g.rtcm_crc_errors.fetch_add(c.crc_errors, Relaxed);
            g.rtcm_bytes_skipped.fetch_add(c.bytes_skipped, Relaxed);
            g.rtcm_unknown_messages.fetch_add(c.unknown_messages, Relaxed);
            g.rtcm_rejected_messages.fetch_add(c.rejected_messages, Relaxed);
            g.rtcm_undated_messages.fetch_add(c.undated_messages, Relaxed);
            g.rtcm_stale_messages.fetch_add(c.stale_messages, Relaxed);
        }
        g.epochs_reduced.fetch_add(reduced as u64, Relaxed);
        if !dropped.is_empty() {
            let mut map = g.epochs_dropped.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            for d in dropped {
                *map.entry(d.reason.as_str()).or_default() += 1;
            }
        }
        g.ephemerides_accepted.fetch_add(ephemerides_accepted, Relaxed);
        g.ephemerides_rejected.fetch_add(ephemerides_rejected, Relaxed);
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

    /// The text exposition: Prometheus 0.0.4, or OpenMetrics 1.0.0 (counter families named
    /// without `_total`, `# EOF` at the end) for a scraper that asks for it.
    pub fn render(&self, sessions: usize, format: Exposition) -> String {
        self.render_with(sessions, 0, format)
    }

    /// [`Self::render`] with the connections open now.
    pub fn render_with(&self, sessions: usize, connections: usize, format: Exposition) -> String {
        let om = format == Exposition::OpenMetrics;
        let mut out = String::with_capacity(4096);
        // A family's `# HELP` / `# TYPE` lines: OpenMetrics names a counter family without
        // the `_total` its samples carry; the 0.0.4 format names it with.
        let head = |out: &mut String, name: &str, kind: &str, help: &str| {
            let family = if kind == "counter" && !om { format!("{name}_total") } else { name.to_string() };
            let _ = writeln!(out, "# HELP {family} {help}\n# TYPE {family} {kind}");
        };
        let counter = |out: &mut String, name: &str, help: &str, value: u64| {
            head(out, name, "counter", help);
            let _ = writeln!(out, "{name}_total {value}");
        };
        let _ = writeln!(out, "# HELP riccati_pnt_sessions Observer sessions held.\n# TYPE riccati_pnt_sessions gauge");
        let _ = writeln!(out, "riccati_pnt_sessions {sessions}");
        // Not `riccati_pnt_sessions_created`: `_created` is a reserved suffix in OpenMetrics
        // (a counter's creation time), and would read as one of `riccati_pnt_sessions`.
        let _ = writeln!(
            out,
            "# HELP riccati_pnt_connections_open TCP connections held (HTTP and WebSocket).\n\
             # TYPE riccati_pnt_connections_open gauge"
        );
        let _ = writeln!(out, "riccati_pnt_connections_open {connections}");
        counter(
            &mut out,
            "riccati_pnt_connections_refused",
            "Connections refused at the cap with none idle to close.",
            self.connections_refused.load(Relaxed),
        );
        counter(
            &mut out,
            "riccati_pnt_snapshots_written",
            "Session snapshots written (a restart replays only the log after each session's latest).",
            self.snapshots_written.load(Relaxed),
        );
        counter(
            &mut out,
            "riccati_pnt_snapshot_bytes_written",
            "Bytes of session snapshots written.",
            self.snapshot_bytes.load(Relaxed),
        );
        counter(
            &mut out,
            "riccati_pnt_snapshot_failures",
            "Session snapshots that could not be written.",
            self.snapshots_failed.load(Relaxed),
        );
        counter(&mut out, "riccati_pnt_session_creations", "Sessions created.", self.sessions_created.load(Relaxed));
        counter(&mut out, "riccati_pnt_session_deletions", "Sessions deleted.", self.sessions_deleted.load(Relaxed));
        counter(
            &mut out,
            "riccati_pnt_session_expiries",
            "Sessions deleted for idleness.",
            self.sessions_expired.load(Relaxed),
        );
        counter(&mut out, "riccati_pnt_batches_processed", "Measurement batches applied.", self.batches.load(Relaxed));
        counter(&mut out, "riccati_pnt_epochs_processed", "Epochs applied.", self.epochs.load(Relaxed));
        counter(
            &mut out,
            "riccati_pnt_fixes_streamed",
            "Fixes sent over WebSockets, as fix messages or batch replies (one per fix per socket).",
            self.fixes_streamed.load(Relaxed),
        );
        let _ = writeln!(
            out,
            "# HELP riccati_pnt_websockets_open WebSockets open.\n# TYPE riccati_pnt_websockets_open gauge"
        );
        let _ = writeln!(out, "riccati_pnt_websockets_open {}", self.ws_open.load(Relaxed));
        counter(&mut out, "riccati_pnt_websockets", "WebSockets opened.", self.ws_connections.load(Relaxed));
        counter(
            &mut out,
            "riccati_pnt_websocket_lagged",
            "Lag notices sent to slow subscribers.",
            self.ws_lagged.load(Relaxed),
        );
        counter(
            &mut out,
            "riccati_pnt_websocket_missed_fixes",
            "Fixes dropped for slow subscribers.",
            self.ws_missed_fixes.load(Relaxed),
        );
        counter(
            &mut out,
            "riccati_pnt_websocket_send_timeouts",
            "WebSockets closed because a send timed out.",
            self.ws_send_timeouts.load(Relaxed),
        );

        let g = &self.gnss;
        for (name, help, value) in [
            ("riccati_pnt_rtcm_bytes", "RTCM 3 bytes received (observations and navigation).", &g.rtcm_bytes),
            ("riccati_pnt_rtcm_frames", "RTCM 3 frames with a good CRC-24Q.", &g.rtcm_frames),
            ("riccati_pnt_rtcm_crc_errors", "RTCM 3 frames that failed the CRC (skipped).", &g.rtcm_crc_errors),
            (
                "riccati_pnt_rtcm_bytes_skipped",
                "RTCM 3 bytes outside intact frames (garbage, corrupt frames).",
                &g.rtcm_bytes_skipped,
            ),
            (
                "riccati_pnt_rtcm_unknown_messages",
                "Intact RTCM 3 frames of message types not decoded.",
                &g.rtcm_unknown_messages,
            ),
            (
                "riccati_pnt_rtcm_rejected_messages",
                "Intact RTCM 3 messages that could not be decoded or used.",
                &g.rtcm_rejected_messages,
            ),
            (
                "riccati_pnt_rtcm_undated_messages",
                "RTCM 3 observation messages with no week reference to date them.",
                &g.rtcm_undated_messages,
            ),
            (
                "riccati_pnt_rtcm_stale_messages",
                "RTCM 3 observation messages that came after their epoch was complete.",
                &g.rtcm_stale_messages,
            ),
            ("riccati_pnt_gnss_epochs_reduced", "Raw observation epochs reduced into fixes.", &g.epochs_reduced),
            (
                "riccati_pnt_ephemerides_accepted",
                "Broadcast ephemerides taken (RINEX navigation files, RTCM 3).",
                &g.ephemerides_accepted,
            ),
            (
                "riccati_pnt_ephemerides_rejected",
                "RTCM 3 ephemeris messages that could not be used.",
                &g.ephemerides_rejected,
            ),
        ] {
            counter(&mut out, name, help, value.load(Relaxed));
        }
        head(
            &mut out,
            "riccati_pnt_rejected_requests",
            "counter",
            "Requests and WebSocket messages refused, by reason.",
        );
        for (code, n) in self.rejected.lock().unwrap_or_else(std::sync::PoisonError::into_inner).iter() {
            let _ = writeln!(out, "riccati_pnt_rejected_requests_total{{reason=\"{code}\"}} {n}");
        }

        head(
            &mut out,
            "riccati_pnt_gnss_epochs_dropped",
            "counter",
            "Raw observation epochs that gave no fix, by reason.",
        );
        for (reason, n) in g.epochs_dropped.lock().unwrap_or_else(std::sync::PoisonError::into_inner).iter() {
            let _ = writeln!(out, "riccati_pnt_gnss_epochs_dropped_total{{reason=\"{reason}\"}} {n}");
        }

        for (name, help, h, buckets) in [
            (
                "riccati_pnt_epoch_processing_seconds",
                "Time to apply one epoch (batch time / epochs of the batch).",
                &self.epoch_seconds,
                &EPOCH_SECONDS_BUCKETS[..],
            ),
            (
                "riccati_pnt_store_commit_seconds",
                "Time to make one change durable (the store's commit, fsync included).",
                &self.commit_seconds,
                &COMMIT_SECONDS_BUCKETS[..],
            ),
        ] {
            head(&mut out, name, "histogram", help);
            if om {
                let _ = writeln!(out, "# UNIT {name} seconds");
            }
            let mut cumulative = 0;
            for (i, count) in h.counts.iter().enumerate() {
                cumulative += count.load(Relaxed);
                let le = buckets.get(i).map_or("+Inf".to_string(), |b| format!("{b}"));
                let _ = writeln!(out, "{name}_bucket{{le=\"{le}\"}} {cumulative}");
            }
            let _ = writeln!(out, "{name}_sum {}", h.sum_ns.load(Relaxed) as f64 * 1e-9);
            let _ = writeln!(out, "{name}_count {}", h.count.load(Relaxed));
        }
        if om {
            out.push_str("# EOF\n");
        }
        out
    }
}

/// Which text format `GET /metrics` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exposition {
    /// Prometheus text format 0.0.4 (the default).
    Prometheus,
    /// OpenMetrics 1.0.0, for an `Accept: application/openmetrics-text` request.
    OpenMetrics,
}

impl Exposition {
    /// The format an `Accept` header asks for.
    pub fn negotiate(accept: Option<&str>) -> Self {
        match accept {
            Some(a) if a.to_ascii_lowercase().contains("application/openmetrics-text") => Self::OpenMetrics,
            _ => Self::Prometheus,
        }
    }

    /// Its `Content-Type`.
    pub fn content_type(self) -> &'static str {
        match self {
            Self::Prometheus => "text/plain; version=0.0.4; charset=utf-8",
            Self::OpenMetrics => "application/openmetrics-text; version=1.0.0; charset=utf-8",
        }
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
        let text = m.render(3, Exposition::Prometheus);
        assert!(text.contains("riccati_pnt_sessions 3\n"));
        assert!(text.contains("# TYPE riccati_pnt_epochs_processed_total counter\n"));
        assert!(text.contains("riccati_pnt_epochs_processed_total 5\n"));
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"0.00001\"} 0\n"), "{text}");
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"0.000025\"} 4\n"), "{text}");
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_bucket{le=\"+Inf\"} 5\n"));
        assert!(text.contains("riccati_pnt_epoch_processing_seconds_count 5\n"));
        assert!(text.contains("riccati_pnt_rejected_requests_total{reason=\"invalid_json\"} 2\n"));
        assert!(!text.contains("# EOF"));
        let om = m.render(3, Exposition::OpenMetrics);
        assert!(
            om.contains("# TYPE riccati_pnt_epochs_processed counter\nriccati_pnt_epochs_processed_total 5\n"),
            "{om}"
        );
        assert!(om.ends_with("# EOF\n"));
        assert_eq!(
            Exposition::negotiate(Some("application/openmetrics-text;version=1.0.0,text/plain;q=0.5")),
            Exposition::OpenMetrics
        );
        assert_eq!(Exposition::negotiate(Some("*/*")), Exposition::Prometheus);
    }
}
