//! Cost of one epoch through the observer, by number of satellites `l`.
//!
//! * `clock_bias/continuous_discrete/l` — the default model and form, GNSS scale;
//! * `clock_bias/hold/l` — the paper's zero-order-hold propagation (exact, through the
//!   Hamiltonian), GNSS scale;
//! * `clock_bias/paper/l` — the paper's parameterisation (l + 1 outputs), a 10 m room;
//! * `clock_bias/supervised/l` — the default estimator: the observer (continuous–discrete) and
//!   the supervised second stage (IEKF on position, clock, drift), GNSS scale;
//! * `session/l` — a whole session epoch as the service and CLI run it: validation, observer,
//!   DOPs, the faer uniqueness test, geodetic output, the JSON fix object;
//! * `session/moving_in_place/l` — the same in place for a receiver driving east at 30 m/s
//!   (ranges recomputed outside the timing), so the geoid and the geometry change every epoch;
//! * `uniqueness/l` — the faer least-squares/SVD test alone;
//! * `geoid/undulation` — one EGM96 geoid undulation (`geodesy::geoid_undulation_m`);
//! * `fix_json/…` — a 12-satellite session fix out: `to_string` (its JSON, `serde_json`),
//!   `json_and_compact` (its JSON and its compact JSON in one walk, what the service does with
//!   each new fix, `wire::compact`), `render` (the JSON again from the compact form, what a
//!   history page costs per fix).
//!
//! Epochs come from a ring of pre-generated noisy epochs whose times are advanced in place,
//! so nothing but the measured call runs inside the timing loop.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{SVector, Vector3};

use riccati_pnt::observability::{UniquenessTolerance, uniqueness};
use riccati_pnt::observer::refine::RefineTuning;
use riccati_pnt::observer::supervised::SupervisedClockBias;
use riccati_pnt::observer::{
    ClockBias3, Epoch, Form, InitialEstimate, MatrixSpec, PaperTuning, Parameterisation, PhysicalTuning,
};
use riccati_pnt::session::Session;
use riccati_pnt::sim::Rng;
use riccati_pnt::wire;

#[path = "rings.rs"]
mod rings;

use rings::{CLOCK_BIAS_M, RING, gnss_ring, ring_of};

const SATELLITE_COUNTS: [usize; 4] = [4, 8, 12, 32];
/// `l` anchors in a 10 m room around a body at its centre; 1 cm noise; 10 Hz.
fn room_ring(l: usize, seed: u64) -> (Vector3<f64>, Vec<Epoch<3>>) {
    let mut rng = Rng::seed_from(seed);
    let body = Vector3::new(5.0, 5.0, 1.5);
    let anchors: Vec<Vector3<f64>> = (0..l)
        .map(|_| Vector3::new(rng.uniform_in(0.0, 10.0), rng.uniform_in(0.0, 10.0), rng.uniform_in(0.0, 3.0)))
        .collect();
    let mut epochs = ring_of(&mut rng, &body, &anchors, 0.01);
    for (k, e) in epochs.iter_mut().enumerate() {
        e.t_s = 0.1 * k as f64;
    }
    (body, epochs)
}

/// Time `iters` epochs of `process`, advancing the ring's times in place.
fn time_epochs(iters: u64, ring: &mut [Epoch<3>], step_s: f64, mut process: impl FnMut(&Epoch<3>)) -> Duration {
    let mut t = ring.last().map_or(0.0, |e| e.t_s);
    let mut elapsed = Duration::ZERO;
    for k in 0..iters as usize {
        t += step_s;
        let epoch = &mut ring[k % RING];
        epoch.t_s = t;
        let start = Instant::now();
        process(epoch);
        elapsed += start.elapsed();
    }
    elapsed
}

