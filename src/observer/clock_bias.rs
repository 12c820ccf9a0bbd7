//! The clock-bias (biased range) model, paper §IV "Biased range measurements":
//! `ȳᵢ = |x − zᵢ| + b`, with `b` the receiver clock offset in metres — and its extension to
//! several receiver clocks (one per satellite system), each with its own exact linearisation.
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
//! # Several clocks
//! With clock groups `g` (satellite systems whose ranges carry different biases `b_g`), the
//! same construction gives one `s_g = ½|x|² − cᵀx − ½b_g²` per group, and the state
//! `X = [x, s₀, b₀, s₁, b₁, …]` (`N = D + 2G`) with rows `[(c − zᵢ)ᵀ, 1 at s_g, ȳᵢ at b_g]`:
//! still exactly linear. A group costs two states where the classical model spends one: a
//! system seen by fewer than two satellites contributes nothing to the position. A group not
//! seen yet is opened from a seen one (`b_g = b_f`, `s_g = s_f`, plus the prior of the
//! inter-system bias through `∂(s_g, b_g)/∂δ = (−b_f, 1)`).
//!
//! # Supervisor-level events, not in the paper
//! * **Clock steps.** When every range of an epoch moves by the same amount against the
//!   prediction (a receiver clock step, e.g. 1 ms = 299 792 m, or a free-running clock's drift
//!   over a long interval), the step `Δ` is taken out exactly: `b_g ← b_g + Δ`,
//!   `s_g ← s_g − b_gΔ − ½Δ²` for every group (a linear change of coordinates), its
//!   uncertainty added to the clocks.
//! * **Doppler.** Without a measured velocity, the epoch's pseudorange rates give the body
//!   velocity `u` the model is written for (§IV): a least-squares fit of `uᵢᵀv + d = ẏᵢ + uᵢᵀżᵢ`
//!   at the observer's own position (never the second stage's), the interval's `u` the mean of
//!   its two ends' fits.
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
use super::epoch::{
    Epoch, MAX_CLOCK_GROUPS, MAX_COORDINATE_M, MAX_RANGE_M, MAX_RANGE_RATE_M_PER_S, MAX_SPEED_M_PER_S, ModelError,
    validate_time_and_velocity,
};
use super::linalg::{Matrix, Vector, all_finite};
use super::tuning::{Form, PaperTuning, PhysicalTuning};
use crate::persist::{persist_enum, persist_struct};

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
    /// Initial clock bias estimate b̂(0) of every clock group (metres).
    pub clock_bias_m: f64,
}

/// Floor added to every diagonal entry of the physical `V`, relative to its largest diagonal,
/// so that `V` is positive definite (`v_m > 0`, the paper's condition for the eq. (dV) rate
/// bound). It must stay negligible: the largest diagonal is usually the clock random walk, and
/// a floor of 1e-6 of it acted as a position random walk of ~1 m²/s, which kept a static
/// receiver from averaging (near field: 24 cm against a 1.1 cm Cramér–Rao bound).
pub const V_FLOOR_RELATIVE: f64 = 1e-12;

/// A common-mode change of every range by more than this against the prediction (m) is taken
/// for a receiver clock step, when the ranges move together to within [`CLOCK_STEP_SPREAD`] of
/// it (and [`CLOCK_STEP_SPREAD_FLOOR_M`]).
pub const CLOCK_STEP_MIN_M: f64 = 1.0e3;
/// How far, relative to the step, the ranges may disagree about it.
pub const CLOCK_STEP_SPREAD: f64 = 0.01;
/// How far in metres the ranges may always disagree about a step (position error, noise).
pub const CLOCK_STEP_SPREAD_FLOOR_M: f64 = 300.0;
/// The first stage takes the Doppler velocity only once its position is this close (1-σ, m):
/// further off, the lines of sight are wrong enough to spoil it.
pub const DOPPLER_POSITION_SIGMA_MAX_M: f64 = 1.0e4;
/// Default σ of a range rate in the first stage's Doppler fit (m/s).
pub const DEFAULT_RANGE_RATE_SIGMA_M_PER_S: f64 = 0.1;
/// Prior σ of an inter-system bias when a group is opened (m).
pub const INTER_SYSTEM_PRIOR_SIGMA_M: f64 = 1.0e4;
/// Random walk of each group's own bias on top of the common clock's (m²/s).
pub const INTER_SYSTEM_RANDOM_WALK_M2_PER_S: f64 = 1.0e-4;

/// Per-satellite result of an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct SatelliteResidual {
    /// Satellite id.
    pub id: super::epoch::SourceId,
    /// Innovation: measured range minus the range predicted by the estimate before the
    /// epoch, `ȳᵢ − (|x̂⁻ − zᵢ| + b̂⁻_g)` (metres).
    pub innovation_m: f64,
    /// Post-fit residual `ȳᵢ − (|x̂ − zᵢ| + b̂_g)` (metres).
    pub residual_m: f64,
}

