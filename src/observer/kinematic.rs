//! The second stage's filter math: a Kalman filter on the original pseudorange model with the
//! receiver's motion, its clocks and their drift as states, iterated at each epoch (IEKF).
//!
//! # State
//! `Z = [x − o, v, d, b₀ … b_{G−1}]` (size `M = 2D + 1 + G`): position about a working origin
//! `o`, velocity, the receiver clock drift `d = ḃ` (one oscillator drives every clock), and one
//! clock bias per clock group (satellite system). An inter-system bias is `b_g − b_ref`. A group
//! not seen yet has its row and column of `P` at zero and is opened from a seen one
//! ([`open_group`]).
//!
//! # Motion (one per mode of [`super::refine`]'s interacting multiple model)
//! * [`Motion::Static`]: `v ≡ 0` (its rows of `Φ` and `P` are zero), `x` a random walk of
//!   `q_x` m²/s per axis;
//! * [`Motion::ConstantVelocity`]: `ẋ = v`, `v̇ = w`, `w` white acceleration of power spectral
//!   density `q_a` (m²/s³) per axis — discretised exactly: `Q_xx = q_a Δt³/3`,
//!   `Q_xv = q_a Δt²/2`, `Q_vv = q_a Δt`;
//! * an epoch's measured velocity `u` (a velocity sensor) overrides both: `x += u Δt`, `v = u`.
//!
//! Clocks: `b_g += d Δt` for every group, with the common white-frequency noise `q_b` (all groups
//! alike), random-walk frequency noise `q_d` on `d`, and an independent random walk `q_isb` on
//! each group (the inter-system biases wander slowly).
//!
//! # Measurements
//! Pseudorange `ȳᵢ = |x − zᵢ| + b_{g(i)}` (row `[uᵢᵀ, 0, 0, 1 at g(i)]`, `uᵢ = (x − zᵢ)/|x − zᵢ|`),
//! and, when the satellite carries it and its velocity is known, the pseudorange rate
//! `ẏᵢ = uᵢᵀ(v − żᵢ) + d` (row `[(I − uᵢuᵢᵀ)(v − żᵢ)ᵀ/|x − zᵢ|, uᵢᵀ, 1, 0]`), each weighted by its
//! own σ. The update is Gauss–Newton iterated from the prediction, in information form on the
//! engine of [`super::engine`] (which takes a singular `P`, as the static mode's is).

use nalgebra::SVector;

use super::engine::{EngineError, Information, RiccatiEngine};
use super::epoch::{Epoch, MAX_CLOCK_GROUPS, Satellite};
use super::linalg::{
    Matrix, Vector, all_finite, is_semidefinite_estimate, mul_sparse, mul_vec_sparse, posterior_and_log_det,
    psd_factor, spd_log_det, symmetrize,
};
use crate::persist::persist_enum;

/// Gauss–Newton iterations of the measurement update at most.
const MAX_ITERATIONS: usize = 8;
/// Iteration stops when the state moves less than this (m, m/s).
const ITERATION_TOLERANCE: f64 = 1e-7;
/// A Gauss–Newton step whose position moved by less than this fraction of every used
/// satellite's distance leaves the rows, and so the posterior, unchanged to that fraction: the
/// next iterate's step is then predicted instead of computed ([`next_gradient`]).
const FROZEN_ROWS_FRACTION: f64 = 1e-6;

/// How the receiver moves between epochs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    /// Not at all: `v ≡ 0`, position random walk `q_x` (m²/s per axis).
    Static {
        /// `q_x` (m²/s).
        position_random_walk_m2_per_s: f64,
    },
    /// Constant velocity driven by white acceleration.
    ConstantVelocity {
        /// Power spectral density `q_a` of the acceleration per axis (m²/s³).
        acceleration_psd_m2_per_s3: f64,
    },
}

/// The clocks' process noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockNoise {
    /// White frequency noise `q_b` (m²/s), common to every group.
    pub clock_random_walk_m2_per_s: f64,
    /// Random-walk frequency noise `q_d` (m²/s³).
    pub drift_random_walk_m2_per_s3: f64,
    /// Independent random walk of each group's bias `q_isb` (m²/s).
    pub inter_system_random_walk_m2_per_s: f64,
}

/// Indices of `Z` for dimension `D` and `M` states.
#[derive(Clone, Copy, Debug)]
pub struct Layout<const D: usize, const M: usize>;

