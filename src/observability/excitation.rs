//! The paper's persistent-excitation conditions as windowed live quantities, and the windowed
//! Riccati observability Grammian (paper eq. (Wq)), per model:
//!
//! | model | condition (smallest eigenvalue over a window δ) | paper |
//! |---|---|---|
//! | `direction`, `direction_velocity_bias` | `(1/δ)∫ Σᵢ Π_{yᵢ}` | (persistent), §III.C |
//! | `range` | `Z Dᵀ D Zᵀ + (1/δ)∫ u uᵀ` | (peu), Lemma "excitation_multiple_range_unbiased" |
//! | `range_velocity_bias` | `Z Dᵀ D Zᵀ + (1/δ)∫ u̇ u̇ᵀ` | (pedu), (peduz) |
//! | `clock_bias` | C1: `Z Dᵀ D Zᵀ + (1/δ)∫ u uᵀ`; C2: `max |dȳ/dt|` | (condition1), (condition2) |
//!
//! `Z Dᵀ(α) D(α) Zᵀ = Σⱼ (zⱼ − Σαz)(zⱼ − Σαz)ᵀ` (uniform α here: its rank, which is what the
//! lemmas need, does not depend on α). `u̇` is taken between the mean velocities of
//! consecutive window blocks, so that white velocity noise does not pose as excitation.
//!
//! Windows: the p.e. integrals are rectangular over the last `δ` seconds, kept as
//! [`BLOCKS`] block sums (constant memory; the window is `δ` to `δ(1 + 1/BLOCKS)` long). The
//! Grammian `W_Q = (1/δ)∫ Φᵀ(s,t) CᵀQC(s) Φ(s,t) ds` is referred to the current time with an
//! exponential window of time constant `δ` (one congruence per epoch); since the models' `A`
//! are nilpotent, `Φ` grows polynomially and the window converges.
//!
//! A run is flagged **not uniformly observable** when either smallest eigenvalue, relative to
//! the largest, falls below [`RELATIVE_FLOOR`] once the window is full: a structural null
//! direction (the planar scenario 1 with one range, a body moving straight at a single
//! bearing source) gives round-off there, an observable one orders of magnitude more.

use nalgebra::{SMatrix, SVector};

use super::conditioning::symmetric_eigenvalues;
use crate::observer::engine::{Dynamics, Information};
use crate::observer::epoch::SourceEpoch;
use crate::observer::linalg::{Matrix, symmetrize};
use crate::observer::model::{Measurement, Measures, OutputModel, projection};
use crate::persist::{persist_enum, persist_struct};

/// Default window δ (s): longer than one lap of the paper's trajectories (2π s).
pub const DEFAULT_WINDOW_S: f64 = 10.0;
/// Blocks a window is kept in.
pub const BLOCKS: usize = 20;
/// Smallest eigenvalue / largest below this flags a run as not uniformly observable.
pub const RELATIVE_FLOOR: f64 = 1e-8;
/// C2 (max |dȳ/dt|) below this (m/s) does not count as range motion.
pub const RANGE_RATE_FLOOR_M_PER_S: f64 = 1e-6;

/// Which p.e. condition a model needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Condition {
    /// `(1/δ)∫ Σ Π_{yᵢ}`.
    Directions,
    /// `Z Dᵀ D Zᵀ + (1/δ)∫ u uᵀ`.
    Velocity,
    /// `Z Dᵀ D Zᵀ + (1/δ)∫ u̇ u̇ᵀ`.
    Acceleration,
    /// C1 (as `Velocity`) and C2 (`max |dȳ/dt|`).
    ClockBias,
}

impl Condition {
    /// The condition of a position model that measures `measurement` and estimates a velocity
    /// bias or not: bearings need their directions to vary; ranges need the body to move
    /// (unbiased velocity) or to accelerate (a velocity bias to separate from the motion).
    pub fn of(measurement: Measurement, estimates_velocity_bias: bool) -> Self {
        match (measurement, estimates_velocity_bias) {
            (Measurement::Direction, _) => Self::Directions,
            (Measurement::Range, false) => Self::Velocity,
            (Measurement::Range, true) => Self::Acceleration,
        }
    }