/// What an epoch produced, in physical units.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockBiasFix<const D: usize> {
    /// Epoch time (s).
    pub t_s: f64,
    /// Position estimate x̂ (metres, session frame).
    pub position: SVector<f64, D>,
    /// Clock bias estimate b̂ of the lowest clock group seen (metres).
    pub clock_bias_m: f64,
    /// Bias and its 1-σ of every clock group seen (m).
    pub clock_biases_m: [Option<(f64, f64)>; MAX_CLOCK_GROUPS],
    /// Covariance of the clock biases read off `P` (m²; groups not seen: 0).
    pub clock_covariance_m2: nalgebra::SMatrix<f64, MAX_CLOCK_GROUPS, MAX_CLOCK_GROUPS>,
    /// The augmented component ŝ of that group in the model's coordinates (m², about the
    /// reference point).
    pub s_m2: f64,
    /// Per-satellite innovations and residuals, in the epoch's order.
    pub satellites: Vec<SatelliteResidual>,
    /// 1-σ of the position per axis and of the clock bias read off `P` (metres); in the paper
    /// parameterisation `P` is not a covariance and these are only indicative.
    pub position_sigma_m: SVector<f64, D>,
    /// See `position_sigma_m`.
    pub clock_bias_sigma_m: f64,
    /// The body velocity the epoch's interval was propagated with (measured, or from Doppler).
    pub velocity: Option<SVector<f64, D>>,
    /// A receiver clock step taken out at this epoch (m).
    pub clock_step_m: Option<f64>,
}

/// Satellite ids seen at the previous epoch, for the paper form's fixed-set bookkeeping.
#[derive(Clone, Debug, PartialEq, Default)]
struct PaperBookkeeping {
    ids: Vec<super::epoch::SourceId>,
}

/// The clock-bias Riccati observer for dimension `D` (2 or 3) with state size `N = D + 2G`
/// (`G` clock groups; the paper's parameterisation has one).
///
/// # Physical tuning → `Q`, `V`, `P(0)`
/// * **Q.** A range error `δȳᵢ` moves the residual of row `i` by `dᵢ δȳᵢ` (`dᵢ = ȳᵢ − b̂_g`, the
///   geometric range), so output `i` has standard deviation `σᵢ = dᵢ σ_ρ,ᵢ / L²` in normalised
///   units (`σ_ρ,ᵢ` the satellite's own σ, or the tuning's) and one epoch carries information
///   `rowᵀ row / σᵢ²`. In the hold form that information is spread over the interval ending at
///   the epoch (`Q = 1/(σᵢ² Δt)`), so the information per epoch is right whatever the rate; the
///   first epoch has no interval and is applied as a measurement (the `Δt → 0` limit).
/// * **V.** Random walks `q_x` (per axis) and `q_b` act on `x` and on every clock alike (one
///   oscillator), plus a small independent walk of each group; since
///   `ds_g = (x − c)ᵀdx − b_g db_g`, they enter the state as `V = J W Jᵀ` at the current
///   estimate, plus a floor of [`V_FLOOR_RELATIVE`] of the largest diagonal on every component
///   so that `V` is positive definite (`v_m > 0`, the paper's condition for the rate bound).
/// * **P(0).** The same `J` applied to `diag(σ_x² I, σ_b²)` per group, plus the spread of `s_g`
///   itself under that uncertainty, `σ_s = ½(√D σ_x² + σ_b²)`, so that `P(0)` is positive
///   definite even at a start where `x̂ = c` and `b̂ = 0`.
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
    /// Clock groups opened (seen at least once).
    groups: [bool; MAX_CLOCK_GROUPS],
    /// The Doppler velocity fitted at the last epoch (for the interval's mean).
    doppler_velocity: Option<SVector<f64, D>>,
    clock_steps: u64,
}

impl<const D: usize, const N: usize> Clone for ClockBiasObserver<D, N> {
    fn clone(&self) -> Self {
        let mut copy = Self {
            engine: self.engine.clone(),
            parameterisation: std::sync::Arc::clone(&self.parameterisation),
            origin: self.origin,
            reference: self.reference,
            scale_m: self.scale_m,
            last_t_s: self.last_t_s,
            paper: PaperBookkeeping::default(),
            rows: Vec::new(),
            outputs: Vec::new(),
            last_v: self.last_v,
            groups: self.groups,
            doppler_velocity: self.doppler_velocity,
            clock_steps: self.clock_steps,
        };
        copy.clone_from(self);
        copy
    }

    /// Field by field (the destructuring keeps it complete), `Vec`s and `String`s reusing
    /// their allocations.
    fn clone_from(&mut self, source: &Self) {
        let Self {
            engine,
            parameterisation,
            origin,
            reference,
            scale_m,
            last_t_s,
            paper,
            rows,
            outputs,
            last_v,
            groups,
            doppler_velocity,
            clock_steps,
        } = source;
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
        self.groups = *groups;
        self.doppler_velocity = *doppler_velocity;
        self.clock_steps = *clock_steps;
    }
}

/// The 3-D clock-bias observer, one clock.
pub type ClockBias3 = ClockBiasObserver<3, 5>;
/// The 2-D clock-bias observer, one clock.
pub type ClockBias2 = ClockBiasObserver<2, 4>;

