//! The JSON contract (`api/`), shared by the CLI and the server: the only module that
//! derives serde. Decoding reports the exact place of a problem (`epochs[17].satellites[3].range`);
//! conversion to core types checks dimensions by hand.
//!
//! Objects: [`Epoch`] (measurements in), [`SessionConfig`] (observer set-up), [`Fix`]
//! (estimate and diagnostics out), [`CheckQuery`] (stateless uniqueness test), [`ErrorBody`];
//! the service's envelopes around them (session created, fix pages, WebSocket messages) in
//! [`service`].

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::observer::{self, MatrixSpec};

pub mod service;

/// A decoding or validation problem, with the path of the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FieldError {
    /// JSON path, e.g. `epochs[3].satellites[1].position`.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

impl FieldError {
    /// A problem at `path`.
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self { path: path.into(), message: message.into() }
    }

    /// Prefix the path (`satellites[1].range` → `epochs[3].satellites[1].range`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.path = if self.path.is_empty() {
            prefix.to_string()
        } else if self.path.starts_with('[') {
            format!("{prefix}{}", self.path)
        } else {
            format!("{prefix}.{}", self.path)
        };
        self
    }
}

/// Decode `T` from JSON text, reporting the path of the first problem.
pub fn decode<T: for<'de> Deserialize<'de>>(text: &str) -> Result<T, FieldError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        FieldError::new(path, clean_message(&e.into_inner().to_string()))
    })?;
    de.end().map_err(|e| FieldError::new("", clean_message(&e.to_string())))?;
    Ok(value)
}

/// serde_json's messages end with " at line 1 column 42"; the path says where already.
fn clean_message(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// Epochs

/// One source seen at an epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Satellite {
    /// Stable id, e.g. `"G05"`.
    pub id: String,
    /// Source position (metres, session frame).
    pub position: Vec<f64>,
    /// Source velocity (m/s), optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
    /// Range (metres): biased for `clock_bias`, geometric for `range` models; required by them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// Unit vector from the source to the body, for the direction models (required by them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Vec<f64>>,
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
    pub velocity: Option<Vec<f64>>,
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
}

fn vector<const D: usize>(values: &[f64], path: &str) -> Result<SVector<f64, D>, FieldError> {
    if values.len() != D {
        return Err(FieldError::new(path, format!("expected {D} components, got {}", values.len())));
    }
    Ok(SVector::<f64, D>::from_column_slice(values))
}

impl Epoch {
    /// Convert to the core epoch of dimension `D`, checking every vector's length.
    pub fn to_core<const D: usize>(&self) -> Result<observer::Epoch<D>, FieldError> {
        let velocity = self.velocity.as_deref().map(|v| vector::<D>(v, "velocity")).transpose()?;
        let satellites = self
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let at = |field: &str| format!("satellites[{i}].{field}");
                Ok(observer::Satellite {
                    id: s.id.clone(),
                    position: vector::<D>(&s.position, &at("position"))?,
                    velocity: s.velocity.as_deref().map(|v| vector::<D>(v, &at("velocity"))).transpose()?,
                    range_m: s.range.ok_or_else(|| {
                        FieldError::new(at("range"), "missing: the clock_bias model needs a range per satellite")
                    })?,
                })
            })
            .collect::<Result<Vec<_>, FieldError>>()?;
        Ok(observer::Epoch { t_s: self.t, velocity, satellites })
    }

    /// From a core epoch (simulation output), with optional truth.
    pub fn from_core<const D: usize>(epoch: &observer::Epoch<D>, truth: Option<Truth>) -> Self {
        Self {
            t: epoch.t_s,
            velocity: epoch.velocity.map(|v| v.as_slice().to_vec()),
            satellites: epoch
                .satellites
                .iter()
                .map(|s| Satellite {
                    id: s.id.clone(),
                    position: s.position.as_slice().to_vec(),
                    velocity: s.velocity.map(|v| v.as_slice().to_vec()),
                    range: Some(s.range_m),
                    direction: None,
                })
                .collect(),
            truth,
        }
    }

    /// Convert to the position models' epoch of dimension `D` (sources with whichever of
    /// `range` and `direction` they carry; the model says which one it needs).
    pub fn to_sources<const D: usize>(&self) -> Result<observer::position::SourceEpoch<D>, FieldError> {
        let velocity = self.velocity.as_deref().map(|v| vector::<D>(v, "velocity")).transpose()?;
        let sources = self
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let at = |field: &str| format!("satellites[{i}].{field}");
                Ok(observer::position::Source {
                    id: s.id.clone(),
                    position: vector::<D>(&s.position, &at("position"))?,
                    range_m: s.range,
                    direction: s.direction.as_deref().map(|v| vector::<D>(v, &at("direction"))).transpose()?,
                })
            })
            .collect::<Result<Vec<_>, FieldError>>()?;
        Ok(observer::position::SourceEpoch { t_s: self.t, velocity, sources })
    }

    /// From a position models' epoch (paper simulations), with optional truth.
    pub fn from_sources<const D: usize>(epoch: &observer::position::SourceEpoch<D>, truth: Option<Truth>) -> Self {
        Self {
            t: epoch.t_s,
            velocity: epoch.velocity.map(|v| v.as_slice().to_vec()),
            satellites: epoch
                .sources
                .iter()
                .map(|s| Satellite {
                    id: s.id.clone(),
                    position: s.position.as_slice().to_vec(),
                    velocity: None,
                    range: s.range_m,
                    direction: s.direction.map(|v| v.as_slice().to_vec()),
                })
                .collect(),
            truth,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Sessions

/// Which of the paper's models a session runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// Biased ranges ȳᵢ = |x − zᵢ| + b (paper §IV, "Biased range measurements").
    ClockBias,
    /// Bearings yᵢ = (x − zᵢ)/|x − zᵢ|, measured velocity unbiased (paper §III.A, §III.C).
    Direction,
    /// Bearings with a constant velocity bias estimated (paper §III.B, §III.C).
    DirectionVelocityBias,
    /// Ranges |x − zᵢ|, measured velocity unbiased (paper §IV.A, §IV.C.1).
    Range,
    /// Ranges with a constant velocity bias estimated (paper §IV.B, §IV.C.2).
    RangeVelocityBias,
}

/// The frame positions are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// Decide at the first epoch: Earth-fixed when 3-D and every source is beyond 1e7 m of the
    /// origin (satellite orbits), local otherwise.
    #[default]
    Auto,
    /// Earth-centred, Earth-fixed (WGS-84): enables HDOP/VDOP and geodetic output.
    Ecef,
    /// Any local Cartesian frame.
    Local,
}

