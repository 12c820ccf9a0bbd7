//! Estimates out: [`Fix`] — position, clock, their 1-σ, residuals — and everything it
//! carries besides: [`Diagnostics`] (conditioning of `P`, DOPs, the uniqueness report, the
//! second stage, excitation), geodetic coordinates, the error to a reference point, NMEA.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

/// The static uniqueness report (paper Lemma "proposition", item 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Uniqueness {
    /// `insufficient` / `coplanar` / `ambiguous` / `unique`.
    pub verdict: String,
    /// ‖G w* − Δd‖ (m).
    pub margin: f64,
    /// Numerical rank of G.
    pub rank: usize,
    /// Singular values of G (m), descending.
    pub singular_values: Vec<f64>,
    /// The least-squares minimiser w*.
    pub minimiser: Vec<f64>,
    /// Smallest singular value of the scaled static observability matrix M, relative to its largest.
    pub observability_sigma_min: f64,
    /// Whether the M cross-check agrees with the verdict.
    pub criteria_agree: bool,
    /// Relative tolerance used.
    pub tolerance: f64,
    /// Number of satellites.
    pub satellites: usize,
    /// Receiver clocks (satellite systems) the test used: those seen by two satellites or more.
    #[serde(default = "one_clock")]
    pub clock_groups: usize,
    /// Satellites whose system no other satellite shares: their range fixes only their own
    /// clock and says nothing about the position.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unused_satellites: usize,
    /// In a fix: the `t` of the epoch whose geometry the test was run on — the fix's own, or an
    /// earlier one when the geometry has not moved since (`session::fix::UNIQUENESS_RECOMPUTE_FRACTION`).
    /// Absent from `POST /v1/uniqueness`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub computed_t: Option<f64>,
}

fn one_clock() -> usize {
    1
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Dilutions of precision.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dop {
    /// Geometric.
    pub gdop: f64,
    /// Position.
    pub pdop: f64,
    /// Time (clock).
    pub tdop: f64,
    /// Horizontal (Earth-fixed frame only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hdop: Option<f64>,
    /// Vertical (Earth-fixed frame only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vdop: Option<f64>,
}

/// Per-fix diagnostics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Smallest eigenvalue of P (model coordinates).
    pub p_eigen_min: f64,
    /// Largest eigenvalue of P.
    pub p_eigen_max: f64,
    /// p_eigen_max / p_eigen_min.
    pub p_condition: f64,
    /// Exponential-rate lower bound v_m / p_M (1/s), from eq. (dV) (docs/design.md §4).
    pub rate_bound: f64,
    /// RMS of the innovations (m).
    pub innovation_rms: f64,
    /// Length scale L of the model coordinates (m).
    pub scale: f64,
    /// DOPs at the estimate (absent with fewer than n + 1 satellites).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dop: Option<Dop>,
    /// Uniqueness report at the estimate (absent on epochs skipped by the cadence).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uniqueness: Option<Uniqueness>,
    /// The second stage (absent when the session has none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refinement: Option<RefinementDiagnostics>,
    /// The paper's persistent-excitation condition of the model and the Riccati
    /// observability Grammian over the last window, with the uniform-observability verdict.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub excitation: Option<Excitation>,
}

/// Persistent excitation and observability over the last window (paper §III–§IV lemmas).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Excitation {
    /// Which condition: `directions` (λmin of (1/δ)∫ΣΠ_y), `velocity` (of ZDᵀDZᵀ + (1/δ)∫uuᵀ),
    /// `acceleration` (of ZDᵀDZᵀ + (1/δ)∫u̇u̇ᵀ), `c1_c2` (clock bias: C1 and C2).
    pub condition: String,
    /// Window δ (s).
    pub window_s: f64,
    /// Whether a whole window of data has been seen (before that the verdict is provisional).
    pub window_complete: bool,
    /// Smallest eigenvalue of the windowed p.e. matrix.
    pub pe_lambda_min: f64,
    /// Largest eigenvalue of the windowed p.e. matrix.
    pub pe_lambda_max: f64,
    /// C2: largest |dȳ/dt| over the window (m/s; clock bias only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate_max: Option<f64>,
    /// Smallest eigenvalue of the windowed Riccati observability Grammian (model coordinates).
    pub grammian_lambda_min: f64,
    /// Largest eigenvalue of the windowed Riccati observability Grammian.
    pub grammian_lambda_max: f64,
    /// False: the run is not uniformly observable over the window (a structural null
    /// direction: the estimate may not converge whatever the tuning).
    pub uniformly_observable: bool,
}

/// The second stage's state at a fix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefinementDiagnostics {
    /// Whether the second stage produced this fix.
    pub engaged: bool,
    /// Normalised innovation squared of the epoch (χ² with l dof; absent at engagement).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nis: Option<f64>,
    /// The χ² gate `nis` was tested against.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nis_gate: Option<f64>,
    /// Whether the epoch was applied by the second stage (false: a strike).
    pub applied: bool,
    /// Distance between the two stages' positions (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disagreement_m: Option<f64>,
    /// Resets by the supervisor so far.
    pub resets: u64,
    /// Clock re-acquisitions (common-mode range jumps, e.g. 1 ms clock steps) so far.
    pub clock_reacquisitions: u64,
    /// Satellite-epochs excluded as faulty so far.
    pub exclusions: u64,
    /// The first stage's (Riccati observer's) position (m).
    pub riccati_position: super::Components,
    /// The first stage's clock bias (m).
    pub riccati_clock_bias: f64,
    /// Receiver clock steps the first stage took out so far.
    #[serde(default)]
    pub riccati_clock_steps: u64,
    /// Probability of the static mode (`dynamics: auto`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub static_probability: Option<f64>,
}