impl<const D: usize, const M: usize> Layout<D, M> {
    const CHECK: () = assert!(M > 2 * D + 1 && M - 2 * D - 1 <= MAX_CLOCK_GROUPS, "M = 2D + 1 + G, 1 ≤ G ≤ 5");
    /// Clock groups the state has room for.
    pub const GROUPS: usize = M - 2 * D - 1;
    /// Index of the drift.
    pub const DRIFT: usize = 2 * D;

    /// Index of velocity component `j`.
    pub const fn velocity(j: usize) -> usize {
        D + j
    }

    /// Index of group `g`'s clock bias.
    pub const fn bias(g: usize) -> usize {
        2 * D + 1 + g
    }
}

/// Which clock groups the state has opened.
pub type Groups = [bool; MAX_CLOCK_GROUPS];

/// Defaults for a measurement without its own σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Noise {
    /// σ of a pseudorange (m).
    pub range_sigma_m: f64,
    /// σ of a pseudorange rate (m/s).
    pub range_rate_sigma_m_per_s: f64,
}

impl Noise {
    /// σ of satellite `s`'s pseudorange.
    pub fn range_sigma<const D: usize>(&self, s: &Satellite<D>) -> f64 {
        s.range_sigma_m.unwrap_or(self.range_sigma_m)
    }

    /// σ of satellite `s`'s range rate.
    pub fn range_rate_sigma<const D: usize>(&self, s: &Satellite<D>) -> f64 {
        s.range_rate_sigma_m_per_s.unwrap_or(self.range_rate_sigma_m_per_s)
    }
}

/// Whether satellite `s` gives a usable range rate (measured, and the satellite's velocity known).
pub fn has_range_rate<const D: usize>(s: &Satellite<D>) -> bool {
    s.range_rate_m_per_s.is_some() && s.velocity.is_some()
}

/// Propagate over `dt_s` with `motion` (or the measured velocity `u`, which overrides it) and the
/// clock noise, on the groups opened: `engine` becomes the prediction from `start` (the IMM's
/// mixed estimate of the mode, `RiccatiEngine::new_semidefinite` would take it) or, without
/// one, from its own estimate.
pub fn predict<const D: usize, const M: usize>(
    engine: &mut RiccatiEngine<M>,
    start: Option<&(Vector<M>, Matrix<M>)>,
    dt_s: f64,
    motion: Motion,
    measured_velocity: Option<&SVector<f64, D>>,
    clocks: &ClockNoise,
    groups: &Groups,
) -> Result<(), EngineError> {
    let () = Layout::<D, M>::CHECK;
    let mut phi = Matrix::<M>::identity();
    let mut offset = Vector::<M>::zeros();
    let mut q = Matrix::<M>::zeros();
    let dt = dt_s;
    match (measured_velocity, motion) {
        (Some(u), _) => {
            for j in 0..D {
                let v = Layout::<D, M>::velocity(j);
                phi[(v, v)] = 0.0;
                offset[j] = u[j] * dt;
                offset[v] = u[j];
            }
            let qx = match motion {
                Motion::Static { position_random_walk_m2_per_s } => position_random_walk_m2_per_s,
                Motion::ConstantVelocity { .. } => 0.0,
            };
            for j in 0..D {
                q[(j, j)] = qx * dt;
            }
        }
        (None, Motion::Static { position_random_walk_m2_per_s }) => {
            for j in 0..D {
                let v = Layout::<D, M>::velocity(j);
                phi[(v, v)] = 0.0;
                q[(j, j)] = position_random_walk_m2_per_s * dt;
            }
        }
        (None, Motion::ConstantVelocity { acceleration_psd_m2_per_s3: qa }) => {
            for j in 0..D {
                let v = Layout::<D, M>::velocity(j);
                phi[(j, v)] = dt;
                q[(j, j)] = qa * dt.powi(3) / 3.0;
                q[(j, v)] = qa * dt * dt / 2.0;
                q[(v, j)] = qa * dt * dt / 2.0;
                q[(v, v)] = qa * dt;
            }
        }
    }
    let drift = Layout::<D, M>::DRIFT;
    let (qb, qd) = (clocks.clock_random_walk_m2_per_s, clocks.drift_random_walk_m2_per_s3);
    q[(drift, drift)] = qd * dt;
    for g in (0..Layout::<D, M>::GROUPS).filter(|g| groups[*g]) {
        let bg = Layout::<D, M>::bias(g);
        phi[(bg, drift)] = dt;
        q[(bg, drift)] = qd * dt * dt / 2.0;
        q[(drift, bg)] = qd * dt * dt / 2.0;
        for h in (0..Layout::<D, M>::GROUPS).filter(|h| groups[*h]) {
            q[(bg, Layout::<D, M>::bias(h))] = qb * dt + qd * dt.powi(3) / 3.0;
        }
        q[(bg, bg)] += clocks.inter_system_random_walk_m2_per_s * dt;
    }
    // `RiccatiEngine::predict` (`X ← Φ X + o`, `P ← Φ P Φᵀ + Q`) with the products skipping
    // the zeros of this sparse `Φ`: the same numbers. `Φ P` is taken as `(P Φᵀ)ᵀ`, whose
    // entries are the same products summed in the same order (`P` is exactly symmetric, as
    // an engine's or a mixed start's is): `mul_sparse` skips the zeros of its right factor,
    // and `Φᵀ` has a few non-zeros where `P` has none.
    let (x0, p0) = start.map_or((engine.state(), engine.covariance()), |(x, p)| (x, p));
    let x = mul_vec_sparse(&phi, x0) + offset;
    debug_assert!(p0 == &p0.transpose(), "Φ P as (P Φᵀ)ᵀ takes P exactly symmetric");
    let phi_t = phi.transpose();
    let p = symmetrize(&(mul_sparse(&mul_sparse(p0, &phi_t).transpose(), &phi_t) + q));
    // `new_semidefinite`'s check; its symmetrisation would change nothing (`p` is exactly
    // symmetric already).
    if is_semidefinite_estimate(&x, &p) {
        *engine = RiccatiEngine::from_checked_semidefinite(x, p);
        return Ok(());
    }
    // Whatever the engine makes of it (a non-finite estimate is its error to report).
    if let Some((x0, p0)) = start {
        *engine = RiccatiEngine::new_semidefinite(*x0, *p0)?;
    }
    engine.predict(&phi, &offset, &q)
}

