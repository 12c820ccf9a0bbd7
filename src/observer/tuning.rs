//! Observer tuning in the two languages users speak: the paper's raw `k, P(0), Q, V` in the
//! model's own coordinates, and physical units (range noise in metres, random walks in m²/s).
//!
//! The physical → `Q`, `V`, `P(0)` mapping is each model's job (see
//! [`super::clock_bias`]); this file only holds the validated numbers.

use super::linalg::Matrix;
use crate::persist::{persist_enum, persist_struct};

/// Errors in a tuning, each naming the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TuningError {
    /// A value is NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// Field name, e.g. `"range_sigma_m"`.
        field: &'static str,
    },
    /// A value is out of its allowed range.
    #[error("{field} = {value} is out of range: {requirement}")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is required, in words.
        requirement: &'static str,
    },
    /// A matrix has the wrong shape.
    #[error("{field} must be a scalar, a list of {expected} diagonal entries, or a {expected}×{expected} matrix")]
    WrongShape {
        /// Field name.
        field: &'static str,
        /// Required size.
        expected: usize,
    },
    /// A matrix that must be positive (semi-)definite is not.
    #[error("{field} is not symmetric positive {kind}definite")]
    NotPositive {
        /// Field name.
        field: &'static str,
        /// `""` or `"semi-"`.
        kind: &'static str,
    },
}

/// A matrix given as `s·I`, a diagonal, or in full (row-major), as in the JSON contract.
#[derive(Clone, Debug, PartialEq)]
pub enum MatrixSpec {
    /// `s · I`.
    Scalar(f64),
    /// `diag(d)`.
    Diagonal(Vec<f64>),
    /// Full matrix, rows.
    Full(Vec<Vec<f64>>),
}

impl MatrixSpec {
    /// Entry `(i, j)` of the `size × size` matrix this spec denotes; `None` on shape mismatch.
    pub fn entry(&self, size: usize, i: usize, j: usize) -> Option<f64> {
        match self {
            Self::Scalar(s) => Some(if i == j { *s } else { 0.0 }),
            Self::Diagonal(d) if d.len() == size => Some(if i == j { d[i] } else { 0.0 }),
            Self::Full(rows) if rows.len() == size && rows.iter().all(|r| r.len() == size) => Some(rows[i][j]),
            _ => None,
        }
    }

    /// Check shape, finiteness, symmetry and (semi-)definiteness for a `size × size` use.
    pub fn validate(&self, field: &'static str, size: usize, semi: bool) -> Result<(), TuningError> {
        let values: Vec<f64> = match self {
            Self::Scalar(s) => vec![*s],
            Self::Diagonal(d) => d.clone(),
            Self::Full(rows) => rows.iter().flatten().copied().collect(),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(TuningError::NonFinite { field });
        }
        if self.entry(size, 0, 0).is_none() {
            return Err(TuningError::WrongShape { field, expected: size });
        }
        let m = nalgebra::DMatrix::from_fn(size, size, |i, j| self.entry(size, i, j).unwrap_or(0.0));
        let asymmetry = (&m - m.transpose()).amax();
        let kind = if semi { "semi-" } else { "" };
        if asymmetry > 1e-12 * m.amax().max(f64::MIN_POSITIVE) {
            return Err(TuningError::NotPositive { field, kind });
        }
        let eigen = m.symmetric_eigenvalues();
        let min = eigen.min();
        let scale = eigen.amax().max(f64::MIN_POSITIVE);
        let ok = if semi { min >= -1e-12 * scale } else { min > 0.0 };
        if ok { Ok(()) } else { Err(TuningError::NotPositive { field, kind }) }
    }

    /// The fixed-size matrix (shape already validated).
    pub fn to_matrix<const N: usize>(&self) -> Matrix<N> {
        Matrix::<N>::from_fn(|i, j| self.entry(N, i, j).unwrap_or(0.0))
    }
}

/// The paper's raw tuning, in the paper's coordinates (paper §V uses `k = 1`, `P(0) = 100 I`,
/// `Q = 1.5 I`, `V = 0.01 diag(..) + 0.001 I`).
#[derive(Clone, Debug, PartialEq)]
pub struct PaperTuning {
    /// Gain factor `k ≥ 0.5` (eq. (riccati-gain)).
    pub k: f64,
    /// `P(0)`, `N × N`, positive definite.
    pub p0: MatrixSpec,
    /// `Q`, one row/column per output (`l + 1` for the clock-bias model), positive definite.
    pub q: MatrixSpec,
    /// `V`, `N × N`, positive semi-definite.
    pub v: MatrixSpec,
    /// Output weights α (Σα = 1); `None` = uniform.
    pub alpha: Option<Vec<f64>>,
}

/// How an epoch's measurement enters the continuous-time observer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// The paper's continuous-time observer with the epoch's data held over the interval
    /// that ends at the epoch (zero-order hold).
    Hold,
    /// Propagate with `A` and `V` only between epochs, apply each epoch's data at its own
    /// instant (the `dt → 0` limit of a hold with the same information).
    ContinuousDiscrete,
}

