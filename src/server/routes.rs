//! The router and the HTTP handlers. Each handler authorises first, then reads and decodes its
//! body ([`super::body`]), checks the limits, and hands over to the session registry; replies are
//! assembled from fixes serialised once ([`super::registry::StreamedFix`]).
//!
//! [`ROUTES`] is the single list of (method, path) pairs; [`router`] is built from it, so the
//! spec test can check `api/openapi.yaml` against exactly what is served.

use std::panic::AssertUnwindSafe;
use std::time::Instant;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::QueryRejection;
use axum::extract::{DefaultBodyLimit, MatchedPath, Path, Query, Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodRouter, delete, get, post};
use futures_util::FutureExt;
use tracing::Instrument;

use super::AppState;
use super::auth;
use super::body::{self, BodyLimit};
use super::cors;
use super::dashboard;
use super::error::{AppError, RejectionCode};
use super::limits::Limits;
use super::stream;
use crate::wire::service::{FixesQuery, Health, SessionCreated, SessionList};
use crate::wire::{CheckQuery, Epoch, SessionConfig};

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
    let mut response = if let Some((origin, _)) = refused {
        span.in_scope(|| cors::refused(origin).into_response())
    } else if let (true, Some(route)) = (method == Method::OPTIONS, route.as_deref()) {
        let methods: Vec<&str> = ROUTES.iter().filter(|(_, p)| *p == route).map(|(m, _)| *m).collect();
        cors::options(state.cors(), request.headers(), &methods)
    } else {
        request.extensions_mut().insert(BodyLimit(state.limits().max_body_bytes));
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

// ---------------------------------------------------------------------------------------------
// Handlers

async fn create_session(State(state): State<AppState>, request: Request) -> Result<Response, AppError> {
    let (_, bytes) = body::read(request, false).await?;
    let config: SessionConfig = body::decode(bytes).await?;
    let (entry, token) = state.registry().create(config, state.limits(), state.shutdown())?;
    state.metrics().session_created();
    tracing::debug!(session = entry.id(), "session created");
    let created =
        SessionCreated { id: entry.id().to_string(), token: token.reveal().to_string(), config: entry.info().config };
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
    Path(id): Path<String>,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    json_value(StatusCode::OK, &entry.info())
}

async fn delete_session(
    State(state): State<AppState>,
    Path(id): Path<String>,
    request: Request,
) -> Result<Response, AppError> {
    state.registry().authorize(&id, auth::bearer(request.headers()))?;
    if state.registry().remove(&id).is_some() {
        state.metrics().session_deleted();
        tracing::debug!(session = %id, "session deleted");
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

async fn post_measurements(
    State(state): State<AppState>,
    Path(id): Path<String>,
    request: Request,
) -> Result<Response, AppError> {
    let entry = state.registry().authorize(&id, auth::bearer(request.headers()))?;
    let limits = state.limits();
    let (format, bytes) = body::read(request, true).await?;
    let mut batch = body::decode_batch(format, bytes, limits.max_epochs_per_batch).await?;
    check_batch(&batch.epochs, limits).map_err(|e| batch.locate(e))?;
    let epochs = std::mem::take(&mut batch.epochs);
    let fixes = entry.apply(epochs, None, limits, state.metrics()).await.map_err(|e| batch.locate(e))?;
    Ok(json(StatusCode::OK, json_list("{\"fixes\":[", fixes.iter().map(|f| &f.fix), "]}")))
}

async fn get_fixes(
    State(state): State<AppState>,
    Path(id): Path<String>,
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
    Ok(json(StatusCode::OK, json_list("{\"fixes\":[", fixes.iter(), &tail)))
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

async fn metrics(State(state): State<AppState>, request: Request) -> Response {
    let accept = request.headers().get(header::ACCEPT).and_then(|a| a.to_str().ok());
    let format = super::metrics::Exposition::negotiate(accept);
    let text = state.metrics().render(state.registry().len(), format);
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
