//! The clock-bias (biased range) model, paper §IV "Biased range measurements":
//! `ȳᵢ = |x − zᵢ| + b`, with `b` the receiver clock offset in metres.
//!
//! # State and outputs
//! Following docs/design.md §2, the model uses a **fixed reference point** `c` and the state
//!
//! ```text
//! X = [x, s, b],   s = ½|x|² − cᵀx − ½b²
//! ```
//!
//! written in coordinates relative to an origin `o` (primes dropped below). Each satellite
//! gives one output that is exactly linear in `X`:
//!
//! ```text
//! mᵢ := ½ȳᵢ² − ½|zᵢ|² = (c − zᵢ)ᵀ x + s + ȳᵢ b          (row [(c − zᵢ)ᵀ, 1, ȳᵢ])
//! ```
//!
//! and with the measured velocity `u` (`ẋ = u`), `ṡ = (x − c)ᵀ u`, so `A` has `uᵀ` in the
//! x-columns of the s-row and `ū = [u, −cᵀu, 0]`. Satellites rising, setting or moving only
//! change the rows: the state keeps its meaning.
//!
//! Two parameterisations share this machinery:
//!
//! * [`Parameterisation::Paper`] — exactly the paper's observer: `o = 0`, `c = Σ αᵢ zᵢ`
//!   (so `s = y₀ − b αᵀȳ`, the paper's second state component), the paper's `l + 1` outputs
//!   `y = [y₀, yⱼ − y₀ − ½|zⱼ|²]` with `C = [[0, 1, αᵀȳ], [D(α)Zᵀ, 0, −D(α)ȳ]]`, and raw
//!   `k, P(0), Q, V`. `Q` is the paper's continuous-time weight (a rate). If the satellites
//!   move or the set changes (uniform α only), `c` moves; the model then re-expresses the
//!   state exactly (`s ← s + (c_old − c_new)ᵀ x`), which the paper's fixed-set derivation
//!   does not need.
//! * [`Parameterisation::Physical`] — the default, numerically sound at GNSS scale: `o = c =`
//!   the initial position estimate, lengths normalised by `L` (the largest satellite distance
//!   from `c` at the first epoch: `x/L`, `s/L²`, `b/L`), per-satellite rows with outputs
//!   computed without cancellation, `mᵢ = ½(ȳᵢ − |zᵢ − c|)(ȳᵢ + |zᵢ − c|)`, and `Q`, `V`,
//!   `P(0)` mapped from physical units — see [`ClockBiasObserver`] for the mapping.

use nalgebra::SVector;

use super::engine::{Dynamics, Information, RiccatiEngine};
use super::epoch::{Epoch, MAX_COORDINATE_M, MAX_RANGE_M, MAX_SPEED_M_PER_S, ModelError, validate_time_and_velocity};
use super::linalg::{Matrix, Vector};
use super::tuning::{Form, PaperTuning, PhysicalTuning};

/// How the clock-bias observer is tuned.
#[derive(Clone, Debug, PartialEq)]
pub enum Parameterisation {
    /// The paper's raw tuning, in the paper's coordinates.
    Paper(PaperTuning),
    /// Physical units (the default).
    Physical(PhysicalTuning),
}

/// The initial estimate, in physical units.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialEstimate<const D: usize> {
    /// Initial position estimate x̂(0) (metres).
    pub position: SVector<f64, D>,
    /// Initial clock bias estimate b̂(0) (metres).
    pub clock_bias_m: f64,
}

/// Floor added to every diagonal entry of the physical `V`, relative to its largest diagonal,
/// so that `V` is positive definite (`v_m > 0`, the paper's condition for the eq. (dV) rate
/// bound). It must stay negligible: the largest diagonal is usually the clock random walk, and
/// a floor of 1e-6 of it acted as a position random walk of ~1 m²/s, which kept a static
/// receiver from averaging (near field: 24 cm against a 1.1 cm Cramér–Rao bound).
pub const V_FLOOR_RELATIVE: f64 = 1e-12;

