//! The service's JSON envelopes around the wire objects: what `POST /v1/sessions` answers,
//! the session summary, the fix pages, the WebSocket messages, and the stateless uniqueness
//! query ([`CheckQuery`], also `riccati-pnt check`'s input). The objects inside them (session,
//! epoch, fix, error) are [`crate::wire`]'s; these only wrap them, and `api/openapi.yaml` /
//! `api/websocket.md` describe exactly these types (a test decodes every example there with
//! them). Here, not in `server/`, because `wire` is the one place that derives serde.

use serde::{Deserialize, Serialize};

use super::{ErrorDetail, Fix, SessionConfig};

/// `201` reply of `POST /v1/sessions`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionCreated {
    /// Session id (path segment of every per-session route).
    pub id: String,
    /// Bearer token of the session; shown once, never again.
    pub token: String,
    /// The session object as accepted (defaults filled in by serde).
    pub config: SessionConfig,
}

/// A session's counters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CountersBody {
    /// Epochs applied.
    pub epochs: u64,
    /// Batches applied.
    pub batches: u64,
    /// Batches refused (each left the session unchanged).
    pub rejected_batches: u64,
}

/// `GET /v1/sessions/{id}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionInfo {
    /// Session id.
    pub id: String,
    /// The session object.
    pub config: SessionConfig,
    /// Counters.
    pub counters: CountersBody,
    /// Time of the last applied epoch (s), if any.
    pub last_t: Option<f64>,
    /// The latest fix, if any.
    pub last_fix: Option<Fix>,
    /// Fixes currently held for `GET .../fixes`.
    pub history_len: usize,
    /// Time of the oldest fix held, if any: fixes before it can no longer be fetched.
    pub history_oldest_t: Option<f64>,
    /// WebSocket subscribers now.
    pub subscribers: usize,
    /// Creation time (Unix seconds).
    pub created_unix_s: f64,
    /// Last activity (Unix seconds): the last batch or reset, or a subscriber seen.
    pub last_active_unix_s: f64,
    /// When the session will be deleted if it stays idle (Unix seconds); `null`: never.
    pub expires_unix_s: Option<f64>,
    /// Bytes of epochs in the session's log (what a restart replays; `--max-session-log-bytes`).
    pub log_bytes: usize,
    /// `input: gnss` only: its navigation data and RTCM stream.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss: Option<super::GnssInputInfo>,
}

/// One line of `GET /v1/sessions`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSummary {
    /// Session id.
    pub id: String,
    /// The model.
    pub model: super::Model,
    /// 2 or 3.
    pub dimension: usize,
    /// Epochs applied.
    pub epochs: u64,
    /// Time of the last applied epoch (s), if any.
    pub last_t: Option<f64>,
    /// WebSocket subscribers now.
    pub subscribers: usize,
}

/// `GET /v1/sessions` (admin token only: a public list would tell which sessions exist).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionList {
    /// Every session, in no particular order.
    pub sessions: Vec<SessionSummary>,
}

/// Reply of `POST .../measurements`: one fix per epoch, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixesReply {
    /// The fixes.
    pub fixes: Vec<Fix>,
}

/// Reply of `GET .../fixes`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixPage {
    /// Fixes with `t > after`, oldest first, at most `limit`.
    pub fixes: Vec<Fix>,
    /// Whether more fixes after the last one returned are held (ask again with its `t`).
    pub more: bool,
    /// Time of the oldest fix held: if `after` is before it, fixes were dropped in between.
    pub oldest_t: Option<f64>,
}

/// `GET /healthz`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Health {
    /// Always `"ok"` while the server answers.
    pub status: String,
    /// Sessions held.
    pub sessions: usize,
}

/// A message the server sends on `GET .../stream` (`api/websocket.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ServerMessage {
    /// First message: the subscription is live from here on.
    Subscribed {
        /// Session id.
        session: String,
        /// Time of the session's last epoch when the subscription started: fixes up to it are
        /// in `GET .../fixes`, later ones arrive on this socket.
        last_t: Option<f64>,
    },
    /// A new fix of the session, whichever client posted its epoch.
    Fix {
        /// The fix.
        fix: Box<Fix>,
    },
    /// The direct reply to a batch this client sent on the socket: its fixes, in order (they
    /// are not repeated as `fix` messages on this socket).
    Fixes {
        /// The fixes.
        fixes: Vec<Fix>,
    },
    /// The direct reply to raw observations this client sent on a GNSS session's socket (an
    /// RTCM 3 binary message, a raw JSON text message): as the reply of `POST .../observations`.
    Observations {
        /// The fixes, in time order (not repeated as `fix` messages on this socket).
        fixes: Vec<Fix>,
        /// Epochs that gave no fix.
        dropped: Vec<super::DroppedEpoch>,
        /// RTCM 3: what this message's bytes brought.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rtcm: Option<super::RtcmCounts>,
        /// Remarks.
        warnings: Vec<String>,
    },
    /// This subscriber fell behind and `missed` fixes were dropped for it.
    Lagged {
        /// How many fixes were dropped.
        missed: u64,
        /// `t` of the last fix this socket delivered (`null`: none yet): fetch
        /// `GET .../fixes?after=<resync_from_t>` to fill the gap (dedupe by `t`).
        resync_from_t: Option<f64>,
    },
    /// A batch or message this client sent was refused; the session is unchanged.
    Error {
        /// Same object as the HTTP error body's `error`.
        error: ErrorDetail,
    },
}

/// A message a client sends on `GET .../stream`: a batch, same as the body of
/// `POST .../measurements` ([`super::Batch`]); to a GNSS session, raw observations instead
/// ([`super::RawBatch`] as text, RTCM 3 bytes as binary).
pub type ClientMessage = super::Batch;

/// Query of `GET .../fixes`: `?after=<t>&limit=<n>`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct FixesQuery {
    /// Only fixes with `t > after` (default: from the oldest held).
    pub after: Option<f64>,
    /// At most this many (default and cap: `max_fixes_per_page`).
    pub limit: Option<usize>,
}

/// A satellite of a check query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckSatellite {
    /// Position (m).
    pub position: Vec<f64>,
    /// Optional id (echoed nowhere; allowed so epochs' satellites can be pasted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
}

/// `POST /v1/uniqueness`, `riccati-pnt check`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckQuery {
    /// Body position (m); its length sets the dimension (2 or 3).
    pub position: Vec<f64>,
    /// Sources.
    pub satellites: Vec<CheckSatellite>,
    /// Relative tolerance (default 1e-9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Clock bias (m) used in the M cross-check (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_bias: Option<f64>,
}
