//! Request bodies: the content-type check, buffering under the body limit, and decoding into
//! wire types with every failure classified into an [`AppError`] that names the place —
//! `epochs[17].satellites[3].range` — the same for a JSON batch and for NDJSON (one epoch per
//! line, where `epochs[i]` is the i-th epoch line and `details.line` its 1-based line number).
//!
//! Handlers authorise *before* calling [`read`], so an unauthenticated client cannot make the
//! server buffer or parse anything. Bodies above [`DECODE_INLINE_MAX_BYTES`] are parsed on the
//! blocking pool so a 16 MiB batch does not stall the async worker other requests share.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{StatusCode, header};
use serde::de::DeserializeOwned;

use super::error::AppError;
use super::limits::{DECODE_INLINE_MAX_BYTES, DEFAULT_BODY_READ_TIMEOUT, DEFAULT_MAX_BODY_BYTES};
use crate::wire::{self, Batch, Epoch, ErrorCode};

/// How a body is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `application/json` (or `*/*+json`, or no `Content-Type` at all).
    Json,
    /// `application/x-ndjson` (also `application/jsonl`, `application/jsonlines`,
    /// `application/x-jsonlines`): one JSON object per line, blank lines ignored.
    NdJson,
}

/// The body limit in force, put in the request's extensions by the router so the 413 message
/// can name it (axum's own rejection does not carry the number).
#[derive(Clone, Copy, Debug)]
pub struct BodyLimit(pub usize);

/// How long the body may take to arrive (`Limits::body_read_timeout`), put in the request's
/// extensions by the router.
#[derive(Clone, Copy, Debug)]
pub struct BodyTimeout(pub std::time::Duration);

/// The media type of the request, `None` when absent; lower case, parameters dropped.
pub(crate) fn essence(request: &Request) -> Result<Option<String>, AppError> {
    let Some(value) = request.headers().get(header::CONTENT_TYPE) else { return Ok(None) };
    let text = value.to_str().map_err(|_| AppError::unsupported_media_type("application/json"))?;
    Ok(Some(text.split(';').next().unwrap_or("").trim().to_ascii_lowercase()))
}

fn format_of(essence: Option<&str>, ndjson_allowed: bool) -> Option<Format> {
    match essence {
        None => Some(Format::Json),
        Some("application/json") => Some(Format::Json),
        Some(e) if e.starts_with("application/") && e.ends_with("+json") => Some(Format::Json),
        Some("application/x-ndjson" | "application/jsonl" | "application/jsonlines" | "application/x-jsonlines")
            if ndjson_allowed =>
        {
            Some(Format::NdJson)
        }
        Some(_) => None,
    }
}

/// Check the content type and buffer the body (bounded by axum's `DefaultBodyLimit`, set from
/// `Limits::max_body_bytes`; over it: `413 body_too_large`).
pub async fn read(request: Request, ndjson_allowed: bool) -> Result<(Format, Bytes), AppError> {
    let accepted = if ndjson_allowed { "application/json or application/x-ndjson" } else { "application/json" };
    let format = format_of(essence(&request)?.as_deref(), ndjson_allowed)
        .ok_or_else(|| AppError::unsupported_media_type(accepted))?;
    Ok((format, bytes(request, ErrorCode::InvalidJson).await?))
}

/// Buffer the body, whatever its type (the caller checked it), under the body limit; a body
/// that cannot be read is `code`.
pub async fn bytes(request: Request, code: ErrorCode) -> Result<Bytes, AppError> {
    let limit = request.extensions().get::<BodyLimit>().map_or(DEFAULT_MAX_BODY_BYTES, |l| l.0);
    let timeout = request.extensions().get::<BodyTimeout>().map_or(DEFAULT_BODY_READ_TIMEOUT, |t| t.0);
    let Ok(read) = tokio::time::timeout(timeout, Bytes::from_request(request, &())).await else {
        return Err(AppError::of(
            ErrorCode::RequestTimeout,
            format!("the body did not arrive within {} s", timeout.as_secs_f64()),
        )
        .with("limit_s", timeout.as_secs_f64()));
    };
    match read {
        Ok(bytes) => Ok(bytes),
        Err(rejection) if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(AppError::body_too_large(limit)),
        Err(rejection) => Err(AppError::new(StatusCode::BAD_REQUEST, code, rejection.body_text())),
    }
}

