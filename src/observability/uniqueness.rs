//! The static uniqueness test of the biased-range problem: paper Lemma
//! "proposition", item 1 (motionless body, `ȳᵢ = |x − zᵢ| + b`), and its
//! cross-check through the static observability matrix `M` of the appendix.
//!
//! Owns [`uniqueness`], its [`UniquenessReport`] and the [`Verdict`] vocabulary.
//! Pure math on one geometry: no I/O, no clock, no state.
//!
//! The lemma's condition, "no `w ∈ ℝⁿ` with `d₁(1 + wᵀr₁) = … = d_l(1 + wᵀr_l)`",
//! is linear in `w` once `dᵢrᵢ = x − zᵢ` is used (docs/design.md §3):
//!
//! ```text
//!     (zᵢ − z₁)ᵀ w = dᵢ − d₁,   i = 2..l          (G w = Δd)
//! ```
//!
//! so the observer is guaranteed to converge iff `Δd ∉ range(G)`, and the
//! least-squares residual `‖G w* − Δd‖` is a margin in metres. `w*` is the
//! same vector in both conventions: with `rᵢ = (x − zᵢ)/dᵢ` (the paper's),
//! `dᵢ(1 + w*ᵀrᵢ) = dᵢ − w*ᵀ(zᵢ − x)` is the common value.

use crate::persist::persist_struct;
use faer::Mat;
use nalgebra::SVector;
use std::fmt;

/// Numerical rank threshold of `G`: `σᵢ` counts iff `σᵢ > RANK_TOLERANCE · σ₁`.
///
/// Round-off puts the singular values of an exactly rank-deficient `G` near
/// `1e-16 · σ₁`; the random non-coplanar layouts of this file's tests (rooms
/// and GNSS, where the satellites subtend a few tens of degrees) stay above
/// `4e-3 · σ₁`. `1e-9` sits far from both.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// Threshold on [`UniquenessReport::observability_sigma_min`] under which the
/// `M` cross-check calls a geometry "not unique" (see
/// [`UniquenessReport::criteria_agree`]).
///
/// Degenerate layouts give `σ_min/σ_max` at round-off, `1e-17..1e-12`
/// (measured in this file's tests; the top end is a near-field cone shifted
/// 1000 km from the origin). Generic layouts give `≥ 1.8e-5`, the smallest
/// being GNSS with only five satellites (margins ~1.5 km over 2.5e7 m); rooms
/// give `≥ 1e-4`. `1e-8` keeps three orders of magnitude from both. It is also
/// near where the primary test flips: `σ_min(M)` is of the order of
/// `margin_m / max dᵢ` (about 0.3× on those GNSS cases), and the default
/// margin threshold is `1e-9` of the scale.
pub const OBSERVABILITY_SIGMA_TOLERANCE: f64 = 1e-8;

/// Outcome of the static uniqueness test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verdict {
    /// Fewer than `n + 2` satellites, or some input was not finite, or the
    /// dimension is zero: the lemma does not apply. With `n + 1` satellites
    /// `G w = Δd` always has a solution (`G` is square), so the static problem
    /// is always ambiguous there.
    Insufficient,
    /// `rank(G) = rank(D(α)Zᵀ) < n`: the satellites lie on one plane (3D) or
    /// one line (2D), and the mirror image of `x` gives the same ranges.
    Coplanar,
    /// `Δd ∈ range(G)` to within the tolerance: some `w` satisfies the lemma's
    /// constraints (e.g. all distances equal, or all satellites on one nappe of
    /// a cone with apex at the body: for GNSS, one elevation for all).
    Ambiguous,
    /// `Δd ∉ range(G)`: the lemma guarantees global exponential stability.
    Unique,
}

