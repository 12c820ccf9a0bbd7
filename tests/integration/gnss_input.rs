//! GNSS receivers straight into the service, over real sockets: RINEX uploads (plain, Compact,
//! gzip) give the fixes of `solve --rinex-obs/--rinex-nav`; the real RTCM 3 recording of
//! `fixtures/rtcm/` gives the same fixes by HTTP in any chunking (1 byte … the whole file,
//! seeded random splits), by WebSocket binary messages and by `solve --rtcm` (file and stdin);
//! corrupt frames and garbage are counted and skipped; epochs before their ephemerides are
//! dropped with their reason and fixes start when the ephemerides come; the RTCM and RINEX paths
//! of the same data agree; and the accuracy against the station's IGS coordinates.
//!
//! Every await has a timeout; nothing asserts on wall-clock speed.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use riccati_pnt::gnss::rtcm::Framer;
use riccati_pnt::gnss::rtcm::crc::crc24q;
use riccati_pnt::server::{self, Config, Limits, Running};
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::support::{enu_offset, fixture, rms, run_binary};

const STEP: Duration = Duration::from_secs(60);
type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// GMSD (Nakatane, Tanegashima), IGS weekly combined solution 2131 (IGS14, epoch 2020-11-11
/// 12:00), `data/pos/igs20P2131_wocov.snx` of RTKLIB 2.4.3 b34 — see fixtures/rtcm/README.md.
pub const GMSD_IGS_M: [f64; 3] = [-3_607_665.544_544, 4_147_867.881_306, 3_223_716.918_844];

async fn within<F: std::future::Future>(what: &str, future: F) -> F::Output {
    match tokio::time::timeout(STEP, future).await {
        Ok(v) => v,
        Err(_) => panic!("timed out: {what}"),
    }
}

/// A seeded xorshift, for reproducible chunkings and corruptions.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n as u64) as usize
    }
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(fixture(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn gmsd7() -> Vec<u8> {
    read("rtcm/GMSD7_20121014.rtcm3")
}

fn gmsd7_nav() -> Vec<u8> {
    read("rtcm/GMSD7_20121014.nav")
}

fn gmsd7_session() -> Value {
    serde_json::from_slice(&read("sessions/gnss-rtcm-gmsd7.json")).unwrap()
}

/// The stream cut at frame boundaries: every frame's bytes, and what follows the last one.
fn frames(stream: &[u8]) -> (Vec<Vec<u8>>, Vec<u8>) {
    let mut out = Vec::new();
    let mut framer = Framer::new();
    framer.push(stream, |f| out.push(f.bytes().to_vec()));
    let used: usize = out.iter().map(Vec::len).sum();
    let tail = stream[stream.len() - framer.pending_len()..].to_vec();
    assert_eq!(used + tail.len() + framer.stats().bytes_skipped as usize, stream.len());
    (out, tail)
}

fn message_type(frame: &[u8]) -> u16 {
    (u16::from(frame[3]) << 4) | (u16::from(frame[4]) >> 4)
}

/// An intact frame around `payload` (RTCM 10403.3 §4).
fn frame_of(payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0xd3, (payload.len() >> 8) as u8 & 0x3, payload.len() as u8];
    f.extend_from_slice(payload);
    let crc = crc24q(&f);
    f.extend_from_slice(&[(crc >> 16) as u8, (crc >> 8) as u8, crc as u8]);
    f
}

struct Server {
    running: Running,
    base: String,
    http: reqwest::Client,
}

impl Server {
    async fn start(limits: Limits) -> Self {
        let config = Config { addr: "127.0.0.1:0".into(), limits, admin_token: None, ..Config::default() };
        let running = within("spawn", server::spawn(config)).await.expect("server starts");
        let base = format!("http://{}", running.local_addr());
        Self { running, base, http: reqwest::Client::new() }
    }

    async fn send(&self, request: reqwest::RequestBuilder) -> (StatusCode, Value) {
        let response = within("request", request.send()).await.expect("request sent");
        let status = response.status();
        let text = within("body", response.text()).await.expect("body read");
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    async fn create(&self, session: &Value) -> (String, String) {
        let request = self.http.post(format!("{}/v1/sessions", self.base)).json(session);
        let (status, body) = self.send(request).await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        (body["id"].as_str().unwrap().to_string(), body["token"].as_str().unwrap().to_string())
    }

    async fn post(&self, id: &str, token: &str, route: &str, kind: &str, body: Vec<u8>) -> (StatusCode, Value) {
        let request = self
            .http
            .post(format!("{}/v1/sessions/{id}/{route}", self.base))
            .bearer_auth(token)
            .header("content-type", kind)
            .body(body);
        self.send(request).await
    }

    /// Post and expect 200.
    async fn ok(&self, id: &str, token: &str, route: &str, kind: &str, body: Vec<u8>) -> Value {
        let (status, reply) = self.post(id, token, route, kind, body).await;
        assert_eq!(status, StatusCode::OK, "{reply}");
        reply
    }

    async fn socket(&self, id: &str, token: &str) -> Ws {
        let url = format!("ws://{}/v1/sessions/{id}/stream", self.running.local_addr());
        let mut request = url.into_client_request().unwrap();
        request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
        let (mut ws, _) = within("ws connect", tokio_tungstenite::connect_async(request)).await.unwrap();
        assert_eq!(next_json(&mut ws).await["type"], "subscribed");
        ws
    }

    async fn metrics(&self) -> String {
        let response = within("metrics", self.http.get(format!("{}/metrics", self.base)).send()).await.unwrap();
        within("metrics body", response.text()).await.unwrap()
    }

    async fn stop(self) {
        self.running.shutdown();
        within("shutdown", self.running.join()).await.expect("clean shutdown");
    }
}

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

/// The value of a metric line `name value` (labels included in `name`).
fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name).and_then(|rest| rest.strip_prefix(' ')))
        .map_or(0.0, |v| v.parse().unwrap())
}