/// Physical tuning of the clock-bias model. All fields in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalTuning {
    /// Standard deviation of one pseudorange (metres).
    pub range_sigma_m: f64,
    /// Random walk of the position per axis (m²/s): 0 for a receiver known to be static.
    pub position_random_walk_m2_per_s: f64,
    /// Random walk of the clock bias (m²/s).
    pub clock_random_walk_m2_per_s: f64,
    /// 1-σ uncertainty of the initial position per axis (metres).
    pub initial_position_sigma_m: f64,
    /// 1-σ uncertainty of the initial clock bias (metres).
    pub initial_clock_sigma_m: f64,
    /// Hold or continuous–discrete.
    pub form: Form,
    /// Remove the O(σ²) errors-in-variables bias of the exact linearisation (the noisy range
    /// sits in the row as well as in the output) by subtracting its expectation from `h`.
    /// Right when `range_sigma_m` is the data's actual white-noise level: it takes a static
    /// near-field receiver at σ = 5 cm from a 15 cm bias to its noise; wrong when σ is a
    /// catch-all for model error (a drifting clock): off by default. Only the first stage
    /// (the Riccati observer) has this bias; the second stage does not.
    pub bias_compensation: bool,
}

impl PhysicalTuning {
    /// Defaults for an unknown receiver: GNSS code ranges (σ 2 m), a receiver that may move
    /// slowly, a clock that may drift fast (a free-running oscillator moves b by hundreds of
    /// m/s: the random walk lets b follow it epoch by epoch), a cold start anywhere on Earth.
    /// The continuous–discrete form is the default because holding an epoch's ranges over the
    /// interval before it biases a moving receiver by an error first-order in the spacing
    /// (8.8 m at 20 m/s and 1 Hz on the `gps-moving` scenario); with the epoch's mean velocity
    /// the continuous–discrete propagation is exact.
    pub const DEFAULT: Self = Self {
        range_sigma_m: 2.0,
        position_random_walk_m2_per_s: 0.01,
        clock_random_walk_m2_per_s: 1.0e6,
        initial_position_sigma_m: 1.0e7,
        initial_clock_sigma_m: 1.0e6,
        form: Form::ContinuousDiscrete,
        bias_compensation: false,
    };

    /// Check every field.
    pub fn validate(&self) -> Result<(), TuningError> {
        let positive = [
            ("range_sigma_m", self.range_sigma_m),
            ("initial_position_sigma_m", self.initial_position_sigma_m),
            ("initial_clock_sigma_m", self.initial_clock_sigma_m),
        ];
        let non_negative = [
            ("position_random_walk_m2_per_s", self.position_random_walk_m2_per_s),
            ("clock_random_walk_m2_per_s", self.clock_random_walk_m2_per_s),
        ];
        for (field, value) in positive {
            if !value.is_finite() {
                return Err(TuningError::NonFinite { field });
            }
            if value <= 0.0 {
                return Err(TuningError::OutOfRange { field, value, requirement: "must be > 0" });
            }
        }
        for (field, value) in non_negative {
            if !value.is_finite() {
                return Err(TuningError::NonFinite { field });
            }
            if value < 0.0 {
                return Err(TuningError::OutOfRange { field, value, requirement: "must be ≥ 0" });
            }
        }
        Ok(())
    }
}

impl PaperTuning {
    /// Check `k`, `P(0)` and `V` for state dimension `n_state` (Q is checked per epoch, its
    /// size depends on the number of satellites).
    pub fn validate(&self, n_state: usize) -> Result<(), TuningError> {
        if !self.k.is_finite() {
            return Err(TuningError::NonFinite { field: "k" });
        }
        if self.k < 0.5 {
            return Err(TuningError::OutOfRange {
                field: "k",
                value: self.k,
                requirement: "must be ≥ 0.5 (paper eq. (riccati-gain))",
            });
        }
        self.p0.validate("p0", n_state, false)?;
        self.v.validate("v", n_state, true)?;
        if let MatrixSpec::Scalar(q) = self.q {
            if !q.is_finite() {
                return Err(TuningError::NonFinite { field: "q" });
            }
            if q <= 0.0 {
                return Err(TuningError::OutOfRange { field: "q", value: q, requirement: "must be > 0" });
            }
        }
        if let Some(alpha) = &self.alpha {
            if alpha.iter().any(|a| !a.is_finite()) {
                return Err(TuningError::NonFinite { field: "alpha" });
            }
            let sum: f64 = alpha.iter().sum();
            if (sum - 1.0).abs() > 1e-9 {
                return Err(TuningError::OutOfRange {
                    field: "alpha",
                    value: sum,
                    requirement: "weights must sum to 1",
                });
            }
        }
        Ok(())
    }
}

// Snapshots (`crate::persist`): a session's tuning is part of its observer's state.
persist_enum!([] MatrixSpec { 0 => Scalar(value: f64), 1 => Diagonal(values: Vec<f64>), 2 => Full(rows: Vec<Vec<f64>>) });
persist_struct!([] PaperTuning { k, p0, q, v, alpha });
persist_enum!([] Form { 0 => Hold, 1 => ContinuousDiscrete });
persist_struct!([] PhysicalTuning {
    range_sigma_m, position_random_walk_m2_per_s, clock_random_walk_m2_per_s, initial_position_sigma_m,
    initial_clock_sigma_m, form, bias_compensation,
});