fn clock_bias(c: &mut Criterion) {
    let mut group = c.benchmark_group("clock_bias");
    for l in SATELLITE_COUNTS {
        for (name, form) in [("continuous_discrete", Form::ContinuousDiscrete), ("hold", Form::Hold)] {
            group.bench_with_input(BenchmarkId::new(name, l), &l, |b, &l| {
                let (receiver, mut ring) = gnss_ring(l, 7);
                let tuning = PhysicalTuning { form, ..PhysicalTuning::DEFAULT };
                let start = InitialEstimate { position: receiver, clock_bias_m: CLOCK_BIAS_M };
                let mut observer = ClockBias3::new(start, Parameterisation::Physical(tuning)).unwrap();
                for e in &ring {
                    observer.process(e).unwrap();
                }
                b.iter_custom(|iters| {
                    time_epochs(iters, &mut ring, 1.0, |e| {
                        black_box(observer.process(black_box(e)).unwrap());
                    })
                });
            });
        }
        group.bench_with_input(BenchmarkId::new("supervised", l), &l, |b, &l| {
            let (receiver, mut ring) = gnss_ring(l, 7);
            let tuning = PhysicalTuning::DEFAULT;
            let refine = RefineTuning::for_ranges(tuning.range_sigma_m, tuning.position_random_walk_m2_per_s);
            let start = InitialEstimate { position: receiver, clock_bias_m: CLOCK_BIAS_M };
            let mut estimator =
                SupervisedClockBias::<3, 5, 8>::new(start, Parameterisation::Physical(tuning), Some(refine)).unwrap();
            for e in &ring {
                estimator.process(e).unwrap();
            }
            b.iter_custom(|iters| {
                time_epochs(iters, &mut ring, 1.0, |e| {
                    black_box(estimator.process(black_box(e)).unwrap());
                })
            });
        });
        group.bench_with_input(BenchmarkId::new("paper", l), &l, |b, &l| {
            let (body, mut ring) = room_ring(l, 11);
            let tuning = PaperTuning {
                k: 1.0,
                p0: MatrixSpec::Scalar(1.0),
                q: MatrixSpec::Scalar(1.0),
                v: MatrixSpec::Scalar(10.0),
                alpha: None,
            };
            let start = InitialEstimate { position: body, clock_bias_m: CLOCK_BIAS_M };
            let mut observer = ClockBias3::new(start, Parameterisation::Paper(tuning)).unwrap();
            for e in &ring {
                observer.process(e).unwrap();
            }
            b.iter_custom(|iters| {
                time_epochs(iters, &mut ring, 0.1, |e| {
                    black_box(observer.process(black_box(e)).unwrap());
                })
            });
        });
    }
    group.finish();
}

fn session(c: &mut Criterion) {
    let mut group = c.benchmark_group("session");
    for l in SATELLITE_COUNTS {
        let (_, ring) = gnss_ring(l, 7);
        let ring: Vec<wire::Epoch> = ring.iter().map(|e| riccati_pnt::session::convert::wire_epoch(e, None)).collect();
        // A batch of one epoch, atomic (the service's path: one copy of the session per batch),
        // and one epoch in place (the CLI's path: no copy).
        for (name, atomic) in [("batch_of_one", true), ("in_place", false)] {
            group.bench_with_input(BenchmarkId::new(name, l), &l, |b, _| {
                let mut ring = ring.clone();
                let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
                let mut session = Session::new(config).unwrap();
                session.process_batch(&ring).unwrap();
                let mut t = ring.last().unwrap().t;
                b.iter_custom(|iters| {
                    let mut elapsed = Duration::ZERO;
                    for k in 0..iters as usize {
                        t += 1.0;
                        let epoch = &mut ring[k % RING];
                        epoch.t = t;
                        let start = Instant::now();
                        if atomic {
                            black_box(session.process_batch(std::slice::from_ref(black_box(epoch))).unwrap());
                        } else {
                            black_box(session.process_epoch(black_box(epoch)).unwrap());
                        }
                        elapsed += start.elapsed();
                    }
                    elapsed
                });
            });
        }
    }
    // A receiver moving at 30 m/s (a car on a motorway): each epoch's ranges are made outside
    // the timing from the position at its time.
    let l = 12;
    let (receiver, ring) = gnss_ring(l, 7);
    let east = Vector3::new(-receiver.y, receiver.x, 0.0).normalize();
    let mut epoch = riccati_pnt::session::convert::wire_epoch(&ring[0], None);
    group.bench_with_input(BenchmarkId::new("moving_in_place", l), &l, |b, _| {
        let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
        let mut session = Session::new(config).unwrap();
        let mut rng = Rng::seed_from(11);
        let mut t = 0.0;
        let mut next = |epoch: &mut wire::Epoch| {
            t += 1.0;
            let at = receiver + east * (30.0 * t);
            epoch.t = t;
            for s in &mut epoch.satellites {
                let z = Vector3::from_column_slice(&s.position);
                s.range = Some((at - z).norm() + CLOCK_BIAS_M + rng.gaussian());
            }
        };
        for _ in 0..RING {
            next(&mut epoch);
            session.process_epoch(&epoch).unwrap();
        }
        b.iter_custom(|iters| {
            let mut elapsed = Duration::ZERO;
            for _ in 0..iters {
                next(&mut epoch);
                let start = Instant::now();
                black_box(session.process_epoch(black_box(&epoch)).unwrap());
                elapsed += start.elapsed();
            }
            elapsed
        });
    });
    group.finish();
}

