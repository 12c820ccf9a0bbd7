//! The router and the HTTP handlers. Each handler authorises first, then reads and decodes its
//! body ([`super::body`]), checks the limits, and hands over to the session registry; replies are
//! assembled from fixes serialised once ([`super::registry::StreamedFix`]).
//!
//! [`ROUTES`] is the single list of (method, path) pairs; [`router`] is built from it, so the
//! spec test can check `api/openapi.yaml` against exactly what is served.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::Instant;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::QueryRejection;
use axum::extract::{DefaultBodyLimit, FromRequestParts, MatchedPath, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header, request::Parts};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodRouter, delete, get, post};
use futures_util::FutureExt;
use tracing::Instrument;

use super::AppState;
use super::auth;
use super::body::{self, BodyLimit, BodyTimeout};
use super::conn::PeerAddr;
use super::cors;
use super::dashboard;
use super::error::{AppError, RejectionCode};
use super::limits::{Limits, MAX_IDEMPOTENCY_KEY_BYTES};
use super::registry::{BatchRequest, Change};
use super::stream;
use crate::wire::service::{FixesQuery, Health, SessionCreated, SessionList};
use crate::wire::{CheckQuery, Epoch, ErrorCode, SessionConfig, compact};

/// Every route the service serves, as (method, path) in axum's `{param}` syntax — the same
/// syntax as OpenAPI's.
pub const ROUTES: &[(&str, &str)] = &[
    ("GET", "/"),
    ("GET", "/dashboard"),
    ("POST", "/v1/sessions"),
    ("GET", "/v1/sessions"),
    ("GET", "/v1/sessions/{id}"),
    ("DELETE", "/v1/sessions/{id}"),
    ("POST", "/v1/sessions/{id}/measurements"),
    ("POST", "/v1/sessions/{id}/observations"),
    ("POST", "/v1/sessions/{id}/navigation"),
    ("POST", "/v1/sessions/{id}/reset"),
    ("GET", "/v1/sessions/{id}/fixes"),
    ("GET", "/v1/sessions/{id}/stream"),
    ("POST", "/v1/uniqueness"),
    ("GET", "/healthz"),
    ("GET", "/metrics"),
];

/// The handler of a route in [`ROUTES`].
fn handler(method: &str, path: &str) -> Option<MethodRouter<AppState>> {
    Some(match (method, path) {
        ("GET", "/" | "/dashboard") => get(|| async { dashboard::page() }),
        ("POST", "/v1/sessions") => post(create_session),
        ("GET", "/v1/sessions") => get(list_sessions),
        ("GET", "/v1/sessions/{id}") => get(get_session),
        ("DELETE", "/v1/sessions/{id}") => delete(delete_session),
        ("POST", "/v1/sessions/{id}/measurements") => post(post_measurements),
        ("POST", "/v1/sessions/{id}/observations") => post(super::gnss::post_observations),
        ("POST", "/v1/sessions/{id}/navigation") => post(super::gnss::post_navigation),
        ("POST", "/v1/sessions/{id}/reset") => post(reset_session),
        ("GET", "/v1/sessions/{id}/fixes") => get(get_fixes),
        ("GET", "/v1/sessions/{id}/stream") => get(stream::stream),
        ("POST", "/v1/uniqueness") => post(uniqueness),
        ("GET", "/healthz") => get(healthz),
        ("GET", "/metrics") => get(metrics),
        _ => return None,
    })
}

