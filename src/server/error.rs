//! One error type for the whole HTTP layer, [`AppError`], mapped to a status and the body
//! `{"error": {"code", "message", "details"}}` in one place, so a malformed body, a refused
//! epoch, a bad token and an unknown route all get the same shape. The list of codes and their
//! statuses is [`CODES`]; `api/openapi.yaml` and `docs/service.md` document exactly that list
//! (a test checks it).
//!
//! Logging lives here too: client errors at `debug`, internal ones at `error`. Messages never
//! contain a token (the auth errors say only that the session or its token is not right).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Map, Value};

use crate::session::SessionError;
use crate::wire::{ErrorBody, ErrorCode, ErrorDetail, FieldError};

/// The HTTP status of each code: one table, exhaustive over [`ErrorCode`] (WebSocket `error`
/// messages use the same codes).
pub const fn status_of(code: ErrorCode) -> u16 {
    match code {
        ErrorCode::InvalidJson
        | ErrorCode::InvalidField
        | ErrorCode::InvalidQuery
        | ErrorCode::InvalidRinex
        | ErrorCode::WebsocketRequired
        | ErrorCode::InvalidPath => 400,
        ErrorCode::Unauthorized => 401,
        ErrorCode::OriginNotAllowed => 403,
        ErrorCode::SessionNotFound | ErrorCode::NotFound => 404,
        ErrorCode::MethodNotAllowed => 405,
        ErrorCode::RequestTimeout => 408,
        ErrorCode::IdempotencyConflict | ErrorCode::WrongInput => 409,
        ErrorCode::UriTooLong => 414,
        ErrorCode::RateLimited => 429,
        ErrorCode::QuotaExceeded => 507,
        ErrorCode::BodyTooLarge | ErrorCode::BatchTooLarge => 413,
        ErrorCode::UnsupportedMediaType => 415,
        ErrorCode::InvalidValue
        | ErrorCode::WrongDimension
        | ErrorCode::UnknownModel
        | ErrorCode::InvalidTuning
        | ErrorCode::DuplicateSatellite
        | ErrorCode::NonMonotonicTime
        | ErrorCode::TooFewSatellites
        | ErrorCode::NumericalFailure => 422,
        ErrorCode::Internal => 500,
        ErrorCode::TooManySessions
        | ErrorCode::ShuttingDown
        | ErrorCode::StorageUnavailable
        | ErrorCode::TooManyConnections => 503,
    }
}

/// Every error code the service sends with its HTTP status, derived from [`ErrorCode::ALL`] and
/// [`status_of`] (`api/openapi.yaml` and `docs/service.md` document exactly this list).
pub const CODES: [(&str, u16); ErrorCode::ALL.len()] = {
    let mut codes = [("", 0); ErrorCode::ALL.len()];
    let mut i = 0;
    while i < codes.len() {
        codes[i] = (ErrorCode::ALL[i].as_str(), status_of(ErrorCode::ALL[i]));
        i += 1;
    }
    codes
};

/// The machine code of a refused request, attached to the response so the metrics middleware
/// can count rejections by reason without parsing bodies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RejectionCode(pub ErrorCode);

/// A refused or failed request.
#[derive(Clone, Debug, PartialEq)]
pub struct AppError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code.
    pub code: ErrorCode,
    /// Human-readable message.
    pub message: String,
    /// `details` object: `path` when the problem has a place, limits when one was exceeded.
    pub details: Map<String, Value>,
    /// The index of the refused epoch in its batch, when the problem is in one (not sent:
    /// it lets an NDJSON reply name the line).
    pub epoch: Option<usize>,
}

impl AppError {
    /// An error with the status of its code ([`status_of`]) and no details.
    pub fn of(code: ErrorCode, message: impl Into<String>) -> Self {
        let status = StatusCode::from_u16(status_of(code)).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        Self::new(status, code, message)
    }

    /// An error with an explicit status (axum's own rejections keep theirs).
    pub fn new(status: StatusCode, code: ErrorCode, message: impl Into<String>) -> Self {
        Self { status, code, message: message.into(), details: Map::new(), epoch: None }
    }

    /// Add `details.<key>`.
    pub fn with(mut self, key: &str, value: impl Into<Value>) -> Self {
        self.details.insert(key.to_string(), value.into());
        self
    }

    /// Add `details.path` (an empty path means "the whole body" and is left out).
    pub fn at(self, path: &str) -> Self {
        if path.is_empty() { self } else { self.with("path", path) }
    }

    /// The JSON path of the problem, if it has one.
    pub fn path(&self) -> Option<&str> {
        self.details.get("path").and_then(Value::as_str)
    }

