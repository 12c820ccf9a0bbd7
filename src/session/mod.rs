//! One observer session: its model, its outputs, its counters — a synchronous API with no async,
//! no HTTP and no I/O, which the CLI and the server both drive.
//!
//! This file owns the lifecycle and atomicity only:
//! - [`Session::apply`] runs a batch on one copy and returns it, committed by the caller (the
//!   server swaps it in), or the refusal, the session untouched: a batch is applied whole or
//!   not at all. [`Session::process_batch`] is the same for an owner.
//! - [`Session::process_epoch`] / [`Session::process_earth_epoch`] run one epoch in place, for
//!   the CLI, with no copy (an error ends the run there).
//! - [`Session::apply_observations`] / [`Session::apply_navigation`]: a GNSS session's raw
//!   observations (RTCM 3, RINEX, JSON) and navigation data, on one copy like `apply`; each
//!   reduced epoch takes the path of `process_earth_epoch`.
//!
//! The rest has its own files: [`model`] (the [`model::ModelSession`] trait every model is run
//! through, and the table of models), [`gnss_input`] (a GNSS session's navigation data, RTCM
//! decoders and reduction), [`clock_bias`] and [`position`] (its implementations),
//! [`config`] (session object → core settings), [`fix`] (the parts of a fix every model shares:
//! diagnostics, Earth-frame outputs, geoid, NMEA), [`convert`] (wire ⇄ core epochs) and
//! [`check`] (the stateless uniqueness query).

use std::sync::Arc;

use crate::observer;
use crate::wire::{self, ErrorCode, FieldError, SessionConfig};

pub mod check;
mod clock_bias;
mod config;
pub mod convert;
mod finite;
mod fix;
pub mod gnss_input;
mod model;
mod position;
mod snapshot;

pub(crate) use snapshot::persist_json;

pub use check::check;
pub use fix::AUTO_ECEF_MIN_SOURCE_RADIUS_M;
pub use gnss_input::{InputContext, NavigationInput, ObservationInput, ObservationOutcome};
pub use model::EpochInput;

/// Why a session or a batch was refused. The code and the place are data: the epoch's index,
/// and the field path relative to it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The session object is invalid.
    #[error("invalid session: {0}")]
    InvalidConfig(FieldError),
    /// Epoch `index` of a batch is invalid (`error.path` is relative to it); nothing of the
    /// batch was applied.
    #[error("epochs[{index}]: {error}")]
    InvalidEpoch {
        /// Index of the epoch in the batch.
        index: usize,
        /// What and where within the epoch.
        error: FieldError,
    },
    /// Epoch `index` cannot be processed with the session's settings (`error.path` names the
    /// setting, e.g. `tuning.q` sized for another satellite count); nothing was applied.
    #[error("epochs[{index}]: {error}")]
    UnfitSetting {
        /// Index of the epoch in the batch.
        index: usize,
        /// What and which setting.
        error: FieldError,
    },
    /// The input as a whole is refused: not what the session takes (`wrong_input` at
    /// `input`), a RINEX file that does not parse (`invalid_rinex`, with its line), an epoch of
    /// a RINEX file the estimator refuses (its code, with the line); nothing was applied.
    #[error("{}{error}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    InvalidInput {
        /// What and where.
        error: FieldError,
        /// The line of a RINEX file, when the problem has one.
        line: Option<usize>,
    },
    /// The input holds more epochs than one request may; nothing was applied.
    #[error("{got} epochs in one request, limit {limit}: split it")]
    TooManyEpochs {
        /// Epochs in the input.
        got: usize,
        /// The limit.
        limit: usize,
    },
}

impl SessionError {
    /// The diagnosis.
    pub fn code(&self) -> ErrorCode {
        match self {
            Self::TooManyEpochs { .. } => ErrorCode::BatchTooLarge,
            _ => self.field().code,
        }
    }

