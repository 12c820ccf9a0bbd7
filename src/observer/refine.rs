//! The second stage: a locally optimal filter on the original pseudorange model, supervised by
//! the globally convergent Riccati observer.
//!
//! # Why
//! The paper's exact linearisation treats `s = ½|x|² − cᵀx − ½b²` as a free state. That is what
//! makes the clock-bias observer converge from anywhere, and it is also what dilutes its
//! estimate at GNSS scale (docs/design.md §2: position dilution ~83 against 2 for pseudorange least
//! squares on the same satellites). The classical solvers have the opposite profile: locally
//! optimal, but they need a start near the answer and can lock onto the mirror solution.
//!
//! # What
//! This stage is an iterated extended Kalman filter on `Z = [x − o, b, d]` (position about a
//! working origin `o`, clock bias `b`, clock drift `d = ḃ`), with
//! `ẋ = u` (measured velocity, or 0), `ḃ = d`, `ḋ = 0`, process noise `q_x` per axis on `x`,
//! `q_b` on `b` and `q_d` on `d`, and measurements `ȳᵢ = |x − zᵢ| + b + νᵢ`, `νᵢ ~ N(0, σ_ρ²)`.
//! Its covariance propagation and information update are the same engine as the Riccati
//! observer's (the continuous–discrete Riccati flow with `k = 1` *is* the Kalman filter), so one
//! piece of code serves both stages. The measurement update is Gauss–Newton iterated at the
//! epoch (IEKF), which makes the first update from a rough start the snapshot least-squares
//! solution.
//!
//! # Supervision (the guarantees and their limits: `docs/refinement.md`)
//! * It is engaged from the first stage's estimate: Gauss–Newton from there gives the snapshot
//!   solution, accepted when it explains the ranges (post-fit RMS within
//!   [`RefineTuning::engage_residual_m`]) and agrees with the first stage (the supervision
//!   gate) — so it never starts from a guess a classical solver would have to be given.
//! * Every epoch its normalised innovation squared (NIS, χ² with `l` degrees of freedom) is
//!   tested at [`NIS_GATE_PROBABILITY`], and its position is compared with the first stage's
//!   (beyond `gate_sigmas` combined 1-σ and [`RefineTuning::disagreement_floor_m`]). A failing
//!   epoch is not applied ("strike"), unless re-acquiring the clock (position kept, clock prior
//!   loosened) makes the epoch pass the gate — a receiver clock step; [`STRIKES_TO_RESET`]
//!   strikes in a row reset the stage to the first stage's estimate. The first stage itself never depends on the second, so its
//!   global exponential convergence (paper Lemma "proposition") is untouched, and the output is
//!   the second stage's only while the two agree.

use nalgebra::SVector;

use super::engine::{Dynamics, EngineError, Information, RiccatiEngine};
use super::epoch::Epoch;
use super::linalg::{Matrix, Vector};

/// Probability of the NIS gate: an epoch whose NIS exceeds the χ²(l) quantile at this
/// probability is a strike. At 1 − 10⁻⁴ a consistent filter strikes once in 10 000 epochs.
pub const NIS_GATE_PROBABILITY: f64 = 1.0 - 1e-4;
/// Standard-normal quantile of [`NIS_GATE_PROBABILITY`].
const NIS_GATE_Z: f64 = 3.719;
/// Satellites fault exclusion may remove from one epoch at most.
pub const MAX_EXCLUSIONS: usize = 3;
/// Consecutive strikes that reset the stage to the first stage's estimate.
pub const STRIKES_TO_RESET: u32 = 3;
/// Prior σ of the clock bias when it is re-acquired after a common-mode jump (m; ~33 ms).
const REACQUIRE_CLOCK_SIGMA_M: f64 = 1.0e7;
/// Gauss–Newton iterations of the measurement update at most.
const MAX_ITERATIONS: usize = 8;
/// Iteration stops when the state moves less than this (m, m/s).
const ITERATION_TOLERANCE: f64 = 1e-7;

