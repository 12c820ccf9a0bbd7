//! One observer session: configuration, observer state, counters. A synchronous API with
//! no async, no HTTP and no I/O — the CLI and the server both drive it.
//!
//! Batches are atomic: [`Session::process_batch`] works on a copy and commits only if every
//! epoch was accepted, so a rejected batch leaves the session exactly as it was.

use nalgebra::{SMatrix, SVector, Vector3};

use crate::geodesy;
use crate::observability::{self, UniquenessTolerance, conditioning::conditioning};
use crate::observer::refine::{RefineTuning, RefinedFix};
use crate::observer::supervised::SupervisedClockBias;
use crate::observer::{InitialEstimate, ModelError, PaperTuning, Parameterisation, TuningError};
use crate::wire::{self, FieldError, Frame, SessionConfig};

mod position;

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
// The 3-D variant is ~30% larger than the 2-D one; boxing would add an allocation to every
// batch's copy of the session for nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Observer {
    ClockBias2(SupervisedClockBias<2, 4>),
    ClockBias3(SupervisedClockBias<3, 5>),
    /// The paper's direction and range models (any dimension), behind one interface.
    Position(Box<dyn position::PositionSession>),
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

/// The reference point of `output.reference_position`, with the east-north-up rotation at
/// it, computed once.
#[derive(Clone, Copy, Debug)]
struct Reference {
    ecef: Vector3<f64>,
    enu: nalgebra::Matrix3<f64>,
}

impl Reference {
    /// `enu_error` of an ECEF position: the offset rotated into the reference's local frame.
    fn error(&self, position: &Vector3<f64>) -> wire::EnuError {
        let offset = position - self.ecef;
        let e = self.enu * offset;
        wire::EnuError { east: e.x, north: e.y, up: e.z, horizontal: e.x.hypot(e.y), distance: offset.norm() }
    }
}

/// The EGM96 undulation at the last place it was computed: ~1 ms to compute, so reused while
/// the fixes stay within [`geodesy::GEOID_RECOMPUTE_DISTANCE_M`] of that place.
#[derive(Clone, Copy, Debug, Default)]
struct GeoidCache {
    at: Option<Vector3<f64>>,
    undulation_m: f64,
}

impl GeoidCache {
    /// N at `position` (ECEF) with geodetic coordinates `g`.
    fn undulation(&mut self, position: &Vector3<f64>, g: &geodesy::Geodetic) -> Option<f64> {
        let near = |at: &Vector3<f64>| (at - position).norm() < geodesy::GEOID_RECOMPUTE_DISTANCE_M;
        if !self.at.as_ref().is_some_and(near) {
            self.undulation_m = geodesy::geoid_undulation_m(g.latitude_deg, g.longitude_deg)?;
            self.at = Some(*position);
        }
        Some(self.undulation_m)
    }
}

/// Radius below which an ECEF reference point is refused: it would lie deep inside the Earth
/// (the lowest surface is ~6351 km from the centre), which is what latitude/longitude/height
/// or kilometres given as ECEF metres look like.
const MIN_REFERENCE_RADIUS_M: f64 = 6.0e6;
/// Radius above which it is refused: beyond geostationary orbit (42 164 km), which is what
/// millimetres or centimetres given as metres look like.
const MAX_REFERENCE_RADIUS_M: f64 = 5.0e7;

/// Check `output` against the model, dimension and frame; the reference point, if any.
fn output_settings(config: &SessionConfig) -> Result<(Option<Reference>, bool), FieldError> {
    let Some(output) = &config.output else {
        return Ok((None, false));
    };
    let earth_fixed = config.model == wire::Model::ClockBias && config.dimension == 3 && config.frame != Frame::Local;
    let needs_earth_fixed = |field: &str| {
        FieldError::new(
            format!("output.{field}"),
            "needs an Earth-fixed frame: model clock_bias, dimension 3, frame ecef or auto",
        )
    };
    let reference = match &output.reference_position {
        None => None,
        Some(_) if !earth_fixed => return Err(needs_earth_fixed("reference_position")),
        Some(p) if p.len() != 3 => {
            return Err(FieldError::new(
                "output.reference_position",
                format!("expected 3 components (ECEF x, y, z in metres), got {}", p.len()),
            ));
        }
        Some(p) => {
            let ecef = Vector3::new(p[0], p[1], p[2]);
            if !ecef.iter().all(|v| v.is_finite())
                || !(MIN_REFERENCE_RADIUS_M..=MAX_REFERENCE_RADIUS_M).contains(&ecef.norm())
            {
                return Err(FieldError::new(
                    "output.reference_position",
                    format!(
                        "must be ECEF metres, {:.0} to {:.0} km from the Earth's centre (not latitude/longitude, \
                         not kilometres or millimetres)",
                        MIN_REFERENCE_RADIUS_M / 1e3,
                        MAX_REFERENCE_RADIUS_M / 1e3
                    ),
                ));
            }
            Some(Reference { ecef, enu: geodesy::enu_rotation(&geodesy::ecef_to_geodetic(&ecef)) })
        }
    };
    let nmea = output.nmea.unwrap_or(false);
    if nmea && !earth_fixed {
        return Err(needs_earth_fixed("nmea"));
    }
    Ok((reference, nmea))
}