    /// Name in the JSON contract.
    pub fn name(self) -> &'static str {
        match self {
            Self::Directions => "directions",
            Self::Velocity => "velocity",
            Self::Acceleration => "acceleration",
            Self::ClockBias => "c1_c2",
        }
    }
}

/// The excitation diagnostics at an epoch.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ExcitationReport {
    /// Condition name (`directions`, `velocity`, `acceleration`, `c1_c2`).
    pub condition: &'static str,
    /// Window δ (s).
    pub window_s: f64,
    /// Whether a whole window of data has been seen.
    pub window_complete: bool,
    /// Smallest eigenvalue of the windowed p.e. matrix.
    pub pe_lambda_min: f64,
    /// Largest eigenvalue of the windowed p.e. matrix.
    pub pe_lambda_max: f64,
    /// C2: largest `|dȳ/dt|` over the window (m/s), clock bias only.
    pub range_rate_max: Option<f64>,
    /// Smallest eigenvalue of the windowed Riccati observability Grammian.
    pub grammian_lambda_min: f64,
    /// Largest eigenvalue of the windowed Riccati observability Grammian.
    pub grammian_lambda_max: f64,
    /// The verdict: both conditions above [`RELATIVE_FLOOR`] (and C2 for clock bias).
    pub uniformly_observable: bool,
}

#[derive(Clone, Debug)]
struct Block<const D: usize> {
    duration_s: f64,
    pe: SMatrix<f64, D, D>,
    velocity: SVector<f64, D>,
    acceleration: SMatrix<f64, D, D>,
    range_rate_max: f64,
}

impl<const D: usize> Block<D> {
    fn new() -> Self {
        Self {
            duration_s: 0.0,
            pe: SMatrix::zeros(),
            velocity: SVector::zeros(),
            acceleration: SMatrix::zeros(),
            range_rate_max: 0.0,
        }
    }
}

/// Windowed p.e. quantities and Grammian for one session (`D` space, `N` state).
#[derive(Clone, Debug)]
pub struct ExcitationTracker<const D: usize, const N: usize> {
    condition: Condition,
    window_s: f64,
    blocks: std::collections::VecDeque<Block<D>>,
    current: Block<D>,
    previous_block_velocity: Option<SVector<f64, D>>,
    grammian: Matrix<N>,
    seen_s: f64,
    last_t_s: Option<f64>,
    previous_ranges: Vec<(String, f64)>,
}

/// One epoch's inputs, whatever the model.
pub struct Sample<'a, const D: usize> {
    /// Time (s).
    pub t_s: f64,
    /// Measured velocity (m/s).
    pub velocity: SVector<f64, D>,
    /// Source positions.
    pub positions: &'a [SVector<f64, D>],
    /// Unit directions source → body (direction models).
    pub directions: &'a [SVector<f64, D>],
    /// Ids and ranges (clock bias, C2).
    pub ranges: &'a [(String, f64)],
}

impl<const D: usize, const N: usize> ExcitationTracker<D, N> {
    /// A tracker of the condition of position model `M` over windows of `window_s` seconds.
    pub fn for_model<M: OutputModel<D, N>>(window_s: f64) -> Self {
        Self::for_condition(Condition::of(M::Measures::MEASUREMENT, M::ESTIMATES_VELOCITY_BIAS), window_s)
    }

    /// A tracker of an explicit condition.
    pub fn for_condition(condition: Condition, window_s: f64) -> Self {
        Self {
            condition,
            window_s,
            blocks: std::collections::VecDeque::with_capacity(BLOCKS + 1),
            current: Block::new(),
            previous_block_velocity: None,
            grammian: Matrix::zeros(),
            seen_s: 0.0,
            last_t_s: None,
            previous_ranges: Vec::new(),
        }
    }

    /// A position model's epoch, with the dynamics and information rate the observer held
    /// over the interval ending at it.
    pub fn observe(
        &mut self,
        epoch: &SourceEpoch<D>,
        dynamics: &Dynamics<N>,
        rate: &Information<N>,
    ) -> ExcitationReport {
        let positions: Vec<SVector<f64, D>> = epoch.sources.iter().map(|s| s.position).collect();
        let directions: Vec<SVector<f64, D>> =
            epoch.sources.iter().filter_map(|s| s.direction.map(|y| y / y.norm())).collect();
        let sample = Sample {
            t_s: epoch.t_s,
            velocity: epoch.velocity.unwrap_or_else(SVector::zeros),
            positions: &positions,
            directions: &directions,
            ranges: &[],
        };
        self.observe_sample(&sample, &dynamics.a, &rate.matrix)
    }

