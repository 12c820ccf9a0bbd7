//! The paper's position observers (§III directions, §IV ranges) as thin layers over the one
//! [`RiccatiEngine`]: each model ([`OutputModel`], implemented in [`super::direction`] and
//! [`super::range`]) says how an epoch's measurements become output rows `C` and outputs `y`,
//! and how the measured velocity `u` makes `A(t)` and `ū(t)`; [`PositionObserver`] does
//! everything else once — validation, the paper's weight `Q` over the outputs, the hold, the
//! fix.
//!
//! # The hold
//! Measurements arrive at epochs; the paper's observer is continuous in time. Over the
//! interval `(t_{k−1}, t_k]` the engine holds `A` and `ū` from epoch `k`'s velocity (the mean
//! velocity over the interval, which propagates every model's true state exactly, since all
//! augmented components are polynomial in `x` along a straight segment) and the *mean* of the
//! information `CᵀQC`, `CᵀQy` of the interval's two end epochs — the trapezoidal rule on the
//! continuous-time observer's `∫CᵀQC` and `∫CᵀQy`. Holding one end's data instead (as the
//! clock-bias paper form does) is first-order in the spacing: 1 cm on the paper's 20 m/s
//! circle at 1 kHz, the size of its noisy errors; the trapezoid is second-order.
//!
//! # Tuning
//! Only the paper's raw tuning (`k`, `P(0)`, `Q`, `V`): `Q` is a rate weight over the
//! model's outputs (`l·n` components for directions, `l + 1` for ranges), given as a scalar
//! (`q I`, "per output component"), a diagonal, or in full; `V` and `P(0)` are `N × N`.

use nalgebra::SVector;

use super::engine::{Dynamics, Information, RiccatiEngine};
use super::epoch::{
    MAX_COORDINATE_M, MAX_RANGE_M, MAX_SPEED_M_PER_S, ModelError, SourceEpoch, validate_time_and_velocity,
};
use super::linalg::{Matrix, Vector, symmetrize};
use super::model::{Measurement, Measures, OutputModel};
use super::tuning::{MatrixSpec, PaperTuning};
use crate::persist::{persist_enum, persist_struct};

/// Directions must be unit vectors to within this (relative); they are then normalised.
pub const DIRECTION_NORM_TOLERANCE: f64 = 1e-3;

/// The process weight over an interval.
#[derive(Clone, Debug, PartialEq)]
pub enum ProcessWeight {
    /// The tuning's constant `V`.
    Tuning,
    /// `V = factor · CᵀQC` of the interval — the paper's analytic cases for directions:
    /// `V = k_v Π_y` with `Q = k_q I` is `factor = k_v / k_q`; `V = Δ(t)` is `factor = 1`.
    Information(f64),
}

/// What an epoch produced.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionFix<const D: usize> {
    /// Epoch time (s).
    pub t_s: f64,
    /// Position estimate x̂ (m).
    pub position: SVector<f64, D>,
    /// Velocity bias estimate â (m/s); zero for unbiased models.
    pub velocity_bias: SVector<f64, D>,
    /// Per-source innovation (before the epoch) and residual (after), metres.
    pub residuals: Vec<(super::epoch::SourceId, f64, f64)>,
    /// 1-σ-like spread of the position per axis, `√P_jj` (the paper's `P` is not a
    /// covariance unless `Q`, `V` are noise weights).
    pub position_sigma_m: SVector<f64, D>,
}

/// The Riccati observer of one paper model.
#[derive(Clone, Debug)]
pub struct PositionObserver<M: OutputModel<D, N>, const D: usize, const N: usize> {
    engine: RiccatiEngine<N>,
    tuning: PaperTuning,
    v: Matrix<N>,
    process_weight: ProcessWeight,
    reference: Option<SVector<f64, D>>,
    initial_position: SVector<f64, D>,
    initial_bias: SVector<f64, D>,
    last_t_s: Option<f64>,
    /// Information of the previous epoch (the trapezoid's other end).
    previous: Option<Information<N>>,
    last_dynamics: Dynamics<N>,
    last_rate: Information<N>,
    rows: Vec<Vector<N>>,
    ys: Vec<f64>,
    model: std::marker::PhantomData<M>,
}

impl<M: OutputModel<D, N>, const D: usize, const N: usize> PositionObserver<M, D, N> {
    const SIZE_AGREES: () = assert!(N == M::STATE_SIZE, "state size N does not fit the model and D");