/// One observer session.
#[derive(Clone, Debug)]
pub struct Session {
    config: SessionConfig,
    observer: Observer,
    frame: Frame,
    /// `output.reference_position`.
    reference: Option<Reference>,
    /// `output.nmea`.
    nmea: bool,
    /// The geoid under the latest Earth-fixed fixes.
    geoid: GeoidCache,
    uniqueness_every: u32,
    tolerance: UniquenessTolerance,
    counters: Counters,
    last_fix: Option<wire::Fix>,
    /// C1, C2 and the Grammian for the clock-bias model (the position models keep theirs).
    clock_excitation: position::ClockExcitation,
}

pub(crate) fn tuning_error(e: TuningError) -> FieldError {
    let field = match &e {
        TuningError::NonFinite { field }
        | TuningError::OutOfRange { field, .. }
        | TuningError::WrongShape { field, .. }
        | TuningError::NotPositive { field, .. } => *field,
    };
    FieldError::new(format!("tuning.{field}").trim_end_matches('.').to_string(), e.to_string())
}

pub(crate) fn model_error(index: usize, e: ModelError) -> SessionError {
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

/// The second stage's tuning, or `None` for the pure observer.
fn refinement(config: &SessionConfig, parameterisation: &Parameterisation) -> Result<Option<RefineTuning>, FieldError> {
    let r = config.refinement.clone().unwrap_or_default();
    let (sigma, walk) = match parameterisation {
        Parameterisation::Physical(t) => (t.range_sigma_m, t.position_random_walk_m2_per_s),
        Parameterisation::Paper(_) => {
            let d = crate::observer::PhysicalTuning::DEFAULT;
            (d.range_sigma_m, d.position_random_walk_m2_per_s)
        }
    };
    let enabled = r.enabled.unwrap_or(matches!(parameterisation, Parameterisation::Physical(_)));
    if !enabled {
        return Ok(None);
    }
    let mut t = RefineTuning::for_ranges(sigma, walk);
    t.clock_random_walk_m2_per_s = r.clock_random_walk_m2_per_s.unwrap_or(t.clock_random_walk_m2_per_s);
    t.drift_random_walk_m2_per_s3 = r.drift_random_walk_m2_per_s3.unwrap_or(t.drift_random_walk_m2_per_s3);
    t.initial_drift_sigma_m_per_s = r.initial_drift_sigma_m_per_s.unwrap_or(t.initial_drift_sigma_m_per_s);
    t.gate_sigmas = r.gate_sigmas.unwrap_or(t.gate_sigmas);
    t.disagreement_floor_m = r.disagreement_floor_m.unwrap_or(t.disagreement_floor_m);
    t.validate().map_err(|field| FieldError::new(format!("refinement.{field}"), "must be a finite positive number"))?;
    Ok(Some(t))
}

fn build<const D: usize, const N: usize>(config: &SessionConfig) -> Result<SupervisedClockBias<D, N>, FieldError> {
    let parameterisation = parameterisation(config);
    // The first stage's tuning is checked first: the second stage's defaults derive from it.
    if let Parameterisation::Physical(t) = &parameterisation {
        t.validate().map_err(tuning_error)?;
    }
    let refine = refinement(config, &parameterisation)?;
    SupervisedClockBias::<D, N>::new(initial::<D>(config)?, parameterisation, refine).map_err(|e| match e {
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
            (model, 2 | 3) if model != wire::Model::ClockBias => {
                Observer::Position(position::build(&config).map_err(SessionError::InvalidConfig)?)
            }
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
        let window_s = position::excitation_window(&config).map_err(SessionError::InvalidConfig)?;
        let (reference, nmea) = output_settings(&config).map_err(SessionError::InvalidConfig)?;
        Ok(Self {
            reference,
            nmea,
            geoid: GeoidCache::default(),
            clock_excitation: position::ClockExcitation::new(&config, window_s),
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
            Observer::ClockBias2(o) => o.first_stage().last_t_s(),
            Observer::ClockBias3(o) => o.first_stage().last_t_s(),
            Observer::Position(o) => o.last_t(),
        }
    }

    /// Process a batch atomically: all epochs are applied, or none.
    pub fn process_batch(&mut self, epochs: &[wire::Epoch]) -> Result<Vec<wire::Fix>, SessionError> {
        let mut work = self.clone();
        let mut fixes = Vec::with_capacity(epochs.len());
        for (index, epoch) in epochs.iter().enumerate() {
            match work.process_one(epoch, index) {
                Ok(mut fix) => {
                    // Every fix has a geodetic position when `nmea` is on (`output_settings` and
                    // the frame-auto refusal see to it).
                    debug_assert!(!work.nmea || fix.geodetic.is_some());
                    if work.nmea {
                        let previous = fixes.last().or(work.last_fix.as_ref());
                        fix.nmea = Some(crate::gnss::output::nmea_sentences(&fix, previous));
                    }
                    fixes.push(fix);
                }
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

    fn fix_context(&self, frame: Frame) -> FixContext {
        FixContext {
            frame,
            uniqueness_every: self.uniqueness_every,
            epoch_count: self.counters.epochs,
            tolerance: self.tolerance,
            reference: self.reference,
        }
    }

    fn process_one(&mut self, epoch: &wire::Epoch, index: usize) -> Result<wire::Fix, SessionError> {
        let convert = |e: FieldError| SessionError::InvalidEpoch {
            code: if e.message.starts_with("expected") { "wrong_dimension" } else { "invalid_value" },
            error: e.within(&format!("epochs[{index}]")),
        };
        let mut context = self.fix_context(self.frame);
        let fix = match &mut self.observer {
            Observer::ClockBias2(o) => {
                let core = epoch.to_core::<2>().map_err(convert)?;
                let (fix, refined) = o.process(&core).map_err(|e| model_error(index, e))?;
                context.frame = Frame::Local;
                let mut fix = self_fix(o, &core, fix, refined, context, &mut self.geoid);
                fix.diagnostics.excitation = self.clock_excitation.observe2(&core, o.first_stage().scale_m());
                fix
            }
            Observer::ClockBias3(o) => {
                let core = epoch.to_core::<3>().map_err(convert)?;
                if self.frame == Frame::Auto {
                    let far = core.satellites.iter().all(|s| s.position.norm() > AUTO_ECEF_MIN_SOURCE_RADIUS_M);
                    self.frame = if far { Frame::Ecef } else { Frame::Local };
                    if !far && (self.reference.is_some() || self.nmea) {
                        return Err(SessionError::InvalidEpoch {
                            code: "invalid_value",
                            error: FieldError::new(
                                format!("epochs[{index}].satellites"),
                                format!(
                                    "sources within {:.0} km of the origin make the frame local, but the \
                                     session's output (reference_position, nmea) needs an Earth-fixed one: create \
                                     the session with frame ecef and ECEF sources, or without output",
                                    AUTO_ECEF_MIN_SOURCE_RADIUS_M / 1e3
                                ),
                            ),
                        });
                    }
                }
                let (fix, refined) = o.process(&core).map_err(|e| model_error(index, e))?;
                context.frame = self.frame;
                let mut fix = self_fix(o, &core, fix, refined, context, &mut self.geoid);
                fix.diagnostics.excitation = self.clock_excitation.observe3(&core, o.first_stage().scale_m());
                fix
            }
            Observer::Position(o) => o.process(epoch, index)?,
        };
        self.counters.epochs += 1;
        Ok(fix)
    }
}

/// What the diagnostics of a fix depend on besides the observer and the epoch.
#[derive(Clone, Copy)]
struct FixContext {
    frame: Frame,
    uniqueness_every: u32,
    epoch_count: u64,
    tolerance: UniquenessTolerance,
    reference: Option<Reference>,
}

/// Assemble the wire fix with its diagnostics. The output estimate is the second stage's when
/// it is engaged, the first stage's otherwise; the conditioning diagnostics are always the
/// Riccati observer's `P` (paper eq. (dV)).
fn self_fix<const D: usize, const N: usize>(
    observer: &SupervisedClockBias<D, N>,
    epoch: &crate::observer::Epoch<D>,
    fix: crate::observer::ClockBiasFix<D>,
    refined: Option<RefinedFix<D>>,
    context: FixContext,
    geoid: &mut GeoidCache,
) -> wire::Fix {
    let first = observer.first_stage();
    let cond = conditioning(first.engine().covariance(), first.last_process_weight());
    let positions: Vec<SVector<f64, D>> = epoch.satellites.iter().map(|s| s.position).collect();
    let (position, clock_bias) = match &refined {
        Some(r) => (r.position, r.clock_bias_m),
        None => (fix.position, fix.clock_bias_m),
    };
    let ecef = context.frame == Frame::Ecef && D == 3;
    let (local, geodetic, enu_error) = if ecef {
        let p3 = Vector3::new(position[0], position[1], position[2]);
        let g = geodesy::ecef_to_geodetic(&p3);
        let r = geodesy::enu_rotation(&g);
        let local = SMatrix::<f64, D, D>::from_fn(|i, j| r[(i, j)]);
        let undulation = geoid.undulation(&p3, &g);
        (
            Some(local),
            Some(wire::Geodetic {
                latitude_deg: g.latitude_deg,
                longitude_deg: g.longitude_deg,
                height_m: g.height_m,
                geoid_undulation_m: undulation,
                height_msl_m: undulation.map(|n| g.height_m - n),
            }),
            context.reference.map(|reference| reference.error(&p3)),
        )
    } else {
        (None, None, None)
    };
    let dop = observability::dop(&position, &positions, local.as_ref()).map(|d| wire::Dop {
        gdop: d.gdop,
        pdop: d.pdop,
        tdop: d.tdop,
        hdop: d.hdop,
        vdop: d.vdop,
    });
    let uniqueness = (context.uniqueness_every > 0 && context.epoch_count % u64::from(context.uniqueness_every) == 0)
        .then(|| {
            wire::Uniqueness::from_core(&observability::uniqueness(
                &position,
                &positions,
                clock_bias,
                context.tolerance,
            ))
        });
    let innovation_rms = if fix.satellites.is_empty() {
        0.0
    } else {
        (fix.satellites.iter().map(|s| s.innovation_m * s.innovation_m).sum::<f64>() / fix.satellites.len() as f64)
            .sqrt()
    };
    let excluded = |i: usize| refined.as_ref().is_some_and(|r| r.excluded.contains(&i));
    let residual = |i: usize, first_stage: f64| refined.as_ref().map_or(first_stage, |r| r.residuals_m[i]);
    let sigma = match &refined {
        Some(r) => wire::Sigma {
            position: (0..D).map(|j| r.position_covariance[(j, j)].max(0.0).sqrt()).collect(),
            clock_bias: r.clock_bias_sigma_m,
            clock_drift: Some(r.clock_drift_sigma_m_per_s),
        },
        None => wire::Sigma {
            position: fix.position_sigma_m.as_slice().to_vec(),
            clock_bias: fix.clock_bias_sigma_m,
            clock_drift: None,
        },
    };
    let refinement = observer.second_stage().map(|second| wire::RefinementDiagnostics {
        engaged: refined.is_some(),
        nis: refined.as_ref().map(|r| r.nis).filter(|v| v.is_finite()),
        nis_gate: refined.as_ref().map(|r| r.nis_gate).filter(|v| v.is_finite()),
        applied: refined.as_ref().is_some_and(|r| r.applied),
        disagreement_m: refined.as_ref().map(|r| r.disagreement_m),
        resets: second.resets(),
        clock_reacquisitions: second.clock_reacquisitions(),
        exclusions: second.exclusions(),
        riccati_position: fix.position.as_slice().to_vec(),
        riccati_clock_bias: fix.clock_bias_m,
    });
    wire::Fix {
        t: fix.t_s,
        position: position.as_slice().to_vec(),
        clock_bias,
        velocity_bias: None,
        clock_drift: refined.as_ref().map(|r| r.clock_drift_m_per_s),
        stage: if refined.is_some() { wire::Stage::Refined } else { wire::Stage::Riccati },
        covariance: refined
            .as_ref()
            .map(|r| (0..D).map(|i| (0..D).map(|j| r.position_covariance[(i, j)]).collect()).collect()),
        satellites_used: fix
            .satellites
            .iter()
            .enumerate()
            .filter(|(i, _)| !excluded(*i))
            .map(|(_, s)| s.id.clone())
            .collect(),
        satellites_excluded: fix
            .satellites
            .iter()
            .enumerate()
            .filter(|(i, _)| excluded(*i))
            .map(|(_, s)| s.id.clone())
            .collect(),
        residuals: fix
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| wire::Residual {
                id: s.id.clone(),
                innovation: s.innovation_m,
                residual: residual(i, s.residual_m),
            })
            .collect(),
        sigma,
        geodetic,
        enu_error,
        nmea: None,
        diagnostics: wire::Diagnostics {
            dop,
            uniqueness,
            refinement,
            ..position::conditioning_diagnostics(&cond, innovation_rms, first.scale_m())
        },
    }
}