impl Verdict {
    /// The verdict's wire name.
    pub const fn as_str(self) -> &'static str {
        match self {
            Verdict::Insufficient => "insufficient",
            Verdict::Coplanar => "coplanar",
            Verdict::Ambiguous => "ambiguous",
            Verdict::Unique => "unique",
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How small the margin must be, relative to the scene, to call it zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniquenessTolerance {
    /// The geometry is [`Verdict::Ambiguous`] when
    /// `margin_m ≤ relative · max dᵢ`. A non-finite value makes the verdict
    /// [`Verdict::Insufficient`]; a negative one acts as zero.
    pub relative: f64,
}

impl UniquenessTolerance {
    /// `relative = 1e-9`.
    ///
    /// Why: the margin of an exactly degenerate layout is round-off on
    /// differences of ranges, `~1e-16 · max dᵢ` (about 1e-8 m at GNSS scale,
    /// 1e-15 m in a 10 m room). `1e-9 · max dᵢ` is 2.6 cm at GNSS scale and
    /// 10 nm in a room: seven orders above round-off, and far below real
    /// margins (kilometres for GNSS, decimetres in a room).
    pub const DEFAULT: Self = Self { relative: 1e-9 };
}

/// Everything the static test computed, for diagnostics as well as the verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct UniquenessReport {
    /// The verdict (see [`Verdict`]).
    pub verdict: Verdict,
    /// Number of satellites `l`.
    pub satellites: usize,
    /// Numerical rank of `G` (threshold [`RANK_TOLERANCE`]).
    pub rank: usize,
    /// Singular values of `G`, descending, in metres (`min(l − 1, n)` of them).
    pub singular_values: Vec<f64>,
    /// `w*` (length `n`, dimensionless): the least-squares solution of
    /// `G w = Δd`, minimum-norm when `G` is rank deficient.
    pub minimiser: Vec<f64>,
    /// `‖G w* − Δd‖` in metres: the uniqueness margin. It is referred to the
    /// first satellite, so reordering the satellites may change it by up to a
    /// factor `√l` (the conditioning of the differencing), never its zero-ness.
    pub margin_m: f64,
    /// `σ_min/σ_max` of the scaled static observability matrix `M` (paper,
    /// appendix, eq. (M) with `u = 0`); 0 when `M` has fewer rows than columns.
    pub observability_sigma_min: f64,
    /// The relative tolerance used (see [`UniquenessTolerance`]).
    pub tolerance: f64,
    /// Receiver clocks (satellite systems) the test used: those with two satellites or more.
    pub clock_groups: usize,
    /// Satellites of clock groups seen by that one satellite alone: their range only fixes
    /// their own clock and contributes nothing to the position.
    pub unused_satellites: usize,
}

impl UniquenessReport {
    /// Whether the `M` cross-check agrees with the verdict: "not unique"
    /// (`verdict != Unique`) ⇔ `observability_sigma_min ≤`
    /// [`OBSERVABILITY_SIGMA_TOLERANCE`].
    ///
    /// The two criteria are equivalent in exact arithmetic (paper, proof of
    /// Lemma "proposition": `Mv = 0` with `v₃ ≠ 0` iff `G w = Δd` is solvable,
    /// with `v₃ = 0` iff the satellites are coplanar). They can disagree only on
    /// near-degenerate layouts between the two thresholds, or when the clock
    /// bias is many times the scene (it inflates one entry of `M`).
    pub fn criteria_agree(&self) -> bool {
        let not_unique = self.verdict != Verdict::Unique;
        let m_singular = self.observability_sigma_min <= OBSERVABILITY_SIGMA_TOLERANCE;
        not_unique == m_singular
    }