    /// A new observer from `x̂(0)`, `â(0)` (ignored by unbiased models) and the paper tuning.
    pub fn new(
        position: SVector<f64, D>,
        velocity_bias: SVector<f64, D>,
        tuning: PaperTuning,
    ) -> Result<Self, ModelError> {
        let () = Self::SIZE_AGREES;
        if !position.iter().all(|v| v.is_finite()) || position.amax() > MAX_COORDINATE_M {
            return Err(ModelError::BadEpoch { field: "initial.position", problem: "not finite or absurd" });
        }
        if !velocity_bias.iter().all(|v| v.is_finite()) || velocity_bias.amax() > MAX_SPEED_M_PER_S {
            return Err(ModelError::BadEpoch { field: "initial.velocity_bias", problem: "not finite or absurd" });
        }
        tuning.validate(N)?;
        if tuning.alpha.is_some() && M::Measures::MEASUREMENT != Measurement::Range {
            return Err(ModelError::PaperShape { problem: "alpha weights apply to range models only".into() });
        }
        let x0 = M::state(&position, &velocity_bias, &SVector::zeros());
        let engine = RiccatiEngine::new(x0, tuning.p0.to_matrix::<N>(), tuning.k)?;
        let v = tuning.v.to_matrix::<N>();
        Ok(Self {
            engine,
            v,
            tuning,
            process_weight: ProcessWeight::Tuning,
            reference: None,
            initial_position: position,
            initial_bias: velocity_bias,
            last_t_s: None,
            previous: None,
            last_dynamics: Dynamics::still(v),
            last_rate: Information::zero(),
            rows: Vec::new(),
            ys: Vec::new(),
            model: std::marker::PhantomData,
        })
    }

    /// Use another process weight than the tuning's `V` (the paper's analytic cases).
    pub fn with_process_weight(mut self, weight: ProcessWeight) -> Self {
        self.process_weight = weight;
        self
    }

    /// The engine (state, `P`, `k`).
    pub fn engine(&self) -> &RiccatiEngine<N> {
        &self.engine
    }

    /// Position estimate.
    pub fn position(&self) -> SVector<f64, D> {
        M::position(self.engine.state())
    }

    /// Velocity bias estimate (zero for unbiased models).
    pub fn velocity_bias(&self) -> SVector<f64, D> {
        M::velocity_bias(self.engine.state())
    }

    /// The reference point `c` of the state (fixed at the first epoch).
    pub fn reference(&self) -> SVector<f64, D> {
        self.reference.unwrap_or_else(SVector::zeros)
    }

    /// The true state `X` for a true position and bias (for the Lyapunov function).
    pub fn true_state(&self, x: &SVector<f64, D>, a: &SVector<f64, D>) -> Vector<N> {
        M::state(x, a, &self.reference())
    }

    /// The paper's Lyapunov function `𝒱 = X̃ᵀ P⁻¹ X̃` (eq. (dV)) against a true state.
    pub fn lyapunov(&self, truth: &Vector<N>) -> f64 {
        let e = truth - self.engine.state();
        match nalgebra::Cholesky::new(*self.engine.covariance()) {
            Some(c) => e.dot(&c.solve(&e)),
            None => f64::INFINITY,
        }
    }

    /// `A`, `ū`, `V` held over the last interval.
    pub fn last_dynamics(&self) -> &Dynamics<N> {
        &self.last_dynamics
    }

    /// The information rate `CᵀQC`, `CᵀQy` held over the last interval.
    pub fn last_rate(&self) -> &Information<N> {
        &self.last_rate
    }

    /// Time of the last epoch processed.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// Check an epoch without changing anything; errors name the field.
    pub fn validate(&self, epoch: &SourceEpoch<D>) -> Result<(), ModelError> {
        validate_time_and_velocity(epoch.t_s, self.last_t_s, epoch.velocity.as_ref())?;
        if epoch.sources.is_empty() {
            return Err(ModelError::NoSatellites);
        }
        for (index, s) in epoch.sources.iter().enumerate() {
            let bad = |field, problem| Err(ModelError::BadSatellite { index, field, problem });
            if !s.position.iter().all(|v| v.is_finite()) {
                return bad("position", "not finite");
            }
            if s.position.amax() > MAX_COORDINATE_M {
                return bad("position", "absurd (beyond 4e9 m)");
            }
            let problem = match M::Measures::MEASUREMENT {
                Measurement::Direction => match &s.direction {
                    None => Some("missing: this model needs a direction per source"),
                    Some(y) if !y.iter().all(|v| v.is_finite()) => Some("not finite"),
                    Some(y) if (y.norm() - 1.0).abs() > DIRECTION_NORM_TOLERANCE => Some("not a unit vector"),
                    Some(_) => None,
                },
                Measurement::Range => match s.range_m {
                    None => Some("missing: this model needs a range per source"),
                    Some(r) if !r.is_finite() => Some("not finite"),
                    Some(r) if !(0.0..=MAX_RANGE_M).contains(&r) => Some("negative or absurd"),
                    Some(_) => None,
                },
            };
            if let Some(problem) = problem {
                return bad(M::Measures::MEASUREMENT.field(), problem);
            }
            if let Some(first) = epoch.sources[..index].iter().position(|o| super::epoch::same_id(&o.id, &s.id)) {
                return Err(ModelError::DuplicateSatellite { index, first, id: s.id.to_string() });
            }
        }
        let l = epoch.sources.len();
        if let Some(alpha) = &self.tuning.alpha
            && alpha.len() != l
        {
            return Err(ModelError::PaperShape {
                problem: format!("alpha has {} weights but the epoch has {l} sources", alpha.len()),
            });
        }
        let outputs = M::Measures::output_count::<D>(l);
        if self.tuning.q.entry(outputs, 0, 0).is_none() {
            return Err(ModelError::PaperShape {
                problem: format!("q must be a scalar or have {outputs} rows (the model's outputs for {l} sources)"),
            });
        }
        // A scalar q was checked by `PaperTuning::validate`; a matrix depends on l.
        if !matches!(self.tuning.q, MatrixSpec::Scalar(_)) {
            self.tuning.q.validate("q", outputs, false)?;
        }
        Ok(())
    }

