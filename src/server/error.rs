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
use crate::wire::{ErrorBody, ErrorDetail, FieldError};

/// Every error code the service sends, with its HTTP status (WebSocket `error` messages use the
/// same codes).
pub const CODES: &[(&str, u16)] = &[
    ("invalid_json", 400),
    ("invalid_field", 400),
    ("invalid_query", 400),
    ("websocket_required", 400),
    ("unauthorized", 401),
    ("session_not_found", 404),
    ("not_found", 404),
    ("method_not_allowed", 405),
    ("body_too_large", 413),
    ("batch_too_large", 413),
    ("unsupported_media_type", 415),
    ("invalid_value", 422),
    ("wrong_dimension", 422),
    ("unknown_model", 422),
    ("invalid_tuning", 422),
    ("duplicate_satellite", 422),
    ("non_monotonic_time", 422),
    ("too_few_satellites", 422),
    ("numerical_failure", 422),
    ("internal", 500),
    ("too_many_sessions", 503),
];

/// The machine code of a refused request, attached to the response so the metrics middleware
/// can count rejections by reason without parsing bodies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RejectionCode(pub &'static str);

/// A refused or failed request.
#[derive(Clone, Debug, PartialEq)]
pub struct AppError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code (one of [`CODES`]).
    pub code: &'static str,
    /// Human-readable message.
    pub message: String,
    /// `details` object: `path` when the problem has a place, limits when one was exceeded.
    pub details: Map<String, Value>,
}

impl AppError {
    /// An error without details.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self { status, code, message: message.into(), details: Map::new() }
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
        Self::new(StatusCode::NOT_FOUND, "session_not_found", "no such session, or a missing or wrong session token")
    }

    /// 401 `unauthorized`: listing sessions needs the admin token.
    pub fn unauthorized() -> Self {
        Self::new(StatusCode::UNAUTHORIZED, "unauthorized", "listing sessions needs the admin token")
    }

    /// 404 `not_found`: no such route.
    pub fn not_found() -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", "no such route (the API lives under /v1; see api/openapi.yaml)")
    }

    /// 405 `method_not_allowed`.
    pub fn method_not_allowed() -> Self {
        Self::new(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed", "method not allowed on this route")
    }

    /// 500; `detail` goes to the log, not to the client.
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!(%detail, "internal error");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "internal server error")
    }

    /// 400 `invalid_query` for a bad query parameter.
    pub fn invalid_query(parameter: &str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "invalid_query", message).with("parameter", parameter)
    }

    /// 413 for a body over the limit.
    pub fn body_too_large(limit_bytes: usize) -> Self {
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, "body_too_large", format!("body exceeds {limit_bytes} bytes"))
            .with("limit", limit_bytes)
    }

    /// 413 for a batch (or an epoch, or a query) with too many items.
    pub fn batch_too_large(path: &str, got: usize, limit: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "batch_too_large",
            format!("too many items at {path}: {got}, limit {limit}"),
        )
        .at(path)
        .with("limit", limit)
        .with("got", got)
    }

    /// 415 for a body that is not of an accepted type.
    pub fn unsupported_media_type(accepted: &str) -> Self {
        Self::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!("Content-Type must be {accepted} (curl: -H 'Content-Type: application/json')"),
        )
    }

    /// 422 from a refused session object or batch; the code is the session's diagnosis,
    /// refined for session objects (`invalid_tuning`, `wrong_dimension`, `invalid_value`).
    pub fn from_session(error: &SessionError) -> Self {
        let field = error.field();
        let code = match error {
            SessionError::InvalidConfig(f) if f.path.starts_with("tuning") => "invalid_tuning",
            SessionError::InvalidConfig(f) if f.path == "dimension" || f.message.starts_with("expected") => {
                "wrong_dimension"
            }
            SessionError::InvalidConfig(_) => "invalid_value",
            other => known_code(other.code()),
        };
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, code, field.message.clone()).at(&field.path)
    }

    /// 422 from a field problem found after decoding (e.g. by `wire::check`).
    pub fn invalid_value(error: &FieldError) -> Self {
        let code = if error.message.starts_with("expected") || error.message.starts_with("dimension") {
            "wrong_dimension"
        } else {
            "invalid_value"
        };
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, code, error.message.clone()).at(&error.path)
    }

    /// The `error` object of the body (also sent on WebSockets).
    pub fn detail(&self) -> ErrorDetail {
        ErrorDetail {
            code: self.code.to_string(),
            message: self.message.clone(),
            details: Value::Object(self.details.clone()),
        }
    }

    /// Log at the level the status deserves: a client's mistake is not the server's error.
    fn log(&self) {
        if self.status.is_server_error() {
            tracing::error!(code = self.code, message = %self.message, "request failed");
        } else {
            tracing::debug!(status = self.status.as_u16(), code = self.code, message = %self.message, "request refused");
        }
    }
}

/// The session's codes are `&'static str` already; map any the server does not document (a
/// future variant) to `invalid_value` so the contract's code list stays closed.
fn known_code(code: &'static str) -> &'static str {
    if CODES.iter().any(|(c, status)| *c == code && *status == 422) { code } else { "invalid_value" }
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
        response.extensions_mut().insert(RejectionCode(self.code));
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_one_status_and_session_codes_are_known() {
        for (i, (code, status)) in CODES.iter().enumerate() {
            assert!(CODES[..i].iter().all(|(c, _)| c != code), "{code} twice");
            assert!(StatusCode::from_u16(*status).is_ok());
        }
        for code in ["non_monotonic_time", "duplicate_satellite", "too_few_satellites", "wrong_dimension"] {
            assert_eq!(known_code(code), code);
        }
        assert_eq!(known_code("something_new"), "invalid_value");
    }

    #[test]
    fn session_lookups_fail_identically() {
        let a = AppError::session_not_found();
        assert_eq!(a.status, StatusCode::NOT_FOUND);
        assert_eq!(a, AppError::session_not_found());
        assert!(a.details.is_empty());
    }
}
