//! The one interface every model runs behind ([`ModelSession`]: config → observer, one epoch in
//! → one fix out, with its own excitation tracker), and the table that picks the model of a
//! session ([`build`]). A new model is one implementation of [`ModelSession`] (or, for a
//! position model, of `observer::model::OutputModel`, which [`super::position`] runs) and one
//! line in that table.

use crate::observer::direction::{Direction, DirectionVelocityBias};
use crate::observer::range::{Range, RangeVelocityBias};
use crate::observer::{self, ModelError};
use crate::wire::{self, ErrorCode, FieldError, Model, SessionConfig};

use super::fix::FixOutputs;
use super::{SessionError, clock_bias, position};

/// An epoch as it reaches a model: from the JSON contract, or already in core types in an
/// Earth-fixed frame (the RINEX reduction's, with no round trip through JSON).
#[derive(Clone, Copy, Debug)]
pub enum EpochInput<'a> {
    /// Decoded from JSON; vectors not yet checked against the dimension.
    Wire(&'a wire::Epoch),
    /// Core types, 3-D, ECEF.
    Earth(&'a observer::Epoch<3>),
}

/// Why a model refused an epoch; nothing of the epoch was applied.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Refusal {
    /// A problem in the epoch (`path` relative to it).
    Epoch(FieldError),
    /// A session setting the epoch cannot meet (`path` names the setting).
    Setting(FieldError),
}

impl Refusal {
    /// The session's error for epoch `index` of its batch.
    pub(crate) fn at(self, index: usize) -> SessionError {
        match self {
            Self::Epoch(error) => SessionError::InvalidEpoch { index, error },
            Self::Setting(error) => SessionError::UnfitSetting { index, error },
        }
    }
}

impl From<FieldError> for Refusal {
    fn from(error: FieldError) -> Self {
        Self::Epoch(error)
    }
}

impl From<ModelError> for Refusal {
    /// Each model error's code and place in the epoch.
    fn from(e: ModelError) -> Self {
        let (code, path) = match &e {
            ModelError::NoSatellites => (ErrorCode::TooFewSatellites, "satellites".to_string()),
            ModelError::BadSatellite { index, field, .. } => {
                (ErrorCode::InvalidValue, format!("satellites[{index}].{field}"))
            }
            ModelError::BadEpoch { field, .. } => (ErrorCode::InvalidValue, (*field).to_string()),
            ModelError::DuplicateSatellite { index, .. } => {
                (ErrorCode::DuplicateSatellite, format!("satellites[{index}].id"))
            }
            ModelError::NonMonotonicTime { .. } => (ErrorCode::NonMonotonicTime, "t".to_string()),
            ModelError::PaperShape { .. } => (ErrorCode::InvalidTuning, "satellites".to_string()),
            ModelError::Tuning(t) => return Self::Setting(super::config::tuning_error(t.clone())),
            _ => (ErrorCode::NumericalFailure, String::new()),
        };
        Self::Epoch(FieldError::with_code(code, path, e.to_string()))
    }
}

/// One model of a session, whatever its dimension and state size.
/// Every model is also `Persist` ([`super::snapshot::ModelState`]): its state goes into the
/// session's snapshot.
pub(crate) trait ModelSession: super::snapshot::ModelState + Send + Sync + std::fmt::Debug {
    /// One epoch in, one fix out (NMEA is the session's to add). `epoch_count` epochs came
    /// before this one. On a refusal nothing of the epoch was applied.
    fn process(
        &mut self,
        epoch: EpochInput<'_>,
        outputs: &mut FixOutputs,
        epoch_count: u64,
    ) -> Result<wire::Fix, Refusal>;

    /// Time of the last epoch applied.
    fn last_t(&self) -> Option<f64>;

    /// A copy, for [`super::Session::apply`].
    fn clone_box(&self) -> Box<dyn ModelSession>;
}

impl Clone for Box<dyn ModelSession> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Whether a clock-bias session has one receiver clock.
fn single_clock(config: &SessionConfig) -> bool {
    matches!(config.tuning, Some(wire::Tuning::Paper { .. })) || config.clock_groups == Some(wire::ClockGroups::Single)
}

/// The model of a session object: one line per (model, dimension), with the state size.
pub(crate) fn build(config: &SessionConfig) -> Result<Box<dyn ModelSession>, FieldError> {
    super::config::check_numbers(config)?;
    match (config.model, config.dimension) {
        // One clock (the paper's tuning, or `clock_groups: single`), or one per satellite system:
        // the one-clock instance promoted to the five-group one when a second system appears.
        (Model::ClockBias, 2) if single_clock(config) => clock_bias::build::<2, 4, 6, 4, 6, 4>(config),
        (Model::ClockBias, 2) => clock_bias::build::<2, 4, 6, 12, 10, 4>(config),
        (Model::ClockBias, 3) if single_clock(config) => clock_bias::build::<3, 5, 8, 5, 8, 5>(config),
        (Model::ClockBias, 3) => clock_bias::build::<3, 5, 8, 13, 12, 5>(config),
        (Model::Direction, 2) => position::build::<Direction, 2, 2>(config),
        (Model::Direction, 3) => position::build::<Direction, 3, 3>(config),
        (Model::DirectionVelocityBias, 2) => position::build::<DirectionVelocityBias, 2, 4>(config),
        (Model::DirectionVelocityBias, 3) => position::build::<DirectionVelocityBias, 3, 6>(config),
        (Model::Range, 2) => position::build::<Range, 2, 3>(config),
        (Model::Range, 3) => position::build::<Range, 3, 4>(config),
        (Model::RangeVelocityBias, 2) => position::build::<RangeVelocityBias, 2, 7>(config),
        (Model::RangeVelocityBias, 3) => position::build::<RangeVelocityBias, 3, 9>(config),
        (_, n) => Err(FieldError::with_code(
            ErrorCode::WrongDimension,
            "dimension",
            format!("dimension must be 2 or 3, got {n}"),
        )),
    }
}

/// [`build`] for a by-system clock-bias session, on the several-clock instance from the start.
#[cfg(test)]
pub(crate) fn build_several(config: &SessionConfig) -> Result<Box<dyn ModelSession>, FieldError> {
    match config.dimension {
        2 => clock_bias::build_starting::<2, 4, 6, 12, 10, 4>(config, true),
        _ => clock_bias::build_starting::<3, 5, 8, 13, 12, 5>(config, true),
    }
}
