//! One observer session: configuration, observer state, counters. A synchronous API with
//! no async, no HTTP and no I/O — the CLI and the server both drive it.
//!
//! Batches are atomic: [`Session::process_batch`] works on a copy and commits only if every
//! epoch was accepted, so a rejected batch leaves the session exactly as it was.

use nalgebra::{SMatrix, SVector, Vector3};

use crate::observability::{self, UniquenessTolerance, conditioning::conditioning};
use crate::observer::{ClockBiasObserver, InitialEstimate, ModelError, PaperTuning, Parameterisation, TuningError};
use crate::wire::{self, FieldError, Frame, SessionConfig};

/// Sources farther than this from the origin mark an Earth-fixed GNSS frame (`frame: auto`).
pub const AUTO_ECEF_MIN_SOURCE_RADIUS_M: f64 = 1.0e7;

/// Why a session or a batch was refused. Every variant carries the JSON path of the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The session object is invalid.
    #[error("invalid session: {0}")]
    InvalidConfig(FieldError),
    /// An epoch of a batch is invalid; nothing of the batch was applied.
    #[error("{code}: {error}")]
    InvalidEpoch {
        /// Machine-readable reason (`invalid_value`, `non_monotonic_time`, ...).
        code: &'static str,
        /// Where and what.
        error: FieldError,
    },
}

impl SessionError {
    /// Machine-readable reason.
    pub fn code(&self) -> &'static str {
        match self {
            Self::InvalidConfig(_) => "invalid_session",
            Self::InvalidEpoch { code, .. } => code,
        }
    }

    /// Where and what.
    pub fn field(&self) -> &FieldError {
        match self {
            Self::InvalidConfig(e) | Self::InvalidEpoch { error: e, .. } => e,
        }
    }
}

/// The observer of a session, one variant per (model, dimension).
#[derive(Clone, Debug)]
enum Observer {
    ClockBias2(ClockBiasObserver<2, 4>),
    ClockBias3(ClockBiasObserver<3, 5>),
}

/// Counters a session keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Epochs accepted.
    pub epochs: u64,
    /// Batches accepted.
    pub batches: u64,
    /// Batches rejected.
    pub rejected_batches: u64,
}

/// One observer session.
#[derive(Clone, Debug)]
pub struct Session {
    config: SessionConfig,
    observer: Observer,
    frame: Frame,
    uniqueness_every: u32,
    tolerance: UniquenessTolerance,
    counters: Counters,
    last_fix: Option<wire::Fix>,
}

fn tuning_error(e: TuningError) -> FieldError {
    let field = match &e {
        TuningError::NonFinite { field }
        | TuningError::OutOfRange { field, .. }
        | TuningError::WrongShape { field, .. }
        | TuningError::NotPositive { field, .. } => *field,
    };
    FieldError::new(format!("tuning.{field}").trim_end_matches('.').to_string(), e.to_string())
}

fn model_error(index: usize, e: ModelError) -> SessionError {
    let at = |rest: String| format!("epochs[{index}]{rest}");
    let (code, path) = match &e {
        ModelError::NoSatellites => ("too_few_satellites", at(".satellites".into())),
        ModelError::BadSatellite { index: s, field, .. } => ("invalid_value", at(format!(".satellites[{s}].{field}"))),
        ModelError::BadEpoch { field, .. } => ("invalid_value", at(format!(".{field}"))),
        ModelError::DuplicateSatellite { index: s, .. } => ("duplicate_satellite", at(format!(".satellites[{s}].id"))),
        ModelError::NonMonotonicTime { .. } => ("non_monotonic_time", at(".t".into())),
        ModelError::PaperShape { .. } => ("invalid_tuning", at(".satellites".into())),
        ModelError::Tuning(t) => {
            return SessionError::InvalidEpoch { code: "invalid_tuning", error: tuning_error(t.clone()) };
        }
        _ => ("numerical_failure", at(String::new())),
    };
    SessionError::InvalidEpoch { code, error: FieldError::new(path, e.to_string()) }
}

