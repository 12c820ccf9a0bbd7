//! The `session/in_place/l` case of `benches/observer_epoch.rs` as a plain program, for counting
//! the instructions of a session epoch under callgrind (repeatable where wall-clock time on a
//! shared machine is not):
//!
//! ```sh
//! cargo build --release --example epoch_instructions
//! valgrind --tool=callgrind --toggle-collect='*measured_epochs*' \
//!     target/release/examples/epoch_instructions 12 1000
//! callgrind_annotate --inclusive=yes callgrind.out.<pid> | head -60
//! ```
//!
//! The collected total divided by the epoch count (second argument) is the cost of one epoch.
//! The epochs are the bench's: the same receiver, satellites, noise and seed.

use std::hint::black_box;

use nalgebra::Vector3;

use riccati_pnt::observer::{Epoch, Satellite};
use riccati_pnt::session::Session;
use riccati_pnt::sim::Rng;
use riccati_pnt::wire;

const RING: usize = 64;
const EARTH_RADIUS_M: f64 = 6.371e6;
const ORBIT_RADIUS_M: f64 = 2.6571e7;
const CLOCK_BIAS_M: f64 = 12_345.0;

/// The bench's `gnss_ring`: a receiver on the Earth's surface, `l` satellites in its upper
/// half-space at GPS orbit radius, ranges with 1 m noise, one epoch per second.
fn gnss_ring(l: usize, seed: u64) -> Vec<Epoch<3>> {
    let mut rng = Rng::seed_from(seed);
    let receiver = Vector3::new(0.6, 0.3, 0.74).normalize() * EARTH_RADIUS_M;
    let up = receiver.normalize();
    let satellites: Vec<Vector3<f64>> = (0..l)
        .map(|_| {
            loop {
                let direction: Vector3<f64> = rng.unit_vector();
                let sat = direction * ORBIT_RADIUS_M;
                if (sat - receiver).normalize().dot(&up) > 0.2 {
                    break sat;
                }
            }
        })
        .collect();
    (0..RING)
        .map(|k| Epoch {
            t_s: k as f64,
            velocity: None,
            satellites: satellites
                .iter()
                .enumerate()
                .map(|(i, z)| {
                    Satellite::new(format!("G{i:02}"), *z, None, (receiver - z).norm() + CLOCK_BIAS_M + rng.gaussian())
                })
                .collect(),
        })
        .collect()
}

/// `count` epochs in place, the ring's times advanced as the bench does.
#[inline(never)]
fn measured_epochs(session: &mut Session, ring: &mut [wire::Epoch], count: usize) {
    let mut t = ring.last().map_or(0.0, |e| e.t);
    for k in 0..count {
        t += 1.0;
        let epoch = &mut ring[k % RING];
        epoch.t = t;
        black_box(session.process_epoch(black_box(epoch)).unwrap());
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let l: usize = args.next().map_or(12, |a| a.parse().expect("satellite count"));
    let count: usize = args.next().map_or(1000, |a| a.parse().expect("epoch count"));
    let mut ring: Vec<wire::Epoch> =
        gnss_ring(l, 7).iter().map(|e| riccati_pnt::session::convert::wire_epoch(e, None)).collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    session.process_batch(&ring).unwrap();
    measured_epochs(&mut session, &mut ring, count);
}
