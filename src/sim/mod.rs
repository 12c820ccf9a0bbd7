//! Simulation: synthetic sources, body trajectories, clocks and range noise,
//! sampled into the observer's [`Epoch`](crate::observer::Epoch) type with the
//! truth alongside.
//!
//! Invariants (stated as absences): no I/O, no serde, no clock reading, no
//! global or thread-local RNG. Every random choice flows from the `seed` of a
//! [`ScenarioConfig`] through [`Rng`], so the same seed gives bit-identical
//! output; σ = 0 gives exact geometric ranges plus the clock bias.
//!
//! Codemap:
//! - [`rng`] — xoshiro256** seeded through splitmix64, Box–Muller Gaussians.
//! - [`constellation`] — a GPS-like Walker 24/6/1 constellation in ECEF, seen
//!   from a local horizon of the crate's geodesy ([`crate::geodesy`]).
//! - [`layouts`] — near-field anchor rooms and the degenerate layouts of the
//!   paper's static uniqueness lemma (equal distance, cone, coplanar, minimal).
//! - [`paper`] — the paper's §V simulations (bearings and ranges with a velocity bias).
//! - [`scenario`] — named scenarios, their defaults, and the lazy
//!   [`Simulation`] iterator that produces [`SimEpoch`]s.
//!
//! ```
//! use riccati_pnt::sim::{generate_3d, ScenarioConfig};
//!
//! let cfg = ScenarioConfig { duration_s: 1.0, ..ScenarioConfig::default_for("room-static")? };
//! let epochs = generate_3d("room-static", &cfg)?;
//! assert_eq!(epochs.len(), 11); // 10 Hz, both ends included
//! let first = &epochs[0];
//! let s = &first.epoch.satellites[0];
//! let geometric_m = (first.truth.position - s.position).norm();
//! assert!((s.range_m - geometric_m - first.truth.clock_bias_m).abs() < 0.5);
//! # Ok::<(), riccati_pnt::sim::SimError>(())
//! ```

pub mod constellation;
mod error;
pub mod layouts;
pub mod paper;
pub mod rng;
pub mod scenario;

pub use constellation::WalkerConstellation;
pub use error::SimError;
pub use rng::Rng;
pub use scenario::{
    GNSS_MULTI_INTER_SYSTEM_BIASES_M, Scenario, ScenarioConfig, SimEpoch, Simulation, Truth, dimension_of, generate_2d,
    generate_3d, scenario_names, simulate_2d, simulate_3d, simulate_static,
};