fn initial<const D: usize>(config: &SessionConfig) -> Result<InitialEstimate<D>, FieldError> {
    let position = match &config.initial.position {
        Some(p) if p.len() != D => {
            return Err(FieldError::new("initial.position", format!("expected {D} components, got {}", p.len())));
        }
        Some(p) => SVector::<f64, D>::from_column_slice(p),
        None => SVector::<f64, D>::zeros(),
    };
    Ok(InitialEstimate { position, clock_bias_m: config.initial.clock_bias.unwrap_or(0.0) })
}

fn parameterisation(config: &SessionConfig) -> Parameterisation {
    match &config.tuning {
        Some(wire::Tuning::Paper { paper }) => Parameterisation::Paper(PaperTuning {
            k: paper.k,
            p0: paper.p0.to_spec(),
            q: paper.q.to_spec(),
            v: paper.v.to_spec(),
            alpha: paper.alpha.clone(),
        }),
        Some(wire::Tuning::Physical(p)) => Parameterisation::Physical(p.to_core()),
        None => Parameterisation::Physical(wire::PhysicalTuning::default().to_core()),
    }
}

fn build<const D: usize, const N: usize>(config: &SessionConfig) -> Result<ClockBiasObserver<D, N>, FieldError> {
    ClockBiasObserver::<D, N>::new(initial::<D>(config)?, parameterisation(config)).map_err(|e| match e {
        ModelError::Tuning(t) => tuning_error(t),
        ModelError::BadEpoch { field, problem } => FieldError::new(field, problem),
        other => FieldError::new("", other.to_string()),
    })
}

impl Session {
    /// Validate a session object and build its observer.
    pub fn new(config: SessionConfig) -> Result<Self, SessionError> {
        let observer = match (config.model, config.dimension) {
            (wire::Model::ClockBias, 2) => Observer::ClockBias2(build(&config).map_err(SessionError::InvalidConfig)?),
            (wire::Model::ClockBias, 3) => Observer::ClockBias3(build(&config).map_err(SessionError::InvalidConfig)?),
            (_, n) => {
                return Err(SessionError::InvalidConfig(FieldError::new(
                    "dimension",
                    format!("dimension must be 2 or 3, got {n}"),
                )));
            }
        };
        if config.frame == Frame::Ecef && config.dimension != 3 {
            return Err(SessionError::InvalidConfig(FieldError::new(
                "frame",
                "an Earth-fixed frame needs dimension 3",
            )));
        }
        let mut tolerance = UniquenessTolerance::DEFAULT;
        if let Some(t) = config.diagnostics.uniqueness_tolerance {
            if !(t.is_finite() && t > 0.0 && t < 1.0) {
                return Err(SessionError::InvalidConfig(FieldError::new(
                    "diagnostics.uniqueness_tolerance",
                    "must be a number in (0, 1)",
                )));
            }
            tolerance.relative = t;
        }
        Ok(Self {
            frame: config.frame,
            uniqueness_every: config.diagnostics.uniqueness_every.unwrap_or(1),
            tolerance,
            observer,
            config,
            counters: Counters::default(),
            last_fix: None,
        })
    }

    /// The session object it was created from.
    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    /// Counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The latest fix.
    pub fn last_fix(&self) -> Option<&wire::Fix> {
        self.last_fix.as_ref()
    }

    /// Time of the last accepted epoch.
    pub fn last_t(&self) -> Option<f64> {
        match &self.observer {
            Observer::ClockBias2(o) => o.last_t_s(),
            Observer::ClockBias3(o) => o.last_t_s(),
        }
    }

    /// Process a batch atomically: all epochs are applied, or none.
    pub fn process_batch(&mut self, epochs: &[wire::Epoch]) -> Result<Vec<wire::Fix>, SessionError> {
        let mut work = self.clone();
        let mut fixes = Vec::with_capacity(epochs.len());
        for (index, epoch) in epochs.iter().enumerate() {
            match work.process_one(epoch, index) {
                Ok(fix) => fixes.push(fix),
                Err(e) => {
                    self.counters.rejected_batches += 1;
                    return Err(e);
                }
            }
        }
        work.counters.batches += 1;
        work.last_fix = fixes.last().cloned().or(work.last_fix);
        *self = work;
        Ok(fixes)
    }