/// Per-satellite result of an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct SatelliteResidual {
    /// Satellite id.
    pub id: String,
    /// Innovation: measured range minus the range predicted by the estimate before the
    /// epoch, `ȳᵢ − (|x̂⁻ − zᵢ| + b̂⁻)` (metres).
    pub innovation_m: f64,
    /// Post-fit residual `ȳᵢ − (|x̂ − zᵢ| + b̂)` (metres).
    pub residual_m: f64,
}

/// What an epoch produced, in physical units.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockBiasFix<const D: usize> {
    /// Epoch time (s).
    pub t_s: f64,
    /// Position estimate x̂ (metres, session frame).
    pub position: SVector<f64, D>,
    /// Clock bias estimate b̂ (metres).
    pub clock_bias_m: f64,
    /// The augmented component ŝ in the model's coordinates (m², about the reference point).
    pub s_m2: f64,
    /// Per-satellite innovations and residuals, in the epoch's order.
    pub satellites: Vec<SatelliteResidual>,
    /// 1-σ of the position per axis and of the clock bias read off `P` (metres); in the paper
    /// parameterisation `P` is not a covariance and these are only indicative.
    pub position_sigma_m: SVector<f64, D>,
    /// See `position_sigma_m`.
    pub clock_bias_sigma_m: f64,
}

/// Satellite ids seen at the previous epoch, for the paper form's fixed-set bookkeeping.
#[derive(Clone, Debug, PartialEq, Default)]
struct PaperBookkeeping {
    ids: Vec<String>,
}

/// The clock-bias Riccati observer for dimension `D` (2 or 3) with state size `N = D + 2`.
///
/// # Physical tuning → `Q`, `V`, `P(0)`
/// * **Q.** A range error `δȳᵢ` moves the residual of row `i` by `dᵢ δȳᵢ` (`dᵢ = ȳᵢ − b̂`, the
///   geometric range), so output `i` has standard deviation `σᵢ = dᵢ σ_ρ / L²` in normalised
///   units and one epoch carries information `rowᵀ row / σᵢ²`. In the hold form that
///   information is spread over the interval ending at the epoch (`Q = 1/(σᵢ² Δt)`), so the
///   information per epoch is right whatever the rate; the first epoch has no interval and is
///   applied as a measurement (the `Δt → 0` limit).
/// * **V.** Random walks `q_x` (per axis) and `q_b` act on `x` and `b`; since
///   `ds = (x − c)ᵀdx − b db`, they enter the state as `V = J diag(q_x I, q_b) Jᵀ` with
///   `J = [[I, 0], [(x̂ − c)ᵀ, −b̂], [0, 1]]` at the current estimate, plus a floor of
///   [`V_FLOOR_RELATIVE`] of the largest diagonal on every component so that `V` is positive definite (`v_m > 0`,
///   the paper's condition for the rate bound).
/// * **P(0).** The same `J` applied to `diag(σ_x² I, σ_b²)`, plus the spread of `s` itself
///   under that uncertainty, `σ_s = ½(√D σ_x² + σ_b²)`, so that `P(0)` is positive definite
///   even at a start where `x̂ = c` and `b̂ = 0`.
///
/// `Clone` is written out so that `clone_from` reuses the scratch and bookkeeping buffers: the
/// supervised estimator snapshots the first stage every epoch without allocating within a
/// batch (a session copies the whole estimator once per batch, for atomicity).
#[derive(Debug)]
pub struct ClockBiasObserver<const D: usize, const N: usize> {
    engine: RiccatiEngine<N>,
    /// Shared, never changed after construction: copies of the observer (the supervised
    /// estimator's snapshot, a session's per-batch copy) and each epoch share it.
    parameterisation: std::sync::Arc<Parameterisation>,
    /// Origin `o` of the working coordinates (absolute).
    origin: SVector<f64, D>,
    /// Reference point `c`, relative to the origin.
    reference: SVector<f64, D>,
    /// Length scale `L` (1 in the paper parameterisation); fixed at the first epoch.
    scale_m: Option<f64>,
    last_t_s: Option<f64>,
    paper: PaperBookkeeping,
    /// Scratch rows/outputs reused from epoch to epoch (no allocation once warm).
    rows: Vec<Vector<N>>,
    outputs: Vec<f64>,
    last_v: Matrix<N>,
}