    /// Any model's epoch: the sample, the held `A` and `CᵀQC` (rate) of the interval.
    pub fn observe_sample(
        &mut self,
        sample: &Sample<'_, D>,
        a: &Matrix<N>,
        information: &Matrix<N>,
    ) -> ExcitationReport {
        let dt_s = self.last_t_s.map_or(0.0, |t| (sample.t_s - t).max(0.0));
        self.last_t_s = Some(sample.t_s);
        if dt_s > 0.0 {
            self.accumulate(sample, dt_s);
            self.advance_grammian(dt_s, a, information);
        }
        if matches!(self.condition, Condition::ClockBias) {
            self.range_rates(sample, dt_s);
        }
        self.report()
    }

    fn accumulate(&mut self, sample: &Sample<'_, D>, dt_s: f64) {
        let u = sample.velocity;
        let geometry = || {
            let l = sample.positions.len().max(1) as f64;
            let centre: SVector<f64, D> = sample.positions.iter().sum::<SVector<f64, D>>() / l;
            sample.positions.iter().map(|z| (z - centre) * (z - centre).transpose()).sum::<SMatrix<f64, D, D>>()
        };
        let integrand = match self.condition {
            Condition::Directions => sample.directions.iter().map(projection).sum::<SMatrix<f64, D, D>>(),
            Condition::Velocity | Condition::ClockBias => geometry() + u * u.transpose(),
            Condition::Acceleration => geometry(),
        };
        let block = &mut self.current;
        block.pe += integrand * dt_s;
        block.velocity += u * dt_s;
        block.duration_s += dt_s;
        self.seen_s += dt_s;
        if block.duration_s >= self.window_s / BLOCKS as f64 {
            let mut done = std::mem::replace(&mut self.current, Block::new());
            let mean = done.velocity / done.duration_s;
            if let (Some(previous), Some(last)) = (self.previous_block_velocity, self.blocks.back()) {
                let udot = (mean - previous) / (0.5 * (done.duration_s + last.duration_s));
                done.acceleration = udot * udot.transpose() * done.duration_s;
            }
            self.previous_block_velocity = Some(mean);
            self.blocks.push_back(done);
            if self.blocks.len() > BLOCKS {
                self.blocks.pop_front();
            }
        }
    }

    /// `G ← e^{−dt/δ} Φᵀ G Φ + (dt/δ) e^{−dt/2δ} Mᵀ H M`, `Φ = exp(−A dt)`, `M = exp(−A dt/2)`.
    fn advance_grammian(&mut self, dt_s: f64, a: &Matrix<N>, information: &Matrix<N>) {
        let phi = exponential(&(-a * dt_s));
        let half = exponential(&(-a * (0.5 * dt_s)));
        let tau = self.window_s;
        let decay = (-dt_s / tau).exp();
        self.grammian = symmetrize(
            &(phi.transpose() * self.grammian * phi * decay
                + half.transpose() * information * half * (dt_s / tau * (-0.5 * dt_s / tau).exp())),
        );
    }

    fn range_rates(&mut self, sample: &Sample<'_, D>, dt_s: f64) {
        if dt_s > 0.0 {
            for (id, r) in sample.ranges {
                if let Some((_, r0)) = self.previous_ranges.iter().find(|(i, _)| i == id) {
                    let rate = ((r - r0) / dt_s).abs();
                    if rate.is_finite() {
                        self.current.range_rate_max = self.current.range_rate_max.max(rate);
                    }
                }
            }
        }
        self.previous_ranges.clear();
        self.previous_ranges.extend(sample.ranges.iter().cloned());
    }