    /// The report for input the test cannot use: nothing computed, margin and
    /// `σ_min` zero (the values of a geometry that is not unique, so that
    /// [`Self::criteria_agree`] holds).
    fn insufficient(satellites: usize, tolerance: f64) -> Self {
        Self {
            verdict: Verdict::Insufficient,
            satellites,
            rank: 0,
            singular_values: Vec::new(),
            minimiser: Vec::new(),
            margin_m: 0.0,
            observability_sigma_min: 0.0,
            tolerance,
            clock_groups: 0,
            unused_satellites: 0,
        }
    }
}

/// The static uniqueness test of paper Lemma "proposition", item 1, for a body
/// at `position` (the truth, or in a live session the estimate `x̂`), ranged
/// from `satellites` with a common `clock_bias_m`.
///
/// Verdicts, in order: [`Verdict::Insufficient`] if any input (or the
/// tolerance) is non-finite, `zᵢ − x` overflows `f64`, `D = 0`, or
/// `l < n + 2`; [`Verdict::Coplanar`] if
/// `rank(G) < n`; [`Verdict::Ambiguous`] if
/// `margin_m ≤ tolerance.relative · max dᵢ`; otherwise [`Verdict::Unique`].
/// For `2 ≤ l < n + 2` with finite input the numbers are still computed.
///
/// All lengths are taken relative to `position` before anything else, so the
/// test is translation invariant and free of cancellation at GNSS scale
/// (`|zᵢ| ≈ 2.66e7 m`). `clock_bias_m` enters only the `M` cross-check: the
/// lemma's condition does not depend on `b`. Never panics.
pub fn uniqueness<const D: usize>(
    position: &SVector<f64, D>,
    satellites: &[SVector<f64, D>],
    clock_bias_m: f64,
    tolerance: UniquenessTolerance,
) -> UniquenessReport {
    let l = satellites.len();
    let finite = position.iter().all(|v| v.is_finite())
        && satellites.iter().flatten().all(|v| v.is_finite())
        && clock_bias_m.is_finite()
        && tolerance.relative.is_finite();
    if !finite || D == 0 || l < 2 {
        return UniquenessReport::insufficient(l, tolerance.relative);
    }
    let relative_tolerance = tolerance.relative.max(0.0);

    let Some(Scene { p, d, scale, unit_m }) = Scene::of(position, satellites) else {
        // zᵢ − x overflowed: the scene does not fit in f64.
        return UniquenessReport::insufficient(l, tolerance.relative);
    };

    // G has rows (zᵢ − z₁)ᵀ = (pᵢ − p₁)ᵀ, Δd = dᵢ − d₁, i = 2..l (in units).
    let g = Mat::<f64>::from_fn(l - 1, D, |i, j| p[i + 1][j] - p[0][j]);
    let delta_d: Vec<f64> = d[1..].iter().map(|di| di - d[0]).collect();

    let Ok(svd) = g.thin_svd() else {
        // Unreachable for finite input in practice; report rather than panic.
        return UniquenessReport::insufficient(l, tolerance.relative);
    };
    let sigma = svd.S().column_vector();
    let sigma_max = sigma.iter().copied().next().unwrap_or(0.0);
    let rank = sigma.iter().filter(|&&s| sigma_max > 0.0 && s > RANK_TOLERANCE * sigma_max).count();

    // Minimum-norm least squares on the numerical range of G:
    // w* = Σ_{j<rank} vⱼ (uⱼᵀ Δd) / σⱼ.
    let (u, v) = (svd.U(), svd.V());
    let mut w = vec![0.0; D];
    for j in 0..rank {
        let coefficient = (0..l - 1).map(|i| u[(i, j)] * delta_d[i]).sum::<f64>() / sigma[j];
        for (k, wk) in w.iter_mut().enumerate() {
            *wk += coefficient * v[(k, j)];
        }
    }
    // The residual is formed directly rather than from U, so that it measures
    // what the lemma asks (does this w satisfy the constraints) in metres.
    let margin = (0..l - 1)
        .map(|i| {
            let gw: f64 = (0..D).map(|k| g[(i, k)] * w[k]).sum();
            (gw - delta_d[i]).powi(2)
        })
        .sum::<f64>()
        .sqrt();

    let verdict = if l < D + 2 {
        Verdict::Insufficient
    } else if rank < D {
        Verdict::Coplanar
    } else if margin <= relative_tolerance * scale {
        Verdict::Ambiguous
    } else {
        Verdict::Unique
    };

    UniquenessReport {
        verdict,
        satellites: l,
        rank,
        singular_values: sigma.iter().map(|s| s * unit_m).collect(),
        minimiser: w,
        margin_m: margin * unit_m,
        observability_sigma_min: observability_sigma_ratio(&p, &d, clock_bias_m / unit_m, scale),
        tolerance: tolerance.relative,
        clock_groups: 1,
        unused_satellites: 0,
    }
}

/// The static uniqueness test with several receiver clocks: satellite `i`'s range is biased by
/// clock `clocks[i]`. Each clock cancels within its own group, so the lemma's linear system
/// becomes `(zᵢ − z_{f(g)})ᵀ w = dᵢ − d_{f(g)}` over every group `g` (its first satellite
/// `f(g)`), and `Δd ∉ range(G)` is again the condition. A group of one satellite gives no row:
/// its range only fixes its clock ([`UniquenessReport::unused_satellites`]). The `M`
/// cross-check becomes the static output matrix of the grouped embedding: per group a row
/// `[0, 1 at s_g, mean ȳ at b_g]` and its satellites' rows centred on the group's means
/// `[(p̄_g − pᵢ)ᵀ, (dᵢ − d̄_g) at b_g]` (lengths divided by the scene), whose smallest singular
/// value vanishes exactly when the position is not determined. One clock: [`uniqueness`].
pub fn uniqueness_with_clocks<const D: usize>(
    position: &SVector<f64, D>,
    satellites: &[SVector<f64, D>],
    clocks: &[usize],
    clock_bias_m: f64,
    tolerance: UniquenessTolerance,
) -> UniquenessReport {
    let first_clock = clocks.first().copied().unwrap_or(0);
    if clocks.len() != satellites.len() || clocks.iter().all(|c| *c == first_clock) {
        return uniqueness(position, satellites, clock_bias_m, tolerance);
    }
    let l = satellites.len();
    let finite = position.iter().all(|v| v.is_finite())
        && satellites.iter().flatten().all(|v| v.is_finite())
        && clock_bias_m.is_finite()
        && tolerance.relative.is_finite();
    if !finite || D == 0 {
        return UniquenessReport::insufficient(l, tolerance.relative);
    }
    let Some(Scene { p, d, scale, unit_m }) = Scene::of(position, satellites) else {
        // zᵢ − x overflowed: the scene does not fit in f64.
        return UniquenessReport::insufficient(l, tolerance.relative);
    };
    // The groups with two satellites or more, each with its members.
    let mut labels: Vec<usize> = clocks.to_vec();
    labels.sort_unstable();
    labels.dedup();
    let groups: Vec<Vec<usize>> =
        labels.iter().map(|g| (0..l).filter(|i| clocks[*i] == *g).collect::<Vec<_>>()).collect();
    let unused_satellites = groups.iter().filter(|m| m.len() == 1).count();
    let used: Vec<&Vec<usize>> = groups.iter().filter(|m| m.len() >= 2).collect();
    let rows: Vec<(usize, usize)> = used.iter().flat_map(|m| m[1..].iter().map(move |&i| (i, m[0]))).collect();
    let mut report = UniquenessReport::insufficient(l, tolerance.relative);
    report.clock_groups = used.len();
    report.unused_satellites = unused_satellites;
    if rows.is_empty() {
        return report;
    }
    let g = Mat::<f64>::from_fn(rows.len(), D, |r, j| p[rows[r].0][j] - p[rows[r].1][j]);
    let delta_d: Vec<f64> = rows.iter().map(|&(i, f)| d[i] - d[f]).collect();
    let Ok(svd) = g.thin_svd() else { return report };
    let sigma = svd.S().column_vector();
    let sigma_max = sigma.iter().copied().next().unwrap_or(0.0);
    let rank = sigma.iter().filter(|&&s| sigma_max > 0.0 && s > RANK_TOLERANCE * sigma_max).count();
    let (u, v) = (svd.U(), svd.V());
    let mut w = vec![0.0; D];
    for j in 0..rank {
        let coefficient = (0..rows.len()).map(|i| u[(i, j)] * delta_d[i]).sum::<f64>() / sigma[j];
        for (k, wk) in w.iter_mut().enumerate() {
            *wk += coefficient * v[(k, j)];
        }
    }
    let margin = (0..rows.len())
        .map(|i| ((0..D).map(|k| g[(i, k)] * w[k]).sum::<f64>() - delta_d[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    // The lemma needs one more difference than unknowns, as with one clock (l ≥ n + 2).
    let verdict = if rows.len() < D + 1 {
        Verdict::Insufficient
    } else if rank < D {
        Verdict::Coplanar
    } else if margin <= tolerance.relative.max(0.0) * scale {
        Verdict::Ambiguous
    } else {
        Verdict::Unique
    };
    // The grouped embedding's static output matrix, lengths over the scene.
    let length = if scale > 0.0 { scale } else { 1.0 };
    let members: usize = used.iter().map(|m| m.len()).sum();
    let columns = D + 2 * used.len();
    let bias = clock_bias_m / unit_m;
    let mut m = Mat::<f64>::zeros(members + used.len(), columns);
    let mut row = 0;
    for (k, group) in used.iter().enumerate() {
        let n = group.len() as f64;
        let p_mean: SVector<f64, D> = group.iter().map(|&i| p[i]).sum::<SVector<f64, D>>() / n;
        let d_mean = group.iter().map(|&i| d[i]).sum::<f64>() / n;
        m[(row, D + 2 * k)] = 1.0;
        m[(row, D + 2 * k + 1)] = (d_mean + bias) / length;
        row += 1;
        for &i in group.iter() {
            for j in 0..D {
                m[(row, j)] = (p_mean[j] - p[i][j]) / length;
            }
            m[(row, D + 2 * k + 1)] = (d[i] - d_mean) / length;
            row += 1;
        }
    }
    let observability_sigma_min = if members + used.len() < columns {
        0.0
    } else {
        match m.singular_values() {
            Ok(s) => match (s.first(), s.last()) {
                (Some(&max), Some(&min)) if max > 0.0 && min.is_finite() => min / max,
                _ => 0.0,
            },
            Err(_) => 0.0,
        }
    };
    UniquenessReport {
        verdict,
        satellites: l,
        rank,
        singular_values: sigma.iter().map(|s| s * unit_m).collect(),
        minimiser: w,
        margin_m: margin * unit_m,
        observability_sigma_min,
        tolerance: tolerance.relative,
        clock_groups: used.len(),
        unused_satellites,
    }
}

/// `σ_min/σ_max` of the paper's static observability matrix (appendix, eq. (M)
/// with `u = 0`, the zero `u` row dropped), for uniform weights `α = ξ/l`:
///
/// ```text
///     M = [ 0_{1×n}    1         αᵀȳ    ]      D(α) = ξαᵀ − I,  ȳᵢ = dᵢ + b
///         [ D(α)Zᵀ   0_{l×1}  −D(α)ȳ   ]
/// ```
///
/// `p`, `d`, `clock_bias` and `scale` are in the caller's working unit; all
/// lengths are divided by `scale = max dᵢ` so the three column blocks are
/// comparable. `Zᵀ` is taken relative to `x` (row `i` of `D(α)Zᵀ` is
/// `(p̄ − pᵢ)ᵀ`, translation invariant anyway). `−D(α)ȳ = ȳ − ξ αᵀȳ = d − ξ d̄`
/// is formed from the distances so `b` cancels exactly there, as in theory.
/// A bias so large that `αᵀȳ / scale` overflows gives 0.
fn observability_sigma_ratio<const D: usize>(p: &[SVector<f64, D>], d: &[f64], clock_bias: f64, scale: f64) -> f64 {
    let l = p.len();
    if l + 1 < D + 2 {
        // More unknowns than rows: M has a null space whatever the geometry.
        return 0.0;
    }
    // All satellites at the body: nothing to scale by, and rank(G) = 0 already.
    let length = if scale > 0.0 { scale } else { 1.0 };
    let weight = 1.0 / l as f64;
    let p_mean: SVector<f64, D> = p.iter().sum::<SVector<f64, D>>() * weight;
    let d_mean = d.iter().sum::<f64>() * weight;
    let mean_range = (d_mean + clock_bias) / length;
    if !mean_range.is_finite() {
        return 0.0;
    }

    let m = Mat::<f64>::from_fn(l + 1, D + 2, |row, col| match (row, col) {
        (0, c) if c < D => 0.0,
        (0, c) if c == D => 1.0,
        (0, _) => mean_range,
        (r, c) if c < D => (p_mean[c] - p[r - 1][c]) / length,
        (_, c) if c == D => 0.0,
        (r, _) => (d[r - 1] - d_mean) / length,
    });
    match m.singular_values() {
        Ok(s) => match (s.first(), s.last()) {
            (Some(&max), Some(&min)) if max > 0.0 => min / max,
            _ => 0.0,
        },
        Err(_) => 0.0,
    }
}

/// The satellites as seen from the position, in a power-of-two unit near the scene's size.
struct Scene<const D: usize> {
    /// `pᵢ = (zᵢ − x)/unit`: every later quantity is a difference of these, so the absolute
    /// position of the scene never meets round-off.
    p: Vec<SVector<f64, D>>,
    /// `|pᵢ|`.
    d: Vec<f64>,
    /// `max |pᵢ|`.
    scale: f64,
    /// The unit (m): a power of two, so the scaling is exact (only the exponent changes), and
    /// it keeps squares in `norm()` from overflowing or underflowing for any finite input.
    unit_m: f64,
}

impl<const D: usize> Scene<D> {
    /// `None` when `zᵢ − x` overflows: the scene does not fit in f64.
    fn of(position: &SVector<f64, D>, satellites: &[SVector<f64, D>]) -> Option<Self> {
        let p_m: Vec<SVector<f64, D>> = satellites.iter().map(|z| z - position).collect();
        let max_abs_m = p_m.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
        if !max_abs_m.is_finite() {
            return None;
        }
        let unit_m =
            if max_abs_m > 0.0 { 2.0_f64.powi(max_abs_m.log2().floor().clamp(-1022.0, 1023.0) as i32) } else { 1.0 };
        let p: Vec<SVector<f64, D>> = p_m.iter().map(|pi| pi / unit_m).collect();
        let d: Vec<f64> = p.iter().map(|pi| pi.norm()).collect();
        let scale = d.iter().copied().fold(0.0, f64::max);
        Some(Self { p, d, scale, unit_m })
    }
}

// Snapshots (`crate::persist`).
persist_struct!([] UniquenessTolerance { relative });

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    /// Tolerance on `w*` where an exact solution is known (dimensionless).
    /// Round-off on `w*` is `~1e-16 · max dᵢ / σ_min(G)`, at most ~1e-13 here.
    const MINIMISER_TOL: f64 = 1e-9;
    /// Relative tolerance on the margin under translation of the whole scene.
    const TRANSLATION_TOL_REL: f64 = 1e-9;
    /// Lower bound on `observability_sigma_min` over the generic layouts,
    /// two orders above [`OBSERVABILITY_SIGMA_TOLERANCE`].
    const GENERIC_SIGMA_MIN: f64 = 1e-6;
    /// Mean Earth radius used for the receiver, metres.
    const EARTH_RADIUS_M: f64 = 6_371_000.0;
    /// GPS orbit radius, metres.
    const GPS_ORBIT_RADIUS_M: f64 = 26_559_700.0;

    /// xorshift64*: deterministic, dependency-free randomness for layouts.
    struct Rng(u64);

    impl Rng {
        fn new(seed: u64) -> Self {
            Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        /// Uniform in [0, 1).
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let bits = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
            bits as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }
        /// Uniform on the unit sphere (rejection from the cube).
        fn unit<const D: usize>(&mut self) -> SVector<f64, D> {
            loop {
                let v = SVector::<f64, D>::from_fn(|_, _| self.range(-1.0, 1.0));
                let n = v.norm();
                if n > 0.1 && n <= 1.0 {
                    return v / n;
                }
            }
        }
    }

    /// Runs the test with the default tolerance, checks the verdict and the `M`
    /// cross-check, and hands the report back for case-specific checks.
    fn check<const D: usize>(
        case: &str,
        position: &SVector<f64, D>,
        satellites: &[SVector<f64, D>],
        clock_bias_m: f64,
        expected: Verdict,
    ) -> UniquenessReport {
        let report = uniqueness(position, satellites, clock_bias_m, UniquenessTolerance::DEFAULT);
        assert_eq!(report.verdict, expected, "{case}: {report:?}");
        assert!(report.criteria_agree(), "{case}: M disagrees: {report:?}");
        assert_eq!(report.satellites, satellites.len(), "{case}");
        report
    }

    fn assert_minimiser<const D: usize>(case: &str, report: &UniquenessReport, w: SVector<f64, D>) {
        assert_eq!(report.minimiser.len(), D, "{case}");
        let error = SVector::<f64, D>::from_iterator(report.minimiser.iter().copied()) - w;
        assert!(
            error.norm() <= MINIMISER_TOL * w.norm().max(1.0),
            "{case}: w* = {:?}, expected {w:?}",
            report.minimiser
        );
    }

    /// A random unit vector perpendicular to the unit vector `axis`.
    fn perpendicular_unit(rng: &mut Rng, axis: &Vector3<f64>) -> Vector3<f64> {
        loop {
            let r = rng.unit::<3>();
            let e = r - axis * axis.dot(&r);
            if e.norm() > 0.1 {
                return e.normalize();
            }
        }
    }

    /// Satellites on one nappe of the cone with apex `x`, unit axis `mu`
    /// (pointing from `x` into the nappe) and half-angle `theta`, at ranges
    /// drawn from `ranges_m`.
    fn cone_3d(
        rng: &mut Rng,
        x: &Vector3<f64>,
        mu: &Vector3<f64>,
        theta: f64,
        ranges_m: (f64, f64),
        l: usize,
    ) -> Vec<Vector3<f64>> {
        (0..l)
            .map(|_| {
                let e = perpendicular_unit(rng, mu);
                let rho = rng.range(ranges_m.0, ranges_m.1);
                x + rho * (theta.cos() * mu + theta.sin() * e)
            })
            .collect()
    }

    /// A receiver on the sphere of radius 6 371 km and `l` satellites at
    /// radius 26 559.7 km, each above `min_elevation_deg` (geocentric up).
    fn gnss_layout(rng: &mut Rng, l: usize, min_elevation_deg: f64) -> (Vector3<f64>, Vec<Vector3<f64>>) {
        let up = rng.unit::<3>();
        let x = EARTH_RADIUS_M * up;
        let mut satellites = Vec::with_capacity(l);
        while satellites.len() < l {
            let z = GPS_ORBIT_RADIUS_M * rng.unit::<3>();
            let los = (z - x).normalize();
            if los.dot(&up).asin().to_degrees() > min_elevation_deg {
                satellites.push(z);
            }
        }
        (x, satellites)
    }

    /// (a) All satellites at one distance from x: w = 0 solves the constraints.
    #[test]
    fn equal_distances_are_ambiguous_with_zero_minimiser() {
        let mut rng = Rng::new(1);
        for (radius_m, l) in [(5.0, 5), (5.0, 8), (2.0e7, 6)] {
            let x = Vector3::new(rng.range(0.0, 10.0), rng.range(0.0, 10.0), 1.5);
            let sats: Vec<_> = (0..l).map(|_| x + radius_m * rng.unit::<3>()).collect();
            let case = format!("sphere 3D r={radius_m} l={l}");
            let report = check(&case, &x, &sats, 12.0, Verdict::Ambiguous);
            assert_minimiser(&case, &report, Vector3::zeros());
        }
        for l in [4, 7] {
            let x = Vector2::new(3.0, 4.0);
            let sats: Vec<_> = (0..l).map(|_| x + 6.0 * rng.unit::<2>()).collect();
            let case = format!("circle 2D l={l}");
            let report = check(&case, &x, &sats, -3.0, Verdict::Ambiguous);
            assert_minimiser(&case, &report, Vector2::zeros());
        }
    }

    /// (b) One nappe of a circular cone with apex x: ambiguous, and the
    /// solution is w = μ/cos θ with μ the axis pointing from x towards the
    /// satellites (so μᵀrᵢ = −cos θ for rᵢ = (x − zᵢ)/dᵢ), not the paper's
    /// μ/sin θ. The lemma's common value dᵢ(1 + wᵀrᵢ) is then exactly 0.
    #[test]
    fn cone_is_ambiguous_with_minimiser_axis_over_cos_theta() {
        let mut rng = Rng::new(2);
        for theta_deg in [10.0_f64, 30.0, 60.0, 80.0] {
            let theta = theta_deg.to_radians();
            let x = Vector3::new(rng.range(0.0, 10.0), rng.range(0.0, 10.0), 1.0);
            let mu = rng.unit::<3>();
            let sats = cone_3d(&mut rng, &x, &mu, theta, (2.0, 10.0), 7);
            let case = format!("cone 3D θ={theta_deg}°");
            let report = check(&case, &x, &sats, 0.5, Verdict::Ambiguous);
            let w = mu / theta.cos();
            assert_minimiser(&case, &report, w);
            // The paper's own form of the constraint, in its convention for r.
            for z in &sats {
                let d = (x - z).norm();
                let r = (x - z) / d;
                assert!((d * (1.0 + w.dot(&r))).abs() <= MINIMISER_TOL * d, "{case}");
            }
        }
        // 2D: the "conic sector" is two rays at ±θ from the axis.
        let x = Vector2::new(1.0, 2.0);
        let theta = 35.0_f64.to_radians();
        let mu = Vector2::new(0.6, 0.8);
        let e = Vector2::new(-mu.y, mu.x);
        let sats: Vec<_> = [(3.0, 1.0), (7.0, 1.0), (4.0, -1.0), (9.0, -1.0), (5.5, 1.0)]
            .iter()
            .map(|&(rho, side)| x + rho * (theta.cos() * mu + side * theta.sin() * e))
            .collect();
        let report = check("cone 2D", &x, &sats, 0.0, Verdict::Ambiguous);
        assert_minimiser("cone 2D", &report, mu / theta.cos());
    }

    /// A cone layout with one satellite moved off the cone becomes unique, and
    /// the margin is of the order of the displacement.
    #[test]
    fn perturbed_cone_is_unique() {
        let mut rng = Rng::new(3);
        let x = Vector3::new(2.0, 3.0, 1.0);
        let mu = Vector3::z();
        let mut sats = cone_3d(&mut rng, &x, &mu, 0.7, (3.0, 9.0), 6);
        sats[2].z += 0.05;
        let report = check("perturbed cone", &x, &sats, 0.0, Verdict::Unique);
        assert!(report.margin_m > 1e-3 && report.margin_m < 0.1, "{report:?}");
    }

    /// (c) Coplanar (3D) and collinear (2D) satellites.
    #[test]
    fn coplanar_layouts() {
        let mut rng = Rng::new(4);
        let x = Vector3::new(1.0, 2.0, 1.2);
        let plane: Vec<_> = (0..6).map(|_| Vector3::new(rng.range(0.0, 10.0), rng.range(0.0, 10.0), 3.0)).collect();
        check("ceiling anchors", &x, &plane, 0.0, Verdict::Coplanar);
        // A tilted plane at GNSS scale.
        let (xg, _) = gnss_layout(&mut rng, 1, 10.0);
        let normal = rng.unit::<3>();
        let tilted: Vec<_> = (0..7)
            .map(|_| {
                let r = rng.unit::<3>();
                xg + 2.0e7 * (normal * 0.3 + (r - normal * normal.dot(&r)))
            })
            .collect();
        check("GNSS tilted plane", &xg, &tilted, 1.0e5, Verdict::Coplanar);
        let line: Vec<_> = (0..5).map(|i| Vector2::new(f64::from(i), 2.0 * f64::from(i) + 1.0)).collect();
        check("collinear 2D", &Vector2::new(3.0, 0.0), &line, 0.0, Verdict::Coplanar);
        // Every satellite at the body: G = 0.
        let x2 = Vector2::new(1.0, 1.0);
        check("all at body", &x2, &[x2; 4], 0.0, Verdict::Coplanar);
    }

    /// (d) l = n + 1 (and fewer), and non-finite input.
    #[test]
    fn insufficient_inputs() {
        let mut rng = Rng::new(5);
        let x = Vector3::new(1.0, 1.0, 1.0);
        let sats: Vec<_> = (0..4).map(|_| x + rng.range(1.0, 9.0) * rng.unit::<3>()).collect();
        let report = check("l = n+1 (3D)", &x, &sats, 0.0, Verdict::Insufficient);
        // G is square and regular: Δd is always in its range.
        assert_eq!(report.rank, 3);
        assert!(report.margin_m <= 1e-12, "{report:?}");
        let x2 = Vector2::new(0.5, 0.5);
        let sats2 = [Vector2::new(0.0, 4.0), Vector2::new(5.0, 0.0), Vector2::new(3.0, 3.0)];
        check("l = n+1 (2D)", &x2, &sats2, 0.0, Verdict::Insufficient);
        for l in 0..3 {
            check("few", &x, &sats[..l], 0.0, Verdict::Insufficient);
        }
        let mut bad = sats.clone();
        bad.push(Vector3::new(f64::NAN, 0.0, 0.0));
        check("NaN satellite", &x, &bad, 0.0, Verdict::Insufficient);
        let good: Vec<_> = (0..6).map(|_| x + rng.range(1.0, 9.0) * rng.unit::<3>()).collect();
        check("infinite bias", &x, &good, f64::INFINITY, Verdict::Insufficient);
        check("NaN position", &Vector3::new(0.0, f64::NAN, 0.0), &good, 0.0, Verdict::Insufficient);
        let nan_tolerance = UniquenessTolerance { relative: f64::NAN };
        let report = uniqueness(&x, &good, 0.0, nan_tolerance);
        assert_eq!(report.verdict, Verdict::Insufficient);
    }

    /// Finite but extreme scales: the power-of-two working unit makes the
    /// verdict independent of the unit of length, and overflow is reported.
    #[test]
    fn extreme_scales() {
        let mut rng = Rng::new(9);
        let x = Vector3::from_fn(|_, _| rng.range(0.0, 10.0));
        let room: Vec<_> = (0..6).map(|_| Vector3::from_fn(|_, _| rng.range(0.0, 10.0))).collect();
        let base = check("room", &x, &room, 1.0, Verdict::Unique);
        for factor in [1e-200, 1e200] {
            let scaled: Vec<_> = room.iter().map(|z| z * factor).collect();
            let case = format!("room × {factor:e}");
            let report = check(&case, &(x * factor), &scaled, factor, Verdict::Unique);
            let relative = (report.margin_m / factor - base.margin_m).abs() / base.margin_m;
            assert!(relative <= TRANSLATION_TOL_REL, "{case}: {relative:e}");
        }
        // zᵢ − x itself overflows.
        let far = Vector3::new(-1.0e308, 0.0, 0.0);
        let sats: Vec<_> = room.iter().map(|z| Vector3::new(1.5e308, z.y, z.z)).collect();
        check("overflowing differences", &far, &sats, 0.0, Verdict::Insufficient);
        let sphere: Vec<_> = (0..6).map(|_| x + 3.0 * rng.unit::<3>()).collect();
        check("huge bias", &x, &sphere, 1e300, Verdict::Ambiguous);
    }

    /// (e) Random generic layouts: 2D and 3D rooms, GNSS scale.
    #[test]
    fn generic_layouts_are_unique() {
        let mut rng = Rng::new(6);
        let mut smallest_sigma = f64::INFINITY;
        for trial in 0..50 {
            let l = 5 + trial % 6;
            let x3 = Vector3::from_fn(|_, _| rng.range(0.0, 10.0));
            let room3: Vec<_> = (0..l).map(|_| Vector3::from_fn(|_, _| rng.range(0.0, 10.0))).collect();
            let r = check(&format!("room 3D #{trial}"), &x3, &room3, 3.0, Verdict::Unique);
            smallest_sigma = smallest_sigma.min(r.observability_sigma_min);

            let x2 = Vector2::from_fn(|_, _| rng.range(0.0, 10.0));
            let room2: Vec<_> = (0..l - 1).map(|_| Vector2::from_fn(|_, _| rng.range(0.0, 10.0))).collect();
            let r = check(&format!("room 2D #{trial}"), &x2, &room2, -1.0, Verdict::Unique);
            smallest_sigma = smallest_sigma.min(r.observability_sigma_min);

            let (xg, sats) = gnss_layout(&mut rng, l, 10.0);
            let bias_m = rng.range(-3.0e5, 3.0e5);
            let r = check(&format!("GNSS #{trial}"), &xg, &sats, bias_m, Verdict::Unique);
            // Real GNSS margins are kilometres, far above the 2.6 cm threshold.
            assert!(r.margin_m > 100.0, "GNSS #{trial}: {r:?}");
            smallest_sigma = smallest_sigma.min(r.observability_sigma_min);
        }
        // Measured minimum over these trials: 1.8e-5 (GNSS, l = 5).
        assert!(smallest_sigma >= GENERIC_SIGMA_MIN, "{smallest_sigma}");
    }

    /// (f) Translating the whole scene changes neither verdict nor margin.
    #[test]
    fn translation_invariance() {
        let mut rng = Rng::new(7);
        let shift = Vector3::new(1.0e6, -3.0e5, 7.0e5);
        let x = Vector3::from_fn(|_, _| rng.range(0.0, 10.0));
        let room: Vec<_> = (0..7).map(|_| Vector3::from_fn(|_, _| rng.range(0.0, 10.0))).collect();
        let (xg, gnss) = gnss_layout(&mut rng, 8, 10.0);
        let cone = cone_3d(&mut rng, &x, &Vector3::z(), 0.4, (2.0, 8.0), 6);
        let gnss_shift = Vector3::new(2.0e7, 1.0e7, -3.0e7);
        for (case, x, sats, shift, expected) in [
            ("room", x, room, shift, Verdict::Unique),
            ("GNSS", xg, gnss, gnss_shift, Verdict::Unique),
            ("cone", x, cone, shift, Verdict::Ambiguous),
        ] {
            let base = check(case, &x, &sats, 1.0, expected);
            let moved: Vec<_> = sats.iter().map(|z| z + shift).collect();
            let other = check(case, &(x + shift), &moved, 1.0, expected);
            if expected == Verdict::Unique {
                let relative = (base.margin_m - other.margin_m).abs() / base.margin_m;
                assert!(relative <= TRANSLATION_TOL_REL, "{case}: {relative:e}");
            }
            for (a, b) in base.minimiser.iter().zip(&other.minimiser) {
                assert!((a - b).abs() <= MINIMISER_TOL, "{case}");
            }
        }
    }

    /// (h) GPS-like: every satellite at one elevation ε seen from a receiver
    /// on the Earth. That is a cone with vertical (geocentric) axis and
    /// half-angle 90° − ε, so w = up/sin ε: the paper's μ/sin θ with θ read
    /// as the elevation.
    #[test]
    fn one_elevation_is_ambiguous() {
        let mut rng = Rng::new(8);
        for elevation_deg in [15.0_f64, 35.0, 60.0] {
            let elevation = elevation_deg.to_radians();
            let up = rng.unit::<3>();
            let x = EARTH_RADIUS_M * up;
            // Orbit radii spread over ±500 km as real eccentricities do: with
            // one radius the satellites would lie on a circle (coplanar).
            let sats: Vec<_> = (0..7)
                .map(|_| {
                    let e = perpendicular_unit(&mut rng, &up);
                    let los = elevation.sin() * up + elevation.cos() * e;
                    let radius_m = GPS_ORBIT_RADIUS_M + rng.range(-5.0e5, 5.0e5);
                    let xl = x.dot(&los);
                    let rho = -xl + (xl * xl - x.norm_squared() + radius_m * radius_m).sqrt();
                    x + rho * los
                })
                .collect();
            let case = format!("GPS one elevation {elevation_deg}°");
            let report = check(&case, &x, &sats, 2.0e5, Verdict::Ambiguous);
            assert_minimiser(&case, &report, up / elevation.sin());

            // The physically "perfect" version, one orbit radius, is a circle.
            let circle: Vec<_> = sats
                .iter()
                .map(|z| {
                    let los = (z - x).normalize();
                    let xl = x.dot(&los);
                    let r = GPS_ORBIT_RADIUS_M;
                    x + (-xl + (xl * xl - x.norm_squared() + r * r).sqrt()) * los
                })
                .collect();
            check(&format!("{case}, one radius"), &x, &circle, 0.0, Verdict::Coplanar);
        }
    }

    /// The verdict names are the wire names.
    #[test]
    fn verdict_names() {
        for (verdict, name) in [
            (Verdict::Insufficient, "insufficient"),
            (Verdict::Coplanar, "coplanar"),
            (Verdict::Ambiguous, "ambiguous"),
            (Verdict::Unique, "unique"),
        ] {
            assert_eq!(verdict.as_str(), name);
            assert_eq!(verdict.to_string(), name);
        }
    }
}