impl<const D: usize, const N: usize> Clone for ClockBiasObserver<D, N> {
    fn clone(&self) -> Self {
        let Self { engine, parameterisation, origin, reference, scale_m, last_t_s, paper, rows, outputs, last_v } =
            self;
        Self {
            engine: engine.clone(),
            parameterisation: std::sync::Arc::clone(parameterisation),
            origin: *origin,
            reference: *reference,
            scale_m: *scale_m,
            last_t_s: *last_t_s,
            paper: paper.clone(),
            rows: rows.clone(),
            outputs: outputs.clone(),
            last_v: *last_v,
        }
    }

    /// Field by field (the destructuring keeps it complete), `Vec`s and `String`s reusing
    /// their allocations.
    fn clone_from(&mut self, source: &Self) {
        let Self { engine, parameterisation, origin, reference, scale_m, last_t_s, paper, rows, outputs, last_v } =
            source;
        self.engine.clone_from(engine);
        self.parameterisation = std::sync::Arc::clone(parameterisation);
        self.origin = *origin;
        self.reference = *reference;
        self.scale_m = *scale_m;
        self.last_t_s = *last_t_s;
        let PaperBookkeeping { ids } = paper;
        self.paper.ids.clone_from(ids);
        self.rows.clone_from(rows);
        self.outputs.clone_from(outputs);
        self.last_v = *last_v;
    }
}

/// The 3-D clock-bias observer.
pub type ClockBias3 = ClockBiasObserver<3, 5>;
/// The 2-D clock-bias observer.
pub type ClockBias2 = ClockBiasObserver<2, 4>;

impl<const D: usize, const N: usize> ClockBiasObserver<D, N> {
    const DIMENSIONS_AGREE: () = assert!(N == D + 2, "clock-bias state is [x, s, b]: N = D + 2");
    const S: usize = D;
    const B: usize = D + 1;

    /// A new observer. In the physical parameterisation the scale `L` is fixed at the first
    /// epoch, so the engine is (re)initialised there; until then it holds the initial estimate.
    pub fn new(initial: InitialEstimate<D>, parameterisation: Parameterisation) -> Result<Self, ModelError> {
        let () = Self::DIMENSIONS_AGREE;
        if !initial.position.iter().all(|v| v.is_finite()) || initial.position.amax() > MAX_COORDINATE_M {
            return Err(ModelError::BadEpoch { field: "initial.position", problem: "not finite or absurd" });
        }
        if !initial.clock_bias_m.is_finite() || initial.clock_bias_m.abs() > MAX_RANGE_M {
            return Err(ModelError::BadEpoch { field: "initial.clock_bias", problem: "not finite or absurd" });
        }
        let (origin, k, p0) = match &parameterisation {
            Parameterisation::Paper(t) => {
                t.validate(N)?;
                (SVector::<f64, D>::zeros(), t.k, t.p0.to_matrix::<N>())
            }
            Parameterisation::Physical(t) => {
                t.validate()?;
                // Placeholder until the first epoch fixes L; replaced in `first_epoch`.
                (initial.position, 1.0, Matrix::<N>::identity())
            }
        };
        // Paper: the reference point is Σαz of the first epoch; until then c = 0.
        let reference = SVector::<f64, D>::zeros();
        let x0 = Self::augmented(&(initial.position - origin), initial.clock_bias_m, &reference, 1.0);
        let engine = RiccatiEngine::new(x0, p0, k)?;
        Ok(Self {
            engine,
            parameterisation: std::sync::Arc::new(parameterisation),
            origin,
            reference,
            scale_m: None,
            last_t_s: None,
            paper: PaperBookkeeping::default(),
            rows: Vec::new(),
            outputs: Vec::new(),
            last_v: Matrix::zeros(),
        })
    }

    /// `X = [x/L, s/L², b/L]` with `s = ½|x|² − cᵀx − ½b²` — the augmented components start
    /// consistent with the position and clock bias.
    fn augmented(x: &SVector<f64, D>, b: f64, c: &SVector<f64, D>, scale: f64) -> Vector<N> {
        let mut v = Vector::<N>::zeros();
        for j in 0..D {
            v[j] = x[j] / scale;
        }
        v[Self::S] = (0.5 * x.norm_squared() - c.dot(x) - 0.5 * b * b) / (scale * scale);
        v[Self::B] = b / scale;
        v
    }