/// The service's router: [`ROUTES`], a JSON 404/405 for everything else, the body limit, the
/// per-request span, the rejection counter, and a panic guard.
pub fn router(state: AppState) -> Router {
    let limit = state.limits().max_body_bytes;
    let mut router = Router::new();
    for (method, path) in ROUTES {
        // ROUTES and `handler` are both in this file, and a unit test covers every entry.
        if let Some(method_router) = handler(method, path) {
            router = router.route(path, method_router);
        }
    }
    router
        .fallback(|| async { AppError::not_found() })
        .method_not_allowed_fallback(|| async { AppError::method_not_allowed() })
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

/// Per request: a span (method and path only — never the query, which may carry a token), the
/// origin check and preflights ([`cors`]), the body limit for the 413 message, rejection
/// counting by code, a panic turned into a 500, and one log line: method, route, status,
/// duration and session id (never a token, a query or a header).
async fn observe(State(state): State<AppState>, mut request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().clone();
    let route = request.extensions().get::<MatchedPath>().map(|m| m.as_str().to_string());
    let mut session = session_of(route.as_deref(), request.uri().path());
    let span = tracing::info_span!("request", method = %method, path = %request.uri().path());
    let cross = cors::cross_origin(request.headers());
    let refused = cross.as_ref().filter(|(origin, host)| !state.cors().allows(origin, host.as_deref()));
    // The accept loop bounds a connection's first request line; this bounds every later one
    // (hyper itself answers an empty 414 only past 64 KiB).
    let uri_bytes = request.uri().path_and_query().map_or(0, |p| p.as_str().len());
    let mut response = if let Some((origin, _)) = refused {
        span.in_scope(|| cors::refused(origin).into_response())
    } else if uri_bytes > state.limits().max_uri_bytes {
        AppError::of(ErrorCode::UriTooLong, format!("the URI exceeds {} bytes", state.limits().max_uri_bytes))
            .at("uri")
            .with("limit", state.limits().max_uri_bytes)
            .into_response()
    } else if let (true, Some(route)) = (method == Method::OPTIONS, route.as_deref()) {
        let methods: Vec<&str> = ROUTES.iter().filter(|(_, p)| *p == route).map(|(m, _)| *m).collect();
        cors::options(state.cors(), request.headers(), &methods)
    } else {
        request.extensions_mut().insert(BodyLimit(state.limits().max_body_bytes));
        request.extensions_mut().insert(BodyTimeout(state.limits().body_read_timeout));
        match AssertUnwindSafe(next.run(request)).catch_unwind().instrument(span.clone()).await {
            Ok(response) => response,
            Err(_) => span.in_scope(|| AppError::internal("a handler panicked").into_response()),
        }
    };
    if let (Some((origin, _)), None) = (&cross, refused) {
        cors::decorate(state.cors(), origin, &mut response);
    }
    if let Some(RejectionCode(code)) = response.extensions().get::<RejectionCode>() {
        state.metrics().rejected(*code);
    }
    if session.is_none() {
        // A new session: its id is in `Location`.
        session = response
            .headers()
            .get(header::LOCATION)
            .and_then(|l| l.to_str().ok())
            .and_then(|l| l.strip_prefix("/v1/sessions/"))
            .map(str::to_string);
    }
    tracing::info!(
        method = %method,
        route = route.as_deref().unwrap_or("-"),
        status = response.status().as_u16(),
        duration_ms = (started.elapsed().as_secs_f64() * 1e6).round() / 1e3,
        session = session.as_deref().unwrap_or("-"),
        "request"
    );
    response
}

/// The session id of a per-session route's path (`/v1/sessions/{id}/...`).
fn session_of(route: Option<&str>, path: &str) -> Option<String> {
    route.filter(|r| r.starts_with("/v1/sessions/{id}"))?;
    path.split('/').nth(3).filter(|s| !s.is_empty()).map(str::to_string)
}

/// A JSON response from ready bytes.
fn json(status: StatusCode, body: impl Into<Body>) -> Response {
    let mut response = (status, body.into()).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    response
}

fn json_value<T: serde::Serialize>(status: StatusCode, value: &T) -> Result<Response, AppError> {
    Ok(json(status, serde_json::to_vec(value).map_err(AppError::internal)?))
}

/// `head` + items joined by commas + `tail`: a JSON list of pre-serialised objects.
pub(crate) fn json_list<'a>(head: &str, items: impl Iterator<Item = &'a Bytes>, tail: &str) -> Vec<u8> {
    let items: Vec<&Bytes> = items.collect();
    let mut out = Vec::with_capacity(head.len() + tail.len() + items.iter().map(|b| b.len() + 1).sum::<usize>());
    out.extend_from_slice(head.as_bytes());
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(item);
    }
    out.extend_from_slice(tail.as_bytes());
    out
}

/// The limits on a batch's shape (body size is checked while reading it).
pub(crate) fn check_batch(epochs: &[Epoch], limits: &Limits) -> Result<(), AppError> {
    if epochs.len() > limits.max_epochs_per_batch {
        return Err(AppError::batch_too_large("epochs", epochs.len(), limits.max_epochs_per_batch));
    }
    for (i, epoch) in epochs.iter().enumerate() {
        if epoch.satellites.len() > limits.max_satellites_per_epoch {
            return Err(AppError::batch_too_large(
                &format!("epochs[{i}].satellites"),
                epoch.satellites.len(),
                limits.max_satellites_per_epoch,
            ));
        }
    }
    Ok(())
}

/// The `{id}` of a session route: a percent-decoding failure (`/v1/sessions/%ff`) is a JSON
/// `400 invalid_path` at `id`, not axum's plain-text one.
pub struct SessionId(pub String);

impl<S: Send + Sync> FromRequestParts<S> for SessionId {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        match Path::<String>::from_request_parts(parts, state).await {
            Ok(Path(id)) => Ok(Self(id)),
            Err(rejection) => Err(AppError::of(ErrorCode::InvalidPath, rejection.body_text()).at("id")),
        }
    }
}

