//! The clock-bias model behind [`ModelSession`]: the supervised estimator (the Riccati
//! observer and its second stage, `observer::supervised`), its C1/C2 excitation tracker when
//! the session asks for one, and the assembly of its fixes — the output estimate is the second
//! stage's while it is engaged, the first stage's otherwise; the conditioning diagnostics are
//! always the Riccati observer's `P` (paper eq. (dV)); DOPs and the uniqueness report are those
//! of the epoch's pseudorange geometry at the output estimate.

use std::any::Any;

use nalgebra::{SVector, Vector3};

use super::convert;
use super::fix::{self, FixOutputs};
use super::model::{EpochInput, ModelSession, Refusal};
use crate::geodesy;
use crate::observability::conditioning::conditioning;
use crate::observability::excitation::{Condition, ExcitationTracker, Sample};
use crate::observer::epoch::MAX_CLOCK_GROUPS;
use crate::observer::linalg::{Matrix, Vector};
use crate::observer::refine::RefinedFix;
use crate::observer::supervised::SupervisedClockBias;
use crate::observer::{ClockBiasFix, ClockBiasObserver, Epoch};
use crate::persist::{persist_enum, persist_struct};
use crate::wire::{self, FieldError, Frame, SessionConfig};

/// Which receiver clock a range is biased by: clock groups in order of appearance, each labelled
/// by its satellite system (GPS with QZSS and SBAS, which keep GPS time; GLONASS; Galileo;
/// BeiDou; NavIC), or one clock for everything.
#[derive(Clone, Debug)]
struct ClockMap {
    /// One clock for every range.
    single: bool,
    labels: [Option<char>; MAX_CLOCK_GROUPS],
}

/// The satellite systems a range may name (`system`, or the letter of a GNSS id like `G05`).
const SYSTEMS: &str = "GRECJIS";
/// The label of ranges with no system: sources that are not GNSS satellites.
const NO_SYSTEM: char = '-';

impl ClockMap {
    fn new(config: &SessionConfig) -> Self {
        let single = matches!(config.tuning, Some(wire::Tuning::Paper { .. }))
            || config.clock_groups == Some(wire::ClockGroups::Single);
        Self { single, labels: [None; MAX_CLOCK_GROUPS] }
    }

    /// The system of a source: its `system` field, else the letter of a GNSS id (`G05`).
    fn system(id: &str, system: Option<&str>) -> Result<Option<char>, FieldError> {
        match system {
            Some(text) => {
                let mut chars = text.chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) if SYSTEMS.contains(c) => Ok(Some(c)),
                    // Echo a short value only: the message must not carry a megabyte back.
                    _ if text.len() > 8 => Err(FieldError::new(
                        "system",
                        format!("a {}-byte string is not a satellite system letter (one of G R E C J I S)", text.len()),
                    )),
                    _ => Err(FieldError::new(
                        "system",
                        format!("{text:?} is not a satellite system letter (one of G R E C J I S)"),
                    )),
                }
            }
            None => {
                let bytes = id.as_bytes();
                let gnss =
                    bytes.len() == 3 && SYSTEMS.contains(bytes[0] as char) && bytes[1..].iter().all(u8::is_ascii_digit);
                Ok(gnss.then(|| bytes[0] as char))
            }
        }
    }

    /// The clock group of a source, opening one for a new system.
    fn group(&mut self, id: &str, system: Option<&str>) -> Result<usize, FieldError> {
        let system = Self::system(id, system)?;
        if self.single {
            return Ok(0);
        }
        // QZSS and SBAS keep GPS time.
        let label = match system {
            Some('J' | 'S') => 'G',
            Some(c) => c,
            None => NO_SYSTEM,
        };
        if let Some(g) = self.labels.iter().position(|l| *l == Some(label)) {
            return Ok(g);
        }
        let free = self.labels.iter().position(Option::is_none).ok_or_else(|| {
            FieldError::new("system", format!("more than {MAX_CLOCK_GROUPS} satellite systems in one session"))
        })?;
        self.labels[free] = Some(label);
        Ok(free)
    }

    /// The group `clock_bias` is reported for: GPS's when seen, else the first one's.
    fn reference(&self, seen: impl Fn(usize) -> bool) -> usize {
        let gps = self.labels.iter().position(|l| *l == Some('G')).filter(|g| seen(*g));
        gps.unwrap_or_else(|| (0..MAX_CLOCK_GROUPS).find(|g| seen(*g)).unwrap_or(0))
    }
}