fn fixes(reply: &Value) -> Vec<Value> {
    reply["fixes"].as_array().unwrap_or_else(|| panic!("no fixes in {reply}")).clone()
}

/// `solve ...` with the real binary: one fix per line.
fn cli(args: &[&str], stdin: &[u8]) -> Vec<Value> {
    let output = run_binary(args, stdin);
    assert!(output.status.success(), "{args:?}: {}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8(output.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn path(p: &str) -> String {
    fixture(p).to_str().unwrap().to_string()
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    encoder.write_all(bytes).unwrap();
    encoder.finish().unwrap()
}

fn position(fix: &Value) -> [f64; 3] {
    let p = fix["position"].as_array().unwrap();
    [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap()]
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

// ---------------------------------------------------------------------------------------------

/// A RINEX upload (RINEX 2 and 3, Compact RINEX 1.0 and 3.0, gzip) gives exactly the fixes of
/// `solve --rinex-obs/--rinex-nav` on the same files.
#[tokio::test(flavor = "multi_thread")]
async fn rinex_uploads_give_the_fixes_of_solve_rinex() {
    let server = Server::start(Limits::DEFAULT).await;
    let cases = [
        (
            "real/nya1_2024124/NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx",
            "real/nya1_2024124/NYA100NOR_S_20241240000_01D_GN.rnx",
            false,
        ),
        (
            "real/nya1_2024124/NYA100NOR_S_20241240000_01H_30S_MO_first1h.crx.gz",
            "real/nya1_2024124/NYA100NOR_S_20241240000_01D_GN.rnx",
            true,
        ),
        ("real/gsi0759_2005092/07590920.05o", "real/gsi0759_2005092/07590920.05n", false),
        ("real/gsi0759_2005092/07590920.05d", "real/gsi0759_2005092/07590920.05n", true),
        ("rtcm/GMSD7_20121014_bdt.obs.gz", "rtcm/GMSD7_20121014.nav", false),
    ];
    let session = path("sessions/gnss-default.json");
    for (obs, nav, gzip_nav) in cases {
        let want = cli(&["solve", "--session", &session, "--rinex-obs", &path(obs), "--rinex-nav", &path(nav)], b"");
        let (id, token) = server.create(&json!({"model": "clock_bias", "dimension": 3, "input": "gnss"})).await;
        let nav_bytes = if gzip_nav { gzip(&read(nav)) } else { read(nav) };
        let reply = server.ok(&id, &token, "navigation", "text/x-rinex", nav_bytes).await;
        assert!(reply["accepted"].as_u64().unwrap() > 10, "{reply}");
        let reply = server.ok(&id, &token, "observations", "text/x-rinex", read(obs)).await;
        let got = fixes(&reply);
        assert_eq!(got.len(), want.len(), "{obs}: {}", reply["dropped"]);
        // Bit-identical JSON, so within 1e-6 m a fortiori.
        for (a, b) in got.iter().zip(&want) {
            assert!(distance(&position(a), &position(b)) <= 1e-6, "{obs}: {} vs {}", a["position"], b["position"]);
            assert_eq!(a, b, "{obs} at t = {}", a["t"]);
        }
        // GMSD7's first epoch has no GPS satellite (RTKLIB's convbin leaves them out): dropped.
        let dropped = reply["dropped"].as_array().unwrap();
        if obs.contains("GMSD7") {
            assert_eq!(dropped.len(), 1, "{dropped:?}");
            assert_eq!((dropped[0]["reason"].as_str(), dropped[0]["line"].as_u64()), (Some("no_satellites"), Some(40)));
        } else {
            assert!(dropped.is_empty(), "{obs}: {dropped:?}");
        }
    }
    server.stop().await;
}

/// The RTCM 3 recording: the whole file in one post, 1-byte posts then random ones, WebSocket
/// binary messages of random sizes, a subscriber's `fix` messages, `solve --rtcm FILE` and
/// `solve --rtcm -` — all the same fixes, to the bit.
#[tokio::test(flavor = "multi_thread")]
async fn rtcm_in_any_chunks_by_http_and_websocket_gives_the_same_fixes() {
    let stream = gmsd7();
    let session = path("sessions/gnss-rtcm-gmsd7.json");
    let (rtcm, nav) = (path("rtcm/GMSD7_20121014.rtcm3"), path("rtcm/GMSD7_20121014.nav"));
    let want = cli(&["solve", "--session", &session, "--rtcm", &rtcm, "--rtcm-nav", &nav], b"");
    assert_eq!(want.len(), 257);
    assert_eq!(cli(&["solve", "--session", &session, "--rtcm", "-", "--rtcm-nav", &nav], &stream), want);

    let server = Server::start(Limits::DEFAULT).await;
    // Whole.
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let reply = server.ok(&id, &token, "observations", "application/rtcm3", stream.clone()).await;
    assert_eq!(fixes(&reply), want);
    let counts = &reply["rtcm"];
    assert_eq!((counts["bytes"].as_u64(), counts["crc_errors"].as_u64()), (Some(262_144), Some(0)));
    assert_eq!((counts["epochs"].as_u64(), counts["pending_bytes"].as_u64()), (Some(257), Some(302)));

    // 1-byte posts for the first 3000 bytes, then seeded random chunks up to 9000 bytes.
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let (mut got, mut at, mut posts) = (Vec::new(), 0, 0);
    while at < stream.len() {
        let n = if at < 3000 { 1 } else { 1 + rng.below(9000) };
        let end = (at + n).min(stream.len());
        let reply = server.ok(&id, &token, "observations", "gnss/data", stream[at..end].to_vec()).await;
        got.extend(fixes(&reply));
        assert!(reply["dropped"].as_array().unwrap().is_empty());
        (at, posts) = (end, posts + 1);
    }
    assert!(posts > 3000);
    assert_eq!(got, want, "chunked by HTTP");

    // WebSocket binary messages, and a second subscriber's fix messages.
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let mut watcher = server.socket(&id, &token).await;
    let mut ws = server.socket(&id, &token).await;
    let mut rng = Rng(42);
    let (mut got, mut at) = (Vec::new(), 0);
    while at < stream.len() {
        let end = (at + 1 + rng.below(4096)).min(stream.len());
        within("send", ws.send(Message::binary(stream[at..end].to_vec()))).await.unwrap();
        let reply = next_json(&mut ws).await;
        assert_eq!(reply["type"], "observations", "{reply}");
        got.extend(fixes(&reply));
        at = end;
    }
    assert_eq!(got, want, "by WebSocket");
    let mut streamed = Vec::new();
    while streamed.len() < want.len() {
        let message = next_json(&mut watcher).await;
        assert_eq!(message["type"], "fix", "{message}");
        streamed.push(message["fix"].clone());
    }
    assert_eq!(streamed, want, "to a subscriber");
    server.stop().await;
}

/// Frames with a bad CRC, garbage between frames, a message type not decoded and random bytes:
/// counted (reply, session, /metrics) and skipped; the epochs they cost are dropped with their
/// reason, every other one gives its fix, and nothing panics.
#[tokio::test(flavor = "multi_thread")]
async fn corrupt_frames_and_garbage_are_counted_and_skipped() {
    let (clean, tail) = frames(&gmsd7());
    let mut rng = Rng(7);
    let mut stream = Vec::new();
    let mut corrupted = 0;
    for (i, f) in clean.iter().enumerate() {
        let mut f = f.clone();
        if message_type(&f) == 1077 && i % 20 == 7 {
            // One bit of the payload: the CRC fails, the epoch loses its GPS satellites.
            let k = 6 + rng.below(f.len() - 9);
            f[k] ^= 1 << rng.below(8);
            corrupted += 1;
        }
        stream.extend_from_slice(&f);
        if i % 50 == 3 {
            stream.extend_from_slice(b"\r\n<OK\r\n modem chatter \x00\x01\x7f");
        }
        if i == 100 {
            // A proprietary message number (4090): intact, not decoded.
            stream.extend(frame_of(&[0xff, 0xa0, 1, 2, 3, 4]));
        }
    }
    stream.extend_from_slice(&tail);
    assert!(corrupted >= 10);

    let server = Server::start(Limits::DEFAULT).await;
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let (mut got, mut dropped) = (Vec::new(), Vec::new());
    let mut totals = [0u64; 4];
    let mut at = 0;
    while at < stream.len() {
        let end = (at + 1 + rng.below(5000)).min(stream.len());
        let reply = server.ok(&id, &token, "observations", "application/rtcm3", stream[at..end].to_vec()).await;
        got.extend(fixes(&reply));
        dropped.extend(reply["dropped"].as_array().unwrap().clone());
        for (slot, key) in totals.iter_mut().zip(["frames", "crc_errors", "bytes_skipped", "unknown_messages"]) {
            *slot += reply["rtcm"][key].as_u64().unwrap();
        }
        at = end;
    }
    let [frames_ok, crc_errors, skipped, unknown] = totals;
    assert_eq!(frames_ok as usize, clean.len() - corrupted + 1);
    // A 0xD3 inside a corrupted frame may start a false frame: at least one error per corruption.
    assert!(crc_errors as usize >= corrupted, "{crc_errors} CRC errors for {corrupted} corrupted frames");
    assert!(skipped > 0);
    // 1007, 1008, 1033 (antenna and receiver descriptors) ×28 each, 1020 (GLONASS
    // ephemerides) ×16, and the 4090.
    assert_eq!(unknown, 3 * 28 + 16 + 1);
    // Each corrupted 1077 costs its epoch's GPS satellites: that epoch is dropped, named so.
    assert_eq!(dropped.len(), corrupted, "{dropped:?}");
    assert!(dropped.iter().all(|d| d["reason"] == "no_satellites"), "{dropped:?}");
    assert_eq!(got.len() + dropped.len(), 257);
    let (_, info) = server.send(server.http.get(format!("{}/v1/sessions/{id}", server.base)).bearer_auth(&token)).await;
    assert_eq!(info["gnss"]["rtcm"]["crc_errors"].as_u64(), Some(crc_errors));
    assert_eq!(info["gnss"]["epochs_dropped"].as_u64(), Some(corrupted as u64));
    let metrics = server.metrics().await;
    assert_eq!(metric(&metrics, "riccati_pnt_rtcm_crc_errors_total"), crc_errors as f64);
    assert_eq!(metric(&metrics, "riccati_pnt_rtcm_unknown_messages_total"), unknown as f64);
    assert_eq!(metric(&metrics, "riccati_pnt_rtcm_bytes_skipped_total"), skipped as f64);
    assert_eq!(metric(&metrics, "riccati_pnt_gnss_epochs_dropped_total{reason=\"no_satellites\"}"), corrupted as f64);
    assert_eq!(metric(&metrics, "riccati_pnt_gnss_epochs_reduced_total"), got.len() as f64);

    // Random bytes by HTTP and WebSocket: answered, counted, the session still works.
    let (id, token) = server.create(&gmsd7_session()).await;
    let mut ws = server.socket(&id, &token).await;
    for round in 0..200 {
        let noise: Vec<u8> = (0..1 + rng.below(3000)).map(|_| rng.below(256) as u8).collect();
        if round % 2 == 0 {
            server.ok(&id, &token, "observations", "application/rtcm3", noise).await;
        } else {
            within("send", ws.send(Message::binary(noise))).await.unwrap();
            assert_eq!(next_json(&mut ws).await["type"], "observations");
        }
    }
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    // After the noise, a whole stream still decodes (its first frame may be taken by a false start).
    let reply = server.ok(&id, &token, "observations", "application/rtcm3", gmsd7()).await;
    assert!(fixes(&reply).len() >= 255, "{}", reply["rtcm"]);
    server.stop().await;
}

/// Observations before their ephemerides: each epoch dropped with its reason, never an error;
/// fixes start as soon as the ephemerides arrive — in the stream itself (the recording's 1019s
/// come during its first three minutes), or later on the navigation route.
#[tokio::test(flavor = "multi_thread")]
async fn epochs_before_their_ephemerides_are_dropped_and_fixes_start_when_they_arrive() {
    let server = Server::start(Limits::DEFAULT).await;
    // The stream's own ephemerides, as they come.
    let (id, token) = server.create(&gmsd7_session()).await;
    let reply = server.ok(&id, &token, "observations", "application/rtcm3", gmsd7()).await;
    let (got, dropped) = (fixes(&reply), reply["dropped"].as_array().unwrap().clone());
    assert_eq!(got.len() + dropped.len(), 257);
    assert!(!got.is_empty() && !dropped.is_empty());
    let first_fix = got[0]["t"].as_f64().unwrap();
    assert!(dropped.iter().all(|d| d["t"].as_f64().unwrap() < first_fix), "fixes start once, then keep coming");
    assert_eq!(dropped[0]["reason"], "no_ephemeris", "{}", dropped[0]);
    assert!(dropped.iter().all(|d| d["reason"] == "no_ephemeris" || d["reason"] == "no_position"));
    assert_eq!(reply["rtcm"]["ephemerides"].as_u64(), Some(15));
    assert!(reply["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("Klobuchar")));

    // Ephemerides held back from the stream and sent later to the navigation route (RTCM 3).
    let (all, tail) = frames(&gmsd7());
    let is_eph = |f: &Vec<u8>| message_type(f) == 1019;
    let observations: Vec<u8> = all.iter().filter(|f| !is_eph(f)).flatten().copied().chain(tail).collect();
    let ephemerides: Vec<u8> = all.iter().filter(|f| is_eph(f)).flatten().copied().collect();
    let half = observations.len() / 2;
    let (id, token) = server.create(&gmsd7_session()).await;
    let before = server.ok(&id, &token, "observations", "application/rtcm3", observations[..half].to_vec()).await;
    assert!(fixes(&before).is_empty());
    let early = before["dropped"].as_array().unwrap();
    assert!(early.len() > 100 && early.iter().all(|d| d["reason"] == "no_ephemeris"), "{early:?}");
    let nav = server.ok(&id, &token, "navigation", "application/rtcm3", ephemerides).await;
    assert_eq!((nav["accepted"].as_u64(), nav["ephemerides"].as_u64()), (Some(15), Some(15)), "{nav}");
    let after = server.ok(&id, &token, "observations", "application/rtcm3", observations[half..].to_vec()).await;
    assert!(after["dropped"].as_array().unwrap().is_empty(), "{}", after["dropped"]);
    assert_eq!(early.len() + fixes(&after).len(), 257);
    let metrics = server.metrics().await;
    assert!(metric(&metrics, "riccati_pnt_gnss_epochs_dropped_total{reason=\"no_ephemeris\"}") >= early.len() as f64);
    assert!(metric(&metrics, "riccati_pnt_ephemerides_accepted_total") >= 30.0);
    server.stop().await;
}

/// The RTCM 3 stream and convbin's RINEX of it (the RINEX lacks the first epoch's GPS, so the
/// stream loses that epoch's observation messages too): the same satellites at every epoch and
/// fixes within millimetres once settled (the RINEX ranges are rounded to 1 mm); and the
/// accuracy against the station's IGS coordinates, beside RTKLIB's single-point solution of the
/// same stream (fixtures/rtcm/README.md).
#[tokio::test(flavor = "multi_thread")]
async fn the_rtcm_and_rinex_paths_of_the_same_data_agree() {
    let server = Server::start(Limits::DEFAULT).await;
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let rinex =
        fixes(&server.ok(&id, &token, "observations", "text/x-rinex", read("rtcm/GMSD7_20121014_bdt.obs.gz")).await);

    let (all, tail) = frames(&gmsd7());
    let first_epoch_end = all.iter().position(|f| message_type(f) == 1127).unwrap();
    let observation = |f: &Vec<u8>| matches!(message_type(f), 1077 | 1087 | 1117 | 1127);
    let stream: Vec<u8> = all
        .iter()
        .enumerate()
        .filter(|(i, f)| *i > first_epoch_end || !observation(f))
        .flat_map(|(_, f)| f.iter().copied())
        .chain(tail)
        .collect();
    let (id, token) = server.create(&gmsd7_session()).await;
    server.ok(&id, &token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    let rtcm = fixes(&server.ok(&id, &token, "observations", "application/rtcm3", stream).await);
    assert_eq!((rinex.len(), rtcm.len()), (256, 256));
    // The reduced epochs agree to the RINEX rounding (< 1 mm in range, 2 mm in the snapshot
    // position); the estimator's cold start with 4 satellites (PDOP 6.3) turns that into 0.46 m
    // at the first fix, which the next epochs average away (∝ 1/n).
    let mut settled = 0.0f64;
    for (a, b) in rinex.iter().zip(&rtcm) {
        assert_eq!((&a["t"], &a["satellites_used"]), (&b["t"], &b["satellites_used"]));
        let d = distance(&position(a), &position(b));
        let sigma: f64 = a["sigma"]["position"].as_array().unwrap().iter().map(|s| s.as_f64().unwrap().powi(2)).sum();
        assert!(d < 0.1 * sigma.sqrt(), "t = {}: RTCM vs RINEX {d} m, σ {} m", a["t"], sigma.sqrt());
        if a["t"].as_f64().unwrap() >= 1_034_208_112.0 {
            settled = settled.max(d);
        }
    }
    assert!(settled < 3e-3, "RTCM vs RINEX over the last 129 epochs: {settled} m");
    assert!(distance(&position(&rinex[255]), &position(&rtcm[255])) < 1e-3);

    // Against the IGS coordinates, from 00:01:52 GPS on (the last 129 epochs): GPS only, 4
    // satellites (HDOP ≈ 5.8), no Klobuchar coefficients in RTCM 3 — metres, as RTKLIB's (README).
    let settled = rtcm.iter().filter(|f| f["t"].as_f64().unwrap() >= 1_034_208_112.0);
    let errors: Vec<[f64; 3]> = settled.map(|f| enu_offset(&GMSD_IGS_M, &position(f))).collect();
    assert_eq!(errors.len(), 129);
    let three_d: Vec<f64> = errors.iter().map(|e| (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()).collect();
    let horizontal: Vec<f64> = errors.iter().map(|e| e[0].hypot(e[1])).collect();
    let vertical: Vec<f64> = errors.iter().map(|e| e[2]).collect();
    // RTKLIB 2.4.3 rnx2rtkp, GPS only, same window: 3-D RMS 20.64 m, horizontal 19.07 m, vertical 7.89 m.
    assert!(rms(&three_d) < 20.64, "3-D RMS {}", rms(&three_d));
    assert!(rms(&horizontal) < 19.07, "horizontal RMS {}", rms(&horizontal));
    assert!(rms(&vertical) < 7.89, "vertical RMS {}", rms(&vertical));
    server.stop().await;
}

/// Each session takes only its own input, every media type is checked, a bad body names its
/// place, and a refused upload changes nothing.
#[tokio::test(flavor = "multi_thread")]
async fn wrong_input_media_types_and_bad_bodies_are_refused_by_name() {
    let server = Server::start(Limits { max_epochs_per_batch: 100, ..Limits::DEFAULT }).await;
    let (epochs_id, epochs_token) = server.create(&json!({"model": "clock_bias", "dimension": 3})).await;
    let (status, reply) = server.post(&epochs_id, &epochs_token, "observations", "application/rtcm3", gmsd7()).await;
    assert_eq!(
        (status, &reply["error"]["code"], &reply["error"]["details"]["path"]),
        (StatusCode::CONFLICT, &json!("wrong_input"), &json!("input"))
    );
    let (status, _) = server.post(&epochs_id, &epochs_token, "navigation", "text/x-rinex", gmsd7_nav()).await;
    assert_eq!(status, StatusCode::CONFLICT);
    let mut ws = server.socket(&epochs_id, &epochs_token).await;
    within("send", ws.send(Message::binary(gmsd7()[..100].to_vec()))).await.unwrap();
    assert_eq!(next_json(&mut ws).await["error"]["code"], "invalid_json");

    let (id, token) = server.create(&gmsd7_session()).await;
    let batch = json!({"epochs": [{"t": 1.0, "satellites": []}]}).to_string().into_bytes();
    let (status, reply) = server.post(&id, &token, "measurements", "application/json", batch).await;
    assert_eq!((status, &reply["error"]["code"]), (StatusCode::CONFLICT, &json!("wrong_input")), "{reply}");
    for (route, kind) in [
        ("observations", "text/plain"),
        ("observations", "application/octet-stream"),
        ("navigation", "application/json"),
    ] {
        let (status, reply) = server.post(&id, &token, route, kind, b"x".to_vec()).await;
        assert_eq!(
            (status, &reply["error"]["code"]),
            (StatusCode::UNSUPPORTED_MEDIA_TYPE, &json!("unsupported_media_type")),
            "{route} {kind}"
        );
    }
    // A RINEX file cut inside its header; one with a bad epoch record: the line is named.
    let obs = read("real/gsi0759_2005092/07590920.05o");
    let text = String::from_utf8_lossy(&obs).into_owned();
    let (status, reply) = server.post(&id, &token, "observations", "text/x-rinex", obs[..500].to_vec()).await;
    assert_eq!((status, &reply["error"]["code"]), (StatusCode::BAD_REQUEST, &json!("invalid_rinex")), "{reply}");
    let header_lines = text.lines().position(|l| l.contains("END OF HEADER")).unwrap() + 1;
    let mut bad: Vec<&str> = text.lines().collect();
    let broken = bad[header_lines].replacen(" 05  4  2", " 05 13  2", 1);
    bad[header_lines] = &broken;
    let (status, reply) = server.post(&id, &token, "observations", "text/x-rinex", bad.join("\n").into_bytes()).await;
    assert_eq!(
        (status, &reply["error"]["details"]["line"]),
        (StatusCode::BAD_REQUEST, &json!(header_lines + 1)),
        "{reply}"
    );
    let (status, reply) = server.post(&id, &token, "navigation", "text/x-rinex", gzip(b"garbage")).await;
    assert_eq!((status, &reply["error"]["code"]), (StatusCode::BAD_REQUEST, &json!("invalid_rinex")), "{reply}");
    // Raw JSON: the path of the problem.
    let raw = json!({"epochs": [{"gps_time_s": 1e9, "observations": {"G05": {"pseudorange_m": "far"}}}]}).to_string();
    let (status, reply) = server.post(&id, &token, "observations", "application/json", raw.into_bytes()).await;
    assert_eq!(
        (status, &reply["error"]["details"]["path"]),
        (StatusCode::BAD_REQUEST, &json!("epochs[0].observations.G05.pseudorange_m")),
        "{reply}"
    );
    // More epochs than a request may hold: refused whole, nothing applied.
    let (status, reply) = server.post(&id, &token, "observations", "application/rtcm3", gmsd7()).await;
    assert_eq!(
        (status, &reply["error"]["code"], &reply["error"]["details"]["limit"]),
        (StatusCode::PAYLOAD_TOO_LARGE, &json!("batch_too_large"), &json!(100))
    );
    let (_, info) = server.send(server.http.get(format!("{}/v1/sessions/{id}", server.base)).bearer_auth(&token)).await;
    assert_eq!(
        (info["gnss"]["rtcm"]["bytes"].as_u64(), info["counters"]["rejected_batches"].as_u64()),
        (Some(0), Some(5)),
        "{info}"
    );
    let reply = server.ok(&id, &token, "observations", "application/rtcm3", gmsd7()[..30_000].to_vec()).await;
    assert_eq!(reply["rtcm"]["bytes"].as_u64(), Some(30_000));
    server.stop().await;
}

/// `solve --rtcm`: NMEA out of an RTCM pipe, one sentence group per fix.
#[test]
fn solve_rtcm_writes_nmea_from_a_pipe() {
    let session = path("sessions/gnss-rtcm-gmsd7.json");
    let nav = path("rtcm/GMSD7_20121014.nav");
    let output =
        run_binary(&["solve", "--session", &session, "--rtcm", "-", "--rtcm-nav", &nav, "--format", "nmea"], &gmsd7());
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let text = String::from_utf8(output.stdout).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("$GPGGA")).count(), 257);
}
