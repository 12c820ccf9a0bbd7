//! Running the service as an operator does: browsers of other origins (CORS), `/metrics`
//! read by an OpenMetrics parser, every `serve` flag from the environment, one log line per
//! request that never holds a token, JSON logs, `riccati-pnt health`, the session reply that
//! says which defaults apply, and a `rust-version` that the locked dependencies agree with.
//! Servers run on 127.0.0.1; every wait is bounded.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use riccati_pnt::server::{self, Config, Cors, Limits, Running};
use riccati_pnt::session::Session;
use riccati_pnt::wire::{self, Epoch, SessionConfig};
use serde_json::{Value, json};

use crate::support::fixture;

const STEP: Duration = Duration::from_secs(20);
const ALLOWED: &str = "https://app.example.org";
const OTHER: &str = "https://elsewhere.example.net";

async fn within<F: std::future::Future>(what: &str, future: F) -> F::Output {
    match tokio::time::timeout(STEP, future).await {
        Ok(v) => v,
        Err(_) => panic!("timed out: {what}"),
    }
}

async fn start(cors: Cors) -> (Running, String) {
    let config = Config { addr: "127.0.0.1:0".into(), limits: Limits::DEFAULT, cors, ..Config::default() };
    let running = within("spawn", server::spawn(config)).await.expect("server starts");
    let base = format!("http://{}", running.local_addr());
    (running, base)
}

async fn stop(running: Running) {
    running.shutdown();
    within("shutdown", running.join()).await.unwrap();
}

fn header(response: &reqwest::Response, name: &str) -> Option<String> {
    response.headers().get(name).map(|v| v.to_str().unwrap().to_string())
}

