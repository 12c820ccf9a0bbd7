//! The second stage: a locally optimal filter on the original pseudorange model, supervised by
//! the globally convergent Riccati observer.
//!
//! # Why
//! The paper's exact linearisation treats `s = ½|x|² − cᵀx − ½b²` as a free state. That is what
//! makes the clock-bias observer converge from anywhere, and it is also what dilutes its
//! estimate at GNSS scale (docs/design.md §2: position dilution ~83 against 2 for pseudorange
//! least squares on the same satellites). The classical solvers have the opposite profile:
//! locally optimal, but they need a start near the answer and can lock onto the mirror solution.
//!
//! # What
//! An interacting multiple model (IMM, Blom & Bar-Shalom) of iterated extended Kalman filters
//! on `Z = [x − o, v, d, b₀ … b_{G−1}]` ([`super::kinematic`]: position, velocity, clock drift,
//! one clock bias per clock group), with pseudoranges and, when given, pseudorange rates
//! (Doppler) as measurements, each with its own σ. The modes are the receiver's motion
//! ([`ReceiverDynamics`]): `static` (`v ≡ 0`) and constant velocity driven by white
//! acceleration; `auto`, the default, runs both, so a static receiver is estimated as one (its
//! Cramér–Rao efficiency kept) and a car is followed as one, the mode probabilities switching
//! within an epoch or two of a start or a stop. A named preset runs its one mode.
//!
//! # Supervision (the guarantees and their limits: `docs/refinement.md`)
//! * It is engaged from the first stage's estimate: Gauss–Newton from there gives the snapshot
//!   solution, accepted when it explains the ranges (post-fit RMS within
//!   [`RefineTuning::engage_residual_m`]) and agrees with the first stage (the supervision
//!   gate) — so it never starts from a guess a classical solver would have to be given.
//! * Every epoch its normalised innovation squared (NIS, χ² with one degree of freedom per
//!   measurement) is tested at [`NIS_GATE_PROBABILITY`] — the epoch passes when one mode
//!   explains it — and its position is compared with the first stage's (beyond `gate_sigmas`
//!   combined 1-σ and [`RefineTuning::disagreement_floor_m`]). A failing epoch is not applied
//!   ("strike": the fix is the prediction, its σ grown, and says so), unless re-acquiring the
//!   clock (position kept, every clock loosened alike) makes the epoch pass — a receiver clock
//!   step — or excluding up to [`MAX_EXCLUSIONS`] satellites does (fault exclusion).
//!   [`STRIKES_TO_RESET`] strikes in a row re-engage the stage from a new snapshot, and only
//!   from one: while no snapshot is possible (too few satellites) the stage keeps predicting
//!   rather than hand the output to a first stage it cannot check.
//! * Fewer satellites than a snapshot needs are still applied (the motion model carries the
//!   rest): the fix says it is coasting.
//! * The first stage never depends on the second, so its global exponential convergence (paper
//!   Lemma "proposition") is untouched.

use nalgebra::{SMatrix, SVector};

use super::engine::{EngineError, RiccatiEngine};
use super::epoch::{Epoch, MAX_CLOCK_GROUPS};
use super::kinematic::{self, ClockNoise, Fit, Groups, Layout, Motion, Noise};
use super::linalg::{self, Matrix, Vector, symmetrize};
use crate::persist::{persist_enum, persist_struct};

/// Probability of the NIS gate: an epoch whose NIS exceeds the χ² quantile at this probability
/// is a strike. At 1 − 10⁻⁴ a consistent filter strikes once in 10 000 epochs.
pub const NIS_GATE_PROBABILITY: f64 = 1.0 - 1e-4;
/// Standard-normal quantile of [`NIS_GATE_PROBABILITY`].
const NIS_GATE_Z: f64 = 3.719;
/// Satellites fault exclusion may remove from one epoch at most.
pub const MAX_EXCLUSIONS: usize = 3;
/// Consecutive strikes after which the stage is re-engaged from a snapshot.
pub const STRIKES_TO_RESET: u32 = 3;
/// Common-mode σ added to the clocks when they are re-acquired after a jump (m; ~33 ms).
const REACQUIRE_CLOCK_SIGMA_M: f64 = 1.0e7;
/// Mean time the receiver stays in a motion mode (s): the IMM's switching prior.
pub const MODE_DWELL_S: f64 = 3600.0;
/// Floor of a mode probability: a mode never dies, the receiver may always start or stop.
const MODE_PROBABILITY_FLOOR: f64 = 1e-6;

/// How the receiver may move: the presets of the session's `dynamics`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ReceiverDynamics {
    /// It does not move.
    Static,
    /// Walking: white acceleration of 0.5 m²/s³ per axis.
    Pedestrian,
    /// Cars, trains, ships: 4 m²/s³.
    Vehicle,
    /// Aircraft and fast vehicles: 25 m²/s³.
    Airborne,
    /// Static and vehicle at once (interacting multiple model): the default.
    #[default]
    Auto,
}

