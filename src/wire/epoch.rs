//! Measurements in: [`Epoch`] (one epoch's sources), [`Batch`] (the body of
//! `POST .../measurements` and of a WebSocket message) and the simulation [`Truth`] that
//! synthetic epochs carry. Vectors are plain lists here; their lengths are checked against the
//! session's dimension when the session converts them (`session::convert`).

use serde::{Deserialize, Serialize};

/// One source seen at an epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Satellite {
    /// Stable id, e.g. `"G05"`.
    pub id: std::sync::Arc<str>,
    /// Source position (metres, session frame).
    pub position: super::Components,
    /// Source velocity (m/s), optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
    /// Range (metres): biased for `clock_bias`, geometric for `range` models; required by them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// Unit vector from the source to the body, for the direction models (required by them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<super::Components>,
    /// 1-σ of `range` (m); absent: the session's `range_sigma_m`. Residuals are standardised
    /// with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Pseudorange rate (m/s) as receivers report it (Doppler): `d/dt` of `range`, the receiver
    /// clock drift included. Used with the source's `velocity` (absent: a fixed source in a
    /// local frame; in an Earth-fixed frame the rate is then ignored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate: Option<f64>,
    /// 1-σ of `range_rate` (m/s); absent: 0.1 m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate_sigma: Option<f64>,
    /// Satellite system letter (`G` GPS, `R` GLONASS, `E` Galileo, `C` BeiDou, `J` QZSS,
    /// `I` NavIC, `S` SBAS): which receiver clock the range is biased by. Absent: the id's first
    /// letter when the id is a GNSS one (`G05`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system: Option<String>,
}

/// Truth attached to simulated epochs (ignored by the observer; used by tests and tools).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// True position (m).
    pub position: Vec<f64>,
    /// True velocity (m/s).
    pub velocity: Vec<f64>,
    /// True clock bias (m).
    pub clock_bias: f64,
    /// True clock drift (m/s).
    pub clock_drift: f64,
    /// True velocity bias `a` (m/s; paper scenarios), with `velocity` the true ẋ = u + a.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<Vec<f64>>,
}

/// One epoch of measurements.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Epoch {
    /// Time (s).
    pub t: f64,
    /// Measured body velocity over the interval ending at this epoch (m/s); absent = static.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
    /// Sources.
    pub satellites: Vec<Satellite>,
    /// Simulation truth, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
}

/// A measurement batch (`POST .../measurements`, WebSocket message).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Batch {
    /// Epochs in time order.
    pub epochs: Vec<Epoch>,
    /// Makes a retried batch return the original reply instead of applying twice (the
    /// WebSocket's way; over HTTP the `Idempotency-Key` header, or this field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub idempotency_key: Option<String>,
}