/// The estimator of a clock-bias session: the one-clock instance (first stage `N1 = D + 2`,
/// second `M1 = 2D + 2` states) until an epoch brings a second clock group, then the one with
/// room for every group (`N = D + 2G`, `M = 2D + 1 + G`) it is promoted to. The promotion
/// (`SupervisedClockBias::widen`) is exact: the groups not seen are inert in the wider
/// instance, so its fixes are, bit for bit, those of a session that ran it from the start —
/// at about half the cost per epoch while one clock is in use (GPS-only data).
/// The small instance is held inline (the session itself is boxed, and a copy per batch should
/// not cost a second allocation), the large one boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Estimator<const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize> {
    One(SupervisedClockBias<D, N1, M1>),
    /// Boxed: a session on one clock carries only the small instance.
    Several(Box<SupervisedClockBias<D, N, M>>),
}

/// `$body` with `$s` bound to the estimator's instance, whichever it is.
macro_rules! each {
    ($estimator:expr, $s:ident => $body:expr) => {
        match $estimator {
            Estimator::One($s) => $body,
            Estimator::Several($s) => $body,
        }
    };
}

/// What a fix reads off the stages besides their fixes.
struct StageFacts {
    conditioning: crate::observability::conditioning::Conditioning,
    scale_m: f64,
    clock_steps: u64,
    /// The second stage's resets, clock re-acquisitions and exclusions, when configured.
    second: Option<(u64, u64, u64)>,
}

impl<const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize> Estimator<D, N1, M1, N, M> {
    /// Promote to the several-group instance when `epoch` names a group the one-clock
    /// instance has no room for.
    fn make_room(&mut self, epoch: &Epoch<D>) {
        if let Self::One(one) = self
            && epoch.satellites.iter().any(|s| s.clock >= ClockBiasObserver::<D, N1>::GROUPS)
        {
            *self = Self::Several(Box::new(one.widen::<N, M>()));
        }
    }

    fn facts(&self) -> StageFacts {
        each!(self, s => {
            let first = s.first_stage();
            StageFacts {
                conditioning: match first.process_weight_eigen_min() {
                    Some(v_min) => crate::observability::conditioning::conditioning_with_v_min(
                        first.engine().covariance(),
                        v_min,
                        &first.active_states(),
                    ),
                    None => conditioning_of_active(
                        first.engine().covariance(),
                        first.last_process_weight(),
                        &first.active_states(),
                    ),
                },
                scale_m: first.scale_m(),
                clock_steps: first.clock_steps(),
                second: s.second_stage().map(|second| {
                    (second.resets(), second.clock_reacquisitions(), second.exclusions())
                }),
            }
        })
    }
}

/// A clock-bias session of dimension `D` ([`Estimator`]), the excitation tracker on the
/// one-clock embedding (`E = D + 2`).
#[derive(Clone, Debug)]
struct ClockBiasSession<
    const D: usize,
    const N1: usize,
    const M1: usize,
    const N: usize,
    const M: usize,
    const E: usize,
> {
    observer: Estimator<D, N1, M1, N, M>,
    /// On when the session gives `diagnostics.excitation_window_s` (boxed: off, it costs a
    /// pointer, not its room).
    excitation: Option<Box<ClockTracker<D, E>>>,
    clocks: ClockMap,
    /// σ of a range without its own (m), for the standardised residuals.
    range_sigma_m: f64,
}

/// Build the clock-bias model of a session object: one clock (`N1`, `M1`) until a second
/// group appears, then `N`, `M` (the same sizes for a one-clock session, which never promotes).
pub(crate) fn build<
    const D: usize,
    const N1: usize,
    const M1: usize,
    const N: usize,
    const M: usize,
    const E: usize,
>(
    config: &SessionConfig,
) -> Result<Box<dyn ModelSession>, FieldError> {
    build_starting::<D, N1, M1, N, M, E>(config, false)
}

/// [`build`], on the several-group instance from the start when `several` (tests: what the
/// promotion must reproduce).
pub(super) fn build_starting<
    const D: usize,
    const N1: usize,
    const M1: usize,
    const N: usize,
    const M: usize,
    const E: usize,