impl ReceiverDynamics {
    /// Power spectral density of the white acceleration of the moving mode (m²/s³ per axis).
    pub fn acceleration_psd_m2_per_s3(self) -> f64 {
        match self {
            Self::Static => 0.0,
            Self::Pedestrian => 0.5,
            Self::Vehicle | Self::Auto => 4.0,
            Self::Airborne => 25.0,
        }
    }

    /// Prior σ of the speed per axis when the moving mode engages (m/s).
    pub fn initial_speed_sigma_m_per_s(self) -> f64 {
        match self {
            Self::Static => 0.0,
            Self::Pedestrian => 5.0,
            Self::Vehicle | Self::Auto => 50.0,
            Self::Airborne => 300.0,
        }
    }

    /// Whether it has a static mode and whether it has a moving one.
    fn modes(self) -> (bool, bool) {
        match self {
            Self::Static => (true, false),
            Self::Auto => (true, true),
            _ => (false, true),
        }
    }
}

/// The second stage's tuning, in physical units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineTuning {
    /// Pseudorange standard deviation σ_ρ (m) of a satellite without its own.
    pub range_sigma_m: f64,
    /// Pseudorange-rate standard deviation (m/s) of a satellite without its own.
    pub range_rate_sigma_m_per_s: f64,
    /// Position random walk per axis of the static mode `q_x` (m²/s).
    pub position_random_walk_m2_per_s: f64,
    /// How the receiver may move.
    pub dynamics: ReceiverDynamics,
    /// Clock-bias random walk `q_b` (m²/s): white frequency noise of the oscillator.
    pub clock_random_walk_m2_per_s: f64,
    /// Clock-drift random walk `q_d` (m²/s³): random-walk frequency noise.
    pub drift_random_walk_m2_per_s3: f64,
    /// Random walk of each inter-system bias (m²/s).
    pub inter_system_random_walk_m2_per_s: f64,
    /// Prior σ of an inter-system bias when its system first appears (m).
    pub initial_inter_system_sigma_m: f64,
    /// Prior σ of the position and clock biases when engaged (m), around the first stage's.
    pub engage_sigma_m: f64,
    /// Prior σ of the drift when engaged (m/s); free-running receiver clocks drift by up to a
    /// few hundred m/s.
    pub initial_drift_sigma_m_per_s: f64,
    /// Engage only when the snapshot solution's post-fit residual RMS is below this (m).
    pub engage_residual_m: f64,
    /// Disagreement gate between the stages, in combined 1-σ.
    pub gate_sigmas: f64,
    /// Disagreement below this distance (m) is never a strike.
    pub disagreement_floor_m: f64,
}

impl RefineTuning {
    /// Defaults for an unknown GNSS receiver with range noise `range_sigma_m` and a static
    /// position random walk `position_random_walk_m2_per_s` (taken from the first stage's
    /// tuning); dynamics `auto`.
    pub fn for_ranges(range_sigma_m: f64, position_random_walk_m2_per_s: f64) -> Self {
        Self {
            range_sigma_m,
            range_rate_sigma_m_per_s: 0.1,
            position_random_walk_m2_per_s,
            dynamics: ReceiverDynamics::Auto,
            clock_random_walk_m2_per_s: 10.0,
            drift_random_walk_m2_per_s3: 1.0,
            inter_system_random_walk_m2_per_s: 1e-4,
            initial_inter_system_sigma_m: 1.0e4,
            engage_sigma_m: 1.0e3_f64.max(100.0 * range_sigma_m),
            initial_drift_sigma_m_per_s: 1.0e3,
            engage_residual_m: 10.0 * range_sigma_m,
            gate_sigmas: 6.0,
            disagreement_floor_m: 100.0_f64.max(50.0 * range_sigma_m),
        }
    }