async fn create(http: &reqwest::Client, base: &str, body: &str) -> Value {
    let response = within(
        "create",
        http.post(format!("{base}/v1/sessions"))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send(),
    )
    .await
    .unwrap();
    assert_eq!(response.status(), StatusCode::CREATED);
    response.json().await.unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn cors_answers_preflights_for_allowed_origins_and_refuses_others() {
    let (running, base) = start(Cors::parse(&[ALLOWED]).unwrap()).await;
    let http = reqwest::Client::new();
    let created = create(&http, &base, r#"{"model": "clock_bias", "dimension": 3}"#).await;
    let id = created["id"].as_str().unwrap();
    let measurements = format!("{base}/v1/sessions/{id}/measurements");

    // The preflight a browser sends before POSTing JSON with a bearer token.
    let preflight = |origin: &str| {
        http.request(reqwest::Method::OPTIONS, &measurements)
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "authorization, content-type")
            .send()
    };
    let ok = within("preflight", preflight(ALLOWED)).await.unwrap();
    assert_eq!(ok.status(), StatusCode::NO_CONTENT);
    assert_eq!(header(&ok, "access-control-allow-origin").as_deref(), Some(ALLOWED));
    assert!(header(&ok, "access-control-allow-methods").unwrap().contains("POST"));
    let allowed_headers = header(&ok, "access-control-allow-headers").unwrap();
    assert!(allowed_headers.contains("authorization") && allowed_headers.contains("content-type"));
    assert!(header(&ok, "access-control-max-age").is_some());
    assert!(header(&ok, "vary").unwrap().contains("origin"));

    let refused = within("preflight", preflight(OTHER)).await.unwrap();
    assert_eq!(refused.status(), StatusCode::FORBIDDEN);
    assert!(header(&refused, "access-control-allow-origin").is_none());
    let body: Value = refused.json().await.unwrap();
    assert_eq!(body["error"]["code"], "origin_not_allowed");
    assert!(body["error"]["message"].as_str().unwrap().contains("--cors-origin"));

    // Plain requests: the allowed origin reads the reply (and `Location`), others are refused,
    // the service's own page and clients without `Origin` are not concerned.
    let get = |origin: Option<&str>| {
        let mut request = http.get(format!("{base}/healthz"));
        if let Some(origin) = origin {
            request = request.header("origin", origin);
        }
        request.send()
    };
    let reply = within("get", get(Some(ALLOWED))).await.unwrap();
    assert_eq!(reply.status(), StatusCode::OK);
    assert_eq!(header(&reply, "access-control-allow-origin").as_deref(), Some(ALLOWED));
    assert_eq!(within("get", get(Some(OTHER))).await.unwrap().status(), StatusCode::FORBIDDEN);
    let own = within("get", get(Some(&base))).await.unwrap();
    assert_eq!(own.status(), StatusCode::OK, "the service's own page is same-origin");
    let plain = within("get", get(None)).await.unwrap();
    assert_eq!(plain.status(), StatusCode::OK);
    assert!(header(&plain, "access-control-allow-origin").is_none());
    let posted = within(
        "post",
        http.post(format!("{base}/v1/sessions"))
            .header("origin", ALLOWED)
            .header("content-type", "application/json")
            .body(r#"{"model": "clock_bias", "dimension": 2}"#)
            .send(),
    )
    .await
    .unwrap();
    assert_eq!(posted.status(), StatusCode::CREATED);
    assert_eq!(header(&posted, "access-control-expose-headers").as_deref(), Some("location"));

    // OPTIONS without a preflight: the methods of the route; no route: 404.
    let options =
        within("options", http.request(reqwest::Method::OPTIONS, format!("{base}/healthz")).send()).await.unwrap();
    assert_eq!(options.status(), StatusCode::NO_CONTENT);
    assert_eq!(header(&options, "allow").as_deref(), Some("GET, HEAD, OPTIONS"));
    let none =
        within("options", http.request(reqwest::Method::OPTIONS, format!("{base}/nowhere")).send()).await.unwrap();
    assert_eq!(none.status(), StatusCode::NOT_FOUND);

    // A WebSocket upgrade from another origin is refused before the handshake.
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let token = created["token"].as_str().unwrap();
    let mut request = format!("ws://{}/v1/sessions/{id}/stream", running.local_addr()).into_client_request().unwrap();
    request.headers_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    request.headers_mut().insert("origin", OTHER.parse().unwrap());
    match within("ws", tokio_tungstenite::connect_async(request)).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => assert_eq!(response.status(), 403),
        other => panic!("a foreign origin's upgrade went through: {:?}", other.map(|_| ())),
    }
    stop(running).await;

    // The default: only the service's own page; `*`: anyone.
    let (running, base) = start(Cors::default()).await;
    let reply = within("get", http.get(format!("{base}/healthz")).header("origin", ALLOWED).send()).await.unwrap();
    assert_eq!(reply.status(), StatusCode::FORBIDDEN);
    stop(running).await;
    let (running, base) = start(Cors::parse(&["*"]).unwrap()).await;
    let reply = within("get", http.get(format!("{base}/healthz")).header("origin", OTHER).send()).await.unwrap();
    assert_eq!(reply.status(), StatusCode::OK);
    assert_eq!(header(&reply, "access-control-allow-origin").as_deref(), Some("*"));
    stop(running).await;
}

// ---------------------------------------------------------------------------------------------
// An exposition parser, strict where the formats are: Prometheus text 0.0.4 and OpenMetrics
// 1.0.0 (metadata before samples, one block per family, sample names by type, label syntax,
// values, histogram invariants, reserved suffixes, `# EOF`).

#[derive(Debug, Default)]
struct Family {
    kind: String,
    help: bool,
    unit: Option<String>,
    /// (sample name, labels, value)
    samples: Vec<(String, BTreeMap<String, String>, f64)>,
}

fn is_name(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == ':')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

fn parse_value(text: &str) -> Result<f64, String> {
    match text {
        "+Inf" | "Inf" => Ok(f64::INFINITY),
        "-Inf" => Ok(f64::NEG_INFINITY),
        "NaN" => Ok(f64::NAN),
        t => t.parse::<f64>().map_err(|_| format!("bad value {t:?}")),
    }
}

/// `name{a="x",b="y"} value` → (name, labels, value).
fn parse_sample(line: &str) -> Result<(String, BTreeMap<String, String>, f64), String> {
    let name_end = line.find(['{', ' ']).ok_or(format!("no value: {line}"))?;
    let name = &line[..name_end];
    if !is_name(name) {
        return Err(format!("bad metric name {name:?}"));
    }
    let mut labels = BTreeMap::new();
    let mut rest = &line[name_end..];
    if let Some(inner) = rest.strip_prefix('{') {
        let mut chars = inner.char_indices().peekable();
        let end;
        loop {
            let Some(&(i, c)) = chars.peek() else { return Err(format!("unclosed labels: {line}")) };
            if c == '}' {
                end = i;
                break;
            }
            let start = i;
            while chars.peek().is_some_and(|(_, c)| *c != '=') {
                chars.next();
            }
            let (eq, _) = chars.next().ok_or(format!("label without value: {line}"))?;
            let label = &inner[start..eq];
            if !is_name(label) || label.starts_with("__") {
                return Err(format!("bad label name {label:?}"));
            }
            if chars.next().map(|(_, c)| c) != Some('"') {
                return Err(format!("label value not quoted: {line}"));
            }
            let mut value = String::new();
            loop {
                match chars.next().ok_or(format!("unterminated label value: {line}"))?.1 {
                    '"' => break,
                    '\\' => match chars.next().ok_or("dangling escape")?.1 {
                        '\\' => value.push('\\'),
                        '"' => value.push('"'),
                        'n' => value.push('\n'),
                        other => return Err(format!("bad escape \\{other}")),
                    },
                    c => value.push(c),
                }
            }
            if labels.insert(label.to_string(), value).is_some() {
                return Err(format!("label {label} twice: {line}"));
            }
            match chars.peek().map(|(_, c)| *c) {
                Some(',') => {
                    chars.next();
                }
                Some('}') => {}
                _ => return Err(format!("bad label list: {line}")),
            }
        }
        rest = &inner[end + 1..];
    }
    let mut fields = rest.split(' ');
    if fields.next() != Some("") {
        return Err(format!("no space before the value: {line}"));
    }
    let value = parse_value(fields.next().ok_or(format!("no value: {line}"))?)?;
    if let Some(ts) = fields.next() {
        ts.parse::<f64>().map_err(|_| format!("bad timestamp {ts:?}"))?;
    }
    if fields.next().is_some() {
        return Err(format!("trailing text: {line}"));
    }
    Ok((name.to_string(), labels, value))
}

/// The families of an exposition, or the first thing wrong with it.
fn parse_exposition(text: &str, openmetrics: bool) -> Result<BTreeMap<String, Family>, String> {
    let mut families: BTreeMap<String, Family> = BTreeMap::new();
    let mut current: Option<String> = None;
    let mut closed = BTreeSet::new();
    let mut seen_samples = BTreeSet::new();
    let mut eof = false;
    let reserved = ["_total", "_created", "_count", "_sum", "_bucket", "_gcount", "_gsum", "_info"];
    for line in text.lines() {
        if eof {
            return Err("text after # EOF".into());
        }
        if line.is_empty() {
            if openmetrics {
                return Err("blank line".into());
            }
            continue;
        }
        if line == "# EOF" {
            eof = true;
            continue;
        }
        // The family a line belongs to; switching families closes the previous one.
        let mut enter = |name: &str| -> Result<(), String> {
            if current.as_deref() != Some(name) {
                if closed.contains(name) {
                    return Err(format!("family {name} is split"));
                }
                if let Some(previous) = current.replace(name.to_string()) {
                    closed.insert(previous);
                }
            }
            Ok(())
        };
        if let Some(meta) = line.strip_prefix("# ") {
            let mut parts = meta.splitn(3, ' ');
            let (keyword, name, rest) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""), parts.next());
            if !is_name(name) {
                return Err(format!("bad family name {name:?}"));
            }
            enter(name)?;
            let family = families.entry(name.to_string()).or_default();
            if !family.samples.is_empty() {
                return Err(format!("{name}: metadata after samples"));
            }
            match keyword {
                "HELP" => {
                    if std::mem::replace(&mut family.help, true) {
                        return Err(format!("{name}: HELP twice"));
                    }
                }
                "TYPE" => {
                    let kind = rest.ok_or(format!("{name}: TYPE without a type"))?;
                    let kinds: &[&str] = if openmetrics {
                        &["counter", "gauge", "histogram", "gaugehistogram", "summary", "info", "stateset", "unknown"]
                    } else {
                        &["counter", "gauge", "histogram", "summary", "untyped"]
                    };
                    if !kinds.contains(&kind) {
                        return Err(format!("{name}: unknown type {kind}"));
                    }
                    if !family.kind.is_empty() {
                        return Err(format!("{name}: TYPE twice"));
                    }
                    family.kind = kind.to_string();
                    if openmetrics && reserved.iter().any(|s| name.ends_with(s)) {
                        return Err(format!("{name}: a family name may not end in a reserved suffix"));
                    }
                }
                "UNIT" if openmetrics => {
                    let unit = rest.ok_or(format!("{name}: UNIT without a unit"))?;
                    if !name.ends_with(&format!("_{unit}")) {
                        return Err(format!("{name}: the name must end in its unit {unit}"));
                    }
                    family.unit = Some(unit.to_string());
                }
                other => return Err(format!("unknown metadata {other:?}")),
            }
            continue;
        }
        if line.starts_with('#') {
            if openmetrics {
                return Err(format!("comment {line:?}"));
            }
            continue;
        }
        let (name, labels, value) = parse_sample(line)?;
        // The family whose sample this is: the current one, with the suffix its type allows.
        let family_name = current.clone().ok_or(format!("sample before any metadata: {line}"))?;
        let family = families.get_mut(&family_name).unwrap();
        let suffix = name.strip_prefix(family_name.as_str()).ok_or(format!("{name} is not of family {family_name}"))?;
        let allowed: &[&str] = match (family.kind.as_str(), openmetrics) {
            ("counter", true) => &["_total", "_created"],
            ("counter", false) | ("gauge", _) | ("untyped", _) | ("unknown", _) => &[""],
            ("histogram", true) => &["_bucket", "_sum", "_count", "_created"],
            ("histogram", false) => &["_bucket", "_sum", "_count"],
            (kind, _) => return Err(format!("{family_name}: no check for type {kind}")),
        };
        if !allowed.contains(&suffix) {
            return Err(format!("{name}: suffix {suffix:?} not allowed for a {}", family.kind));
        }
        if family.kind == "counter" && (value.is_nan() || value < 0.0) {
            return Err(format!("{name}: a counter at {value}"));
        }
        if suffix == "_bucket" {
            parse_value(labels.get("le").ok_or(format!("{name}: bucket without le"))?)?;
        }
        if !seen_samples.insert(format!("{name}{labels:?}")) {
            return Err(format!("{name}{labels:?} twice"));
        }
        family.samples.push((name, labels, value));
    }
    if openmetrics && !eof {
        return Err("no # EOF".into());
    }
    for (name, family) in &families {
        if family.kind.is_empty() {
            return Err(format!("{name}: no TYPE"));
        }
        if family.kind == "histogram" {
            let buckets: Vec<(f64, f64)> = family
                .samples
                .iter()
                .filter(|(n, _, _)| n.ends_with("_bucket"))
                .map(|(_, l, v)| (parse_value(&l["le"]).unwrap(), *v))
                .collect();
            if buckets.windows(2).any(|w| w[1].0 <= w[0].0 || w[1].1 < w[0].1) {
                return Err(format!("{name}: buckets not increasing and cumulative"));
            }
            let last = buckets.last().ok_or(format!("{name}: no buckets"))?;
            let count = family.samples.iter().find(|(n, _, _)| n.ends_with("_count")).ok_or("no _count")?.2;
            if last.0 != f64::INFINITY || last.1 != count {
                return Err(format!("{name}: the +Inf bucket is not the count"));
            }
        }
    }
    Ok(families)
}

