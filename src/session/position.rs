//! The paper's position models (`direction`, `direction_velocity_bias`, `range`,
//! `range_velocity_bias`) behind [`ModelSession`]: one generic implementation over any
//! `observer::model::OutputModel`, with the model's excitation tracker (paper §III–§IV p.e.
//! conditions, always reported) and the assembly of its fixes.

use super::convert;
use super::fix::{self, FixOutputs};
use super::model::{EpochInput, ModelSession, Refusal};
use crate::observability::conditioning::conditioning;
use crate::observability::excitation::{ExcitationReport, ExcitationTracker};
use crate::observer::model::OutputModel;
use crate::observer::position::{PositionFix, PositionObserver};
use crate::persist::persist_struct;
use crate::wire::{self, ErrorCode, FieldError, SessionConfig};

/// A position-model session: the observer and its excitation tracker.
#[derive(Clone, Debug)]
struct PositionSession<M: OutputModel<D, N>, const D: usize, const N: usize> {
    observer: PositionObserver<M, D, N>,
    excitation: ExcitationTracker<D, N>,
}

/// Build the observer of a position-model session: the paper's tuning only, no second stage,
/// no clock, an initial velocity bias only for the models that estimate one.
pub(crate) fn build<M: OutputModel<D, N>, const D: usize, const N: usize>(
    config: &SessionConfig,
) -> Result<Box<dyn ModelSession>, FieldError> {
    let name = M::NAME;
    let paper = match &config.tuning {
        Some(wire::Tuning::Paper { paper }) => paper,
        _ => {
            return Err(FieldError::with_code(
                ErrorCode::InvalidTuning,
                "tuning",
                format!("the {name} model has only the paper's tuning: give \"tuning\": {{\"paper\": {{...}}}}"),
            ));
        }
    };
    if config.refinement.as_ref().and_then(|r| r.enabled) == Some(true) {
        return Err(FieldError::new("refinement.enabled", "only the clock_bias model has a second stage"));
    }
    if config.dynamics.is_some() {
        return Err(FieldError::new("dynamics", "only the clock_bias model has a motion model (its second stage)"));
    }
    if config.clock_groups.is_some() {
        return Err(FieldError::new("clock_groups", format!("the {name} model has no clock")));
    }
    if config.initial.clock_bias.is_some() {
        return Err(FieldError::new("initial.clock_bias", format!("the {name} model has no clock bias")));
    }
    if config.initial.velocity_bias.is_some() && !M::ESTIMATES_VELOCITY_BIAS {
        return Err(FieldError::new(
            "initial.velocity_bias",
            format!("the {name} model does not estimate a velocity bias (use {name}_velocity_bias)"),
        ));
    }
    let position = super::config::components::<D>(config.initial.position.as_ref(), "initial.position")?;
    let bias = super::config::components::<D>(config.initial.velocity_bias.as_ref(), "initial.velocity_bias")?;
    let observer = PositionObserver::<M, D, N>::new(position, bias, super::config::paper_tuning(paper))
        .map_err(super::config::setup_error)?;
    let excitation = ExcitationTracker::for_model::<M>(super::config::excitation_window(config)?);
    Ok(Box::new(PositionSession { observer, excitation }))
}

impl<M: OutputModel<D, N>, const D: usize, const N: usize> ModelSession for PositionSession<M, D, N> {
    fn process(
        &mut self,
        epoch: EpochInput<'_>,
        _outputs: &mut FixOutputs,
        _epoch_count: u64,
    ) -> Result<wire::Fix, Refusal> {
        let core = match epoch {
            EpochInput::Wire(w) => convert::source_epoch::<D>(w)?,
            // Core pseudorange epochs carry no bearings or geometric ranges: refused as the
            // same epoch in JSON would be.
            EpochInput::Earth(e) => convert::source_epoch::<D>(&convert::wire_epoch(e, None))?,
        };
        let fix = self.observer.process(&core)?;
        let report = self.excitation.observe(&core, self.observer.last_dynamics(), self.observer.last_rate());
        Ok(self.assemble(fix, &report))
    }

    fn last_t(&self) -> Option<f64> {
        self.observer.last_t_s()
    }

    fn clone_box(&self) -> Box<dyn ModelSession> {
        Box::new(self.clone())
    }
}

impl<M: OutputModel<D, N>, const D: usize, const N: usize> PositionSession<M, D, N> {
    fn assemble(&self, fix: PositionFix<D>, report: &ExcitationReport) -> wire::Fix {
        let engine = self.observer.engine();
        let cond = conditioning(engine.covariance(), &self.observer.last_dynamics().v);
        let n = fix.residuals.len().max(1) as f64;
        let innovation_rms = (fix.residuals.iter().map(|(_, i, _)| i * i).sum::<f64>() / n).sqrt();
        wire::Fix {
            t: fix.t_s,
            position: fix.position.as_slice().into(),
            clock_bias: 0.0,
            velocity_bias: M::ESTIMATES_VELOCITY_BIAS.then(|| fix.velocity_bias.as_slice().into()),
            clock_drift: None,
            velocity: None,
            inter_system_biases: Default::default(),
            stage: wire::Stage::Riccati,
            quality: wire::Quality::Riccati,
            applied: true,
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
                    standardised: None,
                    range_rate_residual: None,
                    azimuth_deg: None,
                    elevation_deg: None,
                })
                .collect(),
            sigma: wire::Sigma {
                position: fix.position_sigma_m.as_slice().into(),
                clock_bias: 0.0,
                clock_drift: None,
                velocity: None,
            },
            geodetic: None,
            enu_error: None,
            nmea: None,
            diagnostics: wire::Diagnostics {
                excitation: Some(fix::excitation_to_wire(report)),
                ..fix::conditioning_diagnostics(&cond, innovation_rms, 1.0)
            },
        }
    }
}

// Snapshots (`crate::persist`).
persist_struct!([M: OutputModel<D, N>, const D: usize, const N: usize] PositionSession<M, D, N> { observer, excitation });