    /// Check every field; the name of the first bad one.
    pub fn validate(&self) -> Result<(), &'static str> {
        let positive = [
            (self.range_sigma_m, "range_sigma_m"),
            (self.range_rate_sigma_m_per_s, "range_rate_sigma_m_per_s"),
            (self.initial_inter_system_sigma_m, "initial_inter_system_sigma_m"),
            (self.engage_sigma_m, "engage_sigma_m"),
            (self.initial_drift_sigma_m_per_s, "initial_drift_sigma_m_per_s"),
            (self.engage_residual_m, "engage_residual_m"),
            (self.gate_sigmas, "gate_sigmas"),
        ];
        for (value, name) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(name);
            }
        }
        let non_negative = [
            (self.position_random_walk_m2_per_s, "position_random_walk_m2_per_s"),
            (self.clock_random_walk_m2_per_s, "clock_random_walk_m2_per_s"),
            (self.drift_random_walk_m2_per_s3, "drift_random_walk_m2_per_s3"),
            (self.inter_system_random_walk_m2_per_s, "inter_system_random_walk_m2_per_s"),
            (self.disagreement_floor_m, "disagreement_floor_m"),
        ];
        for (value, name) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(name);
            }
        }
        Ok(())
    }

    fn clock_noise(&self) -> ClockNoise {
        ClockNoise {
            clock_random_walk_m2_per_s: self.clock_random_walk_m2_per_s,
            drift_random_walk_m2_per_s3: self.drift_random_walk_m2_per_s3,
            inter_system_random_walk_m2_per_s: self.inter_system_random_walk_m2_per_s,
        }
    }

    fn noise(&self) -> Noise {
        Noise { range_sigma_m: self.range_sigma_m, range_rate_sigma_m_per_s: self.range_rate_sigma_m_per_s }
    }

    /// The modes' motions (static first).
    fn motions(&self) -> impl Iterator<Item = Motion> + '_ {
        let (fixed, moving) = self.dynamics.modes();
        let still = Motion::Static { position_random_walk_m2_per_s: self.position_random_walk_m2_per_s };
        let cv = Motion::ConstantVelocity { acceleration_psd_m2_per_s3: self.dynamics.acceleration_psd_m2_per_s3() };
        fixed.then_some(still).into_iter().chain(moving.then_some(cv))
    }
}

/// What the first stage says about the epoch, in physical units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstStage<const D: usize> {
    /// Its position estimate after the epoch (m).
    pub position: SVector<f64, D>,
    /// Its clock bias estimate of every group (m; groups it has not seen: any value).
    pub clock_biases_m: [f64; MAX_CLOCK_GROUPS],
    /// Its 1-σ per axis (m).
    pub position_sigma_m: SVector<f64, D>,
    /// RMS of its post-fit residuals about their mean (m): how well its *position* explains
    /// the ranges, whatever its clock (a lagging clock estimate shifts every residual alike).
    pub residual_spread_m: f64,
}

/// What the second stage did at an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct RefinedFix<const D: usize> {
    /// Position (m).
    pub position: SVector<f64, D>,
    /// Velocity (m/s).
    pub velocity: SVector<f64, D>,
    /// Position covariance (m²).
    pub position_covariance: SMatrix<f64, D, D>,
    /// Velocity covariance (m²/s²).
    pub velocity_covariance: SMatrix<f64, D, D>,
    /// Bias and its 1-σ of every clock group seen (m).
    pub clock_biases_m: [Option<(f64, f64)>; MAX_CLOCK_GROUPS],
    /// Covariance of the clock biases (m², groups not seen: 0).
    pub clock_covariance_m2: SMatrix<f64, MAX_CLOCK_GROUPS, MAX_CLOCK_GROUPS>,
    /// Clock drift (m/s).
    pub clock_drift_m_per_s: f64,
    /// 1-σ of the drift (m/s).
    pub clock_drift_sigma_m_per_s: f64,
    /// Normalised innovation squared of the epoch before its update (absent at engagement).
    pub nis: f64,
    /// The gate `nis` was tested against.
    pub nis_gate: f64,
    /// Distance to the first stage's position (m).
    pub disagreement_m: f64,
    /// Whether the epoch was applied (false: a strike, the output is the prediction).
    pub applied: bool,
    /// Whether it was applied with fewer pseudoranges than a snapshot needs (the motion model
    /// carried the rest).
    pub coasting: bool,
    /// Post-fit pseudorange residuals per satellite, epoch order, excluded ones included (m).
    pub residuals_m: Vec<f64>,
    /// Post-fit range-rate residuals (m/s) of the satellites that carry a rate.
    pub range_rate_residuals_m_per_s: Vec<Option<f64>>,
    /// Indices (epoch order) of the satellites excluded as faulty at this epoch.
    pub excluded: Vec<usize>,
    /// Probability of the static mode (`auto` dynamics only).
    pub static_probability: Option<f64>,
}

impl<const D: usize> RefinedFix<D> {
    /// The bias and σ of the lowest clock group seen (the only one with a single clock).
    pub fn first_clock(&self) -> (f64, f64) {
        self.clock_biases_m.iter().flatten().next().copied().unwrap_or((0.0, 0.0))
    }
}

/// One motion mode of the IMM.
#[derive(Clone, Debug)]
struct Mode<const M: usize> {
    motion: Motion,
    engine: RiccatiEngine<M>,
    probability: f64,
}

/// The engaged stage: its modes, working origin, last time, clock groups opened.
#[derive(Clone, Debug)]
struct Engaged<const D: usize, const M: usize> {
    modes: Vec<Mode<M>>,
    origin: SVector<f64, D>,
    last_t_s: f64,
    groups: Groups,
}