    fn scale(&self) -> f64 {
        self.scale_m.unwrap_or(1.0)
    }

    /// Position estimate (absolute, metres).
    pub fn position(&self) -> SVector<f64, D> {
        let l = self.scale();
        let x = self.engine.state();
        SVector::<f64, D>::from_fn(|j, _| x[j] * l) + self.origin
    }

    /// Clock bias estimate (metres).
    pub fn clock_bias_m(&self) -> f64 {
        self.engine.state()[Self::B] * self.scale()
    }

    /// The engine (state in the model's coordinates, P, k).
    pub fn engine(&self) -> &RiccatiEngine<N> {
        &self.engine
    }

    /// The process weight `V` used over the last interval (model coordinates).
    pub fn last_process_weight(&self) -> &Matrix<N> {
        &self.last_v
    }

    /// Length scale `L` of the model coordinates (1 for the paper form, or before the first epoch).
    pub fn scale_m(&self) -> f64 {
        self.scale()
    }

    /// Time of the last epoch processed.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// Check an epoch without changing anything.
    pub fn validate(&self, epoch: &Epoch<D>) -> Result<(), ModelError> {
        validate_time_and_velocity(epoch.t_s, self.last_t_s, epoch.velocity.as_ref())?;
        if epoch.satellites.is_empty() {
            return Err(ModelError::NoSatellites);
        }
        for (index, sat) in epoch.satellites.iter().enumerate() {
            if !sat.position.iter().all(|v| v.is_finite()) {
                return Err(ModelError::BadSatellite { index, field: "position", problem: "not finite" });
            }
            if sat.position.amax() > MAX_COORDINATE_M {
                return Err(ModelError::BadSatellite { index, field: "position", problem: "absurd (beyond 4e9 m)" });
            }
            if !sat.range_m.is_finite() {
                return Err(ModelError::BadSatellite { index, field: "range", problem: "not finite" });
            }
            if sat.range_m.abs() > MAX_RANGE_M {
                return Err(ModelError::BadSatellite { index, field: "range", problem: "absurd (beyond 4e9 m)" });
            }
            // A pseudorange is a distance plus a clock offset: one below zero is a sign error or a
            // clock the receiver has not offset (add a constant to every range; b absorbs it).
            if sat.range_m < 0.0 {
                return Err(ModelError::BadSatellite { index, field: "range", problem: "negative" });
            }
            if let Some(v) = &sat.velocity {
                if !v.iter().all(|c| c.is_finite()) {
                    return Err(ModelError::BadSatellite { index, field: "velocity", problem: "not finite" });
                }
                if v.norm() > MAX_SPEED_M_PER_S {
                    return Err(ModelError::BadSatellite {
                        index,
                        field: "velocity",
                        problem: "absurd (faster than 100 km/s)",
                    });
                }
            }
            if let Some(first) = epoch.satellites[..index].iter().position(|o| o.id == sat.id) {
                return Err(ModelError::DuplicateSatellite { index, first, id: sat.id.clone() });
            }
        }
        if let Parameterisation::Paper(t) = &*self.parameterisation {
            let l = epoch.satellites.len();
            if let Some(alpha) = &t.alpha {
                if alpha.len() != l {
                    return Err(ModelError::PaperShape {
                        problem: format!("alpha has {} weights but the epoch has {l} satellites", alpha.len()),
                    });
                }
                if !self.paper.ids.is_empty() && !same_ids(&self.paper.ids, epoch) {
                    return Err(ModelError::PaperShape {
                        problem: "the satellite set changed; explicit alpha weights need a fixed set".into(),
                    });
                }
            }
            if t.q.entry(l + 1, 0, 0).is_none() {
                return Err(ModelError::PaperShape {
                    problem: format!("q must be a scalar or have {} rows (l + 1 outputs)", l + 1),
                });
            }
            t.q.validate("q", l + 1, false)?;
        }
        Ok(())
    }

