//! Sessions that survive: the real binary on 127.0.0.1 with its own temporary data directory,
//! `kill -9`ed while batches stream in and restarted (every acknowledged batch, token and fix
//! is back, and the next fixes are bit for bit those of a session that never stopped); SIGTERM
//! with batches queued (every one answered, every committed fix streamed before the close);
//! retries under an `Idempotency-Key`; and the same restart in-process on one shared store,
//! resets included.
//!
//! Every wait is bounded; every server is killed at the end whatever happens.

use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use reqwest::StatusCode;
use riccati_pnt::server::{self, Config, Limits};
use riccati_pnt::session::Session;
use riccati_pnt::store::{MemoryStore, Store};
use riccati_pnt::wire::{self, Epoch, SessionConfig};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

use crate::process::{Process, TempDir, gnss_session, gps_epochs};

const STEP: Duration = Duration::from_secs(30);

async fn within<F: std::future::Future>(what: &str, future: F) -> F::Output {
    match tokio::time::timeout(STEP, future).await {
        Ok(v) => v,
        Err(_) => panic!("timed out: {what}"),
    }
}

/// The raw JSON text of each object of the `fixes` array of a reply (or page), in order.
pub fn raw_fixes(body: &str) -> Vec<String> {
    let start = body.find("\"fixes\":[").expect("a fixes array") + "\"fixes\":[".len();
    let bytes = body.as_bytes();
    let (mut depth, mut in_string, mut escaped, mut from) = (0usize, false, false, 0usize);
    let mut out = Vec::new();
    for (i, &b) in bytes.iter().enumerate().skip(start) {
        if in_string {
            match (escaped, b) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b'{' => {
                if depth == 0 {
                    from = i;
                }
                depth += 1;
            }
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    out.push(body[from..=i].to_string());
                }
            }
            b']' if depth == 0 => break,
            _ => {}
        }
    }
    out
}

/// What the server does with a batch's epochs: parse them from JSON text.
fn as_parsed(epochs: &[Epoch]) -> Vec<Epoch> {
    epochs.iter().map(|e| serde_json::from_str(&serde_json::to_string(e).unwrap()).unwrap()).collect()
}

/// Fix texts of an in-process session fed `batches` in order; the texts of the last batch.
fn reference_fixes(config: &Value, batches: &[Vec<Epoch>]) -> (Session, Vec<Vec<String>>) {
    let config: SessionConfig = serde_json::from_value(config.clone()).unwrap();
    let mut session = Session::new(config).unwrap();
    let mut all = Vec::new();
    for batch in batches {
        let fixes = session.process_batch(&as_parsed(batch)).unwrap();
        all.push(fixes.iter().map(|f| serde_json::to_string(f).unwrap()).collect());
    }
    (session, all)
}

async fn post(
    http: &reqwest::Client,
    base: &str,
    id: &str,
    token: &str,
    epochs: &[Epoch],
    key: Option<&str>,
) -> reqwest::Result<(StatusCode, bool, String)> {
    let body = serde_json::to_string(&wire::Batch { epochs: epochs.to_vec(), idempotency_key: None }).unwrap();
    let mut request = http
        .post(format!("{base}/v1/sessions/{id}/measurements"))
        .bearer_auth(token)
        .header("content-type", "application/json")
        .body(body);
    if let Some(key) = key {
        request = request.header("idempotency-key", key);
    }
    let response = request.send().await?;
    let status = response.status();
    let replayed = response.headers().get("idempotent-replayed").is_some();
    Ok((status, replayed, response.text().await?))
}

async fn create(http: &reqwest::Client, base: &str, session: &Value) -> (String, String) {
    let response = within("create", http.post(format!("{base}/v1/sessions")).json(session).send()).await.unwrap();
    assert_eq!(response.status(), StatusCode::CREATED);
    let body: Value = within("create body", response.json()).await.unwrap();
    (body["id"].as_str().unwrap().into(), body["token"].as_str().unwrap().into())
}

/// Every fix the server holds for a session, as raw texts (paging through the history).
async fn all_fixes(http: &reqwest::Client, base: &str, id: &str, token: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut after = f64::NEG_INFINITY;
    for _ in 0..100 {
        let url = if after.is_finite() {
            format!("{base}/v1/sessions/{id}/fixes?after={after}")
        } else {
            format!("{base}/v1/sessions/{id}/fixes")
        };
        let response = within("fixes", http.get(url).bearer_auth(token).send()).await.unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        let text = within("fixes body", response.text()).await.unwrap();
        let page: Value = serde_json::from_str(&text).unwrap();
        let fixes = raw_fixes(&text);
        out.extend(fixes);
        if page["more"] != json!(true) {
            break;
        }
        after = page["fixes"].as_array().unwrap().last().unwrap()["t"].as_f64().unwrap();
    }
    out
}

