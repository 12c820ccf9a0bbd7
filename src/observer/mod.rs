//! The Riccati observer: one generic engine and the models that feed it.
//!
//! * [`clock_bias`] — the biased-range (GNSS pseudorange) model, paper §IV;
//! * [`direction`], [`range`] — the paper's bearing and range models (§III, §IV): each an
//!   [`model::OutputModel`], run by [`position`]'s generic observer;
//! * [`engine`] — the continuous-time observer and CRE (paper §II.B), exact over hold intervals;
//! * [`epoch`] — the measurements of one epoch in core types, the limits every model holds
//!   them to, and [`ModelError`];
//! * [`model`] — what a position model is (state layout, dynamics, outputs);
//! * [`kinematic`] — the second stage's filter: motion, clocks and drift as states, Doppler;
//! * [`refine`] — the supervised second stage on the original model (locally optimal): an
//!   interacting multiple model of [`kinematic`] filters, gated and supervised;
//! * [`supervised`] — first and second stage together, the default estimator;
//! * [`reference`] — an independent adaptive integration of the same ODE, for validation;
//! * [`tuning`] — the paper's raw tuning and the physical one.
pub mod clock_bias;
pub mod direction;
pub mod engine;
pub mod epoch;
pub mod kinematic;
pub mod linalg;
pub mod model;
pub mod position;
pub mod range;
pub mod reference;
pub mod refine;
pub mod supervised;
pub mod tuning;

pub use clock_bias::{ClockBias2, ClockBias3, ClockBiasFix, ClockBiasObserver, InitialEstimate, Parameterisation};
pub use engine::{Dynamics, EngineError, Information, IntervalMap, RiccatiEngine};
pub use epoch::{Epoch, ModelError, Satellite, Source, SourceEpoch};
pub use tuning::{Form, MatrixSpec, PaperTuning, PhysicalTuning, TuningError};
