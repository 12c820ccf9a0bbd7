//! The dashboard, in a real browser: the service in-process on 127.0.0.1, headless Chromium
//! (Debian's `chromium`; `.ci/setup` installs it) driven over the DevTools protocol from here
//! (a small client over a WebSocket). The page opens a session from its URL fragment, the NYA1
//! epochs are posted over HTTP, and the DOM must show every fix and the last position — through
//! a lag notice (a stream ring of 4 fixes) and a dropped socket, both filled from
//! `GET .../fixes?after=`. No console error, no request beyond the service, and a screenshot
//! that is a real picture (`target/dashboard.png`; `RICCATI_PNT_UPDATE_SCREENSHOT=1` also writes
//! `docs/figures/dashboard.png`). The offline report of the same run is checked in the same
//! browser, from its file, with the network watched.
//!
//! Without Chromium the browser tests say so and pass, unless `RICCATI_PNT_REQUIRE_BROWSER` is
//! set (`.ci/run` sets it, so CI cannot skip them). Every wait is bounded.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use riccati_pnt::server::{self, Config, Limits, Running};
use riccati_pnt::wire::{self, Fix};
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::support::{fixture, run_binary};

/// Bound on any single wait.
const STEP: Duration = Duration::from_secs(30);
const REQUIRE_ENV: &str = "RICCATI_PNT_REQUIRE_BROWSER";
const UPDATE_ENV: &str = "RICCATI_PNT_UPDATE_SCREENSHOT";
const VIEWPORT: (u32, u32) = (1440, 1700);

/// The Chromium to drive: `RICCATI_PNT_CHROMIUM`, else the first of the usual names on `PATH`.
fn chromium() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("RICCATI_PNT_CHROMIUM") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH")?;
    for name in ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable"] {
        for dir in std::env::split_paths(&path) {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return Some(candidate);
            }
        }
    }
    None
}

/// The browser, or `None` (with a message) when there is none and none is required.
fn browser_or_skip(test: &str) -> Option<PathBuf> {
    match chromium() {
        Some(path) => Some(path),
        None if std::env::var_os(REQUIRE_ENV).is_some() => {
            panic!("{test}: no Chromium found and {REQUIRE_ENV} is set (install it: bash .ci/setup)")
        }
        None => {
            eprintln!(
                "SKIPPED {test}: no Chromium (apt-get install chromium, or bash .ci/setup); set {REQUIRE_ENV} to fail instead"
            );
            None
        }
    }
}

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Headless Chromium with one page, and a DevTools client attached to that page.
struct Browser {
    child: Child,
    profile: PathBuf,
    ws: Ws,
    next_id: u64,
    /// Every event received so far (`method`, `params`).
    events: Vec<Value>,
}