/// Open clock group `g` from the opened group `from`: `b_g = b_from` with the same covariance
/// plus `sigma_m²` of its own (an inter-system bias not known yet).
pub fn open_group<const D: usize, const M: usize>(
    engine: &mut RiccatiEngine<M>,
    g: usize,
    from: usize,
    sigma_m: f64,
) -> Result<(), EngineError> {
    let (bg, bf) = (Layout::<D, M>::bias(g), Layout::<D, M>::bias(from));
    let mut t = Matrix::<M>::identity();
    t[(bg, bg)] = 0.0;
    t[(bg, bf)] = 1.0;
    engine.transform(&t, &Vector::zeros())?;
    let mut q = Matrix::<M>::zeros();
    q[(bg, bg)] = sigma_m * sigma_m;
    engine.predict(&Matrix::identity(), &Vector::zeros(), &q)
}

/// Add `sigma_m²` of common-mode uncertainty to every opened group's bias: a receiver clock
/// step moves every clock alike, so the inter-system biases stay known.
pub fn loosen_clock<const D: usize, const M: usize>(
    engine: &mut RiccatiEngine<M>,
    groups: &Groups,
    sigma_m: f64,
) -> Result<(), EngineError> {
    let mut q = Matrix::<M>::zeros();
    for g in (0..Layout::<D, M>::GROUPS).filter(|g| groups[*g]) {
        for h in (0..Layout::<D, M>::GROUPS).filter(|h| groups[*h]) {
            q[(Layout::<D, M>::bias(g), Layout::<D, M>::bias(h))] = sigma_m * sigma_m;
        }
    }
    engine.predict(&Matrix::identity(), &Vector::zeros(), &q)
}

/// A measurement's row and predicted value at state `z` (origin-relative satellite position
/// `zi`).
fn range_row<const D: usize, const M: usize>(z: &Vector<M>, zi: &SVector<f64, D>, clock: usize) -> (Vector<M>, f64) {
    let offset = SVector::<f64, D>::from_fn(|j, _| z[j]) - zi;
    let distance = offset.norm();
    let mut row = Vector::<M>::zeros();
    if distance > 0.0 {
        for j in 0..D {
            row[j] = offset[j] / distance;
        }
    }
    let b = Layout::<D, M>::bias(clock);
    row[b] = 1.0;
    (row, distance + z[b])
}

