//! Sessions of the paper's position models (`direction`, `direction_velocity_bias`, `range`,
//! `range_velocity_bias`) behind one object-safe interface, so that the session's observer
//! enum gains one variant for all of them and every dimension; and the clock-bias model's
//! excitation diagnostics (C1, C2, Grammian), which live beside its observer.

use nalgebra::SVector;

use super::{SessionError, model_error, tuning_error};
use crate::observability::conditioning::{Conditioning, conditioning};
use crate::observability::excitation::{Condition, DEFAULT_WINDOW_S, ExcitationTracker, Sample};
use crate::observer::direction::{Direction, DirectionVelocityBias};
use crate::observer::linalg::{Matrix, Vector};
use crate::observer::position::{OutputModel, PositionFix, PositionObserver};
use crate::observer::range::{Range, RangeVelocityBias};
use crate::observer::{Epoch, ModelError, PaperTuning};
use crate::wire::{self, FieldError, SessionConfig};

/// One position-model session: process a wire epoch into a wire fix.
pub(crate) trait PositionSession: Send + Sync + std::fmt::Debug {
    fn process(&mut self, epoch: &wire::Epoch, index: usize) -> Result<wire::Fix, SessionError>;
    fn last_t(&self) -> Option<f64>;
    fn clone_box(&self) -> Box<dyn PositionSession>;
}

impl Clone for Box<dyn PositionSession> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

#[derive(Clone, Debug)]
struct Run<M: OutputModel<D, N>, const D: usize, const N: usize> {
    observer: PositionObserver<M, D, N>,
    excitation: ExcitationTracker<D, N>,
}

/// The excitation window of a session (`diagnostics.excitation_window_s`).
pub(crate) fn excitation_window(config: &SessionConfig) -> Result<f64, FieldError> {
    match config.diagnostics.excitation_window_s {
        None => Ok(DEFAULT_WINDOW_S),
        Some(w) if w.is_finite() && w > 0.0 => Ok(w),
        Some(_) => Err(FieldError::new("diagnostics.excitation_window_s", "must be a finite positive number")),
    }
}

fn components<const D: usize>(values: Option<&Vec<f64>>, path: &str) -> Result<SVector<f64, D>, FieldError> {
    match values {
        None => Ok(SVector::zeros()),
        Some(v) if v.len() != D => Err(FieldError::new(path, format!("expected {D} components, got {}", v.len()))),
        Some(v) => Ok(SVector::<f64, D>::from_column_slice(v)),
    }
}

/// Build the observer of a position-model session.
pub(crate) fn build(config: &SessionConfig) -> Result<Box<dyn PositionSession>, FieldError> {
    use wire::Model;
    match (config.model, config.dimension) {
        (Model::Direction, 2) => run::<Direction, 2, 2>(config),
        (Model::Direction, 3) => run::<Direction, 3, 3>(config),
        (Model::DirectionVelocityBias, 2) => run::<DirectionVelocityBias, 2, 4>(config),
        (Model::DirectionVelocityBias, 3) => run::<DirectionVelocityBias, 3, 6>(config),
        (Model::Range, 2) => run::<Range, 2, 3>(config),
        (Model::Range, 3) => run::<Range, 3, 4>(config),
        (Model::RangeVelocityBias, 2) => run::<RangeVelocityBias, 2, 7>(config),
        (Model::RangeVelocityBias, 3) => run::<RangeVelocityBias, 3, 9>(config),
        (model, n) => Err(FieldError::new("model", format!("{model:?} is not a position model in dimension {n}"))),
    }
}