>(
    config: &SessionConfig,
    several: bool,
) -> Result<Box<dyn ModelSession>, FieldError> {
    let parameterisation = super::config::parameterisation(config);
    // The first stage's tuning is checked first: the second stage's defaults derive from it.
    if let crate::observer::Parameterisation::Physical(t) = &parameterisation {
        t.validate().map_err(super::config::tuning_error)?;
    }
    if matches!(parameterisation, crate::observer::Parameterisation::Paper(_))
        && config.clock_groups == Some(wire::ClockGroups::BySystem)
    {
        return Err(FieldError::with_code(
            wire::ErrorCode::InvalidTuning,
            "clock_groups",
            "the paper's tuning has one clock: by_system needs the physical tuning",
        ));
    }
    let refine = super::config::refinement(config, &parameterisation)?;
    let range_sigma_m = match &parameterisation {
        crate::observer::Parameterisation::Physical(t) => t.range_sigma_m,
        crate::observer::Parameterisation::Paper(_) => crate::observer::PhysicalTuning::DEFAULT.range_sigma_m,
    };
    let initial = super::config::initial::<D>(config)?;
    let observer = if several {
        Estimator::Several(Box::new(
            SupervisedClockBias::<D, N, M>::new(initial, parameterisation, refine)
                .map_err(super::config::setup_error)?,
        ))
    } else {
        Estimator::One(
            SupervisedClockBias::<D, N1, M1>::new(initial, parameterisation, refine)
                .map_err(super::config::setup_error)?,
        )
    };
    // A bad window is refused with the other diagnostics settings (`FixOutputs::new`).
    let window_s = super::config::excitation_window(config).ok();
    let excitation = window_s
        .filter(|_| config.diagnostics.excitation_window_s.is_some())
        .map(|w| Box::new(ClockTracker::<D, E>::new(w)));
    Ok(Box::new(ClockBiasSession::<D, N1, M1, N, M, E> {
        observer,
        excitation,
        clocks: ClockMap::new(config),
        range_sigma_m,
    }))
}

impl<const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize, const E: usize> ModelSession
    for ClockBiasSession<D, N1, M1, N, M, E>
{
    fn process(
        &mut self,
        epoch: EpochInput<'_>,
        outputs: &mut FixOutputs,
        epoch_count: u64,
    ) -> Result<wire::Fix, Refusal> {
        let (mut core, systems): (Epoch<D>, Vec<Option<&str>>) = match epoch {
            // An Earth-fixed epoch is this model's own type in 3-D; in 2-D it is refused as a
            // JSON epoch would be (its vectors have the wrong length).
            EpochInput::Earth(e) => match (e as &dyn Any).downcast_ref::<Epoch<D>>() {
                Some(same) => (same.clone(), vec![None; same.satellites.len()]),
                None => (convert::clock_epoch::<D>(&convert::wire_epoch(e, None))?, vec![None; e.satellites.len()]),
            },
            EpochInput::Wire(w) => {
                (convert::clock_epoch::<D>(w)?, w.satellites.iter().map(|s| s.system.as_deref()).collect())
            }
        };
        for (i, (s, system)) in core.satellites.iter_mut().zip(&systems).enumerate() {
            s.clock = self.clocks.group(&s.id, *system).map_err(|e| e.within(&format!("satellites[{i}]")))?;
        }
        let frame = outputs.decide_frame(core.satellites.iter().map(|s| &s.position))?;
        self.observer.make_room(&core);
        let (first, refined) = each!(&mut self.observer, s => s.process(&core))?;
        let facts = self.observer.facts();
        let scale_m = facts.scale_m;
        let mut fix = self.assemble(&core, first, refined, &facts, frame, outputs, epoch_count);
        fix.diagnostics.excitation = self.excitation.as_mut().map(|t| t.observe(&core, scale_m));
        Ok(fix)
    }

    fn last_t(&self) -> Option<f64> {
        each!(&self.observer, s => s.first_stage().last_t_s())
    }

    fn clone_box(&self) -> Box<dyn ModelSession> {
        Box::new(self.clone())
    }
}