    /// 404 `session_not_found`: the one answer for an unknown session, a missing token and a
    /// wrong token alike (same status, code, message and headers), so a reply never tells
    /// whether a session exists.
    pub fn session_not_found() -> Self {
        Self::of(ErrorCode::SessionNotFound, "no such session, or a missing or wrong session token")
    }

    /// 401 `unauthorized`: listing sessions needs the admin token.
    pub fn unauthorized() -> Self {
        Self::of(ErrorCode::Unauthorized, "listing sessions needs the admin token")
    }

    /// 404 `not_found`: no such route.
    pub fn not_found() -> Self {
        Self::of(ErrorCode::NotFound, "no such route (the API lives under /v1; see api/openapi.yaml)")
    }

    /// 405 `method_not_allowed`.
    pub fn method_not_allowed() -> Self {
        Self::of(ErrorCode::MethodNotAllowed, "method not allowed on this route")
    }

    /// 500; `detail` goes to the log, not to the client.
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!(%detail, "internal error");
        Self::of(ErrorCode::Internal, "internal server error")
    }

    /// 400 `invalid_query` for a bad query parameter.
    pub fn invalid_query(parameter: &str, message: impl Into<String>) -> Self {
        Self::of(ErrorCode::InvalidQuery, message).with("parameter", parameter).at(parameter)
    }

    /// 413 for a body over the limit.
    pub fn body_too_large(limit_bytes: usize) -> Self {
        Self::of(ErrorCode::BodyTooLarge, format!("body exceeds {limit_bytes} bytes")).with("limit", limit_bytes)
    }

    /// 413 for a batch (or an epoch, or a query) with too many items.
    pub fn batch_too_large(path: &str, got: usize, limit: usize) -> Self {
        Self::of(ErrorCode::BatchTooLarge, format!("too many items at {path}: {got}, limit {limit}"))
            .at(path)
            .with("limit", limit)
            .with("got", got)
    }

    /// 415 for a body that is not of an accepted type.
    pub fn unsupported_media_type(accepted: &str) -> Self {
        Self::of(
            ErrorCode::UnsupportedMediaType,
            format!("Content-Type must be {accepted} (curl: -H 'Content-Type: application/json')"),
        )
        .at("Content-Type")
    }

    /// A refused session object or batch: the session's diagnosis, the full path, and the
    /// epoch's index.
    pub fn from_session(error: &SessionError) -> Self {
        if let SessionError::TooManyEpochs { got, limit } = error {
            return Self::batch_too_large("epochs", *got, *limit);
        }
        let mut e = Self::of(error.code(), error.field().message).at(&error.path());
        if let Some(line) = error.line() {
            e = e.with("line", line);
        }
        e.epoch = error.epoch();
        e
    }

    /// A field problem found while decoding or checking a body (e.g. by `session::check`),
    /// with its code and path; a syntax error also says where the text stops being JSON.
    pub fn from_field(error: &FieldError) -> Self {
        let e = Self::of(error.code, error.message.clone()).at(&error.path);
        match error.location {
            Some(at) => e.with("column", at.column).with("line_in_object", at.line),
            None => e,
        }
    }

    /// The `error` object of the body (also sent on WebSockets).
    pub fn detail(&self) -> ErrorDetail {
        ErrorDetail { code: self.code, message: self.message.clone(), details: Value::Object(self.details.clone()) }
    }

    /// Log at the level the status deserves: a client's mistake is not the server's error.
    fn log(&self) {
        if self.status.is_server_error() {
            tracing::error!(code = self.code.as_str(), message = %self.message, "request failed");
        } else {
            tracing::debug!(status = self.status.as_u16(), code = self.code.as_str(), message = %self.message, "request refused");
        }
    }
}

impl std::fmt::Display for AppError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}: {}", self.status.as_u16(), self.code, self.message)
    }
}

impl std::error::Error for AppError {}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        self.log();
        let body = ErrorBody { error: self.detail() };
        let mut response = (self.status, axum::Json(body)).into_response();
        if self.status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        if let Some(seconds) = self.details.get("retry_after_s").and_then(Value::as_u64) {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(seconds));
        }
        if self.code == ErrorCode::RequestTimeout {
            // The body was not read to its end: the connection cannot carry another request.
            response.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        response.extensions_mut().insert(RejectionCode(self.code));
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_one_valid_status() {
        for (i, (code, status)) in CODES.iter().enumerate() {
            assert!(CODES[..i].iter().all(|(c, _)| c != code), "{code} twice");
            assert!(StatusCode::from_u16(*status).is_ok());
            assert_eq!(AppError::of(ErrorCode::ALL[i], "").status.as_u16(), *status);
        }
    }

    #[test]
    fn session_lookups_fail_identically() {
        let a = AppError::session_not_found();
        assert_eq!(a.status, StatusCode::NOT_FOUND);
        assert_eq!(a, AppError::session_not_found());
        assert!(a.details.is_empty());
    }
}
