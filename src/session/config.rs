//! The session object translated into the core's settings, with every default decided here:
//! tuning (the paper's raw one or the physical one), the second stage's tuning, the initial
//! estimate, and the diagnostics' settings. Every refusal names the field and its code.

use nalgebra::SVector;

use crate::observability::UniquenessTolerance;
use crate::observability::excitation::DEFAULT_WINDOW_S;
use crate::observer::refine::{ReceiverDynamics, RefineTuning};
use crate::observer::{
    Form, InitialEstimate, MatrixSpec, ModelError, PaperTuning, Parameterisation, PhysicalTuning, TuningError,
};
use crate::wire::{self, ErrorCode, FieldError, SessionConfig};

/// A tuning problem at `tuning.<field>` ([`ErrorCode::InvalidTuning`]).
pub(crate) fn tuning_error(e: TuningError) -> FieldError {
    let field = match &e {
        TuningError::NonFinite { field }
        | TuningError::OutOfRange { field, .. }
        | TuningError::WrongShape { field, .. }
        | TuningError::NotPositive { field, .. } => *field,
    };
    // The paper's fields and the physical ones have distinct names: the paper's sit under
    // `tuning.paper`.
    let under = if PAPER_FIELDS.contains(&field) { "tuning.paper" } else { "tuning" };
    FieldError::with_code(
        ErrorCode::InvalidTuning,
        format!("{under}.{field}").trim_end_matches('.').to_string(),
        e.to_string(),
    )
}

/// The fields of `tuning.paper`.
const PAPER_FIELDS: [&str; 5] = ["k", "p0", "q", "v", "alpha"];

/// The documented range of each number of a session object (`api/openapi.yaml`, `SessionConfig`):
/// beyond them the observer cannot process an epoch — products overflow, `P` turns singular — so
/// a session asking for them is refused at creation, naming the field. They are wide: each spans
/// many orders of magnitude around every use the tests and the docs make.
pub mod ranges {
    /// `tuning.range_sigma_m` (m): a micrometre to 1000 km.
    pub const RANGE_SIGMA_M: (f64, f64) = (1e-6, 1e6);
    /// `tuning.position_random_walk_m2_per_s` (m²/s).
    pub const POSITION_RANDOM_WALK: (f64, f64) = (0.0, 1e10);
    /// `tuning.clock_random_walk_m2_per_s` (m²/s), also the second stage's.
    pub const CLOCK_RANDOM_WALK: (f64, f64) = (0.0, 1e14);
    /// `tuning.initial_position_sigma_m` (m): up to 100 000 km (a cold start needs 1e7).
    pub const INITIAL_POSITION_SIGMA_M: (f64, f64) = (1e-6, 1e8);
    /// `tuning.initial_clock_sigma_m` (m): up to 1e9 m (3 s of clock).
    pub const INITIAL_CLOCK_SIGMA_M: (f64, f64) = (1e-6, 1e9);
    /// `tuning.paper.k`: the paper's k ≥ 1/2, at most 1000.
    pub const PAPER_K: (f64, f64) = (0.5, 1e3);
    /// Every entry of `tuning.paper.p0`, `q` and `v`, in absolute value.
    pub const PAPER_ENTRY_MAX: f64 = 1e12;
    /// `refinement.drift_random_walk_m2_per_s3` (m²/s³).
    pub const DRIFT_RANDOM_WALK: (f64, f64) = (0.0, 1e10);
    /// `refinement.initial_drift_sigma_m_per_s` (m/s).
    pub const INITIAL_DRIFT_SIGMA: (f64, f64) = (1e-6, 1e6);
    /// `refinement.gate_sigmas`.
    pub const GATE_SIGMAS: (f64, f64) = (1.0, 1e3);
    /// `refinement.disagreement_floor_m` (m).
    pub const DISAGREEMENT_FLOOR_M: (f64, f64) = (1e-6, 1e8);
    /// `diagnostics.excitation_window_s` (s): at most 10 days.
    pub const EXCITATION_WINDOW_S: (f64, f64) = (1e-6, 864_000.0);
}

/// `value` at `path` within `range`, inclusive; `code` names the diagnosis.
fn within(code: ErrorCode, path: &str, value: f64, (low, high): (f64, f64)) -> Result<(), FieldError> {
    if value.is_finite() && (low..=high).contains(&value) {
        return Ok(());
    }
    Err(FieldError::with_code(code, path, format!("{value} is outside its documented range [{low:e}, {high:e}]")))
}