impl<const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize, const E: usize>
    ClockBiasSession<D, N1, M1, N, M, E>
{
    /// The wire fix of an epoch with its diagnostics.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        &self,
        epoch: &Epoch<D>,
        fix: ClockBiasFix<D>,
        refined: Option<RefinedFix<D>>,
        facts: &StageFacts,
        frame: Frame,
        outputs: &mut FixOutputs,
        epoch_count: u64,
    ) -> wire::Fix {
        let cond = &facts.conditioning;
        let positions: Vec<SVector<f64, D>> = epoch.satellites.iter().map(|s| s.position).collect();
        let clocks: Vec<usize> = epoch.satellites.iter().map(|s| s.clock).collect();
        let (biases, covariance) = match &refined {
            Some(r) => (r.clock_biases_m, r.clock_covariance_m2),
            None => (fix.clock_biases_m, fix.clock_covariance_m2),
        };
        let reference = self.clocks.reference(|g| biases[g].is_some());
        let clock = biases[reference].unwrap_or((fix.clock_bias_m, fix.clock_bias_sigma_m));
        let position = refined.as_ref().map_or(fix.position, |r| r.position);
        let earth = outputs.earth(frame, &position);
        let dop = fix::dop(&position, &positions, &clocks, reference, earth.local.as_ref());
        let uniqueness = outputs.uniqueness(epoch_count, epoch.t_s, &position, &positions, &clocks, clock.0);
        let innovation_rms = if fix.satellites.is_empty() {
            0.0
        } else {
            (fix.satellites.iter().map(|s| s.innovation_m * s.innovation_m).sum::<f64>() / fix.satellites.len() as f64)
                .sqrt()
        };
        // Where each satellite stands in the fix's sky (Earth-fixed frame only): sky plots. The
        // local rotation is the fix's own (`earth.local`, at `position`), computed once.
        let at = |v: &SVector<f64, D>| Vector3::new(v[0], v[1], v[2]);
        let horizon = earth
            .local
            .as_ref()
            .filter(|_| earth.geodetic.is_some() && D == 3)
            .map(|r| nalgebra::Matrix3::from_fn(|i, j| r[(i, j)]));
        let sky = |i: usize, id: &str| -> Option<(f64, f64)> {
            let rotation = horizon.as_ref()?;
            // The fix's satellites are the epoch's, in order; the id search is the fallback.
            let satellite = epoch
                .satellites
                .get(i)
                .filter(|s| &*s.id == id)
                .or_else(|| epoch.satellites.iter().find(|s| &*s.id == id))?;
            let line_of_sight = at(&satellite.position) - at(&position);
            let (elevation, azimuth) = geodesy::elevation_azimuth_of_enu_deg(&(rotation * line_of_sight));
            // A thousandth of a degree is far finer than any plot; the fix stays small.
            let round = |deg: f64| (deg * 1e3).round() / 1e3;
            Some((round(elevation), round(azimuth) % 360.0))
        };
        let excluded = |i: usize| refined.as_ref().is_some_and(|r| r.excluded.contains(&i));
        let residual = |i: usize, first_stage: f64| refined.as_ref().map_or(first_stage, |r| r.residuals_m[i]);
        let axes = |m: &nalgebra::SMatrix<f64, D, D>| {
            (0..D).map(|j| m[(j, j)].max(0.0).sqrt()).collect::<crate::wire::Components>()
        };
        let sigma = match &refined {
            Some(r) => wire::Sigma {
                position: axes(&r.position_covariance),
                clock_bias: clock.1,
                clock_drift: Some(r.clock_drift_sigma_m_per_s),
                velocity: Some(axes(&r.velocity_covariance)),
            },
            None => wire::Sigma {
                position: fix.position_sigma_m.as_slice().into(),
                clock_bias: clock.1,
                clock_drift: None,
                velocity: None,
            },
        };
        let inter_system_biases = (0..MAX_CLOCK_GROUPS)
            .filter(|g| *g != reference && biases[*g].is_some())
            .filter_map(|g| {
                let label = self.clocks.labels[g]?;
                let (bg, _) = biases[g]?;
                let variance =
                    covariance[(g, g)] + covariance[(reference, reference)] - 2.0 * covariance[(g, reference)];
                Some((label.to_string(), wire::InterSystemBias { bias: bg - clock.0, sigma: variance.max(0.0).sqrt() }))
            })
            .collect();
        let refinement = facts.second.map(|(resets, clock_reacquisitions, exclusions)| wire::RefinementDiagnostics {
            engaged: refined.is_some(),
            nis: refined.as_ref().map(|r| r.nis).filter(|v| v.is_finite()),
            nis_gate: refined.as_ref().map(|r| r.nis_gate).filter(|v| v.is_finite()),
            applied: refined.as_ref().is_some_and(|r| r.applied),
            disagreement_m: refined.as_ref().map(|r| r.disagreement_m),
            resets,
            clock_reacquisitions,
            exclusions,
            riccati_position: fix.position.as_slice().into(),
            riccati_clock_bias: fix.clock_bias_m,
            riccati_clock_steps: facts.clock_steps,
            static_probability: refined.as_ref().and_then(|r| r.static_probability),
        });
        let (quality, applied) = match &refined {
            Some(r) if !r.applied => (wire::Quality::Predicted, false),
            Some(r) if r.coasting => (wire::Quality::Coasting, true),
            Some(_) => (wire::Quality::Refined, true),
            None => (wire::Quality::Riccati, true),
        };
        let ids = |keep: bool| -> Vec<std::sync::Arc<str>> {
            fix.satellites.iter().enumerate().filter(|(i, _)| excluded(*i) != keep).map(|(_, s)| s.id.clone()).collect()
        };
        wire::Fix {
            t: fix.t_s,
            position: position.as_slice().into(),
            clock_bias: clock.0,
            velocity_bias: None,
            clock_drift: refined.as_ref().map(|r| r.clock_drift_m_per_s),
            velocity: match &refined {
                Some(r) => Some(r.velocity.as_slice().into()),
                None => fix.velocity.map(|v| v.as_slice().into()),
            },
            inter_system_biases,
            stage: if refined.is_some() { wire::Stage::Refined } else { wire::Stage::Riccati },
            quality,
            applied,
            covariance: refined
                .as_ref()
                .map(|r| (0..D).map(|i| (0..D).map(|j| r.position_covariance[(i, j)]).collect()).collect()),
            satellites_used: ids(true),
            satellites_excluded: ids(false),
            residuals: fix
                .satellites
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let r = residual(i, s.residual_m);
                    let sigma = epoch.satellites[i].range_sigma_m.unwrap_or(self.range_sigma_m);
                    let sky = sky(i, &s.id);
                    wire::Residual {
                        id: s.id.clone(),
                        innovation: s.innovation_m,
                        residual: r,
                        standardised: Some(r / sigma).filter(|v| v.is_finite()),
                        range_rate_residual: refined.as_ref().and_then(|f| f.range_rate_residuals_m_per_s[i]),
                        azimuth_deg: sky.map(|(_, azimuth)| azimuth),
                        elevation_deg: sky.map(|(elevation, _)| elevation),
                    }
                })
                .collect(),
            sigma,
            geodetic: earth.geodetic,
            enu_error: earth.enu_error,
            nmea: None,
            diagnostics: wire::Diagnostics {
                dop,
                uniqueness,
                refinement,
                ..fix::conditioning_diagnostics(cond, innovation_rms, facts.scale_m)
            },
        }
    }
}