impl Browser {
    async fn launch(binary: &Path) -> Self {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let profile = std::env::temp_dir().join(format!("riccati-pnt-chromium-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&profile).unwrap();
        let child = Command::new(binary)
            .args([
                "--headless=new",
                "--remote-debugging-port=0",
                "--remote-debugging-address=127.0.0.1",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--disable-extensions",
                "--disable-default-apps",
                "--no-first-run",
                "--no-default-browser-check",
                "--hide-scrollbars",
                "--mute-audio",
                &format!("--window-size={},{}", VIEWPORT.0, VIEWPORT.1),
                &format!("--user-data-dir={}", profile.display()),
                "about:blank",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", binary.display()));
        // Chromium writes the port it chose (and the browser target's path) here.
        let port_file = profile.join("DevToolsActivePort");
        let started = Instant::now();
        let port: u16 = loop {
            if let Some(port) = std::fs::read_to_string(&port_file).ok().and_then(|t| t.lines().next()?.parse().ok()) {
                break port;
            }
            assert!(started.elapsed() < STEP, "Chromium did not open its DevTools port within {STEP:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        // The page target Chromium opened (about:blank).
        let http = reqwest::Client::new();
        let page_url = loop {
            let list: Option<Vec<Value>> = match http.get(format!("http://127.0.0.1:{port}/json/list")).send().await {
                Ok(reply) => reply.json().await.ok(),
                Err(_) => None,
            };
            let page = list.unwrap_or_default().into_iter().find(|t| t["type"] == "page");
            if let Some(url) = page.and_then(|p| p["webSocketDebuggerUrl"].as_str().map(str::to_string)) {
                break url;
            }
            assert!(started.elapsed() < STEP, "no page target in Chromium within {STEP:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        let (ws, _) = within("devtools connect", tokio_tungstenite::connect_async(page_url.as_str())).await.unwrap();
        let mut browser = Self { child, profile, ws, next_id: 1, events: Vec::new() };
        for method in ["Runtime.enable", "Log.enable", "Page.enable", "Network.enable"] {
            browser.call(method, json!({})).await;
        }
        let (w, h) = VIEWPORT;
        browser
            .call(
                "Emulation.setDeviceMetricsOverride",
                json!({"width": w, "height": h, "deviceScaleFactor": 1, "mobile": false}),
            )
            .await;
        browser
    }

    /// Send a command and wait for its result (events meanwhile are kept).
    async fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let message = json!({"id": id, "method": method, "params": params}).to_string();
        within("devtools send", self.ws.send(Message::text(message))).await.unwrap();
        let deadline = Instant::now() + STEP;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let next = tokio::time::timeout(left, self.ws.next()).await;
            let text = match next {
                Ok(Some(Ok(Message::Text(text)))) => text,
                Ok(Some(Ok(_))) => continue,
                other => panic!("{method}: DevTools connection failed: {other:?}"),
            };
            let value: Value = serde_json::from_str(&text).unwrap();
            if value["id"] == id {
                if let Some(error) = value.get("error") {
                    panic!("{method}: {error}");
                }
                return value["result"].clone();
            }
            if value.get("method").is_some() {
                self.events.push(value);
            }
        }
    }

    /// Evaluate a JavaScript expression in the page; its value.
    async fn eval(&mut self, expression: &str) -> Value {
        let result = self.call("Runtime.evaluate", json!({"expression": expression, "returnByValue": true})).await;
        if let Some(exception) = result.get("exceptionDetails") {
            panic!("{expression}: {exception}");
        }
        result["result"]["value"].clone()
    }

    /// Poll `expression` until it is true (bounded).
    async fn wait_for(&mut self, what: &str, expression: &str) {
        let started = Instant::now();
        loop {
            // Not yet loaded (no body, no element) counts as not yet true.
            let guarded = format!("(() => {{ try {{ return ({expression}); }} catch (e) {{ return false; }} }})()");
            if self.eval(&guarded).await == Value::Bool(true) {
                return;
            }
            if started.elapsed() > STEP {
                let status = self.eval("document.body.dataset.status + ' ' + document.getElementById('fix-count').textContent + ' ' + document.getElementById('events').textContent").await;
                panic!("timed out waiting for {what}: page status {status}");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    async fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({"url": url})).await;
    }

    /// Console errors, uncaught exceptions and error log entries seen so far.
    fn errors(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| {
                let p = &e["params"];
                match e["method"].as_str()? {
                    "Runtime.exceptionThrown" => Some(format!("exception: {}", p["exceptionDetails"])),
                    "Runtime.consoleAPICalled" if matches!(p["type"].as_str(), Some("error" | "assert")) => {
                        Some(format!("console.{}: {}", p["type"], p["args"]))
                    }
                    "Log.entryAdded" if p["entry"]["level"] == "error" => {
                        Some(format!("log: {} {}", p["entry"]["text"], p["entry"]["url"]))
                    }
                    "Network.loadingFailed" if p["canceled"] != true => Some(format!("load failed: {p}")),
                    _ => None,
                }
            })
            .collect()
    }

    /// Every URL the page asked for (requests and WebSockets).
    fn requested_urls(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e["method"].as_str()? {
                "Network.requestWillBeSent" => e["params"]["request"]["url"].as_str().map(str::to_string),
                "Network.webSocketCreated" => e["params"]["url"].as_str().map(str::to_string),
                _ => None,
            })
            .collect()
    }

    /// A PNG of the whole page.
    async fn screenshot(&mut self) -> Vec<u8> {
        let shot = self.call("Page.captureScreenshot", json!({"format": "png", "captureBeyondViewport": true})).await;
        base64_decode(shot["data"].as_str().expect("screenshot data"))
    }

    async fn close(mut self) {
        let id = self.next_id;
        let message = json!({"id": id, "method": "Browser.close", "params": {}}).to_string();
        let _ = tokio::time::timeout(Duration::from_secs(5), self.ws.send(Message::text(message))).await;
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(10) {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !matches!(self.child.try_wait(), Ok(Some(_))) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

async fn within<F: std::future::Future>(what: &str, future: F) -> F::Output {
    match tokio::time::timeout(STEP, future).await {
        Ok(v) => v,
        Err(_) => panic!("timed out: {what}"),
    }
}

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            other => panic!("not base64: {other}"),
        }
    };
    let bytes: Vec<u8> = text.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=').collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            n |= value(*c) << (18 - 6 * i);
        }
        let produced = chunk.len() * 6 / 8;
        for i in 0..produced {
            out.push((n >> (16 - 8 * i)) as u8);
        }
    }
    out
}

/// A PNG's size and its pixels (8-bit RGB or RGBA, non-interlaced: what Chromium writes),
/// decoded here (zlib via flate2, the five scanline filters by hand).
fn decode_png(png: &[u8]) -> (u32, u32, usize, Vec<u8>) {
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let (mut at, mut idat) = (8, Vec::new());
    let (mut width, mut height, mut channels) = (0, 0, 0);
    while at + 8 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
        let kind = &png[at + 4..at + 8];
        let data = &png[at + 8..at + 8 + len];
        match kind {
            b"IHDR" => {
                width = u32::from_be_bytes(data[0..4].try_into().unwrap());
                height = u32::from_be_bytes(data[4..8].try_into().unwrap());
                assert_eq!(data[8], 8, "8-bit samples");
                channels = match data[9] {
                    2 => 3,
                    6 => 4,
                    other => panic!("colour type {other}"),
                };
                assert_eq!(data[12], 0, "not interlaced");
            }
            b"IDAT" => idat.extend_from_slice(data),
            b"IEND" => break,
            _ => {}
        }
        at += 12 + len;
    }
    let mut raw = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::ZlibDecoder::new(&idat[..]), &mut raw).unwrap();
    let stride = width as usize * channels;
    assert_eq!(raw.len(), (stride + 1) * height as usize, "scanlines");
    let mut pixels = vec![0u8; stride * height as usize];
    for y in 0..height as usize {
        let filter = raw[y * (stride + 1)];
        let line = &raw[y * (stride + 1) + 1..(y + 1) * (stride + 1)];
        for x in 0..stride {
            let a = if x >= channels { pixels[y * stride + x - channels] } else { 0 };
            let b = if y > 0 { pixels[(y - 1) * stride + x] } else { 0 };
            let c = if x >= channels && y > 0 { pixels[(y - 1) * stride + x - channels] } else { 0 };
            let predictor = match filter {
                0 => 0,
                1 => a,
                2 => b,
                3 => ((u16::from(a) + u16::from(b)) / 2) as u8,
                4 => {
                    let p = i16::from(a) + i16::from(b) - i16::from(c);
                    let (pa, pb, pc) = ((p - i16::from(a)).abs(), (p - i16::from(b)).abs(), (p - i16::from(c)).abs());
                    if pa <= pb && pa <= pc {
                        a
                    } else if pb <= pc {
                        b
                    } else {
                        c
                    }
                }
                other => panic!("filter {other}"),
            };
            pixels[y * stride + x] = line[x].wrapping_add(predictor);
        }
    }
    (width, height, channels, pixels)
}

/// A screenshot that shows something: its size, many colours, and much of it not background.
fn check_screenshot(png: &[u8], min_height: u32) {
    let (width, height, channels, pixels) = decode_png(png);
    assert_eq!(width, VIEWPORT.0, "screenshot width");
    assert!(height >= min_height, "screenshot height {height}");
    let mut colours = std::collections::HashMap::<[u8; 3], usize>::new();
    for p in pixels.chunks(channels) {
        *colours.entry([p[0], p[1], p[2]]).or_default() += 1;
    }
    let total = (width * height) as usize;
    let background = colours.values().max().copied().unwrap_or(0);
    assert!(colours.len() > 200, "only {} colours: a blank page?", colours.len());
    assert!(background < total * 9 / 10, "{}% of the picture is one colour", background * 100 / total);
}

fn nya1_lines() -> Vec<String> {
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    text.lines().filter(|l| !l.trim().is_empty()).map(str::to_string).collect()
}

async fn post_ndjson(http: &reqwest::Client, base: &str, id: &str, token: &str, lines: &[String]) -> Vec<Fix> {
    let reply = within(
        "post",
        http.post(format!("{base}/v1/sessions/{id}/measurements"))
            .bearer_auth(token)
            .header("content-type", "application/x-ndjson")
            .body(lines.join("\n"))
            .send(),
    )
    .await
    .unwrap();
    assert_eq!(reply.status(), reqwest::StatusCode::OK);
    let body: Value = within("body", reply.json()).await.unwrap();
    serde_json::from_value(body["fixes"].clone()).unwrap()
}

async fn start_server(limits: Limits) -> (Running, String) {
    let config = Config { addr: "127.0.0.1:0".into(), limits, ..Config::default() };
    let running = within("spawn", server::spawn(config)).await.expect("server starts");
    let base = format!("http://{}", running.local_addr());
    (running, base)
}

#[tokio::test(flavor = "multi_thread")]
async fn dashboard_shows_a_live_session_in_a_real_browser() {
    let Some(binary) = browser_or_skip("dashboard_shows_a_live_session_in_a_real_browser") else { return };
    // A ring of one fix: a batch of 60 makes the page's subscription lag whatever the scheduling
    // (keeping up would take 59 perfectly interleaved hand-overs).
    let (running, base) = start_server(Limits { stream_capacity: 1, ..Limits::DEFAULT }).await;
    let http = reqwest::Client::new();
    let session = std::fs::read_to_string(fixture("sessions/gnss-nya1-outputs.json")).unwrap();
    let created: Value = within(
        "create",
        http.post(format!("{base}/v1/sessions")).header("content-type", "application/json").body(session).send(),
    )
    .await
    .unwrap()
    .json()
    .await
    .unwrap();
    let (id, token) = (created["id"].as_str().unwrap().to_string(), created["token"].as_str().unwrap().to_string());

    let mut browser = Browser::launch(&binary).await;
    browser.navigate(&format!("{base}/#id={id}&token={token}")).await;
    browser.wait_for("the page to subscribe", "document.body.dataset.status === 'live'").await;
    assert_eq!(browser.eval("location.hash").await, json!(format!("#id={id}")), "the token leaves the address bar");

    let lines = nya1_lines();
    assert_eq!(lines.len(), 120);
    let mut fixes = post_ndjson(&http, &base, &id, &token, &lines[..60]).await;
    browser.wait_for("60 fixes", "document.getElementById('fix-count').textContent === '60'").await;
    let events = browser.eval("document.getElementById('events').textContent").await;
    // The page shows a lag exactly when the server sent one (a ring of one fix against a batch
    // of 60 makes that all but certain; the server's own lag tests are in server.rs).
    let metrics =
        within("metrics", async { http.get(format!("{base}/metrics")).send().await?.text().await }).await.unwrap();
    let lag_notices: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("riccati_pnt_websocket_lagged_total "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no lag counter in /metrics:\n{metrics}"));
    let page_lags = browser.eval("window.riccatiDashboard.state.lagged").await;
    assert_eq!(page_lags, json!(lag_notices), "every lag notice the server sent is counted by the page: {events}");
    if lag_notices > 0 {
        assert!(events.as_str().unwrap().contains("lagged"), "the lag notice is shown: {events}");
    } else {
        eprintln!("the page's subscriber kept up with a batch of 60 on a ring of one: no lag to show ({events})");
    }

    // Drop the socket: the page reconnects and fetches what it missed meanwhile.
    browser.eval("window.riccatiDashboard.state.ws.close(4000, 'test'), true").await;
    fixes.extend(post_ndjson(&http, &base, &id, &token, &lines[60..]).await);
    browser.wait_for("120 fixes", "document.getElementById('fix-count').textContent === '120'").await;
    browser.wait_for("the page to be live again", "document.body.dataset.status === 'live'").await;
    let events = browser.eval("document.getElementById('events').textContent").await;
    assert!(events.as_str().unwrap().contains("reconnecting"), "the reconnection is shown: {events}");

    // Every fix once, in order: the same times as the HTTP replies.
    let shown: Vec<f64> =
        serde_json::from_value(browser.eval("window.riccatiDashboard.state.fixes.map(f => f.t)").await).unwrap();
    let posted: Vec<f64> = fixes.iter().map(|f| f.t).collect();
    assert_eq!(shown, posted);

    // The last position, time, satellites and diagnostics as the DOM shows them.
    let last = fixes.last().unwrap();
    let g = last.geodetic.as_ref().unwrap();
    let position = browser.eval("document.getElementById('last-position').textContent").await;
    assert_eq!(position, json!(format!("{:.7}° N, {:.7}° E", g.latitude_deg, g.longitude_deg)));
    let time = browser.eval("document.getElementById('last-time').textContent").await;
    assert_eq!(time, json!("2024-05-03 00:59:30 GPST"));
    let rows = browser.eval("document.querySelectorAll('#residual-table tbody tr').length").await;
    assert_eq!(rows, json!(last.residuals.len()));
    let sky = browser.eval("document.querySelectorAll('#sky g.sat').length").await;
    assert_eq!(sky, json!(last.residuals.len()), "every satellite on the sky plot");
    let charts: Vec<String> = serde_json::from_value(
        browser.eval("[...document.querySelectorAll('#series .chart')].map(c => c.dataset.chart)").await,
    )
    .unwrap();
    for chart in ["clock", "drift", "conditioning", "uniqueness", "dop", "innovation", "enu"] {
        assert!(charts.iter().any(|c| c == chart), "chart {chart} in {charts:?}");
    }
    let flags = browser.eval("document.getElementById('flags').textContent").await;
    assert!(flags.as_str().unwrap().contains("uniqueness: unique"), "{flags}");
    let legend = browser.eval("document.getElementById('track-legend').textContent").await;
    assert!(legend.as_str().unwrap().contains("CEP"), "the error circle about the reference point: {legend}");

    let png = browser.screenshot().await;
    check_screenshot(&png, 1000);
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("target");
    std::fs::create_dir_all(&target).unwrap();
    std::fs::write(target.join("dashboard.png"), &png).unwrap();
    if std::env::var_os(UPDATE_ENV).is_some() {
        std::fs::write(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures/dashboard.png"), &png).unwrap();
    }

    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:#?}");
    for url in browser.requested_urls() {
        let own = url.starts_with(&base) || url.starts_with(&base.replace("http://", "ws://"));
        assert!(own || url.starts_with("data:") || url == "about:blank", "the page asked for {url}");
    }
    browser.close().await;
    running.shutdown();
    within("shutdown", running.join()).await.unwrap();
}

/// `riccati-pnt report`: one HTML file with the fixes of the whole run that needs nothing but
/// itself — no URL in it, and, opened in the browser, no request but its own file.
#[tokio::test(flavor = "multi_thread")]
async fn dashboard_report_is_one_self_contained_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("dashboard-report-test");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("nya1.html");
    let session = fixture("sessions/gnss-nya1-outputs.json");
    let epochs = fixture("real/nya1_2024124/epochs.jsonl");
    let args =
        ["report", "--session", session.to_str().unwrap(), epochs.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let output = run_binary(&args, b"");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let html = std::fs::read_to_string(&out).unwrap();
    for url in ["http://", "https://", "ws://", "wss://"] {
        assert!(!html.contains(url), "the report names {url}");
    }
    for external in ["<link rel=\"stylesheet\"", "<script src", "<img src", "@import"] {
        assert!(!html.contains(external), "the report loads {external}");
    }
    // The data: every fix of the run (as `solve` gives them, less their NMEA).
    let start = html.find(r#"id="riccati-report">"#).unwrap() + r#"id="riccati-report">"#.len();
    let end = start + html[start..].find("</script>").unwrap();
    let data: Value = serde_json::from_str(&html[start..end]).unwrap();
    let fixes: Vec<Fix> = serde_json::from_value(data["fixes"].clone()).unwrap();
    assert_eq!(fixes.len(), 120);
    assert!(fixes.iter().all(|f| f.nmea.is_none()));
    let solved = run_binary(&["solve", "--session", session.to_str().unwrap(), epochs.to_str().unwrap()], b"");
    let solved: Vec<Fix> =
        String::from_utf8(solved.stdout).unwrap().lines().map(|l| wire::decode::<Fix>(l).unwrap()).collect();
    assert_eq!(fixes.last().unwrap().position, solved.last().unwrap().position);
    assert_eq!(data["config"]["output"]["nmea"], json!(true));
    assert!(data["refusal"].is_null());

    // A run that stops at a bad line still writes the report of what ran, and says why.
    let text = std::fs::read_to_string(&epochs).unwrap();
    let mut lines: Vec<&str> = text.lines().take(10).collect();
    lines.push("{\"t\": 1, \"satellites\": []}");
    let broken = dir.join("broken.html");
    let output = run_binary(
        &["report", "--session", session.to_str().unwrap(), "-", "--out", broken.to_str().unwrap()],
        lines.join("\n").as_bytes(),
    );
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("line 11"));
    let html = std::fs::read_to_string(&broken).unwrap();
    assert!(html.contains("line 11"), "the report says where the run stopped");

    // In the browser: rendered from the file alone.
    let Some(binary) = browser_or_skip("dashboard_report_is_one_self_contained_file") else { return };
    let mut browser = Browser::launch(&binary).await;
    let url = format!("file://{}", out.display());
    browser.navigate(&url).await;
    browser.wait_for("the report", "document.body.dataset.status === 'report'").await;
    assert_eq!(browser.eval("document.getElementById('fix-count').textContent").await, json!("120"));
    let g = solved.last().unwrap().geodetic.as_ref().unwrap();
    let position = browser.eval("document.getElementById('last-position').textContent").await;
    assert_eq!(position, json!(format!("{:.7}° N, {:.7}° E", g.latitude_deg, g.longitude_deg)));
    let png = browser.screenshot().await;
    check_screenshot(&png, 1000);
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:#?}");
    for requested in browser.requested_urls() {
        assert!(requested == url || requested.starts_with("data:"), "the report asked for {requested}");
    }

    // Fields fixes will carry (velocity, inter-system biases, quality, applied) are shown when
    // present: the same run with them added.
    let mut future = data.clone();
    let count = future["fixes"].as_array().unwrap().len();
    for (i, fix) in future["fixes"].as_array_mut().unwrap().iter_mut().enumerate() {
        let last = i + 1 == count;
        fix["velocity"] = json!([0.01, -0.02, 0.005]);
        fix["sigma"]["velocity"] = json!([0.1, 0.1, 0.2]);
        fix["inter_system_biases"] =
            json!({"E": {"bias": 12.5 + i as f64 * 0.01, "sigma": 0.4}, "C": {"bias": -3.0, "sigma": 0.6}});
        fix["quality"] = json!(if last { "predicted" } else { "refined" });
        fix["applied"] = json!(!last);
    }
    let embedded = future.to_string().replace('<', "\\u003c");
    let html = std::fs::read_to_string(&out).unwrap();
    let future_html = format!("{}{embedded}{}", &html[..start], &html[end..]);
    let future_path = dir.join("future.html");
    std::fs::write(&future_path, future_html).unwrap();
    browser.navigate(&format!("file://{}", future_path.display())).await;
    browser.wait_for("the report", "document.getElementById('fix-count').textContent === '120'").await;
    let charts: Vec<String> = serde_json::from_value(
        browser.eval("[...document.querySelectorAll('#series .chart')].map(c => c.dataset.chart)").await,
    )
    .unwrap();
    assert!(charts.iter().any(|c| c == "isb") && charts.iter().any(|c| c == "velocity"), "{charts:?}");
    let flags = browser.eval("document.getElementById('flags').textContent").await;
    let flags = flags.as_str().unwrap();
    assert!(flags.contains("quality: predicted") && flags.contains("not applied"), "{flags}");
    let clock = browser.eval("document.getElementById('last-clock').textContent").await;
    assert!(clock.as_str().unwrap().contains("E 13.690 ± 0.400 m"), "{clock}");
    let velocity = browser.eval("document.getElementById('last-velocity').textContent").await;
    assert!(velocity.as_str().unwrap().contains("ground speed"), "{velocity}");
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:#?}");

    // A local frame (a room, 2-D): a track in x/y and no sky, without an error.
    let room = run_binary(&["simulate", "--scenario", "room-2d", "--duration-s", "20"], b"");
    assert!(room.status.success());
    let epochs = String::from_utf8(room.stdout).unwrap();
    let local = dir.join("room.html");
    let session = fixture("sessions/room-2d.json");
    let output = run_binary(
        &["report", "--session", session.to_str().unwrap(), "-", "--out", local.to_str().unwrap()],
        epochs.as_bytes(),
    );
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    browser.navigate(&format!("file://{}", local.display())).await;
    let count = epochs.lines().count();
    browser
        .wait_for("the room's report", &format!("document.getElementById('fix-count').textContent === '{count}'"))
        .await;
    let position = browser.eval("document.getElementById('last-position').textContent").await;
    assert!(
        position.as_str().unwrap().ends_with(" m") && position.as_str().unwrap().split(", ").count() == 2,
        "{position}"
    );
    let sky = browser.eval("document.getElementById('sky').textContent").await;
    assert!(sky.as_str().unwrap().contains("not in an Earth-fixed frame"), "{sky}");
    let errors = browser.errors();
    assert!(errors.is_empty(), "console errors: {errors:#?}");
    browser.close().await;
}