/// An accepted attempt: each mode's fit.
type Fits<const M: usize> = Vec<Fit<M>>;
/// A mode's start of the interval: its mixed estimate, or none (it keeps its own).
type Start<const M: usize> = Option<(Vector<M>, Matrix<M>)>;

/// The second stage, `M = 2D + 1 + G` states.
#[derive(Clone, Debug)]
pub struct LocalFilter<const D: usize, const M: usize> {
    tuning: RefineTuning,
    engaged: Option<Engaged<D, M>>,
    strikes: u32,
    resets: u64,
    clock_reacquisitions: u64,
    exclusions: u64,
    /// Which satellites of the current epoch are in use (scratch, reused).
    used: Vec<bool>,
}

impl<const D: usize, const M: usize> LocalFilter<D, M> {
    /// A disengaged second stage.
    pub fn new(tuning: RefineTuning) -> Self {
        let _ = Layout::<D, M>::GROUPS;
        Self { tuning, engaged: None, strikes: 0, resets: 0, clock_reacquisitions: 0, exclusions: 0, used: Vec::new() }
    }

    /// This stage with room for more clock groups (`W ≥ M` states): the groups added are not
    /// opened and hold what [`Self::engage`] gives a group not seen (estimate and variance 0),
    /// so the wider stage gives, from here, what one built wide would have, bit for bit.
    pub fn widen<const W: usize>(&self) -> LocalFilter<D, W> {
        let engaged = self.engaged.as_ref().map(|e| Engaged {
            modes: e
                .modes
                .iter()
                .map(|m| Mode { motion: m.motion, engine: m.engine.widen(0.0), probability: m.probability })
                .collect(),
            origin: e.origin,
            last_t_s: e.last_t_s,
            groups: e.groups,
        });
        LocalFilter {
            tuning: self.tuning,
            engaged,
            strikes: self.strikes,
            resets: self.resets,
            clock_reacquisitions: self.clock_reacquisitions,
            exclusions: self.exclusions,
            used: self.used.clone(),
        }
    }

    /// Whether the stage currently produces the output.
    pub fn is_engaged(&self) -> bool {
        self.engaged.is_some()
    }

    /// How many times supervision re-engaged the stage.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// How many times a common-mode jump of the ranges re-acquired the clock.
    pub fn clock_reacquisitions(&self) -> u64 {
        self.clock_reacquisitions
    }

    /// How many satellite-epochs fault exclusion has removed so far.
    pub fn exclusions(&self) -> u64 {
        self.exclusions
    }

    /// The tuning.
    pub fn tuning(&self) -> &RefineTuning {
        &self.tuning
    }

    /// Process an epoch after the first stage has: predict, test, update (iterated), or
    /// engage/re-engage from `first`. `None` while disengaged (the first stage's fix stands).
    ///
    /// Each attempt — the plain update, then the clock re-acquisition — is tried on the
    /// satellites still in use, in every mode; when no mode passes, the satellite with the
    /// largest standardised post-fit residual (of the most likely mode's clock-loosened fit, so
    /// that a clock error is not blamed on one satellite) is excluded and the attempts repeat,
    /// up to [`MAX_EXCLUSIONS`] satellites and never below one more pseudorange than a snapshot
    /// needs (fault detection and exclusion).
    pub fn process(&mut self, epoch: &Epoch<D>, first: &FirstStage<D>) -> Result<Option<RefinedFix<D>>, EngineError> {
        self.used.clear();
        self.used.resize(epoch.satellites.len(), true);
        let Some(engaged) = self.engaged.as_mut() else { return self.engage(epoch, first) };
        let predicted = Self::predict(engaged, &self.tuning, epoch)?;
        let noise = self.tuning.noise();
        let (mut first_nis, mut first_gate) = (f64::NAN, f64::NAN);
        for exclusions in 0..=MAX_EXCLUSIONS {
            let engaged = self.engaged.as_ref().expect("engaged above");
            let plain = Self::fits(engaged, epoch, &self.used, &noise, None)?;
            if exclusions == 0 {
                (first_nis, first_gate) = Self::lead_nis(&plain, &predicted);
            }
            if self.passes(&plain, engaged, first, |f| f.nis) {
                return Ok(Some(self.accept(plain, &predicted, epoch, first, first_nis, first_gate, false)));
            }
            // A common-mode jump of every range is the receiver clock stepping (1 ms steps are
            // common): re-acquire the clocks with the position kept.
            let reacquired = Self::fits(engaged, epoch, &self.used, &noise, Some(REACQUIRE_CLOCK_SIGMA_M))?;
            if self.passes(&reacquired, engaged, first, |f| f.post_fit_chi2) {
                return Ok(Some(self.accept(reacquired, &predicted, epoch, first, first_nis, first_gate, true)));
            }
            let (in_use, groups) = self.in_use(epoch);
            if in_use <= D + groups + 1 {
                break;
            }
            let lead = Self::most_likely(&reacquired, &predicted);
            match reacquired[lead].worst(&engaged.origin, epoch, &self.used, &noise) {
                Some(i) => self.used[i] = false,
                None => break,
            }
        }
        self.used.iter_mut().for_each(|u| *u = true);
        self.strikes += 1;
        if self.strikes >= STRIKES_TO_RESET {
            let previous = self.engaged.clone();
            if let Some(fix) = self.engage(epoch, first)? {
                self.resets += 1;
                return Ok(Some(fix));
            }
            // No snapshot is possible: keep predicting rather than fall back blind.
            self.engaged = previous;
            self.strikes = STRIKES_TO_RESET;
        }
        let engaged = self.engaged.as_ref().expect("kept");
        Ok(Some(self.report(engaged, epoch, first, first_nis, first_gate, false, false)))
    }

