//! GNSS receivers straight in: `POST /v1/sessions/{id}/observations` (RTCM 3, RINEX, raw
//! JSON) and `POST /v1/sessions/{id}/navigation` (RINEX navigation files, RTCM 3 ephemerides)
//! for sessions created with `"input": "gnss"`, and the same raw observations on the session's
//! WebSocket ([`super::stream`]). The decoding, the reduction and the navigation data are the
//! session's (`session::gnss_input`); this file picks the body's format, runs the change on the
//! session's queue ([`super::registry::SessionEntry::apply_batch`], which logs it to the store
//! as its kind and bytes — [`GnssBody`] — before the reply, and replays it at a restart through
//! [`GnssBody::apply`], the same code), counts it in `/metrics` and writes the reply around the
//! fixes serialised once. `Idempotency-Key` works here as for measurements.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::Response;

use super::AppState;
use super::auth;
use super::body;
use super::error::AppError;
use super::limits::Limits;
use super::registry::{Applied, BatchRequest, Change, Reply, SessionEntry, StreamedFix};
use super::routes::{SessionId, idempotency_header, json_list};
use crate::gnss::GpsTime;
use crate::session::{InputContext, NavigationInput, ObservationInput, ObservationOutcome, Session, SessionError};
use crate::wire::{self, ErrorCode, RawBatch};

/// A RINEX body may inflate (gunzip) to this many times the body limit, and no more.
pub const RINEX_TEXT_PER_BODY_BYTE: usize = 4;

/// The media types of RTCM 3: `application/rtcm3`, and NTRIP 2's `gnss/data` (what casters and
/// `str2str` send).
const RTCM_TYPES: [&str; 2] = ["application/rtcm3", "gnss/data"];
/// The media type of RINEX text (plain, Compact RINEX, either gzipped).
const RINEX_TYPE: &str = "text/x-rinex";

/// What a GNSS body is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Rtcm,
    Rinex,
    Json,
}

/// The kind of a body by its `Content-Type` (`json`: whether raw JSON is taken).
fn kind_of(request: &Request, json: bool) -> Result<Kind, AppError> {
    let accepted = if json {
        "application/rtcm3 (or gnss/data), text/x-rinex or application/json"
    } else {
        "text/x-rinex or application/rtcm3 (or gnss/data)"
    };
    let refuse = || {
        AppError::of(
            ErrorCode::UnsupportedMediaType,
            format!("Content-Type must be {accepted} (curl: -H 'Content-Type: text/x-rinex' --data-binary @file)"),
        )
    };
    match body::essence(request).map_err(|_| refuse())?.as_deref() {
        Some(t) if RTCM_TYPES.contains(&t) => Ok(Kind::Rtcm),
        Some(RINEX_TYPE) => Ok(Kind::Rinex),
        Some("application/json") if json => Ok(Kind::Json),
        _ => Err(refuse()),
    }
}

/// The limits and the clock a GNSS input runs with: `limits` `None` for a replay (what was
/// accepted once is accepted again); `now_unix_s`, the server's clock when the input was taken.
pub(crate) fn context(limits: Option<&Limits>, now_unix_s: Option<f64>) -> InputContext {
    let mut context = InputContext { now: now_unix_s.map(GpsTime::from_unix_utc), ..InputContext::default() };
    if let Some(limits) = limits {
        context.max_epochs = limits.max_epochs_per_batch;
        context.max_text_bytes = limits.max_body_bytes.saturating_mul(RINEX_TEXT_PER_BODY_BYTE);
    }
    context
}

/// Refuse raw observations and navigation data to a session of epochs, before reading them.
fn gnss_session(entry: &SessionEntry, what: &str) -> Result<(), AppError> {
    match entry.input() {
        wire::Input::Gnss => Ok(()),
        wire::Input::Epochs => Err(AppError::of(
            ErrorCode::WrongInput,
            format!(
                "this session takes epochs: {what} need a session created with \"input\": \"gnss\" (post epochs to \
                 .../measurements)"
            ),
        )
        .at("input")),
    }
}

/// A GNSS session's input, once read: what [`super::registry::Change::Gnss`] carries, logs
/// (as [`Self::kind`] and [`Self::to_bytes`]) and rebuilds from the log ([`Self::from_log`]).
#[derive(Clone, Debug)]
pub enum GnssBody {
    /// The next bytes of the RTCM 3 observation stream.
    RtcmObservations(Bytes),
    /// A RINEX observation file (gzipped or not).
    RinexObservations(Bytes),
    /// Raw JSON observations.
    JsonObservations(RawBatch),
    /// The next bytes of the RTCM 3 navigation stream.
    RtcmNavigation(Bytes),
    /// A RINEX navigation file (gzipped or not).
    RinexNavigation(Bytes),
}

