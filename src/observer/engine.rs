//! The generic continuous-time Riccati observer (paper §II.B, eqs. (riccati-observer),
//! (riccati-gain), (dP)) over any fixed state dimension `N`:
//!
//! ```text
//! dX̂/dt = A X̂ + ū + K (y − C X̂),   K = k P Cᵀ Q,  k ≥ 0.5
//! dP/dt = A P + P Aᵀ − P Cᵀ Q C P + V
//! ```
//!
//! Models reach the engine only through `H = CᵀQC` and `h = CᵀQy` ([`Information`]),
//! since `K (y − C X̂) = k P (h − H X̂)`, and through the held dynamics `A`, `ū`, `V`
//! ([`Dynamics`]).
//!
//! # Propagation over a hold interval
//! Between epochs every coefficient is held constant (zero-order hold). Explicit integrators
//! fail on this equation (its stiffest mode is ≈ −2 λmax(P H), up to 1e10 /s at GNSS scale,
//! docs/design.md §1), so the engine solves it exactly: the hold interval is summarised by an
//! [`IntervalMap`], the five "interval elements" of the Riccati flow
//!
//! * `β X(0) + ζ` and `α`: mean and covariance of `X(t)` given `X(0)` and the interval's data,
//! * `γ`, `η`: the information the interval's data carry about `X(0)` (`γ X(0) ≈ η`),
//!
//! so that from any `(X̂₀, P₀)` the flow gives
//!
//! ```text
//! P(t) = α + β P₀ (I + γ P₀)⁻¹ βᵀ
//! X̂(t) = β [X̂₀ + P₀ (I + γ P₀)⁻¹ (η − γ X̂₀)] + ζ
//! ```
//!
//! — the deterministic solution of the CRE and of the observer with `k = 1`, exactly (this is
//! the linear-fractional solution `P = U W⁻¹` of docs/design.md §1 written in a form that cannot
//! overflow). The elements of a short interval come from the Taylor series of the augmented
//! Hamiltonian `[[A, V, ū], [H, −Aᵀ, −h], [0, 0, 0]]`, and the interval is doubled up to the
//! hold length with the composition rule of [`IntervalMap::then`]. The stiffness that breaks
//! explicit methods lives in `P₀ H`, which only enters through the well-conditioned
//! capacitance `I + Lᵀ γ L` (`P₀ = L Lᵀ`); the Hamiltonian itself is only as fast as
//! `max(‖A‖, √(‖V‖‖H‖))`, which sets the (usually tiny) number of doublings. A hold without
//! information whose `A² = 0` (the continuous–discrete prediction of every model here) is in
//! closed form instead ([`IntervalMap::prediction`]).
//!
//! For `k ≠ 1` the covariance is still exact; the state is integrated over sub-intervals on
//! which a fourth-order Magnus step uses the exact `P` at two Gauss points, on a grid
//! refined where `P` moves fast. `k = 1` — the paper's choice in all its simulations, and the
//! Kalman–Bucy gain — is exact.

use super::linalg::{Matrix, Vector, all_finite, inverse, is_semidefinite_estimate, posterior, psd_factor, symmetrize};
use crate::persist::persist_struct;

/// Errors of the engine: each says what is wrong with the numbers it was given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EngineError {
    /// The gain factor violates the paper's condition k ≥ 0.5 (eq. (riccati-gain)).
    #[error("observer gain factor k = {k} is below the paper's bound 0.5")]
    GainTooSmall {
        /// The offending gain factor.
        k: f64,
    },
    /// P(0) must be symmetric positive definite.
    #[error("initial covariance P(0) is not symmetric positive definite")]
    InitialCovarianceNotPositiveDefinite,
    /// V must be symmetric positive semi-definite.
    #[error("process weight V is not symmetric positive semi-definite")]
    ProcessWeightNotPositiveSemiDefinite,
    /// A hold interval must be finite and non-negative.
    #[error("hold interval {dt_s} s is not a finite non-negative duration")]
    InvalidInterval {
        /// The offending interval.
        dt_s: f64,
    },
    /// Something non-finite reached the engine (a model bug or unchecked input).
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
}

/// The output side of one hold interval or epoch: `H = CᵀQC` and `h = CᵀQy`, accumulated
/// row by row so that nothing depends in size on the number of satellites.
#[derive(Clone, Debug, PartialEq)]
pub struct Information<const N: usize> {
    /// `H = Cᵀ Q C` (symmetric positive semi-definite).
    pub matrix: Matrix<N>,
    /// `h = Cᵀ Q y`.
    pub vector: Vector<N>,
}

impl<const N: usize> Information<N> {
    /// No measurement.
    pub fn zero() -> Self {
        Self { matrix: Matrix::zeros(), vector: Vector::zeros() }
    }

    /// Add one scalar output `y = c X` with weight `q` (a diagonal entry of Q): nalgebra's
    /// `ger(q, c, c, 1)` and `axpy(q y, c, 1)` term for term (`H_ij + (c_j q) c_i`,
    /// `h_i + (q y) c_i`: the same sums), as [`Self::add_row_at`] on every state.
    pub fn add_row(&mut self, row: &Vector<N>, y: f64, q: f64) {
        self.add_row_at(row, &std::array::from_fn::<usize, N, _>(|i| i), y, q);
    }

