//! Load on the service, in-process on loopback, through real sockets (reqwest for HTTP,
//! tokio-tungstenite for the WebSocket):
//!
//! * `post/10` and `post/1000` — `POST /v1/sessions/{id}/measurements` of a 10-epoch and a
//!   1000-epoch batch (JSON), static GNSS receiver, 7–9 satellites, uniqueness test every 10th
//!   epoch: decode, per-session queue, observer on the blocking pool, fixes serialised once,
//!   reply. Throughput in epochs/s.
//! * `post_outputs/1000` — `post/1000` with the Earth-frame outputs on (`"output":
//!   {"reference_position": …, "nmea": true}`): what east/north/up and NMEA cost per fix.
//! * `post_parallel/2x10` — two sessions posting 10-epoch batches at once (both cores).
//! * `post_parallel/8x10` — eight sessions posting 10-epoch batches at once.
//! * `durable_post/10`, `durable_post/1000`, `durable_parallel/8x10` — the same with the SQLite
//!   store in a temporary directory: every batch committed (fsync'd) before its reply; eight
//!   sessions at once share commits (group commit).
//! * `stream/1000` — one WebSocket subscriber: from the start of a 1000-epoch POST until the
//!   subscriber has received all 1000 `fix` messages. Throughput in fixes/s end to end.
//! * `rtcm/whole`, `rtcm/epoch_posts`, `rtcm/epoch_messages` — the real RTCM 3 recording of
//!   `fixtures/rtcm/` (GMSD7: 256 KiB, 257 epochs of GPS, GLONASS, QZSS and BeiDou MSM7, 1019s)
//!   into a GNSS session (`"input": "gnss"`, navigation file posted outside the timing): in one
//!   `POST .../observations`, in 257 posts of one epoch's worth of bytes each (what a 1 Hz
//!   receiver sends), and as 257 WebSocket binary messages each answered before the next.
//!   Framing, CRC, MSM decoding, epoch assembly, reduction, estimator, reply. Epochs/s.
//!
//! Request bodies are serialised before the clock starts; each iteration posts epochs later
//! than the last (a pool of simulated epochs replayed with shifted times), and a fresh session
//! is created outside the timing when the pool runs out. Iterations are bounded by criterion's
//! sample counts; nothing runs unbounded.

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use futures_util::StreamExt;
use std::sync::Arc;

use riccati_pnt::server::{self, Config, Limits, Running};
use riccati_pnt::sim::{ScenarioConfig, generate_3d};
use riccati_pnt::store::{MemoryStore, SqliteStore, Store};
use riccati_pnt::wire::{Batch, Epoch};
use serde_json::{Value, json};
use tokio::runtime::Runtime;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Epochs of the replay pool (one simulated hour at 1 Hz).
const POOL: usize = 3600;
/// Bound on any await of the benchmark: a hang fails instead of blocking.
const STEP: Duration = Duration::from_secs(60);

struct Bench {
    runtime: Runtime,
    running: Running,
    http: reqwest::Client,
    base: String,
    pool: Vec<Epoch>,
    /// The simulated receiver's position (ECEF, m).
    truth: Vec<f64>,
}

/// A session and where its next epoch comes from.
struct Feed {
    id: String,
    token: String,
    next: usize,
}

impl Bench {
    fn new(store: Arc<dyn Store>) -> Self {
        let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
        // Every sample creates its sessions: neither the rate limit nor the session cap may refuse them.
        let limits = Limits { create_burst: 0, max_sessions: 1_000_000, ..Limits::DEFAULT };
        let config = Config { addr: "127.0.0.1:0".into(), limits, store, ..Config::default() };
        let running = runtime.block_on(server::spawn(config)).expect("server starts");
        let base = format!("http://{}", running.local_addr());
        let cfg =
            ScenarioConfig { duration_s: (POOL - 1) as f64, ..ScenarioConfig::default_for("gps-static").unwrap() };
        let run = generate_3d("gps-static", &cfg).unwrap();
        let pool = run.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
        let truth = run[0].truth.position.as_slice().to_vec();
        Self { runtime, running, http: reqwest::Client::new(), base, pool, truth }
    }