fn uniqueness_test(c: &mut Criterion) {
    let mut group = c.benchmark_group("uniqueness");
    for l in SATELLITE_COUNTS {
        let (receiver, ring) = gnss_ring(l, 7);
        let satellites: Vec<SVector<f64, 3>> = ring[0].satellites.iter().map(|s| s.position).collect();
        group.bench_with_input(BenchmarkId::from_parameter(l), &l, |b, _| {
            b.iter(|| {
                black_box(uniqueness(
                    black_box(&receiver),
                    black_box(&satellites),
                    CLOCK_BIAS_M,
                    UniquenessTolerance::DEFAULT,
                ))
            })
        });
    }
    group.finish();
}

fn geoid(c: &mut Criterion) {
    let mut group = c.benchmark_group("geoid");
    let mut k = 0_u32;
    group.bench_function("undulation", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            // Points spread over the globe (a golden-angle walk), never the same twice in a row.
            let lat = (f64::from(k % 1000) * 0.179) - 89.5;
            let lon = (f64::from(k) * 137.507_764).rem_euclid(360.0) - 180.0;
            black_box(riccati_pnt::geodesy::geoid_undulation_m(black_box(lat), black_box(lon)))
        })
    });
    group.finish();
}

fn fix_json(c: &mut Criterion) {
    let mut group = c.benchmark_group("fix_json");
    let (_, ring) = gnss_ring(12, 7);
    let ring: Vec<wire::Epoch> = ring.iter().map(|e| riccati_pnt::session::convert::wire_epoch(e, None)).collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    let fix = session.process_batch(&ring).unwrap().pop().unwrap();
    group.bench_function("to_string", |b| b.iter(|| black_box(serde_json::to_string(black_box(&fix)).unwrap())));
    let mut compact = Vec::new();
    group.bench_function("json_and_compact", |b| {
        b.iter(|| {
            let mut json = Vec::with_capacity(4096);
            wire::compact::to_json_and_compact(black_box(&fix), &mut json, &mut compact).unwrap();
            black_box((String::from_utf8(json).unwrap(), std::sync::Arc::<[u8]>::from(&compact[..])))
        })
    });
    // Filled here too, so that `render` alone (a criterion filter) renders a real fix.
    wire::compact::encode_into(&fix, &mut compact).unwrap();
    let mut out = String::new();
    group.bench_function("render", |b| {
        b.iter(|| {
            out.clear();
            wire::compact::render_into(black_box(&compact), &mut out).unwrap();
            black_box(out.len())
        })
    });
    group.finish();
}

criterion_group!(benches, clock_bias, session, uniqueness_test, geoid, fix_json);
criterion_main!(benches);
