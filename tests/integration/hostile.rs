//! The service against hostile or careless clients, over real sockets on 127.0.0.1: half-open
//! sockets beyond the connection cap, a client that posts and never reads, silent and idle
//! connections, long URIs and undecodable ids, expiry, creation limits, quotas; every bad-input
//! class of issue 12 by name; and a seeded property test of decode + one batch that no panic
//! happens and no non-finite number reaches a fix.
//!
//! Loops are bounded in count and time; nothing asserts on wall-clock speed except that what
//! must be cut off is cut off within a generous bound.

use std::sync::Arc;
use std::time::Duration;

use reqwest::StatusCode;
use riccati_pnt::server::{self, Config, Limits, Running, auth::Token};
use riccati_pnt::session::Session;
use riccati_pnt::sim::Rng;
use riccati_pnt::store::MemoryStore;
use riccati_pnt::wire::{self, SessionConfig};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::process::{gnss_session, gps_epochs};

const STEP: Duration = Duration::from_secs(20);
const ADMIN: &str = "admin-token-for-tests-0123456789";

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
        Self::with(Config { limits, ..Config::default() }).await
    }

    async fn with(config: Config) -> Self {
        let config =
            Config { addr: "127.0.0.1:0".into(), admin_token: Some(Token::from_secret(ADMIN.into())), ..config };
        let running = within("spawn", server::spawn(config)).await.expect("server starts");
        let base = format!("http://{}", running.local_addr());
        Self { running, base, http: reqwest::Client::new() }
    }

    async fn send(&self, request: reqwest::RequestBuilder) -> (StatusCode, Value) {
        let response = within("request", request.send()).await.expect("request sent");
        let status = response.status();
        let text = within("body", response.text()).await.unwrap();
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    async fn post(&self, path: &str, token: Option<&str>, body: &str) -> (StatusCode, Value) {
        let mut request = self
            .http
            .post(format!("{}{path}", self.base))
            .header("content-type", "application/json")
            .body(body.to_string());
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        self.send(request).await
    }

    async fn get(&self, path: &str, token: Option<&str>) -> (StatusCode, Value) {
        let mut request = self.http.get(format!("{}{path}", self.base));
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        self.send(request).await
    }

    async fn create(&self, session: &Value) -> (String, String) {
        let (status, body) = self.post("/v1/sessions", None, &session.to_string()).await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        (body["id"].as_str().unwrap().into(), body["token"].as_str().unwrap().into())
    }

    async fn stop(self) {
        self.running.shutdown();
        within("shutdown", self.running.join()).await.unwrap();
    }
}

fn batch(epochs: &[Value]) -> String {
    json!({ "epochs": epochs }).to_string()
}

/// The error's (status, code, path).
fn refusal(status: StatusCode, body: &Value) -> (u16, String, String) {
    (
        status.as_u16(),
        body["error"]["code"].as_str().unwrap_or("?").to_string(),
        body["error"]["details"]["path"].as_str().unwrap_or("").to_string(),
    )
}

/// Read what the server sends until it closes (bounded); `None` if it is still open.
async fn read_until_closed(stream: &mut TcpStream, within_s: f64) -> Option<Vec<u8>> {
    let mut all = Vec::new();
    let mut chunk = [0u8; 65536];
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(within_s);
    loop {
        match tokio::time::timeout_at(deadline, stream.read(&mut chunk)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return Some(all),
            Ok(Ok(n)) => all.extend_from_slice(&chunk[..n]),
            Err(_) => return None,
        }
    }
}

// ------------------------------------------------------------------------------------ resources

