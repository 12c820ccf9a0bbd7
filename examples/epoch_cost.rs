//! What one static 12-satellite session epoch costs, for instruction counts: a default
//! (by-system) session warmed up on 64 epochs, then `N` more in place (the CLI's path), `N` the
//! first argument (default 200). Under `valgrind --tool=callgrind` the difference between two
//! values of `N`, divided by their difference, is the instructions per epoch (README "Speed").
//! `--single` runs `clock_groups: single` instead.

use nalgebra::Vector3;
use riccati_pnt::observer::{Epoch, Satellite};
use riccati_pnt::session::Session;
use riccati_pnt::session::convert::wire_epoch;
use riccati_pnt::sim::Rng;
use riccati_pnt::wire;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(200);
    let single = args.iter().any(|a| a == "--single");
    // The ring of `benches/observer_epoch.rs`: a receiver on the surface, 12 satellites above it.
    let mut rng = Rng::seed_from(7);
    let receiver = Vector3::new(0.6, 0.3, 0.74).normalize() * 6.371e6;
    let up = receiver.normalize();
    let satellites: Vec<Vector3<f64>> = (0..12)
        .map(|_| {
            loop {
                let sat = rng.unit_vector() * 2.6571e7;
                if (sat - receiver).normalize().dot(&up) > 0.2 {
                    break sat;
                }
            }
        })
        .collect();
    let mut ring: Vec<wire::Epoch> = (0..64)
        .map(|k| {
            let epoch = Epoch {
                t_s: k as f64,
                velocity: None,
                satellites: satellites
                    .iter()
                    .enumerate()
                    .map(|(i, z)| {
                        Satellite::new(format!("G{i:02}"), *z, None, (receiver - z).norm() + 12_345.0 + rng.gaussian())
                    })
                    .collect(),
            };
            wire_epoch(&epoch, None)
        })
        .collect();
    let config = if single {
        r#"{"model": "clock_bias", "dimension": 3, "clock_groups": "single"}"#
    } else {
        r#"{"model": "clock_bias", "dimension": 3}"#
    };
    let mut session = Session::new(wire::decode(config).unwrap()).unwrap();
    session.process_batch(&ring).unwrap();
    let mut t = 63.0;
    for k in 0..n {
        t += 1.0;
        let epoch = &mut ring[k % 64];
        epoch.t = t;
        std::hint::black_box(session.process_epoch(std::hint::black_box(epoch)).unwrap());
    }
}
