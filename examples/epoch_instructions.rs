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
//! The epochs are the bench's (`benches/rings.rs`, shared): the same receiver, satellites, noise
//! and seed.

use std::hint::black_box;

use riccati_pnt::session::Session;
use riccati_pnt::wire;

#[path = "../benches/rings.rs"]
mod rings;

use rings::{RING, gnss_ring};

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
        gnss_ring(l, 7).1.iter().map(|e| riccati_pnt::session::convert::wire_epoch(e, None)).collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    session.process_batch(&ring).unwrap();
    measured_epochs(&mut session, &mut ring, count);
}