    /// Open the epoch's new clock groups, mix the modes (IMM), and predict each to the epoch;
    /// the modes' predicted probabilities.
    fn predict(engaged: &mut Engaged<D, M>, tuning: &RefineTuning, epoch: &Epoch<D>) -> Result<Vec<f64>, EngineError> {
        for s in &epoch.satellites {
            if !engaged.groups[s.clock] {
                let from = engaged.groups.iter().position(|g| *g).unwrap_or(0);
                for mode in &mut engaged.modes {
                    kinematic::open_group::<D, M>(
                        &mut mode.engine,
                        s.clock,
                        from,
                        tuning.initial_inter_system_sigma_m,
                    )?;
                }
                engaged.groups[s.clock] = true;
            }
        }
        let dt = epoch.t_s - engaged.last_t_s;
        engaged.last_t_s = epoch.t_s;
        let (predicted, starts) = mix::<D, M>(&engaged.modes, dt);
        for (mode, start) in engaged.modes.iter_mut().zip(&starts) {
            kinematic::predict::<D, M>(
                &mut mode.engine,
                start.as_ref(),
                dt,
                mode.motion,
                epoch.velocity.as_ref(),
                &tuning.clock_noise(),
                &engaged.groups,
            )?;
        }
        Ok(predicted)
    }

    /// Each mode's fit of the epoch with the satellites in use, its clocks loosened by
    /// `loosen_m` if given.
    fn fits(
        engaged: &Engaged<D, M>,
        epoch: &Epoch<D>,
        used: &[bool],
        noise: &Noise,
        loosen_m: Option<f64>,
    ) -> Result<Fits<M>, EngineError> {
        engaged
            .modes
            .iter()
            .map(|mode| match loosen_m {
                None => kinematic::fit(&mode.engine, &engaged.origin, epoch, used, noise),
                Some(sigma) => {
                    let mut loose = mode.engine.clone();
                    kinematic::loosen_clock::<D, M>(&mut loose, &engaged.groups, sigma)?;
                    kinematic::fit(&loose, &engaged.origin, epoch, used, noise)
                }
            })
            .collect()
    }

    /// Whether some mode's fit passes the gate on `statistic` and agrees with the first stage.
    fn passes(
        &self,
        fits: &Fits<M>,
        engaged: &Engaged<D, M>,
        first: &FirstStage<D>,
        statistic: fn(&Fit<M>) -> f64,
    ) -> bool {
        fits.iter().any(|f| {
            statistic(f) <= chi_square_quantile(f.measurements as f64) && !self.disagrees_at(f, &engaged.origin, first)
        })
    }

    /// The most likely mode of an attempt.
    fn most_likely(fits: &Fits<M>, predicted: &[f64]) -> usize {
        let score = |j: usize| predicted[j].ln() + fits[j].log_likelihood();
        (0..fits.len()).fold(0, |best, j| if score(j) > score(best) { j } else { best })
    }

    /// The NIS and gate the fix reports: the most likely mode's.
    fn lead_nis(fits: &Fits<M>, predicted: &[f64]) -> (f64, f64) {
        let lead = &fits[Self::most_likely(fits, predicted)];
        (lead.nis, chi_square_quantile(lead.measurements as f64))
    }

    /// Satellites in use and the clock groups among them.
    fn in_use(&self, epoch: &Epoch<D>) -> (usize, usize) {
        let mut groups = [false; MAX_CLOCK_GROUPS];
        let mut count = 0;
        for (s, _) in epoch.satellites.iter().zip(&self.used).filter(|(_, u)| **u) {
            groups[s.clock] = true;
            count += 1;
        }
        (count, groups.iter().filter(|g| **g).count())
    }