/// The `Idempotency-Key` header, checked: 1 to 255 visible ASCII characters.
pub(crate) fn idempotency_header(headers: &HeaderMap) -> Result<Option<String>, AppError> {
    let Some(value) = headers.get("idempotency-key") else { return Ok(None) };
    let key = value.to_str().ok().map(str::trim).unwrap_or("");
    check_idempotency_key(key, "Idempotency-Key")?;
    Ok(Some(key.to_string()))
}

/// An idempotency key, from the header or a batch's `idempotency_key` field.
pub(crate) fn check_idempotency_key(key: &str, path: &str) -> Result<(), AppError> {
    let visible = key.bytes().all(|b| b.is_ascii_graphic());
    if key.is_empty() || key.len() > MAX_IDEMPOTENCY_KEY_BYTES || !visible {
        return Err(AppError::of(
            ErrorCode::InvalidField,
            format!("an idempotency key is 1 to {MAX_IDEMPOTENCY_KEY_BYTES} visible ASCII characters"),
        )
        .at(path));
    }
    Ok(())
}

/// The batch's key: the header, or the body's `idempotency_key` (the two must agree).
fn batch_key(header: Option<String>, field: Option<String>) -> Result<Option<String>, AppError> {
    if let Some(field) = &field {
        check_idempotency_key(field, "idempotency_key")?;
    }
    match (header, field) {
        (Some(h), Some(f)) if h != f => Err(AppError::of(
            ErrorCode::InvalidField,
            "the Idempotency-Key header and the body's idempotency_key differ",
        )
        .at("idempotency_key")),
        (h, f) => Ok(h.or(f)),
    }
}

// ---------------------------------------------------------------------------------------------
// Handlers

async fn create_session(State(state): State<AppState>, request: Request) -> Result<Response, AppError> {
    if state.registry().drain().is_draining() {
        return Err(AppError::of(ErrorCode::ShuttingDown, "the server is shutting down").with("retry_after_s", 5));
    }
    if !state.may_create(auth::bearer(request.headers())) {
        return Err(AppError::of(
            ErrorCode::Unauthorized,
            "creating a session needs the creation token (Authorization: Bearer <token>)",
        ));
    }
    if !state.create_token_required()
        && let Some(PeerAddr(peer)) = request.extensions().get::<PeerAddr>().copied()
        && let Err(seconds) = state.create_rate().take(peer.ip())
    {
        return Err(AppError::of(
            ErrorCode::RateLimited,
            "too many sessions created from this address; retry after Retry-After seconds",
        )
        .with("retry_after_s", seconds));
    }
    let (_, bytes) = body::read(request, false).await?;
    let config: SessionConfig = body::decode(bytes).await?;
    let creating = state.clone();
    let (entry, token) =
        tokio::task::spawn_blocking(move || creating.registry().create(config, creating.limits(), creating.sockets()))
            .await
            .map_err(AppError::internal)??;
    state.metrics().session_created();
    tracing::debug!(session = entry.id(), "session created");
    let created = SessionCreated {
        id: entry.id().to_string(),
        token: token.reveal().to_string(),
        config: entry.info(state.limits()).config,
    };
    let mut response = json_value(StatusCode::CREATED, &created)?;
    if let Ok(location) = HeaderValue::from_str(&format!("/v1/sessions/{}", entry.id())) {
        response.headers_mut().insert(header::LOCATION, location);
    }
    Ok(response)
}

async fn list_sessions(State(state): State<AppState>, request: Request) -> Result<Response, AppError> {
    if !state.is_admin(auth::bearer(request.headers())) {
        return Err(AppError::unauthorized());
    }
    json_value(StatusCode::OK, &SessionList { sessions: state.registry().summaries() })
}

async fn get_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    json_value(StatusCode::OK, &entry.info(state.limits()))
}

