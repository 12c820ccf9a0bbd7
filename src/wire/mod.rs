//! The JSON contract (`api/`), shared by the CLI and the server: types and their decoding, and
//! nothing else — the only module that derives serde, and one that uses no other module of the
//! crate. Decoding reports the exact place and kind of a problem ([`FieldError`]:
//! `epochs[17].satellites[3].range`, [`ErrorCode::InvalidField`]); the session layer converts
//! the types to the core's, checking dimensions (`session::convert`, `session::config`).
//!
//! One file per object:
//! - [`epoch`]: [`Epoch`], [`Satellite`], [`Batch`], [`Truth`] — measurements in;
//! - [`config`]: [`SessionConfig`] and its parts — the observer's set-up;
//! - [`fix`]: [`Fix`], [`Diagnostics`] and their parts — estimates out;
//! - [`gnss`]: GNSS receivers straight in — raw observations as JSON ([`RawBatch`]), the
//!   GNSS input options of a session ([`GnssInputConfig`]) and the replies of the observation
//!   and navigation endpoints;
//! - [`service`]: the service's envelopes (session created, fix pages, WebSocket messages) and
//!   the stateless uniqueness query [`CheckQuery`];
//! - [`error`]: [`ErrorCode`] and the error body;
//! - [`compact`]: a value's JSON with its floats as 9 bytes each, how the service holds its fix
//!   history (rendered back to the same text byte for byte).

use serde::Deserialize;
use serde::de::IgnoredAny;

pub mod compact;
pub mod config;
pub mod epoch;
pub mod error;
pub mod fix;
pub mod gnss;
pub mod service;

pub use config::*;
pub use epoch::*;
pub use error::*;
pub use fix::*;
pub use gnss::*;
pub use service::{CheckQuery, CheckSatellite};

/// A vector of the session's dimension in the contract (a position, a velocity): a JSON array
/// of numbers, up to three of them held inline (an epoch's dozen satellites and a fix's vectors
/// then allocate nothing); a longer one, which validation rejects at its path, spills to the
/// heap like a `Vec`.
pub type Components = smallvec::SmallVec<[f64; 3]>;

/// A decoding or validation problem: its code, the path of the offending field, and what is
/// wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FieldError {
    /// JSON path, e.g. `epochs[3].satellites[1].position` (relative to whatever the caller
    /// decoded or converted; [`FieldError::within`] prefixes it).
    pub path: String,
    /// What is wrong.
    pub message: String,
    /// The diagnosis.
    pub code: ErrorCode,
    /// For [`ErrorCode::InvalidJson`]: where the text stops being JSON.
    pub location: Option<TextLocation>,
}

/// A place in a JSON text, 1-based (serde_json's line and column).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextLocation {
    /// Line.
    pub line: usize,
    /// Column.
    pub column: usize,
}

impl FieldError {
    /// A value out of its domain at `path` ([`ErrorCode::InvalidValue`]).
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self::with_code(ErrorCode::InvalidValue, path, message)
    }

    /// A problem with an explicit code.
    pub fn with_code(code: ErrorCode, path: impl Into<String>, message: impl Into<String>) -> Self {
        Self { path: path.into(), message: message.into(), code, location: None }
    }

    /// A vector of the wrong length at `path` ([`ErrorCode::WrongDimension`]).
    pub fn wrong_length(path: impl Into<String>, expected: usize, got: usize) -> Self {
        Self::with_code(ErrorCode::WrongDimension, path, format!("expected {expected} components, got {got}"))
    }

    /// Prefix the path (`satellites[1].range` → `epochs[3].satellites[1].range`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.path = if self.path.is_empty() {
            prefix.to_string()
        } else if self.path.starts_with('[') {
            format!("{prefix}{}", self.path)
        } else {
            format!("{prefix}.{}", self.path)
        };
        self
    }
}

/// Decode `T` from JSON text, reporting the path and kind of the first problem:
/// not JSON at all → [`ErrorCode::InvalidJson`] (with its [`TextLocation`]); JSON of the wrong
/// shape (wrong type, missing or unknown field) → [`ErrorCode::InvalidField`]; a number beyond
/// f64 (JSON's only way to write ∞) → [`ErrorCode::InvalidValue`]; an unknown `model` →
/// [`ErrorCode::UnknownModel`].
///
/// Valid text is decoded once, without tracking paths; only text that fails is decoded again
/// with `serde_path_to_error` to say where (the same visitors, so the same value or the same
/// first error either way).
pub fn decode<T: for<'de> Deserialize<'de>>(text: &str) -> Result<T, FieldError> {
    let mut fast = serde_json::Deserializer::from_str(text);
    if let Ok(value) = T::deserialize(&mut fast).and_then(|value| fast.end().map(|()| value)) {
        return Ok(value);
    }
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        classify(text, path, &e.into_inner())
    })?;
    de.end().map_err(|e| classify(text, String::new(), &e))?;
    Ok(value)
}

/// The diagnosis of a failed decode. serde_json's error kinds are private, so two cases are
/// told by what it says (the one place that reads a message: at the boundary, where serde's
/// error becomes a typed [`ErrorCode`]); syntax is told by re-parsing without a target type,
/// only on this error path, since serde_path_to_error keeps the path but not the category.
fn classify(text: &str, path: String, error: &serde_json::Error) -> FieldError {
    let message = clean_message(&error.to_string());
    if message.starts_with("number out of range") {
        return FieldError::with_code(
            ErrorCode::InvalidValue,
            path,
            "number out of range of a 64-bit float (not finite)",
        );
    }
    if let Err(syntax) = serde_json::from_str::<IgnoredAny>(text) {
        let mut e = FieldError::with_code(ErrorCode::InvalidJson, path, message);
        e.location = Some(TextLocation { line: syntax.line(), column: syntax.column() });
        return e;
    }
    if path.ends_with("model") && message.contains("unknown variant") {
        return FieldError::with_code(ErrorCode::UnknownModel, path, message);
    }
    // serde names a missing field only in its message (at the path of the object that lacks it):
    // the path names the field itself.
    if let Some(field) = message.strip_prefix("missing field `").and_then(|m| m.split('`').next()) {
        let path = if path.is_empty() { field.to_string() } else { format!("{path}.{field}") };
        return FieldError::with_code(ErrorCode::InvalidField, path, message);
    }
    FieldError::with_code(ErrorCode::InvalidField, path, message)
}

/// serde_json's messages end with " at line 1 column 42"; the path says where already.
fn clean_message(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}
