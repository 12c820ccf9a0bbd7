//! One epoch of measurements in core types — what the observer models consume — with the
//! limits every model holds an epoch to and the one error type of a refused epoch.
//!
//! The session layer builds these from the JSON contract after checking dimensions; the
//! simulator and the RINEX reduction build them directly. Nothing here knows JSON.
//!
//! * [`Epoch`] / [`Satellite`] — biased ranges for the clock-bias model;
//! * [`SourceEpoch`] / [`Source`] — bearings or ranges for the paper's position models;
//! * [`ModelError`] — why an epoch (or a model's set-up) was refused; indices are positions in
//!   the epoch's satellite list, fields are the JSON contract's names.

use nalgebra::SVector;

use super::engine::EngineError;
use super::tuning::TuningError;

/// Ranges beyond this are rejected as absurd (ten times the distance to the Moon).
pub const MAX_RANGE_M: f64 = 4.0e9;
/// Coordinates beyond this are rejected as absurd.
pub const MAX_COORDINATE_M: f64 = 4.0e9;
/// Velocities beyond this are rejected as absurd (m/s).
pub const MAX_SPEED_M_PER_S: f64 = 1.0e5;
/// Epoch times beyond this magnitude are rejected (s): 1e10 s is year 2286 in Unix seconds, and
/// below it a double still resolves 2 µs, so intervals between epochs stay exact enough; above
/// it (1e15: 0.125 s steps) the propagation over the interval degrades, and at 1e300 it overflows.
pub const MAX_ABS_TIME_S: f64 = 1.0e10;
/// Range rates beyond this are rejected as absurd (m/s): satellite plus receiver speeds plus a
/// free-running clock's drift stay far below it.
pub const MAX_RANGE_RATE_M_PER_S: f64 = 1.0e5;
/// Receiver clocks a session tells apart at most (one per satellite system: GPS with QZSS and
/// SBAS, GLONASS, Galileo, BeiDou, NavIC).
pub const MAX_CLOCK_GROUPS: usize = 5;

/// A source's identifier (`"G05"`, `"A3"`), shared: every copy an epoch's results make of it
/// (residuals, the fix's lists) is a reference count, not an allocation.
pub type SourceId = std::sync::Arc<str>;

/// Whether two ids are the same, compared in line: ids are a few bytes, and the duplicate check
/// compares every pair of an epoch's (66 pairs at 12 satellites), where a `memcmp` call per
/// pair cost more than the comparison.
#[inline]
pub fn same_id(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).all(|(x, y)| x == y)
}

/// One source (satellite, anchor, beacon) seen at an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Satellite<const D: usize> {
    /// Stable identifier of the source, e.g. `"G05"` or `"A3"`.
    pub id: SourceId,
    /// Source position zᵢ in the session frame (metres).
    pub position: SVector<f64, D>,
    /// Source velocity żᵢ (m/s), when known.
    pub velocity: Option<SVector<f64, D>>,
    /// Biased range ȳᵢ = |x − zᵢ| + b (metres), `b` the bias of this source's clock group.
    pub range_m: f64,
    /// 1-σ of the range (m); `None`: the session's σ_ρ.
    pub range_sigma_m: Option<f64>,
    /// Pseudorange rate (m/s) as receivers report it, `d/dt (|x − zᵢ| + b)`: the receiver
    /// clock drift included.
    pub range_rate_m_per_s: Option<f64>,
    /// 1-σ of the range rate (m/s); `None`: the estimator's default.
    pub range_rate_sigma_m_per_s: Option<f64>,
    /// The receiver clock (group) this range is biased by, `< MAX_CLOCK_GROUPS`: one per
    /// satellite system when the session tells systems apart, 0 otherwise.
    pub clock: usize,
}

impl<const D: usize> Satellite<D> {
    /// A source with a range and nothing else: the session's σ_ρ, no range rate, clock 0.
    pub fn new(
        id: impl Into<SourceId>,
        position: SVector<f64, D>,
        velocity: Option<SVector<f64, D>>,
        range_m: f64,
    ) -> Self {
        Self {
            id: id.into(),
            position,
            velocity,
            range_m,
            range_sigma_m: None,
            range_rate_m_per_s: None,
            range_rate_sigma_m_per_s: None,
            clock: 0,
        }
    }
}