    /// [`Self::add_row`] for a row whose entries outside `at` are zero: only the products of
    /// its entries at `at` are added (the others would add exact zeros), each entry of `H` and
    /// `h` still taking one term per row in the order the rows come. A pseudorange's row has
    /// `D + 1` non-zeros among the second stage's `2D + 1 + G` states.
    pub(crate) fn add_row_at(&mut self, row: &Vector<N>, at: &[usize], y: f64, q: f64) {
        debug_assert!((0..N).all(|i| at.contains(&i) || row[i] == 0.0));
        let matrix = self.matrix.as_mut_slice();
        for &j in at {
            let scaled = row[j] * q;
            for &i in at {
                matrix[j * N + i] += scaled * row[i];
            }
        }
        let weight = q * y;
        for &i in at {
            self.vector[i] += weight * row[i];
        }
    }

    /// Add outputs `y_j = c_j X` with a full weight matrix `Q` (entries `q(j, k)`):
    /// `H += Σ_jk q_jk c_j c_kᵀ`, `h += Σ_jk q_jk c_j y_k`.
    pub fn add_rows_weighted(&mut self, rows: &[Vector<N>], ys: &[f64], q: impl Fn(usize, usize) -> f64) {
        for (j, (cj, _)) in rows.iter().zip(ys).enumerate() {
            for (k, (ck, yk)) in rows.iter().zip(ys).enumerate() {
                let w = q(j, k);
                if w != 0.0 {
                    self.matrix.ger(w, cj, ck, 1.0);
                    self.vector.axpy(w * yk, cj, 1.0);
                }
            }
        }
        self.matrix = symmetrize(&self.matrix);
    }

    /// `self · factor` (used to turn information per epoch into information per second).
    pub fn scaled(&self, factor: f64) -> Self {
        Self { matrix: self.matrix * factor, vector: self.vector * factor }
    }

    fn is_finite(&self) -> bool {
        all_finite(&self.matrix) && all_finite(&self.vector)
    }
}

/// The state side of a hold interval: `Ẋ = A X + ū`, with process weight `V` in the CRE.
#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics<const N: usize> {
    /// State matrix `A` (held).
    pub a: Matrix<N>,
    /// Known input `ū` (held).
    pub u_bar: Vector<N>,
    /// Process weight `V` (held, symmetric positive semi-definite).
    pub v: Matrix<N>,
}

impl<const N: usize> Dynamics<N> {
    /// `A = 0`, `ū = 0`, `V = v`.
    pub fn still(v: Matrix<N>) -> Self {
        Self { a: Matrix::zeros(), u_bar: Vector::zeros(), v }
    }

    fn is_finite(&self) -> bool {
        all_finite(&self.a) && all_finite(&self.u_bar) && all_finite(&self.v)
    }
}

/// The five interval elements of the Riccati flow over one interval (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalMap<const N: usize> {
    /// Covariance of `X(t)` given `X(0)` and the interval's data.
    pub alpha: Matrix<N>,
    /// Transition of the mean given `X(0)`.
    pub beta: Matrix<N>,
    /// Information about `X(0)` from the interval's data.
    pub gamma: Matrix<N>,
    /// Offset of the mean given `X(0)`.
    pub zeta: Vector<N>,
    /// Information vector about `X(0)`.
    pub eta: Vector<N>,
}

/// Taylor terms beyond which the short-interval series is not continued (the scaling keeps
/// the effective norm ≤ 1/2, where 30 terms are far past double precision).
const MAX_TAYLOR_TERMS: usize = 30;
/// Effective norm of the Hamiltonian over the base interval of the doubling.
const BASE_INTERVAL_NORM: f64 = 0.5;
/// More doublings than this would mean a hold interval ~1e15 times the Hamiltonian's time
/// scale; the engine stops doubling there (the flow has long reached its steady state).
const MAX_DOUBLINGS: u32 = 50;

impl<const N: usize> IntervalMap<N> {
    /// The identity map (an interval of zero length, no data).
    pub fn identity() -> Self {
        Self {
            alpha: Matrix::zeros(),
            beta: Matrix::identity(),
            gamma: Matrix::zeros(),
            zeta: Vector::zeros(),
            eta: Vector::zeros(),
        }
    }

    /// A discrete measurement: information `H`, `h` about the state at one instant — the
    /// limit of a hold of vanishing length whose information rate integrates to `H`, `h`.
    pub fn measurement(information: &Information<N>) -> Self {
        Self { gamma: symmetrize(&information.matrix), eta: information.vector, ..Self::identity() }
    }

    /// The exact map of a hold of length `dt_s` with constant `dynamics` and information
    /// rate `rate` (`H`, `h` per second of hold).
    pub fn hold(dt_s: f64, dynamics: &Dynamics<N>, rate: &Information<N>) -> Self {
        if dt_s == 0.0 {
            return Self::identity();
        }
        if let Some(map) = Self::prediction(dt_s, dynamics, rate) {
            return map;
        }
        // Effective speed of the Hamiltonian: paths through its blocks alternate V and H, so
        // powers grow like max(‖A‖, √(‖V‖‖H‖)), not like ‖H‖ (see the module docs).
        let speed = inf_norm(&dynamics.a).max((inf_norm(&dynamics.v) * inf_norm(&rate.matrix)).sqrt());
        let mut doublings = 0u32;
        let mut base = dt_s;
        while speed * base > BASE_INTERVAL_NORM && doublings < MAX_DOUBLINGS {
            base *= 0.5;
            doublings += 1;
        }
        let mut map = Self::taylor(base, dynamics, rate);
        for _ in 0..doublings {
            map = map.then(&map);
        }
        map
    }

