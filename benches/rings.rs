//! The synthetic epochs `benches/observer_epoch.rs` times and `examples/epoch_instructions.rs`
//! counts instructions on: one definition, so the two measure the same epochs. Included by
//! both with `#[path]` (not a bench target: `autobenches = false`).

use nalgebra::Vector3;

use riccati_pnt::observer::{Epoch, Satellite};
use riccati_pnt::sim::Rng;

pub const RING: usize = 64;
pub const EARTH_RADIUS_M: f64 = 6.371e6;
pub const ORBIT_RADIUS_M: f64 = 2.6571e7;
pub const CLOCK_BIAS_M: f64 = 12_345.0;

/// A receiver on the Earth's surface and `l` satellites in its upper half-space at GPS
/// orbit radius; ranges with 1 m noise; one epoch per second.
pub fn gnss_ring(l: usize, seed: u64) -> (Vector3<f64>, Vec<Epoch<3>>) {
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
    (receiver, ring_of(&mut rng, &receiver, &satellites, 1.0))
}

/// The ring of `RING` epochs, one per second, of `sources` seen from `body` with ranges biased by
/// `CLOCK_BIAS_M` and noise of `sigma_m`.
pub fn ring_of(rng: &mut Rng, body: &Vector3<f64>, sources: &[Vector3<f64>], sigma_m: f64) -> Vec<Epoch<3>> {
    (0..RING)
        .map(|k| Epoch {
            t_s: k as f64,
            velocity: None,
            satellites: sources
                .iter()
                .enumerate()
                .map(|(i, z)| {
                    Satellite::new(
                        format!("G{i:02}"),
                        *z,
                        None,
                        (body - z).norm() + CLOCK_BIAS_M + sigma_m * rng.gaussian(),
                    )
                })
                .collect(),
        })
        .collect()
}