    /// What and where (for an epoch, where within it).
    pub fn field(&self) -> FieldError {
        match self {
            Self::InvalidConfig(e)
            | Self::InvalidEpoch { error: e, .. }
            | Self::UnfitSetting { error: e, .. }
            | Self::InvalidInput { error: e, .. } => e.clone(),
            Self::TooManyEpochs { .. } => FieldError::with_code(ErrorCode::BatchTooLarge, "epochs", self.to_string()),
        }
    }

    /// The index of the refused epoch in its batch.
    pub fn epoch(&self) -> Option<usize> {
        match self {
            Self::InvalidConfig(_) | Self::InvalidInput { .. } | Self::TooManyEpochs { .. } => None,
            Self::InvalidEpoch { index, .. } | Self::UnfitSetting { index, .. } => Some(*index),
        }
    }

    /// The line of a RINEX input the problem is on.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::InvalidInput { line, .. } => *line,
            _ => None,
        }
    }

    /// The full JSON path of the problem in the request: `epochs[3].satellites[1].range` for
    /// an epoch, the session object's field otherwise.
    pub fn path(&self) -> String {
        match self {
            Self::InvalidEpoch { index, error } => error.clone().within(&format!("epochs[{index}]")).path,
            Self::InvalidConfig(e) | Self::UnfitSetting { error: e, .. } | Self::InvalidInput { error: e, .. } => {
                e.path.clone()
            }
            Self::TooManyEpochs { .. } => "epochs".to_string(),
        }
    }
}

/// What [`Session::reset`] carries over from the session it restarts.
#[derive(Clone, Debug, PartialEq)]
pub struct ResetState {
    /// The time the next epoch must be after.
    pub t_floor: Option<f64>,
    /// The counters, which carry on.
    pub counters: Counters,
    /// The last fix (RMC's speed and course are taken from it).
    pub last_fix: Option<wire::Fix>,
}

/// Counters a session keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Epochs accepted.
    pub epochs: u64,
    /// Batches accepted.
    pub batches: u64,
}

/// One observer session.
#[derive(Clone, Debug)]
pub struct Session {
    /// Never changed after creation: every copy shares it.
    config: Arc<SessionConfig>,
    model: Box<dyn model::ModelSession>,
    outputs: fix::FixOutputs,
    counters: Counters,
    /// Boxed: a fix is ~0.9 KiB inline, which an idle session would carry for nothing.
    last_fix: Option<Box<wire::Fix>>,
    /// After a [`Self::reset`], the last epoch's time before it: later epochs must still come
    /// after it (the fix history stays ordered by `t`).
    t_floor: Option<f64>,
    /// `input: gnss`: the navigation data, RTCM decoders and reduction (boxed: an epochs
    /// session carries a pointer, not the decoders).
    gnss: Option<Box<gnss_input::GnssInput>>,
}

impl Session {
    /// Validate a session object and build its observer.
    pub fn new(config: SessionConfig) -> Result<Self, SessionError> {
        let gnss = gnss_input::GnssInput::new(&config).map_err(SessionError::InvalidConfig)?.map(Box::new);
        let model = model::build(&config).map_err(SessionError::InvalidConfig)?;
        let outputs = fix::FixOutputs::new(&config).map_err(SessionError::InvalidConfig)?;
        let config = Arc::new(config::applied(&config));
        Ok(Self { config, model, outputs, counters: Counters::default(), last_fix: None, t_floor: None, gnss })
    }

    /// [`Self::new`] for a by-system clock-bias session, with its estimator on the
    /// several-clock instance from the start instead of promoted to it when a second clock group
    /// appears (tests: the fixes the promotion must reproduce bit for bit).
    #[cfg(test)]
    pub(crate) fn with_several_clocks_from_the_start(config: SessionConfig) -> Result<Self, SessionError> {
        let mut session = Self::new(config)?;
        session.model = model::build_several(&session.config).map_err(SessionError::InvalidConfig)?;
        Ok(session)
    }