    /// The hold of a continuous–discrete prediction in closed form: no information during it
    /// (`H = 0`, `h = 0`) and `A² = 0` (the clock-bias model's `A(u)`, which has `uᵀ/L` in one
    /// row and a zero column there, and every `A = 0`). Then `e^{Aτ} = I + Aτ` and the flow is
    /// the Lyapunov integral, exactly:
    /// `β = I + A h`, `ζ = ū h + A ū h²/2`, `α = V h + (A V + V Aᵀ) h²/2 + A V Aᵀ h³/3`, `γ = 0`,
    /// `η = 0` — the series of [`Self::taylor`] summed (it agrees to round-off; the tests hold
    /// both), at the cost of a few `N × N` products instead of the series and its inverse.
    /// `None` otherwise.
    fn prediction(h_s: f64, dynamics: &Dynamics<N>, rate: &Information<N>) -> Option<Self> {
        let zero = |v: &[f64]| v.iter().all(|x| *x == 0.0);
        if !zero(rate.matrix.as_slice()) || !zero(rate.vector.as_slice()) {
            return None;
        }
        let (a, v, u) = (&dynamics.a, &dynamics.v, &dynamics.u_bar);
        if zero(a.as_slice()) {
            return Some(Self { alpha: symmetrize(&(v * h_s)), zeta: u * h_s, ..Self::identity() });
        }
        if !zero((a * a).as_slice()) {
            return None;
        }
        let av = a * v;
        let alpha = v * h_s + (av + av.transpose()) * (h_s * h_s / 2.0) + av * a.transpose() * (h_s.powi(3) / 3.0);
        Some(Self {
            alpha: symmetrize(&alpha),
            beta: Matrix::identity() + a * h_s,
            zeta: u * h_s + a * u * (h_s * h_s / 2.0),
            ..Self::identity()
        })
    }

    /// Elements of a short interval from the Taylor series of the augmented Hamiltonian
    /// `ℋ = [[A, V, ū], [H, −Aᵀ, −h], [0, 0, 0]]`, computed block by block (`N×N` blocks only).
    fn taylor(h_s: f64, dynamics: &Dynamics<N>, rate: &Information<N>) -> Self {
        let (a, v, u, s, hv) = (&dynamics.a, &dynamics.v, &dynamics.u_bar, &rate.matrix, &rate.vector);
        let at = a.transpose();
        // Current term T_k = ℋ^k h^k / k!, and the running sum Φ.
        let (mut t11, mut t12, mut t21, mut t22) =
            (Matrix::<N>::identity(), Matrix::<N>::zeros(), Matrix::<N>::zeros(), Matrix::<N>::identity());
        let (mut t1, mut t2) = (Vector::<N>::zeros(), Vector::<N>::zeros());
        let (mut p11, mut p12, mut p21, mut p22) = (t11, t12, t21, t22);
        let (mut p1, mut p2) = (t1, t2);
        for k in 0..MAX_TAYLOR_TERMS {
            let c = h_s / (k as f64 + 1.0);
            let n11 = (t11 * a + t12 * s) * c;
            let n12 = (t11 * v - t12 * at) * c;
            let n21 = (t21 * a + t22 * s) * c;
            let n22 = (t21 * v - t22 * at) * c;
            let n1 = (t11 * u - t12 * hv) * c;
            let n2 = (t21 * u - t22 * hv) * c;
            (t11, t12, t21, t22, t1, t2) = (n11, n12, n21, n22, n1, n2);
            p11 += t11;
            p12 += t12;
            p21 += t21;
            p22 += t22;
            p1 += t1;
            p2 += t2;
            let converged = t11.amax() <= f64::EPSILON * 1e-3 * p11.amax()
                && t12.amax() <= f64::EPSILON * 1e-3 * p12.amax()
                && t21.amax() <= f64::EPSILON * 1e-3 * p21.amax()
                && t22.amax() <= f64::EPSILON * 1e-3 * p22.amax()
                && t1.amax() <= f64::EPSILON * 1e-3 * p1.amax()
                && t2.amax() <= f64::EPSILON * 1e-3 * p2.amax();
            if converged {
                break;
            }
        }
        // Two-point boundary problem with free end (costate 0 at t = h):
        // λ(0) = −Φ22⁻¹(Φ21 X(0) + φ2), X(h) = Φ11 X(0) + Φ12 λ(0) + φ1.
        // Φ22 = I + O(‖V‖‖H‖h² + ‖A‖h) is well conditioned on the base interval.
        let inv22: Matrix<N> = inverse(&p22).unwrap_or_else(Matrix::identity);
        let alpha = symmetrize(&(p12 * inv22));
        let gamma = symmetrize(&(inv22 * p21));
        Self { beta: p11 - p12 * inv22 * p21, zeta: p1 - p12 * (inv22 * p2), eta: -(inv22 * p2), alpha, gamma }
    }