/// The conditioning of the first stage's `P` over the states in use (the clock groups not seen
/// yet are left out: their placeholder would dominate the spectrum).
fn conditioning_of_active<const N: usize>(
    p: &crate::observer::linalg::Matrix<N>,
    v: &crate::observer::linalg::Matrix<N>,
    active: &[bool; N],
) -> crate::observability::conditioning::Conditioning {
    if active.iter().all(|a| *a) {
        return conditioning(p, v);
    }
    crate::observability::conditioning::conditioning_masked(p, v, active)
}

/// C1, C2 and the observability Grammian of the clock-bias model, in coordinates normalised
/// by the observer's length scale `L` and about a reference point fixed at the first epoch
/// (the Grammian's rank does not depend on that choice): rows `[(c − zᵢ)ᵀ/L, 1, ȳᵢ/L]` with
/// unit weights, `A` with `uᵀ/L` in the s-row (docs/design.md §2).
#[derive(Clone, Debug)]
struct ClockTracker<const D: usize, const N: usize> {
    tracker: ExcitationTracker<D, N>,
    reference: Option<SVector<f64, D>>,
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
        let ranges: Vec<(String, f64)> = epoch.satellites.iter().map(|s| (s.id.to_string(), s.range_m)).collect();
        let sample = Sample { t_s: epoch.t_s, velocity: u, positions: &positions, directions: &[], ranges: &ranges };
        fix::excitation_to_wire(&self.tracker.observe_sample(&sample, &a, &information))
    }
}

// Snapshots (`crate::persist`): a session snapshotted on either instance comes back on it.
persist_enum!([const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize] Estimator<D, N1, M1, N, M> {
    0 => One(one: SupervisedClockBias<D, N1, M1>),
    1 => Several(several: Box<SupervisedClockBias<D, N, M>>),
});
persist_struct!([] ClockMap { single, labels });
persist_struct!(
    [const D: usize, const N1: usize, const M1: usize, const N: usize, const M: usize, const E: usize]
    ClockBiasSession<D, N1, M1, N, M, E> { observer, excitation, clocks, range_sigma_m }
);
persist_struct!([const D: usize, const N: usize] ClockTracker<D, N> { tracker, reference });