/// The range rate's row and predicted value at `z`.
fn range_rate_row<const D: usize, const M: usize>(
    z: &Vector<M>,
    zi: &SVector<f64, D>,
    satellite_velocity: &SVector<f64, D>,
) -> (Vector<M>, f64) {
    let offset = SVector::<f64, D>::from_fn(|j, _| z[j]) - zi;
    let distance = offset.norm();
    let mut row = Vector::<M>::zeros();
    let drift = Layout::<D, M>::DRIFT;
    row[drift] = 1.0;
    if distance == 0.0 {
        return (row, z[drift]);
    }
    let u = offset / distance;
    let relative = SVector::<f64, D>::from_fn(|j, _| z[Layout::<D, M>::velocity(j)]) - satellite_velocity;
    let along = u.dot(&relative);
    let across = (relative - u * along) / distance;
    for j in 0..D {
        row[j] = across[j];
        row[Layout::<D, M>::velocity(j)] = u[j];
    }
    (row, along + z[drift])
}

/// What one attempt at an epoch gave.
#[derive(Clone, Debug)]
pub struct Fit<const M: usize> {
    /// The posterior.
    pub posterior: RiccatiEngine<M>,
    /// Normalised innovation squared of the used measurements against the prior.
    pub nis: f64,
    /// `ln det(HPHᵀ + R) − ln det R` at the prior: with `nis`, the mode's likelihood.
    pub log_det_ratio: f64,
    /// Σ (post-fit residual / σ)² over the used measurements.
    pub post_fit_chi2: f64,
    /// Measurements used (pseudoranges + range rates): the χ² degrees of freedom.
    pub measurements: usize,
    /// Pseudoranges used.
    pub ranges: usize,
    /// RMS post-fit pseudorange residual over the used satellites (m).
    pub residual_rms_m: f64,
}

impl<const M: usize> Fit<M> {
    /// `ln` of the Gaussian likelihood of the innovations, up to the terms every mode shares.
    pub fn log_likelihood(&self) -> f64 {
        -0.5 * (self.nis + self.log_det_ratio)
    }

    /// The used satellite with the largest standardised post-fit residual (pseudorange or
    /// rate) `rᵢ / √(σᵢ² − hᵢᵀP⁺hᵢ)`, of the fit of `epoch` with `used` about `origin`: the one
    /// fault exclusion removes. Computed when asked (only an epoch no mode explains needs it).
    pub fn worst<const D: usize>(
        &self,
        origin: &SVector<f64, D>,
        epoch: &Epoch<D>,
        used: &[bool],
        noise: &Noise,
    ) -> Option<usize> {
        let (mut worst, mut worst_score) = (None, 0.0);
        let (z, p) = (self.posterior.state(), self.posterior.covariance());
        let mut score = |i: usize, row: &Vector<M>, r: f64, sigma: f64| {
            let variance = (sigma * sigma - row.dot(&mul_vec_sparse(p, row))).max(1e-3 * sigma * sigma);
            let standardised = r * r / variance;
            if standardised > worst_score {
                (worst, worst_score) = (Some(i), standardised);
            }
        };
        for (i, s) in epoch.satellites.iter().enumerate().filter(|(i, _)| used[*i]) {
            let zi = s.position - origin;
            let (row, predicted) = range_row::<D, M>(z, &zi, s.clock);
            score(i, &row, s.range_m - predicted, noise.range_sigma(s));
            if let (Some(rate), Some(velocity)) = (s.range_rate_m_per_s, s.velocity.as_ref()) {
                let (row, predicted) = range_rate_row::<D, M>(z, &zi, velocity);
                score(i, &row, rate - predicted, noise.range_rate_sigma(s));
            }
        }
        worst
    }
}