#[test]
fn the_exposition_parser_refuses_what_the_formats_refuse() {
    let good = "# TYPE a counter\na_total 1\n# EOF\n";
    assert!(parse_exposition(good, true).is_ok());
    for bad in [
        "# TYPE a counter\na_total 1\n",                          // no EOF
        "# TYPE a_total counter\na_total_total 1\n# EOF\n",       // reserved suffix
        "# TYPE a gauge\na 1\n# TYPE b gauge\nb 1\na 2\n# EOF\n", // split family
        "# TYPE a counter\na 1\n# EOF\n",                         // counter sample without _total
        "# TYPE a gauge\na{x=\"1\",x=\"2\"} 1\n# EOF\n",          // label twice
        "# TYPE a gauge\na{x=1} 1\n# EOF\n",                      // unquoted
        "# TYPE a histogram\na_bucket{le=\"1\"} 2\na_bucket{le=\"+Inf\"} 1\na_count 1\na_sum 0\n# EOF\n",
        "# TYPE a_seconds histogram\n# UNIT a_seconds bytes\na_seconds_count 0\n# EOF\n",
    ] {
        assert!(parse_exposition(bad, true).is_err(), "accepted {bad:?}");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn metrics_pass_an_openmetrics_parser_and_the_prometheus_one() {
    let (running, base) = start(Cors::default()).await;
    let http = reqwest::Client::new();
    let created = create(&http, &base, r#"{"model": "clock_bias", "dimension": 3}"#).await;
    let (id, token) = (created["id"].as_str().unwrap(), created["token"].as_str().unwrap());
    let epochs = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let posted = within(
        "post",
        http.post(format!("{base}/v1/sessions/{id}/measurements"))
            .bearer_auth(token)
            .header("content-type", "application/x-ndjson")
            .body(epochs)
            .send(),
    )
    .await
    .unwrap();
    assert_eq!(posted.status(), StatusCode::OK);
    within("bad", http.post(format!("{base}/v1/sessions")).body("{").send()).await.unwrap();

    let om = within(
        "metrics",
        http.get(format!("{base}/metrics")).header("accept", "application/openmetrics-text; version=1.0.0").send(),
    )
    .await
    .unwrap();
    assert!(header(&om, "content-type").unwrap().starts_with("application/openmetrics-text; version=1.0.0"));
    let text = om.text().await.unwrap();
    let families = parse_exposition(&text, true).unwrap_or_else(|e| panic!("OpenMetrics: {e}\n{text}"));
    let value = |family: &str, sample: &str| -> f64 {
        families[family].samples.iter().find(|(n, _, _)| n == sample).unwrap_or_else(|| panic!("{sample}")).2
    };
    assert_eq!(value("riccati_pnt_session_creations", "riccati_pnt_session_creations_total"), 1.0);
    assert_eq!(value("riccati_pnt_epochs_processed", "riccati_pnt_epochs_processed_total"), 120.0);
    assert_eq!(value("riccati_pnt_sessions", "riccati_pnt_sessions"), 1.0);
    assert_eq!(families["riccati_pnt_epoch_processing_seconds"].unit.as_deref(), Some("seconds"));
    let rejected = &families["riccati_pnt_rejected_requests"].samples;
    assert!(rejected.iter().any(|(_, l, v)| l.get("reason").map(String::as_str) == Some("invalid_json") && *v == 1.0));
    assert!(families.keys().all(|f| !f.contains("_created")), "no _created in a name");

    let plain = within("metrics", http.get(format!("{base}/metrics")).send()).await.unwrap();
    assert!(header(&plain, "content-type").unwrap().starts_with("text/plain; version=0.0.4"));
    let text = plain.text().await.unwrap();
    let families = parse_exposition(&text, false).unwrap_or_else(|e| panic!("Prometheus text: {e}\n{text}"));
    assert_eq!(families["riccati_pnt_epochs_processed_total"].samples[0].2, 120.0);
    stop(running).await;
}

/// `POST /v1/sessions` echoes the session object with the defaults that apply, and that
/// object, sent back, is the same session.
#[tokio::test(flavor = "multi_thread")]
async fn the_session_reply_echoes_the_defaults_applied() {
    let (running, base) = start(Cors::default()).await;
    let http = reqwest::Client::new();
    let created = create(&http, &base, r#"{"model": "clock_bias", "dimension": 3}"#).await;
    let config = &created["config"];
    assert_eq!(config["tuning"]["range_sigma_m"], json!(2.0));
    assert_eq!(config["tuning"]["clock_random_walk_m2_per_s"], json!(1e6));
    assert_eq!(config["tuning"]["form"], "continuous_discrete");
    assert_eq!(config["refinement"]["enabled"], json!(true));
    assert_eq!(config["refinement"]["gate_sigmas"], json!(6.0));
    assert_eq!(config["diagnostics"]["uniqueness_every"], json!(1));
    assert_eq!(config["initial"]["position"], json!([0.0, 0.0, 0.0]));
    assert_eq!(config["initial"]["clock_bias"], json!(0.0));
    let paper = create(
        &http,
        &base,
        r#"{"model": "clock_bias", "dimension": 2, "tuning": {"paper": {"p0": 1, "q": 1, "v": 0.01}}}"#,
    )
    .await;
    assert_eq!(paper["config"]["refinement"]["enabled"], json!(false));
    assert_eq!(paper["config"]["tuning"]["paper"]["k"], json!(1.0));
    stop(running).await;

    // Re-submitted, the echo runs exactly as the original.
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let epochs: Vec<Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
    let original: SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let echoed: SessionConfig = serde_json::from_value(config.clone()).unwrap();
    let mut a = Session::new(original).unwrap();
    let mut b = Session::new(echoed.clone()).unwrap();
    assert_eq!(a.process_batch(&epochs).unwrap(), b.process_batch(&epochs).unwrap());
    assert_eq!(b.config(), &echoed, "the echo of the echo is itself");
}

// ---------------------------------------------------------------------------------------------
// The binary as an operator runs it.

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `riccati-pnt serve` with `env`, stderr to a file; waits until `health` says it is up.
fn serve_with_env(env: &[(&str, String)], log: &std::path::Path) -> Child {
    let stderr = std::fs::File::create(log).unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"));
    command
        .args(["serve", "--ephemeral"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .env_remove("RUST_LOG");
    for (k, v) in env {
        command.env(k, v);
    }
    let mut child = command.spawn().unwrap();
    let addr = env.iter().find(|(k, _)| *k == "RICCATI_PNT_ADDR").unwrap().1.clone();
    let started = Instant::now();
    loop {
        let health = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
            .args(["health", "--timeout-s", "1"])
            .env("RICCATI_PNT_ADDR", &addr)
            .output()
            .unwrap();
        if health.status.success() {
            assert!(String::from_utf8_lossy(&health.stdout).contains("\"status\":\"ok\""));
            return child;
        }
        if started.elapsed() > STEP || child.try_wait().unwrap().is_some() {
            let _ = child.kill();
            panic!("serve did not come up: {}", std::fs::read_to_string(log).unwrap_or_default());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// SIGTERM by pid, then wait (bounded).
fn terminate(mut child: Child) {
    let sent = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    if !sent.is_ok_and(|s| s.success()) {
        let _ = child.kill();
    }
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > STEP {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn serve_takes_its_flags_from_the_environment_and_logs_each_request_without_tokens() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("operations-test");
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("serve-json.log");
    let addr = format!("127.0.0.1:{}", free_port());
    let env = [
        ("RICCATI_PNT_ADDR", addr.clone()),
        ("RICCATI_PNT_MAX_SESSIONS", "1".to_string()),
        ("RICCATI_PNT_MAX_EPOCHS_PER_BATCH", "50".to_string()),
        ("RICCATI_PNT_CORS_ORIGIN", format!("{ALLOWED},http://localhost:3000")),
        ("RICCATI_PNT_LOG_FORMAT", "json".to_string()),
    ];
    let child = serve_with_env(&env, &log);
    let base = format!("http://{addr}");
    let http = reqwest::Client::new();
    let created = create(&http, &base, r#"{"model": "clock_bias", "dimension": 3}"#).await;
    let (id, token) = (created["id"].as_str().unwrap().to_string(), created["token"].as_str().unwrap().to_string());
    // RICCATI_PNT_MAX_SESSIONS=1: the second session is refused.
    let second = within(
        "create",
        http.post(format!("{base}/v1/sessions")).body(r#"{"model": "clock_bias", "dimension": 3}"#).send(),
    )
    .await
    .unwrap();
    assert_eq!(second.status(), StatusCode::SERVICE_UNAVAILABLE);
    // RICCATI_PNT_MAX_EPOCHS_PER_BATCH=50: 120 epochs are too many.
    let epochs = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let lines: Vec<&str> = epochs.lines().collect();
    let post = |body: String| {
        http.post(format!("{base}/v1/sessions/{id}/measurements"))
            .bearer_auth(&token)
            .header("content-type", "application/x-ndjson")
            .body(body)
            .send()
    };
    assert_eq!(within("post", post(epochs.clone())).await.unwrap().status(), StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(within("post", post(lines[..40].join("\n"))).await.unwrap().status(), StatusCode::OK);
    // RICCATI_PNT_CORS_ORIGIN: both origins of the list.
    for origin in [ALLOWED, "http://localhost:3000"] {
        let reply = within("get", http.get(format!("{base}/healthz")).header("origin", origin).send()).await.unwrap();
        assert_eq!(header(&reply, "access-control-allow-origin").as_deref(), Some(origin));
    }
    // The token in a query (the stream accepts it there) and in headers: never in the log.
    let page =
        within("fixes", http.get(format!("{base}/v1/sessions/{id}/fixes?after=0&limit=5")).bearer_auth(&token).send())
            .await
            .unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    let (ws, _) =
        within("ws", tokio_tungstenite::connect_async(format!("ws://{addr}/v1/sessions/{id}/stream?token={token}")))
            .await
            .unwrap();
    drop(ws);
    let wrong =
        within("wrong", http.get(format!("{base}/v1/sessions/{id}")).bearer_auth("0".repeat(64)).send()).await.unwrap();
    assert_eq!(wrong.status(), StatusCode::NOT_FOUND);
    terminate(child);

    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains(&token), "the token is in the log");
    assert!(!text.contains('\u{1b}'), "ANSI colours in a log that is not a terminal");
    let records: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("--log-format json: not JSON ({e}): {l}")))
        .collect();
    let requests: Vec<&Value> = records.iter().filter(|r| r["fields"]["message"] == "request").collect();
    // create, create (503), post (413), post, healthz ×2, fixes, stream, get (404); and the
    // health checks of `serve_with_env`.
    let of_session = |r: &&&Value| r["fields"]["session"] == json!(id);
    let on_session: Vec<&&Value> = requests.iter().filter(of_session).collect();
    assert_eq!(on_session.len(), 6, "one line per request on the session: {on_session:#?}");
    for r in &requests {
        let f = &r["fields"];
        assert!(f["method"].is_string() && f["route"].is_string() && f["status"].is_u64(), "{r}");
        assert!(f["duration_ms"].is_f64() || f["duration_ms"].is_u64(), "{r}");
    }
    let statuses: BTreeSet<u64> = on_session.iter().map(|r| r["fields"]["status"].as_u64().unwrap()).collect();
    assert_eq!(statuses, [101, 200, 201, 404, 413].into_iter().collect());
    assert!(requests.iter().any(|r| r["fields"]["route"] == "/v1/sessions/{id}/stream"));
    assert!(requests.iter().any(|r| r["fields"]["status"] == 503));

    // Text logs on a file: no colours either.
    let log = dir.join("serve-text.log");
    let child = serve_with_env(&[("RICCATI_PNT_ADDR", format!("127.0.0.1:{}", free_port()))], &log);
    terminate(child);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("listening") && text.contains("request"), "{text}");
    assert!(!text.contains('\u{1b}'), "ANSI colours in a log that is not a terminal: {text:?}");
}

#[test]
fn health_fails_when_nothing_listens() {
    let output = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
        .args(["health", "--addr", &format!("127.0.0.1:{}", free_port()), "--timeout-s", "2"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("cannot connect"));
}

/// `rust-version` in Cargo.toml is what the locked dependency set needs: the highest of theirs.
/// On this platform's dependency set (`--filter-platform`): the build downloaded only those, and
/// the test runs offline (another platform's crates, `windows-sys` and the like, are not there
/// on a fresh machine).
#[test]
fn rust_version_is_what_the_locked_dependencies_need() {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
    let version = Command::new(rustc).arg("-vV").output().unwrap();
    let host = String::from_utf8(version.stdout)
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
        .expect("rustc -vV names the host");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let output = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked", "--offline", "--filter-platform", &host])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(output.status.success());
    let metadata: Value = serde_json::from_slice(&output.stdout).unwrap();
    let version = |v: &str| -> Vec<u64> { v.split('.').map(|p| p.parse().unwrap()).collect::<Vec<_>>() };
    let mut ours = None;
    let mut needed = (vec![0], String::new());
    for package in metadata["packages"].as_array().unwrap() {
        let Some(v) = package["rust_version"].as_str() else { continue };
        if package["name"] == "riccati-pnt" {
            ours = Some(version(v));
        } else if version(v) > needed.0 {
            needed = (version(v), package["name"].as_str().unwrap().to_string());
        }
    }
    let trim = |mut v: Vec<u64>| {
        while v.len() > 2 && v.last() == Some(&0) {
            v.pop();
        }
        v
    };
    assert_eq!(trim(ours.expect("rust-version in Cargo.toml")), trim(needed.0), "the highest is {}'s", needed.1);
    let mut manifest = String::new();
    std::fs::File::open(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"))
        .unwrap()
        .read_to_string(&mut manifest)
        .unwrap();
    assert!(manifest.contains("rust-version"));
}
