//! RTCM 3 decoding throughput on the real recording `fixtures/rtcm/GMSD7_20121014.rtcm3`
//! (262 144 bytes: 257 epochs of GPS, GLONASS, QZSS and BeiDou MSM7, 1019 ephemerides):
//!
//! * `rtcm_decode/stream/<chunk>` — the whole file through `gnss::rtcm::StreamDecoder` in chunks
//!   of 64 B (WebSocket frames of a slow link), 1460 B (a TCP segment) and the whole file:
//!   framing with CRC-24Q, every message decoded, epochs assembled into `ObsEpoch`s,
//!   ephemerides converted;
//! * `rtcm_decode/framer` — the framing and CRC alone.
//!
//! Throughput is in bytes (criterion reports MiB/s); 257 epochs per iteration. The file is
//! read once, outside the timing.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

use riccati_pnt::gnss::GpsTime;
use riccati_pnt::gnss::rtcm::{BeiDouMsmTime, DecoderOptions, Event, Framer, StreamDecoder};

fn recording() -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/rtcm/GMSD7_20121014.rtcm3");
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn decode(bytes: &[u8], chunk: usize) -> usize {
    let options = DecoderOptions {
        reference_time: Some(GpsTime::from_calendar(2012, 10, 14, 0, 0, 0.0)),
        beidou_msm_time: BeiDouMsmTime::Gps,
    };
    let mut decoder = StreamDecoder::new(options);
    let mut epochs = 0;
    for c in bytes.chunks(chunk) {
        epochs += decoder.push(c).iter().filter(|e| matches!(e, Event::Epoch(_))).count();
    }
    epochs + decoder.finish().iter().filter(|e| matches!(e, Event::Epoch(_))).count()
}

fn bench(c: &mut Criterion) {
    let bytes = recording();
    assert_eq!(decode(&bytes, bytes.len()), 257);
    let mut group = c.benchmark_group("rtcm_decode");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    for chunk in [64, 1460, bytes.len()] {
        group.bench_with_input(BenchmarkId::new("stream", chunk), &chunk, |b, &chunk| {
            b.iter(|| black_box(decode(black_box(&bytes), chunk)))
        });
    }
    group.bench_function("framer", |b| {
        b.iter(|| {
            let mut framer = Framer::new();
            let mut frames = 0usize;
            framer.push(black_box(&bytes), |f| frames += f.payload().len());
            black_box(frames)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