    /// Process one epoch: validate, propagate over the interval ending at the epoch, apply its
    /// measurements, report.
    pub fn process(&mut self, epoch: &Epoch<D>) -> Result<ClockBiasFix<D>, ModelError> {
        self.validate(epoch)?;
        let prior_position = self.position();
        let prior_bias = self.clock_bias_m();
        let first = self.last_t_s.is_none();
        if first {
            self.first_epoch(epoch)?;
        }
        let dt_s = self.last_t_s.map(|t| epoch.t_s - t).unwrap_or(0.0);
        let parameterisation = std::sync::Arc::clone(&self.parameterisation);
        match &*parameterisation {
            Parameterisation::Paper(t) => self.paper_epoch(epoch, t, dt_s)?,
            Parameterisation::Physical(t) => self.physical_epoch(epoch, t, dt_s, first)?,
        }
        self.last_t_s = Some(epoch.t_s);
        Ok(self.fix(epoch, &prior_position, prior_bias))
    }

    /// First epoch: fix `L`, and (physical) the prior `P(0)` in normalised coordinates.
    fn first_epoch(&mut self, epoch: &Epoch<D>) -> Result<(), ModelError> {
        let position = self.position();
        let bias = self.clock_bias_m();
        match &*self.parameterisation {
            Parameterisation::Paper(_) => {
                self.scale_m = Some(1.0);
                let c = self.paper_reference(epoch);
                let x0 = Self::augmented(&position, bias, &c, 1.0);
                let p0 = *self.engine.covariance();
                self.reference = c;
                self.engine.reset(x0, p0)?;
                self.paper.ids = epoch.satellites.iter().map(|s| s.id.clone()).collect();
            }
            Parameterisation::Physical(t) => {
                let far = epoch.satellites.iter().map(|s| (s.position - self.origin).norm()).fold(0.0_f64, f64::max);
                let scale = far.max(t.range_sigma_m).max(1e-3);
                self.scale_m = Some(scale);
                let x0 = Self::augmented(&(position - self.origin), bias, &self.reference, scale);
                let p0 = self.physical_prior(t, &x0);
                self.engine.reset(x0, p0)?;
            }
        }
        Ok(())
    }