fn run<M: OutputModel<D, N>, const D: usize, const N: usize>(
    config: &SessionConfig,
) -> Result<Box<dyn PositionSession>, FieldError> {
    let name = M::KIND.name();
    let paper = match &config.tuning {
        Some(wire::Tuning::Paper { paper }) => paper,
        _ => {
            return Err(FieldError::new(
                "tuning",
                format!("the {name} model has only the paper's tuning: give \"tuning\": {{\"paper\": {{...}}}}"),
            ));
        }
    };
    if config.refinement.as_ref().and_then(|r| r.enabled) == Some(true) {
        return Err(FieldError::new("refinement.enabled", "only the clock_bias model has a second stage"));
    }
    if config.initial.clock_bias.is_some() {
        return Err(FieldError::new("initial.clock_bias", format!("the {name} model has no clock bias")));
    }
    if config.initial.velocity_bias.is_some() && !M::KIND.estimates_velocity_bias() {
        return Err(FieldError::new(
            "initial.velocity_bias",
            format!("the {name} model does not estimate a velocity bias (use {name}_velocity_bias)"),
        ));
    }
    let position = components::<D>(config.initial.position.as_ref(), "initial.position")?;
    let bias = components::<D>(config.initial.velocity_bias.as_ref(), "initial.velocity_bias")?;
    let tuning = PaperTuning {
        k: paper.k,
        p0: paper.p0.to_spec(),
        q: paper.q.to_spec(),
        v: paper.v.to_spec(),
        alpha: paper.alpha.clone(),
    };
    let observer = PositionObserver::<M, D, N>::new(position, bias, tuning).map_err(|e| match e {
        ModelError::Tuning(t) => tuning_error(t),
        ModelError::BadEpoch { field, problem } => FieldError::new(field, problem),
        ModelError::PaperShape { problem } => FieldError::new("tuning.paper", problem),
        other => FieldError::new("", other.to_string()),
    })?;
    let excitation = ExcitationTracker::new(M::KIND, excitation_window(config)?);
    Ok(Box::new(Run { observer, excitation }))
}

impl<M: OutputModel<D, N>, const D: usize, const N: usize> PositionSession for Run<M, D, N> {
    fn process(&mut self, epoch: &wire::Epoch, index: usize) -> Result<wire::Fix, SessionError> {
        let core = epoch.to_sources::<D>().map_err(|e| SessionError::InvalidEpoch {
            code: if e.message.starts_with("expected") { "wrong_dimension" } else { "invalid_value" },
            error: e.within(&format!("epochs[{index}]")),
        })?;
        let fix = self.observer.process(&core).map_err(|e| model_error(index, e))?;
        let report = self.excitation.observe(&core, self.observer.last_dynamics(), self.observer.last_rate());
        Ok(self.fix(fix, &report))
    }

    fn last_t(&self) -> Option<f64> {
        self.observer.last_t_s()
    }

    fn clone_box(&self) -> Box<dyn PositionSession> {
        Box::new(self.clone())
    }
}

impl<M: OutputModel<D, N>, const D: usize, const N: usize> Run<M, D, N> {
    fn fix(&self, fix: PositionFix<D>, report: &crate::observability::excitation::ExcitationReport) -> wire::Fix {
        let engine = self.observer.engine();
        let cond = conditioning(engine.covariance(), &self.observer.last_dynamics().v);
        let n = fix.residuals.len().max(1) as f64;
        let innovation_rms = (fix.residuals.iter().map(|(_, i, _)| i * i).sum::<f64>() / n).sqrt();
        wire::Fix {
            t: fix.t_s,
            position: fix.position.as_slice().to_vec(),
            clock_bias: 0.0,
            velocity_bias: M::KIND.estimates_velocity_bias().then(|| fix.velocity_bias.as_slice().to_vec()),
            clock_drift: None,
            stage: wire::Stage::Riccati,
            covariance: None,
            satellites_used: fix.residuals.iter().map(|(id, _, _)| id.clone()).collect(),
            satellites_excluded: Vec::new(),
            residuals: fix
                .residuals
                .iter()
                .map(|(id, innovation, residual)| wire::Residual {
                    id: id.clone(),
                    innovation: *innovation,
                    residual: *residual,
                })
                .collect(),
            sigma: wire::Sigma {
                position: fix.position_sigma_m.as_slice().to_vec(),
                clock_bias: 0.0,
                clock_drift: None,
            },
            geodetic: None,
            enu_error: None,
            nmea: None,
            diagnostics: wire::Diagnostics {
                excitation: Some(wire::Excitation::from_core(report)),
                ..conditioning_diagnostics(&cond, innovation_rms, 1.0)
            },
        }
    }
}

