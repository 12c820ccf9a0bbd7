//! The service over real sockets: an in-process server on 127.0.0.1 port 0, reqwest for HTTP
//! and tokio-tungstenite for WebSockets. Sessions on synthetic constellations converge over HTTP
//! and over a socket, subscribers see the same fixes, every bad-input class gets its status, code
//! and path, tokens are checked without revealing sessions, slow subscribers are told where to
//! resync, and shutdown closes open sockets.
//!
//! Every await has a timeout, so a hang fails the test instead of blocking the run; loops are
//! bounded; nothing asserts on wall-clock speed.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use riccati_pnt::server::{self, Config, Limits, Running, auth::Token};
use riccati_pnt::sim::{ScenarioConfig, generate_3d};
use riccati_pnt::wire::{self, Epoch, ErrorBody, Fix};
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::support::fixture;

/// Bound on any single await.
const STEP: Duration = Duration::from_secs(20);
const ADMIN: &str = "admin-token-for-tests-0123456789";

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

async fn within<F: std::future::Future>(what: &str, future: F) -> F::Output {
    match tokio::time::timeout(STEP, future).await {
        Ok(v) => v,
        Err(_) => panic!("timed out: {what}"),
    }
}

struct Server {
    running: Running,
    base: String,
    http: reqwest::Client,
}

impl Server {
    async fn start(limits: Limits) -> Self {
        let config = Config {
            addr: "127.0.0.1:0".into(),
            limits,
            admin_token: Some(Token::from_secret(ADMIN.to_string())),
            ..Config::default()
        };
        let running = within("spawn", server::spawn(config)).await.expect("server starts");
        let base = format!("http://{}", running.local_addr());
        Self { running, base, http: reqwest::Client::new() }
    }