    /// `c = Σ αᵢ zᵢ` (paper form).
    fn paper_reference(&self, epoch: &Epoch<D>) -> SVector<f64, D> {
        let l = epoch.satellites.len() as f64;
        let alpha = match &*self.parameterisation {
            Parameterisation::Paper(PaperTuning { alpha: Some(a), .. }) => Some(a),
            _ => None,
        };
        epoch
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| (s.position - self.origin) * alpha.map(|a| a[i]).unwrap_or(1.0 / l))
            .sum()
    }

    /// `J diag(qx I, qb) Jᵀ` in normalised units, plus a relative floor.
    fn spread(x: &Vector<N>, qx: f64, qb: f64, floor_relative: f64) -> Matrix<N> {
        let mut m = Matrix::<N>::zeros();
        // Position block and its coupling into s: ds = xᵀ dx.
        for j in 0..D {
            m[(j, j)] += qx;
            m[(Self::S, j)] += qx * x[j];
            m[(j, Self::S)] += qx * x[j];
            m[(Self::S, Self::S)] += qx * x[j] * x[j];
        }
        // Clock random walk and its coupling into s: ds = −b db.
        let b = x[Self::B];
        m[(Self::S, Self::S)] += qb * b * b;
        m[(Self::S, Self::B)] -= qb * b;
        m[(Self::B, Self::S)] -= qb * b;
        m[(Self::B, Self::B)] += qb;
        let largest = (0..N).map(|i| m[(i, i)]).fold(0.0_f64, f64::max);
        m + Matrix::<N>::identity() * (floor_relative * largest)
    }

    fn physical_prior(&self, t: &PhysicalTuning, x0: &Vector<N>) -> Matrix<N> {
        let l = self.scale();
        let sx2 = (t.initial_position_sigma_m / l).powi(2);
        let sb2 = (t.initial_clock_sigma_m / l).powi(2);
        let mut p0 = Self::spread(x0, sx2, sb2, 0.0);
        let sigma_s = 0.5 * ((D as f64).sqrt() * sx2 + sb2);
        p0[(Self::S, Self::S)] += sigma_s * sigma_s;
        p0
    }

    /// Rows `[(c − zᵢ)ᵀ, 1, ȳᵢ]` and outputs `mᵢ` in the model's (normalised) coordinates,
    /// into the scratch buffers.
    fn fill_rows(&mut self, epoch: &Epoch<D>) {
        let l = self.scale();
        self.rows.clear();
        self.outputs.clear();
        for sat in &epoch.satellites {
            let z = sat.position - self.origin;
            let mut row = Vector::<N>::zeros();
            for j in 0..D {
                row[j] = (self.reference[j] - z[j]) / l;
            }
            row[Self::S] = 1.0;
            row[Self::B] = sat.range_m / l;
            // ½ȳ² − ½|z|², factored to avoid cancellation when ȳ ≈ |z| (origin near the body).
            let rho = z.norm();
            let m = 0.5 * (sat.range_m - rho) * (sat.range_m + rho) / (l * l);
            self.rows.push(row);
            self.outputs.push(m);
        }
    }

    /// `A` and `ū` for the held velocity `u` (normalised): `ẋ = u`, `ṡ = (x − c)ᵀ u`.
    fn dynamics(&self, epoch: &Epoch<D>, v: Matrix<N>) -> Dynamics<N> {
        let mut dynamics = Dynamics::still(v);
        if let Some(u) = &epoch.velocity {
            let l = self.scale();
            for j in 0..D {
                dynamics.a[(Self::S, j)] = u[j] / l;
                dynamics.u_bar[j] = u[j] / l;
            }
            dynamics.u_bar[Self::S] = -self.reference.dot(u) / (l * l);
        }
        dynamics
    }

    fn physical_epoch(
        &mut self,
        epoch: &Epoch<D>,
        t: &PhysicalTuning,
        dt_s: f64,
        first: bool,
    ) -> Result<(), ModelError> {
        self.fill_rows(epoch);
        let l = self.scale();
        let bias = self.clock_bias_m();
        let mut info = Information::<N>::zero();
        for (i, sat) in epoch.satellites.iter().enumerate() {
            // dᵢ = ȳᵢ − b̂, kept within [½ȳᵢ, ∞) and above σ_ρ so a wild b̂ cannot make a
            // weight explode.
            let d = (sat.range_m - bias).max(0.5 * sat.range_m.abs()).max(t.range_sigma_m);
            let sigma = d * t.range_sigma_m / (l * l);
            let weight = 1.0 / (sigma * sigma);
            info.add_row(&self.rows[i], self.outputs[i], weight);
            // Errors in variables: ȳᵢ is noisy and sits in the row (b column) as well as in the
            // output, so E[row · (mᵢ − row·X)] = r⁰ σ²/(2L²) + e_B dᵢσ²/L³ ≠ 0 and plain least
            // squares is biased by O(σ²) — amplified by the embedding's dilution (15 cm at
            // σ = 5 cm in a room). Subtracting the expectation from h removes the bias
            // (bias-compensated least squares) when σ is the true noise level.
            if t.bias_compensation {
                let variance = t.range_sigma_m * t.range_sigma_m;
                info.vector.axpy(-weight * variance / (2.0 * l * l), &self.rows[i], 1.0);
                info.vector[Self::B] -= weight * d * variance / (l * l * l);
            }
        }
        let x = *self.engine.state();
        let v = Self::spread(
            &x,
            t.position_random_walk_m2_per_s / (l * l),
            t.clock_random_walk_m2_per_s / (l * l),
            V_FLOOR_RELATIVE,
        );
        self.last_v = v;
        let dynamics = self.dynamics(epoch, v);
        if first || dt_s == 0.0 {
            self.engine.update(&info)?;
        } else {
            match t.form {
                Form::Hold => self.engine.propagate(dt_s, &dynamics, &info.scaled(1.0 / dt_s))?,
                Form::ContinuousDiscrete => {
                    self.engine.propagate(dt_s, &dynamics, &Information::zero())?;
                    self.engine.update(&info)?;
                }
            }
        }
        Ok(())
    }

    fn paper_epoch(&mut self, epoch: &Epoch<D>, t: &PaperTuning, dt_s: f64) -> Result<(), ModelError> {
        // A moved reference point (moving satellites, or a changed set with uniform α) is an
        // exact linear change of the s coordinate: s_new = s_old + (c_old − c_new)ᵀ x.
        let c_new = self.paper_reference(epoch);
        let shift = self.reference - c_new;
        if shift.amax() > 0.0 {
            let mut transform = Matrix::<N>::identity();
            for j in 0..D {
                transform[(Self::S, j)] = shift[j];
            }
            self.engine.transform(&transform, &Vector::zeros())?;
            self.reference = c_new;
        }
        self.paper.ids.clear();
        self.paper.ids.extend(epoch.satellites.iter().map(|s| s.id.clone()));
        if dt_s == 0.0 {
            // The continuous-time observer has no interval before its first sample.
            return Ok(());
        }
        let info = self.paper_information(epoch, t);
        let dynamics = self.dynamics(epoch, t.v.to_matrix::<N>());
        self.last_v = dynamics.v;
        self.engine.propagate(dt_s, &dynamics, &info)?;
        Ok(())
    }

    /// The paper's `l + 1` outputs and `C` (with `c = Σαz` of this epoch), weighted by its `Q`:
    /// `H = CᵀQC`, `h = CᵀQy`.
    pub fn paper_information(&mut self, epoch: &Epoch<D>, t: &PaperTuning) -> Information<N> {
        let l = epoch.satellites.len();
        let uniform = 1.0 / l as f64;
        let alpha = |i: usize| t.alpha.as_ref().map(|a| a[i]).unwrap_or(uniform);
        let alpha_ybar: f64 = epoch.satellites.iter().enumerate().map(|(i, s)| alpha(i) * s.range_m).sum();
        let half_sq = |s: &super::epoch::Satellite<D>| {
            let z = s.position - self.origin;
            0.5 * s.range_m * s.range_m - 0.5 * z.norm_squared()
        };
        let y0: f64 = epoch.satellites.iter().enumerate().map(|(i, s)| alpha(i) * half_sq(s)).sum();
        let c = self.paper_reference(epoch);
        self.rows.clear();
        self.outputs.clear();
        let mut first = Vector::<N>::zeros();
        first[Self::S] = 1.0;
        first[Self::B] = alpha_ybar;
        self.rows.push(first);
        self.outputs.push(y0);
        for s in &epoch.satellites {
            let z = s.position - self.origin;
            let mut row = Vector::<N>::zeros();
            for j in 0..D {
                row[j] = c[j] - z[j];
            }
            row[Self::B] = s.range_m - alpha_ybar;
            self.rows.push(row);
            self.outputs.push(half_sq(s) - y0);
        }
        let mut info = Information::zero();
        let q = &t.q;
        info.add_rows_weighted(&self.rows, &self.outputs, |j, k| q.entry(l + 1, j, k).unwrap_or(0.0));
        info
    }

    fn fix(&self, epoch: &Epoch<D>, prior_position: &SVector<f64, D>, prior_bias: f64) -> ClockBiasFix<D> {
        let position = self.position();
        let bias = self.clock_bias_m();
        let satellites = epoch
            .satellites
            .iter()
            .map(|s| SatelliteResidual {
                id: s.id.clone(),
                innovation_m: s.range_m - ((prior_position - s.position).norm() + prior_bias),
                residual_m: s.range_m - ((position - s.position).norm() + bias),
            })
            .collect();
        let l = self.scale();
        let p = self.engine.covariance();
        ClockBiasFix {
            t_s: epoch.t_s,
            position,
            clock_bias_m: bias,
            s_m2: self.engine.state()[Self::S] * l * l,
            satellites,
            position_sigma_m: SVector::<f64, D>::from_fn(|j, _| p[(j, j)].max(0.0).sqrt() * l),
            clock_bias_sigma_m: p[(Self::B, Self::B)].max(0.0).sqrt() * l,
        }
    }
}

fn same_ids<const D: usize>(ids: &[String], epoch: &Epoch<D>) -> bool {
    ids.len() == epoch.satellites.len() && ids.iter().zip(&epoch.satellites).all(|(a, s)| *a == s.id)
}