    /// What the session takes.
    pub fn input(&self) -> wire::Input {
        self.config.input
    }

    /// The session with its observer restarted from the session object, as at creation, but
    /// keeping its counters, its last fix (NMEA's speed) and its time: the next epoch must come
    /// after the last one applied. What a session that cannot process epochs any more is
    /// recovered with (`POST /v1/sessions/{id}/reset`). A GNSS session starts over entirely: its
    /// navigation data and RTCM decoders too (post the navigation data again).
    pub fn reset(&self) -> Result<Self, SessionError> {
        let state = self.reset_state();
        Self::after_reset((*self.config).clone(), state)
    }

    /// What a reset keeps, to record it (the store logs it) and rebuild it ([`Self::after_reset`]).
    pub fn reset_state(&self) -> ResetState {
        ResetState { t_floor: self.last_t(), counters: self.counters, last_fix: self.last_fix.as_deref().cloned() }
    }

    /// A fresh session from `config`, continuing after a reset that kept `state`.
    pub fn after_reset(config: SessionConfig, state: ResetState) -> Result<Self, SessionError> {
        let mut session = Self::new(config)?;
        session.t_floor = state.t_floor;
        session.counters = state.counters;
        session.last_fix = state.last_fix.map(Box::new);
        Ok(session)
    }

    /// A GNSS session's navigation data, decoders and counters (`None` for a session of epochs).
    pub fn gnss_info(&self) -> Option<wire::GnssInputInfo> {
        self.gnss.as_ref().map(|g| g.info())
    }

    /// The session object it was created from, with every default it applies written in
    /// (tuning, second stage, initial estimate, diagnostics): sending it back builds the same
    /// session.
    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    /// Counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The latest fix.
    pub fn last_fix(&self) -> Option<&wire::Fix> {
        self.last_fix.as_deref()
    }

    /// Time of the last accepted epoch.
    pub fn last_t(&self) -> Option<f64> {
        self.model.last_t().or(self.t_floor)
    }

    /// Run a batch on one copy of the session: the copy with every epoch applied and their
    /// fixes, or the refusal of the first epoch that failed (the session itself is never
    /// changed). The caller commits by keeping the copy.
    pub fn apply(&self, epochs: &[wire::Epoch]) -> Result<(Session, Vec<wire::Fix>), SessionError> {
        let mut next = self.clone();
        let fixes = next.process_all(epochs)?;
        Ok((next, fixes))
    }

    /// Process a batch atomically in place: all epochs are applied, or none.
    pub fn process_batch(&mut self, epochs: &[wire::Epoch]) -> Result<Vec<wire::Fix>, SessionError> {
        let (next, fixes) = self.apply(epochs)?;
        *self = next;
        Ok(fixes)
    }

    /// One epoch in place, without a copy: on an error the session may have taken part of the
    /// epoch (the CLI stops there; a service must use [`Self::apply`]).
    pub fn process_epoch(&mut self, epoch: &wire::Epoch) -> Result<&wire::Fix, SessionError> {
        self.process_in_place(EpochInput::Wire(epoch))
    }

    /// One epoch already in core types, in an Earth-fixed frame (the RINEX reduction's), in
    /// place like [`Self::process_epoch`]: no round trip through the JSON types.
    pub fn process_earth_epoch(&mut self, epoch: &observer::Epoch<3>) -> Result<&wire::Fix, SessionError> {
        self.process_in_place(EpochInput::Earth(epoch))
    }

    /// Raw observations of a GNSS session on one copy of it: the copy with every reduced epoch
    /// applied, and the fixes with the epochs that gave none; or the refusal (a RINEX or JSON
    /// document that is malformed, too long or has an epoch the estimator refuses), the session
    /// untouched. The caller commits by keeping the copy.
    pub fn apply_observations(
        &self,
        input: ObservationInput<'_>,
        context: &InputContext,
    ) -> Result<(Session, ObservationOutcome), SessionError> {
        let mut next = self.clone();
        let outcome = next.take_observations(input, context)?;
        Ok((next, outcome))
    }