/// Gauss–Newton iterated update from `prior` with the satellites where `used` is true. The NIS
/// `νᵀ(HPHᵀ + R)⁻¹ν` is computed in information form as `νᵀR⁻¹ν − gᵀP⁺g`, `g = HᵀR⁻¹ν`
/// (Woodbury), and `det(HPHᵀ + R)/det R = det(I + LᵀHᵀR⁻¹HL)` with `P = LLᵀ`, so nothing is
/// `l × l`.
pub fn fit<const D: usize, const M: usize>(
    prior: &RiccatiEngine<M>,
    origin: &SVector<f64, D>,
    epoch: &Epoch<D>,
    used: &[bool],
    noise: &Noise,
) -> Result<Fit<M>, EngineError> {
    let mut nis = f64::NAN;
    let mut log_det_ratio = 0.0;
    let mut linearisation = *prior.state();
    // The prior's factor, for every iterate's update and the likelihood: the prior stays.
    let factor = psd_factor(prior.covariance());
    let mut estimate = (*prior.state(), *prior.covariance());
    let mut last = Information::<M>::zero();
    // Whether `estimate` is a `W Wᵀ` posterior `update` checked (finite, exactly symmetric).
    let mut checked = false;
    let in_use = || epoch.satellites.iter().zip(used).enumerate().filter(|(_, (_, u))| **u).map(|(i, (s, _))| (i, s));
    // A pseudorange's row is non-zero on the position and its clock's bias alone (`at[D]`, set
    // per satellite).
    let mut at: [usize; 4] = std::array::from_fn(|j| j);
    for iteration in 0..MAX_ITERATIONS {
        let mut info = Information::<M>::zero();
        let (mut sum_nu2, mut g) = (0.0, Vector::<M>::zeros());
        // `at`: the row's non-zeros (all of them when `None`).
        let mut add =
            |info: &mut Information<M>, row: &Vector<M>, at: Option<&[usize]>, innovation: f64, sigma: f64| {
                let q = 1.0 / (sigma * sigma);
                // y_lin = ȳ − h(Z_lin) + H Z_lin: the update then moves by P⁺Hᵀq(ȳ − h(Z_lin) − H(Z⁻ − Z_lin)).
                let y = innovation + row.dot(&linearisation);
                match at {
                    Some(at) => info.add_row_at(row, at, y, q),
                    None => info.add_row(row, y, q),
                }
                if iteration == 0 {
                    sum_nu2 += q * innovation * innovation;
                    g += row * (q * innovation);
                }
            };
        for (_, s) in in_use() {
            let zi = s.position - origin;
            let (row, predicted) = range_row::<D, M>(&linearisation, &zi, s.clock);
            let sparse = if D < at.len() {
                at[D] = Layout::<D, M>::bias(s.clock);
                Some(&at[..=D])
            } else {
                None
            };
            add(&mut info, &row, sparse, s.range_m - predicted, noise.range_sigma(s));
            if let (Some(rate), Some(velocity)) = (s.range_rate_m_per_s, s.velocity.as_ref()) {
                let (row, predicted) = range_rate_row::<D, M>(&linearisation, &zi, velocity);
                add(&mut info, &row, None, rate - predicted, noise.range_rate_sigma(s));
            }
        }
        let (trial, capacitance_log_det) = update(prior, &factor, &info)?;
        if iteration == 0 {
            nis = (sum_nu2 - g.dot(&mul_vec_sparse(&trial.1, &g))).max(0.0);
            log_det_ratio = capacitance_log_det.unwrap_or_else(|| log_det_capacitance(&factor, &info.matrix));
        }
        let moved = trial.0 - linearisation;
        let step = moved.amax();
        linearisation = trial.0;
        estimate = trial;
        checked = capacitance_log_det.is_some();
        if step < ITERATION_TOLERANCE {
            last = info;
            break;
        }
        // The next iterate's step, predicted from this one's posterior ([`next_gradient`]):
        // when it is below the tolerance, it is taken and the iteration stops — the confirming
        // iterate (its rows' outer products and its posterior) is not computed.
        let position_step = SVector::<f64, D>::from_fn(|j, _| moved[j]).norm();
        let next = next_gradient(&linearisation, position_step, origin, epoch, used, noise, &info)
            .map(|g| mul_vec_sparse(&estimate.1, &g));
        last = info;
        if let Some(next) = next.filter(|n| n.amax() < ITERATION_TOLERANCE) {
            estimate.0 += next;
            break;
        }
    }
    // The predicted last step keeps a checked posterior's state finite but for an overflow.
    let posterior = if checked && all_finite(&estimate.0) {
        RiccatiEngine::from_checked_semidefinite(estimate.0, estimate.1)
    } else {
        match RiccatiEngine::new_semidefinite(estimate.0, estimate.1) {
            Ok(posterior) => posterior,
            // What the engine's own update of the last iterate makes of it.
            Err(_) => {
                let mut posterior = prior.clone();
                posterior.update(&last)?;
                posterior
            }
        }
    };
    let (mut chi2, mut measurements, mut ranges, mut range_sum) = (0.0, 0usize, 0usize, 0.0);
    let standardised = |r: f64, sigma: f64| r * r / (sigma * sigma);
    for (_, s) in in_use() {
        let zi = s.position - origin;
        let (_, predicted) = range_row::<D, M>(posterior.state(), &zi, s.clock);
        let r = s.range_m - predicted;
        chi2 += standardised(r, noise.range_sigma(s));
        range_sum += r * r;
        ranges += 1;
        measurements += 1;
        if let (Some(rate), Some(velocity)) = (s.range_rate_m_per_s, s.velocity.as_ref()) {
            let (_, predicted) = range_rate_row::<D, M>(posterior.state(), &zi, velocity);
            chi2 += standardised(rate - predicted, noise.range_rate_sigma(s));
            measurements += 1;
        }
    }
    let residual_rms_m = if ranges == 0 { 0.0 } else { (range_sum / ranges as f64).sqrt() };
    Ok(Fit { posterior, nis, log_det_ratio, post_fit_chi2: chi2, measurements, ranges, residual_rms_m })
}