    /// The map of this interval followed by `next` (exact composition of the Riccati flow).
    ///
    /// With `Ā = α₁ (I + γ₂ α₁)⁻¹` (symmetric, computed as `L (I + Lᵀγ₂L)⁻¹ Lᵀ`) and
    /// `e = η₂ − γ₂ ζ₁`:
    /// `α = α₂ + β₂ Ā β₂ᵀ`, `β = β₂ (I − Ā γ₂) β₁`, `ζ = β₂ (ζ₁ + Ā e) + ζ₂`,
    /// `γ = γ₁ + β₁ᵀ γ₂ (I + α₁ γ₂)⁻¹ β₁`, `η = η₁ + β₁ᵀ (I + γ₂ α₁)⁻¹ e`.
    pub fn then(&self, next: &Self) -> Self {
        let identity = Matrix::<N>::identity();
        let l1 = psd_factor(&self.alpha);
        let a_bar = posterior(&l1, &next.gamma).unwrap_or(self.alpha);
        let m2 = psd_factor(&next.gamma);
        let g_bar = posterior(&m2, &self.alpha).unwrap_or(next.gamma);
        let e = next.eta - next.gamma * self.zeta;
        let alpha = symmetrize(&(next.alpha + next.beta * a_bar * next.beta.transpose()));
        let beta = next.beta * (identity - a_bar * next.gamma) * self.beta;
        let zeta = next.beta * (self.zeta + a_bar * e) + next.zeta;
        let gamma = symmetrize(&(self.gamma + self.beta.transpose() * g_bar * self.beta));
        let eta = self.eta + self.beta.transpose() * (e - next.gamma * (a_bar * e));
        Self { alpha, beta, gamma, zeta, eta }
    }

    /// Apply the map to an estimate `(X̂₀, P₀)` with gain factor `k = 1`.
    pub fn apply(&self, x0: &Vector<N>, p0: &Matrix<N>) -> (Vector<N>, Matrix<N>) {
        if self.carries_no_information() {
            // `γ = 0`, `η = 0` (a prediction): `P₀ (I + γ P₀)⁻¹ = P₀`, no factor needed.
            let x = self.beta * x0 + self.zeta;
            return (x, symmetrize(&(self.alpha + self.beta * p0 * self.beta.transpose())));
        }
        let l0 = psd_factor(p0);
        let p_post = posterior(&l0, &self.gamma).unwrap_or(*p0);
        let x_post = x0 + p_post * (self.eta - self.gamma * x0);
        let x = self.beta * x_post + self.zeta;
        let p = symmetrize(&(self.alpha + self.beta * p_post * self.beta.transpose()));
        (x, p)
    }

    /// `γ = 0` and `η = 0`: the interval's data say nothing about the state.
    fn carries_no_information(&self) -> bool {
        self.gamma.iter().chain(self.eta.iter()).all(|v| *v == 0.0)
    }

    /// Apply the map to the covariance only (any gain factor: the CRE does not involve `k`).
    pub fn apply_covariance(&self, p0: &Matrix<N>) -> Matrix<N> {
        let p_post = posterior(&psd_factor(p0), &self.gamma).unwrap_or(*p0);
        symmetrize(&(self.alpha + self.beta * p_post * self.beta.transpose()))
    }
}