/// The measurements of one epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Epoch<const D: usize> {
    /// Epoch time (seconds, any fixed origin; strictly increasing within a session).
    pub t_s: f64,
    /// Measured body velocity u (m/s), defined as the mean velocity over the
    /// interval that ends at this epoch. `None` means a static body (u = 0).
    pub velocity: Option<SVector<f64, D>>,
    /// The sources seen at this epoch (ids unique within the epoch).
    pub satellites: Vec<Satellite<D>>,
}

/// One source seen at an epoch by the paper's position models, with whichever measurements it
/// carries (the model says which one it needs).
#[derive(Clone, Debug, PartialEq)]
pub struct Source<const D: usize> {
    /// Stable id.
    pub id: SourceId,
    /// Source position zᵢ (m).
    pub position: SVector<f64, D>,
    /// Range |x − zᵢ| (m), for range models.
    pub range_m: Option<f64>,
    /// Unit vector (x − zᵢ)/|x − zᵢ| from the source to the body, for direction models.
    pub direction: Option<SVector<f64, D>>,
}

/// The measurements of one epoch for the position models.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceEpoch<const D: usize> {
    /// Time (s), strictly increasing.
    pub t_s: f64,
    /// Measured velocity `u` (possibly biased: ẋ = u + a), mean over the interval ending at
    /// the epoch; `None` means `u = 0`.
    pub velocity: Option<SVector<f64, D>>,
    /// Sources (ids unique).
    pub sources: Vec<Source<D>>,
}

/// Errors of one epoch; indices are positions in the epoch's satellite list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The epoch has no satellite.
    #[error("epoch has no satellites")]
    NoSatellites,
    /// A number in the epoch is NaN/∞ or absurd.
    #[error("satellite {index}: {field} is {problem}")]
    BadSatellite {
        /// Satellite index.
        index: usize,
        /// Field name.
        field: &'static str,
        /// What is wrong.
        problem: &'static str,
    },
    /// The epoch's time or velocity is unusable.
    #[error("{field} is {problem}")]
    BadEpoch {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        problem: &'static str,
    },
    /// Two satellites of one epoch share an id.
    #[error("satellite {index}: id {id:?} already used by satellite {first}")]
    DuplicateSatellite {
        /// Index of the second occurrence.
        index: usize,
        /// Index of the first occurrence.
        first: usize,
        /// The id.
        id: String,
    },
    /// Time must increase strictly from epoch to epoch.
    #[error("time {t_s} s does not increase past the previous epoch's {previous_t_s} s")]
    NonMonotonicTime {
        /// This epoch's time.
        t_s: f64,
        /// The previous epoch's time.
        previous_t_s: f64,
    },
    /// The paper parameterisation got a satellite set it cannot weight.
    #[error("paper tuning: {problem}")]
    PaperShape {
        /// What is wrong.
        problem: String,
    },
    /// Invalid tuning.
    #[error(transparent)]
    Tuning(#[from] TuningError),
    /// The engine refused the numbers (should not happen for validated input).
    #[error(transparent)]
    Engine(#[from] EngineError),
}

/// The checks every model makes of an epoch's time and measured velocity: `t` finite and
/// within ±[`MAX_ABS_TIME_S`] and strictly after the last epoch, `u` finite and below
/// [`MAX_SPEED_M_PER_S`].
pub(crate) fn validate_time_and_velocity<const D: usize>(
    t_s: f64,
    last_t_s: Option<f64>,
    velocity: Option<&SVector<f64, D>>,
) -> Result<(), ModelError> {
    if !t_s.is_finite() {
        return Err(ModelError::BadEpoch { field: "t", problem: "not a finite number" });
    }
    if t_s.abs() > MAX_ABS_TIME_S {
        return Err(ModelError::BadEpoch { field: "t", problem: "absurd (beyond ±1e10 s)" });
    }
    if let Some(previous_t_s) = last_t_s
        && t_s <= previous_t_s
    {
        return Err(ModelError::NonMonotonicTime { t_s, previous_t_s });
    }
    if let Some(u) = velocity {
        if !u.iter().all(|v| v.is_finite()) {
            return Err(ModelError::BadEpoch { field: "velocity", problem: "not finite" });
        }
        if u.norm() > MAX_SPEED_M_PER_S {
            return Err(ModelError::BadEpoch { field: "velocity", problem: "absurd (faster than 100 km/s)" });
        }
    }
    Ok(())
}