impl GnssBody {
    /// The kinds, as the log names them.
    const KINDS: [&'static str; 5] =
        ["observations/rtcm", "observations/rinex", "observations/json", "navigation/rtcm", "navigation/rinex"];

    /// What the input is, as the log names it.
    pub fn kind(&self) -> &'static str {
        let i = match self {
            Self::RtcmObservations(_) => 0,
            Self::RinexObservations(_) => 1,
            Self::JsonObservations(_) => 2,
            Self::RtcmNavigation(_) => 3,
            Self::RinexNavigation(_) => 4,
        };
        Self::KINDS[i]
    }

    /// The bytes the log keeps: as received, and raw JSON as its JSON text (floats round-trip).
    pub fn to_bytes(&self) -> Result<Vec<u8>, serde_json::Error> {
        match self {
            Self::JsonObservations(batch) => serde_json::to_vec(batch),
            Self::RtcmObservations(b)
            | Self::RinexObservations(b)
            | Self::RtcmNavigation(b)
            | Self::RinexNavigation(b) => Ok(b.to_vec()),
        }
    }

    /// The input a log entry of `kind` recorded.
    pub fn from_log(kind: &str, body: &[u8]) -> Result<Self, String> {
        let bytes = || Bytes::copy_from_slice(body);
        match kind {
            "observations/rtcm" => Ok(Self::RtcmObservations(bytes())),
            "observations/rinex" => Ok(Self::RinexObservations(bytes())),
            "observations/json" => std::str::from_utf8(body)
                .map_err(|e| e.to_string())
                .and_then(|text| wire::decode::<RawBatch>(text).map_err(|e| e.to_string()))
                .map(Self::JsonObservations),
            "navigation/rtcm" => Ok(Self::RtcmNavigation(bytes())),
            "navigation/rinex" => Ok(Self::RinexNavigation(bytes())),
            other => Err(format!("a log entry of unknown kind {other:?}")),
        }
    }

    /// Navigation data (not counted as a batch).
    pub fn is_navigation(&self) -> bool {
        matches!(self, Self::RtcmNavigation(_) | Self::RinexNavigation(_))
    }

    /// Run the input on a copy of `session`: the copy, the fixes, the rest of the reply.
    pub fn apply(
        &self,
        session: &Session,
        context: &InputContext,
    ) -> Result<(Session, Vec<wire::Fix>, Reply), SessionError> {
        let observations = |input| {
            let (next, mut outcome) = session.apply_observations(input, context)?;
            let fixes = std::mem::take(&mut outcome.reply.fixes);
            Ok((next, fixes, Reply::Observations(Box::new(outcome))))
        };
        let navigation = |input| {
            let (next, reply) = session.apply_navigation(input, context)?;
            Ok((next, Vec::new(), Reply::Navigation(Box::new(reply))))
        };
        match self {
            Self::RtcmObservations(b) => observations(ObservationInput::Rtcm(b)),
            Self::RinexObservations(b) => observations(ObservationInput::Rinex(b)),
            Self::JsonObservations(batch) => observations(ObservationInput::Json(batch)),
            Self::RtcmNavigation(b) => navigation(NavigationInput::Rtcm(b)),
            Self::RinexNavigation(b) => navigation(NavigationInput::Rinex(b)),
        }
    }
}

/// Run a GNSS input through the session's queue (durable, idempotent with `key`): its fixes
/// (stored and broadcast) and the rest of the reply; every count goes to `/metrics` (not for a
/// replayed reply, which changed nothing).
pub(crate) async fn apply(
    state: &AppState,
    entry: &Arc<SessionEntry>,
    body: GnssBody,
    idempotency_key: Option<String>,
    origin: Option<u64>,
) -> Result<Applied, AppError> {
    let request = BatchRequest { change: Change::Gnss(body), idempotency_key, origin };
    let applied = entry.apply_batch(request, state.limits(), state.metrics()).await?;
    if !applied.replayed {
        match &applied.reply {
            Reply::Observations(outcome) => state.metrics().gnss(
                outcome.reply.rtcm.as_ref(),
                applied.fixes.len(),
                &outcome.reply.dropped,
                outcome.ephemerides_accepted,
                outcome.ephemerides_rejected,
            ),
            Reply::Navigation(reply) => {
                state.metrics().gnss(reply.rtcm.as_ref(), 0, &[], reply.accepted + reply.replaced, reply.rejected);
            }
            Reply::Epochs => {}
        }
    }
    Ok(applied)
}

/// Raw observations through the session: its fixes and the outcome (dropped epochs, RTCM
/// counters, remarks).
pub(crate) async fn apply_observations(
    state: &AppState,
    entry: &Arc<SessionEntry>,
    body: GnssBody,
    idempotency_key: Option<String>,
    origin: Option<u64>,
) -> Result<(Vec<StreamedFix>, ObservationOutcome, bool), AppError> {
    let applied = apply(state, entry, body, idempotency_key, origin).await?;
    match applied.reply {
        Reply::Observations(outcome) => Ok((applied.fixes, *outcome, applied.replayed)),
        _ => Err(AppError::internal("raw observations answered as something else")),
    }
}