async fn delete_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    state.registry().authorize(&id, auth::bearer(request.headers()))?;
    if state.registry().remove(&id).await?.is_some() {
        state.metrics().session_deleted();
        tracing::debug!(session = %id, "session deleted");
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

async fn post_measurements(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize_change(&id, auth::bearer(request.headers()))?;
    let limits = state.limits();
    let header_key = idempotency_header(request.headers())?;
    let (format, bytes) = body::read(request, true).await?;
    let mut batch = body::decode_batch(format, bytes, limits.max_epochs_per_batch).await?;
    check_batch(&batch.epochs, limits).map_err(|e| batch.locate(e))?;
    let idempotency_key = batch_key(header_key, batch.idempotency_key.take())?;
    let epochs = std::mem::take(&mut batch.epochs);
    let request = BatchRequest { change: Change::Epochs(epochs), idempotency_key, origin: None };
    let applied = entry.apply_batch(request, limits, state.metrics()).await.map_err(|e| batch.locate(e))?;
    let mut response = json(StatusCode::OK, json_list("{\"fixes\":[", applied.fixes.iter().map(|f| &f.fix), "]}"));
    if applied.replayed {
        response.headers_mut().insert("idempotent-replayed", HeaderValue::from_static("true"));
    }
    Ok(response)
}

async fn reset_session(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    let info = entry.reset(state.limits()).await?;
    tracing::info!(session = %id, "session reset");
    json_value(StatusCode::OK, &info)
}

async fn get_fixes(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    query: Result<Query<FixesQuery>, QueryRejection>,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    let Query(query) = query.map_err(|e| AppError::invalid_query("after/limit", e.body_text()))?;
    let after = query.after.unwrap_or(f64::NEG_INFINITY);
    if after.is_nan() || after == f64::INFINITY {
        return Err(AppError::invalid_query("after", "after must be a finite number"));
    }
    let cap = state.limits().max_fixes_per_page;
    let limit = match query.limit {
        Some(0) => return Err(AppError::invalid_query("limit", "limit must be at least 1")),
        Some(n) => n.min(cap),
        None => cap,
    };
    let (fixes, more, oldest_t) = entry.history_after(after, limit);
    let tail =
        format!("],\"more\":{more},\"oldest_t\":{}}}", serde_json::to_string(&oldest_t).map_err(AppError::internal)?);
    // The history holds fixes compact: rendering a page is a few microseconds a fix, so a long
    // one is rendered off the async workers.
    let page = if fixes.len() <= RENDER_INLINE_FIXES {
        render_fix_list("{\"fixes\":[", &fixes, &tail)?
    } else {
        tokio::task::spawn_blocking(move || render_fix_list("{\"fixes\":[", &fixes, &tail))
            .await
            .map_err(AppError::internal)??
    };
    Ok(json(StatusCode::OK, page))
}

/// Pages of at most this many fixes are rendered on the async worker that serves them.
const RENDER_INLINE_FIXES: usize = 32;

/// `head`, the JSON of the compact fixes (`wire::compact`) separated by commas, `tail`.
fn render_fix_list(head: &str, fixes: &[Arc<[u8]>], tail: &str) -> Result<Vec<u8>, AppError> {
    let mut out = String::with_capacity(head.len() + tail.len() + fixes.iter().map(|f| 2 * f.len()).sum::<usize>());
    out.push_str(head);
    for (i, fix) in fixes.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        compact::render_into(fix, &mut out).map_err(AppError::internal)?;
    }
    out.push_str(tail);
    Ok(out.into_bytes())
}

async fn uniqueness(State(state): State<AppState>, request: Request) -> Result<Response, AppError> {
    let (_, bytes) = body::read(request, false).await?;
    let query: CheckQuery = body::decode(bytes).await?;
    if query.satellites.len() > state.limits().max_satellites_per_epoch {
        return Err(AppError::batch_too_large(
            "satellites",
            query.satellites.len(),
            state.limits().max_satellites_per_epoch,
        ));
    }
    let report = crate::session::check(&query).map_err(|e| AppError::from_field(&e))?;
    json_value(StatusCode::OK, &report)
}

async fn healthz(State(state): State<AppState>) -> Result<Response, AppError> {
    json_value(StatusCode::OK, &Health { status: "ok".into(), sessions: state.registry().len() })
}

async fn metrics(State(state): State<AppState>, headers: HeaderMap) -> Response {
    if state.limits().metrics_admin_only && !state.is_admin(auth::bearer(&headers)) {
        return AppError::of(ErrorCode::Unauthorized, "the metrics need the admin token on this server")
            .into_response();
    }
    let accept = headers.get(header::ACCEPT).and_then(|a| a.to_str().ok());
    let format = super::metrics::Exposition::negotiate(accept);
    let text = state.metrics().render_with(state.registry().len(), state.connections().len(), format);
    let mut response = text.into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(format.content_type()));
    response.headers_mut().insert(header::VARY, HeaderValue::from_static("accept"));
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_route_has_a_handler() {
        for (method, path) in ROUTES {
            assert!(handler(method, path).is_some(), "{method} {path}");
        }
    }

    #[test]
    fn json_lists_join_preserialised_items() {
        let items = [Bytes::from_static(b"{\"a\":1}"), Bytes::from_static(b"{\"b\":2}")];
        assert_eq!(json_list("[", items.iter(), "]"), b"[{\"a\":1},{\"b\":2}]");
        assert_eq!(json_list("[", [].iter(), "]"), b"[]");
    }
}