/// A matrix in the JSON contract: a scalar times identity, a diagonal list, or rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MatrixValue {
    /// `s · I`.
    Scalar(f64),
    /// Diagonal.
    Diagonal(Vec<f64>),
    /// Full matrix, rows.
    Full(Vec<Vec<f64>>),
}

impl MatrixValue {
    /// The core spec.
    pub fn to_spec(&self) -> MatrixSpec {
        match self {
            Self::Scalar(s) => MatrixSpec::Scalar(*s),
            Self::Diagonal(d) => MatrixSpec::Diagonal(d.clone()),
            Self::Full(r) => MatrixSpec::Full(r.clone()),
        }
    }
}

/// The paper's raw tuning (`"tuning": {"paper": {...}}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTuning {
    /// Gain factor k ≥ 0.5 (default 1).
    #[serde(default = "one")]
    pub k: f64,
    /// P(0).
    pub p0: MatrixValue,
    /// Q (per output; l + 1 outputs for the clock-bias model).
    pub q: MatrixValue,
    /// V.
    pub v: MatrixValue,
    /// Output weights α (default uniform).
    #[serde(default)]
    pub alpha: Option<Vec<f64>>,
}

fn one() -> f64 {
    1.0
}

/// How measurements enter (physical tuning).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    /// The paper's continuous-time observer, data held over the interval ending at the epoch.
    Hold,
    /// Propagate between epochs, apply each epoch at its own time (default).
    #[default]
    ContinuousDiscrete,
}

/// Physical tuning; every field optional (defaults in `api/openapi.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PhysicalTuning {
    /// Pseudorange standard deviation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_sigma_m: Option<f64>,
    /// Position random walk per axis (m²/s); 0 for a static receiver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_random_walk_m2_per_s: Option<f64>,
    /// Clock-bias random walk (m²/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_random_walk_m2_per_s: Option<f64>,
    /// Initial position uncertainty per axis (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_position_sigma_m: Option<f64>,
    /// Initial clock-bias uncertainty (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_clock_sigma_m: Option<f64>,
    /// Continuous–discrete (default) or hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub form: Option<Form>,
    /// Errors-in-variables bias compensation of the first stage (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_compensation: Option<bool>,
}