#[cfg(test)]
mod tests {
    use crate::session::Session;
    use crate::session::convert::wire_epoch;
    use crate::sim::{ScenarioConfig, generate_3d};
    use crate::wire;

    /// gnss-multi (GPS, Galileo, BeiDou with their inter-system biases), each epoch filtered by
    /// `keep(epoch index, system letter)`.
    fn multi(keep: impl Fn(usize, char) -> bool) -> Vec<wire::Epoch> {
        let cfg = ScenarioConfig { duration_s: 90.0, ..ScenarioConfig::default_for("gnss-multi").unwrap() };
        generate_3d("gnss-multi", &cfg)
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let mut epoch = e.epoch.clone();
                epoch.satellites.retain(|s| keep(i, s.id.chars().next().unwrap()));
                wire_epoch(&epoch, None)
            })
            .collect()
    }

    /// Every fix as JSON text (every bit of every number), in batches of 7 epochs (a copy per
    /// batch, as the service runs it).
    fn fixes(mut session: Session, epochs: &[wire::Epoch]) -> (Vec<String>, Session) {
        let mut out = Vec::new();
        for batch in epochs.chunks(7) {
            out.extend(session.process_batch(batch).unwrap().iter().map(|f| serde_json::to_string(f).unwrap()));
        }
        (out, session)
    }

    /// The default (by-system) session against the same session on the several-clock instance
    /// from the start: the same fixes, bit for bit; and whether the default one was promoted.
    fn promoted_matches_several(config: &str, epochs: &[wire::Epoch]) -> bool {
        let config: wire::SessionConfig = wire::decode(config).unwrap();
        let (promoted, session) = fixes(Session::new(config.clone()).unwrap(), epochs);
        let (several, _) = fixes(Session::with_several_clocks_from_the_start(config).unwrap(), epochs);
        assert_eq!(promoted.len(), epochs.len());
        for (i, (a, b)) in promoted.iter().zip(&several).enumerate() {
            assert_eq!(a, b, "fix {i}");
        }
        format!("{:?}", session.model).contains("Several(")
    }

    const DEFAULT: &str = r#"{"model": "clock_bias", "dimension": 3}"#;
    /// Started near the receiver: the first stage's prior couples position and every opened `s_g`.
    const NEAR: &str = r#"{"model": "clock_bias", "dimension": 3, "frame": "ecef",
        "initial": {"position": [4.0e6, 3.0e5, 4.9e6], "clock_bias": 50}}"#;

    /// GPS alone for 20 epochs, then Galileo, then BeiDou at 45: each appearance promotes (the
    /// first) or opens a group, and every fix is the several-clock instance's.
    #[test]
    fn systems_appearing_later_give_the_fixes_of_the_several_clock_instance() {
        let epochs = multi(|i, system| system == 'G' || (system == 'E' && i >= 20) || (system == 'C' && i >= 45));
        assert!(promoted_matches_several(DEFAULT, &epochs));
        assert!(promoted_matches_several(NEAR, &epochs));
    }

    /// Galileo gone for epochs 30–49 and back, BeiDou only from 60: the group stays open while
    /// unseen, the fixes are still the several-clock instance's.
    #[test]
    fn a_system_disappearing_and_reappearing_gives_the_fixes_of_the_several_clock_instance() {
        let epochs = multi(|i, system| match system {
            'E' => !(30..50).contains(&i),
            'C' => i >= 60,
            _ => true,
        });
        assert!(promoted_matches_several(DEFAULT, &epochs));
        let late = multi(|i, system| system == 'G' || (system == 'E' && (10..30).contains(&i)) || i >= 70);
        assert!(promoted_matches_several(DEFAULT, &late));
    }

    /// Every system from the first epoch (promoted before it), and GPS alone (never promoted).
    #[test]
    fn all_systems_at_once_and_gps_alone_match_too() {
        assert!(promoted_matches_several(DEFAULT, &multi(|_, _| true)));
        assert!(!promoted_matches_several(DEFAULT, &multi(|_, system| system == 'G')));
        assert!(!promoted_matches_several(NEAR, &multi(|_, system| system == 'G')));
    }
}