    /// Navigation data for a GNSS session on one copy of it, like [`Self::apply_observations`].
    pub fn apply_navigation(
        &self,
        input: NavigationInput<'_>,
        context: &InputContext,
    ) -> Result<(Session, wire::NavigationReply), SessionError> {
        let mut next = self.clone();
        let gnss = next.gnss.as_mut().ok_or_else(|| not_gnss("navigation data"))?;
        let reply = gnss.take_navigation(input, context)?;
        Ok((next, reply))
    }

    /// [`Self::apply_observations`] in place, for an owner (the CLI): all of it, or nothing.
    pub fn process_observations(
        &mut self,
        input: ObservationInput<'_>,
        context: &InputContext,
    ) -> Result<ObservationOutcome, SessionError> {
        let (next, outcome) = self.apply_observations(input, context)?;
        *self = next;
        Ok(outcome)
    }

    /// [`Self::apply_navigation`] in place.
    pub fn process_navigation(
        &mut self,
        input: NavigationInput<'_>,
        context: &InputContext,
    ) -> Result<wire::NavigationReply, SessionError> {
        let (next, reply) = self.apply_navigation(input, context)?;
        *self = next;
        Ok(reply)
    }

    fn take_observations(
        &mut self,
        input: ObservationInput<'_>,
        context: &InputContext,
    ) -> Result<ObservationOutcome, SessionError> {
        let gnss = self.gnss.as_mut().ok_or_else(|| not_gnss("raw observations"))?;
        let mut prepared = gnss.take_observations(input, context)?;
        let epochs = prepared.items.len();
        if epochs > context.max_epochs {
            return Err(SessionError::TooManyEpochs { got: epochs, limit: context.max_epochs });
        }
        gnss.klobuchar_warning(&mut prepared);
        let mut fixes: Vec<wire::Fix> = Vec::new();
        let mut dropped = Vec::new();
        for item in prepared.items {
            let (epoch, line, index) = match item {
                gnss_input::Item::Dropped(d) => {
                    dropped.push(d);
                    continue;
                }
                gnss_input::Item::Epoch { epoch, line, index } => (epoch, line, index),
            };
            let previous = fixes.last();
            // A stream goes on past an epoch it refuses: keep the estimator as it was before
            // it, so a refused epoch (a non-finite fix above all) leaves nothing behind.
            let before = prepared.stream.then(|| (self.model.clone(), self.outputs.clone()));
            match self.process_one(EpochInput::Earth(&epoch), index, previous) {
                Ok(fix) => fixes.push(fix),
                Err(e) if prepared.stream => {
                    if let Some((model, outputs)) = before {
                        self.model = model;
                        self.outputs = outputs;
                    }
                    dropped.push(wire::DroppedEpoch {
                        t: epoch.t_s,
                        reason: wire::DropReason::Refused,
                        message: e.field().to_string(),
                        code: Some(e.code()),
                        line: None,
                        path: None,
                    });
                }
                // A RINEX file's epoch is named by its line, a JSON one by its path.
                Err(e) if line.is_some() => {
                    return Err(SessionError::InvalidInput { error: e.field(), line });
                }
                Err(e) => return Err(e),
            }
        }
        if let Some(gnss) = self.gnss.as_mut() {
            gnss.tally(fixes.len() as u64, dropped.len() as u64);
        }
        self.counters.batches += 1;
        if let Some(last) = fixes.last() {
            self.keep_last(last.clone());
        }
        Ok(ObservationOutcome {
            reply: wire::ObservationsReply { fixes, dropped, rtcm: prepared.rtcm, warnings: prepared.warnings },
            ephemerides_accepted: prepared.ephemerides_accepted,
            ephemerides_rejected: prepared.ephemerides_rejected,
        })
    }