    async fn create(&self) -> Feed {
        self.create_with(None).await
    }

    /// A session, with `output` if given.
    async fn create_with(&self, output: Option<Value>) -> Feed {
        let mut session = json!({"model": "clock_bias", "dimension": 3, "frame": "ecef",
            "tuning": {"range_sigma_m": 1.0, "position_random_walk_m2_per_s": 0.0},
            "diagnostics": {"uniqueness_every": 10}});
        if let Some(output) = output {
            session["output"] = output;
        }
        let request = self.http.post(format!("{}/v1/sessions", self.base)).json(&session);
        let reply: Value = tokio::time::timeout(STEP, async { request.send().await?.json().await })
            .await
            .expect("create in time")
            .expect("session created");
        Feed {
            id: reply["id"].as_str().unwrap().to_string(),
            token: reply["token"].as_str().unwrap().to_string(),
            next: 0,
        }
    }

    /// The next `n` epochs of `feed` as a request body: the pool replayed, each pass 1 h later.
    fn body(&self, feed: &mut Feed, n: usize) -> String {
        let epochs: Vec<Epoch> = (feed.next..feed.next + n)
            .map(|k| {
                let mut e = self.pool[k % POOL].clone();
                e.t += (k / POOL * POOL) as f64;
                e
            })
            .collect();
        feed.next += n;
        serde_json::to_string(&Batch { epochs, idempotency_key: None }).unwrap()
    }

    async fn post(&self, feed: &Feed, body: String) -> usize {
        let request = self
            .http
            .post(format!("{}/v1/sessions/{}/measurements", self.base, feed.id))
            .bearer_auth(&feed.token)
            .header("content-type", "application/json")
            .body(body);
        let response = tokio::time::timeout(STEP, request.send()).await.expect("post in time").expect("post sent");
        assert!(response.status().is_success(), "{}", response.status());
        tokio::time::timeout(STEP, response.bytes()).await.expect("reply in time").expect("reply read").len()
    }

    /// Time `iters` posts of `n`-epoch batches on one session (with `output`, if given).
    fn posts(&self, iters: u64, n: usize, output: Option<Value>) -> Duration {
        self.runtime.block_on(async {
            let mut feed = self.create_with(output).await;
            let bodies: Vec<String> = (0..iters).map(|_| self.body(&mut feed, n)).collect();
            let started = Instant::now();
            for body in bodies {
                self.post(&feed, body).await;
            }
            started.elapsed()
        })
    }
}

/// `n` sessions posting `epochs`-epoch batches at once, `iters` times.
fn parallel(bench: &Bench, iters: u64, n: usize, epochs: usize) -> Duration {
    bench.runtime.block_on(async {
        let mut feeds = Vec::new();
        for _ in 0..n {
            feeds.push(bench.create().await);
        }
        let rounds: Vec<Vec<String>> =
            (0..iters).map(|_| feeds.iter_mut().map(|f| bench.body(f, epochs)).collect()).collect();
        let started = Instant::now();
        for bodies in rounds {
            let posts = feeds.iter().zip(bodies).map(|(feed, body)| bench.post(feed, body));
            futures_util::future::join_all(posts).await;
        }
        started.elapsed()
    })
}

impl Bench {
    /// A GNSS session for the GMSD7 recording with its navigation file (untimed).
    async fn gnss_session(&self) -> Feed {
        let session: Value = serde_json::from_str(include_str!("../fixtures/sessions/gnss-rtcm-gmsd7.json")).unwrap();
        let request = self.http.post(format!("{}/v1/sessions", self.base)).json(&session);
        let reply: Value = tokio::time::timeout(STEP, async { request.send().await?.json().await })
            .await
            .expect("create in time")
            .expect("session created");
        let feed = Feed {
            id: reply["id"].as_str().unwrap().to_string(),
            token: reply["token"].as_str().unwrap().to_string(),
            next: 0,
        };
        self.post_to(&feed, "navigation", "text/x-rinex", GMSD7_NAV.to_vec()).await;
        feed
    }

