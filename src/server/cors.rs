//! Cross-origin requests (CORS): which browser origins may call the API, the answers to
//! preflights (`OPTIONS` with `Access-Control-Request-Method`), and the headers of allowed
//! cross-origin replies.
//!
//! The default allows the service's own page only: a request whose `Origin` is the service's
//! own (`http://` or `https://` + its `Host`) is same-origin and needs nothing, and every other
//! origin is refused with `403 origin_not_allowed` — preflights, plain requests and WebSocket
//! upgrades alike (a browser sends `Origin` on each; command-line clients send none and are
//! never affected). `--cors-origin https://app.example.org` (repeatable or comma-separated)
//! allows those origins; `--cors-origin '*'` allows any. No credentials (cookies) are ever
//! involved: tokens travel in `Authorization`, which the preflight allows explicitly.

use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::error::AppError;
use crate::wire::ErrorCode;

/// How long a browser may cache a preflight's answer (s).
const PREFLIGHT_MAX_AGE_S: &str = "600";
/// Request headers a cross-origin caller may send.
const ALLOWED_HEADERS: &str = "authorization, content-type";
/// Response headers a cross-origin caller may read besides the safelisted ones.
const EXPOSED_HEADERS: &str = "location";

/// Which cross-origin callers are allowed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Cors {
    /// Only the service's own page (same origin); every other origin is refused.
    #[default]
    SameOrigin,
    /// These origins (`scheme://host[:port]`, lower case) besides the service's own.
    Origins(Vec<String>),
    /// Any origin (`*`).
    Any,
}

impl Cors {
    /// From `--cors-origin` values: each an origin or a comma-separated list of them, or `*`.
    pub fn parse<S: AsRef<str>>(values: &[S]) -> Result<Self, String> {
        let mut origins = Vec::new();
        for value in values {
            for item in value.as_ref().split(',').map(str::trim).filter(|s| !s.is_empty()) {
                if item == "*" {
                    return Ok(Self::Any);
                }
                origins.push(normalise(item)?);
            }
        }
        origins.dedup();
        Ok(if origins.is_empty() { Self::SameOrigin } else { Self::Origins(origins) })
    }

    /// Whether a request with `Origin: origin` to a service reached as `host` may proceed.
    pub fn allows(&self, origin: &str, host: Option<&str>) -> bool {
        if same_origin(origin, host) {
            return true;
        }
        match self {
            Self::SameOrigin => false,
            Self::Any => true,
            Self::Origins(list) => list.iter().any(|o| o.eq_ignore_ascii_case(origin)),
        }
    }

    /// `Access-Control-Allow-Origin` for an allowed cross-origin request.
    fn allow_origin(&self, origin: &str) -> HeaderValue {
        match self {
            Self::Any => HeaderValue::from_static("*"),
            _ => HeaderValue::from_str(origin).unwrap_or_else(|_| HeaderValue::from_static("null")),
        }
    }
}

/// `scheme://host[:port]`, checked and lower-cased: what a browser puts in `Origin`.
fn normalise(origin: &str) -> Result<String, String> {
    let lower = origin.to_ascii_lowercase();
    let rest = lower
        .strip_prefix("http://")
        .or_else(|| lower.strip_prefix("https://"))
        .ok_or_else(|| format!("--cors-origin {origin:?}: an origin is http(s)://host[:port] (or *)"))?;
    let valid = !rest.is_empty()
        && !rest.contains(['/', '?', '#', '@', ' '])
        && rest.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | ':' | '[' | ']'));
    if !valid {
        return Err(format!("--cors-origin {origin:?}: an origin has no path, query or user (http(s)://host[:port])"));
    }
    Ok(lower)
}

/// `origin` is the service itself as the request reached it (`Host`), over http or https (a
/// TLS-terminating proxy keeps `Host`).
fn same_origin(origin: &str, host: Option<&str>) -> bool {
    let Some(host) = host else { return false };
    let rest = origin.strip_prefix("http://").or_else(|| origin.strip_prefix("https://"));
    rest.is_some_and(|r| r.eq_ignore_ascii_case(host))
}

/// The request's `Origin` and `Host`, when it has an `Origin` that is not its own.
pub fn cross_origin(headers: &HeaderMap) -> Option<(String, Option<String>)> {
    let origin = headers.get(header::ORIGIN)?.to_str().ok()?.to_string();
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).map(str::to_string);
    (!same_origin(&origin, host.as_deref())).then_some((origin, host))
}

/// 403 `origin_not_allowed`.
pub fn refused(origin: &str) -> AppError {
    AppError::of(
        ErrorCode::OriginNotAllowed,
        format!("origin {origin} is not allowed to call this service (serve --cors-origin {origin}, or '*')"),
    )
}

/// The answer to `OPTIONS` on a route that serves `methods`: a preflight's (`origin` is
/// allowed: it was checked) or a plain one's (`Allow`).
pub fn options(cors: &Cors, headers: &HeaderMap, methods: &[&str]) -> Response {
    let mut allow: Vec<&str> = methods.to_vec();
    if allow.contains(&"GET") {
        allow.push("HEAD");
    }
    allow.push("OPTIONS");
    let allow = allow.join(", ");
    let mut response = StatusCode::NO_CONTENT.into_response();
    let h = response.headers_mut();
    if let Ok(value) = HeaderValue::from_str(&allow) {
        h.insert(header::ALLOW, value.clone());
        let origin = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok());
        if let (Some(origin), true) = (origin, headers.contains_key(header::ACCESS_CONTROL_REQUEST_METHOD)) {
            h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, cors.allow_origin(origin));
            h.insert(header::ACCESS_CONTROL_ALLOW_METHODS, value);
            h.insert(header::ACCESS_CONTROL_ALLOW_HEADERS, HeaderValue::from_static(ALLOWED_HEADERS));
            h.insert(header::ACCESS_CONTROL_MAX_AGE, HeaderValue::from_static(PREFLIGHT_MAX_AGE_S));
            h.insert(
                header::VARY,
                HeaderValue::from_static("origin, access-control-request-method, access-control-request-headers"),
            );
        }
    }
    response
}

/// Add the headers of an allowed cross-origin reply.
pub fn decorate(cors: &Cors, origin: &str, response: &mut Response) {
    let h = response.headers_mut();
    h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, cors.allow_origin(origin));
    h.insert(header::ACCESS_CONTROL_EXPOSE_HEADERS, HeaderValue::from_static(EXPOSED_HEADERS));
    h.append(header::VARY, HeaderValue::from_static("origin"));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_parse_and_match() {
        assert_eq!(Cors::parse::<&str>(&[]), Ok(Cors::SameOrigin));
        assert_eq!(Cors::parse(&["*"]), Ok(Cors::Any));
        let cors = Cors::parse(&["https://App.example.org, http://localhost:3000"]).unwrap();
        assert_eq!(cors, Cors::Origins(vec!["https://app.example.org".into(), "http://localhost:3000".into()]));
        assert!(cors.allows("https://app.example.org", Some("127.0.0.1:8080")));
        assert!(!cors.allows("https://evil.example.org", Some("127.0.0.1:8080")));
        assert!(cors.allows("http://127.0.0.1:8080", Some("127.0.0.1:8080")), "same origin");
        assert!(!Cors::SameOrigin.allows("http://127.0.0.1:9999", Some("127.0.0.1:8080")));
        for bad in ["app.example.org", "https://a.org/path", "ftp://a.org", "https://", "https://u@a.org"] {
            assert!(Cors::parse(&[bad]).is_err(), "{bad}");
        }
    }
}