    /// `CᵀQC` and `CᵀQy` of one epoch (paper's `Q` over the model's outputs).
    pub fn information(&mut self, epoch: &SourceEpoch<D>) -> Information<N> {
        let c = self.reference();
        self.rows.clear();
        self.ys.clear();
        M::Measures::outputs(epoch, &c, self.tuning.alpha.as_deref(), M::Y0_INDEX, &mut self.rows, &mut self.ys);
        weighted_information(&self.rows, &self.ys, &self.tuning.q)
    }

    /// Process one epoch: validate, propagate over the interval ending at it, report.
    pub fn process(&mut self, epoch: &SourceEpoch<D>) -> Result<PositionFix<D>, ModelError> {
        self.validate(epoch)?;
        let normalised = normalise(epoch);
        let epoch = &normalised;
        if self.reference.is_none() {
            // The state's reference point is fixed once; the augmented components start
            // consistent with x̂(0), â(0) (docs/design.md §6).
            let c = M::Measures::reference(epoch, self.tuning.alpha.as_deref());
            self.reference = Some(c);
            let x0 = M::state(&self.initial_position, &self.initial_bias, &c);
            let p0 = *self.engine.covariance();
            self.engine.reset(x0, p0)?;
        }
        let prior = self.position();
        let info = self.information(epoch);
        if let (Some(t0), Some(previous)) = (self.last_t_s, &self.previous) {
            let rate = Information {
                matrix: symmetrize(&((previous.matrix + info.matrix) * 0.5)),
                vector: (previous.vector + info.vector) * 0.5,
            };
            let v = match self.process_weight {
                ProcessWeight::Tuning => self.v,
                ProcessWeight::Information(factor) => rate.matrix * factor,
            };
            let u = epoch.velocity.unwrap_or_else(SVector::zeros);
            let dynamics = M::dynamics(&u, &self.reference(), v);
            self.engine.propagate(epoch.t_s - t0, &dynamics, &rate)?;
            self.last_dynamics = dynamics;
            self.last_rate = rate;
        }
        self.previous = Some(info);
        self.last_t_s = Some(epoch.t_s);
        let position = self.position();
        let p = self.engine.covariance();
        Ok(PositionFix {
            t_s: epoch.t_s,
            position,
            velocity_bias: self.velocity_bias(),
            residuals: epoch
                .sources
                .iter()
                .map(|s| (s.id.clone(), M::Measures::residual_m(s, &prior), M::Measures::residual_m(s, &position)))
                .collect(),
            position_sigma_m: SVector::<f64, D>::from_fn(|j, _| p[(j, j)].max(0.0).sqrt()),
        })
    }
}

/// Unit directions (validated to within [`DIRECTION_NORM_TOLERANCE`]) made exactly unit.
fn normalise<const D: usize>(epoch: &SourceEpoch<D>) -> SourceEpoch<D> {
    let mut e = epoch.clone();
    for s in &mut e.sources {
        if let Some(y) = &mut s.direction {
            *y /= y.norm();
        }
    }
    e
}

/// `H = CᵀQC`, `h = CᵀQy` for output rows `C`, outputs `y` and the paper's weight `Q`
/// (a scalar is `q I`: one weight per output component).
pub fn weighted_information<const N: usize>(rows: &[Vector<N>], ys: &[f64], q: &MatrixSpec) -> Information<N> {
    let mut info = Information::<N>::zero();
    match q {
        MatrixSpec::Scalar(w) => {
            for (row, y) in rows.iter().zip(ys) {
                info.add_row(row, *y, *w);
            }
        }
        _ => {
            let size = rows.len();
            info.add_rows_weighted(rows, ys, |j, k| q.entry(size, j, k).unwrap_or(0.0));
        }
    }
    info
}

// Snapshots (`crate::persist`).
persist_enum!([] ProcessWeight { 0 => Tuning, 1 => Information(weight: f64) });
persist_struct!([M: OutputModel<D, N>, const D: usize, const N: usize] PositionObserver<M, D, N> {
    engine, tuning, v, process_weight, reference, initial_position, initial_bias, last_t_s, previous,
    last_dynamics, last_rate, rows, ys, model,
});