/// The second stage's tuning, in physical units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineTuning {
    /// Pseudorange standard deviation σ_ρ (m).
    pub range_sigma_m: f64,
    /// Position random walk per axis `q_x` (m²/s); 0 for a static receiver.
    pub position_random_walk_m2_per_s: f64,
    /// Clock-bias random walk `q_b` (m²/s): white frequency noise of the oscillator.
    pub clock_random_walk_m2_per_s: f64,
    /// Clock-drift random walk `q_d` (m²/s³): random-walk frequency noise.
    pub drift_random_walk_m2_per_s3: f64,
    /// Prior σ of the position and clock bias when engaged (m), around the first stage's.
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
    /// Defaults for an unknown GNSS receiver with range noise `range_sigma_m` and position
    /// random walk `position_random_walk_m2_per_s` (taken from the first stage's tuning).
    pub fn for_ranges(range_sigma_m: f64, position_random_walk_m2_per_s: f64) -> Self {
        Self {
            range_sigma_m,
            position_random_walk_m2_per_s,
            clock_random_walk_m2_per_s: 10.0,
            drift_random_walk_m2_per_s3: 1.0,
            engage_sigma_m: 1.0e3_f64.max(100.0 * range_sigma_m),
            initial_drift_sigma_m_per_s: 1.0e3,
            engage_residual_m: 10.0 * range_sigma_m,
            gate_sigmas: 6.0,
            disagreement_floor_m: 100.0_f64.max(50.0 * range_sigma_m),
        }
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), &'static str> {
        let positive = [
            (self.range_sigma_m, "range_sigma_m"),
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
            (self.disagreement_floor_m, "disagreement_floor_m"),
        ];
        for (value, name) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(name);
            }
        }
        Ok(())
    }
}

/// What the first stage says about the epoch, in physical units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstStage<const D: usize> {
    /// Its position estimate after the epoch (m).
    pub position: SVector<f64, D>,
    /// Its clock bias estimate (m).
    pub clock_bias_m: f64,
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
    /// Clock bias (m).
    pub clock_bias_m: f64,
    /// Clock drift (m/s).
    pub clock_drift_m_per_s: f64,
    /// Position covariance (m²).
    pub position_covariance: nalgebra::SMatrix<f64, D, D>,
    /// 1-σ of the clock bias (m) and drift (m/s).
    pub clock_bias_sigma_m: f64,
    /// See `clock_bias_sigma_m`.
    pub clock_drift_sigma_m_per_s: f64,
    /// Normalised innovation squared of the epoch before its update (χ² with `l` dof).
    pub nis: f64,
    /// The gate `nis` was tested against.
    pub nis_gate: f64,
    /// Distance to the first stage's position (m).
    pub disagreement_m: f64,
    /// Whether the epoch was applied (false: a strike, the output is the prediction).
    pub applied: bool,
    /// Post-fit residuals per satellite, epoch order, excluded ones included (m).
    pub residuals_m: Vec<f64>,
    /// Indices (epoch order) of the satellites excluded as faulty at this epoch.
    pub excluded: Vec<usize>,
}

/// The second stage, `N = D + 2` states `[x − o, b, d]`.
#[derive(Clone, Debug)]
pub struct LocalFilter<const D: usize, const N: usize> {
    tuning: RefineTuning,
    /// Engaged state: engine (k = 1: a Kalman filter), origin, last time.
    engaged: Option<(RiccatiEngine<N>, SVector<f64, D>, f64)>,
    strikes: u32,
    resets: u64,
    clock_reacquisitions: u64,
    exclusions: u64,
    /// Which satellites of the current epoch are in use (scratch, reused).
    used: Vec<bool>,
}

impl<const D: usize, const N: usize> LocalFilter<D, N> {
    const DIMENSIONS_AGREE: () = assert!(N == D + 2, "second-stage state is [x, b, d]: N = D + 2");
    const B: usize = D;
    const DRIFT: usize = D + 1;

    /// A disengaged second stage.
    pub fn new(tuning: RefineTuning) -> Self {
        let () = Self::DIMENSIONS_AGREE;
        Self { tuning, engaged: None, strikes: 0, resets: 0, clock_reacquisitions: 0, exclusions: 0, used: Vec::new() }
    }

    /// Whether the stage currently produces the output.
    pub fn is_engaged(&self) -> bool {
        self.engaged.is_some()
    }