impl<const D: usize, const N: usize> ClockBiasObserver<D, N> {
    const DIMENSIONS_AGREE: () = assert!(
        N > D && (N - D).is_multiple_of(2) && (N - D) / 2 <= MAX_CLOCK_GROUPS,
        "clock-bias state is [x, (s_g, b_g) per group]: N = D + 2G, G ≤ MAX_CLOCK_GROUPS"
    );
    /// Clock groups the state has room for.
    pub const GROUPS: usize = (N - D) / 2;

    /// Index of group `g`'s `s`.
    const fn s(g: usize) -> usize {
        D + 2 * g
    }

    /// Index of group `g`'s `b`.
    const fn b(g: usize) -> usize {
        D + 2 * g + 1
    }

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
                if Self::GROUPS != 1 {
                    return Err(ModelError::PaperShape {
                        problem: "the paper's parameterisation has one clock".into(),
                    });
                }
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
        let x0 = Self::augmented(
            &(initial.position - origin),
            &[initial.clock_bias_m; MAX_CLOCK_GROUPS],
            &reference,
            1.0,
            &std::array::from_fn(|g| g == 0),
        );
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
            groups: [false; MAX_CLOCK_GROUPS],
            doppler_velocity: None,
            clock_steps: 0,
        })
    }

    /// `X = [x/L, (s_g/L², b_g/L) per group]` with `s_g = ½|x|² − cᵀx − ½b_g²` — the augmented
    /// components start consistent with the position and clock biases — for the groups `open`;
    /// the others hold 0 (inert until opened, see [`Self::physical_prior`]).
    fn augmented(
        x: &SVector<f64, D>,
        b: &[f64; MAX_CLOCK_GROUPS],
        c: &SVector<f64, D>,
        scale: f64,
        open: &[bool; MAX_CLOCK_GROUPS],
    ) -> Vector<N> {
        let mut v = Vector::<N>::zeros();
        for j in 0..D {
            v[j] = x[j] / scale;
        }
        for g in (0..Self::GROUPS).filter(|g| open[*g]) {
            v[Self::s(g)] = (0.5 * x.norm_squared() - c.dot(x) - 0.5 * b[g] * b[g]) / (scale * scale);
            v[Self::b(g)] = b[g] / scale;
        }
        v
    }

    fn scale(&self) -> f64 {
        self.scale_m.unwrap_or(1.0)
    }

    /// This observer with room for `(W − D)/2` clock groups (`W ≥ N`): the groups added are not
    /// opened, inert as [`Self::physical_prior`] holds them, so the wider observer runs from
    /// here as one built wide from the start would have, to the last bit.
    pub fn widen<const W: usize>(&self) -> ClockBiasObserver<D, W> {
        let mut last_v = Matrix::<W>::zeros();
        last_v.fixed_view_mut::<N, N>(0, 0).copy_from(&self.last_v);
        ClockBiasObserver {
            engine: self.engine.widen(1.0),
            parameterisation: std::sync::Arc::clone(&self.parameterisation),
            origin: self.origin,
            reference: self.reference,
            scale_m: self.scale_m,
            last_t_s: self.last_t_s,
            paper: self.paper.clone(),
            // Scratch, refilled at every epoch.
            rows: Vec::new(),
            outputs: Vec::new(),
            last_v,
            groups: self.groups,
            doppler_velocity: self.doppler_velocity,
            clock_steps: self.clock_steps,
        }
    }

    /// Position estimate (absolute, metres).
    pub fn position(&self) -> SVector<f64, D> {
        let l = self.scale();
        let x = self.engine.state();
        SVector::<f64, D>::from_fn(|j, _| x[j] * l) + self.origin
    }

    /// Clock bias estimate of group `g` (metres).
    pub fn group_clock_bias_m(&self, g: usize) -> f64 {
        self.engine.state()[Self::b(g)] * self.scale()
    }

    /// Clock bias estimate of the lowest group seen (metres).
    pub fn clock_bias_m(&self) -> f64 {
        self.group_clock_bias_m(self.reference_group())
    }

    /// Clock bias estimates of every group (metres; unseen groups: the reference's).
    pub fn clock_biases_m(&self) -> [f64; MAX_CLOCK_GROUPS] {
        let reference = self.clock_bias_m();
        std::array::from_fn(|g| if g < Self::GROUPS && self.groups[g] { self.group_clock_bias_m(g) } else { reference })
    }

    /// The lowest clock group seen (0 before any).
    fn reference_group(&self) -> usize {
        self.groups.iter().position(|g| *g).unwrap_or(0)
    }

    /// The engine (state in the model's coordinates, P, k).
    pub fn engine(&self) -> &RiccatiEngine<N> {
        &self.engine
    }

    /// Which state components are in use (the groups not seen yet are not).
    pub fn active_states(&self) -> [bool; N] {
        std::array::from_fn(|i| i < D || self.groups[(i - D) / 2])
    }

    /// The process weight `V` used over the last interval (model coordinates).
    pub fn last_process_weight(&self) -> &Matrix<N> {
        &self.last_v
    }

    /// The smallest eigenvalue of [`Self::last_process_weight`] on the states in use, in closed
    /// form where it has one: in the physical parameterisation `V = J W Jᵀ + c I` there, `J W Jᵀ`
    /// of rank at most `D + G` (the position walk's `D`, one clock walk per group) on `D + 2G`
    /// states, so its smallest eigenvalue is `c` = [`V_FLOOR_RELATIVE`] × the largest diagonal
    /// of `J W Jᵀ` (the largest of `V`'s over `1 + V_FLOOR_RELATIVE`). `None` in the paper's
    /// parameterisation (its `V` is the tuning's).
    pub fn process_weight_eigen_min(&self) -> Option<f64> {
        match *self.parameterisation {
            Parameterisation::Physical(_) => {
                let largest = (0..N).map(|i| self.last_v[(i, i)]).fold(0.0_f64, f64::max);
                Some(V_FLOOR_RELATIVE * (largest / (1.0 + V_FLOOR_RELATIVE)))
            }
            Parameterisation::Paper(_) => None,
        }
    }

    /// Length scale `L` of the model coordinates (1 for the paper form, or before the first epoch).
    pub fn scale_m(&self) -> f64 {
        self.scale()
    }

    /// Time of the last epoch processed.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// Receiver clock steps taken out so far.
    pub fn clock_steps(&self) -> u64 {
        self.clock_steps
    }

    /// Check an epoch without changing anything.
    pub fn validate(&self, epoch: &Epoch<D>) -> Result<(), ModelError> {
        validate_time_and_velocity(epoch.t_s, self.last_t_s, epoch.velocity.as_ref())?;
        if epoch.satellites.is_empty() {
            return Err(ModelError::NoSatellites);
        }
        for (index, sat) in epoch.satellites.iter().enumerate() {
            let bad = |field, problem| Err(ModelError::BadSatellite { index, field, problem });
            if !all_finite(&sat.position) {
                return bad("position", "not finite");
            }
            if sat.position.amax() > MAX_COORDINATE_M {
                return bad("position", "absurd (beyond 4e9 m)");
            }
            if !sat.range_m.is_finite() {
                return bad("range", "not finite");
            }
            if sat.range_m.abs() > MAX_RANGE_M {
                return bad("range", "absurd (beyond 4e9 m)");
            }
            // A pseudorange is a distance plus a clock offset: one below zero is a sign error or a
            // clock the receiver has not offset (add a constant to every range; b absorbs it).
            if sat.range_m < 0.0 {
                return bad("range", "negative");
            }
            if let Some(v) = &sat.velocity {
                if !all_finite(v) {
                    return bad("velocity", "not finite");
                }
                if v.norm() > MAX_SPEED_M_PER_S {
                    return bad("velocity", "absurd (faster than 100 km/s)");
                }
            }
            if let Some(sigma) = sat.range_sigma_m
                && !(sigma.is_finite() && sigma > 0.0 && sigma <= MAX_RANGE_M)
            {
                return bad("sigma", "not a positive finite number");
            }
            if let Some(rate) = sat.range_rate_m_per_s
                && !(rate.is_finite() && rate.abs() <= MAX_RANGE_RATE_M_PER_S)
            {
                return bad("range_rate", "not finite or absurd (beyond 1e5 m/s)");
            }
            if let Some(sigma) = sat.range_rate_sigma_m_per_s
                && !(sigma.is_finite() && sigma > 0.0 && sigma <= MAX_RANGE_RATE_M_PER_S)
            {
                return bad("range_rate_sigma", "not a positive finite number");
            }
            if sat.clock >= Self::GROUPS {
                return bad("system", "a clock group beyond the session's (more systems than it tells apart)");
            }
            if let Some(first) = epoch.satellites[..index].iter().position(|o| super::epoch::same_id(&o.id, &sat.id)) {
                return Err(ModelError::DuplicateSatellite { index, first, id: sat.id.to_string() });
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

    /// Process one epoch: validate, take out a clock step, propagate over the interval ending at
    /// the epoch (with the measured or Doppler velocity), apply its measurements, report.
    pub fn process(&mut self, epoch: &Epoch<D>) -> Result<ClockBiasFix<D>, ModelError> {
        self.validate(epoch)?;
        let first = self.last_t_s.is_none();
        if first {
            self.first_epoch(epoch)?;
        }
        self.open_groups(epoch)?;
        let clock_step_m = if first { None } else { self.take_out_clock_step(epoch)? };
        let prior_position = self.position();
        let prior_biases = self.clock_biases_m();
        let velocity = self.interval_velocity(epoch);
        let dt_s = self.last_t_s.map(|t| epoch.t_s - t).unwrap_or(0.0);
        let parameterisation = std::sync::Arc::clone(&self.parameterisation);
        match &*parameterisation {
            Parameterisation::Paper(t) => self.paper_epoch(epoch, t, dt_s, velocity.as_ref())?,
            Parameterisation::Physical(t) => self.physical_epoch(epoch, t, dt_s, first, velocity.as_ref())?,
        }
        self.last_t_s = Some(epoch.t_s);
        let mut fix = self.fix(epoch, &prior_position, &prior_biases);
        fix.velocity = velocity;
        fix.clock_step_m = clock_step_m;
        Ok(fix)
    }

    /// First epoch: fix `L`, and (physical) the prior `P(0)` in normalised coordinates, with
    /// the epoch's clock groups opened.
    fn first_epoch(&mut self, epoch: &Epoch<D>) -> Result<(), ModelError> {
        let position = self.position();
        let bias = self.clock_bias_m();
        for s in &epoch.satellites {
            self.groups[s.clock] = true;
        }
        match &*self.parameterisation {
            Parameterisation::Paper(_) => {
                self.scale_m = Some(1.0);
                let c = self.paper_reference(epoch);
                let x0 = Self::augmented(&position, &[bias; MAX_CLOCK_GROUPS], &c, 1.0, &self.groups);
                let p0 = *self.engine.covariance();
                self.reference = c;
                self.engine.reset(x0, p0)?;
                self.paper.ids = epoch.satellites.iter().map(|s| s.id.clone()).collect();
            }
            Parameterisation::Physical(t) => {
                let far = epoch.satellites.iter().map(|s| (s.position - self.origin).norm()).fold(0.0_f64, f64::max);
                let scale = far.max(t.range_sigma_m).max(1e-3);
                self.scale_m = Some(scale);
                let x0 = Self::augmented(
                    &(position - self.origin),
                    &[bias; MAX_CLOCK_GROUPS],
                    &self.reference,
                    scale,
                    &self.groups,
                );
                let p0 = self.physical_prior(t, &x0);
                self.engine.reset(x0, p0)?;
            }
        }
        Ok(())
    }

    /// Open the clock groups of the epoch not seen before: `b_g = b_f`, `s_g = s_f` from the
    /// reference group `f`, plus the prior of the inter-system bias `δ` through
    /// `∂(s_g, b_g)/∂δ = (−b_f, 1)` and the spread of `−½δ²` in `s_g`.
    fn open_groups(&mut self, epoch: &Epoch<D>) -> Result<(), ModelError> {
        for s in &epoch.satellites {
            let g = s.clock;
            if self.groups[g] {
                continue;
            }
            let f = self.reference_group();
            let mut t = Matrix::<N>::identity();
            for (to, from) in [(Self::s(g), Self::s(f)), (Self::b(g), Self::b(f))] {
                t[(to, to)] = 0.0;
                t[(to, from)] = 1.0;
            }
            self.engine.transform(&t, &Vector::zeros())?;
            let l = self.scale();
            let sigma = INTER_SYSTEM_PRIOR_SIGMA_M / l;
            let b_f = self.engine.state()[Self::b(f)];
            let mut q = Matrix::<N>::zeros();
            q[(Self::s(g), Self::s(g))] = sigma * sigma * b_f * b_f + 0.5 * sigma.powi(4);
            q[(Self::s(g), Self::b(g))] = -sigma * sigma * b_f;
            q[(Self::b(g), Self::s(g))] = -sigma * sigma * b_f;
            q[(Self::b(g), Self::b(g))] = sigma * sigma;
            self.engine.predict(&Matrix::identity(), &Vector::zeros(), &q)?;
            self.groups[g] = true;
        }
        Ok(())
    }

    /// A receiver clock step: every range moved by the same `Δ` against the prediction (beyond
    /// [`CLOCK_STEP_MIN_M`], the ranges agreeing about it). Taken out exactly for every group
    /// (`b ← b + Δ`, `s ← s − bΔ − ½Δ²`), the disagreement added to the clocks' uncertainty.
    fn take_out_clock_step(&mut self, epoch: &Epoch<D>) -> Result<Option<f64>, ModelError> {
        if epoch.satellites.len() < 3 {
            return Ok(None);
        }
        let position = self.position();
        let mut innovations: Vec<f64> = epoch
            .satellites
            .iter()
            .map(|s| s.range_m - ((position - s.position).norm() + self.group_clock_bias_m(s.clock)))
            .collect();
        innovations.sort_by(|a, b| a.total_cmp(b));
        let step = innovations[innovations.len() / 2];
        let spread = innovations.iter().map(|v| (v - step).abs()).fold(0.0, f64::max);
        if !(step.abs() > CLOCK_STEP_MIN_M && spread <= (CLOCK_STEP_SPREAD * step.abs()).max(CLOCK_STEP_SPREAD_FLOOR_M))
        {
            return Ok(None);
        }
        let l = self.scale();
        let delta = step / l;
        let mut t = Matrix::<N>::identity();
        let mut offset = Vector::<N>::zeros();
        let mut q = Matrix::<N>::zeros();
        let sigma = spread.max(1.0) / l;
        for g in (0..Self::GROUPS).filter(|g| self.groups[*g]) {
            t[(Self::s(g), Self::b(g))] = -delta;
            offset[Self::s(g)] = -0.5 * delta * delta;
            offset[Self::b(g)] = delta;
        }
        self.engine.transform(&t, &offset)?;
        // The step's own uncertainty, common to every clock, through ∂(s_g, b_g)/∂Δ = (−b_g, 1).
        for g in (0..Self::GROUPS).filter(|g| self.groups[*g]) {
            for h in (0..Self::GROUPS).filter(|h| self.groups[*h]) {
                let (bg, bh) = (self.engine.state()[Self::b(g)], self.engine.state()[Self::b(h)]);
                q[(Self::s(g), Self::s(h))] = sigma * sigma * bg * bh;
                q[(Self::s(g), Self::b(h))] = -sigma * sigma * bg;
                q[(Self::b(g), Self::s(h))] = -sigma * sigma * bh;
                q[(Self::b(g), Self::b(h))] = sigma * sigma;
            }
        }
        self.engine.predict(&Matrix::identity(), &Vector::zeros(), &q)?;
        self.clock_steps += 1;
        Ok(Some(step))
    }

    /// The velocity the interval ending at `epoch` is propagated with: the measured one, else
    /// the mean of the Doppler fits at its two ends (once the position is close enough for the
    /// lines of sight), else none (a static body).
    fn interval_velocity(&mut self, epoch: &Epoch<D>) -> Option<SVector<f64, D>> {
        if epoch.velocity.is_some() {
            return epoch.velocity;
        }
        let l = self.scale();
        let p = self.engine.covariance();
        let position_sigma = (0..D).map(|j| p[(j, j)].max(0.0)).sum::<f64>().sqrt() * l;
        let fitted = (self.last_t_s.is_some() && position_sigma <= DOPPLER_POSITION_SIGMA_MAX_M)
            .then(|| doppler_velocity(epoch, &self.position()))
            .flatten();
        let previous = std::mem::replace(&mut self.doppler_velocity, fitted);
        match (previous, fitted) {
            (Some(a), Some(b)) => Some((a + b) * 0.5),
            (None, Some(b)) => Some(b),
            _ => None,
        }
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

    /// `J W Jᵀ` in normalised units for position walk `qx`, common clock walk `qb` and each
    /// group's own walk `q_own`, on the opened groups; plus a relative floor.
    fn spread(&self, x: &Vector<N>, qx: f64, qb: f64, q_own: f64, floor_relative: f64) -> Matrix<N> {
        let mut m = Matrix::<N>::zeros();
        let open: Vec<usize> = (0..Self::GROUPS).filter(|g| self.groups[*g]).collect();
        // Position block and its coupling into every s_g: ds_g = xᵀ dx.
        for j in 0..D {
            m[(j, j)] += qx;
            for &g in &open {
                m[(Self::s(g), j)] += qx * x[j];
                m[(j, Self::s(g))] += qx * x[j];
                for &h in &open {
                    m[(Self::s(g), Self::s(h))] += qx * x[j] * x[j];
                }
            }
        }
        // The clocks' random walk, common to every group (and each group's own), with its
        // coupling into s: ds_g = −b_g db_g.
        for &g in &open {
            let bg = x[Self::b(g)];
            for &h in &open {
                let bh = x[Self::b(h)];
                let q = qb + if g == h { q_own } else { 0.0 };
                m[(Self::s(g), Self::s(h))] += q * bg * bh;
                m[(Self::s(g), Self::b(h))] -= q * bg;
                m[(Self::b(g), Self::s(h))] -= q * bh;
                m[(Self::b(g), Self::b(h))] += q;
            }
        }
        let largest = (0..N).map(|i| m[(i, i)]).fold(0.0_f64, f64::max);
        let active = self.active_states();
        for i in (0..N).filter(|i| active[*i]) {
            m[(i, i)] += floor_relative * largest;
        }
        m
    }

    fn physical_prior(&self, t: &PhysicalTuning, x0: &Vector<N>) -> Matrix<N> {
        let l = self.scale();
        let sx2 = (t.initial_position_sigma_m / l).powi(2);
        let sb2 = (t.initial_clock_sigma_m / l).powi(2);
        // Each group's bias independently uncertain at the start (the inter-system biases are
        // not known either). A group not seen yet is inert — estimate 0, unit variance, no
        // correlation, no dynamics (`Self::dynamics`), no process noise (`Self::spread`) — until
        // `Self::open_groups` opens it over a seen one: every sum the engine forms then adds
        // exact zeros for it, so this observer runs as the one with room for the seen groups
        // only would, to the last bit (`linalg::spd_inverse`), and a one-clock session can be
        // promoted to this one when a second group appears (`Self::widen`).
        let mut p0 = Matrix::<N>::zeros();
        for i in (D..N).filter(|i| !self.groups[(i - D) / 2]) {
            p0[(i, i)] = 1.0;
        }
        for j in 0..D {
            p0[(j, j)] = sx2;
        }
        let sigma_s = 0.5 * ((D as f64).sqrt() * sx2 + sb2);
        let open: Vec<usize> = (0..Self::GROUPS).filter(|g| self.groups[*g]).collect();
        for &g in &open {
            let b = x0[Self::b(g)];
            for j in 0..D {
                p0[(Self::s(g), j)] = sx2 * x0[j];
                p0[(j, Self::s(g))] = sx2 * x0[j];
            }
            for &h in &open {
                p0[(Self::s(g), Self::s(h))] += sx2 * (0..D).map(|j| x0[j] * x0[j]).sum::<f64>();
            }
            p0[(Self::s(g), Self::s(g))] += sb2 * b * b + sigma_s * sigma_s;
            p0[(Self::s(g), Self::b(g))] = -sb2 * b;
            p0[(Self::b(g), Self::s(g))] = -sb2 * b;
            p0[(Self::b(g), Self::b(g))] = sb2;
        }
        p0
    }

    /// Rows `[(c − zᵢ)ᵀ, 1 at s_g, ȳᵢ at b_g]` and outputs `mᵢ` in the model's (normalised)
    /// coordinates, into the scratch buffers.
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
            row[Self::s(sat.clock)] = 1.0;
            row[Self::b(sat.clock)] = sat.range_m / l;
            // ½ȳ² − ½|z|², factored to avoid cancellation when ȳ ≈ |z| (origin near the body).
            let rho = z.norm();
            let m = 0.5 * (sat.range_m - rho) * (sat.range_m + rho) / (l * l);
            self.rows.push(row);
            self.outputs.push(m);
        }
    }

    /// `A` and `ū` for the held velocity `u` (normalised): `ẋ = u`, `ṡ_g = (x − c)ᵀ u` for the
    /// groups opened (the others are inert: [`Self::physical_prior`]).
    fn dynamics(&self, velocity: Option<&SVector<f64, D>>, v: Matrix<N>) -> Dynamics<N> {
        let mut dynamics = Dynamics::still(v);
        if let Some(u) = velocity {
            let l = self.scale();
            for j in 0..D {
                dynamics.u_bar[j] = u[j] / l;
            }
            for g in (0..Self::GROUPS).filter(|g| self.groups[*g]) {
                for j in 0..D {
                    dynamics.a[(Self::s(g), j)] = u[j] / l;
                }
                dynamics.u_bar[Self::s(g)] = -self.reference.dot(u) / (l * l);
            }
        }
        dynamics
    }

    fn physical_epoch(
        &mut self,
        epoch: &Epoch<D>,
        t: &PhysicalTuning,
        dt_s: f64,
        first: bool,
        velocity: Option<&SVector<f64, D>>,
    ) -> Result<(), ModelError> {
        self.fill_rows(epoch);
        let l = self.scale();
        let mut info = Information::<N>::zero();
        for (i, sat) in epoch.satellites.iter().enumerate() {
            let sigma_rho = sat.range_sigma_m.unwrap_or(t.range_sigma_m);
            // dᵢ = ȳᵢ − b̂_g, kept within [½ȳᵢ, ∞) and above σ so a wild b̂ cannot make a
            // weight explode.
            let bias = self.group_clock_bias_m(sat.clock);
            let d = (sat.range_m - bias).max(0.5 * sat.range_m.abs()).max(sigma_rho);
            let sigma = d * sigma_rho / (l * l);
            let weight = 1.0 / (sigma * sigma);
            info.add_row(&self.rows[i], self.outputs[i], weight);
            // Errors in variables: ȳᵢ is noisy and sits in the row (b column) as well as in the
            // output, so E[row · (mᵢ − row·X)] = r⁰ σ²/(2L²) + e_B dᵢσ²/L³ ≠ 0 and plain least
            // squares is biased by O(σ²) — amplified by the embedding's dilution (15 cm at
            // σ = 5 cm in a room). Subtracting the expectation from h removes the bias
            // (bias-compensated least squares) when σ is the true noise level.
            if t.bias_compensation {
                let variance = sigma_rho * sigma_rho;
                info.vector.axpy(-weight * variance / (2.0 * l * l), &self.rows[i], 1.0);
                info.vector[Self::b(sat.clock)] -= weight * d * variance / (l * l * l);
            }
        }
        let x = *self.engine.state();
        let v = self.spread(
            &x,
            t.position_random_walk_m2_per_s / (l * l),
            t.clock_random_walk_m2_per_s / (l * l),
            INTER_SYSTEM_RANDOM_WALK_M2_PER_S / (l * l),
            V_FLOOR_RELATIVE,
        );
        self.last_v = v;
        let dynamics = self.dynamics(velocity, v);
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

    fn paper_epoch(
        &mut self,
        epoch: &Epoch<D>,
        t: &PaperTuning,
        dt_s: f64,
        velocity: Option<&SVector<f64, D>>,
    ) -> Result<(), ModelError> {
        // A moved reference point (moving satellites, or a changed set with uniform α) is an
        // exact linear change of the s coordinate: s_new = s_old + (c_old − c_new)ᵀ x.
        let c_new = self.paper_reference(epoch);
        let shift = self.reference - c_new;
        if shift.amax() > 0.0 {
            let mut transform = Matrix::<N>::identity();
            for j in 0..D {
                transform[(Self::s(0), j)] = shift[j];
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
        let dynamics = self.dynamics(velocity, t.v.to_matrix::<N>());
        self.last_v = dynamics.v;
        self.engine.propagate(dt_s, &dynamics, &info)?;
        Ok(())
    }

    /// The paper's `l + 1` outputs and `C` (with `c = Σαz` of this epoch), weighted by its `Q`:
    /// `H = CᵀQC`, `h = CᵀQy` (one clock).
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
        first[Self::s(0)] = 1.0;
        first[Self::b(0)] = alpha_ybar;
        self.rows.push(first);
        self.outputs.push(y0);
        for s in &epoch.satellites {
            let z = s.position - self.origin;
            let mut row = Vector::<N>::zeros();
            for j in 0..D {
                row[j] = c[j] - z[j];
            }
            row[Self::b(0)] = s.range_m - alpha_ybar;
            self.rows.push(row);
            self.outputs.push(half_sq(s) - y0);
        }
        let mut info = Information::zero();
        let q = &t.q;
        info.add_rows_weighted(&self.rows, &self.outputs, |j, k| q.entry(l + 1, j, k).unwrap_or(0.0));
        info
    }

    fn fix(
        &self,
        epoch: &Epoch<D>,
        prior_position: &SVector<f64, D>,
        prior_biases: &[f64; MAX_CLOCK_GROUPS],
    ) -> ClockBiasFix<D> {
        let position = self.position();
        let biases = self.clock_biases_m();
        let satellites = epoch
            .satellites
            .iter()
            .map(|s| SatelliteResidual {
                id: s.id.clone(),
                innovation_m: s.range_m - ((prior_position - s.position).norm() + prior_biases[s.clock]),
                residual_m: s.range_m - ((position - s.position).norm() + biases[s.clock]),
            })
            .collect();
        let l = self.scale();
        let p = self.engine.covariance();
        let sigma = |i: usize| p[(i, i)].max(0.0).sqrt() * l;
        let reference = self.reference_group();
        let mut clock_biases_m = [None; MAX_CLOCK_GROUPS];
        let mut clock_covariance_m2 = nalgebra::SMatrix::<f64, MAX_CLOCK_GROUPS, MAX_CLOCK_GROUPS>::zeros();
        for g in (0..Self::GROUPS).filter(|g| self.groups[*g]) {
            clock_biases_m[g] = Some((biases[g], sigma(Self::b(g))));
            for h in (0..Self::GROUPS).filter(|h| self.groups[*h]) {
                clock_covariance_m2[(g, h)] = p[(Self::b(g), Self::b(h))] * l * l;
            }
        }
        ClockBiasFix {
            t_s: epoch.t_s,
            position,
            clock_bias_m: biases[reference],
            clock_biases_m,
            clock_covariance_m2,
            s_m2: self.engine.state()[Self::s(reference)] * l * l,
            satellites,
            position_sigma_m: SVector::<f64, D>::from_fn(|j, _| sigma(j)),
            clock_bias_sigma_m: sigma(Self::b(reference)),
            velocity: None,
            clock_step_m: None,
        }
    }
}

/// The body velocity from an epoch's pseudorange rates at `position`: weighted least squares of
/// `uᵢᵀv + d = ẏᵢ + uᵢᵀżᵢ` over the satellites with a rate and a known velocity (`uᵢ` the unit
/// line of sight from the satellite); `None` with fewer than `D + 2` of them (one redundant) or
/// a singular geometry.
pub fn doppler_velocity<const D: usize>(epoch: &Epoch<D>, position: &SVector<f64, D>) -> Option<SVector<f64, D>> {
    // Normal equations of the D + 1 unknowns [v, d], at most 4: a fixed 4 × 4 system.
    let n = D + 1;
    let mut a = [[0.0_f64; 5]; 4];
    let mut count = 0;
    for s in &epoch.satellites {
        let (Some(rate), Some(zv)) = (s.range_rate_m_per_s, s.velocity.as_ref()) else { continue };
        let los = position - s.position;
        let distance = los.norm();
        if distance == 0.0 {
            continue;
        }
        let u = los / distance;
        let w = 1.0 / s.range_rate_sigma_m_per_s.unwrap_or(DEFAULT_RANGE_RATE_SIGMA_M_PER_S).powi(2);
        let mut row = [0.0_f64; 4];
        for j in 0..D {
            row[j] = u[j];
        }
        row[D] = 1.0;
        let y = rate + u.dot(zv);
        for i in 0..n {
            for k in 0..n {
                a[i][k] += w * row[i] * row[k];
            }
            a[i][4] += w * row[i] * y;
        }
        count += 1;
    }
    if count < D + 2 {
        return None;
    }
    // Gauss–Jordan with partial pivoting on the augmented system.
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &k| a[i][col].abs().total_cmp(&a[k][col].abs()))?;
        // A NaN pivot fails this too.
        if a[pivot][col].abs().partial_cmp(&(1e-12 * (1.0 + a[col][col].abs()))) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        a.swap(col, pivot);
        let d = a[col][col];
        a[col][col..].iter_mut().for_each(|v| *v /= d);
        let pivot_row = a[col];
        for (_, row) in a.iter_mut().enumerate().take(n).filter(|(i, _)| *i != col) {
            let f = row[col];
            row[col..].iter_mut().zip(&pivot_row[col..]).for_each(|(v, p)| *v -= f * p);
        }
    }
    let v = SVector::<f64, D>::from_fn(|j, _| a[j][4]);
    (v.iter().all(|c| c.is_finite()) && v.norm() <= MAX_SPEED_M_PER_S).then_some(v)
}

fn same_ids<const D: usize>(ids: &[super::epoch::SourceId], epoch: &Epoch<D>) -> bool {
    ids.len() == epoch.satellites.len() && ids.iter().zip(&epoch.satellites).all(|(a, s)| *a == s.id)
}

// Snapshots (`crate::persist`).
persist_enum!([] Parameterisation { 0 => Paper(tuning: PaperTuning), 1 => Physical(tuning: PhysicalTuning) });
persist_struct!([] PaperBookkeeping { ids });
persist_struct!([const D: usize, const N: usize] ClockBiasObserver<D, N> {
    engine, parameterisation, origin, reference, scale_m, last_t_s, paper, rows, outputs, last_v, groups,
    doppler_velocity, clock_steps,
});