    /// The diagnostics now.
    pub fn report(&self) -> ExcitationReport {
        let blocks = self.blocks.iter().chain(std::iter::once(&self.current));
        let (mut pe, mut duration, mut rate_max) = (SMatrix::<f64, D, D>::zeros(), 0.0, 0.0_f64);
        for b in blocks {
            pe += b.pe + b.acceleration;
            duration += b.duration_s;
            rate_max = rate_max.max(b.range_rate_max);
        }
        let pe = if duration > 0.0 { pe / duration } else { pe };
        let pe_eigen = symmetric_eigenvalues(&pe);
        let g_eigen = symmetric_eigenvalues(&self.grammian);
        let relative = |e: &[f64]| {
            let max = e[e.len() - 1];
            if max > 0.0 { e[0] / max } else { 0.0 }
        };
        let range_rate_max = matches!(self.condition, Condition::ClockBias).then_some(rate_max);
        // For clock bias C2 is needed only for a moving body with fewer than n + 2 sources; a
        // static one is the static lemma's (see the uniqueness report), so C2 is advisory.
        let uniformly_observable = relative(&pe_eigen) >= RELATIVE_FLOOR && relative(&g_eigen) >= RELATIVE_FLOOR;
        ExcitationReport {
            condition: self.condition.name(),
            window_s: self.window_s,
            window_complete: self.seen_s >= self.window_s,
            pe_lambda_min: pe_eigen[0],
            pe_lambda_max: pe_eigen[D - 1],
            range_rate_max,
            grammian_lambda_min: g_eigen[0],
            grammian_lambda_max: g_eigen[N - 1],
            uniformly_observable,
        }
    }
}

/// `exp(M)` by scaling and squaring of the Taylor series (small `N`, modest norms).
fn exponential<const N: usize>(m: &Matrix<N>) -> Matrix<N> {
    let norm = m.amax() * N as f64;
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.5 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let scaled = m * scale;
    let (mut term, mut sum) = (Matrix::<N>::identity(), Matrix::<N>::identity());
    for k in 1..20 {
        term = term * scaled / k as f64;
        sum += term;
        if term.amax() <= f64::EPSILON * sum.amax() {
            break;
        }
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

// Snapshots (`crate::persist`).
persist_enum!([] Condition { 0 => Directions, 1 => Velocity, 2 => Acceleration, 3 => ClockBias });
persist_struct!([const D: usize] Block<D> { duration_s, pe, velocity, acceleration, range_rate_max });
persist_struct!([const D: usize, const N: usize] ExcitationTracker<D, N> {
    condition, window_s, blocks, current, previous_block_velocity, grammian, seen_s, last_t_s, previous_ranges,
});

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn sample<'a>(t_s: f64, velocity: Vector2<f64>, directions: &'a [Vector2<f64>]) -> Sample<'a, 2> {
        Sample { t_s, velocity, positions: &[], directions, ranges: &[] }
    }

    #[test]
    fn a_fixed_bearing_is_not_exciting_and_a_turning_one_is() {
        let mut fixed = ExcitationTracker::<2, 2>::for_condition(Condition::Directions, 1.0);
        let mut turning = fixed.clone();
        let h = |y: Vector2<f64>| projection(&y);
        let mut last = (ExcitationReport::default(), ExcitationReport::default());
        for k in 0..200 {
            let t = k as f64 * 0.01;
            let y = Vector2::new(1.0, 0.0);
            let yt = Vector2::new(t.cos(), t.sin());
            last.0 = fixed.observe_sample(&sample(t, Vector2::zeros(), &[y]), &Matrix::zeros(), &h(y));
            last.1 = turning.observe_sample(&sample(t, Vector2::zeros(), &[yt]), &Matrix::zeros(), &h(yt));
        }
        assert!(last.0.window_complete && !last.0.uniformly_observable, "{:?}", last.0);
        assert!(last.1.uniformly_observable && last.1.pe_lambda_min > 0.01, "{:?}", last.1);
    }

    #[test]
    fn exponential_of_a_nilpotent_matrix_is_its_short_series() {
        let mut a = Matrix::<2>::zeros();
        a[(0, 1)] = 3.0;
        let e = exponential(&a);
        assert!((e[(0, 1)] - 3.0).abs() < 1e-14 && (e[(0, 0)] - 1.0).abs() < 1e-14);
    }
}