#[tokio::test(flavor = "multi_thread")]
async fn kill_9_while_batches_stream_in_loses_no_acknowledged_batch() {
    let restarted = kill_9_while_batches_stream_in("kill9", &[]).await;
    assert_eq!(restarted.restored("from_snapshots"), Some(0), "no session reached the default snapshot cadence");
}

/// The same with a snapshot every 6 epochs (every other batch): the restart rebuilds each
/// session from its latest snapshot, replays only the log after it, and every check holds —
/// tokens, acknowledged fixes, the retried batch's idempotency key, the next batch's bits.
#[tokio::test(flavor = "multi_thread")]
async fn kill_9_with_snapshots_rebuilds_from_them_and_loses_nothing() {
    let restarted = kill_9_while_batches_stream_in("kill9-snapshots", &["--snapshot-every-epochs", "6"]).await;
    assert_eq!(restarted.restored("from_snapshots"), Some(3), "every session from its snapshot");
    let replayed = restarted.restored("epochs_replayed").unwrap();
    assert!(replayed <= 3 * 8, "at most a snapshot's cadence and a batch per session replayed: {replayed}");
}

/// Three sessions fed 4-epoch batches under keys, the server `kill -9`ed mid-stream and
/// restarted with `flags`; returns the restarted server.
async fn kill_9_while_batches_stream_in(name: &str, flags: &[&str]) -> Process {
    let dir = TempDir::new(name);
    let epochs = gps_epochs(239.0);
    let batches: Vec<Vec<Epoch>> = epochs.chunks(4).map(<[Epoch]>::to_vec).collect();
    let config = gnss_session(&epochs);
    let http = reqwest::Client::new();
    let server = Process::start(&dir.0, flags);
    let base = server.base.clone();
    let mut sessions = Vec::new();
    for _ in 0..3 {
        sessions.push(create(&http, &base, &config).await);
    }
    // Each session is fed its batches one after another, each under its own key; what was
    // acknowledged, and the batch in flight when the server died, are recorded.
    let acked = Arc::new(std::sync::Mutex::new(vec![Vec::<(usize, String)>::new(); 3]));
    let mut feeders = Vec::new();
    for (s, (id, token)) in sessions.iter().cloned().enumerate() {
        let (http, base, batches, acked) = (http.clone(), base.clone(), batches.clone(), acked.clone());
        feeders.push(tokio::spawn(async move {
            for (k, batch) in batches.iter().enumerate() {
                let key = format!("s{s}-b{k}");
                match post(&http, &base, &id, &token, batch, Some(&key)).await {
                    Ok((StatusCode::OK, _, body)) => acked.lock().unwrap()[s].push((k, body)),
                    Ok((status, _, body)) => panic!("{status}: {body}"),
                    Err(_) => return k, // the server died with this batch in flight
                }
            }
            batches.len()
        }));
    }
    // Kill once enough batches were acknowledged (bounded wait).
    let deadline = Instant::now() + STEP;
    while acked.lock().unwrap().iter().map(Vec::len).sum::<usize>() < 24 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    server.kill_9();
    let mut in_flight = Vec::new();
    for feeder in feeders {
        in_flight.push(within("feeder", feeder).await.unwrap());
    }
    let acked = acked.lock().unwrap().clone();
    assert!(acked.iter().all(|a| !a.is_empty()), "every session had batches acknowledged");

    let server = Process::start(&dir.0, flags);
    let base = server.base.clone();
    for (s, (id, token)) in sessions.iter().enumerate() {
        // The token still works; the acknowledged batches are all there, fix for fix.
        let info: Value = within("info", http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(token).send())
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let epochs_kept = info["counters"]["epochs"].as_u64().unwrap() as usize;
        let acked_batches = acked[s].len();
        assert_eq!(acked[s].last().unwrap().0 + 1, acked_batches, "acknowledged in order");
        let kept_batches = epochs_kept / 4;
        assert!(
            kept_batches == acked_batches || kept_batches == acked_batches + 1,
            "session {s}: {kept_batches} batches kept, {acked_batches} acknowledged"
        );
        let stored = all_fixes(&http, &base, id, token).await;
        let served: Vec<String> = acked[s].iter().flat_map(|(_, body)| raw_fixes(body)).collect();
        assert_eq!(&stored[..served.len()], &served[..], "session {s}: every acknowledged fix, byte for byte");

        // The batch in flight, retried under its key: applied once, whichever way it went.
        let k = in_flight[s];
        let mut fed: Vec<Vec<Epoch>> = batches[..k].to_vec();
        if k < batches.len() {
            let (status, replayed, body) =
                post(&http, &base, id, token, &batches[k], Some(&format!("s{s}-b{k}"))).await.unwrap();
            assert_eq!(status, StatusCode::OK, "{body}");
            assert_eq!(replayed, kept_batches == acked_batches + 1, "replayed exactly when it had been applied");
            fed.push(batches[k].clone());
            let (_, reference) = reference_fixes(&config, &fed);
            assert_eq!(raw_fixes(&body), reference[k], "the retried batch's fixes");
        }
        // The next batch: bit for bit what a session that never stopped gives.
        let next = fed.len();
        if next < batches.len() {
            let (status, _, body) = post(&http, &base, id, token, &batches[next], None).await.unwrap();
            assert_eq!(status, StatusCode::OK, "{body}");
            fed.push(batches[next].clone());
            let (_, reference) = reference_fixes(&config, &fed);
            assert_eq!(raw_fixes(&body), reference[next], "session {s}: the next batch after the restart");
        }
        // A wrong token is still refused.
        let response =
            within("wrong token", http.get(format!("{base}/v1/sessions/{id}")).bearer_auth("0").send()).await.unwrap();
        assert_eq!(response.status(), StatusCode::NOT_FOUND);
    }
    server
}

