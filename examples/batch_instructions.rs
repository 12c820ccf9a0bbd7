//! What the service does with a posted batch of epochs, less HTTP, as a plain program for
//! counting its instructions under callgrind (repeatable where the wall clock of a shared
//! machine is not): decode the JSON body (`wire::decode`), apply it to a copy of the session
//! (`Session::apply`), and write each fix's JSON and compact JSON (`wire::compact`, what
//! `server::registry` sends and keeps in the history).
//!
//! ```sh
//! cargo build --release --example batch_instructions
//! valgrind --tool=callgrind --toggle-collect='*measured_batches*' \
//!     target/release/examples/batch_instructions 12 1000 4
//! ```
//!
//! The collected total divided by the epochs (second argument × third) is the cost of one
//! epoch. The epochs are the benches' (`benches/rings.rs`).

use std::hint::black_box;

use riccati_pnt::session::Session;
use riccati_pnt::wire;

#[path = "../benches/rings.rs"]
mod rings;

use rings::gnss_ring;

/// Each body decoded, applied and its fixes serialised, as the service does.
#[inline(never)]
fn measured_batches(mut session: Session, bodies: &[String]) -> Session {
    let mut compact = Vec::new();
    for body in bodies {
        let batch: wire::Batch = wire::decode(black_box(body)).unwrap();
        let (next, fixes) = session.apply(&batch.epochs).unwrap();
        for fix in &fixes {
            let mut json = Vec::with_capacity(4096);
            wire::compact::to_json_and_compact(fix, &mut json, &mut compact).unwrap();
            black_box((String::from_utf8(json).unwrap(), std::sync::Arc::<[u8]>::from(&compact[..])));
        }
        session = next;
    }
    session
}

fn main() {
    let mut args = std::env::args().skip(1);
    let l: usize = args.next().map_or(12, |a| a.parse().expect("satellite count"));
    let epochs: usize = args.next().map_or(1000, |a| a.parse().expect("epochs a batch"));
    let batches: usize = args.next().map_or(4, |a| a.parse().expect("batch count"));
    let ring: Vec<wire::Epoch> =
        gnss_ring(l, 7).1.iter().map(|e| riccati_pnt::session::convert::wire_epoch(e, None)).collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    session.process_batch(&ring).unwrap();
    let mut t = ring.last().map_or(0.0, |e| e.t);
    let bodies: Vec<String> = (0..batches)
        .map(|b| {
            let epochs = (0..epochs)
                .map(|k| {
                    t += 1.0;
                    wire::Epoch { t, ..ring[(b * epochs + k) % ring.len()].clone() }
                })
                .collect();
            serde_json::to_string(&wire::Batch { epochs, idempotency_key: None }).unwrap()
        })
        .collect();
    black_box(measured_batches(session, &bodies));
}