    fn process_one(&mut self, epoch: &wire::Epoch, index: usize) -> Result<wire::Fix, SessionError> {
        let convert = |e: FieldError| SessionError::InvalidEpoch {
            code: if e.message.starts_with("expected") { "wrong_dimension" } else { "invalid_value" },
            error: e.within(&format!("epochs[{index}]")),
        };
        let fix = match &mut self.observer {
            Observer::ClockBias2(o) => {
                let core = epoch.to_core::<2>().map_err(convert)?;
                let fix = o.process(&core).map_err(|e| model_error(index, e))?;
                let o = o.clone();
                self_fix(&o, &core, fix, Frame::Local, self.uniqueness_every, self.counters.epochs, self.tolerance)
            }
            Observer::ClockBias3(o) => {
                let core = epoch.to_core::<3>().map_err(convert)?;
                if self.frame == Frame::Auto {
                    let far = core.satellites.iter().all(|s| s.position.norm() > AUTO_ECEF_MIN_SOURCE_RADIUS_M);
                    self.frame = if far { Frame::Ecef } else { Frame::Local };
                }
                let fix = o.process(&core).map_err(|e| model_error(index, e))?;
                let o = o.clone();
                self_fix(&o, &core, fix, self.frame, self.uniqueness_every, self.counters.epochs, self.tolerance)
            }
        };
        self.counters.epochs += 1;
        Ok(fix)
    }
}

/// Assemble the wire fix with its diagnostics.
fn self_fix<const D: usize, const N: usize>(
    observer: &ClockBiasObserver<D, N>,
    epoch: &crate::observer::Epoch<D>,
    fix: crate::observer::ClockBiasFix<D>,
    frame: Frame,
    uniqueness_every: u32,
    epoch_count: u64,
    tolerance: UniquenessTolerance,
) -> wire::Fix {
    let cond = conditioning(observer.engine().covariance(), observer.last_process_weight());
    let positions: Vec<SVector<f64, D>> = epoch.satellites.iter().map(|s| s.position).collect();
    let ecef = frame == Frame::Ecef && D == 3;
    let (local, geodetic) = if ecef {
        let p3 = Vector3::new(fix.position[0], fix.position[1], fix.position[2]);
        let g = observability::ecef_to_geodetic(&p3);
        let r = observability::enu_rotation(&g);
        let local = SMatrix::<f64, D, D>::from_fn(|i, j| r[(i, j)]);
        (
            Some(local),
            Some(wire::Geodetic { latitude_deg: g.latitude_deg, longitude_deg: g.longitude_deg, height_m: g.height_m }),
        )
    } else {
        (None, None)
    };
    let dop = observability::dop(&fix.position, &positions, local.as_ref()).map(|d| wire::Dop {
        gdop: d.gdop,
        pdop: d.pdop,
        tdop: d.tdop,
        hdop: d.hdop,
        vdop: d.vdop,
    });
    let uniqueness = (uniqueness_every > 0 && epoch_count % u64::from(uniqueness_every) == 0).then(|| {
        wire::Uniqueness::from_core(&observability::uniqueness(&fix.position, &positions, fix.clock_bias_m, tolerance))
    });
    let innovation_rms = if fix.satellites.is_empty() {
        0.0
    } else {
        (fix.satellites.iter().map(|s| s.innovation_m * s.innovation_m).sum::<f64>() / fix.satellites.len() as f64)
            .sqrt()
    };
    wire::Fix {
        t: fix.t_s,
        position: fix.position.as_slice().to_vec(),
        clock_bias: fix.clock_bias_m,
        satellites_used: fix.satellites.iter().map(|s| s.id.clone()).collect(),
        residuals: fix
            .satellites
            .iter()
            .map(|s| wire::Residual { id: s.id.clone(), innovation: s.innovation_m, residual: s.residual_m })
            .collect(),
        sigma: wire::Sigma { position: fix.position_sigma_m.as_slice().to_vec(), clock_bias: fix.clock_bias_sigma_m },
        geodetic,
        diagnostics: wire::Diagnostics {
            p_eigen_min: cond.p_eigen_min,
            p_eigen_max: cond.p_eigen_max,
            p_condition: cond.p_condition,
            rate_bound: cond.rate_bound,
            innovation_rms,
            scale: observer.scale_m(),
            dop,
            uniqueness,
        },
    }
}