/// The diagnostics every model has: the spectrum of `P` and the eq. (dV) rate bound, the
/// innovation RMS and the length scale; the model-specific ones empty.
pub(crate) fn conditioning_diagnostics(cond: &Conditioning, innovation_rms: f64, scale: f64) -> wire::Diagnostics {
    wire::Diagnostics {
        p_eigen_min: cond.p_eigen_min,
        p_eigen_max: cond.p_eigen_max,
        p_condition: cond.p_condition,
        rate_bound: cond.rate_bound,
        innovation_rms,
        scale,
        dop: None,
        uniqueness: None,
        refinement: None,
        excitation: None,
    }
}

/// C1, C2 and the observability Grammian of the clock-bias model, in coordinates normalised
/// by the observer's length scale `L` and about a reference point fixed at the first epoch
/// (the Grammian's rank does not depend on that choice): rows `[(c − zᵢ)ᵀ/L, 1, ȳᵢ/L]` with
/// unit weights, `A` with `uᵀ/L` in the s-row (DESIGN.md §2).
#[derive(Clone, Debug)]
pub(crate) enum ClockExcitation {
    Two(ClockTracker<2, 4>),
    Three(ClockTracker<3, 5>),
    None,
}

#[derive(Clone, Debug)]
pub(crate) struct ClockTracker<const D: usize, const N: usize> {
    tracker: ExcitationTracker<D, N>,
    reference: Option<SVector<f64, D>>,
}

impl ClockExcitation {
    /// The clock-bias model's diagnostics are on when the session gives
    /// `diagnostics.excitation_window_s` (the position models always report theirs).
    pub(crate) fn new(config: &SessionConfig, window_s: f64) -> Self {
        if config.model != wire::Model::ClockBias || config.diagnostics.excitation_window_s.is_none() {
            return Self::None;
        }
        match config.dimension {
            2 => Self::Two(ClockTracker::new(window_s)),
            3 => Self::Three(ClockTracker::new(window_s)),
            _ => Self::None,
        }
    }

    pub(crate) fn observe2(&mut self, epoch: &Epoch<2>, scale_m: f64) -> Option<wire::Excitation> {
        match self {
            Self::Two(t) => Some(t.observe(epoch, scale_m)),
            _ => None,
        }
    }

    pub(crate) fn observe3(&mut self, epoch: &Epoch<3>, scale_m: f64) -> Option<wire::Excitation> {
        match self {
            Self::Three(t) => Some(t.observe(epoch, scale_m)),
            _ => None,
        }
    }
}

impl<const D: usize, const N: usize> ClockTracker<D, N> {
    fn new(window_s: f64) -> Self {
        Self { tracker: ExcitationTracker::for_condition(Condition::ClockBias, window_s), reference: None }
    }

    fn observe(&mut self, epoch: &Epoch<D>, scale_m: f64) -> wire::Excitation {
        let l = scale_m.max(f64::MIN_POSITIVE);
        let positions: Vec<SVector<f64, D>> = epoch.satellites.iter().map(|s| s.position).collect();
        let count = positions.len().max(1) as f64;
        let c = *self.reference.get_or_insert_with(|| positions.iter().sum::<SVector<f64, D>>() / count);
        let mut information = Matrix::<N>::zeros();
        for s in &epoch.satellites {
            let row = Vector::<N>::from_fn(|k, _| match k {
                k if k < D => (c[k] - s.position[k]) / l,
                k if k == D => 1.0,
                _ => s.range_m / l,
            });
            information += row * row.transpose();
        }
        let u = epoch.velocity.unwrap_or_else(SVector::zeros);
        let mut a = Matrix::<N>::zeros();
        for j in 0..D {
            a[(D, j)] = u[j] / l;
        }
        let ranges: Vec<(String, f64)> = epoch.satellites.iter().map(|s| (s.id.clone(), s.range_m)).collect();
        let sample = Sample { t_s: epoch.t_s, velocity: u, positions: &positions, directions: &[], ranges: &ranges };
        wire::Excitation::from_core(&self.tracker.observe_sample(&sample, &a, &information))
    }
}