#[tokio::test(flavor = "multi_thread")]
async fn sigterm_answers_every_queued_batch_and_streams_every_committed_fix_before_closing() {
    let dir = TempDir::new("sigterm");
    let epochs = gps_epochs(7999.0);
    let mut config = gnss_session(&epochs);
    config["diagnostics"]["uniqueness_every"] = json!(1);
    let http = reqwest::Client::new();
    // A short grace, so that some queued batches are applied and the rest refused.
    let flags = [
        "--shutdown-grace-s",
        "0.2",
        "--stream-capacity",
        "8192",
        "--history-len",
        "8192",
        "--history-max-bytes",
        "67108864",
    ];
    let mut server = Process::start(&dir.0, &flags);
    let base = server.base.clone();
    let (id, token) = create(&http, &base, &config).await;
    let mut request = format!("ws://{}/v1/sessions/{id}/stream", server.addr).into_client_request().unwrap();
    request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    let (mut ws, _) = within("ws", tokio_tungstenite::connect_async(request)).await.unwrap();
    // The subscriber reads as fixes come, until the close.
    let subscriber = tokio::spawn(async move {
        let mut streamed = Vec::new();
        let close = loop {
            match within("ws message", ws.next()).await {
                Some(Ok(Message::Text(text))) => {
                    let message: Value = serde_json::from_str(&text).unwrap();
                    assert_ne!(message["type"], "lagged", "the subscriber keeps up");
                    if message["type"] == "fix" {
                        let text = text.to_string();
                        let start = text.find("\"fix\":").unwrap() + 6;
                        streamed.push(text[start..text.len() - 1].to_string());
                    }
                }
                Some(Ok(Message::Close(frame))) => break frame,
                Some(Ok(_)) => {}
                other => panic!("expected messages then a close frame, got {other:?}"),
            }
        };
        (streamed, close)
    });
    // 8 batches of 1000 epochs queue on the one session; whichever order they arrive in, each
    // gets an answer (refusals of out-of-order ones included).
    let mut posts = Vec::new();
    for (k, chunk) in epochs.chunks(1000).enumerate() {
        let (http, base, id, token, chunk) = (http.clone(), base.clone(), id.clone(), token.clone(), chunk.to_vec());
        posts.push(tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(3 * k as u64)).await;
            post(&http, &base, &id, &token, &chunk, None).await
        }));
    }
    // The signal lands while the first batch runs and the others wait their turn.
    let deadline = Instant::now() + STEP;
    while Instant::now() < deadline {
        let info: Value = within("info", http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send())
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if info["counters"]["epochs"].as_u64().unwrap_or(0) > 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(server.pid(), libc::SIGTERM) }, 0);
    let mut acknowledged = Vec::new();
    let mut answered = 0;
    let mut outcomes = Vec::new();
    for task in posts {
        let outcome = within("post", task).await.unwrap();
        outcomes.push(outcome.as_ref().map(|(s, _, _)| s.as_u16()).unwrap_or(0));
        match outcome {
            Ok((StatusCode::OK, _, body)) => {
                answered += 1;
                acknowledged.extend(raw_fixes(&body));
            }
            Ok((status, _, body)) => {
                answered += 1;
                let error: Value = serde_json::from_str(&body).unwrap_or(Value::Null);
                let code = error["error"]["code"].as_str().unwrap_or("");
                assert!(
                    matches!((status.as_u16(), code), (503, "shutting_down") | (422, "non_monotonic_time")),
                    "{status}: {body}"
                );
            }
            // Sent after the listener closed: never accepted, so nothing to answer.
            Err(e) => assert!(e.is_connect(), "a connection accepted but dropped without a reply: {e}"),
        }
    }
    assert!(answered > 0);
    println!("statuses of the 8 posts (0: connection refused): {outcomes:?}");
    // The subscriber got every acknowledged fix, then the close.
    let (streamed, close) = within("subscriber", subscriber).await.unwrap();
    assert_eq!(close.map(|f| f.code), Some(CloseCode::Away));
    assert!(!acknowledged.is_empty(), "some batches were applied before the signal");
    for fix in &acknowledged {
        assert!(streamed.contains(fix), "an acknowledged fix never reached the subscriber");
    }
    assert_eq!(server.wait_exit(), Some(0), "a clean exit");
    // And every acknowledged fix is on disk.
    let server = Process::start(&dir.0, &flags);
    let stored = all_fixes(&http, &server.base, &id, &token).await;
    assert!(acknowledged.iter().all(|f| stored.contains(f)));
}