/// Refuse every number of the session object outside its documented range ([`ranges`]), and
/// initial estimates beyond the epochs' own bounds.
pub(crate) fn check_numbers(config: &SessionConfig) -> Result<(), FieldError> {
    use ranges::*;
    let tuning = |path: &str, value: Option<f64>, range| match value {
        Some(v) => within(ErrorCode::InvalidTuning, path, v, range),
        None => Ok(()),
    };
    match &config.tuning {
        Some(wire::Tuning::Physical(t)) => {
            tuning("tuning.range_sigma_m", t.range_sigma_m, RANGE_SIGMA_M)?;
            tuning("tuning.position_random_walk_m2_per_s", t.position_random_walk_m2_per_s, POSITION_RANDOM_WALK)?;
            tuning("tuning.clock_random_walk_m2_per_s", t.clock_random_walk_m2_per_s, CLOCK_RANDOM_WALK)?;
            tuning("tuning.initial_position_sigma_m", t.initial_position_sigma_m, INITIAL_POSITION_SIGMA_M)?;
            tuning("tuning.initial_clock_sigma_m", t.initial_clock_sigma_m, INITIAL_CLOCK_SIGMA_M)?;
        }
        Some(wire::Tuning::Paper { paper }) => {
            tuning("tuning.paper.k", Some(paper.k), PAPER_K)?;
            for (field, matrix) in [("p0", &paper.p0), ("q", &paper.q), ("v", &paper.v)] {
                let entries: Vec<f64> = match matrix {
                    wire::MatrixValue::Scalar(s) => vec![*s],
                    wire::MatrixValue::Diagonal(d) => d.clone(),
                    wire::MatrixValue::Full(rows) => rows.iter().flatten().copied().collect(),
                };
                let path = format!("tuning.paper.{field}");
                for value in entries {
                    within(ErrorCode::InvalidTuning, &path, value, (-PAPER_ENTRY_MAX, PAPER_ENTRY_MAX))?;
                }
            }
            for value in paper.alpha.iter().flatten() {
                within(ErrorCode::InvalidTuning, "tuning.paper.alpha", *value, (0.0, 1.0))?;
            }
        }
        None => {}
    }
    if let Some(r) = &config.refinement {
        let value = |path: &str, value: Option<f64>, range| match value {
            Some(v) => within(ErrorCode::InvalidValue, path, v, range),
            None => Ok(()),
        };
        value("refinement.clock_random_walk_m2_per_s", r.clock_random_walk_m2_per_s, CLOCK_RANDOM_WALK)?;
        value("refinement.drift_random_walk_m2_per_s3", r.drift_random_walk_m2_per_s3, DRIFT_RANDOM_WALK)?;
        value("refinement.initial_drift_sigma_m_per_s", r.initial_drift_sigma_m_per_s, INITIAL_DRIFT_SIGMA)?;
        value("refinement.gate_sigmas", r.gate_sigmas, GATE_SIGMAS)?;
        value("refinement.disagreement_floor_m", r.disagreement_floor_m, DISAGREEMENT_FLOOR_M)?;
    }
    if let Some(w) = config.diagnostics.excitation_window_s {
        within(ErrorCode::InvalidValue, "diagnostics.excitation_window_s", w, EXCITATION_WINDOW_S)?;
    }
    let bound = crate::observer::epoch::MAX_COORDINATE_M;
    for (path, values) in
        [("initial.position", &config.initial.position), ("initial.velocity_bias", &config.initial.velocity_bias)]
    {
        let limit = if path == "initial.position" { bound } else { crate::observer::epoch::MAX_SPEED_M_PER_S };
        for value in values.iter().flatten() {
            within(ErrorCode::InvalidValue, path, *value, (-limit, limit))?;
        }
    }
    if let Some(b) = config.initial.clock_bias {
        within(
            ErrorCode::InvalidValue,
            "initial.clock_bias",
            b,
            (-crate::observer::epoch::MAX_RANGE_M, crate::observer::epoch::MAX_RANGE_M),
        )?;
    }
    Ok(())
}

/// A model's refusal of its set-up (initial estimate, tuning) as a session-object error.
pub(crate) fn setup_error(e: ModelError) -> FieldError {
    match e {
        ModelError::Tuning(t) => tuning_error(t),
        ModelError::BadEpoch { field, problem } => FieldError::new(field, problem),
        ModelError::PaperShape { problem } => FieldError::with_code(ErrorCode::InvalidTuning, "tuning.paper", problem),
        other => FieldError::new("", other.to_string()),
    }
}

/// A vector of `D` components at `path`, zero when absent.
pub(crate) fn components<const D: usize>(values: Option<&Vec<f64>>, path: &str) -> Result<SVector<f64, D>, FieldError> {
    match values {
        None => Ok(SVector::zeros()),
        Some(v) if v.len() != D => Err(FieldError::wrong_length(path, D, v.len())),
        Some(v) => Ok(SVector::<f64, D>::from_column_slice(v)),
    }
}

