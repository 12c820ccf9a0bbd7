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
use crate::observer::linalg::{Matrix, Vector};
use crate::observer::refine::RefinedFix;
use crate::observer::supervised::SupervisedClockBias;
use crate::observer::{ClockBiasFix, Epoch};
use crate::wire::{self, FieldError, Frame, SessionConfig};

/// A clock-bias session of dimension `D`, state size `N = D + 2`.
#[derive(Clone, Debug)]
struct ClockBiasSession<const D: usize, const N: usize> {
    observer: SupervisedClockBias<D, N>,
    /// On when the session gives `diagnostics.excitation_window_s`.
    excitation: Option<ClockTracker<D, N>>,
}

/// Build the clock-bias model of a session object.
pub(crate) fn build<const D: usize, const N: usize>(
    config: &SessionConfig,
) -> Result<Box<dyn ModelSession>, FieldError> {
    let parameterisation = super::config::parameterisation(config);
    // The first stage's tuning is checked first: the second stage's defaults derive from it.
    if let crate::observer::Parameterisation::Physical(t) = &parameterisation {
        t.validate().map_err(super::config::tuning_error)?;
    }
    let refine = super::config::refinement(config, &parameterisation)?;
    let observer = SupervisedClockBias::<D, N>::new(super::config::initial::<D>(config)?, parameterisation, refine)
        .map_err(super::config::setup_error)?;
    // A bad window is refused with the other diagnostics settings (`FixOutputs::new`).
    let window_s = super::config::excitation_window(config).ok();
    let excitation = window_s.filter(|_| config.diagnostics.excitation_window_s.is_some()).map(ClockTracker::new);
    Ok(Box::new(ClockBiasSession { observer, excitation }))
}

impl<const D: usize, const N: usize> ModelSession for ClockBiasSession<D, N> {
    fn process(
        &mut self,
        epoch: EpochInput<'_>,
        outputs: &mut FixOutputs,
        epoch_count: u64,
    ) -> Result<wire::Fix, Refusal> {
        let converted;
        let core: &Epoch<D> = match epoch {
            // An Earth-fixed epoch is this model's own type in 3-D; in 2-D it is refused as a
            // JSON epoch would be (its vectors have the wrong length).
            EpochInput::Earth(e) => match (e as &dyn Any).downcast_ref::<Epoch<D>>() {
                Some(same) => same,
                None => {
                    converted = convert::clock_epoch::<D>(&convert::wire_epoch(e, None))?;
                    &converted
                }
            },
            EpochInput::Wire(w) => {
                converted = convert::clock_epoch::<D>(w)?;
                &converted
            }
        };
        let frame = outputs.decide_frame(core.satellites.iter().map(|s| &s.position))?;
        let (first, refined) = self.observer.process(core)?;
        let mut fix = self.assemble(core, first, refined, frame, outputs, epoch_count);
        let scale_m = self.observer.first_stage().scale_m();
        fix.diagnostics.excitation = self.excitation.as_mut().map(|t| t.observe(core, scale_m));
        Ok(fix)
    }

    fn last_t(&self) -> Option<f64> {
        self.observer.first_stage().last_t_s()
    }

    fn clone_box(&self) -> Box<dyn ModelSession> {
        Box::new(self.clone())
    }
}

impl<const D: usize, const N: usize> ClockBiasSession<D, N> {
    /// The wire fix of an epoch with its diagnostics.
    fn assemble(
        &self,
        epoch: &Epoch<D>,
        fix: ClockBiasFix<D>,
        refined: Option<RefinedFix<D>>,
        frame: Frame,
        outputs: &mut FixOutputs,
        epoch_count: u64,
    ) -> wire::Fix {
        let first = self.observer.first_stage();
        let cond = conditioning(first.engine().covariance(), first.last_process_weight());
        let positions: Vec<SVector<f64, D>> = epoch.satellites.iter().map(|s| s.position).collect();
        let (position, clock_bias) = match &refined {
            Some(r) => (r.position, r.clock_bias_m),
            None => (fix.position, fix.clock_bias_m),
        };
        let earth = outputs.earth(frame, &position);
        let dop = fix::dop(&position, &positions, earth.local.as_ref());
        let uniqueness = outputs.uniqueness(epoch_count, &position, &positions, clock_bias);
        let innovation_rms = if fix.satellites.is_empty() {
            0.0
        } else {
            (fix.satellites.iter().map(|s| s.innovation_m * s.innovation_m).sum::<f64>() / fix.satellites.len() as f64)
                .sqrt()
        };
        // Where each satellite stands in the fix's sky (Earth-fixed frame only): sky plots.
        let sky = |id: &str| -> Option<(f64, f64)> {
            if earth.geodetic.is_none() || D != 3 {
                return None;
            }
            let satellite = epoch.satellites.iter().find(|s| s.id == id)?;
            let at = |v: &SVector<f64, D>| Vector3::new(v[0], v[1], v[2]);
            let (elevation, azimuth) = geodesy::elevation_azimuth_deg(&at(&position), &at(&satellite.position));
            // A thousandth of a degree is far finer than any plot; the fix stays small.
            let round = |deg: f64| (deg * 1e3).round() / 1e3;
            Some((round(elevation), round(azimuth) % 360.0))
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
        let refinement = self.observer.second_stage().map(|second| wire::RefinementDiagnostics {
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
        let ids = |keep: bool| -> Vec<String> {
            fix.satellites.iter().enumerate().filter(|(i, _)| excluded(*i) != keep).map(|(_, s)| s.id.clone()).collect()
        };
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
            satellites_used: ids(true),
            satellites_excluded: ids(false),
            residuals: fix
                .satellites
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let sky = sky(&s.id);
                    wire::Residual {
                        id: s.id.clone(),
                        innovation: s.innovation_m,
                        residual: residual(i, s.residual_m),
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
                ..fix::conditioning_diagnostics(&cond, innovation_rms, first.scale_m())
            },
        }
    }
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
        let ranges: Vec<(String, f64)> = epoch.satellites.iter().map(|s| (s.id.clone(), s.range_m)).collect();
        let sample = Sample { t_s: epoch.t_s, velocity: u, positions: &positions, directions: &[], ranges: &ranges };
        fix::excitation_to_wire(&self.tracker.observe_sample(&sample, &a, &information))
    }
}