/// Which stage produced a fix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The Riccati observer (paper).
    Riccati,
    /// The supervised second stage.
    Refined,
}

/// Per-satellite innovation and residual.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// Satellite id (shared with the epoch's other lists: a reference count, not a copy).
    pub id: Arc<str>,
    /// ȳ − (|x̂⁻ − z| + b̂⁻) before the epoch (m); `range` models: ȳ − |x̂⁻ − z|; direction
    /// models: the distance from x̂⁻ to the measured bearing line, |Π_y (x̂⁻ − z)|.
    pub innovation: f64,
    /// ȳ − (|x̂ − z| + b̂) after (m).
    pub residual: f64,
    /// `residual` over the range's σ (the satellite's `sigma`, or the session's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standardised: Option<f64>,
    /// Post-fit range-rate residual (m/s), for a satellite that carries a `range_rate`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate_residual: Option<f64>,
    /// Azimuth of the satellite from the fix (deg, clockwise from north, [0, 360), to 0.001°;
    /// Earth-fixed frame only): for sky plots.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_deg: Option<f64>,
    /// Elevation of the satellite above the fix's horizon (deg, WGS-84 normal, to 0.001°;
    /// Earth-fixed frame only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f64>,
}

/// 1-σ figures read off P.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sigma {
    /// Per axis (m).
    pub position: super::Components,
    /// Clock bias (m).
    pub clock_bias: f64,
    /// Clock drift (m/s; second stage only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_drift: Option<f64>,
    /// Velocity per axis (m/s; second stage only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
}

/// How much a fix can be trusted, in one word.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// The second stage applied the epoch, with enough pseudoranges for a snapshot.
    Refined,
    /// The second stage applied the epoch with fewer pseudoranges than unknowns: the position
    /// leans on the motion model (σ says how much).
    Coasting,
    /// The epoch was not applied (a strike): the fix is the prediction, its σ grown.
    Predicted,
    /// The Riccati observer's fix (the second stage not engaged, or off).
    Riccati,
}

/// An inter-system bias: a system's clock against the reference system's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InterSystemBias {
    /// `b_system − b_reference` (m).
    pub bias: f64,
    /// 1-σ (m).
    pub sigma: f64,
}

/// Geodetic position (Earth-fixed frame only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    /// Latitude (deg, WGS-84).
    pub latitude_deg: f64,
    /// Longitude (deg).
    pub longitude_deg: f64,
    /// Ellipsoidal height (m).
    pub height_m: f64,
    /// EGM96 geoid undulation N at the fix (m of the geoid above the ellipsoid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geoid_undulation_m: Option<f64>,
    /// Height above mean sea level (EGM96), `height_m − geoid_undulation_m` (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_msl_m: Option<f64>,
}

/// Offset of a fix from the session's reference point (`output.reference_position`), in
/// the east-north-up frame at the reference point (WGS-84 normal).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnuError {
    /// East (m).
    pub east: f64,
    /// North (m).
    pub north: f64,
    /// Up (m).
    pub up: f64,
    /// Horizontal distance, √(east² + north²) (m).
    pub horizontal: f64,
    /// Straight-line distance to the reference point (m).
    pub distance: f64,
}

/// One fix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    /// Epoch time (s).
    pub t: f64,
    /// Position (m).
    pub position: super::Components,
    /// Clock bias (m); 0 for the models without a clock (directions, ranges).
    pub clock_bias: f64,
    /// Velocity-bias estimate â (m/s), for the `*_velocity_bias` models.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<super::Components>,
    /// Clock drift (m/s), when the second stage produced the fix.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_drift: Option<f64>,
    /// Velocity (m/s), when the second stage produced the fix.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
    /// Inter-system biases against the reference system (the one `clock_bias` is of: GPS when
    /// present), by system letter, when ranges of several systems were seen.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub inter_system_biases: std::collections::BTreeMap<String, InterSystemBias>,
    /// Which stage produced the fix.
    pub stage: Stage,
    /// How much it can be trusted.
    pub quality: Quality,
    /// Whether the epoch's measurements were applied (false: the fix is a prediction).
    pub applied: bool,
    /// Position covariance (m², rows), when the second stage produced the fix.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covariance: Option<Vec<super::Components>>,
    /// Ids of the satellites used.
    pub satellites_used: Vec<Arc<str>>,
    /// Ids of the satellites excluded as faulty at this epoch (innovation/χ² gate of the
    /// second stage; `docs/refinement.md`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub satellites_excluded: Vec<Arc<str>>,
    /// Innovations and residuals.
    pub residuals: Vec<Residual>,
    /// 1-σ figures.
    pub sigma: Sigma,
    /// Geodetic position (Earth-fixed frame only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geodetic: Option<Geodetic>,
    /// East/north/up offset from the session's reference point (`output.reference_position`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enu_error: Option<EnuError>,
    /// NMEA 0183 sentences of this fix, GGA, RMC then GSA (one per system and per 12
    /// satellites), each `$…*hh` without its CR LF (`output.nmea`; `gnss::output`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nmea: Option<Vec<String>>,
    /// Diagnostics.
    pub diagnostics: Diagnostics,
}
