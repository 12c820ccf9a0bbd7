//! The figures of docs/service.md ("What it costs") that a criterion loop cannot take: memory
//! per session at 10 000 sessions (in memory and durable), connections held, and what ten
//! clients that post and never read cost the others, a restart with and without snapshots — measured against the real binary on
//! 127.0.0.1 (its process helpers: `tests/integration/process.rs`). It prints; it asserts
//! nothing (`cargo bench --bench service_measure`, about two minutes).

use std::time::{Duration, Instant};

use reqwest::StatusCode;
use riccati_pnt::wire;
use serde_json::Value;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

#[path = "../tests/integration/process.rs"]
mod process;

use process::{Process, TempDir, gnss_session, gps_epochs};

/// Resident memory of a process (KiB), from /proc.
fn rss_kib(pid: i32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

async fn post(http: &reqwest::Client, base: &str, id: &str, token: &str, body: String) -> StatusCode {
    http.post(format!("{base}/v1/sessions/{id}/measurements"))
        .bearer_auth(token)
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .map(|r| r.status())
        .unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
}

/// The mean size of a session's history fixes (its first page): as JSON, and as the compact
/// JSON the history holds them in (`wire::compact`).
async fn fix_sizes(http: &reqwest::Client, base: &str, id: &str, token: &str) -> (f64, f64) {
    let page: Value = http
        .get(format!("{base}/v1/sessions/{id}/fixes"))
        .bearer_auth(token)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let texts: Vec<String> =
        page["fixes"].as_array().map_or(&[][..], Vec::as_slice).iter().map(|f| f.to_string()).collect();
    let mean =
        |size: &dyn Fn(&str) -> usize| texts.iter().map(|t| size(t)).sum::<usize>() as f64 / texts.len().max(1) as f64;
    (mean(&|t| t.len()), mean(&|t| wire::compact::from_json(t).len()))
}

async fn create_many(http: &reqwest::Client, base: &str, session: &Value, n: usize) -> Vec<(String, String)> {
    let mut out = Vec::with_capacity(n);
    let mut tasks = Vec::new();
    for chunk in 0..8 {
        let (http, base, session) = (http.clone(), base.to_string(), session.clone());
        let count = n / 8 + usize::from(chunk < n % 8);
        tasks.push(tokio::spawn(async move {
            let mut made = Vec::new();
            for _ in 0..count {
                let reply: Value =
                    http.post(format!("{base}/v1/sessions")).json(&session).send().await.unwrap().json().await.unwrap();
                made.push((reply["id"].as_str().unwrap().to_string(), reply["token"].as_str().unwrap().to_string()));
            }
            made
        }));
    }
    for task in tasks {
        out.extend(task.await.unwrap());
    }
    out
}

async fn measure_memory_per_session_at_10000_sessions() {
    for durable in [false, true] {
        let dir = TempDir::new("measure-sessions");
        let mut flags = vec!["--max-sessions", "10000"];
        if !durable {
            flags.push("--ephemeral");
        }
        let server = if durable {
            Process::start(&dir.0, &flags)
        } else {
            // --ephemeral conflicts with --data-dir: start it by hand through the same helper's
            // flags (the directory is simply unused).
            Process::start_ephemeral(&flags)
        };
        let http = reqwest::Client::new();
        let epochs = gps_epochs(9.0);
        let session = gnss_session(&epochs);
        let base = server.base.clone();
        let idle = rss_kib(server.pid());
        let started = Instant::now();
        let sessions = create_many(&http, &base, &session, 10_000).await;
        let created_in = started.elapsed();
        let empty = rss_kib(server.pid());
        let body = serde_json::to_string(&wire::Batch { epochs: epochs.clone(), idempotency_key: None }).unwrap();
        let started = Instant::now();
        let mut tasks = Vec::new();
        for part in sessions.chunks(sessions.len() / 8) {
            let (http, base, body, part) = (http.clone(), base.clone(), body.clone(), part.to_vec());
            tasks.push(tokio::spawn(async move {
                for (id, token) in part {
                    assert_eq!(post(&http, &base, &id, &token, body.clone()).await, StatusCode::OK);
                }
            }));
        }
        for task in tasks {
            task.await.unwrap();
        }
        let fed_in = started.elapsed();
        let fed = rss_kib(server.pid());
        // What one history fix is as JSON, to set against what it costs held.
        let (id, token) = &sessions[0];
        let (json_bytes, _) = fix_sizes(&http, &base, id, token).await;
        println!(
            "{}: idle server {idle} KiB; 10 000 empty sessions {empty} KiB ({:.1} KiB each, created in {:.1} s); \
             with 10 fixes each {fed} KiB ({:.1} KiB each, 100 000 epochs in {:.1} s); a fix is {json_bytes:.0} B \
             of JSON, {:.0} B held (the growth per fix)",
            if durable { "durable (SQLite)" } else { "ephemeral" },
            (empty - idle) as f64 / 10_000.0,
            created_in.as_secs_f64(),
            (fed - idle) as f64 / 10_000.0,
            fed_in.as_secs_f64(),
            (fed - empty) as f64 * 1024.0 / 100_000.0,
        );
        if durable {
            // Restart: how long the replay of 10 000 sessions × 10 epochs takes.
            drop(server);
            let started = Instant::now();
            let server = Process::start(&dir.0, &flags);
            println!(
                "durable restart with 10 000 sessions, 100 000 epochs to replay: listening after {:.2} s, {} KiB",
                started.elapsed().as_secs_f64(),
                rss_kib(server.pid())
            );
        }
    }
}

async fn measure_connections_held_and_a_slow_readers_effect_on_others() {
    riccati_pnt::server::conn::raise_open_file_limit();
    let dir = TempDir::new("measure-connections");
    let server = Process::start(&dir.0, &[]);
    let http = reqwest::Client::new();
    let base = server.base.clone();
    let idle = rss_kib(server.pid());
    // Connections held: 4000 idle sockets (the default cap is 4096).
    let mut held = Vec::new();
    for _ in 0..4000 {
        match TcpStream::connect(&server.addr).await {
            Ok(s) => held.push(s),
            Err(e) => {
                println!("connect failed after {}: {e}", held.len());
                break;
            }
        }
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let with_held = rss_kib(server.pid());
    let started = Instant::now();
    let ok = http.get(format!("{base}/healthz")).send().await.map(|r| r.status().is_success()).unwrap_or(false);
    println!(
        "{} idle connections held: {with_held} KiB ({:.1} KiB each); /healthz meanwhile: {ok} in {:.1} ms",
        held.len(),
        (with_held - idle) as f64 / held.len() as f64,
        started.elapsed().as_secs_f64() * 1e3
    );
    drop(held);

    // A slow reader's effect: latency of 10-epoch posts on another session, alone and while ten
    // clients post 1000-epoch batches and never read their replies.
    let epochs = gps_epochs(1999.0);
    let session = gnss_session(&epochs);
    let measure = |label: &'static str,
                   http: reqwest::Client,
                   base: String,
                   session: Value,
                   epochs: Vec<wire::Epoch>| async move {
        let reply: Value =
            http.post(format!("{base}/v1/sessions")).json(&session).send().await.unwrap().json().await.unwrap();
        let (id, token) = (reply["id"].as_str().unwrap().to_string(), reply["token"].as_str().unwrap().to_string());
        let mut times = Vec::new();
        for chunk in epochs.chunks(10).take(100) {
            let body = serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
            let started = Instant::now();
            assert_eq!(post(&http, &base, &id, &token, body).await, StatusCode::OK);
            times.push(started.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        println!("{label}: 10-epoch posts p50 {:.2} ms, p99 {:.2} ms", times[49], times[98]);
    };
    measure("alone", http.clone(), base.clone(), session.clone(), epochs.clone()).await;
    let mut slow = Vec::new();
    for _ in 0..10 {
        let reply: Value =
            http.post(format!("{base}/v1/sessions")).json(&session).send().await.unwrap().json().await.unwrap();
        let (id, token) = (reply["id"].as_str().unwrap().to_string(), reply["token"].as_str().unwrap().to_string());
        let body =
            serde_json::to_string(&wire::Batch { epochs: epochs[..1000].to_vec(), idempotency_key: None }).unwrap();
        let socket = tokio::net::TcpSocket::new_v4().unwrap();
        socket.set_recv_buffer_size(4096).unwrap();
        let mut stream = socket.connect(server.addr.parse().unwrap()).await.unwrap();
        let head = format!(
            "POST /v1/sessions/{id}/measurements HTTP/1.1\r\nhost: x\r\nauthorization: Bearer {token}\r\n\
             content-type: application/json\r\ncontent-length: {}\r\n\r\n",
            body.len()
        );
        stream.write_all(head.as_bytes()).await.unwrap();
        stream.write_all(body.as_bytes()).await.unwrap();
        slow.push(stream);
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let pinned = rss_kib(server.pid());
    measure("with 10 clients that never read", http.clone(), base.clone(), session.clone(), epochs[1000..].to_vec())
        .await;
    println!("RSS with the ten replies pinned: {pinned} KiB (idle server {idle} KiB)");
    tokio::time::sleep(Duration::from_secs(35)).await;
    println!("RSS after the write timeout (30 s) closed them: {} KiB", rss_kib(server.pid()));
}

/// A restart of 50 sessions × 3000 epochs (1000-epoch batches), written with snapshots at the
/// default cadence and without (`--snapshot-every-epochs 0`): how long until the server listens
/// again, and how many epochs it replayed.
async fn measure_restart_with_and_without_snapshots() {
    let epochs = gps_epochs(2999.0);
    let session = gnss_session(&epochs);
    let bodies: Vec<String> = epochs
        .chunks(1000)
        .map(|c| serde_json::to_string(&wire::Batch { epochs: c.to_vec(), idempotency_key: None }).unwrap())
        .collect();
    for every in ["1000", "0"] {
        let dir = TempDir::new("measure-snapshots");
        let flags = ["--snapshot-every-epochs", every];
        let server = Process::start(&dir.0, &flags);
        let http = reqwest::Client::new();
        let sessions = create_many(&http, &server.base, &session, 50).await;
        let mut tasks = Vec::new();
        for part in sessions.chunks(25) {
            let (http, base, bodies, part) = (http.clone(), server.base.clone(), bodies.clone(), part.to_vec());
            tasks.push(tokio::spawn(async move {
                for (id, token) in part {
                    for body in &bodies {
                        assert_eq!(post(&http, &base, &id, &token, body.clone()).await, StatusCode::OK);
                    }
                }
            }));
        }
        for task in tasks {
            task.await.unwrap();
        }
        drop(server);
        let started = Instant::now();
        let server = Process::start(&dir.0, &flags);
        println!(
            "restart of 50 sessions × 3000 epochs, --snapshot-every-epochs {every}: listening after {:.2} s \
             ({} epochs replayed, {} sessions from a snapshot), {} KiB",
            started.elapsed().as_secs_f64(),
            server.restored("epochs_replayed").unwrap_or(0),
            server.restored("from_snapshots").unwrap_or(0),
            rss_kib(server.pid())
        );
    }
}

/// What a fix held in the history costs: 20 sessions take 2000 fixes each (within the default
/// `--history-len` of 2048), the growth of the resident set against the JSON the history serves
/// (an upper bound: the allocator keeps what the batches used while they were applied).
async fn measure_history_fix() {
    const SESSIONS: usize = 20;
    const FIXES: usize = 2000;
    let extra: Vec<String> = std::env::var("MEASURE_SERVER_FLAGS")
        .map(|f| f.split_whitespace().map(String::from).collect())
        .unwrap_or_default();
    let server = Process::start_ephemeral(&extra.iter().map(String::as_str).collect::<Vec<_>>());
    let http = reqwest::Client::new();
    let base = server.base.clone();
    let epochs = gps_epochs((FIXES - 1) as f64);
    let session = gnss_session(&epochs);
    let sessions = create_many(&http, &base, &session, SESSIONS).await;
    // One batch first, so what every session holds besides its history (its last fix, its
    // uniqueness report, the allocator's pools) is in the baseline.
    for (id, token) in &sessions {
        let body = serde_json::to_string(&wire::Batch { epochs: epochs[..1].to_vec(), idempotency_key: None }).unwrap();
        assert_eq!(post(&http, &base, id, token, body).await, StatusCode::OK);
    }
    let before = rss_kib(server.pid());
    // One session after another in 50-epoch batches, so that what a batch holds while it is
    // applied (its epochs, the fixes' JSON for the reply) stays small beside the history.
    for (id, token) in &sessions {
        for chunk in epochs[1..].chunks(50) {
            let body = serde_json::to_string(&wire::Batch { epochs: chunk.to_vec(), idempotency_key: None }).unwrap();
            assert_eq!(post(&http, &base, id, token, body).await, StatusCode::OK);
        }
    }
    let after = rss_kib(server.pid());
    let (id, token) = &sessions[0];
    let (json_bytes, compact_bytes) = fix_sizes(&http, &base, id, token).await;
    let held = (after.saturating_sub(before)) as f64 * 1024.0 / (SESSIONS * (FIXES - 1)) as f64;
    println!(
        "history: {SESSIONS} sessions × {} fixes: {held:.0} B held per fix against {json_bytes:.0} B of its JSON \
         ({:.0}%; its compact JSON {compact_bytes:.0} B)",
        FIXES - 1,
        100.0 * held / json_bytes
    );
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    // `cargo bench` passes `--bench`; a filter argument (as for criterion) picks one part.
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let wanted = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    if wanted("memory_per_session") {
        measure_memory_per_session_at_10000_sessions().await;
    }
    if wanted("history_fix") {
        measure_history_fix().await;
    }
    if wanted("connections") {
        measure_connections_held_and_a_slow_readers_effect_on_others().await;
    }
    if wanted("snapshots") {
        measure_restart_with_and_without_snapshots().await;
    }
}
