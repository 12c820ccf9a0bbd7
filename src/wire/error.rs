//! Errors in the contract: [`ErrorCode`], the closed list of machine-readable codes every refusal
//! carries (HTTP bodies, WebSocket `error` messages, the session layer's refusals alike), and
//! [`ErrorBody`], the body `{"error": {"code", "message", "details"}}`. The HTTP status of each
//! code is the server's (`server::error::CODES`, derived from [`ErrorCode::ALL`]); `api/` documents
//! exactly this list (a test checks it).

use serde::{Deserialize, Serialize};

/// Why a request, a session object or an epoch was refused. Codes are diagnoses, never parsed
/// from messages: whoever finds the problem names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The body is not JSON (syntax, truncation, not UTF-8).
    InvalidJson,
    /// JSON of the wrong shape: a wrong type, a missing or unknown field.
    InvalidField,
    /// A bad query parameter.
    InvalidQuery,
    /// A RINEX body that does not parse (the line and field say where), or a corrupt gzip stream.
    InvalidRinex,
    /// A plain request to the WebSocket route.
    WebsocketRequired,
    /// Listing sessions without the admin token.
    Unauthorized,
    /// A browser request from an origin the service does not allow (`--cors-origin`).
    OriginNotAllowed,
    /// No such session, or a missing or wrong session token (one answer for all three).
    SessionNotFound,
    /// No such route.
    NotFound,
    /// Method not allowed on the route.
    MethodNotAllowed,
    /// Input the session does not take: raw observations or navigation data to a session of
    /// epochs, epochs to a session of raw observations (`input` of the session object).
    WrongInput,
    /// The body or message exceeds the byte limit.
    BodyTooLarge,
    /// Too many epochs, satellites or fixes in one request.
    BatchTooLarge,
    /// A `Content-Type` the route does not take.
    UnsupportedMediaType,
    /// A value out of its domain (not finite, absurd, negative...).
    InvalidValue,
    /// A vector of the wrong length for the session's dimension, or an unsupported dimension.
    WrongDimension,
    /// A `model` the service does not know.
    UnknownModel,
    /// Tuning that cannot work, or that the epoch's satellites cannot meet.
    InvalidTuning,
    /// Two satellites of one epoch share an id.
    DuplicateSatellite,
    /// An epoch's time does not increase past the previous one's.
    NonMonotonicTime,
    /// An epoch with no satellite.
    TooFewSatellites,
    /// The observer refused the numbers of a validated epoch.
    NumericalFailure,
    /// A fault of the server (logged; the client gets no detail).
    Internal,
    /// The server holds its maximum of sessions.
    TooManySessions,
    /// A path segment that is no valid id (not UTF-8 once percent-decoded).
    InvalidPath,
    /// The request line (the URI) is longer than the server reads.
    UriTooLong,
    /// The body did not arrive in time.
    RequestTimeout,
    /// Too many session creations from one client address; retry after `Retry-After`.
    RateLimited,
    /// An `Idempotency-Key` already used for a different batch, or whose reply is no longer held.
    IdempotencyConflict,
    /// The session's log is full (`POST .../reset` starts a new one).
    QuotaExceeded,
    /// The server is shutting down: the batch was not applied.
    ShuttingDown,
    /// The store could not make the batch durable: it was not applied.
    StorageUnavailable,
    /// Every connection the server may hold is busy.
    TooManyConnections,
}

impl ErrorCode {
    /// Every code, in the order the contract lists them.
    pub const ALL: [Self; 33] = [
        Self::InvalidJson,
        Self::InvalidField,
        Self::InvalidQuery,
        Self::InvalidRinex,
        Self::WebsocketRequired,
        Self::Unauthorized,
        Self::OriginNotAllowed,
        Self::SessionNotFound,
        Self::NotFound,
        Self::MethodNotAllowed,
        Self::WrongInput,
        Self::BodyTooLarge,
        Self::BatchTooLarge,
        Self::UnsupportedMediaType,
        Self::InvalidValue,
        Self::WrongDimension,
        Self::UnknownModel,
        Self::InvalidTuning,
        Self::DuplicateSatellite,
        Self::NonMonotonicTime,
        Self::TooFewSatellites,
        Self::NumericalFailure,
        Self::Internal,
        Self::TooManySessions,
        Self::InvalidPath,
        Self::UriTooLong,
        Self::RequestTimeout,
        Self::RateLimited,
        Self::IdempotencyConflict,
        Self::QuotaExceeded,
        Self::ShuttingDown,
        Self::StorageUnavailable,
        Self::TooManyConnections,
    ];

    /// The code as the contract spells it (`"invalid_json"`, ...), the same as its serde name.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::InvalidJson => "invalid_json",
            Self::InvalidField => "invalid_field",
            Self::InvalidQuery => "invalid_query",
            Self::InvalidRinex => "invalid_rinex",
            Self::WebsocketRequired => "websocket_required",
            Self::Unauthorized => "unauthorized",
            Self::OriginNotAllowed => "origin_not_allowed",
            Self::SessionNotFound => "session_not_found",
            Self::NotFound => "not_found",
            Self::MethodNotAllowed => "method_not_allowed",
            Self::WrongInput => "wrong_input",
            Self::BodyTooLarge => "body_too_large",
            Self::BatchTooLarge => "batch_too_large",
            Self::UnsupportedMediaType => "unsupported_media_type",
            Self::InvalidValue => "invalid_value",
            Self::WrongDimension => "wrong_dimension",
            Self::UnknownModel => "unknown_model",
            Self::InvalidTuning => "invalid_tuning",
            Self::DuplicateSatellite => "duplicate_satellite",
            Self::NonMonotonicTime => "non_monotonic_time",
            Self::TooFewSatellites => "too_few_satellites",
            Self::NumericalFailure => "numerical_failure",
            Self::Internal => "internal",
            Self::TooManySessions => "too_many_sessions",
            Self::InvalidPath => "invalid_path",
            Self::UriTooLong => "uri_too_long",
            Self::RequestTimeout => "request_timeout",
            Self::RateLimited => "rate_limited",
            Self::IdempotencyConflict => "idempotency_conflict",
            Self::QuotaExceeded => "quota_exceeded",
            Self::ShuttingDown => "shutting_down",
            Self::StorageUnavailable => "storage_unavailable",
            Self::TooManyConnections => "too_many_connections",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The error object of the HTTP contract: `{"error": {"code", "message", "details"}}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// See [`ErrorBody`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorDetail {
    /// Machine-readable code, e.g. `invalid_field`, `non_monotonic_time`.
    pub code: ErrorCode,
    /// Human-readable message.
    pub message: String,
    /// Where: `{"path": "epochs[17].satellites[3].range", ...}`.
    pub details: serde_json::Value,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_is_listed_once_and_spelt_as_serde_spells_it() {
        for (i, code) in ErrorCode::ALL.iter().enumerate() {
            assert!(!ErrorCode::ALL[..i].contains(code), "{code} twice");
            assert_eq!(serde_json::to_string(code).unwrap(), format!("\"{}\"", code.as_str()));
        }
    }
}
