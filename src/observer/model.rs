//! What one of the paper's position models is, for the generic observer of
//! [`super::position`]: its state layout, `A(u)` and `ū(u)`, and how an epoch's measurements
//! become output rows `C` and outputs `y` (paper eqs. (model_direction3), (model_biased_multi),
//! (model_range2), (model_range3), (system-multiple-range)).
//!
//! A new model is one type implementing [`OutputModel`] (in its own file, like
//! [`super::direction`] and [`super::range`]) — naming the [`Measures`] it takes, or bringing a
//! new one — and one line in the session's model table. Every method that differs between
//! models is required: nothing here dispatches on a model's kind.

use nalgebra::SVector;

use super::engine::Dynamics;
use super::epoch::{Source, SourceEpoch};
use super::linalg::{Matrix, Vector};

/// The measurement a model needs on every source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measurement {
    /// A unit bearing from the source to the body (`direction`).
    Direction,
    /// A range |x − zᵢ| (`range`).
    Range,
}

impl Measurement {
    /// The field of a source that carries it in the JSON contract.
    pub fn field(self) -> &'static str {
        match self {
            Self::Direction => "direction",
            Self::Range => "range",
        }
    }
}

/// How a kind of measurement becomes the paper's outputs: one implementation per measurement
/// ([`super::direction::Bearings`], [`super::range::Ranges`]), shared by the models that measure
/// it (with and without a velocity bias).
pub trait Measures: Clone + std::fmt::Debug + Send + Sync + 'static {
    /// What it measures.
    const MEASUREMENT: Measurement;

    /// Append the epoch's output rows and outputs (the paper's `C` and `y`) to `rows`/`ys`;
    /// `y0_index` places the range models' `y₀` in the state. The measurements are present
    /// (the observer validated the epoch).
    fn outputs<const D: usize, const N: usize>(
        epoch: &SourceEpoch<D>,
        c: &SVector<f64, D>,
        alpha: Option<&[f64]>,
        y0_index: usize,
        rows: &mut Vec<Vector<N>>,
        ys: &mut Vec<f64>,
    );

    /// Number of outputs for `l` sources in dimension `D` (what the paper's `Q` weighs).
    fn output_count<const D: usize>(l: usize) -> usize;

    /// The reference point `c` for the first epoch's sources.
    fn reference<const D: usize>(epoch: &SourceEpoch<D>, alpha: Option<&[f64]>) -> SVector<f64, D>;

    /// Output residual of one source at estimate `x` (m).
    fn residual_m<const D: usize>(source: &Source<D>, x: &SVector<f64, D>) -> f64;
}

/// A model of the paper: state layout, `A(u)`, `ū(u)`, and what it measures.
///
/// `c` is the model's fixed reference point (range models: `Σαᵢzᵢ` of the first epoch, the
/// paper's `y₀ = ½|x|² − cᵀx`; unused by direction models).
pub trait OutputModel<const D: usize, const N: usize>: Clone + std::fmt::Debug + Send + Sync + 'static {
    /// The model's name in the JSON contract (`"direction"`, `"range_velocity_bias"`, ...).
    const NAME: &'static str;
    /// Whether the state carries the velocity bias `a` (at indices `D..2D`).
    const ESTIMATES_VELOCITY_BIAS: bool;
    /// The state size `N` for dimension `D` (checked at compile time by the observer).
    const STATE_SIZE: usize;
    /// Index of `y₀` in the state (range models; direction models have none and give 0).
    const Y0_INDEX: usize;
    /// What it measures and how that becomes outputs.
    type Measures: Measures;

    /// The state `X` for position `x` and velocity bias `a` (augmented components consistent).
    fn state(x: &SVector<f64, D>, a: &SVector<f64, D>, c: &SVector<f64, D>) -> Vector<N>;

    /// `A(t)` and `ū(t)` for the measured velocity `u`, with process weight `v`.
    fn dynamics(u: &SVector<f64, D>, c: &SVector<f64, D>, v: Matrix<N>) -> Dynamics<N>;

    /// Position read off the state.
    fn position(x: &Vector<N>) -> SVector<f64, D> {
        SVector::<f64, D>::from_fn(|j, _| x[j])
    }

    /// Velocity bias read off the state (zero for unbiased models).
    fn velocity_bias(x: &Vector<N>) -> SVector<f64, D> {
        if Self::ESTIMATES_VELOCITY_BIAS { SVector::<f64, D>::from_fn(|j, _| x[D + j]) } else { SVector::zeros() }
    }
}

/// `Π_y = I − y yᵀ` (paper Corollary "corollary2").
pub fn projection<const D: usize>(y: &SVector<f64, D>) -> nalgebra::SMatrix<f64, D, D> {
    nalgebra::SMatrix::<f64, D, D>::identity() - y * y.transpose()
}