/// The initial estimate: the origin (the Earth's centre in ECEF: a cold start) and a zero clock
/// unless given.
pub(crate) fn initial<const D: usize>(config: &SessionConfig) -> Result<InitialEstimate<D>, FieldError> {
    let position = components::<D>(config.initial.position.as_ref(), "initial.position")?;
    Ok(InitialEstimate { position, clock_bias_m: config.initial.clock_bias.unwrap_or(0.0) })
}

/// A matrix of the contract as the core's spec.
pub(crate) fn matrix_spec(value: &wire::MatrixValue) -> MatrixSpec {
    match value {
        wire::MatrixValue::Scalar(s) => MatrixSpec::Scalar(*s),
        wire::MatrixValue::Diagonal(d) => MatrixSpec::Diagonal(d.clone()),
        wire::MatrixValue::Full(r) => MatrixSpec::Full(r.clone()),
    }
}

/// The paper's raw tuning.
pub(crate) fn paper_tuning(paper: &wire::PaperTuning) -> PaperTuning {
    PaperTuning {
        k: paper.k,
        p0: matrix_spec(&paper.p0),
        q: matrix_spec(&paper.q),
        v: matrix_spec(&paper.v),
        alpha: paper.alpha.clone(),
    }
}

/// The physical tuning with its defaults ([`PhysicalTuning::DEFAULT`]) filled in.
pub(crate) fn physical_tuning(t: &wire::PhysicalTuning) -> PhysicalTuning {
    let d = PhysicalTuning::DEFAULT;
    PhysicalTuning {
        range_sigma_m: t.range_sigma_m.unwrap_or(d.range_sigma_m),
        position_random_walk_m2_per_s: t.position_random_walk_m2_per_s.unwrap_or(d.position_random_walk_m2_per_s),
        clock_random_walk_m2_per_s: t.clock_random_walk_m2_per_s.unwrap_or(d.clock_random_walk_m2_per_s),
        initial_position_sigma_m: t.initial_position_sigma_m.unwrap_or(d.initial_position_sigma_m),
        initial_clock_sigma_m: t.initial_clock_sigma_m.unwrap_or(d.initial_clock_sigma_m),
        form: match t.form.unwrap_or_default() {
            wire::Form::Hold => Form::Hold,
            wire::Form::ContinuousDiscrete => Form::ContinuousDiscrete,
        },
        bias_compensation: t.bias_compensation.unwrap_or(d.bias_compensation),
    }
}

/// The clock-bias model's parameterisation: the paper's when `tuning.paper` is given, the
/// physical one (defaults filled) otherwise.
pub(crate) fn parameterisation(config: &SessionConfig) -> Parameterisation {
    match &config.tuning {
        Some(wire::Tuning::Paper { paper }) => Parameterisation::Paper(paper_tuning(paper)),
        Some(wire::Tuning::Physical(p)) => Parameterisation::Physical(physical_tuning(p)),
        None => Parameterisation::Physical(physical_tuning(&wire::PhysicalTuning::default())),
    }
}

/// The second stage's tuning, or `None` for the pure observer (the default with the paper's
/// tuning). Its range noise and position random walk are the first stage's.
pub(crate) fn refinement(
    config: &SessionConfig,
    parameterisation: &Parameterisation,
) -> Result<Option<RefineTuning>, FieldError> {
    let r = config.refinement.clone().unwrap_or_default();
    let (sigma, walk) = match parameterisation {
        Parameterisation::Physical(t) => (t.range_sigma_m, t.position_random_walk_m2_per_s),
        Parameterisation::Paper(_) => {
            let d = PhysicalTuning::DEFAULT;
            (d.range_sigma_m, d.position_random_walk_m2_per_s)
        }
    };
    let enabled = r.enabled.unwrap_or(matches!(parameterisation, Parameterisation::Physical(_)));
    if !enabled {
        return Ok(None);
    }
    let mut t = RefineTuning::for_ranges(sigma, walk);
    t.dynamics = match config.dynamics.unwrap_or_default() {
        wire::Dynamics::Auto => ReceiverDynamics::Auto,
        wire::Dynamics::Static => ReceiverDynamics::Static,
        wire::Dynamics::Pedestrian => ReceiverDynamics::Pedestrian,
        wire::Dynamics::Vehicle => ReceiverDynamics::Vehicle,
        wire::Dynamics::Airborne => ReceiverDynamics::Airborne,
    };
    t.clock_random_walk_m2_per_s = r.clock_random_walk_m2_per_s.unwrap_or(t.clock_random_walk_m2_per_s);
    t.drift_random_walk_m2_per_s3 = r.drift_random_walk_m2_per_s3.unwrap_or(t.drift_random_walk_m2_per_s3);
    t.initial_drift_sigma_m_per_s = r.initial_drift_sigma_m_per_s.unwrap_or(t.initial_drift_sigma_m_per_s);
    t.gate_sigmas = r.gate_sigmas.unwrap_or(t.gate_sigmas);
    t.disagreement_floor_m = r.disagreement_floor_m.unwrap_or(t.disagreement_floor_m);
    t.validate().map_err(|field| FieldError::new(format!("refinement.{field}"), "must be a finite positive number"))?;
    Ok(Some(t))
}