    fn process_in_place(&mut self, epoch: EpochInput<'_>) -> Result<&wire::Fix, SessionError> {
        if let EpochInput::Wire(_) = epoch {
            self.takes_epochs()?;
        }
        let fix = self.process_one(epoch, 0, None)?;
        self.counters.batches += 1;
        Ok(self.keep_last(fix))
    }

    /// Keep `fix` as the last one, in the box the previous one had (no allocation per epoch in
    /// place).
    fn keep_last(&mut self, fix: wire::Fix) -> &wire::Fix {
        let kept = match self.last_fix.take() {
            Some(mut kept) => {
                *kept = fix;
                kept
            }
            None => Box::new(fix),
        };
        self.last_fix.insert(kept)
    }

    /// Refuse epochs to a GNSS session (it takes raw observations).
    fn takes_epochs(&self) -> Result<(), SessionError> {
        match self.config.input {
            wire::Input::Epochs => Ok(()),
            wire::Input::Gnss => Err(gnss_input::input_error(
                ErrorCode::WrongInput,
                "input",
                "this session takes raw observations (\"input\": \"gnss\"): post them to .../observations, or \
                 create a session without \"input\" for epochs",
            )),
        }
    }

    fn process_all(&mut self, epochs: &[wire::Epoch]) -> Result<Vec<wire::Fix>, SessionError> {
        self.takes_epochs()?;
        let mut fixes: Vec<wire::Fix> = Vec::with_capacity(epochs.len());
        for (index, epoch) in epochs.iter().enumerate() {
            let fix = self.process_one(EpochInput::Wire(epoch), index, fixes.last())?;
            fixes.push(fix);
        }
        self.counters.batches += 1;
        if let Some(last) = fixes.last() {
            self.keep_last(last.clone());
        }
        Ok(fixes)
    }

    /// Epoch `index` of its batch through the model, then the outputs that need the previous
    /// fix (`previous`, else the session's last). A fix with a non-finite number anywhere is
    /// refused as [`ErrorCode::NumericalFailure`] (the caller drops the copy it ran on, so the
    /// session is never left holding it).
    fn process_one(
        &mut self,
        epoch: EpochInput<'_>,
        index: usize,
        previous: Option<&wire::Fix>,
    ) -> Result<wire::Fix, SessionError> {
        if let Some(floor) = self.t_floor.filter(|_| self.model.last_t().is_none()) {
            let t = match epoch {
                EpochInput::Wire(e) => e.t,
                EpochInput::Earth(e) => e.t_s,
            };
            // `!(t > floor)`: a NaN is refused by the model with its own message.
            if t <= floor {
                let message =
                    format!("epoch time {t} s is not after the session's last epoch ({floor} s, before its reset)");
                let error = FieldError::with_code(ErrorCode::NonMonotonicTime, "t", message);
                return Err(SessionError::InvalidEpoch { index, error });
            }
        }
        let mut fix = self.model.process(epoch, &mut self.outputs, self.counters.epochs).map_err(|r| r.at(index))?;
        self.outputs.attach_nmea(&mut fix, previous.or(self.last_fix.as_deref()));
        if let Some(at) = finite::non_finite_path(&fix) {
            let message = format!(
                "the observer produced a non-finite number ({at}) for this epoch (degenerate geometry or \
                 numbers it cannot carry): the batch is refused and the session is unchanged; \
                 POST /v1/sessions/{{id}}/reset restarts its observer"
            );
            let error = FieldError::with_code(ErrorCode::NumericalFailure, "", message);
            return Err(SessionError::InvalidEpoch { index, error });
        }
        self.counters.epochs += 1;
        Ok(fix)
    }
}

/// The refusal of `what` (raw observations, navigation data) by a session of epochs.
fn not_gnss(what: &str) -> SessionError {
    gnss_input::input_error(
        ErrorCode::WrongInput,
        "input",
        format!(
            "this session takes epochs (\"input\": \"epochs\"): {what} need a session created with \"input\": \"gnss\" \
             (post epochs to .../measurements)"
        ),
    )
}