impl PhysicalTuning {
    /// Fill defaults.
    pub fn to_core(&self) -> observer::PhysicalTuning {
        let d = observer::PhysicalTuning::DEFAULT;
        observer::PhysicalTuning {
            range_sigma_m: self.range_sigma_m.unwrap_or(d.range_sigma_m),
            position_random_walk_m2_per_s: self
                .position_random_walk_m2_per_s
                .unwrap_or(d.position_random_walk_m2_per_s),
            clock_random_walk_m2_per_s: self.clock_random_walk_m2_per_s.unwrap_or(d.clock_random_walk_m2_per_s),
            initial_position_sigma_m: self.initial_position_sigma_m.unwrap_or(d.initial_position_sigma_m),
            initial_clock_sigma_m: self.initial_clock_sigma_m.unwrap_or(d.initial_clock_sigma_m),
            form: match self.form.unwrap_or_default() {
                Form::Hold => observer::Form::Hold,
                Form::ContinuousDiscrete => observer::Form::ContinuousDiscrete,
            },
            bias_compensation: self.bias_compensation.unwrap_or(d.bias_compensation),
        }
    }
}

/// `"tuning"`: `{"paper": {...}}` or the physical fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Tuning {
    /// The paper's raw parameterisation.
    Paper {
        /// The raw tuning.
        paper: PaperTuning,
    },
    /// Physical units.
    Physical(PhysicalTuning),
}

/// Initial estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// Initial position (m); default the origin (the Earth's centre in ECEF: a cold start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Vec<f64>>,
    /// Initial clock bias (m); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_bias: Option<f64>,
    /// Initial velocity-bias estimate â(0) (m/s) for the `*_velocity_bias` models; default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<Vec<f64>>,
}

/// Diagnostics settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DiagnosticsConfig {
    /// Run the uniqueness test every this many epochs (default 1 = every epoch; 0 = never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniqueness_every: Option<u32>,
    /// Relative tolerance of the uniqueness test.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniqueness_tolerance: Option<f64>,
    /// Window δ of the persistent-excitation diagnostics (s; default 10). The position models
    /// always report `diagnostics.excitation`; the clock-bias model reports it (C1, C2) when
    /// this is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub excitation_window_s: Option<f64>,
}

/// The second stage (`"refinement"` of a session): a locally optimal filter on `(x, b, d)`
/// supervised by the Riccati observer (`docs/refinement.md`). Every field optional.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Refinement {
    /// On (default with physical tuning) or off (default with the paper's tuning: the pure
    /// observer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Clock-bias random walk of the second stage, white frequency noise (m²/s; default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_random_walk_m2_per_s: Option<f64>,
    /// Clock-drift random walk (m²/s³; default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift_random_walk_m2_per_s3: Option<f64>,
    /// Prior σ of the drift when the stage engages (m/s; default 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_drift_sigma_m_per_s: Option<f64>,
    /// Disagreement gate between the stages in combined 1-σ (default 6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate_sigmas: Option<f64>,
    /// Disagreement never counted below this distance (m; default max(100, 50 σ_ρ)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disagreement_floor_m: Option<f64>,
}

/// What a fix carries besides the estimate (`"output"` of a session). Both settings need an
/// Earth-fixed frame: the clock-bias model in 3-D with `frame` `ecef` or `auto` (under `auto`
/// an epoch whose sources make the frame local is refused, at `epochs[i].satellites`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// A reference point, ECEF (m): every fix then carries `enu_error`, its east/north/up
    /// offset from this point in the local frame at the point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_position: Option<Vec<f64>>,
    /// Attach NMEA 0183 GGA, RMC and GSA sentences to every fix (`nmea`; default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nmea: Option<bool>,
}

/// A session: which observer, on which data, tuned how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionConfig {
    /// The model (`"clock_bias"`).
    pub model: Model,
    /// 2 or 3.
    pub dimension: usize,
    /// Frame of positions (default auto).
    #[serde(default)]
    pub frame: Frame,
    /// Initial estimate (default: origin, zero clock bias).
    #[serde(default)]
    pub initial: Initial,
    /// Tuning (default: physical defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tuning: Option<Tuning>,
    /// Diagnostics settings.
    #[serde(default)]
    pub diagnostics: DiagnosticsConfig,
    /// The second stage (default: on with physical tuning, off with the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refinement: Option<Refinement>,
    /// What fixes carry besides the estimate: error to a reference point, NMEA sentences.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<Output>,
}

// ---------------------------------------------------------------------------------------------
// Fixes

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
}