/// The gradient `g` whose step `P⁺ g` the next Gauss–Newton iterate takes from `z₁`, the
/// update of `information` (linearised at the previous iterate `z₀`: `Γ₀`, `v₀`). The iterate
/// from `z₁` is `z₂ = x⁻ + P⁺₁(v₁ − Γ₁x⁻)`, and `z₁` solves `(P⁻¹ + Γ₀)(z₁ − x⁻) = v₀ − Γ₀x⁻`, so
/// `z₂ − z₁ = P⁺₁ g` with `g = (v₁ − Γ₁z₁) − (v₀ − Γ₀z₁) = Σ qᵢ hᵢ(z₁)(ȳᵢ − pᵢ(z₁)) − (v₀ − Γ₀z₁)`
/// (a singular `P⁻` by continuity): the rows and predictions at `z₁` only, no outer product.
/// [`fit`] takes `P⁺₀ g` for the step, whose distance from `P⁺₁ g` is `(P⁺₁ − P⁺₀) g`: `P⁺` moves
/// with the rows, by about the position step `|z₁ − z₀|` over the satellites' distance. So only
/// when that ratio is below [`FROZEN_ROWS_FRACTION`] for every satellite (a GNSS epoch: a metre
/// against 2·10⁷ m) is there a gradient (else `None`, and the iterate is computed): the step
/// taken is then the iterate's to ~10⁻¹⁴ m, and the posterior covariance the previous
/// iterate's, relatively within that fraction of the next one's (real stations' fixes moved by
/// ≤ 6·10⁻⁹ m; an anchor room's, metres away, keep every iterate).
fn next_gradient<const D: usize, const M: usize>(
    z1: &Vector<M>,
    position_step_m: f64,
    origin: &SVector<f64, D>,
    epoch: &Epoch<D>,
    used: &[bool],
    noise: &Noise,
    information: &Information<M>,
) -> Option<Vector<M>> {
    let mut g = mul_vec_sparse(&symmetrize(&information.matrix), z1) - information.vector;
    for (s, _) in epoch.satellites.iter().zip(used).filter(|(_, u)| **u) {
        let zi = s.position - origin;
        let (row, predicted) = range_row::<D, M>(z1, &zi, s.clock);
        // A NaN distance or step is not frozen either.
        let frozen = position_step_m < FROZEN_ROWS_FRACTION * (predicted - z1[Layout::<D, M>::bias(s.clock)]);
        if !frozen {
            return None;
        }
        let sigma = noise.range_sigma(s);
        g += row * ((s.range_m - predicted) / (sigma * sigma));
        if let (Some(rate), Some(velocity)) = (s.range_rate_m_per_s, s.velocity.as_ref()) {
            let (row, predicted) = range_rate_row::<D, M>(z1, &zi, velocity);
            let sigma = noise.range_rate_sigma(s);
            g += row * ((rate - predicted) / (sigma * sigma));
        }
    }
    Some(g)
}

/// An estimate and its covariance.
type Estimate<const M: usize> = (Vector<M>, Matrix<M>);