    async fn default() -> Self {
        Self::start(Limits::DEFAULT).await
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn ws_url(&self, path: &str) -> String {
        format!("ws://{}{path}", self.running.local_addr())
    }

    /// Send and read the reply as (status, JSON or `null`).
    async fn send(&self, request: reqwest::RequestBuilder) -> (StatusCode, Value) {
        let response = within("request", request.send()).await.expect("request sent");
        let status = response.status();
        let text = within("body", response.text()).await.expect("body read");
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    async fn post_json(&self, path: &str, token: Option<&str>, body: &str) -> (StatusCode, Value) {
        let mut request =
            self.http.post(self.url(path)).header("content-type", "application/json").body(body.to_string());
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        self.send(request).await
    }

    async fn get(&self, path: &str, token: Option<&str>) -> (StatusCode, Value) {
        let mut request = self.http.get(self.url(path));
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        self.send(request).await
    }

    /// Create a session; returns (id, token).
    async fn create(&self, session: &Value) -> (String, String) {
        let (status, body) = self.post_json("/v1/sessions", None, &session.to_string()).await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        (body["id"].as_str().unwrap().to_string(), body["token"].as_str().unwrap().to_string())
    }

    /// Post epochs; the fixes on success.
    async fn post_epochs(&self, id: &str, token: &str, epochs: &[Epoch]) -> Vec<Fix> {
        let body = serde_json::to_string(&wire::Batch { epochs: epochs.to_vec(), idempotency_key: None }).unwrap();
        let (status, reply) = self.post_json(&format!("/v1/sessions/{id}/measurements"), Some(token), &body).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        serde_json::from_value::<Vec<Fix>>(reply["fixes"].clone()).unwrap()
    }

    async fn metrics(&self) -> String {
        let response = within("metrics", self.http.get(self.url("/metrics")).send()).await.unwrap();
        within("metrics body", response.text()).await.unwrap()
    }

    async fn stop(self) {
        self.running.shutdown();
        within("shutdown", self.running.join()).await.expect("clean shutdown");
    }
}

/// The static GPS receiver, noise-free: converges below a centimetre from the Earth's centre.
fn gps_static() -> (Vec<Epoch>, Vec<Vec<f64>>) {
    let cfg =
        ScenarioConfig { range_sigma_m: 0.0, duration_s: 120.0, ..ScenarioConfig::default_for("gps-static").unwrap() };
    let run = generate_3d("gps-static", &cfg).unwrap();
    let epochs = run.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
    let truth = run.iter().map(|e| e.truth.position.as_slice().to_vec()).collect();
    (epochs, truth)
}

fn static_session() -> Value {
    json!({"model": "clock_bias", "dimension": 3, "frame": "ecef",
           "tuning": {"range_sigma_m": 1.0, "position_random_walk_m2_per_s": 0.0},
           "diagnostics": {"uniqueness_every": 10}})
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

async fn ws_connect(request: tungstenite::handshake::client::Request) -> Result<Ws, tungstenite::Error> {
    within("ws connect", tokio_tungstenite::connect_async(request)).await.map(|(ws, _)| ws)
}

fn ws_request(url: &str, header: Option<(&str, String)>) -> tungstenite::handshake::client::Request {
    let mut request = url.into_client_request().unwrap();
    if let Some((name, value)) = header {
        request
            .headers_mut()
            .insert(tungstenite::http::HeaderName::from_bytes(name.as_bytes()).unwrap(), value.parse().unwrap());
    }
    request
}

async fn subscribe(server: &Server, id: &str, token: &str) -> Ws {
    let url = server.ws_url(&format!("/v1/sessions/{id}/stream"));
    let mut ws = ws_connect(ws_request(&url, Some(("authorization", format!("Bearer {token}"))))).await.unwrap();
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["type"], "subscribed", "{hello}");
    ws
}

/// The next text message as JSON (pings and pongs skipped).
async fn next_json(ws: &mut Ws) -> Value {
    for _ in 0..100 {
        match within("ws message", ws.next()).await {
            Some(Ok(Message::Text(text))) => return serde_json::from_str(&text).unwrap(),
            Some(Ok(Message::Ping(_) | Message::Pong(_))) => continue,
            other => panic!("expected a text message, got {other:?}"),
        }
    }
    panic!("no text message");
}

/// Read `fix` messages until `n` fixes arrived; returns them.
async fn read_fixes(ws: &mut Ws, n: usize) -> Vec<Fix> {
    let mut fixes = Vec::new();
    while fixes.len() < n {
        let message = next_json(ws).await;
        match message["type"].as_str() {
            Some("fix") => fixes.push(serde_json::from_value(message["fix"].clone()).unwrap()),
            Some("fixes") => fixes.extend(serde_json::from_value::<Vec<Fix>>(message["fixes"].clone()).unwrap()),
            _ => panic!("unexpected message {message}"),
        }
    }
    fixes
}

// ---------------------------------------------------------------------------------------------

#[tokio::test(flavor = "multi_thread")]
async fn http_session_converges_and_keeps_a_bounded_history() {
    let limits = Limits { history_len: 50, stream_capacity: 50, ..Limits::DEFAULT };
    let server = Server::start(limits).await;
    let (epochs, truth) = gps_static();
    let (id, token) = server.create(&static_session()).await;

    let mut fixes = Vec::new();
    for chunk in epochs.chunks(20) {
        fixes.extend(server.post_epochs(&id, &token, chunk).await);
    }
    assert_eq!(fixes.len(), epochs.len());
    for (fix, epoch) in fixes.iter().zip(&epochs) {
        assert_eq!(fix.t, epoch.t, "one fix per epoch, in order");
    }
    let last = fixes.last().unwrap();
    let error = distance(&last.position, truth.last().unwrap());
    assert!(error < 0.01, "final error {error} m");

    let (status, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(info["counters"]["epochs"], epochs.len());
    assert_eq!(info["counters"]["batches"], epochs.len().div_ceil(20));
    assert_eq!(info["last_t"], json!(last.t));
    assert_eq!(info["last_fix"]["t"], json!(last.t));
    assert_eq!(info["config"]["frame"], "ecef");
    assert_eq!(info["history_len"], 50);

    // History: the last 50 fixes, paged by `after`.
    let oldest = fixes[fixes.len() - 50].t;
    let (status, page) = server.get(&format!("/v1/sessions/{id}/fixes?limit=30"), Some(&token)).await;
    assert_eq!(status, StatusCode::OK, "{page}");
    assert_eq!(page["fixes"].as_array().unwrap().len(), 30);
    assert_eq!(page["more"], true);
    assert_eq!(page["oldest_t"], json!(oldest));
    assert_eq!(page["fixes"][0]["t"], json!(oldest));
    let after = page["fixes"][29]["t"].as_f64().unwrap();
    let (_, rest) = server.get(&format!("/v1/sessions/{id}/fixes?after={after}&limit=30"), Some(&token)).await;
    let rest: Vec<Fix> = serde_json::from_value(rest["fixes"].clone()).unwrap();
    assert_eq!(rest.len(), 20);
    assert_eq!(rest, fixes[fixes.len() - 20..].to_vec(), "history holds exactly the fixes posted");

    // The list needs the admin token.
    let (status, list) = server.get("/v1/sessions", Some(ADMIN)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(list["sessions"][0]["id"], json!(id));
    assert_eq!(list["sessions"][0]["epochs"], epochs.len());
    for token in [None, Some(token.as_str())] {
        let (status, body) = server.get("/v1/sessions", token).await;
        assert_eq!((status, body["error"]["code"].as_str()), (StatusCode::UNAUTHORIZED, Some("unauthorized")));
    }

    // Delete; then the session is gone.
    let request = server.http.delete(server.url(&format!("/v1/sessions/{id}"))).bearer_auth(&token);
    let (status, _) = server.send(request).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    let metrics = server.metrics().await;
    assert!(metrics.contains(&format!("riccati_pnt_epochs_processed_total {}\n", epochs.len())), "{metrics}");
    assert!(metrics.contains("riccati_pnt_sessions 0\n"));
    assert!(metrics.contains("riccati_pnt_rejected_requests_total{reason=\"unauthorized\"} 2\n"), "{metrics}");
    assert!(metrics.contains(&format!("riccati_pnt_epoch_processing_seconds_count {}\n", epochs.len())));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn websocket_subscribers_see_every_fix_and_can_post_batches() {
    let server = Server::default().await;
    let (epochs, truth) = gps_static();
    let (id, token) = server.create(&static_session()).await;

    // Three subscribers, one per way of carrying the token.
    let url = server.ws_url(&format!("/v1/sessions/{id}/stream"));
    let mut by_header = subscribe(&server, &id, &token).await;
    let mut by_query = ws_connect(ws_request(&format!("{url}?token={token}"), None)).await.unwrap();
    let protocols = format!("riccati-pnt.v1, bearer.{token}");
    let mut by_protocol = ws_connect(ws_request(&url, Some(("sec-websocket-protocol", protocols)))).await.unwrap();
    for ws in [&mut by_query, &mut by_protocol] {
        assert_eq!(next_json(ws).await["type"], "subscribed");
    }

    // Half the epochs over HTTP, half as messages on `by_header`'s socket.
    let (http_part, ws_part) = epochs.split_at(epochs.len() / 2);
    let mut posted = Vec::new();
    for chunk in http_part.chunks(15) {
        posted.extend(server.post_epochs(&id, &token, chunk).await);
    }
    let mut own_replies = Vec::new();
    for chunk in ws_part.chunks(15) {
        let message = serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
        within("ws send", by_header.send(Message::text(message))).await.unwrap();
        // First the fixes others committed before, then this batch's reply.
        loop {
            let reply = next_json(&mut by_header).await;
            match reply["type"].as_str() {
                Some("fix") => own_replies.push(serde_json::from_value::<Fix>(reply["fix"].clone()).unwrap()),
                Some("fixes") => {
                    let fixes: Vec<Fix> = serde_json::from_value(reply["fixes"].clone()).unwrap();
                    assert_eq!(fixes.len(), chunk.len());
                    own_replies.extend(fixes.iter().cloned());
                    posted.extend(fixes);
                    break;
                }
                _ => panic!("unexpected {reply}"),
            }
        }
    }
    assert_eq!(posted.len(), epochs.len());
    assert_eq!(own_replies, posted, "the posting socket saw every fix once, in order");
    let a = read_fixes(&mut by_query, epochs.len()).await;
    let b = read_fixes(&mut by_protocol, epochs.len()).await;
    assert_eq!(a, posted, "subscriber sees every fix, whoever posted it");
    assert_eq!(b, posted, "second subscriber sees the same fixes");
    let error = distance(&b.last().unwrap().position, truth.last().unwrap());
    assert!(error < 0.01, "final error {error} m");

    // A refused batch on the socket: an error message, and the session is unchanged.
    let stale = serde_json::to_string(&wire::Batch { epochs: vec![epochs[0].clone()], idempotency_key: None }).unwrap();
    within("ws send", by_header.send(Message::text(stale))).await.unwrap();
    let reply = next_json(&mut by_header).await;
    assert_eq!(reply["type"], "error");
    assert_eq!(reply["error"]["code"], "non_monotonic_time");
    assert_eq!(reply["error"]["details"]["path"], "epochs[0].t");
    within("ws send", by_header.send(Message::text("{\"epochs\": [}"))).await.unwrap();
    assert_eq!(next_json(&mut by_header).await["error"]["code"], "invalid_json");

    let metrics = server.metrics().await;
    assert!(metrics.contains("riccati_pnt_websockets_open 3\n"), "{metrics}");
    assert!(metrics.contains("riccati_pnt_rejected_requests_total{reason=\"non_monotonic_time\"} 1\n"), "{metrics}");

    // Deleting the session closes its sockets normally.
    let request = server.http.delete(server.url(&format!("/v1/sessions/{id}"))).bearer_auth(&token);
    assert_eq!(server.send(request).await.0, StatusCode::NO_CONTENT);
    for ws in [&mut by_header, &mut by_query, &mut by_protocol] {
        match within("close", ws.next()).await {
            Some(Ok(Message::Close(Some(frame)))) => assert_eq!(frame.code, CloseCode::Normal),
            other => panic!("expected a close frame, got {other:?}"),
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn real_station_posted_as_ndjson_like_curl() {
    let server = Server::default().await;
    let reference = crate::support::reference_position("nya1_2024124");
    let truth = reference.to_vec();
    // The Earth-frame outputs on (docs/service.md's session): east/north/up error to the
    // station's reference, NMEA.
    let session: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("sessions/gnss-nya1-outputs.json")).unwrap()).unwrap();
    assert_eq!(session["output"]["reference_position"], json!(truth));
    let (status, created) = server.post_json("/v1/sessions", None, &session.to_string()).await;
    assert_eq!(status, StatusCode::CREATED, "{created}");
    let (id, token) = (created["id"].as_str().unwrap(), created["token"].as_str().unwrap());
    let mut ws = subscribe(&server, id, token).await;

    let file = std::fs::read(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let request = server
        .http
        .post(server.url(&format!("/v1/sessions/{id}/measurements")))
        .bearer_auth(token)
        .header("content-type", "application/x-ndjson")
        .body(file);
    let (status, reply) = server.send(request).await;
    assert_eq!(status, StatusCode::OK, "{reply}");
    let fixes: Vec<Fix> = serde_json::from_value(reply["fixes"].clone()).unwrap();
    assert_eq!(fixes.len(), 120);
    let error = distance(&fixes.last().unwrap().position, &truth);
    assert!(error < 10.0, "NYA1 final fix {error} m from the reference");
    for (k, fix) in fixes.iter().enumerate() {
        let enu = fix.enu_error.as_ref().expect("enu_error on every fix");
        let expected = crate::support::enu_offset(&reference, &fix.position);
        assert!((enu.east - expected[0]).abs() < 1e-6 && (enu.up - expected[2]).abs() < 1e-6, "{enu:?}");
        assert!((enu.distance - distance(&fix.position, &truth)).abs() < 1e-6);
        // The same sentences as the library's NMEA writer, the previous fix giving RMC's speed.
        let previous = k.checked_sub(1).map(|p| &fixes[p]);
        assert_eq!(fix.nmea.as_deref(), Some(&riccati_pnt::gnss::output::nmea_sentences(fix, previous)[..]));
    }
    assert_eq!(read_fixes(&mut ws, 120).await, fixes, "the stream carries the same fixes, NMEA and all");

    // A bad line is named by its epoch index and line number.
    let mut lines: Vec<String> = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl"))
        .unwrap()
        .lines()
        .take(3)
        .map(str::to_string)
        .collect();
    lines[1] = lines[1].replacen("\"range\": ", "\"range\": \"oops\", \"x\": ", 1);
    let request = server
        .http
        .post(server.url(&format!("/v1/sessions/{id}/measurements")))
        .bearer_auth(token)
        .header("content-type", "application/x-ndjson")
        .body(lines.join("\n"));
    let (status, reply) = server.send(request).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{reply}");
    assert_eq!(reply["error"]["details"]["path"], "epochs[1].satellites[0].range");
    assert_eq!(reply["error"]["details"]["line"], 2);
    server.stop().await;
}

/// One valid epoch of the static GPS scenario, as JSON, at index `i`.
fn epoch_json(epochs: &[Epoch], i: usize) -> Value {
    serde_json::to_value(&epochs[i]).unwrap()
}

fn batch(epochs: Vec<Value>) -> String {
    json!({ "epochs": epochs }).to_string()
}

#[tokio::test(flavor = "multi_thread")]
async fn every_bad_input_class_gets_its_status_code_and_path_and_changes_nothing() {
    let server = Server::default().await;
    let (epochs, _) = gps_static();
    let (id, token) = server.create(&static_session()).await;
    let (control_id, control_token) = server.create(&static_session()).await;
    let measurements = format!("/v1/sessions/{id}/measurements");
    let first = server.post_epochs(&id, &token, &epochs[..1]).await;
    let (_, before) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;

    let e1 = epoch_json(&epochs, 1);
    let with = |f: &dyn Fn(&mut Value)| {
        let mut e = e1.clone();
        f(&mut e);
        e
    };
    let mut long: Vec<Value> = (1..=18).map(|i| epoch_json(&epochs, i)).collect();
    long[17]["satellites"][3]["range"] = json!(-1e10);
    let cases: Vec<(&str, String, u16, &str, Option<&str>)> = vec![
        ("malformed JSON", "{\"epochs\": [".into(), 400, "invalid_json", Some("epochs")),
        (
            "NaN literal",
            "{\"epochs\": [{\"t\": NaN, \"satellites\": []}]}".into(),
            400,
            "invalid_json",
            Some("epochs[0].t"),
        ),
        ("wrong type", batch(vec![with(&|e| e["t"] = json!("soon"))]), 400, "invalid_field", Some("epochs[0].t")),
        (
            "missing field",
            batch(vec![with(&|e| e["satellites"][2].as_object_mut().unwrap().clear())]),
            400,
            "invalid_field",
            Some("epochs[0].satellites[2].id"),
        ),
        (
            "unknown field",
            batch(vec![with(&|e| e["colour"] = json!("red"))]),
            400,
            "invalid_field",
            Some("epochs[0].colour"),
        ),
        ("not a batch", "[1, 2]".into(), 400, "invalid_field", Some("[0]")),
        (
            "infinite number",
            batch(vec![e1.clone()]).replacen("\"range\":", "\"range\":1e999,\"_\":", 1),
            422,
            "invalid_value",
            Some("epochs[0].satellites[0].range"),
        ),
        (
            "absurd range",
            batch(vec![with(&|e| e["satellites"][0]["range"] = json!(1e12))]),
            422,
            "invalid_value",
            Some("epochs[0].satellites[0].range"),
        ),
        (
            "absurd velocity",
            batch(vec![with(&|e| e["velocity"] = json!([1e9, 0.0, 0.0]))]),
            422,
            "invalid_value",
            Some("epochs[0].velocity"),
        ),
        (
            "wrong dimension",
            batch(vec![with(&|e| e["satellites"][1]["position"] = json!([1.0, 2.0]))]),
            422,
            "wrong_dimension",
            Some("epochs[0].satellites[1].position"),
        ),
        (
            // Beyond the three components a vector holds inline.
            "too many components",
            batch(vec![with(&|e| e["satellites"][2]["position"] = json!([1.0, 2.0, 3.0, 4.0, 5.0]))]),
            422,
            "wrong_dimension",
            Some("epochs[0].satellites[2].position"),
        ),
        (
            "duplicate satellite",
            batch(vec![with(&|e| {
                let s = e["satellites"][0]["id"].clone();
                e["satellites"][1]["id"] = s;
            })]),
            422,
            "duplicate_satellite",
            Some("epochs[0].satellites[1].id"),
        ),
        (
            "time not after the session's",
            batch(vec![epoch_json(&epochs, 0)]),
            422,
            "non_monotonic_time",
            Some("epochs[0].t"),
        ),
        (
            "time not increasing in the batch",
            batch(vec![e1.clone(), e1.clone()]),
            422,
            "non_monotonic_time",
            Some("epochs[1].t"),
        ),
        (
            "no satellites",
            batch(vec![with(&|e| e["satellites"] = json!([]))]),
            422,
            "too_few_satellites",
            Some("epochs[0].satellites"),
        ),
        ("bad value deep in a batch", batch(long), 422, "invalid_value", Some("epochs[17].satellites[3].range")),
    ];
    for (name, body, status, code, path) in &cases {
        let (got, reply) = server.post_json(&measurements, Some(&token), body).await;
        let error: ErrorBody = serde_json::from_value(reply.clone()).unwrap_or_else(|e| panic!("{name}: {e}: {reply}"));
        assert_eq!((got.as_u16(), error.error.code.as_str()), (*status, *code), "{name}: {reply}");
        assert_eq!(error.error.details.get("path").and_then(Value::as_str), *path, "{name}: {reply}");
        assert!(!error.error.message.is_empty());
    }
    let request = server
        .http
        .post(server.url(&measurements))
        .bearer_auth(&token)
        .header("content-type", "text/plain")
        .body(batch(vec![e1.clone()]));
    let (status, reply) = server.send(request).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (415, Some("unsupported_media_type")));

    // Nothing changed: same counters (but the refusals), same last fix; the next good batch
    // gives exactly the fix a session that never saw the bad ones gives.
    let (_, after) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(after["last_t"], before["last_t"]);
    assert_eq!(after["last_fix"], before["last_fix"]);
    assert_eq!(after["counters"]["epochs"], 1);
    assert_eq!(after["history_len"], 1);
    assert_eq!(after["counters"]["rejected_batches"], 9, "batches refused by the session itself");
    assert_eq!(server.post_epochs(&control_id, &control_token, &epochs[..1]).await, first);
    let next = server.post_epochs(&id, &token, &epochs[1..5]).await;
    assert_eq!(next, server.post_epochs(&control_id, &control_token, &epochs[1..5]).await, "batches are atomic");

    // Session objects.
    let sessions: Vec<(&str, Value, u16, &str, &str)> = vec![
        ("unknown model", json!({"model": "kalman", "dimension": 3}), 422, "unknown_model", "model"),
        ("dimension", json!({"model": "clock_bias", "dimension": 4}), 422, "wrong_dimension", "dimension"),
        ("wrong type", json!({"model": "clock_bias", "dimension": "3"}), 400, "invalid_field", "dimension"),
        (
            "initial position",
            json!({"model": "clock_bias", "dimension": 3, "initial": {"position": [1, 2]}}),
            422,
            "wrong_dimension",
            "initial.position",
        ),
        (
            "k below 0.5",
            json!({"model": "clock_bias", "dimension": 3, "tuning": {"paper": {"k": 0.3, "p0": 1, "q": 1, "v": 0.01}}}),
            422,
            "invalid_tuning",
            "tuning",
        ),
        (
            "indefinite P(0)",
            json!({"model": "clock_bias", "dimension": 3, "tuning": {"paper": {"p0": [1, 1, -1, 1, 1], "q": 1, "v": 0.01}}}),
            422,
            "invalid_tuning",
            "tuning",
        ),
        (
            "asymmetric V",
            json!({"model": "clock_bias", "dimension": 2, "tuning": {"paper": {"p0": 1, "q": 1, "v": [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}}}),
            422,
            "invalid_tuning",
            "tuning",
        ),
    ];
    for (name, body, status, code, path) in &sessions {
        let (got, reply) = server.post_json("/v1/sessions", None, &body.to_string()).await;
        assert_eq!((got.as_u16(), reply["error"]["code"].as_str()), (*status, Some(*code)), "{name}: {reply}");
        let at = reply["error"]["details"]["path"].as_str().unwrap_or("");
        assert!(at.starts_with(path), "{name}: path {at}, {reply}");
    }
    let (status, reply) = server.post_json("/v1/sessions", None, "{\"model\": ").await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (400, Some("invalid_json")));

    // The stateless uniqueness check.
    let query = std::fs::read_to_string(fixture("sessions/check-unique.json")).unwrap();
    let (status, report) = server.post_json("/v1/uniqueness", None, &query).await;
    assert_eq!(status, StatusCode::OK, "{report}");
    let report: wire::Uniqueness = serde_json::from_value(report).unwrap();
    assert_eq!(report.verdict, "unique");
    let (status, reply) =
        server.post_json("/v1/uniqueness", None, "{\"position\": [1, 2, 3, 4], \"satellites\": []}").await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (422, Some("wrong_dimension")), "{reply}");
    let (status, reply) = server.post_json("/v1/uniqueness", None, "{\"position\": [1, 2, 3]}").await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (400, Some("invalid_field")), "{reply}");

    // Odd requests: no panic, a JSON error each.
    let deep = format!("{}{}", "[".repeat(10_000), "]".repeat(10_000));
    let (status, reply) = server.post_json(&measurements, Some(&token), &deep).await;
    assert_eq!(status.as_u16(), 400, "{reply}");
    for query in ["after=abc", "after=NaN", "limit=0", "limit=99999999999999999999999", "limit=-1"] {
        let (status, reply) = server.get(&format!("/v1/sessions/{id}/fixes?{query}"), Some(&token)).await;
        assert_eq!(
            (status.as_u16(), reply["error"]["code"].as_str()),
            (400, Some("invalid_query")),
            "{query}: {reply}"
        );
    }
    let (status, reply) = server.get(&format!("/v1/sessions/{id}/stream"), Some(&token)).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (400, Some("websocket_required")), "{reply}");
    let (status, reply) = server.get("/v2/anything", None).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (404, Some("not_found")));
    let (status, reply) = server.send(server.http.put(server.url("/v1/sessions"))).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (405, Some("method_not_allowed")));
    let (status, health) = server.get("/healthz", None).await;
    assert_eq!((status, health["status"].as_str()), (StatusCode::OK, Some("ok")));

    let metrics = server.metrics().await;
    for (code, n) in [("non_monotonic_time", 2), ("invalid_tuning", 3), ("invalid_query", 5), ("not_found", 1)] {
        let line = format!("riccati_pnt_rejected_requests_total{{reason=\"{code}\"}} {n}\n");
        assert!(metrics.contains(&line), "{line}{metrics}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn tokens_are_required_and_never_reveal_whether_a_session_exists() {
    let server = Server::default().await;
    let (id, token) = server.create(&static_session()).await;
    let (other_id, other_token) = server.create(&static_session()).await;
    assert_eq!(token.len(), 64, "256-bit hex tokens");
    assert!(token.bytes().all(|b| b.is_ascii_hexdigit()));
    assert_ne!(token, other_token);
    let unknown = "00000000deadbeef";

    let (epochs, _) = gps_static();
    let body = serde_json::to_string(&wire::Batch { epochs: epochs[..2].to_vec(), idempotency_key: None }).unwrap();
    let mut replies = Vec::new();
    for (sid, presented) in [
        (id.as_str(), None),
        (id.as_str(), Some("wrong")),
        (id.as_str(), Some(other_token.as_str())),
        (id.as_str(), Some(&token[..63])),
        (unknown, Some(token.as_str())),
        (unknown, None),
    ] {
        let requests = [
            server.http.get(server.url(&format!("/v1/sessions/{sid}"))),
            server.http.delete(server.url(&format!("/v1/sessions/{sid}"))),
            server.http.get(server.url(&format!("/v1/sessions/{sid}/fixes"))),
            server.http.get(server.url(&format!("/v1/sessions/{sid}/fixes?token={token}"))),
            server.http.post(server.url(&format!("/v1/sessions/{sid}/measurements"))).body(body.clone()),
        ];
        for request in requests {
            let request = match presented {
                Some(t) => request.bearer_auth(t),
                None => request,
            };
            let response = within("request", request.send()).await.unwrap();
            let status = response.status();
            let headers: Vec<String> = response.headers().keys().map(|k| k.to_string()).collect();
            replies.push((status, headers, within("body", response.text()).await.unwrap()));
        }
        // WebSocket: refused before the upgrade with the same answer.
        let url = server.ws_url(&format!("/v1/sessions/{sid}/stream"));
        let url = match presented {
            Some(t) => format!("{url}?token={t}"),
            None => url,
        };
        match ws_connect(ws_request(&url, None)).await {
            Err(tungstenite::Error::Http(response)) => {
                assert_eq!(response.status().as_u16(), 404);
                let body = response.body().as_deref().map(String::from_utf8_lossy).unwrap_or_default();
                assert!(body.contains("session_not_found"), "{body}");
            }
            other => panic!("expected a refused upgrade, got {:?}", other.map(|_| ())),
        }
    }
    let (status, headers, text) = &replies[0];
    assert_eq!(*status, StatusCode::NOT_FOUND);
    assert!(text.contains("\"session_not_found\""), "{text}");
    for reply in &replies {
        assert_eq!((&reply.0, &reply.2), (status, text), "every refusal is the same");
        let mut names = reply.1.clone();
        names.retain(|h| h != "date");
        let mut expected = headers.clone();
        expected.retain(|h| h != "date");
        assert_eq!(names, expected);
    }
    // The sessions are untouched, and the right token works, in any case of "Bearer".
    for (sid, t) in [(&id, &token), (&other_id, &other_token)] {
        let request =
            server.http.get(server.url(&format!("/v1/sessions/{sid}"))).header("authorization", format!("bEaReR {t}"));
        let (status, info) = server.send(request).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(info["counters"]["epochs"], 0);
    }
    // A subprotocol token without the service's protocol is refused by a strict client.
    let url = server.ws_url(&format!("/v1/sessions/{id}/stream"));
    let only_token = ws_request(&url, Some(("sec-websocket-protocol", format!("bearer.{token}"))));
    assert!(ws_connect(only_token).await.is_err(), "the server never echoes the token entry");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn limits_refuse_oversized_bodies_batches_epochs_and_messages() {
    let limits =
        Limits { max_body_bytes: 64 * 1024, max_epochs_per_batch: 10, max_satellites_per_epoch: 8, ..Limits::DEFAULT };
    let server = Server::start(limits).await;
    let (epochs, _) = gps_static();
    let (id, token) = server.create(&static_session()).await;
    let measurements = format!("/v1/sessions/{id}/measurements");

    let huge = format!("{{\"epochs\": [], \"pad\": \"{}\"}}", "x".repeat(100 * 1024));
    let (status, reply) = server.post_json(&measurements, Some(&token), &huge).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (413, Some("body_too_large")), "{reply}");
    assert_eq!(reply["error"]["details"]["limit"], 64 * 1024);

    let eleven: Vec<Value> = (0..11).map(|i| epoch_json(&epochs, i)).collect();
    let (status, reply) = server.post_json(&measurements, Some(&token), &batch(eleven.clone())).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (413, Some("batch_too_large")), "{reply}");
    assert_eq!(reply["error"]["details"]["path"], "epochs");
    let ndjson: Vec<String> = eleven.iter().map(Value::to_string).collect();
    let request = server
        .http
        .post(server.url(&measurements))
        .bearer_auth(&token)
        .header("content-type", "application/x-ndjson")
        .body(ndjson.join("\n"));
    let (status, reply) = server.send(request).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (413, Some("batch_too_large")), "{reply}");

    let mut crowded = epoch_json(&epochs, 0);
    let sats = crowded["satellites"].as_array().unwrap().clone();
    let mut many = sats.clone();
    for (i, s) in sats.iter().cycle().take(9 - sats.len().min(9)).enumerate() {
        let mut s = s.clone();
        s["id"] = json!(format!("X{i}"));
        many.push(s);
    }
    crowded["satellites"] = json!(many);
    let (status, reply) = server.post_json(&measurements, Some(&token), &batch(vec![crowded])).await;
    assert_eq!((status.as_u16(), reply["error"]["code"].as_str()), (413, Some("batch_too_large")), "{reply}");
    assert_eq!(reply["error"]["details"]["path"], "epochs[0].satellites");

    // A WebSocket message over the limit closes the socket with 1009.
    let mut ws = subscribe(&server, &id, &token).await;
    within("ws send", ws.send(Message::text(huge))).await.unwrap();
    let mut closed = None;
    for _ in 0..10 {
        match within("ws close", ws.next()).await {
            Some(Ok(Message::Close(frame))) => {
                closed = frame;
                break;
            }
            Some(Ok(_)) => continue,
            _ => break,
        }
    }
    assert_eq!(closed.map(|f| f.code), Some(CloseCode::Size));

    // Nothing was applied.
    let (_, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(info["counters"]["epochs"], 0);
    let metrics = server.metrics().await;
    assert!(metrics.contains("riccati_pnt_rejected_requests_total{reason=\"batch_too_large\"} 3\n"), "{metrics}");
    assert!(metrics.contains("riccati_pnt_rejected_requests_total{reason=\"body_too_large\"} 1\n"), "{metrics}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_lagging_subscriber_is_told_what_it_missed_and_can_resync() {
    // Small kernel buffers on both ends, so the slow reader's socket fills after a few fixes.
    let limits =
        Limits { stream_capacity: 64, history_len: 4096, tcp_send_buffer_bytes: Some(16 * 1024), ..Limits::DEFAULT };
    let server = Server::start(limits).await;
    let cfg = ScenarioConfig { duration_s: 1999.0, ..ScenarioConfig::default_for("gps-static").unwrap() };
    let epochs: Vec<Epoch> = generate_3d("gps-static", &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect();
    let mut session = static_session();
    session["diagnostics"]["uniqueness_every"] = json!(0);
    let (id, token) = server.create(&session).await;

    // A subscriber with a tiny receive window that reads nothing while 2000 fixes are made.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = within("tcp", socket.connect(server.running.local_addr())).await.unwrap();
    let url = server.ws_url(&format!("/v1/sessions/{id}/stream"));
    let request = ws_request(&url, Some(("authorization", format!("Bearer {token}"))));
    let (mut slow, _) =
        within("ws", tokio_tungstenite::client_async(request, MaybeTlsStream::Plain(stream))).await.unwrap();
    assert_eq!(next_json(&mut slow).await["type"], "subscribed");
    // A subscriber alongside that reads each batch before the next is posted sees everything:
    // the slow one holds back nobody.
    let mut fast = subscribe(&server, &id, &token).await;
    let mut posted = Vec::new();
    for chunk in epochs.chunks(50) {
        let fixes = server.post_epochs(&id, &token, chunk).await;
        assert_eq!(read_fixes(&mut fast, fixes.len()).await, fixes);
        posted.extend(fixes);
    }
    assert_eq!(posted.len(), 2000);

    // Now read the slow socket: some fixes, a `lagged` notice, and the stream again.
    let last_t = posted.last().unwrap().t;
    let mut seen: Vec<f64> = Vec::new();
    let mut notices = Vec::new();
    for _ in 0..5000 {
        let message = next_json(&mut slow).await;
        match message["type"].as_str() {
            Some("fix") => seen.push(message["fix"]["t"].as_f64().unwrap()),
            Some("lagged") => notices.push(message),
            _ => panic!("unexpected {message}"),
        }
        if seen.last() == Some(&last_t) {
            break;
        }
    }
    assert_eq!(seen.last(), Some(&last_t), "the stream carries on after the lag");
    assert!(!notices.is_empty(), "no lag notice; saw {} fixes", seen.len());
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "fixes stay in order");
    let missed: u64 = notices.iter().map(|n| n["missed"].as_u64().unwrap()).sum();
    assert!(missed > 0);
    assert_eq!(seen.len() as u64 + missed, 2000, "every fix was either delivered or counted as missed");

    // Resync from the first notice: the history fills every gap.
    let mut recovered = seen.clone();
    let mut after = notices[0]["resync_from_t"].as_f64().unwrap_or(f64::MIN);
    for _ in 0..10 {
        let (status, page) = server.get(&format!("/v1/sessions/{id}/fixes?after={after}"), Some(&token)).await;
        assert_eq!(status, StatusCode::OK);
        let ts: Vec<f64> = page["fixes"].as_array().unwrap().iter().map(|f| f["t"].as_f64().unwrap()).collect();
        recovered.extend(&ts);
        if page["more"] != true {
            break;
        }
        after = *ts.last().unwrap();
    }
    recovered.sort_by(f64::total_cmp);
    recovered.dedup();
    let all: Vec<f64> = posted.iter().map(|f| f.t).collect();
    assert_eq!(recovered, all, "stream plus history give every fix");
    let metrics = server.metrics().await;
    assert!(metrics.contains(&format!("riccati_pnt_websocket_missed_fixes_total {missed}\n")), "{metrics}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn shutdown_closes_open_websockets_and_stops() {
    let server = Server::default().await;
    let (id, token) = server.create(&static_session()).await;
    let mut a = subscribe(&server, &id, &token).await;
    let mut b = subscribe(&server, &id, &token).await;
    let addr = server.running.local_addr();
    server.running.shutdown();
    for ws in [&mut a, &mut b] {
        match within("close frame", ws.next()).await {
            Some(Ok(Message::Close(Some(frame)))) => assert_eq!(frame.code, CloseCode::Away),
            other => panic!("expected a close frame, got {other:?}"),
        }
    }
    within("join", server.running.join()).await.expect("clean shutdown");
    assert!(TcpStream::connect(addr).await.is_err(), "nothing listens any more");
}

#[tokio::test(flavor = "multi_thread")]
async fn sessions_run_in_parallel_and_posts_to_one_session_serialise() {
    let limits = Limits { max_epochs_per_batch: 4000, stream_capacity: 4096, history_len: 4096, ..Limits::DEFAULT };
    let server = std::sync::Arc::new(Server::start(limits).await);
    let (epochs, _) = gps_static();
    // The reply bodies of an in-process session fed the same batches, byte for byte.
    let reference: Vec<String> = {
        let config: wire::SessionConfig = serde_json::from_value(static_session()).unwrap();
        let mut session = riccati_pnt::session::Session::new(config).unwrap();
        let mut fixes = |chunk: &[Epoch]| session.process_batch(chunk).unwrap();
        let mut bodies = Vec::new();
        // The server reads the epochs from JSON text: so does the reference (serde_json's
        // parser may round the last bit of a float differently from the original).
        let parsed: Vec<Epoch> =
            epochs.iter().map(|e| serde_json::from_str(&serde_json::to_string(e).unwrap()).unwrap()).collect();
        for chunk in parsed.chunks(10) {
            let texts: Vec<String> = fixes(chunk).iter().map(|f| serde_json::to_string(f).unwrap()).collect();
            bodies.push(format!("{{\"fixes\":[{}]}}", texts.join(",")));
        }
        bodies
    };

    // Four sessions fed at once give exactly the fixes of an in-process session.
    let mut tasks = Vec::new();
    for _ in 0..4 {
        let server = server.clone();
        let epochs = epochs.clone();
        tasks.push(tokio::spawn(async move {
            let (id, token) = server.create(&static_session()).await;
            let mut bodies = Vec::new();
            for chunk in epochs.chunks(10) {
                let body =
                    serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
                let request = server
                    .http
                    .post(server.url(&format!("/v1/sessions/{id}/measurements")))
                    .bearer_auth(&token)
                    .header("content-type", "application/json")
                    .body(body);
                let response = within("post", request.send()).await.unwrap();
                assert_eq!(response.status(), StatusCode::OK);
                bodies.push(within("body", response.text()).await.unwrap());
            }
            bodies
        }));
    }
    for task in tasks {
        let bodies = within("session task", task).await.unwrap();
        assert_eq!(bodies.len(), reference.len());
        for (i, (got, want)) in bodies.iter().zip(&reference).enumerate() {
            assert!(got == want, "batch {i}: the server's reply differs from the in-process session's");
        }
    }

    // Eight posts of one epoch each to one session, all at once: whatever the arrival order,
    // the ones accepted were applied one after another with t increasing; the rest were refused
    // as non-monotonic, and nothing else happened.
    let (id, token) = server.create(&static_session()).await;
    let mut tasks = Vec::new();
    for epoch in epochs[..8].iter().cloned() {
        let (server, id, token) = (server.clone(), id.clone(), token.clone());
        tasks.push(tokio::spawn(async move {
            let body = serde_json::to_string(&wire::Batch { epochs: vec![epoch], idempotency_key: None }).unwrap();
            server.post_json(&format!("/v1/sessions/{id}/measurements"), Some(&token), &body).await
        }));
    }
    let mut accepted = 0;
    for task in tasks {
        let (status, reply) = within("post", task).await.unwrap();
        match status.as_u16() {
            200 => accepted += 1,
            422 => assert_eq!(reply["error"]["code"], "non_monotonic_time"),
            other => panic!("{other}: {reply}"),
        }
    }
    let (_, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(info["counters"]["epochs"], accepted);
    assert_eq!(info["counters"]["rejected_batches"], 8 - accepted);
    let (_, page) = server.get(&format!("/v1/sessions/{id}/fixes"), Some(&token)).await;
    let ts: Vec<f64> = page["fixes"].as_array().unwrap().iter().map(|f| f["t"].as_f64().unwrap()).collect();
    assert_eq!(ts.len(), accepted as usize);
    assert!(ts.windows(2).all(|w| w[0] < w[1]));

    // A large batch on one session does not hold up another session's small one.
    let cfg = ScenarioConfig { duration_s: 3999.0, ..ScenarioConfig::default_for("gps-static").unwrap() };
    let big: Vec<Epoch> = generate_3d("gps-static", &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect();
    let mut heavy_session = static_session();
    heavy_session["diagnostics"]["uniqueness_every"] = json!(1);
    let (heavy_id, heavy_token) = server.create(&heavy_session).await;
    let (light_id, light_token) = server.create(&static_session()).await;
    let heavy = {
        let server = server.clone();
        tokio::spawn(async move { server.post_epochs(&heavy_id, &heavy_token, &big).await.len() })
    };
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(server.post_epochs(&light_id, &light_token, &epochs[..1]).await.len(), 1);
    let (status, _) = server.get("/healthz", None).await;
    assert_eq!(status, StatusCode::OK);
    assert!(!heavy.is_finished(), "the small request finished while the large batch was still running");
    assert_eq!(within("heavy", heavy).await.unwrap(), 4000);
}

/// `api/openapi.yaml` and `api/websocket.md` against the code: every route served is in the
/// spec and vice versa, the error codes are the server's, every example decodes with the real
/// Rust types (strictly, like a request body), and live responses of every route validate
/// against their schemas with no undocumented field — and every documented field of them shows
/// up in some live response.
mod spec {
    use std::collections::{BTreeMap, BTreeSet};

    use riccati_pnt::wire::service::{
        FixPage, FixesReply, Health, ServerMessage, SessionCreated, SessionInfo, SessionList,
    };
    use riccati_pnt::wire::{
        Batch, CheckQuery, ErrorBody, NavigationReply, ObservationsReply, RawBatch, SessionConfig, Uniqueness,
    };
    use serde_json::{Map, Value, json};
    use yaml_rust2::{Yaml, YamlLoader};

    use super::*;

    fn to_json(yaml: &Yaml) -> Value {
        match yaml {
            Yaml::Real(text) => json!(text.parse::<f64>().expect("a YAML float")),
            Yaml::Integer(i) => json!(i),
            Yaml::String(s) => json!(s),
            Yaml::Boolean(b) => json!(b),
            Yaml::Array(items) => Value::Array(items.iter().map(to_json).collect()),
            Yaml::Hash(map) => Value::Object(
                map.iter()
                    .map(|(k, v)| {
                        let key = match k {
                            Yaml::String(s) => s.clone(),
                            Yaml::Integer(i) => i.to_string(),
                            other => panic!("unsupported YAML key {other:?}"),
                        };
                        (key, to_json(v))
                    })
                    .collect(),
            ),
            Yaml::Null => Value::Null,
            other => panic!("unsupported YAML node {other:?}"),
        }
    }

    /// The spec as JSON.
    pub fn openapi() -> Value {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
        let docs = YamlLoader::load_from_str(&text).expect("api/openapi.yaml parses");
        to_json(&docs[0])
    }

    /// Checks values against the spec's schemas (the subset of JSON Schema the spec uses).
    pub struct Validator {
        doc: Value,
        /// `Schema.property` seen in some validated value.
        pub covered: BTreeSet<String>,
        /// Named schemas entered.
        pub reached: BTreeSet<String>,
    }

    impl Validator {
        pub fn new() -> Self {
            Self { doc: openapi(), covered: BTreeSet::new(), reached: BTreeSet::new() }
        }

        fn schema(&self, name: &str) -> Value {
            self.doc["components"]["schemas"].get(name).unwrap_or_else(|| panic!("no schema {name}")).clone()
        }

        /// Validate `value` against schema `name`; `closed`: refuse fields the schema does not
        /// declare even where it allows others (for the server's own replies).
        pub fn check(&mut self, name: &str, value: &Value, closed: bool) {
            let schema = json!({"$ref": format!("#/components/schemas/{name}")});
            if let Err(e) = self.walk(&schema, value, "$", closed, None) {
                panic!("{name} does not match the spec: {e}\n{value}");
            }
        }

        fn walk(
            &mut self,
            schema: &Value,
            value: &Value,
            at: &str,
            closed: bool,
            owner: Option<&str>,
        ) -> Result<(), String> {
            if let Some(reference) = schema.get("$ref").and_then(Value::as_str) {
                let name = reference.strip_prefix("#/components/schemas/").ok_or(format!("bad $ref {reference}"))?;
                self.reached.insert(name.to_string());
                let target = self.schema(name);
                return self.walk(&target, value, at, closed, Some(name));
            }
            for key in ["anyOf", "oneOf"] {
                if let Some(branches) = schema.get(key).and_then(Value::as_array) {
                    let mut errors = Vec::new();
                    for branch in branches {
                        let (covered, reached) = (self.covered.clone(), self.reached.clone());
                        match self.walk(branch, value, at, closed, owner) {
                            Ok(()) => return Ok(()),
                            Err(e) => {
                                errors.push(e);
                                (self.covered, self.reached) = (covered, reached);
                            }
                        }
                    }
                    return Err(format!("{at}: no branch of {key} matches: {errors:?}"));
                }
            }
            if let Some(expected) = schema.get("const")
                && expected != value
            {
                return Err(format!("{at}: expected {expected}"));
            }
            if let Some(options) = schema.get("enum").and_then(Value::as_array)
                && !options.contains(value)
            {
                return Err(format!("{at}: {value} not in {options:?}"));
            }
            if let (Some(pattern), Some(text)) = (schema.get("pattern").and_then(Value::as_str), value.as_str()) {
                let re = regex::Regex::new(pattern).map_err(|e| format!("{at}: bad pattern {pattern}: {e}"))?;
                if !re.is_match(text) {
                    return Err(format!("{at}: {text:?} does not match {pattern}"));
                }
            }
            if let Some(types) = schema.get("type") {
                let types: Vec<&str> = match types {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                    _ => return Err(format!("{at}: bad type in schema")),
                };
                let fits = |t: &str| match t {
                    "object" => value.is_object(),
                    "array" => value.is_array(),
                    "string" => value.is_string(),
                    "number" => value.is_number(),
                    "integer" => value.is_u64() || value.is_i64(),
                    "boolean" => value.is_boolean(),
                    "null" => value.is_null(),
                    _ => false,
                };
                if !types.iter().any(|t| fits(t)) {
                    return Err(format!("{at}: {value} is not {types:?}"));
                }
            }
            if let Some(object) = value.as_object() {
                let properties = schema.get("properties").and_then(Value::as_object).cloned().unwrap_or_default();
                for required in schema.get("required").and_then(Value::as_array).into_iter().flatten() {
                    let key = required.as_str().unwrap_or_default();
                    if !object.contains_key(key) {
                        return Err(format!("{at}: missing required {key}"));
                    }
                }
                let open = schema.get("additionalProperties") == Some(&Value::Bool(true));
                for (key, item) in object {
                    match properties.get(key) {
                        Some(sub) => {
                            if let Some(owner) = owner {
                                self.covered.insert(format!("{owner}.{key}"));
                            }
                            self.walk(sub, item, &format!("{at}.{key}"), closed, None)?;
                        }
                        None => {
                            // An open object without declared fields (error `details`) takes
                            // anything; a schema without `properties` constrains no keys.
                            let allowed = if open {
                                !closed || properties.is_empty()
                            } else {
                                schema.get("properties").is_none() && !closed
                            };
                            if !allowed {
                                return Err(format!("{at}: undocumented field {key}"));
                            }
                        }
                    }
                }
            }
            if let (Some(items), Some(array)) = (schema.get("items"), value.as_array()) {
                for (i, item) in array.iter().enumerate() {
                    self.walk(items, item, &format!("{at}[{i}]"), closed, None)?;
                }
            }
            Ok(())
        }

        /// Every property of every schema reached, as `Schema.property`.
        pub fn documented(&self) -> BTreeSet<String> {
            let mut all = BTreeSet::new();
            for name in &self.reached {
                let schema = self.schema(name);
                for key in schema.get("properties").and_then(Value::as_object).into_iter().flat_map(Map::keys) {
                    all.insert(format!("{name}.{key}"));
                }
            }
            all
        }
    }

    /// Decode an example's value with the real type named by its `x-type`, as the server would.
    fn decode_as(kind: &str, value: &Value) -> Result<(), String> {
        let text = value.to_string();
        let strict = |r: Result<(), wire::FieldError>| r.map_err(|e| e.to_string());
        match kind {
            "SessionConfig" => strict(wire::decode::<SessionConfig>(&text).map(drop)),
            "Batch" => strict(wire::decode::<Batch>(&text).map(drop)),
            "CheckQuery" => strict(wire::decode::<CheckQuery>(&text).map(drop)),
            "Epoch" => strict(wire::decode::<Epoch>(&text).map(drop)),
            "SessionCreated" => strict(wire::decode::<SessionCreated>(&text).map(drop)),
            "SessionList" => strict(wire::decode::<SessionList>(&text).map(drop)),
            "SessionInfo" => strict(wire::decode::<SessionInfo>(&text).map(drop)),
            "FixesReply" => strict(wire::decode::<FixesReply>(&text).map(drop)),
            "FixPage" => strict(wire::decode::<FixPage>(&text).map(drop)),
            "Uniqueness" => strict(wire::decode::<Uniqueness>(&text).map(drop)),
            "Health" => strict(wire::decode::<Health>(&text).map(drop)),
            "ErrorBody" => strict(wire::decode::<ErrorBody>(&text).map(drop)),
            "ServerMessage" => strict(wire::decode::<ServerMessage>(&text).map(drop)),
            "RawBatch" => strict(wire::decode::<RawBatch>(&text).map(drop)),
            "ObservationsReply" => strict(wire::decode::<ObservationsReply>(&text).map(drop)),
            "NavigationReply" => strict(wire::decode::<NavigationReply>(&text).map(drop)),
            other => Err(format!("unknown x-type {other}")),
        }
    }

    #[test]
    fn routes_codes_and_references_match_the_code() {
        let doc = openapi();
        assert_eq!(doc["openapi"], "3.1.0");
        let mut documented = BTreeSet::new();
        for (path, item) in doc["paths"].as_object().unwrap() {
            for method in ["get", "post", "put", "patch", "delete"] {
                if item.get(method).is_some() {
                    documented.insert((method.to_uppercase(), path.clone()));
                }
            }
        }
        let served: BTreeSet<(String, String)> =
            server::ROUTES.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
        assert_eq!(documented, served, "api/openapi.yaml paths vs server::ROUTES");

        let statuses: BTreeMap<String, u64> = doc["components"]["schemas"]["ErrorCode"]["x-status"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
            .collect();
        let codes: BTreeMap<String, u64> =
            server::error::CODES.iter().map(|(c, s)| (c.to_string(), u64::from(*s))).collect();
        assert_eq!(statuses, codes, "ErrorCode x-status vs server::error::CODES");
        let listed: BTreeSet<String> = doc["components"]["schemas"]["ErrorCode"]["enum"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap().to_string())
            .collect();
        assert_eq!(listed, codes.keys().cloned().collect::<BTreeSet<_>>());

        // Every $ref resolves.
        fn refs(value: &Value, out: &mut Vec<String>) {
            match value {
                Value::Object(map) => {
                    if let Some(Value::String(r)) = map.get("$ref") {
                        out.push(r.clone());
                    }
                    map.values().for_each(|v| refs(v, out));
                }
                Value::Array(items) => items.iter().for_each(|v| refs(v, out)),
                _ => {}
            }
        }
        let mut all = Vec::new();
        refs(&doc, &mut all);
        for reference in all {
            let pointer = reference.strip_prefix('#').unwrap_or_else(|| panic!("external $ref {reference}"));
            assert!(doc.pointer(pointer).is_some(), "dangling $ref {reference}");
        }
        // The limits the spec names are the binary's defaults.
        let description = doc["info"]["description"].as_str().unwrap().split_whitespace().collect::<Vec<_>>().join(" ");
        let l = Limits::DEFAULT;
        for (flag, value) in [
            ("max-body-bytes", l.max_body_bytes),
            ("max-epochs-per-batch", l.max_epochs_per_batch),
            ("max-satellites-per-epoch", l.max_satellites_per_epoch),
            ("history-len", l.history_len),
            ("stream-capacity", l.stream_capacity),
            ("max-sessions", l.max_sessions),
            ("max-fixes-per-page", l.max_fixes_per_page),
            ("max-connections", l.max_connections),
            ("max-uri-bytes", l.max_uri_bytes),
            ("history-max-bytes", l.history_max_bytes),
            ("max-session-log-bytes", l.max_session_log_bytes),
            ("header-read-timeout-s", l.header_read_timeout.as_secs() as usize),
            ("body-read-timeout-s", l.body_read_timeout.as_secs() as usize),
            ("idle-timeout-s", l.idle_timeout.as_secs() as usize),
            ("write-timeout-s", l.write_timeout.as_secs() as usize),
            ("session-idle-expiry-s", l.session_idle_expiry.as_secs() as usize),
            ("create-burst", l.create_burst as usize),
            ("create-per-minute", l.create_per_minute as usize),
        ] {
            assert!(
                description.contains(&format!("`--{flag}` [{value}]")),
                "--{flag} [{value}] in the spec's description"
            );
        }
    }

    #[test]
    fn every_example_decodes_with_the_real_types_and_matches_its_schema() {
        let doc = openapi();
        let mut validator = Validator::new();
        let examples = doc["components"]["examples"].as_object().unwrap();
        assert!(examples.len() >= 15);
        for (name, example) in examples {
            let kind = example["x-type"].as_str().unwrap_or_else(|| panic!("example {name} has no x-type"));
            decode_as(kind, &example["value"]).unwrap_or_else(|e| panic!("example {name} ({kind}): {e}"));
            validator.check(kind, &example["value"], false);
        }
        // Examples are referenced where they are used, and every one is used.
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
        for name in examples.keys() {
            assert!(text.contains(&format!("#/components/examples/{name}'")), "example {name} is never used");
        }
        // The session files shipped in fixtures/ are valid sessions and match the schema.
        for file in ["gnss-default.json", "gnss-static.json", "gnss-rtcm-gmsd7.json", "paper-room.json", "room-2d.json"]
        {
            let text = std::fs::read_to_string(fixture(&format!("sessions/{file}"))).unwrap();
            decode_as("SessionConfig", &serde_json::from_str(&text).unwrap()).unwrap();
            validator.check("SessionConfig", &serde_json::from_str(&text).unwrap(), false);
        }
    }

    #[test]
    fn the_validator_refuses_what_the_spec_does_not_say() {
        Validator::new().check("Health", &json!({"status": "ok", "sessions": 1}), true);
        for bad in [
            json!({"status": "ok", "sessions": 1, "extra": true}),
            json!({"status": "fine", "sessions": 1}),
            json!({"status": "ok"}),
            json!({"status": "ok", "sessions": 1.5}),
        ] {
            let outcome = std::panic::catch_unwind(|| Validator::new().check("Health", &bad, true));
            assert!(outcome.is_err(), "accepted {bad}");
        }
        // String patterns are checked: an NMEA sentence without its checksum.
        let mut fix = openapi()["components"]["examples"]["FixPage"]["value"]["fixes"][0].clone();
        Validator::new().check("Fix", &fix, false);
        fix["nmea"][0] = json!("$GPGGA,000012.00,7855.77327,N");
        let outcome = std::panic::catch_unwind(|| Validator::new().check("Fix", &fix, false));
        assert!(outcome.is_err(), "accepted a sentence without a checksum");
    }

    /// The JSON blocks of `api/websocket.md`: (`server` or `client`, value).
    fn websocket_examples() -> Vec<(String, Value)> {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/websocket.md")).unwrap();
        let mut out = Vec::new();
        let mut lines = text.lines();
        while let Some(line) = lines.next() {
            if let Some(kind) = line.strip_prefix("```json ") {
                let body: Vec<&str> = lines.by_ref().take_while(|l| !l.starts_with("```")).collect();
                let value = serde_json::from_str(&body.join("\n")).unwrap_or_else(|e| panic!("websocket.md: {e}"));
                out.push((kind.trim().to_string(), value));
            }
        }
        out
    }

    #[test]
    fn websocket_messages_in_the_docs_decode_with_the_real_types() {
        let examples = websocket_examples();
        let mut validator = Validator::new();
        let mut kinds = BTreeSet::new();
        for (side, value) in &examples {
            match side.as_str() {
                "server" => {
                    decode_as("ServerMessage", value).unwrap_or_else(|e| panic!("{e}: {value}"));
                    validator.check("ServerMessage", value, false);
                    kinds.insert(value["type"].as_str().unwrap().to_string());
                }
                "client" => {
                    // An epoch batch, or raw observations for a GNSS session.
                    decode_as("Batch", value)
                        .or_else(|_| decode_as("RawBatch", value))
                        .unwrap_or_else(|e| panic!("{e}: {value}"));
                    validator.check("ClientMessage", value, false);
                }
                other => panic!("unknown block kind {other}"),
            }
        }
        let all: BTreeSet<String> =
            ["subscribed", "fix", "fixes", "observations", "lagged", "error"].iter().map(|s| s.to_string()).collect();
        assert_eq!(kinds, all, "every server message is shown in api/websocket.md");
        assert!(examples.iter().any(|(side, _)| side == "client"));
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn live_responses_of_every_route_match_the_spec() {
        let server = Server::default().await;
        let mut v = Validator::new();
        let mut seen_routes = BTreeSet::new();
        let mut note = |m: &str, p: &str| {
            seen_routes.insert((m.to_string(), p.to_string()));
        };

        // The dashboard page, at both its paths.
        for path in ["/", "/dashboard"] {
            let response = within("page", server.http.get(server.url(path)).send()).await.unwrap();
            assert_eq!(response.status(), StatusCode::OK);
            assert!(response.headers()["content-type"].to_str().unwrap().starts_with("text/html"));
            note("GET", path);
        }

        // A GNSS session (Earth-fixed: geodetic, HDOP/VDOP) with the second stage, and a paper one.
        let (epochs, truth) = gps_static();
        let body = json!({"model": "clock_bias", "dimension": 3, "frame": "ecef", "diagnostics": {"uniqueness_every": 1},
                          "output": {"reference_position": truth[0], "nmea": true}});
        let (status, created) = server.post_json("/v1/sessions", None, &body.to_string()).await;
        assert_eq!(status, StatusCode::CREATED);
        v.check("SessionCreated", &created, true);
        note("POST", "/v1/sessions");
        let (id, token) = (created["id"].as_str().unwrap().to_string(), created["token"].as_str().unwrap().to_string());
        let (status, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
        assert_eq!(status, StatusCode::OK);
        v.check("SessionInfo", &info, true);

        let url = server.ws_url(&format!("/v1/sessions/{id}/stream"));
        let mut ws = ws_connect(ws_request(&url, Some(("authorization", format!("Bearer {token}"))))).await.unwrap();
        note("GET", "/v1/sessions/{id}/stream");
        let hello = next_json(&mut ws).await;
        v.check("ServerMessage", &hello, true);

        let batch =
            serde_json::to_string(&wire::Batch { epochs: epochs[..3].to_vec(), idempotency_key: None }).unwrap();
        let (status, fixes) = server.post_json(&format!("/v1/sessions/{id}/measurements"), Some(&token), &batch).await;
        assert_eq!(status, StatusCode::OK);
        v.check("FixesReply", &fixes, true);
        note("POST", "/v1/sessions/{id}/measurements");
        for _ in 0..3 {
            let message = next_json(&mut ws).await;
            assert_eq!(message["type"], "fix");
            v.check("ServerMessage", &message, true);
        }
        let own = serde_json::to_string(&wire::Batch { epochs: epochs[3..5].to_vec(), idempotency_key: None }).unwrap();
        within("send", ws.send(Message::text(own))).await.unwrap();
        let reply = next_json(&mut ws).await;
        assert_eq!(reply["type"], "fixes");
        v.check("ServerMessage", &reply, true);
        within("send", ws.send(Message::text("{}"))).await.unwrap();
        let refusal = next_json(&mut ws).await;
        assert_eq!(refusal["type"], "error");
        v.check("ServerMessage", &refusal, true);

        let (_, page) = server.get(&format!("/v1/sessions/{id}/fixes?after=0&limit=2"), Some(&token)).await;
        v.check("FixPage", &page, true);
        note("GET", "/v1/sessions/{id}/fixes");
        let (_, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
        v.check("SessionInfo", &info, true);
        note("GET", "/v1/sessions/{id}");
        let (status, list) = server.get("/v1/sessions", Some(ADMIN)).await;
        assert_eq!(status, StatusCode::OK);
        v.check("SessionList", &list, true);
        note("GET", "/v1/sessions");

        let query = std::fs::read_to_string(fixture("sessions/check-unique.json")).unwrap();
        let (_, report) = server.post_json("/v1/uniqueness", None, &query).await;
        v.check("Uniqueness", &report, true);
        note("POST", "/v1/uniqueness");
        let (_, health) = server.get("/healthz", None).await;
        v.check("Health", &health, true);
        note("GET", "/healthz");
        let metrics = server.metrics().await;
        let description = openapi()["paths"]["/metrics"]["get"]["description"].as_str().unwrap().to_string();
        for line in metrics.lines().filter(|l| l.starts_with("# TYPE ")) {
            let name = line.split_whitespace().nth(2).unwrap();
            assert!(description.contains(&format!("`{name}")), "metric {name} is not documented");
        }
        note("GET", "/metrics");

        // Every error the routes can give is an ErrorBody.
        for (status, error) in [
            server.post_json(&format!("/v1/sessions/{id}/measurements"), Some(&token), "{\"epochs\": [1]}").await,
            server.post_json(&format!("/v1/sessions/{id}/measurements"), Some(&token), &batch).await,
            server.get(&format!("/v1/sessions/{id}"), None).await,
            server.get("/v1/sessions", None).await,
            server.post_json("/v1/sessions", None, "{\"model\": \"x\", \"dimension\": 3}").await,
        ] {
            assert!(status.is_client_error());
            v.check("ErrorBody", &error, false);
        }

        // A GNSS session: navigation data, then the first half of the GMSD7 recording as RTCM 3
        // by HTTP and the rest on its socket, and raw JSON; every reply as the spec says.
        let gmsd7 = std::fs::read_to_string(fixture("sessions/gnss-rtcm-gmsd7.json")).unwrap();
        let (gid, gtoken) = server.create(&serde_json::from_str(&gmsd7).unwrap()).await;
        let post = |path: &str, kind: &str, body: Vec<u8>| {
            server
                .http
                .post(server.url(&format!("/v1/sessions/{gid}/{path}")))
                .bearer_auth(&gtoken)
                .header("content-type", kind)
                .body(body)
        };
        let nav = std::fs::read(fixture("rtcm/GMSD7_20121014.nav")).unwrap();
        let (status, reply) = server.send(post("navigation", "text/x-rinex", nav)).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        v.check("NavigationReply", &reply, true);
        note("POST", "/v1/sessions/{id}/navigation");
        let rtcm = std::fs::read(fixture("rtcm/GMSD7_20121014.rtcm3")).unwrap();
        // Frames of 1019 sent to the navigation stream give its `rtcm` counters.
        let (status, reply) = server.send(post("navigation", "application/rtcm3", rtcm[..20_000].to_vec())).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        v.check("NavigationReply", &reply, true);
        let (status, reply) = server.send(post("observations", "application/rtcm3", rtcm[..100_000].to_vec())).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        assert!(!reply["fixes"].as_array().unwrap().is_empty(), "{reply}");
        v.check("ObservationsReply", &reply, true);
        note("POST", "/v1/sessions/{id}/observations");
        let url = server.ws_url(&format!("/v1/sessions/{gid}/stream"));
        let mut gws = ws_connect(ws_request(&url, Some(("authorization", format!("Bearer {gtoken}"))))).await.unwrap();
        let _hello = next_json(&mut gws).await;
        within("send", gws.send(Message::binary(rtcm[100_000..].to_vec()))).await.unwrap();
        let reply = next_json(&mut gws).await;
        assert_eq!(reply["type"], "observations", "{reply}");
        v.check("ServerMessage", &reply, true);
        let raw =
            r#"{"epochs": [{"gps_time_s": 1034208300.0, "observations": {"G03": {"pseudorange_m": 20088000.0}}}]}"#;
        within("send", gws.send(Message::text(raw))).await.unwrap();
        let reply = next_json(&mut gws).await;
        assert_eq!(reply["type"], "observations", "{reply}");
        v.check("ServerMessage", &reply, true);
        let (status, reply) =
            server.send(post("observations", "application/json", raw.replace("300.0", "301.0").into_bytes())).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        v.check("ObservationsReply", &reply, true);
        let (_, info) = server.get(&format!("/v1/sessions/{gid}"), Some(&gtoken)).await;
        assert!(info["gnss"]["rtcm"]["frames"].as_u64().unwrap() > 1000, "{info}");
        v.check("SessionInfo", &info, true);
        let (status, error) = server.send(post("observations", "text/x-rinex", b"not RINEX\n".to_vec())).await;
        assert_eq!((status, error["error"]["code"].as_str()), (StatusCode::BAD_REQUEST, Some("invalid_rinex")));
        v.check("ErrorBody", &error, false);

        // A paper-tuned session gives `riccati` fixes (no second stage).
        let paper = json!({"model": "clock_bias", "dimension": 2, "frame": "local", "tuning": {"paper": {"p0": 1.0, "q": 1.0, "v": 0.01}}});
        let (pid, ptoken) = server.create(&paper).await;
        let room = generate_2d_epochs();
        let body = json!({"epochs": room}).to_string();
        let (status, fixes) = server.post_json(&format!("/v1/sessions/{pid}/measurements"), Some(&ptoken), &body).await;
        assert_eq!(status, StatusCode::OK, "{fixes}");
        v.check("FixesReply", &fixes, true);

        let (status, info) = server.post_json(&format!("/v1/sessions/{id}/reset"), Some(&token), "").await;
        assert_eq!(status, StatusCode::OK, "{info}");
        v.check("SessionInfo", &info, true);
        note("POST", "/v1/sessions/{id}/reset");

        let request = server.http.delete(server.url(&format!("/v1/sessions/{id}"))).bearer_auth(&token);
        assert_eq!(server.send(request).await.0, StatusCode::NO_CONTENT);
        note("DELETE", "/v1/sessions/{id}");

        let all: BTreeSet<(String, String)> =
            server::ROUTES.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
        assert_eq!(seen_routes, all, "every route exercised");
        // Every documented field of the replies was produced by some reply, but for these,
        // which need situations this test does not create.
        let rare: BTreeSet<String> = [
            "Satellite.velocity",           // echoed configs carry no epochs
            "Fix.satellites_excluded",      // needs a faulty satellite (tests/integration/refinement.rs)
            "Diagnostics.excitation",       // paper models and windows (tests/integration/paper_models.rs)
            "Fix.velocity_bias",            // *_velocity_bias models (tests/integration/paper_models.rs)
            "Fix.inter_system_biases",      // several systems (tests/integration/motion.rs)
            "Residual.range_rate_residual", // Doppler (tests/integration/motion.rs)
            "Uniqueness.unused_satellites", // a system seen by one satellite (tests/integration/motion.rs)
            "DroppedEpoch.code", // an epoch of an RTCM stream the estimator refuses (tests/integration/gnss_input.rs)
            "DroppedEpoch.line", // a RINEX upload (tests/integration/gnss_input.rs)
            "DroppedEpoch.path", // a raw JSON epoch without ephemerides (tests/integration/gnss_input.rs)
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let missing: Vec<String> =
            v.documented().difference(&v.covered).filter(|p| !rare.contains(*p)).cloned().collect();
        let input_side = [
            "SessionConfig.",
            "Initial.",
            "Tuning.",
            "PhysicalTuning.",
            "PaperTuning.",
            "DiagnosticsConfig.",
            "Refinement.",
            "Output.",
            "CheckQuery.",
            "CheckSatellite.",
            "GnssInputConfig.",
            "WeekTow.",
            "RawBatch.",
            "RawEpoch.",
            "RawObservation.",
        ];
        let missing: Vec<String> =
            missing.into_iter().filter(|p| !input_side.iter().any(|s| p.starts_with(s))).collect();
        assert!(missing.is_empty(), "documented but never produced: {missing:?}");
        server.stop().await;
    }

    fn generate_2d_epochs() -> Vec<Epoch> {
        let cfg = ScenarioConfig { duration_s: 0.5, ..ScenarioConfig::default_for("room-2d-static").unwrap() };
        riccati_pnt::sim::generate_2d("room-2d-static", &cfg)
            .unwrap()
            .iter()
            .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
            .collect()
    }
}