    /// How many times supervision reset the stage.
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
    /// engage/reset from `first`. `None` while disengaged (the first stage's fix stands).
    ///
    /// Each attempt — the plain update, then the clock re-acquisition — is tried on the
    /// satellites still in use; when both fail, the satellite with the largest standardised
    /// post-fit residual (of the clock-loosened fit, so that a clock error is not blamed on one
    /// satellite) is excluded and the attempts repeat, up to [`MAX_EXCLUSIONS`] satellites and
    /// never below `n + 2` in use (fault detection and exclusion).
    pub fn process(&mut self, epoch: &Epoch<D>, first: &FirstStage<D>) -> Result<Option<RefinedFix<D>>, EngineError> {
        self.used.clear();
        self.used.resize(epoch.satellites.len(), true);
        if self.engaged.is_none() {
            return self.engage(epoch, first);
        }
        self.predict(epoch)?;
        let Some((engine, origin, _)) = self.engaged.as_ref() else { return Ok(None) };
        let (engine, origin) = (engine.clone(), *origin);
        let mut first_nis = f64::NAN;
        let mut first_gate = f64::NAN;
        for exclusions in 0..=MAX_EXCLUSIONS {
            let in_use = self.used.iter().filter(|u| **u).count();
            let gate = chi_square_quantile(in_use as f64);
            let plain = fit(&engine, &origin, epoch, &self.used, self.tuning.range_sigma_m)?;
            if exclusions == 0 {
                (first_nis, first_gate) = (plain.nis, gate);
            }
            if plain.nis <= gate && !self.disagrees_at(&plain, &origin, first) {
                return Ok(Some(self.accept(plain.posterior, epoch, first, first_nis, first_gate, false)));
            }
            // A common-mode jump of every range is the receiver clock stepping (1 ms steps are
            // common): re-acquire the clock with the position kept.
            let reacquired =
                fit(&self.loosened_clock(&engine)?, &origin, epoch, &self.used, self.tuning.range_sigma_m)?;
            if reacquired.post_fit_chi2 <= gate && !self.disagrees_at(&reacquired, &origin, first) {
                return Ok(Some(self.accept(reacquired.posterior, epoch, first, first_nis, first_gate, true)));
            }
            if in_use <= D + 2 {
                break;
            }
            match reacquired.worst {
                Some(i) => self.used[i] = false,
                None => break,
            }
        }
        self.used.iter_mut().for_each(|u| *u = true);
        self.strikes += 1;
        if self.strikes >= STRIKES_TO_RESET {
            self.resets += 1;
            return self.engage(epoch, first);
        }
        let Some((engine, origin, _)) = self.engaged.as_ref() else { return Ok(None) };
        Ok(Some(self.report(engine, origin, epoch, first, first_nis, first_gate, false)))
    }

    /// Commit an accepted posterior and report it.
    fn accept(
        &mut self,
        posterior: RiccatiEngine<N>,
        epoch: &Epoch<D>,
        first: &FirstStage<D>,
        nis: f64,
        gate: f64,
        reacquired: bool,
    ) -> RefinedFix<D> {
        self.strikes = 0;
        self.clock_reacquisitions += u64::from(reacquired);
        self.exclusions += self.used.iter().filter(|u| !**u).count() as u64;
        let origin = match self.engaged.as_mut() {
            Some((engine, origin, _)) => {
                *engine = posterior.clone();
                *origin
            }
            None => first.position, // not reached: accept is only called while engaged
        };
        self.report(&posterior, &origin, epoch, first, nis, gate, true)
    }

    /// The engaged filter with the clock prior loosened (σ_b = [`REACQUIRE_CLOCK_SIGMA_M`], drift
    /// prior reset) and the position kept.
    fn loosened_clock(&self, engine: &RiccatiEngine<N>) -> Result<RiccatiEngine<N>, EngineError> {
        let mut retry = engine.clone();
        let mut p = *retry.covariance();
        for j in 0..N {
            for k in [Self::B, Self::DRIFT] {
                p[(j, k)] = 0.0;
                p[(k, j)] = 0.0;
            }
        }
        p[(Self::B, Self::B)] = REACQUIRE_CLOCK_SIGMA_M.powi(2);
        p[(Self::DRIFT, Self::DRIFT)] = self.tuning.initial_drift_sigma_m_per_s.powi(2);
        let mut state = *retry.state();
        state[Self::DRIFT] = 0.0;
        retry.reset(state, p)?;
        Ok(retry)
    }