impl Uniqueness {
    /// From the core report.
    pub fn from_core(r: &crate::observability::UniquenessReport) -> Self {
        Self {
            verdict: r.verdict.as_str().to_string(),
            margin: r.margin_m,
            rank: r.rank,
            singular_values: r.singular_values.clone(),
            minimiser: r.minimiser.clone(),
            observability_sigma_min: r.observability_sigma_min,
            criteria_agree: r.criteria_agree(),
            tolerance: r.tolerance,
            satellites: r.satellites,
        }
    }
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
    /// Exponential-rate lower bound v_m / p_M (1/s), from eq. (dV) (DESIGN.md §4).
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

impl Excitation {
    /// From the core report.
    pub fn from_core(r: &crate::observability::excitation::ExcitationReport) -> Self {
        Self {
            condition: r.condition.to_string(),
            window_s: r.window_s,
            window_complete: r.window_complete,
            pe_lambda_min: r.pe_lambda_min,
            pe_lambda_max: r.pe_lambda_max,
            range_rate_max: r.range_rate_max,
            grammian_lambda_min: r.grammian_lambda_min,
            grammian_lambda_max: r.grammian_lambda_max,
            uniformly_observable: r.uniformly_observable,
        }
    }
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
    pub riccati_position: Vec<f64>,
    /// The first stage's clock bias (m).
    pub riccati_clock_bias: f64,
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
    /// Satellite id.
    pub id: String,
    /// ȳ − (|x̂⁻ − z| + b̂⁻) before the epoch (m); `range` models: ȳ − |x̂⁻ − z|; direction
    /// models: the distance from x̂⁻ to the measured bearing line, |Π_y (x̂⁻ − z)|.
    pub innovation: f64,
    /// ȳ − (|x̂ − z| + b̂) after (m).
    pub residual: f64,
}

/// 1-σ figures read off P.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sigma {
    /// Per axis (m).
    pub position: Vec<f64>,
    /// Clock bias (m).
    pub clock_bias: f64,
    /// Clock drift (m/s; second stage only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_drift: Option<f64>,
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
    pub position: Vec<f64>,
    /// Clock bias (m); 0 for the models without a clock (directions, ranges).
    pub clock_bias: f64,
    /// Velocity-bias estimate â (m/s), for the `*_velocity_bias` models.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<Vec<f64>>,
    /// Clock drift (m/s), when the second stage produced the fix.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_drift: Option<f64>,
    /// Which stage produced the fix.
    pub stage: Stage,
    /// Position covariance (m², rows), when the second stage produced the fix.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covariance: Option<Vec<Vec<f64>>>,
    /// Ids of the satellites used.
    pub satellites_used: Vec<String>,
    /// Ids of the satellites excluded as faulty at this epoch (innovation/χ² gate of the
    /// second stage; `docs/refinement.md`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub satellites_excluded: Vec<String>,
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

// ---------------------------------------------------------------------------------------------
// Stateless uniqueness check

/// A satellite of a check query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckSatellite {
    /// Position (m).
    pub position: Vec<f64>,
    /// Optional id (echoed nowhere; allowed so epochs' satellites can be pasted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
}

/// `POST /v1/uniqueness`, `riccati-pnt check`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckQuery {
    /// Body position (m); its length sets the dimension (2 or 3).
    pub position: Vec<f64>,
    /// Sources.
    pub satellites: Vec<CheckSatellite>,
    /// Relative tolerance (default 1e-9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Clock bias (m) used in the M cross-check (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_bias: Option<f64>,
}

/// Run the uniqueness test of a check query.
pub fn check(query: &CheckQuery) -> Result<Uniqueness, FieldError> {
    fn run<const D: usize>(query: &CheckQuery) -> Result<Uniqueness, FieldError> {
        let x = vector::<D>(&query.position, "position")?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(FieldError::new("position", "not finite"));
        }
        let sats = query
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| vector::<D>(&s.position, &format!("satellites[{i}].position")))
            .collect::<Result<Vec<_>, _>>()?;
        let mut tolerance = crate::observability::UniquenessTolerance::DEFAULT;
        if let Some(t) = query.tolerance {
            if !(t.is_finite() && t > 0.0 && t < 1.0) {
                return Err(FieldError::new("tolerance", "must be a number in (0, 1)"));
            }
            tolerance.relative = t;
        }
        let b = query.clock_bias.unwrap_or(0.0);
        if !b.is_finite() {
            return Err(FieldError::new("clock_bias", "not finite"));
        }
        Ok(Uniqueness::from_core(&crate::observability::uniqueness(&x, &sats, b, tolerance)))
    }
    match query.position.len() {
        2 => run::<2>(query),
        3 => run::<3>(query),
        n => Err(FieldError::new("position", format!("dimension must be 2 or 3, got {n}"))),
    }
}

// ---------------------------------------------------------------------------------------------
// Errors

/// The error object of the HTTP contract: `{"error": {"code", "message", "details"}}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    /// The error.
    pub error: ErrorDetail,
}

/// See [`ErrorBody`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorDetail {
    /// Machine-readable code, e.g. `invalid_field`, `non_monotonic_time`.
    pub code: String,
    /// Human-readable message.
    pub message: String,
    /// Where: `{"path": "epochs[17].satellites[3].range", ...}`.
    pub details: serde_json::Value,
}