    async fn post_to(&self, feed: &Feed, route: &str, kind: &str, body: Vec<u8>) -> usize {
        let request = self
            .http
            .post(format!("{}/v1/sessions/{}/{route}", self.base, feed.id))
            .bearer_auth(&feed.token)
            .header("content-type", kind)
            .body(body);
        let response = tokio::time::timeout(STEP, request.send()).await.expect("post in time").expect("post sent");
        assert!(response.status().is_success(), "{}", response.status());
        tokio::time::timeout(STEP, response.bytes()).await.expect("reply in time").expect("reply read").len()
    }
}

/// The recording and its navigation file (fixtures/rtcm/README.md).
const GMSD7: &[u8] = include_bytes!("../fixtures/rtcm/GMSD7_20121014.rtcm3");
const GMSD7_NAV: &[u8] = include_bytes!("../fixtures/rtcm/GMSD7_20121014.nav");
/// Its epochs.
const GMSD7_EPOCHS: u64 = 257;

fn benches(c: &mut Criterion) {
    // Durable: SQLite in a temporary directory, every batch fsync'd before its reply.
    let dir = std::env::temp_dir().join(format!("riccati-pnt-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let durable = Bench::new(Arc::new(SqliteStore::open(&dir).expect("a store in the temporary directory")));
    let mut group = c.benchmark_group("durable_post");
    group.throughput(Throughput::Elements(10));
    group.bench_function("10", |b| b.iter_custom(|iters| durable.posts(iters, 10, None)));
    group.throughput(Throughput::Elements(1000));
    group.sample_size(10);
    group.bench_function("1000", |b| b.iter_custom(|iters| durable.posts(iters, 1000, None)));
    group.finish();
    let mut group = c.benchmark_group("durable_parallel");
    group.throughput(Throughput::Elements(80));
    group.bench_function("8x10", |b| b.iter_custom(|iters| parallel(&durable, iters, 8, 10)));
    group.finish();
    durable.running.shutdown();
    let Bench { runtime, running, .. } = durable;
    runtime.block_on(async { tokio::time::timeout(STEP, running.join()).await }).ok();
    drop(runtime);
    let _ = std::fs::remove_dir_all(&dir);

    // In memory (`--ephemeral`).
    let bench = Bench::new(Arc::new(MemoryStore::discarding()));

    let mut group = c.benchmark_group("rtcm");
    group.throughput(Throughput::Elements(GMSD7_EPOCHS));
    group.sample_size(10);
    let chunk = GMSD7.len().div_ceil(GMSD7_EPOCHS as usize);
    group.bench_function("whole", |b| {
        b.iter_custom(|iters| {
            bench.runtime.block_on(async {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let feed = bench.gnss_session().await;
                    let started = Instant::now();
                    bench.post_to(&feed, "observations", "application/rtcm3", GMSD7.to_vec()).await;
                    total += started.elapsed();
                }
                total
            })
        })
    });
    group.bench_function("epoch_posts", |b| {
        b.iter_custom(|iters| {
            bench.runtime.block_on(async {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let feed = bench.gnss_session().await;
                    let started = Instant::now();
                    for part in GMSD7.chunks(chunk) {
                        bench.post_to(&feed, "observations", "application/rtcm3", part.to_vec()).await;
                    }
                    total += started.elapsed();
                }
                total
            })
        })
    });
    group.bench_function("epoch_messages", |b| {
        b.iter_custom(|iters| {
            bench.runtime.block_on(async {
                use futures_util::SinkExt;
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let feed = bench.gnss_session().await;
                    let url = format!("ws://{}/v1/sessions/{}/stream", bench.running.local_addr(), feed.id);
                    let mut request = url.into_client_request().unwrap();
                    request.headers_mut().insert("authorization", format!("Bearer {}", feed.token).parse().unwrap());
                    let (mut ws, _) = tokio::time::timeout(STEP, tokio_tungstenite::connect_async(request))
                        .await
                        .expect("connect in time")
                        .expect("subscribed");
                    let _hello = tokio::time::timeout(STEP, ws.next()).await.expect("hello in time");
                    let started = Instant::now();
                    for part in GMSD7.chunks(chunk) {
                        tokio::time::timeout(STEP, ws.send(Message::binary(part.to_vec()))).await.unwrap().unwrap();
                        loop {
                            match tokio::time::timeout(STEP, ws.next()).await.expect("reply in time") {
                                Some(Ok(Message::Text(text))) if text.starts_with("{\"type\":\"observations\"") => {
                                    break;
                                }
                                Some(Ok(_)) => {}
                                other => panic!("stream ended: {other:?}"),
                            }
                        }
                    }
                    total += started.elapsed();
                }
                total
            })
        })
    });
    group.finish();

    let mut group = c.benchmark_group("post");
    group.throughput(Throughput::Elements(10));
    group.bench_function("10", |b| b.iter_custom(|iters| bench.posts(iters, 10, None)));
    group.throughput(Throughput::Elements(1000));
    group.sample_size(10);
    group.bench_function("1000", |b| b.iter_custom(|iters| bench.posts(iters, 1000, None)));
    group.finish();

    let mut group = c.benchmark_group("post_outputs");
    group.throughput(Throughput::Elements(1000));
    group.sample_size(10);
    // The scenario's receiver position (ECEF) as the reference point.
    let output = json!({"reference_position": bench.truth, "nmea": true});
    group.bench_function("1000", |b| b.iter_custom(|iters| bench.posts(iters, 1000, Some(output.clone()))));
    group.finish();

    let mut group = c.benchmark_group("post_parallel");
    group.throughput(Throughput::Elements(20));
    group.bench_function("2x10", |b| {
        b.iter_custom(|iters| {
            bench.runtime.block_on(async {
                let (mut a, mut b) = (bench.create().await, bench.create().await);
                let bodies: Vec<(String, String)> =
                    (0..iters).map(|_| (bench.body(&mut a, 10), bench.body(&mut b, 10))).collect();
                let started = Instant::now();
                for (x, y) in bodies {
                    tokio::join!(bench.post(&a, x), bench.post(&b, y));
                }
                started.elapsed()
            })
        })
    });
    group.throughput(Throughput::Elements(80));
    group.bench_function("8x10", |b| b.iter_custom(|iters| parallel(&bench, iters, 8, 10)));
    group.throughput(Throughput::Elements(8000));
    group.sample_size(10);
    group.bench_function("8x1000", |b| b.iter_custom(|iters| parallel(&bench, iters, 8, 1000)));
    group.finish();

    let mut group = c.benchmark_group("stream");
    group.throughput(Throughput::Elements(1000));
    group.sample_size(10);
    group.bench_function("1000", |b| {
        b.iter_custom(|iters| {
            bench.runtime.block_on(async {
                let mut feed = bench.create().await;
                let url = format!("ws://{}/v1/sessions/{}/stream", bench.running.local_addr(), feed.id);
                let mut request = url.into_client_request().unwrap();
                request.headers_mut().insert("authorization", format!("Bearer {}", feed.token).parse().unwrap());
                let (mut ws, _) = tokio::time::timeout(STEP, tokio_tungstenite::connect_async(request))
                    .await
                    .expect("connect in time")
                    .expect("subscribed");
                let _hello = tokio::time::timeout(STEP, ws.next()).await.expect("hello in time");
                let bodies: Vec<String> = (0..iters).map(|_| bench.body(&mut feed, 1000)).collect();
                let started = Instant::now();
                for body in bodies {
                    let reader = async {
                        let mut fixes = 0;
                        while fixes < 1000 {
                            match tokio::time::timeout(STEP, ws.next()).await.expect("fix in time") {
                                Some(Ok(Message::Text(text))) => {
                                    assert!(text.starts_with("{\"type\":\"fix\""), "{}", &text[..60.min(text.len())]);
                                    fixes += 1;
                                }
                                Some(Ok(_)) => {}
                                other => panic!("stream ended: {other:?}"),
                            }
                        }
                    };
                    tokio::join!(bench.post(&feed, body), reader);
                }
                started.elapsed()
            })
        })
    });
    group.finish();

    bench.running.shutdown();
    bench.runtime.block_on(async { tokio::time::timeout(STEP, bench.running.join()).await }).ok();
}

criterion_group!(server_load, benches);
criterion_main!(server_load);