/// Run `f` inline for small inputs, on the blocking pool for large ones.
async fn offload<T: Send + 'static>(
    len: usize,
    f: impl FnOnce() -> Result<T, AppError> + Send + 'static,
) -> Result<T, AppError> {
    if len <= DECODE_INLINE_MAX_BYTES {
        return f();
    }
    tokio::task::spawn_blocking(f).await.map_err(AppError::internal)?
}

/// Decode a JSON body into a wire type.
pub async fn decode<T: DeserializeOwned + Send + 'static>(bytes: Bytes) -> Result<T, AppError> {
    offload(bytes.len(), move || decode_bytes(&bytes)).await
}

/// A decoded measurement batch, with where each epoch came from when it was NDJSON.
#[derive(Debug)]
pub struct DecodedBatch {
    /// The epochs, in order.
    pub epochs: Vec<Epoch>,
    /// For NDJSON: the 1-based line number of each epoch.
    pub lines: Option<Vec<usize>>,
    /// The JSON body's `idempotency_key` field.
    pub idempotency_key: Option<String>,
}

impl DecodedBatch {
    /// Add `details.line` to an error about epoch `i` (NDJSON only).
    pub fn locate(&self, error: AppError) -> AppError {
        let Some(lines) = &self.lines else { return error };
        match error.epoch.and_then(|i| lines.get(i)) {
            Some(&line) => error.with("line", line),
            None => error,
        }
    }
}

/// Decode a measurement body: `{"epochs": [...]}` as JSON, or one epoch per line as NDJSON.
/// NDJSON stops at `max_epochs + 1` epochs (`413 batch_too_large`) without parsing the rest.
pub async fn decode_batch(format: Format, bytes: Bytes, max_epochs: usize) -> Result<DecodedBatch, AppError> {
    offload(bytes.len(), move || match format {
        Format::Json => decode_bytes::<Batch>(&bytes).map(|b| DecodedBatch {
            epochs: b.epochs,
            lines: None,
            idempotency_key: b.idempotency_key,
        }),
        Format::NdJson => decode_ndjson(&bytes, max_epochs),
    })
    .await
}

fn decode_ndjson(bytes: &[u8], max_epochs: usize) -> Result<DecodedBatch, AppError> {
    let text = utf8(bytes)?;
    let mut epochs = Vec::new();
    let mut lines = Vec::new();
    for (number, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let index = epochs.len();
        if index == max_epochs {
            // Counting stops at the first epoch over the limit: `got` is a lower bound.
            return Err(AppError::batch_too_large("epochs", index + 1, max_epochs).with("line", number + 1));
        }
        let epoch = wire::decode::<Epoch>(line).map_err(|e| {
            let mut error = AppError::from_field(&e.within(&format!("epochs[{index}]"))).with("line", number + 1);
            error.epoch = Some(index);
            error
        })?;
        epochs.push(epoch);
        lines.push(number + 1);
    }
    Ok(DecodedBatch { epochs, lines: Some(lines), idempotency_key: None })
}

fn utf8(bytes: &[u8]) -> Result<&str, AppError> {
    std::str::from_utf8(bytes).map_err(|e| AppError::of(ErrorCode::InvalidJson, format!("body is not UTF-8: {e}")))
}