/// The engine's measurement update of `prior` by `information` (`RiccatiEngine::update` with
/// `k = 1`: `IntervalMap::measurement`, whose transition is the identity, then `apply`) from the
/// prior's factor `factor` computed once per fit, on the states in use and with the posterior
/// as `W Wᵀ` (`linalg::posterior_and_log_det`: the engine's numbers to round-off, fixes within
/// 3·10⁻⁹ m of the engine's order of operations). Anything non-finite, or a gain factor other than 1, goes through the engine itself. With the
/// posterior comes `ln det(I + Lᵀ Γ L)` when the capacitance was factored here (the
/// likelihood's `log_det_ratio`), `None` otherwise.
fn update<const M: usize>(
    prior: &RiccatiEngine<M>,
    factor: &Matrix<M>,
    information: &Information<M>,
) -> Result<(Estimate<M>, Option<f64>), EngineError> {
    let finite = |m: &Matrix<M>, v: &Vector<M>| all_finite(m) && all_finite(v);
    if prior.gain_factor() == 1.0 && finite(&information.matrix, &information.vector) {
        let gamma = symmetrize(&information.matrix);
        let x0 = prior.state();
        let (p, log_det) = match posterior_and_log_det(factor, &gamma) {
            Some((p, log_det)) => (p, Some(log_det)),
            None => (*prior.covariance(), None),
        };
        let x = x0 + mul_vec_sparse(&p, &(information.vector - mul_vec_sparse(&gamma, x0)));
        if finite(&p, &x) {
            return Ok(((x, p), log_det));
        }
    }
    let mut posterior = prior.clone();
    posterior.update(information)?;
    Ok(((*posterior.state(), *posterior.covariance()), None))
}

/// `ln det(I + Lᵀ H L)` for the factor `L` of `P = L Lᵀ`.
fn log_det_capacitance<const M: usize>(l: &Matrix<M>, information: &Matrix<M>) -> f64 {
    let product = mul_sparse(&mul_sparse(&l.transpose(), information), l);
    let capacitance = symmetrize(&(Matrix::<M>::identity() + product));
    spd_log_det(&capacitance).unwrap_or(f64::INFINITY)
}

/// Post-fit pseudorange and range-rate residuals of every satellite at the state `z` (epoch
/// order; a rate where the satellite has one).
pub fn residuals<const D: usize, const M: usize>(
    z: &Vector<M>,
    origin: &SVector<f64, D>,
    epoch: &Epoch<D>,
) -> (Vec<f64>, Vec<Option<f64>>) {
    let n = epoch.satellites.len();
    let (mut ranges, mut rates) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for s in &epoch.satellites {
        let zi = s.position - origin;
        ranges.push(s.range_m - range_row::<D, M>(z, &zi, s.clock).1);
        rates.push(match (s.range_rate_m_per_s, s.velocity.as_ref()) {
            (Some(rate), Some(velocity)) => Some(rate - range_rate_row::<D, M>(z, &zi, velocity).1),
            _ => None,
        });
    }
    (ranges, rates)
}