/// A reply object with the fixes in it: `reply` (whose own `fixes` is empty) serialised, the
/// fixes — the bytes serialised once — spliced in at its `"fixes":[]`.
pub(crate) fn reply_json<T: serde::Serialize>(fixes: &[StreamedFix], reply: &T) -> Result<Vec<u8>, AppError> {
    const EMPTY: &str = "\"fixes\":[]";
    let text = serde_json::to_string(reply).map_err(AppError::internal)?;
    // Inside a JSON string the quotes would be escaped: this is the field itself.
    let at = text.find(EMPTY).ok_or_else(|| AppError::internal("a reply without fixes"))?;
    let (head, tail) = (&text[..at + EMPTY.len() - 1], &text[at + EMPTY.len() - 1..]);
    Ok(json_list(head, fixes.iter().map(|f| &f.fix), tail))
}

fn json(body: Vec<u8>) -> Response {
    let mut response = axum::response::IntoResponse::into_response((StatusCode::OK, body));
    response
        .headers_mut()
        .insert(axum::http::header::CONTENT_TYPE, axum::http::HeaderValue::from_static("application/json"));
    response
}

/// A JSON reply, marked `Idempotent-Replayed` when it is the original reply to a retry.
fn json_reply(body: Vec<u8>, replayed: bool) -> Response {
    let mut response = json(body);
    if replayed {
        response.headers_mut().insert("idempotent-replayed", axum::http::HeaderValue::from_static("true"));
    }
    response
}

/// What a GNSS post brings, checked in the order both routes keep.
struct GnssPost {
    entry: Arc<SessionEntry>,
    key: Option<String>,
    kind: Kind,
    bytes: Bytes,
}

impl GnssPost {
    /// Authorise the change, read the idempotency key and the media type (`observations`: JSON
    /// allowed), then the body (bounded by the body limit), and only then check that the session
    /// takes raw GNSS input: a reply sent while the client is still sending would make the
    /// kernel reset the connection, and the client would see a broken pipe instead of the error.
    async fn read(state: &AppState, id: &str, request: Request, observations: bool) -> Result<Self, AppError> {
        let entry = state.registry().authorize_change(id, auth::bearer(request.headers()))?;
        let key = idempotency_header(request.headers())?;
        let kind = kind_of(&request, observations)?;
        let code = if kind == Kind::Json { ErrorCode::InvalidJson } else { ErrorCode::InvalidRinex };
        let bytes = body::bytes(request, code).await?;
        gnss_session(&entry, if observations { "raw observations" } else { "navigation data" })?;
        Ok(Self { entry, key, kind, bytes })
    }
}

/// `POST /v1/sessions/{id}/observations`.
pub async fn post_observations(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    let GnssPost { entry, key, kind, bytes } = GnssPost::read(&state, &id, request, true).await?;
    let body = match kind {
        Kind::Rtcm => GnssBody::RtcmObservations(bytes),
        Kind::Rinex => GnssBody::RinexObservations(bytes),
        Kind::Json => {
            let batch: RawBatch = body::decode(bytes).await?;
            check_raw(&batch, &state)?;
            GnssBody::JsonObservations(batch)
        }
    };
    let (fixes, outcome, replayed) = apply_observations(&state, &entry, body, key, None).await?;
    Ok(json_reply(reply_json(&fixes, &outcome.reply)?, replayed))
}

/// The limits on a raw JSON batch's shape (its epoch count is the session's to check).
pub(crate) fn check_raw(batch: &RawBatch, state: &AppState) -> Result<(), AppError> {
    let limit = state.limits().max_satellites_per_epoch;
    for (i, epoch) in batch.epochs.iter().enumerate() {
        if epoch.observations.0.len() > limit {
            return Err(AppError::batch_too_large(
                &format!("epochs[{i}].observations"),
                epoch.observations.0.len(),
                limit,
            ));
        }
    }
    Ok(())
}

/// `POST /v1/sessions/{id}/navigation`.
pub async fn post_navigation(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    let GnssPost { entry, key, kind, bytes } = GnssPost::read(&state, &id, request, false).await?;
    let body = match kind {
        Kind::Rtcm => GnssBody::RtcmNavigation(bytes),
        _ => GnssBody::RinexNavigation(bytes),
    };
    let applied = apply(&state, &entry, body, key, None).await?;
    let Reply::Navigation(reply) = &applied.reply else {
        return Err(AppError::internal("navigation data answered as something else"));
    };
    Ok(json_reply(serde_json::to_vec(reply).map_err(AppError::internal)?, applied.replayed))
}