/// Decode a body; a failure is classified by the decoder (`wire::decode`: not JSON → 400
/// `invalid_json` with where it stops; wrong shape → 400 `invalid_field`; a number beyond f64 →
/// 422 `invalid_value`; an unknown `model` → 422 `unknown_model`), each with its path.
pub fn decode_bytes<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    wire::decode::<T>(utf8(bytes)?).map_err(|e| AppError::from_field(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::SessionConfig;
    use serde_json::Value;

    fn check<T: DeserializeOwned + std::fmt::Debug>(text: &str, status: u16, code: &str, path: Option<&str>) {
        let e = decode_bytes::<T>(text.as_bytes()).expect_err(text);
        assert_eq!((e.status.as_u16(), e.code.as_str()), (status, code), "{text}: {e}");
        assert_eq!(e.details.get("path").and_then(Value::as_str), path, "{text}");
    }

    #[test]
    fn decode_failures_are_classified_with_paths() {
        check::<Batch>("{\"epochs\": [", 400, "invalid_json", Some("epochs"));
        check::<Batch>("", 400, "invalid_json", None);
        check::<Batch>("{\"epochs\": [{\"t\": NaN, \"satellites\": []}]}", 400, "invalid_json", Some("epochs[0].t"));
        check::<Batch>("{\"epochs\": [{\"t\": 1e999, \"satellites\": []}]}", 422, "invalid_value", Some("epochs[0].t"));
        check::<Batch>("{\"epochs\": [{\"t\": \"1\", \"satellites\": []}]}", 400, "invalid_field", Some("epochs[0].t"));
        check::<Batch>("{\"epochs\": [{\"satellites\": []}]}", 400, "invalid_field", Some("epochs[0].t"));
        check::<Batch>("{\"epochs\": [], \"x\": 1}", 400, "invalid_field", Some("x"));
        check::<SessionConfig>("{\"model\": \"kalman\", \"dimension\": 3}", 422, "unknown_model", Some("model"));
        check::<SessionConfig>("{\"model\": \"clock_bias\"}", 400, "invalid_field", Some("dimension"));
    }

    #[test]
    fn non_utf8_is_invalid_json() {
        let e = decode_bytes::<Batch>(&[0xff, 0xfe]).unwrap_err();
        assert_eq!(e.code.as_str(), "invalid_json");
    }

    #[test]
    fn ndjson_names_the_epoch_and_the_line() {
        let good = "{\"t\": 1, \"satellites\": []}";
        let text = format!(
            "{good}\n\n{good}\n{{\"t\": 3, \"satellites\": [{{\"id\": \"a\", \"position\": [1], \"range\": \"x\"}}]}}\n"
        );
        let e = decode_ndjson(text.as_bytes(), 100).unwrap_err();
        assert_eq!((e.code.as_str(), e.path()), ("invalid_field", Some("epochs[2].satellites[0].range")));
        assert_eq!(e.details.get("line"), Some(&Value::from(4)));
        let ok = decode_ndjson(format!("{good}\r\n\n{good}").as_bytes(), 100).unwrap();
        assert_eq!(ok.epochs.len(), 2);
        assert_eq!(ok.lines.as_deref(), Some(&[1, 3][..]));
        let mut refused = AppError::of(ErrorCode::InvalidValue, "y").at("epochs[1].t");
        refused.epoch = Some(1);
        let located = ok.locate(refused);
        assert_eq!(located.details.get("line"), Some(&Value::from(3)));
        let e = decode_ndjson(format!("{good}\n{good}\n{good}").as_bytes(), 2).unwrap_err();
        assert_eq!((e.status.as_u16(), e.code.as_str()), (413, "batch_too_large"));
    }

    #[test]
    fn content_types() {
        assert_eq!(format_of(None, false), Some(Format::Json));
        assert_eq!(format_of(Some("application/json"), false), Some(Format::Json));
        assert_eq!(format_of(Some("application/vnd.x+json"), false), Some(Format::Json));
        assert_eq!(format_of(Some("application/x-ndjson"), false), None);
        assert_eq!(format_of(Some("application/x-ndjson"), true), Some(Format::NdJson));
        assert_eq!(format_of(Some("text/plain"), true), None);
        assert_eq!(format_of(Some("application/x-www-form-urlencoded"), true), None);
    }
}