// Snapshots (`crate::persist`).
persist_enum!([] Motion {
    0 => Static { position_random_walk_m2_per_s: f64 },
    1 => ConstantVelocity { acceleration_psd_m2_per_s3: f64 },
});

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    /// `D = 3`, one clock group: `[x, v, d, b]`.
    const M: usize = 8;

    /// Eight satellites at GPS distances around a receiver at the origin, ranges with a 30 m
    /// clock bias and a few metres of error each; a prior 4 m off.
    fn setup() -> (RiccatiEngine<M>, Epoch<3>) {
        let directions = [
            (0.3, 0.2, 0.93),
            (-0.6, 0.1, 0.79),
            (0.1, -0.7, 0.7),
            (0.8, 0.4, 0.44),
            (-0.3, -0.5, 0.81),
            (0.5, -0.2, 0.84),
            (-0.8, 0.5, 0.33),
            (0.05, 0.9, 0.43),
        ];
        let satellites = directions
            .iter()
            .enumerate()
            .map(|(i, (x, y, z))| {
                let position = Vector3::new(*x, *y, *z).normalize() * 2.2e7;
                Satellite::new(format!("G{i:02}"), position, None, position.norm() + 30.0 + (i as f64 - 3.5) * 0.7)
            })
            .collect();
        let mut x0 = Vector::<M>::zeros();
        (x0[0], x0[1], x0[2], x0[Layout::<3, M>::bias(0)]) = (4.0, -3.0, 2.0, 25.0);
        let mut p0 = Matrix::<M>::identity() * 25.0;
        for j in 0..3 {
            p0[(Layout::<3, M>::velocity(j), Layout::<3, M>::velocity(j))] = 0.0;
        }
        (RiccatiEngine::new_semidefinite(x0, p0).unwrap(), Epoch { t_s: 0.0, velocity: None, satellites })
    }

    /// The information of every satellite's range linearised at `z`, as `fit` builds it.
    fn information(z: &Vector<M>, epoch: &Epoch<3>, noise: &Noise) -> Information<M> {
        let mut info = Information::zero();
        for s in &epoch.satellites {
            let (row, predicted) = range_row::<3, M>(z, &s.position, s.clock);
            let sigma = noise.range_sigma(s);
            info.add_row(&row, s.range_m - predicted + row.dot(z), 1.0 / (sigma * sigma));
        }
        info
    }

    /// `P⁺₀ g` is the step the next Gauss–Newton iterate takes, to far below the tolerance.
    #[test]
    fn the_predicted_step_is_the_next_iterates() {
        let (prior, epoch) = setup();
        let noise = Noise { range_sigma_m: 1.0, range_rate_sigma_m_per_s: 0.1 };
        let factor = psd_factor(prior.covariance());
        let used = vec![true; epoch.satellites.len()];
        let mut z = *prior.state();
        for _ in 0..3 {
            let info = information(&z, &epoch, &noise);
            let ((z1, p1), _) = update(&prior, &factor, &info).unwrap();
            let step = SVector::<f64, 3>::from_fn(|j, _| z1[j] - z[j]).norm();
            let predicted = next_gradient(&z1, step, &Vector3::zeros(), &epoch, &used, &noise, &info)
                .map(|g| mul_vec_sparse(&p1, &g))
                .expect("GNSS distances: the rows are frozen");
            let ((z2, _), _) = update(&prior, &factor, &information(&z1, &epoch, &noise)).unwrap();
            let actual = z2 - z1;
            assert!((predicted - actual).amax() < 1e-12 + 1e-6 * actual.amax(), "{predicted} against {actual}");
            z = z1;
        }
    }

    /// The fit (predicted last step) against iterating to convergence: the same estimate well
    /// within the iteration's tolerance (10⁻⁸ m), the same covariance to 10⁻⁶ of itself.
    #[test]
    fn a_fit_equals_the_fully_iterated_update() {
        let (prior, epoch) = setup();
        let noise = Noise { range_sigma_m: 1.0, range_rate_sigma_m_per_s: 0.1 };
        let used = vec![true; epoch.satellites.len()];
        let fit = fit(&prior, &Vector3::zeros(), &epoch, &used, &noise).unwrap();
        let factor = psd_factor(prior.covariance());
        let mut z = *prior.state();
        let mut p = *prior.covariance();
        for _ in 0..20 {
            (z, p) = update(&prior, &factor, &information(&z, &epoch, &noise)).unwrap().0;
        }
        assert!((fit.posterior.state() - z).amax() < 1e-8, "{} against {z}", fit.posterior.state());
        assert!((fit.posterior.covariance() - p).amax() < 1e-6 * p.amax());
    }

    /// Metres from the sources (an anchor room), a step is not small against their distance:
    /// no prediction, the iterate is computed.
    #[test]
    fn short_distances_are_iterated() {
        let (prior, mut epoch) = setup();
        for s in &mut epoch.satellites {
            s.position = s.position.normalize() * 8.0;
            s.range_m = s.position.norm() + 30.0;
        }
        let noise = Noise { range_sigma_m: 1.0, range_rate_sigma_m_per_s: 0.1 };
        let used = vec![true; epoch.satellites.len()];
        let info = information(prior.state(), &epoch, &noise);
        let ((z1, _), _) = update(&prior, &psd_factor(prior.covariance()), &info).unwrap();
        let step = SVector::<f64, 3>::from_fn(|j, _| z1[j] - prior.state()[j]).norm();
        assert!(next_gradient(&z1, step, &Vector3::zeros(), &epoch, &used, &noise, &info).is_none());
    }
}