    /// Commit an accepted attempt (the modes' posteriors and updated probabilities) and report.
    #[allow(clippy::too_many_arguments)]
    fn accept(
        &mut self,
        fits: Fits<M>,
        predicted: &[f64],
        epoch: &Epoch<D>,
        first: &FirstStage<D>,
        nis: f64,
        gate: f64,
        reacquired: bool,
    ) -> RefinedFix<D> {
        self.strikes = 0;
        self.clock_reacquisitions += u64::from(reacquired);
        self.exclusions += self.used.iter().filter(|u| !**u).count() as u64;
        let (in_use, groups) = self.in_use(epoch);
        let engaged = self.engaged.as_mut().expect("accept is only called while engaged");
        let weights: Vec<f64> = fits.iter().zip(predicted).map(|(f, c)| c.ln() + f.log_likelihood()).collect();
        let probabilities = normalise_log(&weights);
        for ((mode, fit), p) in engaged.modes.iter_mut().zip(fits).zip(probabilities) {
            mode.engine = fit.posterior;
            mode.probability = p;
        }
        let engaged = self.engaged.as_ref().expect("engaged");
        self.report(engaged, epoch, first, nis, gate, true, in_use < D + groups)
    }

    fn disagrees_at(&self, fit: &Fit<M>, origin: &SVector<f64, D>, first: &FirstStage<D>) -> bool {
        let position = origin + SVector::<f64, D>::from_fn(|j, _| fit.posterior.state()[j]);
        let variance = (0..D).map(|j| fit.posterior.covariance()[(j, j)]).sum::<f64>();
        Self::disagrees(&self.tuning, (position - first.position).norm(), variance, first)
    }

