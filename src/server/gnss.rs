//! GNSS receivers straight in: `POST /v1/sessions/{id}/observations` (RTCM 3, RINEX, raw
//! JSON) and `POST /v1/sessions/{id}/navigation` (RINEX navigation files, RTCM 3 ephemerides)
//! for sessions created with `"input": "gnss"`, and the same raw observations on the session's
//! WebSocket ([`super::stream`]). The decoding, the reduction and the navigation data are the
//! session's (`session::gnss_input`); this file picks the body's format, runs the change on the
//! session's queue ([`super::registry::SessionEntry::apply_with`]), counts it in `/metrics` and
//! writes the reply around the fixes serialised once.

use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use axum::body::Bytes;
use axum::extract::{Path, Request, State};
use axum::http::StatusCode;
use axum::response::Response;

use super::AppState;
use super::auth;
use super::body;
use super::error::AppError;
use super::registry::{SessionEntry, StreamedFix};
use super::routes::json_list;
use crate::gnss::GpsTime;
use crate::session::{InputContext, NavigationInput, ObservationInput, ObservationOutcome};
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

/// The limits and the clock a GNSS request runs with.
fn context(state: &AppState) -> InputContext {
    let limits = state.limits();
    let now = SystemTime::now().duration_since(UNIX_EPOCH).ok().map(|d| GpsTime::from_unix_utc(d.as_secs_f64()));
    InputContext {
        max_epochs: limits.max_epochs_per_batch,
        max_text_bytes: limits.max_body_bytes.saturating_mul(RINEX_TEXT_PER_BODY_BYTE),
        now,
    }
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

/// What raw observations are, once read.
pub(crate) enum Observations {
    Rtcm(Bytes),
    Rinex(Bytes),
    Json(RawBatch),
}

/// Run raw observations through the session: its fixes (stored and broadcast) and the rest of
/// the reply; every count goes to `/metrics`.
pub(crate) async fn apply_observations(
    state: &AppState,
    entry: &Arc<SessionEntry>,
    observations: Observations,
    origin: Option<u64>,
) -> Result<(Vec<StreamedFix>, ObservationOutcome), AppError> {
    let context = context(state);
    let change = move |session: &crate::session::Session| {
        let input = match &observations {
            Observations::Rtcm(bytes) => ObservationInput::Rtcm(bytes),
            Observations::Rinex(bytes) => ObservationInput::Rinex(bytes),
            Observations::Json(batch) => ObservationInput::Json(batch),
        };
        let (next, mut outcome) =
            session.apply_observations(input, &context).map_err(|e| AppError::from_session(&e))?;
        let fixes = std::mem::take(&mut outcome.reply.fixes);
        Ok((next, fixes, outcome))
    };
    let (fixes, outcome) = entry.apply_with(origin, state.limits(), state.metrics(), true, change).await?;
    state.metrics().gnss(
        outcome.reply.rtcm.as_ref(),
        fixes.len(),
        &outcome.reply.dropped,
        outcome.ephemerides_accepted,
        outcome.ephemerides_rejected,
    );
    Ok((fixes, outcome))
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

/// `POST /v1/sessions/{id}/observations`.
pub async fn post_observations(
    State(state): State<AppState>,
    Path(id): Path<String>,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    gnss_session(&entry, "raw observations")?;
    let kind = kind_of(&request, true)?;
    let code = if kind == Kind::Json { ErrorCode::InvalidJson } else { ErrorCode::InvalidRinex };
    let bytes = body::bytes(request, code).await?;
    let observations = match kind {
        Kind::Rtcm => Observations::Rtcm(bytes),
        Kind::Rinex => Observations::Rinex(bytes),
        Kind::Json => {
            let batch: RawBatch = body::decode(bytes).await?;
            check_raw(&batch, &state)?;
            Observations::Json(batch)
        }
    };
    let (fixes, outcome) = apply_observations(&state, &entry, observations, None).await?;
    Ok(json(reply_json(&fixes, &outcome.reply)?))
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
    Path(id): Path<String>,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    gnss_session(&entry, "navigation data")?;
    let kind = kind_of(&request, false)?;
    let bytes = body::bytes(request, ErrorCode::InvalidRinex).await?;
    let context = context(&state);
    let change = move |session: &crate::session::Session| {
        let input = match kind {
            Kind::Rtcm => NavigationInput::Rtcm(&bytes),
            _ => NavigationInput::Rinex(&bytes),
        };
        let (next, reply) = session.apply_navigation(input, &context).map_err(|e| AppError::from_session(&e))?;
        Ok((next, Vec::new(), reply))
    };
    let (_, reply) = entry.apply_with(None, state.limits(), state.metrics(), false, change).await?;
    state.metrics().gnss(reply.rtcm.as_ref(), 0, &[], reply.accepted + reply.replaced, reply.rejected);
    Ok(json(serde_json::to_vec(&reply).map_err(AppError::internal)?))
}