#[tokio::test(flavor = "multi_thread")]
async fn half_open_sockets_beyond_the_cap_do_not_stop_service() {
    let limits = Limits { max_connections: 16, header_read_timeout: Duration::from_secs(60), ..Limits::DEFAULT };
    let server = Server::start(limits).await;
    let addr = server.running.local_addr();
    let mut silent = Vec::new();
    for _ in 0..64 {
        silent.push(within("connect", TcpStream::connect(addr)).await.unwrap());
    }
    // Each newcomer evicted the longest-silent one: service goes on, fresh connections included.
    for _ in 0..5 {
        let client = reqwest::Client::new();
        let response = within("healthz", client.get(format!("{}/healthz", server.base)).send()).await.unwrap();
        assert_eq!(response.status(), StatusCode::OK);
    }
    let (_, metrics_text) = {
        let response = within("metrics", server.http.get(format!("{}/metrics", server.base)).send()).await.unwrap();
        (response.status(), within("text", response.text()).await.unwrap())
    };
    let open: usize = metrics_text
        .lines()
        .find_map(|l| l.strip_prefix("riccati_pnt_connections_open "))
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!(open <= 16 + 2, "{open} connections held, cap 16");
    // The evicted ones were closed by the server.
    let mut closed = 0;
    for stream in &mut silent {
        if read_until_closed(stream, 0.2).await.is_some() {
            closed += 1;
        }
    }
    assert!(closed >= 64 - 16, "{closed} of 64 silent sockets closed");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_client_that_posts_and_never_reads_is_cut_off_and_stalls_no_one() {
    let limits = Limits {
        write_timeout: Duration::from_millis(800),
        tcp_send_buffer_bytes: Some(4096),
        create_burst: 0,
        ..Limits::DEFAULT
    };
    let server = Server::start(limits).await;
    let epochs = gps_epochs(999.0);
    let (slow_id, slow_token) = server.create(&gnss_session(&epochs)).await;
    let (id, token) = server.create(&gnss_session(&epochs)).await;
    // A 1000-epoch batch (a reply of ≈ 4 MB) from a socket with a tiny receive buffer that
    // never reads.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let mut slow = within("connect", socket.connect(server.running.local_addr())).await.unwrap();
    let body = serde_json::to_string(&wire::Batch { epochs: epochs.clone(), idempotency_key: None }).unwrap();
    let head = format!(
        "POST /v1/sessions/{slow_id}/measurements HTTP/1.1\r\nhost: x\r\nauthorization: Bearer {slow_token}\r\n\
         content-type: application/json\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    within("write", slow.write_all(head.as_bytes())).await.unwrap();
    within("write", slow.write_all(body.as_bytes())).await.unwrap();
    // Meanwhile another client is served as usual.
    for chunk in epochs[..50].chunks(10) {
        let body = serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
        let (status, reply) = server.post(&format!("/v1/sessions/{id}/measurements"), Some(&token), &body).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
    }
    // The slow reader's connection is closed once its write has stalled for the timeout: what
    // it gets is far less than the reply.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let got = read_until_closed(&mut slow, 10.0).await.expect("the server closed the connection");
    assert!(got.len() < 1_000_000, "{} bytes: the reply was not held for it", got.len());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn silent_trickling_and_idle_connections_are_closed() {
    let limits = Limits {
        header_read_timeout: Duration::from_millis(400),
        idle_timeout: Duration::from_millis(400),
        ..Limits::DEFAULT
    };
    let server = Server::start(limits).await;
    let addr = server.running.local_addr();
    // Silent.
    let mut silent = within("connect", TcpStream::connect(addr)).await.unwrap();
    assert!(read_until_closed(&mut silent, 5.0).await.is_some(), "a silent connection is closed");
    // Trickling headers.
    let mut trickle = within("connect", TcpStream::connect(addr)).await.unwrap();
    trickle.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n").await.unwrap();
    for _ in 0..4 {
        tokio::time::sleep(Duration::from_millis(200)).await;
        let _ = trickle.write_all(b"x-slow: 1\r\n").await;
    }
    assert!(read_until_closed(&mut trickle, 5.0).await.is_some(), "trickled headers are cut off");
    // Idle after a request.
    let mut idle = within("connect", TcpStream::connect(addr)).await.unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n").await.unwrap();
    let got = read_until_closed(&mut idle, 5.0).await.expect("an idle keep-alive connection is closed");
    assert!(String::from_utf8_lossy(&got).starts_with("HTTP/1.1 200"), "the request itself was answered");
    // A body that never arrives.
    let limits = Limits { body_read_timeout: Duration::from_millis(300), ..Limits::DEFAULT };
    let slow_body = Server::start(limits).await;
    let mut stream = within("connect", TcpStream::connect(slow_body.running.local_addr())).await.unwrap();
    stream
        .write_all(
            b"POST /v1/sessions HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n{",
        )
        .await
        .unwrap();
    let got = read_until_closed(&mut stream, 5.0).await.expect("closed after the 408");
    let text = String::from_utf8_lossy(&got);
    assert!(text.starts_with("HTTP/1.1 408") && text.contains("\"request_timeout\""), "{text}");
    slow_body.stop().await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn long_uris_and_undecodable_ids_get_json_errors_with_a_path() {
    let server = Server::start(Limits::DEFAULT).await;
    let addr = server.running.local_addr();
    // 100 KB id on a fresh connection: the accept loop's 414.
    let mut stream = within("connect", TcpStream::connect(addr)).await.unwrap();
    let request = format!("GET /v1/sessions/{} HTTP/1.1\r\nhost: x\r\n\r\n", "a".repeat(100_000));
    let _ = stream.write_all(request.as_bytes()).await;
    let got = read_until_closed(&mut stream, 5.0).await.unwrap();
    let text = String::from_utf8_lossy(&got);
    assert!(text.starts_with("HTTP/1.1 414"), "{text}");
    let body: Value = serde_json::from_str(text.split("\r\n\r\n").nth(1).unwrap()).unwrap();
    assert_eq!(
        (body["error"]["code"].as_str(), body["error"]["details"]["path"].as_str()),
        (Some("uri_too_long"), Some("uri"))
    );
    // 20 KB on a connection already used: the router's 414.
    let (status, body) = server.get("/healthz", None).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (status, body) = server.get(&format!("/v1/sessions/{}", "b".repeat(20_000)), None).await;
    assert_eq!(refusal(status, &body), (414, "uri_too_long".into(), "uri".into()));
    // A percent-encoding that is not UTF-8.
    let (status, body) = server.get("/v1/sessions/%ff", None).await;
    assert_eq!(refusal(status, &body), (400, "invalid_path".into(), "id".into()));
    let (status, body) = server.get("/v1/sessions/%ff/fixes", None).await;
    assert_eq!(refusal(status, &body), (400, "invalid_path".into(), "id".into()));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn idle_sessions_expire_and_say_when() {
    let limits = Limits { session_idle_expiry: Duration::from_millis(600), ..Limits::DEFAULT };
    let server = Server::start(limits).await;
    let epochs = gps_epochs(9.0);
    let (id, token) = server.create(&gnss_session(&epochs)).await;
    let (_, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    let expires = info["expires_unix_s"].as_f64().unwrap();
    let active = info["last_active_unix_s"].as_f64().unwrap();
    assert!((expires - active - 0.6).abs() < 1e-6, "{info}");
    let mut gone = false;
    for _ in 0..50 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        if server.get(&format!("/v1/sessions/{id}"), Some(&token)).await.0 == StatusCode::NOT_FOUND {
            gone = true;
            break;
        }
    }
    assert!(gone, "the idle session was deleted");
    let never = Server::start(Limits { session_idle_expiry: Duration::ZERO, ..Limits::DEFAULT }).await;
    let (id, token) = never.create(&gnss_session(&epochs)).await;
    let (_, info) = never.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    assert_eq!(info["expires_unix_s"], Value::Null);
    never.stop().await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn creation_is_rate_limited_or_needs_the_creation_token_and_metrics_may_need_the_admin_token() {
    let session = gnss_session(&gps_epochs(9.0));
    let limited = Server::start(Limits { create_burst: 2, create_per_minute: 1, ..Limits::DEFAULT }).await;
    for _ in 0..2 {
        limited.create(&session).await;
    }
    let response = within("create", limited.http.post(format!("{}/v1/sessions", limited.base)).json(&session).send())
        .await
        .unwrap();
    assert_eq!(response.status().as_u16(), 429);
    assert!(response.headers().get("retry-after").is_some());
    let body: Value = response.json().await.unwrap();
    assert_eq!(body["error"]["code"], "rate_limited");
    limited.stop().await;

    let create_token = "creation-token-0123456789abcdef";
    let config = Config {
        limits: Limits { metrics_admin_only: true, ..Limits::DEFAULT },
        create_token: Some(Token::from_secret(create_token.into())),
        ..Config::default()
    };
    let guarded = Server::with(config).await;
    let (status, body) = guarded.post("/v1/sessions", None, &session.to_string()).await;
    assert_eq!(refusal(status, &body).0, 401, "{body}");
    let (status, body) = guarded.post("/v1/sessions", Some(create_token), &session.to_string()).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let (status, _) = guarded.get("/metrics", None).await;
    assert_eq!(status.as_u16(), 401);
    let response = within("metrics", guarded.http.get(format!("{}/metrics", guarded.base)).bearer_auth(ADMIN).send())
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    guarded.stop().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn history_and_log_have_byte_quotas_and_reset_recovers_a_full_log() {
    let limits =
        Limits { history_max_bytes: 40_000, max_session_log_bytes: 30_000, create_burst: 0, ..Limits::DEFAULT };
    let server = Server::with(Config { limits, store: Arc::new(MemoryStore::new()), ..Config::default() }).await;
    let epochs = gps_epochs(99.0);
    let (id, token) = server.create(&gnss_session(&epochs)).await;
    let measurements = format!("/v1/sessions/{id}/measurements");
    let mut refused_at = None;
    for (k, chunk) in epochs.chunks(5).enumerate() {
        let body = serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
        let (status, reply) = server.post(&measurements, Some(&token), &body).await;
        if status.as_u16() == 507 {
            assert_eq!(reply["error"]["code"], "quota_exceeded");
            refused_at = Some(k);
            // Reset starts a new log; the same batch then goes through.
            let (status, info) = server.post(&format!("/v1/sessions/{id}/reset"), Some(&token), "").await;
            assert_eq!(status, StatusCode::OK, "{info}");
            assert_eq!(info["log_bytes"], 0);
            let (status, reply) = server.post(&measurements, Some(&token), &body).await;
            assert_eq!(status, StatusCode::OK, "{reply}");
            break;
        }
        assert_eq!(status, StatusCode::OK, "{reply}");
    }
    assert!(refused_at.is_some(), "the log quota was reached");
    let (_, info) = server.get(&format!("/v1/sessions/{id}"), Some(&token)).await;
    let (_, page) = server.get(&format!("/v1/sessions/{id}/fixes"), Some(&token)).await;
    let bytes: usize = page["fixes"].as_array().unwrap().iter().map(|f| f.to_string().len()).sum();
    assert!(bytes <= 40_000 + 5_000, "{bytes} bytes of history");
    assert!(info["history_len"].as_u64().unwrap() < info["counters"]["epochs"].as_u64().unwrap());
    server.stop().await;
}

// --------------------------------------------------------------------------- bad inputs by name

fn room_session() -> Value {
    json!({"model": "clock_bias", "dimension": 2, "frame": "local", "initial": {"position": [5.0, 4.0]},
           "tuning": {"range_sigma_m": 0.05, "initial_position_sigma_m": 100.0, "initial_clock_sigma_m": 10.0}})
}

fn room_epoch(t: f64) -> Value {
    let anchors: [[f64; 2]; 6] = [[0.0, 1.5], [0.0, 6.2], [4.7, 8.0], [10.0, 6.6], [10.0, 2.1], [3.9, 0.0]];
    let body: [f64; 2] = [3.7, 4.6];
    let satellites: Vec<Value> = anchors
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let range = ((a[0] - body[0]).powi(2) + (a[1] - body[1]).powi(2)).sqrt() + 3.0;
            json!({"id": format!("A{i}"), "position": a, "range": range})
        })
        .collect();
    json!({"t": t, "satellites": satellites})
}

/// Every fix of a reply has only finite numbers (no `null`, `NaN`, `inf` anywhere, NMEA included).
fn all_finite(text: &str) -> bool {
    !text.contains("null") && !text.contains("NaN") && !text.contains("inf")
}

#[tokio::test(flavor = "multi_thread")]
async fn every_bad_input_class_of_issue_12_is_refused_or_finite_and_never_bricks_a_session() {
    let server = Server::start(Limits { create_burst: 0, ..Limits::DEFAULT }).await;
    let (id, token) = server.create(&room_session()).await;
    let measurements = format!("/v1/sessions/{id}/measurements");
    assert_eq!(server.post(&measurements, Some(&token), &batch(&[room_epoch(0.0)])).await.0, StatusCode::OK);
    let with = |f: &dyn Fn(&mut Value)| {
        let mut e = room_epoch(1.0);
        f(&mut e);
        batch(&[e])
    };
    let cases: Vec<(&str, String, (u16, &str, &str))> = vec![
        ("t = 1e300", with(&|e| e["t"] = json!(1e300)), (422, "invalid_value", "epochs[0].t")),
        ("t = 1e15", with(&|e| e["t"] = json!(1e15)), (422, "invalid_value", "epochs[0].t")),
        (
            "negative pseudorange",
            with(&|e| e["satellites"][2]["range"] = json!(-4.0)),
            (422, "invalid_value", "epochs[0].satellites[2].range"),
        ),
        (
            "satellite velocity 1e12 m/s",
            with(&|e| e["satellites"][1]["velocity"] = json!([1e12, 0.0])),
            (422, "invalid_value", "epochs[0].satellites[1].velocity"),
        ),
        (
            "a 1.9 MB id",
            with(&|e| e["satellites"][0]["id"] = json!("x".repeat(1_900_000))),
            (422, "invalid_value", "epochs[0].satellites[0].id"),
        ),
        ("missing t", with(&|e| drop(e.as_object_mut().unwrap().remove("t"))), (400, "invalid_field", "epochs[0].t")),
        ("unknown field in an epoch", with(&|e| e["colour"] = json!(1)), (400, "invalid_field", "epochs[0].colour")),
    ];
    for (name, body, (status, code, path)) in &cases {
        let (got, reply) = server.post(&measurements, Some(&token), body).await;
        assert_eq!(refusal(got, &reply), (*status, code.to_string(), path.to_string()), "{name}: {reply}");
    }
    // Session objects that cannot work, refused at creation naming the field.
    let paper = |k: f64| json!({"model": "clock_bias", "dimension": 3, "tuning": {"paper": {"k": k, "p0": 1, "q": 1, "v": 0.01}}});
    // (Written as text: the order of the keys matters to what is named.)
    let text =
        r#"{"model": "clock_bias", "dimension": 3, "tuning": {"paper": {"p0": 1, "q": 1, "v": 0.01}, "form": "hold"}}"#;
    let (got, reply) = server.post("/v1/sessions", None, text).await;
    assert_eq!(refusal(got, &reply), (400, "invalid_field".into(), "tuning.form".into()), "{reply}");
    let sessions: Vec<(&str, Value, (u16, &str, &str))> = vec![
        (
            "range_sigma_m 1e300",
            json!({"model": "clock_bias", "dimension": 3, "tuning": {"range_sigma_m": 1e300}}),
            (422, "invalid_tuning", "tuning.range_sigma_m"),
        ),
        ("paper k 1e300", paper(1e300), (422, "invalid_tuning", "tuning.paper.k")),
        ("paper k 0.3", paper(0.3), (422, "invalid_tuning", "tuning.paper.k")),
        (
            "P(0) of 1e300",
            json!({"model": "clock_bias", "dimension": 3, "tuning": {"paper": {"p0": 1e300, "q": 1, "v": 0.01}}}),
            (422, "invalid_tuning", "tuning.paper.p0"),
        ),
        (
            "q of 1e300",
            json!({"model": "range", "dimension": 3, "tuning": {"paper": {"p0": 1, "q": 1e300, "v": 0.01}}}),
            (422, "invalid_tuning", "tuning.paper.q"),
        ),
        ("missing dimension", json!({"model": "clock_bias"}), (400, "invalid_field", "dimension")),
        (
            "initial position 1e300",
            json!({"model": "clock_bias", "dimension": 2, "initial": {"position": [1e300, 0.0]}}),
            (422, "invalid_value", "initial.position"),
        ),
    ];
    for (name, body, (status, code, path)) in &sessions {
        let (got, reply) = server.post("/v1/sessions", None, &body.to_string()).await;
        assert_eq!(refusal(got, &reply), (*status, code.to_string(), path.to_string()), "{name}: {reply}");
    }
    // A satellite at 1e300 m in the uniqueness query.
    let query = json!({"position": [1.0, 2.0, 3.0], "satellites": [{"position": [1e300, 0.0, 0.0]}, {"position": [0.0, 1.0, 0.0]}]});
    let (got, reply) = server.post("/v1/uniqueness", None, &query.to_string()).await;
    assert_eq!(refusal(got, &reply), (422, "invalid_value".into(), "satellites[0].position".into()));

    // Degenerate geometry: a clear refusal or a fix whose every number is finite, and the
    // session carries on.
    let degenerate: Vec<(&str, Value)> = vec![
        ("satellites at the receiver", {
            let mut e = room_epoch(2.0);
            for s in e["satellites"].as_array_mut().unwrap() {
                s["position"] = json!([5.0, 4.0]);
                s["range"] = json!(0.0);
            }
            e
        }),
        ("all ranges 0", {
            let mut e = room_epoch(3.0);
            for s in e["satellites"].as_array_mut().unwrap() {
                s["range"] = json!(0.0);
            }
            e
        }),
        ("collinear satellites", {
            let mut e = room_epoch(4.0);
            for (i, s) in e["satellites"].as_array_mut().unwrap().iter_mut().enumerate() {
                s["position"] = json!([i as f64, 0.0]);
            }
            e
        }),
    ];
    let mut t = 5.0;
    for (name, epoch) in &degenerate {
        let (got, reply) = server.post(&measurements, Some(&token), &batch(std::slice::from_ref(epoch))).await;
        let text = reply.to_string();
        match got.as_u16() {
            200 => assert!(all_finite(&text), "{name}: {text}"),
            422 => assert!(reply["error"]["details"]["path"].is_string(), "{name}: {text}"),
            other => panic!("{name}: {other} {text}"),
        }
        // Not bricked: a good epoch later still gives a finite fix.
        let (got, reply) = server.post(&measurements, Some(&token), &batch(&[room_epoch(t)])).await;
        assert_eq!(got, StatusCode::OK, "{name}, then a good epoch: {reply}");
        assert!(all_finite(&reply.to_string()));
        t += 1.0;
    }
    // Paper v = 0 and the static receiver: no null anywhere in its fixes, or a refusal.
    let (pid, ptoken) = server
        .create(&json!({"model": "clock_bias", "dimension": 2, "frame": "local",
                        "tuning": {"paper": {"p0": 1.0, "q": 1.0, "v": 0.0}}}))
        .await;
    for k in 0..5 {
        let (got, reply) = server
            .post(&format!("/v1/sessions/{pid}/measurements"), Some(&ptoken), &batch(&[room_epoch(f64::from(k))]))
            .await;
        match got.as_u16() {
            200 => assert!(all_finite(&reply.to_string()), "paper v = 0: {reply}"),
            422 => assert_eq!(reply["error"]["code"], "numerical_failure", "{reply}"),
            other => panic!("{other}: {reply}"),
        }
    }
    server.stop().await;
}

// ---------------------------------------------------------------------------- property test

/// Extreme values a careless or hostile client sends (JSON has no NaN; `1e999` is refused by the
/// decoder).
const EXTREMES: [f64; 16] =
    [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 1e15, -1e15, 4e9, 4.1e9, -1.0, 1e5, 1.5e5, 1e-9, 1.7e308, 2.0];

/// Change one number somewhere in `value`, chosen by `rng`.
fn mutate_number(value: &mut Value, rng: &mut Rng) -> bool {
    let mut numbers = Vec::new();
    fn collect(value: &Value, at: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
        match value {
            Value::Number(_) => out.push(at.clone()),
            Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    at.push(i.to_string());
                    collect(v, at, out);
                    at.pop();
                }
            }
            Value::Object(map) => {
                for (k, v) in map {
                    at.push(k.clone());
                    collect(v, at, out);
                    at.pop();
                }
            }
            _ => {}
        }
    }
    collect(value, &mut Vec::new(), &mut numbers);
    if numbers.is_empty() {
        return false;
    }
    let path = &numbers[(rng.next_u64() % numbers.len() as u64) as usize];
    let pointer = format!("/{}", path.join("/"));
    let Some(target) = value.pointer_mut(&pointer) else { return false };
    let old = target.as_f64().unwrap_or(0.0);
    let new = match rng.next_u64() % 4 {
        0 => EXTREMES[(rng.next_u64() % EXTREMES.len() as u64) as usize],
        1 => old * rng.uniform_in(-3.0, 3.0),
        2 => old + rng.gaussian() * 1e3,
        _ => -old,
    };
    *target = json!(new);
    true
}

/// Change the shape of an epoch: drop, duplicate or move satellites.
fn mutate_shape(epoch: &mut Value, rng: &mut Rng) {
    let Some(satellites) = epoch["satellites"].as_array_mut() else { return };
    if satellites.is_empty() {
        return;
    }
    let i = (rng.next_u64() % satellites.len() as u64) as usize;
    match rng.next_u64() % 4 {
        0 => {
            satellites.remove(i);
        }
        1 => {
            let copy = satellites[i].clone();
            satellites.push(copy);
        }
        2 => satellites.truncate(1 + i % 3),
        _ => {
            let j = (rng.next_u64() % satellites.len() as u64) as usize;
            let p = satellites[j]["position"].clone();
            satellites[i]["position"] = p;
        }
    }
}

#[test]
fn mutated_batches_through_decode_and_a_session_never_panic_nor_give_a_non_finite_fix() {
    let mut rng = Rng::seed_from(12);
    let gnss: Vec<Value> = gps_epochs(59.0).iter().map(|e| serde_json::to_value(e).unwrap()).collect();
    let room: Vec<Value> = (0..60).map(|k| room_epoch(0.1 * f64::from(k))).collect();
    let configs: Vec<(Value, &Vec<Value>)> = vec![
        (gnss_session(&gps_epochs(1.0)), &gnss),
        (json!({"model": "clock_bias", "dimension": 3, "frame": "ecef"}), &gnss),
        (json!({"model": "clock_bias", "dimension": 3, "frame": "ecef", "tuning": {"form": "hold"}}), &gnss),
        (room_session(), &room),
        (
            json!({"model": "clock_bias", "dimension": 2, "frame": "local", "tuning": {"paper": {"p0": 1.0, "q": 1.0, "v": 0.01}}}),
            &room,
        ),
        (json!({"model": "range", "dimension": 2, "tuning": {"paper": {"p0": 1.0, "q": 1.0, "v": 0.01}}}), &room),
    ];
    let (mut applied, mut refused, mut numerical, mut config_refused) = (0u64, 0u64, 0u64, 0u64);
    for round in 0..400 {
        let (base_config, pool) = &configs[round % configs.len()];
        // One run in four also mutates the session object.
        let mut config = base_config.clone();
        if rng.next_u64().is_multiple_of(4) {
            mutate_number(&mut config, &mut rng);
        }
        let Ok(config) = wire::decode::<SessionConfig>(&config.to_string()) else {
            config_refused += 1;
            continue;
        };
        let Ok(mut session) = Session::new(config) else {
            config_refused += 1;
            continue;
        };
        let mut next = 0;
        for _ in 0..12 {
            let len = 1 + (rng.next_u64() % 4) as usize;
            let mut epochs: Vec<Value> = pool.iter().cycle().skip(next).take(len).cloned().collect();
            next = (next + len) % pool.len();
            // Shift times so a wrapped pool stays increasing.
            let shift = f64::from(u32::try_from(round * 1000 + next).unwrap());
            for e in &mut epochs {
                e["t"] = json!(e["t"].as_f64().unwrap() + shift);
            }
            for e in &mut epochs {
                match rng.next_u64() % 6 {
                    0 | 1 => {
                        mutate_number(e, &mut rng);
                    }
                    2 => mutate_shape(e, &mut rng),
                    _ => {}
                }
            }
            let text = json!({ "epochs": epochs }).to_string();
            let Ok(batch) = wire::decode::<wire::Batch>(&text) else {
                refused += 1;
                continue;
            };
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| session.apply(&batch.epochs)));
            match outcome {
                Err(_) => panic!("round {round}: a panic on {text}"),
                Ok(Ok((next_session, fixes))) => {
                    for fix in &fixes {
                        let json = serde_json::to_string(fix).unwrap();
                        assert!(all_finite(&json), "round {round}: a non-finite fix {json} from {text}");
                    }
                    session = next_session;
                    applied += 1;
                }
                Ok(Err(e)) => {
                    refused += 1;
                    if e.code() == wire::ErrorCode::NumericalFailure {
                        numerical += 1;
                    }
                    assert!(!e.field().message.is_empty());
                }
            }
        }
    }
    println!(
        "property test: {applied} batches applied, {refused} refused ({numerical} numerical_failure), \
         {config_refused} session objects refused"
    );
    assert!(applied > 500 && refused > 500, "both paths exercised: {applied} applied, {refused} refused");
}