/// The excitation window of a session (`diagnostics.excitation_window_s`, default
/// [`DEFAULT_WINDOW_S`]).
pub(crate) fn excitation_window(config: &SessionConfig) -> Result<f64, FieldError> {
    match config.diagnostics.excitation_window_s {
        None => Ok(DEFAULT_WINDOW_S),
        Some(w) if w.is_finite() && w > 0.0 => Ok(w),
        Some(_) => Err(FieldError::new("diagnostics.excitation_window_s", "must be a finite positive number")),
    }
}

/// The uniqueness test's tolerance (`diagnostics.uniqueness_tolerance`).
pub(crate) fn uniqueness_tolerance(config: &SessionConfig) -> Result<UniquenessTolerance, FieldError> {
    let mut tolerance = UniquenessTolerance::DEFAULT;
    if let Some(t) = config.diagnostics.uniqueness_tolerance {
        if !(t.is_finite() && t > 0.0 && t < 1.0) {
            return Err(FieldError::new("diagnostics.uniqueness_tolerance", "must be a number in (0, 1)"));
        }
        tolerance.relative = t;
    }
    Ok(tolerance)
}

/// The session object with every default the session applies written in: what
/// `POST /v1/sessions` echoes (and `GET` shows), so a client sees the tuning that actually
/// runs. Sending it back builds the same session. Settings that switch something on when
/// present (`output`, the clock-bias model's `excitation_window_s`) stay as given.
pub(crate) fn applied(config: &SessionConfig) -> SessionConfig {
    let mut c = config.clone();
    let clock = config.model == wire::Model::ClockBias;
    c.initial.position.get_or_insert_with(|| vec![0.0; config.dimension]);
    if clock {
        c.initial.clock_bias.get_or_insert(0.0);
        c.diagnostics.uniqueness_every.get_or_insert(1);
        c.diagnostics.uniqueness_tolerance.get_or_insert(UniquenessTolerance::DEFAULT.relative);
        let parameterisation = parameterisation(config);
        if let Parameterisation::Physical(t) = &parameterisation {
            c.tuning = Some(wire::Tuning::Physical(wire::PhysicalTuning {
                range_sigma_m: Some(t.range_sigma_m),
                position_random_walk_m2_per_s: Some(t.position_random_walk_m2_per_s),
                clock_random_walk_m2_per_s: Some(t.clock_random_walk_m2_per_s),
                initial_position_sigma_m: Some(t.initial_position_sigma_m),
                initial_clock_sigma_m: Some(t.initial_clock_sigma_m),
                form: Some(match t.form {
                    Form::Hold => wire::Form::Hold,
                    Form::ContinuousDiscrete => wire::Form::ContinuousDiscrete,
                }),
                bias_compensation: Some(t.bias_compensation),
            }));
        }
        c.refinement = match refinement(config, &parameterisation) {
            Ok(Some(t)) => Some(wire::Refinement {
                enabled: Some(true),
                clock_random_walk_m2_per_s: Some(t.clock_random_walk_m2_per_s),
                drift_random_walk_m2_per_s3: Some(t.drift_random_walk_m2_per_s3),
                initial_drift_sigma_m_per_s: Some(t.initial_drift_sigma_m_per_s),
                gate_sigmas: Some(t.gate_sigmas),
                disagreement_floor_m: Some(t.disagreement_floor_m),
            }),
            Ok(None) => {
                Some(wire::Refinement { enabled: Some(false), ..config.refinement.clone().unwrap_or_default() })
            }
            Err(_) => config.refinement.clone(),
        };
    } else {
        if matches!(config.model, wire::Model::DirectionVelocityBias | wire::Model::RangeVelocityBias) {
            c.initial.velocity_bias.get_or_insert_with(|| vec![0.0; config.dimension]);
        }
        c.diagnostics.excitation_window_s.get_or_insert(DEFAULT_WINDOW_S);
    }
    if let Some(output) = &mut c.output {
        output.nmea.get_or_insert(false);
    }
    c
}