    fn disagrees_at(&self, fit: &Fit<N>, origin: &SVector<f64, D>, first: &FirstStage<D>) -> bool {
        let position = origin + SVector::<f64, D>::from_fn(|j, _| fit.posterior.state()[j]);
        let variance = (0..D).map(|j| fit.posterior.covariance()[(j, j)]).sum::<f64>();
        Self::disagrees(&self.tuning, (position - first.position).norm(), variance, first)
    }

    /// Start (or restart) from the first stage's estimate with a loose prior, and apply the
    /// epoch by Gauss–Newton: the snapshot least-squares solution near the first stage's, with
    /// the same fault exclusion as an engaged epoch.
    fn engage(&mut self, epoch: &Epoch<D>, first: &FirstStage<D>) -> Result<Option<RefinedFix<D>>, EngineError> {
        self.engaged = None;
        self.strikes = 0;
        self.used.iter_mut().for_each(|u| *u = true);
        // A snapshot needs n + 1 ranges.
        if epoch.satellites.len() < D + 1 {
            return Ok(None);
        }
        let mut p0 = Matrix::<N>::zeros();
        for j in 0..=D {
            p0[(j, j)] = self.tuning.engage_sigma_m.powi(2);
        }
        p0[(Self::DRIFT, Self::DRIFT)] = self.tuning.initial_drift_sigma_m_per_s.powi(2);
        let mut x0 = Vector::<N>::zeros();
        x0[Self::B] = first.clock_bias_m;
        let origin = first.position;
        let prior = RiccatiEngine::new(x0, p0, 1.0)?;
        for _ in 0..=MAX_EXCLUSIONS {
            let in_use = self.used.iter().filter(|u| **u).count();
            let snapshot = fit(&prior, &origin, epoch, &self.used, self.tuning.range_sigma_m)?;
            // The snapshot must explain the ranges (with redundancy, its χ² passes the gate) and
            // stay where the first stage says the body is; otherwise the first stage's fix stands.
            let redundant = in_use > D + 1;
            let explains = snapshot.residual_rms_m <= self.tuning.engage_residual_m
                && (!redundant || snapshot.post_fit_chi2 <= chi_square_quantile(in_use as f64));
            if explains && !self.disagrees_at(&snapshot, &origin, first) {
                self.exclusions += self.used.iter().filter(|u| !**u).count() as u64;
                let report = self.report(&snapshot.posterior, &origin, epoch, first, f64::NAN, f64::NAN, true);
                self.engaged = Some((snapshot.posterior, origin, epoch.t_s));
                return Ok(Some(report));
            }
            match snapshot.worst {
                Some(i) if in_use > D + 2 => self.used[i] = false,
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

    /// Propagate to the epoch's time: `ẋ = u`, `ḃ = d`, process noise `diag(q_x I, q_b, q_d)`.
    fn predict(&mut self, epoch: &Epoch<D>) -> Result<(), EngineError> {
        let Some((engine, _, last_t)) = self.engaged.as_mut() else { return Ok(()) };
        let dt = epoch.t_s - *last_t;
        let mut v = Matrix::<N>::zeros();
        for j in 0..D {
            v[(j, j)] = self.tuning.position_random_walk_m2_per_s;
        }
        v[(Self::B, Self::B)] = self.tuning.clock_random_walk_m2_per_s;
        v[(Self::DRIFT, Self::DRIFT)] = self.tuning.drift_random_walk_m2_per_s3;
        let mut dynamics = Dynamics::still(v);
        dynamics.a[(Self::B, Self::DRIFT)] = 1.0;
        if let Some(u) = &epoch.velocity {
            for j in 0..D {
                dynamics.u_bar[j] = u[j];
            }
        }
        engine.propagate(dt, &dynamics, &Information::zero())?;
        *last_t = epoch.t_s;
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn report(
        &self,
        engine: &RiccatiEngine<N>,
        origin: &SVector<f64, D>,
        epoch: &Epoch<D>,
        first: &FirstStage<D>,
        nis: f64,
        nis_gate: f64,
        applied: bool,
    ) -> RefinedFix<D> {
        let z = engine.state();
        let p = engine.covariance();
        let position = origin + SVector::<f64, D>::from_fn(|j, _| z[j]);
        RefinedFix {
            position,
            clock_bias_m: z[Self::B],
            clock_drift_m_per_s: z[Self::DRIFT],
            position_covariance: nalgebra::SMatrix::<f64, D, D>::from_fn(|i, j| p[(i, j)]),
            clock_bias_sigma_m: p[(Self::B, Self::B)].max(0.0).sqrt(),
            clock_drift_sigma_m_per_s: p[(Self::DRIFT, Self::DRIFT)].max(0.0).sqrt(),
            nis,
            nis_gate,
            disagreement_m: (position - first.position).norm(),
            applied,
            residuals_m: residuals(engine, origin, epoch),
            excluded: self.used.iter().enumerate().filter(|(_, u)| !**u).map(|(i, _)| i).collect(),
        }
    }
}

/// The measurement row and predicted range of satellite `z` (relative to the origin) at state
/// `state`: `∂ȳ/∂Z = [(x − z)ᵀ/|x − z|, 1, 0]`, `ȳ̂ = |x − z| + b`.
fn linearise<const D: usize, const N: usize>(state: &Vector<N>, z: &SVector<f64, D>) -> (Vector<N>, f64) {
    let offset = SVector::<f64, D>::from_fn(|j, _| state[j]) - z;
    let distance = offset.norm();
    let mut row = Vector::<N>::zeros();
    if distance > 0.0 {
        for j in 0..D {
            row[j] = offset[j] / distance;
        }
    }
    row[D] = 1.0;
    (row, distance + state[D])
}

/// One attempt at an epoch: the posterior and the numbers the supervisor tests.
struct Fit<const N: usize> {
    posterior: RiccatiEngine<N>,
    /// NIS of the used satellites' innovations against the prior.
    nis: f64,
    /// Σ (post-fit residual / σ)² over the used satellites.
    post_fit_chi2: f64,
    /// RMS post-fit residual over the used satellites (m).
    residual_rms_m: f64,
    /// The used satellite with the largest standardised post-fit residual
    /// `rᵢ / √(σ² − hᵢᵀP⁺hᵢ)`.
    worst: Option<usize>,
}

/// Gauss–Newton iterated update from `prior` (IEKF) with the satellites where `used` is true,
/// and its test numbers. The NIS `νᵀ(HPHᵀ + R)⁻¹ν` is computed in information form as
/// `q Σνᵢ² − gᵀ P⁺ g` with `g = q Hᵀν` (Woodbury), so nothing is `l × l`.
fn fit<const D: usize, const N: usize>(
    prior: &RiccatiEngine<N>,
    origin: &SVector<f64, D>,
    epoch: &Epoch<D>,
    used: &[bool],
    sigma_m: f64,
) -> Result<Fit<N>, EngineError> {
    let q = 1.0 / (sigma_m * sigma_m);
    let mut nis = f64::NAN;
    let mut linearisation = *prior.state();
    let mut posterior = prior.clone();
    let in_use = || epoch.satellites.iter().zip(used).enumerate().filter(|(_, (_, u))| **u);
    for iteration in 0..MAX_ITERATIONS {
        let mut info = Information::<N>::zero();
        let mut sum_nu2 = 0.0;
        let mut g = Vector::<N>::zeros();
        for (_, (sat, _)) in in_use() {
            let z = sat.position - origin;
            let (row, predicted) = linearise::<D, N>(&linearisation, &z);
            // y_lin = ȳ − h(Z_lin) + H Z_lin: the update then moves by P⁺Hᵀq(ȳ − h(Z_lin) − H(Z⁻ − Z_lin)).
            let innovation = sat.range_m - predicted;
            info.add_row(&row, innovation + row.dot(&linearisation), q);
            if iteration == 0 {
                sum_nu2 += q * innovation * innovation;
                g += row * (q * innovation);
            }
        }
        let mut trial = prior.clone();
        trial.update(&info)?;
        if iteration == 0 {
            nis = (sum_nu2 - g.dot(&(trial.covariance() * g))).max(0.0);
        }
        let step = (trial.state() - linearisation).amax();
        linearisation = *trial.state();
        posterior = trial;
        if step < ITERATION_TOLERANCE {
            break;
        }
    }
    let (mut chi2, mut count, mut worst, mut worst_score) = (0.0, 0usize, None, 0.0);
    for (i, (sat, _)) in in_use() {
        let (row, predicted) = linearise::<D, N>(posterior.state(), &(sat.position - origin));
        let r = sat.range_m - predicted;
        chi2 += q * r * r;
        count += 1;
        let variance = (sigma_m * sigma_m - row.dot(&(posterior.covariance() * row))).max(1e-3 * sigma_m * sigma_m);
        let score = r * r / variance;
        if score > worst_score {
            (worst, worst_score) = (Some(i), score);
        }
    }
    let residual_rms_m = if count == 0 { 0.0 } else { (chi2 / q / count as f64).sqrt() };
    Ok(Fit { posterior, nis, post_fit_chi2: chi2, residual_rms_m, worst })
}

fn residuals<const D: usize, const N: usize>(
    engine: &RiccatiEngine<N>,
    origin: &SVector<f64, D>,
    epoch: &Epoch<D>,
) -> Vec<f64> {
    epoch.satellites.iter().map(|s| s.range_m - linearise::<D, N>(engine.state(), &(s.position - origin)).1).collect()
}

/// χ²(k) quantile at [`NIS_GATE_PROBABILITY`] by the Wilson–Hilferty approximation: at this
/// tail it errs on the high (permissive) side, by 2.2% at k = 5 and 1.1% at k = 10.
pub fn chi_square_quantile(k: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + NIS_GATE_Z * a.sqrt()).powi(3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::Satellite;
    use nalgebra::Vector3;

    /// Wilson–Hilferty against tabulated χ² quantiles at 1 − 10⁻⁴: above them, by < 2.5%.
    #[test]
    fn chi_square_gate_matches_the_tables() {
        for (k, table) in [(5.0, 25.745), (10.0, 35.564), (20.0, 52.386), (30.0, 66.619)] {
            let got = chi_square_quantile(k);
            let relative = (got - table) / table;
            assert!((0.0..0.025).contains(&relative), "k = {k}: {got} against {table}");
        }
    }

    fn epoch(t_s: f64, body: &Vector3<f64>, bias: f64, anchors: &[Vector3<f64>]) -> Epoch<3> {
        Epoch {
            t_s,
            velocity: None,
            satellites: anchors
                .iter()
                .enumerate()
                .map(|(i, z)| Satellite {
                    id: format!("A{i}"),
                    position: *z,
                    velocity: None,
                    range_m: (body - z).norm() + bias,
                })
                .collect(),
        }
    }

    /// Engaged from a first stage 3 m off, the first update is the snapshot solution (exact on
    /// noise-free ranges); a first stage that explains the ranges but sits 500 m away from a
    /// second stage that also does is a disagreement, and three of them reset the stage.
    #[test]
    fn engages_at_the_snapshot_solution_and_resets_on_persistent_disagreement() {
        let anchors = [
            Vector3::new(0.0, 0.0, 3.0),
            Vector3::new(900.0, 0.0, 25.0),
            Vector3::new(900.0, 700.0, 2.0),
            Vector3::new(0.0, 800.0, 28.0),
            Vector3::new(400.0, 300.0, 30.0),
            Vector3::new(50.0, 500.0, 1.0),
        ];
        let body = Vector3::new(300.0, 200.0, 1.5);
        let mut filter = LocalFilter::<3, 5>::new(RefineTuning::for_ranges(0.01, 0.0));
        let near = FirstStage {
            position: body + Vector3::new(2.0, -2.0, 1.0),
            clock_bias_m: 4.0,
            position_sigma_m: Vector3::repeat(1.0),
            residual_spread_m: 0.0,
        };
        let fix = filter.process(&epoch(0.0, &body, 5.0, &anchors), &near).unwrap().expect("engaged");
        assert!((fix.position - body).norm() < 1e-6, "snapshot solution {:?}", fix.position);
        assert!((fix.clock_bias_m - 5.0).abs() < 1e-6);
        // A first stage that claims, credibly, to be 500 m away.
        let far = FirstStage { position: body + Vector3::new(500.0, 0.0, 0.0), ..near };
        for k in 1..=2 {
            let fix = filter.process(&epoch(k as f64, &body, 5.0, &anchors), &far).unwrap().unwrap();
            assert!(!fix.applied, "epoch {k} is a strike");
        }
        assert_eq!(filter.resets(), 0);
        let _ = filter.process(&epoch(3.0, &body, 5.0, &anchors), &far).unwrap();
        assert_eq!(filter.resets(), 1, "three strikes reset the stage");
    }
}