fn inf_norm<const N: usize>(m: &Matrix<N>) -> f64 {
    (0..N).map(|i| m.row(i).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// Sub-intervals per e-folding of the covariance's fast time scale for `k ≠ 1`.
const GAIN_SUBSTEPS_PER_TIMESCALE: f64 = 20.0;
/// Upper bound on sub-intervals per hold for `k ≠ 1`.
const GAIN_MAX_SUBSTEPS: usize = 40000;

/// The observer: estimate `X̂`, covariance-like `P` (the CRE solution) and gain factor `k`.
#[derive(Clone, Debug, PartialEq)]
pub struct RiccatiEngine<const N: usize> {
    x: Vector<N>,
    p: Matrix<N>,
    k: f64,
}

impl<const N: usize> RiccatiEngine<N> {
    /// Start from `X̂(0) = x0`, `P(0) = p0` (symmetric positive definite) with gain factor `k ≥ 0.5`.
    pub fn new(x0: Vector<N>, p0: Matrix<N>, k: f64) -> Result<Self, EngineError> {
        if !k.is_finite() || k < 0.5 {
            return Err(EngineError::GainTooSmall { k });
        }
        if !all_finite(&x0) {
            return Err(EngineError::NonFinite { what: "initial state" });
        }
        if !all_finite(&p0)
            || (p0 - p0.transpose()).amax() > 1e-9 * p0.amax()
            || nalgebra::Cholesky::new(symmetrize(&p0)).is_none()
        {
            return Err(EngineError::InitialCovarianceNotPositiveDefinite);
        }
        Ok(Self { x: x0, p: symmetrize(&p0), k })
    }

    /// Start from a positive *semi*-definite `P(0)` (a filter whose prior pins some states
    /// exactly, e.g. a static receiver's velocity); `k = 1`. Updates work in square-root form,
    /// so a singular `P` stays well defined.
    pub fn new_semidefinite(x0: Vector<N>, p0: Matrix<N>) -> Result<Self, EngineError> {
        if !is_semidefinite_estimate(&x0, &p0) {
            if !(all_finite(&x0) && all_finite(&p0)) {
                return Err(EngineError::NonFinite { what: "initial state" });
            }
            return Err(EngineError::InitialCovarianceNotPositiveDefinite);
        }
        Ok(Self { x: x0, p: symmetrize(&p0), k: 1.0 })
    }

    /// [`Self::new_semidefinite`] of an estimate its maker has checked already: both finite,
    /// `p0` exactly symmetric with no negative variance (a posterior formed as `W Wᵀ`,
    /// `linalg::posterior_and_log_det`, or a symmetrised and checked prediction,
    /// `kinematic::predict`: symmetrising again would change nothing). Debug builds check again.
    pub(crate) fn from_checked_semidefinite(x0: Vector<N>, p0: Matrix<N>) -> Self {
        debug_assert!(is_semidefinite_estimate(&x0, &p0) && p0 == p0.transpose());
        Self { x: x0, p: p0, k: 1.0 }
    }

    /// Current estimate `X̂`.
    pub fn state(&self) -> &Vector<N> {
        &self.x
    }

    /// Current CRE solution `P`.
    pub fn covariance(&self) -> &Matrix<N> {
        &self.p
    }

    /// Gain factor `k`.
    pub fn gain_factor(&self) -> f64 {
        self.k
    }

    /// The Riccati gain `K = k P Cᵀ Q` applied to the innovation, in information form:
    /// `k P (h − H X̂)` (eq. (riccati-gain)).
    pub fn riccati_gain_correction(&self, information: &Information<N>) -> Vector<N> {
        self.p * (information.vector - information.matrix * self.x) * self.k
    }

    /// Propagate the observer over a hold of `dt_s` seconds with the dynamics and the
    /// information *rate* held constant (zero-order hold, paper's continuous-time observer).
    pub fn propagate(&mut self, dt_s: f64, dynamics: &Dynamics<N>, rate: &Information<N>) -> Result<(), EngineError> {
        if !dt_s.is_finite() || dt_s < 0.0 {
            return Err(EngineError::InvalidInterval { dt_s });
        }
        if !dynamics.is_finite() {
            return Err(EngineError::NonFinite { what: "dynamics" });
        }
        if !rate.is_finite() {
            return Err(EngineError::NonFinite { what: "information" });
        }
        if dt_s == 0.0 {
            return Ok(());
        }
        let (x, p) = if self.k == 1.0 {
            IntervalMap::hold(dt_s, dynamics, rate).apply(&self.x, &self.p)
        } else {
            self.propagate_general_gain(dt_s, dynamics, rate)
        };
        self.commit(x, p)
    }

    /// Apply a discrete measurement (continuous–discrete form): the `dt → 0` limit of a hold
    /// whose information integrates to `information`.
    pub fn update(&mut self, information: &Information<N>) -> Result<(), EngineError> {
        if !information.is_finite() {
            return Err(EngineError::NonFinite { what: "information" });
        }
        let map = IntervalMap::measurement(information);
        let (x, p) = if self.k == 1.0 {
            map.apply(&self.x, &self.p)
        } else {
            // Over a unit "pseudo-time" with rate = information, exactly as a hold.
            return self.propagate(1.0, &Dynamics::still(Matrix::zeros()), information);
        };
        self.commit(x, p)
    }

    /// Discrete-time propagation of a linear system: `X ← Φ X + o`, `P ← Φ P Φᵀ + Q` (`Q`
    /// symmetric positive semi-definite; the Kalman filter's prediction with an exactly
    /// discretised process noise).
    pub fn predict(&mut self, phi: &Matrix<N>, offset: &Vector<N>, q: &Matrix<N>) -> Result<(), EngineError> {
        let x = phi * self.x + offset;
        let p = symmetrize(&(phi * self.p * phi.transpose() + q));
        self.commit(x, p)
    }

    /// Exact linear change of coordinates `X ← T X + o`, `P ← T P Tᵀ` (e.g. moving the
    /// reference point of the clock-bias model, or rescaling units).
    pub fn transform(&mut self, t: &Matrix<N>, offset: &Vector<N>) -> Result<(), EngineError> {
        let x = t * self.x + offset;
        let p = symmetrize(&(t * self.p * t.transpose()));
        self.commit(x, p)
    }

    /// Replace the estimate and covariance (a supervisor reset); `p` must be positive definite.
    pub fn reset(&mut self, x: Vector<N>, p: Matrix<N>) -> Result<(), EngineError> {
        let fresh = Self::new(x, p, self.k)?;
        *self = fresh;
        Ok(())
    }

    /// This engine with `W − N` states appended (`W ≥ N`), each at estimate 0 with variance
    /// `appended_variance` and uncorrelated: the same observer in a larger model whose extra
    /// states are not in use yet (a clock group not opened).
    pub fn widen<const W: usize>(&self, appended_variance: f64) -> RiccatiEngine<W> {
        const { assert!(W >= N, "widening cannot drop states") };
        let mut x = Vector::<W>::zeros();
        let mut p = Matrix::<W>::identity() * appended_variance;
        x.fixed_rows_mut::<N>(0).copy_from(&self.x);
        p.fixed_view_mut::<N, N>(0, 0).copy_from(&self.p);
        RiccatiEngine { x, p, k: self.k }
    }

    fn commit(&mut self, x: Vector<N>, p: Matrix<N>) -> Result<(), EngineError> {
        if !(all_finite(&x) && all_finite(&p)) {
            return Err(EngineError::NonFinite { what: "propagated estimate" });
        }
        self.x = x;
        self.p = p;
        Ok(())
    }

    /// `k ≠ 1`: exact covariance, state by a fourth-order Magnus integrator on a graded grid.
    fn propagate_general_gain(
        &self,
        dt_s: f64,
        dynamics: &Dynamics<N>,
        rate: &Information<N>,
    ) -> (Vector<N>, Matrix<N>) {
        // Fast time scale of the error dynamics at the start: 1 / λmax(k P H) (+ dynamics).
        let stiffness = self.k * spectral_bound(&(self.p * rate.matrix)) + inf_norm(&dynamics.a);
        let tau = if stiffness > 0.0 { 1.0 / stiffness } else { f64::INFINITY };
        let steps = substep_grid(dt_s, tau);
        let mut x = self.x;
        let mut p = self.p;
        let mut t_prev = 0.0;
        // Fourth-order Magnus step on the affine system Ẋ = M(t) X + f(t) (two Gauss points,
        // with P exact at each): Ω = h/2 (G₁ + G₂) + √3/12 h² [G₂, G₁] on the augmented
        // generators G = [[M, f], [0, 0]], exponentiated exactly.
        let gauss_offset = 3.0_f64.sqrt() / 6.0;
        for &t_next in steps.iter() {
            let h = t_next - t_prev;
            let generator = |fraction: f64| {
                let pt = IntervalMap::hold(fraction * h, dynamics, rate).apply_covariance(&p);
                (dynamics.a - pt * rate.matrix * self.k, dynamics.u_bar + pt * rate.vector * self.k)
            };
            let (m1, f1) = generator(0.5 - gauss_offset);
            let (m2, f2) = generator(0.5 + gauss_offset);
            let c = 3.0_f64.sqrt() / 12.0 * h * h;
            let omega = (m1 + m2) * (0.5 * h) + (m2 * m1 - m1 * m2) * c;
            let omega_f = (f1 + f2) * (0.5 * h) + (m2 * f1 - m1 * f2) * c;
            let (phi, psi) = affine_exponential(&omega, &omega_f, 1.0);
            x = phi * x + psi;
            p = IntervalMap::hold(h, dynamics, rate).apply_covariance(&p);
            t_prev = t_next;
        }
        (x, p)
    }
}

/// Upper bound on the spectral radius of `m` (any induced norm bounds it).
fn spectral_bound<const N: usize>(m: &Matrix<N>) -> f64 {
    inf_norm(m)
}

/// Sub-interval end points on `(0, dt]`: steps of `τ / GAIN_SUBSTEPS_PER_TIMESCALE` growing
/// geometrically (the fast scale of the CRE relaxes like `t + τ`).
fn substep_grid(dt_s: f64, tau: f64) -> Vec<f64> {
    let ratio = 1.0 / GAIN_SUBSTEPS_PER_TIMESCALE;
    let mut grid = Vec::new();
    let mut t = 0.0;
    let floor = 0.0;
    while t < dt_s && grid.len() < GAIN_MAX_SUBSTEPS {
        let h = (ratio * (t + tau)).max(floor).min(dt_s - t).max(f64::MIN_POSITIVE);
        t = if dt_s - t - h < 1e-12 * dt_s { dt_s } else { t + h };
        grid.push(t);
    }
    if grid.last() != Some(&dt_s) {
        grid.push(dt_s);
    }
    grid
}

/// `exp(M h)` and `∫₀ʰ exp(M s) ds f` by scaling and squaring of the Taylor series.
fn affine_exponential<const N: usize>(m: &Matrix<N>, f: &Vector<N>, h: f64) -> (Matrix<N>, Vector<N>) {
    let norm = inf_norm(m) * h;
    let mut squarings = 0;
    let mut base = h;
    while norm * (base / h) > BASE_INTERVAL_NORM && squarings < 60 {
        base *= 0.5;
        squarings += 1;
    }
    let mut term = Matrix::<N>::identity();
    let mut phi = Matrix::<N>::identity();
    let mut integral = Matrix::<N>::identity() * base; // ∫ exp(Ms) ds = Σ M^k h^{k+1}/(k+1)!
    let mut term_int = integral;
    for k in 1..MAX_TAYLOR_TERMS {
        term = term * m * (base / k as f64);
        term_int = term_int * m * (base / (k as f64 + 1.0));
        phi += term;
        integral += term_int;
        if term.amax() <= f64::EPSILON * 1e-3 * phi.amax() {
            break;
        }
    }
    for _ in 0..squarings {
        integral = integral + phi * integral;
        phi = phi * phi;
    }
    (phi, integral * f)
}

// Snapshots (`crate::persist`): the estimate, `P` and the gain factor are the whole state.
persist_struct!([const N: usize] RiccatiEngine<N> { x, p, k });
persist_struct!([const N: usize] Information<N> { matrix, vector });
persist_struct!([const N: usize] Dynamics<N> { a, u_bar, v });

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::reference;
    use nalgebra::SMatrix;

    /// Agreement with the adaptive reference (relative to the largest entry of each quantity).
    const REFERENCE_AGREEMENT: f64 = 1e-7;
    /// Agreement of the `k ≠ 1` Magnus scheme with the reference.
    const GENERAL_GAIN_AGREEMENT: f64 = 1e-7;
    const REFERENCE_RTOL: f64 = 1e-11;

    /// Deterministic pseudo-random numbers in [-1, 1) (tests only).
    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// A clock-bias-like problem (N = 5): rows [(c − zᵢ)ᵀ, 1, ȳᵢ] for `l` near-field anchors.
    fn near_field_problem(l: usize, moving: bool, seed: u64) -> (Dynamics<5>, Information<5>) {
        let mut s = seed;
        let mut info = Information::<5>::zero();
        for _ in 0..l {
            let z = nalgebra::Vector3::new(10.0 * lcg(&mut s), 10.0 * lcg(&mut s), 3.0 * lcg(&mut s));
            let y = 5.0 + lcg(&mut s);
            let row = Vector::<5>::new(-z.x, -z.y, -z.z, 1.0, 8.0 + lcg(&mut s));
            info.add_row(&row, y, 1.5);
        }
        let mut dynamics = Dynamics::still(Matrix::<5>::identity() * 1e-3);
        if moving {
            let u = nalgebra::Vector3::new(1.0, -0.5, 0.2);
            for j in 0..3 {
                dynamics.a[(3, j)] = u[j];
                dynamics.u_bar[j] = u[j];
            }
        }
        (dynamics, info)
    }

    fn relative_gap<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
        (a - b).amax() / a.amax().max(b.amax()).max(f64::MIN_POSITIVE)
    }

    fn check_against_reference<const N: usize>(
        x0: Vector<N>,
        p0: Matrix<N>,
        k: f64,
        dt_s: f64,
        dynamics: &Dynamics<N>,
        rate: &Information<N>,
        tolerance: f64,
    ) {
        let mut engine = RiccatiEngine::new(x0, p0, k).unwrap();
        engine.propagate(dt_s, dynamics, rate).unwrap();
        let (x_ref, p_ref) = reference::integrate(&x0, &p0, k, dt_s, dynamics, rate, REFERENCE_RTOL);
        let gx = relative_gap(engine.state(), &x_ref);
        let gp = relative_gap(engine.covariance(), &p_ref);
        assert!(gx < tolerance && gp < tolerance, "dt {dt_s} s, k {k}: state gap {gx:e}, covariance gap {gp:e}");
        assert!(nalgebra::Cholesky::new(*engine.covariance()).is_some(), "P lost positive definiteness");
    }

    /// The closed-form prediction (no information, `A² = 0`) is the Taylor series summed: the
    /// same elements to round-off, still and moving, from a millisecond to a minute; and the
    /// reference integration agrees with what the engine makes of it.
    #[test]
    fn the_closed_form_prediction_is_the_series() {
        for &dt in &[1e-3, 0.1, 1.0, 60.0] {
            for &moving in &[false, true] {
                let (dynamics, _) = near_field_problem(6, moving, 3);
                let none = Information::<5>::zero();
                let closed = IntervalMap::prediction(dt, &dynamics, &none).expect("A² = 0 and no information");
                let series = IntervalMap::taylor(dt, &dynamics, &none);
                for (name, a, b) in [("alpha", closed.alpha, series.alpha), ("beta", closed.beta, series.beta)] {
                    assert!(relative_gap(&a, &b) < 1e-14, "{name}, dt {dt}, moving {moving}: {a} against {b}");
                }
                assert!(relative_gap(&closed.zeta, &series.zeta) < 1e-14);
                assert!(closed.gamma.amax() == 0.0 && closed.eta.amax() == 0.0);
                let x0 = Vector::<5>::new(4.0, 6.0, 12.0, 3.0, -1.0);
                check_against_reference(x0, Matrix::identity() * 100.0, 1.0, dt, &dynamics, &none, 1e-10);
            }
        }
        // Information during the hold, or an `A` that is not nilpotent of order 2: the series.
        let (dynamics, info) = near_field_problem(6, true, 3);
        assert!(IntervalMap::prediction(1.0, &dynamics, &info).is_none());
        let mut rotating = Dynamics::still(Matrix::<5>::identity());
        (rotating.a[(0, 1)], rotating.a[(1, 0)]) = (1.0, -1.0);
        assert!(IntervalMap::prediction(1.0, &rotating, &Information::zero()).is_none());
    }

    #[test]
    fn hold_matches_reference_for_the_papers_stiff_start_at_several_spacings() {
        for &dt in &[1e-3, 1e-2, 0.1, 1.0, 10.0, 60.0] {
            for &moving in &[false, true] {
                let (dynamics, info) = near_field_problem(6, moving, 7);
                let x0 = Vector::<5>::new(4.0, 6.0, 12.0, 3.0, -1.0);
                check_against_reference(x0, Matrix::identity() * 100.0, 1.0, dt, &dynamics, &info, REFERENCE_AGREEMENT);
            }
        }
    }

    #[test]
    fn hold_matches_reference_at_gnss_scale_in_normalised_units() {
        // Lengths in units of L = 1e7 m: P(0) = (1e5 m)² on x and b, information ~1e13 per
        // second as for σ = 1 m ranges at 1 Hz; V = (0.1 m)²/s on x.
        let mut s = 11u64;
        let mut info = Information::<5>::zero();
        for _ in 0..8 {
            let z = nalgebra::Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)).normalize() * 2.66;
            let row = Vector::<5>::new(-z.x, -z.y, -z.z, 1.0, 2.2 + 0.1 * lcg(&mut s));
            let sigma_m = 2.2 * 1e-7; // d σ_ρ in units of L²
            info.add_row(&row, 0.3 * lcg(&mut s), 1.0 / (sigma_m * sigma_m));
        }
        let p0 = Matrix::<5>::from_diagonal(&Vector::<5>::new(1e-4, 1e-4, 1e-4, 1e-2, 1e-4));
        let v = Matrix::<5>::from_diagonal(&Vector::<5>::new(1e-16, 1e-16, 1e-16, 1e-14, 1e-16));
        let dynamics = Dynamics::still(v);
        for &dt in &[1e-3, 1.0, 30.0] {
            check_against_reference(
                Vector::<5>::zeros(),
                p0,
                1.0,
                dt,
                &dynamics,
                &info.scaled(1.0 / dt),
                REFERENCE_AGREEMENT,
            );
        }
    }

    #[test]
    fn general_gain_matches_reference() {
        let (dynamics, info) = near_field_problem(5, true, 3);
        let x0 = Vector::<5>::new(4.0, 6.0, 12.0, 3.0, -1.0);
        for &dt in &[1e-2, 1.0] {
            for &k in &[0.5, 2.0] {
                check_against_reference(
                    x0,
                    Matrix::identity() * 100.0,
                    k,
                    dt,
                    &dynamics,
                    &info,
                    GENERAL_GAIN_AGREEMENT,
                );
            }
        }
    }

    #[test]
    fn two_half_holds_equal_one_hold() {
        let (dynamics, info) = near_field_problem(7, true, 5);
        let x0 = Vector::<5>::new(1.0, 2.0, 3.0, 4.0, 5.0);
        let p0 = Matrix::<5>::identity() * 100.0;
        let mut one = RiccatiEngine::new(x0, p0, 1.0).unwrap();
        one.propagate(2.0, &dynamics, &info).unwrap();
        let mut two = RiccatiEngine::new(x0, p0, 1.0).unwrap();
        two.propagate(1.0, &dynamics, &info).unwrap();
        two.propagate(1.0, &dynamics, &info).unwrap();
        assert!(relative_gap(one.state(), two.state()) < 1e-11);
        assert!(relative_gap(one.covariance(), two.covariance()) < 1e-11);
    }

    /// Rows added on their non-zeros give the dense rows' information bit for bit.
    #[test]
    fn rows_added_on_their_non_zeros_are_the_dense_rows() {
        let mut seed = 7;
        let (mut dense, mut sparse) = (Information::<8>::zero(), Information::<8>::zero());
        for k in 0..40 {
            let at = [0, 1, 2, 4 + k % 4];
            let mut row = Vector::<8>::zeros();
            for i in at {
                row[i] = lcg(&mut seed) - 0.5;
            }
            let (y, q) = (lcg(&mut seed) * 1e7, 1.0 / (0.5 + lcg(&mut seed)));
            dense.add_row(&row, y, q);
            sparse.add_row_at(&row, &at, y, q);
        }
        for (a, b) in
            dense.matrix.iter().chain(dense.vector.iter()).zip(sparse.matrix.iter().chain(sparse.vector.iter()))
        {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn discrete_update_is_the_information_filter() {
        let (_, info) = near_field_problem(6, false, 9);
        let x0 = Vector::<5>::new(1.0, 2.0, 3.0, 4.0, 5.0);
        let p0 = Matrix::<5>::identity() * 100.0;
        let mut engine = RiccatiEngine::new(x0, p0, 1.0).unwrap();
        engine.update(&info).unwrap();
        let y = p0.try_inverse().unwrap() + info.matrix;
        let p = y.try_inverse().unwrap();
        let x = p * (p0.try_inverse().unwrap() * x0 + info.vector);
        assert!(relative_gap(engine.covariance(), &p) < 1e-9);
        assert!(relative_gap(engine.state(), &x) < 1e-9);
    }

    #[test]
    fn rejects_invalid_construction_and_intervals() {
        let x0 = Vector::<2>::zeros();
        assert_eq!(RiccatiEngine::new(x0, Matrix::identity(), 0.4), Err(EngineError::GainTooSmall { k: 0.4 }));
        assert_eq!(
            RiccatiEngine::new(x0, -Matrix::<2>::identity(), 1.0),
            Err(EngineError::InitialCovarianceNotPositiveDefinite)
        );
        let mut e = RiccatiEngine::new(x0, Matrix::identity(), 1.0).unwrap();
        let d = Dynamics::still(Matrix::zeros());
        assert!(matches!(e.propagate(-1.0, &d, &Information::zero()), Err(EngineError::InvalidInterval { .. })));
        assert!(matches!(e.propagate(f64::NAN, &d, &Information::zero()), Err(EngineError::InvalidInterval { .. })));
    }
}