async fn in_process(store: Arc<dyn Store>, limits: Limits) -> server::Running {
    let config = Config { addr: "127.0.0.1:0".into(), limits, store, ..Config::default() };
    within("spawn", server::spawn(config)).await.unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn a_restart_on_the_same_store_rebuilds_sessions_bit_for_bit_resets_included() {
    let store = Arc::new(MemoryStore::new());
    let limits = Limits { create_burst: 0, ..Limits::DEFAULT };
    let epochs = gps_epochs(59.0);
    let config = gnss_session(&epochs);
    let http = reqwest::Client::new();
    let running = in_process(store.clone(), limits.clone()).await;
    let base = format!("http://{}", running.local_addr());
    let (id, token) = create(&http, &base, &config).await;
    let (plain_id, plain_token) = create(&http, &base, &config).await;
    for chunk in epochs[..30].chunks(10) {
        assert_eq!(post(&http, &base, &id, &token, chunk, Some(&format!("k{}", chunk[0].t))).await.unwrap().0, 200);
        assert_eq!(post(&http, &base, &plain_id, &plain_token, chunk, None).await.unwrap().0, 200);
    }
    let reset =
        within("reset", http.post(format!("{base}/v1/sessions/{id}/reset")).bearer_auth(&token).send()).await.unwrap();
    assert_eq!(reset.status(), StatusCode::OK);
    assert_eq!(post(&http, &base, &id, &token, &epochs[30..40], None).await.unwrap().0, 200);
    let before = all_fixes(&http, &base, &id, &token).await;
    running.shutdown();
    within("join", running.join()).await.unwrap();

    let running = in_process(store.clone(), limits).await;
    let base = format!("http://{}", running.local_addr());
    assert_eq!(all_fixes(&http, &base, &id, &token).await, before, "the history, byte for byte");
    // The reset replays: the next batch is what a session reset at the same point gives.
    let (_, after) = post(&http, &base, &id, &token, &epochs[40..50], None).await.map(|(s, _, b)| (s, b)).unwrap();
    let reference = {
        let parsed: SessionConfig = serde_json::from_value(config.clone()).unwrap();
        let mut session = Session::new(parsed).unwrap();
        for chunk in epochs[..30].chunks(10) {
            session.process_batch(&as_parsed(chunk)).unwrap();
        }
        let mut session = session.reset().unwrap();
        session.process_batch(&as_parsed(&epochs[30..40])).unwrap();
        let fixes = session.process_batch(&as_parsed(&epochs[40..50])).unwrap();
        fixes.iter().map(|f| serde_json::to_string(f).unwrap()).collect::<Vec<_>>()
    };
    assert_eq!(raw_fixes(&after), reference);
    // Without a reset: the same as one session fed everything.
    let (_, next) =
        post(&http, &base, &plain_id, &plain_token, &epochs[30..40], None).await.map(|(s, _, b)| (s, b)).unwrap();
    let batches: Vec<Vec<Epoch>> = epochs[..40].chunks(10).map(<[Epoch]>::to_vec).collect();
    let (_, reference) = reference_fixes(&config, &batches);
    assert_eq!(raw_fixes(&next), reference[3]);
    // Keys were forgotten at the reset; the plain session never had any.
    let old_key = format!("k{}", epochs[0].t);
    let (status, replayed, _) = post(&http, &base, &id, &token, &epochs[..10], Some(&old_key)).await.unwrap();
    assert_eq!((status.as_u16(), replayed), (422, false), "a key from before the reset is a new batch: too old");
    running.shutdown();
    within("join", running.join()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_retried_batch_with_the_same_key_returns_the_original_reply() {
    let store: Arc<dyn Store> = Arc::new(MemoryStore::new());
    let running = in_process(store, Limits::DEFAULT).await;
    let base = format!("http://{}", running.local_addr());
    let http = reqwest::Client::new();
    let epochs = gps_epochs(19.0);
    let (id, token) = create(&http, &base, &gnss_session(&epochs)).await;
    let (status, replayed, first) = post(&http, &base, &id, &token, &epochs[..5], Some("batch-1")).await.unwrap();
    assert_eq!((status, replayed), (StatusCode::OK, false));
    let (status, replayed, again) = post(&http, &base, &id, &token, &epochs[..5], Some("batch-1")).await.unwrap();
    assert_eq!((status, replayed), (StatusCode::OK, true));
    assert_eq!(again, first, "the original reply, byte for byte");
    // Without the key the same batch is a second one: refused as out of order.
    let (status, _, body) = post(&http, &base, &id, &token, &epochs[..5], None).await.unwrap();
    assert_eq!(status.as_u16(), 422, "{body}");
    // The same key for other epochs is a conflict, and changes nothing.
    let (status, _, body) = post(&http, &base, &id, &token, &epochs[5..10], Some("batch-1")).await.unwrap();
    assert_eq!(status.as_u16(), 409, "{body}");
    assert!(body.contains("\"idempotency_conflict\"") && body.contains("different_batch"), "{body}");
    // Bad keys are refused with their path.
    for bad in ["", "with space", &"k".repeat(256)] {
        let (status, _, body) = post(&http, &base, &id, &token, &epochs[5..10], Some(bad)).await.unwrap();
        assert_eq!(status.as_u16(), 400, "{bad:?}: {body}");
        assert!(body.contains("\"path\":\"Idempotency-Key\""), "{body}");
    }
    // Over the WebSocket, as a field.
    let mut request = format!("ws://{}/v1/sessions/{id}/stream", running.local_addr()).into_client_request().unwrap();
    request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    let (mut ws, _) = within("ws", tokio_tungstenite::connect_async(request)).await.unwrap();
    let _hello = within("hello", ws.next()).await;
    let message = json!({"epochs": epochs[5..8], "idempotency_key": "ws-1"}).to_string();
    use futures_util::SinkExt;
    let mut replies = Vec::new();
    for _ in 0..2 {
        within("send", ws.send(Message::text(message.clone()))).await.unwrap();
        match within("reply", ws.next()).await {
            Some(Ok(Message::Text(text))) => replies.push(text.to_string()),
            other => panic!("{other:?}"),
        }
    }
    assert!(replies[0].starts_with("{\"type\":\"fixes\""), "{}", replies[0]);
    assert_eq!(replies[0], replies[1], "the retry over the socket gets the same fixes");
    let info: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    assert_eq!(info["counters"]["epochs"], 8, "5 + 3 epochs applied, each once");
    running.shutdown();
    within("join", running.join()).await.unwrap();
}

/// The GMSD7 recording (fixtures/rtcm/README.md): 256 KiB of RTCM 3, 257 epochs.
fn gmsd7() -> (Vec<u8>, Vec<u8>) {
    let read = |path: &str| std::fs::read(crate::support::fixture(path)).unwrap();
    (read("rtcm/GMSD7_20121014.rtcm3"), read("rtcm/GMSD7_20121014.nav"))
}

/// `fixtures/sessions/gnss-rtcm-gmsd7.json` with the second stage's motion model and one clock
/// per system spelled out, so the stored session object carries them through the restart.
fn gmsd7_session() -> Value {
    let text = std::fs::read_to_string(crate::support::fixture("sessions/gnss-rtcm-gmsd7.json")).unwrap();
    let mut session: Value = serde_json::from_str(&text).unwrap();
    session["dynamics"] = json!("vehicle");
    session["clock_groups"] = json!("by_system");
    session
}

/// POST raw bytes to a GNSS route; (status, replayed, body).
async fn post_gnss(
    http: &reqwest::Client,
    base: &str,
    (id, token): (&str, &str),
    route: &str,
    content_type: &str,
    body: Vec<u8>,
    key: Option<&str>,
) -> reqwest::Result<(StatusCode, bool, String)> {
    let mut request = http
        .post(format!("{base}/v1/sessions/{id}/{route}"))
        .bearer_auth(token)
        .header("content-type", content_type)
        .body(body);
    if let Some(key) = key {
        request = request.header("idempotency-key", key);
    }
    let response = request.send().await?;
    let status = response.status();
    let replayed = response.headers().get("idempotent-replayed").is_some();
    Ok((status, replayed, response.text().await?))
}

/// Fix texts of an in-process GNSS session fed the navigation file, then each RTCM chunk.
fn gnss_reference(config: &Value, nav: &[u8], chunks: &[&[u8]]) -> Vec<Vec<String>> {
    use riccati_pnt::session::{InputContext, NavigationInput, ObservationInput};
    let config: SessionConfig = serde_json::from_value(config.clone()).unwrap();
    let mut session = Session::new(config).unwrap();
    let context = InputContext::default();
    session.process_navigation(NavigationInput::Rinex(nav), &context).unwrap();
    chunks
        .iter()
        .map(|chunk| {
            let outcome = session.process_observations(ObservationInput::Rtcm(chunk), &context).unwrap();
            outcome.reply.fixes.iter().map(|f| serde_json::to_string(f).unwrap()).collect()
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn kill_9_while_rtcm_streams_in_keeps_a_gnss_session_bit_for_bit() {
    let restarted = kill_9_while_rtcm_streams_in("kill9-gnss", &[]).await;
    assert_eq!(restarted.restored("from_snapshots"), Some(0));
}

/// The same with a snapshot every 7 epochs: the RTCM decoders' partial frame, the epoch being
/// assembled, the navigation data and the estimator come back from the snapshot, and the
/// navigation upload's idempotency key (logged long before it) too.
#[tokio::test(flavor = "multi_thread")]
async fn kill_9_with_snapshots_keeps_a_gnss_session_bit_for_bit() {
    let restarted = kill_9_while_rtcm_streams_in("kill9-gnss-snapshots", &["--snapshot-every-epochs", "7"]).await;
    assert_eq!(restarted.restored("from_snapshots"), Some(1));
}

/// A GNSS session fed the GMSD7 recording in 997-byte posts, `kill -9`ed mid-stream and
/// restarted with `flags`; returns the restarted server.
async fn kill_9_while_rtcm_streams_in(name: &str, flags: &[&str]) -> Process {
    let dir = TempDir::new(name);
    let (rtcm, nav) = gmsd7();
    // 997 bytes: not a divisor of any frame length, so nearly every post ends mid-frame and the
    // decoder's partial frame must survive the restart.
    let chunks: Vec<&[u8]> = rtcm.chunks(997).collect();
    let config = gmsd7_session();
    let reference = gnss_reference(&config, &nav, &chunks);
    assert!(reference.iter().map(Vec::len).sum::<usize>() > 200, "the recording gives fixes");
    let http = reqwest::Client::new();
    let server = Process::start(&dir.0, flags);
    let base = server.base.clone();
    let (id, token) = create(&http, &base, &config).await;
    let session = (id.as_str(), token.as_str());
    let (status, _, nav_reply) =
        post_gnss(&http, &base, session, "navigation", "text/x-rinex", nav.clone(), Some("nav")).await.unwrap();
    assert_eq!(status, StatusCode::OK, "{nav_reply}");
    let info_before: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();

    // Feed the chunks one after another, each under its key, until the server dies.
    let acked = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let feeder = {
        let (http, base, id, token, acked) = (http.clone(), base.clone(), id.clone(), token.clone(), acked.clone());
        let chunks: Vec<Vec<u8>> = chunks.iter().map(|c| c.to_vec()).collect();
        tokio::spawn(async move {
            for (k, chunk) in chunks.into_iter().enumerate() {
                let key = format!("rtcm-{k}");
                let sent =
                    post_gnss(&http, &base, (&id, &token), "observations", "application/rtcm3", chunk, Some(&key))
                        .await;
                match sent {
                    Ok((StatusCode::OK, _, body)) => acked.lock().unwrap().push(body),
                    Ok((status, _, body)) => panic!("{status}: {body}"),
                    Err(_) => return k,
                }
            }
            usize::MAX
        })
    };
    let deadline = Instant::now() + STEP;
    while acked.lock().unwrap().len() < 90 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    server.kill_9();
    let in_flight = within("feeder", feeder).await.unwrap();
    assert!(in_flight < chunks.len(), "the server died while chunks were still coming");
    let acked = acked.lock().unwrap().clone();
    assert_eq!(acked.len(), in_flight, "acknowledged in order up to the one in flight");
    for (k, body) in acked.iter().enumerate() {
        assert_eq!(raw_fixes(body), reference[k], "chunk {k} as acknowledged: the reference's fixes");
    }

    let server = Process::start(&dir.0, flags);
    let base = server.base.clone();
    let info: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    assert_eq!(info["config"], info_before["config"], "the session object, dynamics and clock groups included");
    assert_eq!(info["config"]["dynamics"], "vehicle");
    assert_eq!(info["config"]["clock_groups"], "by_system");
    assert_eq!(info["config"]["input"], "gnss");
    assert_eq!(info["gnss"]["ephemerides"], info_before["gnss"]["ephemerides"], "the navigation data are back");
    let served: Vec<String> = acked.iter().flat_map(|body| raw_fixes(body)).collect();
    let stored = all_fixes(&http, &base, &id, &token).await;
    assert_eq!(&stored[..served.len()], &served[..], "every acknowledged fix, byte for byte");

    // The navigation upload retried under its key: the original reply, not applied again.
    let (status, replayed, again) =
        post_gnss(&http, &base, session, "navigation", "text/x-rinex", nav.clone(), Some("nav")).await.unwrap();
    assert_eq!((status, replayed), (StatusCode::OK, true), "{again}");
    assert_eq!(again, nav_reply);
    // The chunk in flight, retried under its key: applied once, whichever way it went; then the
    // rest of the stream. Every fix from here on is the reference's: the decoder's partial frame
    // and the estimator came back exactly as they were.
    let applied_before_kill = stored.len() > served.len();
    for (k, chunk) in chunks.iter().enumerate().skip(in_flight) {
        let key = format!("rtcm-{k}");
        let (status, replayed, body) =
            post_gnss(&http, &base, session, "observations", "application/rtcm3", chunk.to_vec(), Some(&key))
                .await
                .unwrap();
        assert_eq!(status, StatusCode::OK, "{body}");
        if k == in_flight {
            assert!(!applied_before_kill || replayed, "a chunk applied before the kill is replayed, not re-fed");
            assert!(applied_before_kill || !replayed);
        } else {
            assert!(!replayed);
        }
        assert_eq!(raw_fixes(&body), reference[k], "chunk {k} after the restart");
    }
    let all: Vec<String> = reference.concat();
    assert_eq!(all_fixes(&http, &base, &id, &token).await, all, "the whole history is the reference's");
    // The same key with another body is a conflict (the last key: a session remembers its newest
    // 256).
    let last = format!("rtcm-{}", chunks.len() - 1);
    let (status, _, body) =
        post_gnss(&http, &base, session, "observations", "application/rtcm3", vec![0xd3], Some(&last)).await.unwrap();
    assert_eq!(status.as_u16(), 409, "{body}");
    server
}

#[tokio::test(flavor = "multi_thread")]
async fn gnss_inputs_of_every_kind_replay_in_process_and_websocket_chunks_too() {
    let store = Arc::new(MemoryStore::new());
    let limits = Limits { create_burst: 0, ..Limits::DEFAULT };
    let (rtcm, nav) = gmsd7();
    let config = gmsd7_session();
    let http = reqwest::Client::new();
    let running = in_process(store.clone(), limits.clone()).await;
    let base = format!("http://{}", running.local_addr());
    let (id, token) = create(&http, &base, &config).await;
    let session = (id.as_str(), token.as_str());
    // Navigation as RTCM is refused by nothing (GMSD7 carries 1019s in its stream too); the
    // RINEX file first, then the first half of the stream by WebSocket binary messages in
    // 613-byte pieces, then the rest by HTTP.
    let (status, _, body) =
        post_gnss(&http, &base, session, "navigation", "text/x-rinex", nav.clone(), None).await.unwrap();
    assert_eq!(status, StatusCode::OK, "{body}");
    let half = rtcm.len() / 2;
    let mut request = format!("ws://{}/v1/sessions/{id}/stream", running.local_addr()).into_client_request().unwrap();
    request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    let (mut ws, _) = within("ws", tokio_tungstenite::connect_async(request)).await.unwrap();
    let _hello = within("hello", ws.next()).await;
    use futures_util::SinkExt;
    let pieces: Vec<&[u8]> = rtcm[..half].chunks(613).collect();
    for piece in &pieces {
        within("send", ws.send(Message::binary(piece.to_vec()))).await.unwrap();
        loop {
            match within("reply", ws.next()).await {
                Some(Ok(Message::Text(text))) if text.starts_with("{\"type\":\"observations\"") => break,
                Some(Ok(Message::Text(text))) if text.starts_with("{\"type\":\"error\"") => panic!("{text}"),
                Some(Ok(_)) => {}
                other => panic!("{other:?}"),
            }
        }
    }
    drop(ws);
    let (status, _, body) =
        post_gnss(&http, &base, session, "observations", "application/rtcm3", rtcm[half..half + 5000].to_vec(), None)
            .await
            .unwrap();
    assert_eq!(status, StatusCode::OK, "{body}");
    let before = all_fixes(&http, &base, &id, &token).await;
    let info_before: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    running.shutdown();
    within("join", running.join()).await.unwrap();

    let running = in_process(store.clone(), limits).await;
    let base = format!("http://{}", running.local_addr());
    assert_eq!(all_fixes(&http, &base, &id, &token).await, before, "the history, byte for byte");
    let info: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    assert_eq!(info["gnss"], info_before["gnss"], "the decoder's counters and navigation data, as they were");
    assert_eq!(info["log_bytes"], info_before["log_bytes"]);
    let (status, _, after) =
        post_gnss(&http, &base, session, "observations", "application/rtcm3", rtcm[half + 5000..].to_vec(), None)
            .await
            .unwrap();
    assert_eq!(status, StatusCode::OK, "{after}");
    let mut chunks: Vec<&[u8]> = pieces.clone();
    chunks.push(&rtcm[half..half + 5000]);
    chunks.push(&rtcm[half + 5000..]);
    let reference = gnss_reference(&config, &nav, &chunks);
    assert_eq!(raw_fixes(&after), *reference.last().unwrap(), "the next post: bit for bit a server that never stopped");
    running.shutdown();
    within("join", running.join()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn raw_json_and_rinex_observations_replay_after_a_restart() {
    let store = Arc::new(MemoryStore::new());
    let limits = Limits { create_burst: 0, ..Limits::DEFAULT };
    let http = reqwest::Client::new();
    let running = in_process(store.clone(), limits.clone()).await;
    let base = format!("http://{}", running.local_addr());
    // Raw JSON: four GPS satellites of one epoch from the docs' example, and a RINEX file.
    let config = json!({"model": "clock_bias", "dimension": 3, "input": "gnss"});
    let (id, token) = create(&http, &base, &config).await;
    let session = (id.as_str(), token.as_str());
    let nav = std::fs::read(crate::support::fixture("rtcm/GMSD7_20121014.nav")).unwrap();
    let (status, _, body) =
        post_gnss(&http, &base, session, "navigation", "text/x-rinex", nav, Some("n")).await.unwrap();
    assert_eq!(status, StatusCode::OK, "{body}");
    let raw = json!({"epochs": [{"time": {"week": 1710, "tow_s": 3600.0},
        "observations": {"G05": {"pseudorange_m": 2.3e7}, "G02": {"pseudorange_m": 2.1e7}}}]});
    let (status, _, first) =
        post_gnss(&http, &base, session, "observations", "application/json", raw.to_string().into_bytes(), Some("j"))
            .await
            .unwrap();
    assert_eq!(status, StatusCode::OK, "{first}");
    let info_before: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    running.shutdown();
    within("join", running.join()).await.unwrap();

    let running = in_process(store.clone(), limits).await;
    let base = format!("http://{}", running.local_addr());
    let info: Value =
        http.get(format!("{base}/v1/sessions/{id}")).bearer_auth(&token).send().await.unwrap().json().await.unwrap();
    assert_eq!(info["gnss"], info_before["gnss"]);
    assert_eq!(info["counters"], info_before["counters"]);
    // The JSON post retried after the restart: its original reply (dropped epochs and all).
    let (status, replayed, again) =
        post_gnss(&http, &base, session, "observations", "application/json", raw.to_string().into_bytes(), Some("j"))
            .await
            .unwrap();
    assert_eq!((status, replayed), (StatusCode::OK, true), "{again}");
    assert_eq!(again, first, "the original reply, byte for byte");
    running.shutdown();
    within("join", running.join()).await.unwrap();
}