    /// Start (or restart) from the first stage's estimate with a loose prior, and apply the
    /// epoch by Gauss–Newton in every mode: the snapshot solution near the first stage's, with
    /// the same fault exclusion as an engaged epoch.
    fn engage(&mut self, epoch: &Epoch<D>, first: &FirstStage<D>) -> Result<Option<RefinedFix<D>>, EngineError> {
        self.engaged = None;
        self.strikes = 0;
        self.used.iter_mut().for_each(|u| *u = true);
        let origin = first.position;
        let mut groups = [false; MAX_CLOCK_GROUPS];
        for s in &epoch.satellites {
            groups[s.clock] = true;
        }
        let modes = self
            .tuning
            .motions()
            .map(|motion| {
                let mut x0 = Vector::<M>::zeros();
                let mut p0 = Matrix::<M>::zeros();
                for j in 0..D {
                    p0[(j, j)] = self.tuning.engage_sigma_m.powi(2);
                    if matches!(motion, Motion::ConstantVelocity { .. }) {
                        let v = Layout::<D, M>::velocity(j);
                        p0[(v, v)] = self.tuning.dynamics.initial_speed_sigma_m_per_s().powi(2);
                    }
                }
                let drift = Layout::<D, M>::DRIFT;
                p0[(drift, drift)] = self.tuning.initial_drift_sigma_m_per_s.powi(2);
                for g in (0..Layout::<D, M>::GROUPS).filter(|g| groups[*g]) {
                    let b = Layout::<D, M>::bias(g);
                    x0[b] = first.clock_biases_m[g];
                    p0[(b, b)] = self.tuning.engage_sigma_m.powi(2);
                }
                RiccatiEngine::new_semidefinite(x0, p0).map(|engine| Mode { motion, engine, probability: 0.0 })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut engaged = Engaged { modes, origin, last_t_s: epoch.t_s, groups };
        let noise = self.tuning.noise();
        let prior = vec![1.0 / engaged.modes.len() as f64; engaged.modes.len()];
        for _ in 0..=MAX_EXCLUSIONS {
            let (in_use, groups_in_use) = self.in_use(epoch);
            // A snapshot needs one pseudorange per unknown: position and each clock.
            if in_use < D + groups_in_use {
                break;
            }
            let fits = Self::fits(&engaged, epoch, &self.used, &noise, None)?;
            // The snapshot must explain the ranges (with redundancy, its χ² passes the gate) and
            // stay where the first stage says the body is; otherwise the first stage's fix stands.
            let redundant = in_use > D + groups_in_use;
            let explains = |f: &Fit<M>| {
                f.residual_rms_m <= self.tuning.engage_residual_m
                    && (!redundant || f.post_fit_chi2 <= chi_square_quantile(f.measurements as f64))
                    && !self.disagrees_at(f, &origin, first)
            };
            if fits.iter().any(explains) {
                self.exclusions += self.used.iter().filter(|u| !**u).count() as u64;
                let weights: Vec<f64> = fits.iter().zip(&prior).map(|(f, c)| c.ln() + f.log_likelihood()).collect();
                for ((mode, fit), p) in engaged.modes.iter_mut().zip(fits).zip(normalise_log(&weights)) {
                    mode.engine = fit.posterior;
                    mode.probability = p;
                }
                let report = self.report(&engaged, epoch, first, f64::NAN, f64::NAN, true, false);
                self.engaged = Some(engaged);
                return Ok(Some(report));
            }
            match fits[Self::most_likely(&fits, &prior)].worst(&origin, epoch, &self.used, &noise) {
                Some(i) if in_use > D + groups_in_use + 1 => self.used[i] = false,
                _ => break,
            }
        }
        self.used.iter_mut().for_each(|u| *u = true);
        Ok(None)
    }

    /// The supervision test: the stages' positions `distance` apart disagree when it exceeds
    /// both the floor and `gate_sigmas` combined 1-σ (second stage's position variance trace
    /// `variance` plus the first stage's) — counted only while the first stage's position
    /// explains the ranges itself (its residual spread within `engage_residual_m`): a first
    /// stage still converging, or knocked off by an event it has no model for, is not evidence
    /// against the second.
    fn disagrees(tuning: &RefineTuning, distance: f64, variance: f64, first: &FirstStage<D>) -> bool {
        let combined = (variance + first.position_sigma_m.norm_squared()).sqrt();
        first.residual_spread_m <= tuning.engage_residual_m
            && distance > tuning.disagreement_floor_m
            && distance > tuning.gate_sigmas * combined
    }

    /// The combined estimate of the modes (moment-matched) as a fix.
    #[allow(clippy::too_many_arguments)]
    fn report(
        &self,
        engaged: &Engaged<D, M>,
        epoch: &Epoch<D>,
        first: &FirstStage<D>,
        nis: f64,
        nis_gate: f64,
        applied: bool,
        coasting: bool,
    ) -> RefinedFix<D> {
        let (z, p) = combine(&engaged.modes);
        // The residuals at the combined state (the first mode's if it is no estimate).
        let at = if linalg::is_semidefinite_estimate(&z, &p) { z } else { *engaged.modes[0].engine.state() };
        let position = engaged.origin + SVector::<f64, D>::from_fn(|j, _| z[j]);
        let velocity = SVector::<f64, D>::from_fn(|j, _| z[Layout::<D, M>::velocity(j)]);
        let sigma = |i: usize| p[(i, i)].max(0.0).sqrt();
        let mut clock_biases_m = [None; MAX_CLOCK_GROUPS];
        for g in (0..Layout::<D, M>::GROUPS).filter(|g| engaged.groups[*g]) {
            let b = Layout::<D, M>::bias(g);
            clock_biases_m[g] = Some((z[b], sigma(b)));
        }
        let (residuals_m, range_rate_residuals_m_per_s) = kinematic::residuals(&at, &engaged.origin, epoch);
        let mut clock_covariance_m2 = SMatrix::<f64, MAX_CLOCK_GROUPS, MAX_CLOCK_GROUPS>::zeros();
        for g in (0..Layout::<D, M>::GROUPS).filter(|g| engaged.groups[*g]) {
            for h in (0..Layout::<D, M>::GROUPS).filter(|h| engaged.groups[*h]) {
                clock_covariance_m2[(g, h)] = p[(Layout::<D, M>::bias(g), Layout::<D, M>::bias(h))];
            }
        }
        let drift = Layout::<D, M>::DRIFT;
        RefinedFix {
            position,
            velocity,
            position_covariance: SMatrix::<f64, D, D>::from_fn(|i, j| p[(i, j)]),
            velocity_covariance: SMatrix::<f64, D, D>::from_fn(|i, j| {
                p[(Layout::<D, M>::velocity(i), Layout::<D, M>::velocity(j))]
            }),
            clock_biases_m,
            clock_covariance_m2,
            clock_drift_m_per_s: z[drift],
            clock_drift_sigma_m_per_s: sigma(drift),
            nis,
            nis_gate,
            disagreement_m: (position - first.position).norm(),
            applied,
            coasting,
            residuals_m,
            range_rate_residuals_m_per_s,
            excluded: self.used.iter().enumerate().filter(|(_, u)| !**u).map(|(i, _)| i).collect(),
            static_probability: (engaged.modes.len() > 1).then(|| {
                engaged.modes.iter().filter(|m| matches!(m.motion, Motion::Static { .. })).map(|m| m.probability).sum()
            }),
        }
    }
}

/// The IMM's mixing step (Blom & Bar-Shalom): each mode starts the interval from the mixture of
/// all modes' estimates weighted by the switching prior over `dt_s` — `x₀ⱼ = Σᵢ μᵢ|ⱼ xᵢ`,
/// `P₀ⱼ = Σᵢ μᵢ|ⱼ (Pᵢ + (xᵢ − x₀ⱼ)(xᵢ − x₀ⱼ)ᵀ)`, `μᵢ|ⱼ = πᵢⱼ μᵢ / cⱼ` — the static mode with its
/// velocity pinned back at zero; returns the predicted probabilities `cⱼ = Σᵢ πᵢⱼ μᵢ` and each
/// mode's start (none: it keeps its own estimate, as when the mixture is no estimate). One mode:
/// nothing to mix.
fn mix<const D: usize, const M: usize>(modes: &[Mode<M>], dt_s: f64) -> (Vec<f64>, Vec<Start<M>>) {
    let n = modes.len();
    if n < 2 {
        return (vec![1.0; n], vec![None; n]);
    }
    let switch = (1.0 - (-dt_s / MODE_DWELL_S).exp()).clamp(0.0, 0.5) / (n - 1) as f64;
    let pi = |i: usize, j: usize| if i == j { 1.0 - switch * (n - 1) as f64 } else { switch };
    let probabilities: Vec<f64> = modes.iter().map(|m| m.probability).collect();
    let predicted: Vec<f64> = (0..n).map(|j| (0..n).map(|i| pi(i, j) * probabilities[i]).sum()).collect();
    let starts = modes
        .iter()
        .enumerate()
        .map(|(j, mode)| {
            let conditional = |i: usize| pi(i, j) * probabilities[i] / predicted[j];
            let mut x0: Vector<M> = modes.iter().enumerate().map(|(i, m)| m.engine.state() * conditional(i)).sum();
            let mut p0 = Matrix::<M>::zeros();
            for (i, m) in modes.iter().enumerate() {
                let d = m.engine.state() - x0;
                p0 += (m.engine.covariance() + d * d.transpose()) * conditional(i);
            }
            if let Motion::Static { .. } = mode.motion {
                for j in 0..D {
                    let v = Layout::<D, M>::velocity(j);
                    x0[v] = 0.0;
                    p0.row_mut(v).fill(0.0);
                    p0.column_mut(v).fill(0.0);
                }
            }
            // As the engine would store it (`RiccatiEngine::new_semidefinite` symmetrises).
            linalg::is_semidefinite_estimate(&x0, &p0).then(|| (x0, symmetrize(&p0)))
        })
        .collect();
    (predicted, starts)
}

/// Moment-matched combination of the modes: `x = Σ μⱼ xⱼ`, `P = Σ μⱼ (Pⱼ + (xⱼ − x)(xⱼ − x)ᵀ)`.
fn combine<const M: usize>(modes: &[Mode<M>]) -> (Vector<M>, Matrix<M>) {
    if modes.len() == 1 {
        return (*modes[0].engine.state(), *modes[0].engine.covariance());
    }
    let x: Vector<M> = modes.iter().map(|m| m.engine.state() * m.probability).sum();
    let mut p = Matrix::<M>::zeros();
    for m in modes {
        let d = m.engine.state() - x;
        p += (m.engine.covariance() + d * d.transpose()) * m.probability;
    }
    (x, p)
}

/// Probabilities from log-weights, floored at [`MODE_PROBABILITY_FLOOR`] and renormalised.
fn normalise_log(weights: &[f64]) -> Vec<f64> {
    let top = weights.iter().cloned().filter(|w| w.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if !top.is_finite() {
        return vec![1.0 / weights.len() as f64; weights.len()];
    }
    let mut probabilities: Vec<f64> =
        weights.iter().map(|w| if w.is_finite() { (w - top).exp() } else { 0.0 }).collect();
    let total: f64 = probabilities.iter().sum();
    probabilities.iter_mut().for_each(|r| *r = (*r / total).max(MODE_PROBABILITY_FLOOR));
    let total: f64 = probabilities.iter().sum();
    probabilities.iter_mut().for_each(|p| *p /= total);
    probabilities
}

/// χ²(k) quantile at [`NIS_GATE_PROBABILITY`] by the Wilson–Hilferty approximation: at this
/// tail it errs on the high (permissive) side, by 2.2% at k = 5 and 1.1% at k = 10.
pub fn chi_square_quantile(k: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + NIS_GATE_Z * a.sqrt()).powi(3)
}

// Snapshots (`crate::persist`).
persist_enum!([] ReceiverDynamics { 0 => Static, 1 => Pedestrian, 2 => Vehicle, 3 => Airborne, 4 => Auto });
persist_struct!([] RefineTuning {
    range_sigma_m, range_rate_sigma_m_per_s, position_random_walk_m2_per_s, dynamics, clock_random_walk_m2_per_s,
    drift_random_walk_m2_per_s3, inter_system_random_walk_m2_per_s, initial_inter_system_sigma_m, engage_sigma_m,
    initial_drift_sigma_m_per_s, engage_residual_m, gate_sigmas, disagreement_floor_m,
});
persist_struct!([const M: usize] Mode<M> { motion, engine, probability });
persist_struct!([const D: usize, const M: usize] Engaged<D, M> { modes, origin, last_t_s, groups });
persist_struct!([const D: usize, const M: usize] LocalFilter<D, M> {
    tuning, engaged, strikes, resets, clock_reacquisitions, exclusions, used,
});
