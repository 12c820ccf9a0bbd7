//! Whole-file processing, RINEX in → fixes out, for each fixture station
//! (`fixtures/real/`, 120 epochs at 30 s each):
//!
//! * `rinex_file/reduce/<station>` — parse the observation and navigation text and reduce
//!   every epoch (ephemerides, Sagnac, clocks, delays, mask, the per-epoch snapshot solve
//!   for the correction position);
//! * `rinex_file/solve/<station>` — the same, then every epoch through the default session
//!   (`{"model":"clock_bias","dimension":3}`, cold start) to its `wire::Fix`, as
//!   `riccati-pnt solve --rinex-obs … --rinex-nav …` does.
//!
//! * `rinex_file/solve_crx_gz/nya1_2024124` — `solve` from the files as IGS publishes them:
//!   the gzipped Compact RINEX observation file read from disk (page cache), gunzipped,
//!   decompressed, parsed, reduced and solved;
//! * `compact_rinex/decompress/nya1_2024124` — the Hatanaka decompression alone (bytes of
//!   RINEX text out per second).
//!
//! Throughput is in epochs (bytes for `compact_rinex`), so criterion reports epochs/s; µs per
//! epoch is its inverse. Except in `solve_crx_gz`, the files are read into memory once,
//! outside the timing.

use std::hint::black_box;
use std::io::Read;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

use riccati_pnt::gnss::{self, Navigation, Observations, ReducedEpoch, ReductionOptions};
use riccati_pnt::session::Session;
use riccati_pnt::wire;

const STATIONS: [(&str, &str, &str); 2] = [
    ("nya1_2024124", "NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx", "NYA100NOR_S_20241240000_01D_GN.rnx"),
    ("gsi0759_2005092", "07590920.05o", "07590920.05n"),
];

fn read(dir: &str, file: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/real").join(dir).join(file);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn reduce(obs: &str, nav: &str) -> Vec<ReducedEpoch> {
    let obs = Observations::parse(obs).expect("fixture parses");
    let nav = Navigation::parse(nav).expect("fixture parses");
    reduce_parsed(&obs, &nav)
}

fn reduce_parsed(obs: &Observations, nav: &Navigation) -> Vec<ReducedEpoch> {
    gnss::reduce(obs, nav, &ReductionOptions::gps()).epochs
}

fn solve(obs: &str, nav: &str) -> Vec<wire::Fix> {
    solve_epochs(&reduce(obs, nav))
}

/// Every epoch through the default session, one at a time and in place, straight from the
/// reduction, as `solve --rinex-obs` does.
fn solve_epochs(epochs: &[ReducedEpoch]) -> Vec<wire::Fix> {
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    epochs.iter().map(|e| session.process_earth_epoch(&e.epoch).unwrap().clone()).collect()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("rinex_file");
    for (dir, obs_file, nav_file) in STATIONS {
        let (obs, nav) = (read(dir, obs_file), read(dir, nav_file));
        let epochs = reduce(&obs, &nav).len();
        group.throughput(Throughput::Elements(epochs as u64));
        group.bench_with_input(BenchmarkId::new("reduce", dir), &(&obs, &nav), |b, (o, n)| {
            b.iter(|| black_box(reduce(black_box(o), black_box(n))))
        });
        group.bench_with_input(BenchmarkId::new("solve", dir), &(&obs, &nav), |b, (o, n)| {
            b.iter(|| black_box(solve(black_box(o), black_box(n))))
        });
    }
    let (dir, _, nav_file) = STATIONS[0];
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/real").join(dir);
    let crx_gz = root.join(COMPRESSED_NYA1);
    let nav = read(dir, nav_file);
    let epochs = reduce(&read(dir, STATIONS[0].1), &nav).len();
    group.throughput(Throughput::Elements(epochs as u64));
    group.bench_function(BenchmarkId::new("solve_crx_gz", dir), |b| {
        b.iter(|| {
            let obs = Observations::from_path(black_box(&crx_gz)).expect("fixture reads");
            let nav = Navigation::parse(black_box(&nav)).expect("fixture parses");
            black_box(solve_epochs(&reduce_parsed(&obs, &nav)).len())
        })
    });
    group.finish();

    let mut group = c.benchmark_group("compact_rinex");
    let mut crx = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(&crx_gz).unwrap()).read_to_string(&mut crx).unwrap();
    let rinex_bytes = gnss::crinex::decompress(&crx).expect("fixture decompresses").len();
    group.throughput(Throughput::Bytes(rinex_bytes as u64));
    group.bench_function(BenchmarkId::new("decompress", dir), |b| {
        b.iter(|| black_box(gnss::crinex::decompress(black_box(&crx)).unwrap().len()))
    });
    group.finish();
}

/// NYA1's observation file as IGS distributes it: Compact RINEX, gzipped.
const COMPRESSED_NYA1: &str = "NYA100NOR_S_20241240000_01H_30S_MO_first1h.crx.gz";

criterion_group!(benches, bench);
criterion_main!(benches);
