//! Conditioning of the CRE solution (paper §II.B and appendix "bounds"): the spectrum of `P`,
//! its condition number, and the exponential-rate lower bound that eq. (dV) gives.
//!
//! Eq. (dV) as printed reads `p_m² v_m / p_M`, which is dimensionally inconsistent; from
//! `V̇ ≤ −x̃ᵀ P⁻¹ V P⁻¹ x̃ ≤ −(v_m / p_M) x̃ᵀ P⁻¹ x̃` the bound is `v_m / p_M` (docs/design.md §4).
//! It is loose (2.3e-3 /s against 0.28 /s fitted on the paper's scenario 1) but it is a
//! guarantee, and it tells a user when `P` has grown so large that nothing is guaranteed.

use crate::observer::linalg::Matrix;

/// Spectrum-based conditioning of `P`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conditioning {
    /// Smallest eigenvalue of P.
    pub p_eigen_min: f64,
    /// Largest eigenvalue of P.
    pub p_eigen_max: f64,
    /// `p_eigen_max / p_eigen_min`, at most `1/(N ε)` (P singular to working precision).
    pub p_condition: f64,
    /// `v_m / p_M` (1/s), with `v_m` the smallest eigenvalue of `V`.
    pub rate_bound: f64,
}

/// Eigenvalues of a symmetric matrix by cyclic Jacobi rotations, ascending.
///
/// Jacobi is used rather than a tridiagonal QR because it is accurate to *relative* precision
/// on the graded matrices `P` becomes at GNSS scale (eigenvalues spanning 20 orders of
/// magnitude), where a plain solver returns negative round-off for the small ones.
pub fn symmetric_eigenvalues<const N: usize>(m: &Matrix<N>) -> [f64; N] {
    let all: [usize; N] = std::array::from_fn(|i| i);
    let mut eig = jacobi_diagonal(m, &all);
    eig.sort_by(|x, y| x.total_cmp(y));
    eig
}

/// The Jacobi rotations of [`symmetric_eigenvalues`] on the rows and columns `states` of `m`
/// (ascending), the others left as they are; `m`'s diagonal at the end (the eigenvalues of
/// that block where `states` holds them, unsorted). On a matrix whose other rows and columns
/// are zero this is the whole matrix's computation less its terms in exact zeros, which
/// changes no number: the rotations of a zero row pair are skipped, and a zero entry rotates to
/// zero.
fn jacobi_diagonal<const N: usize>(m: &Matrix<N>, states: &[usize]) -> [f64; N] {
    // The rows and columns `states` of `(m + mᵀ)/2`, packed (`a[q][p]`: row `p`, column `q` of
    // the block), so that the rotations index a small array directly; the arithmetic is the
    // same, term for term, as on the whole matrix.
    let n = states.len();
    let mut a = [[0.0_f64; N]; N];
    for (q, &sq) in states.iter().enumerate() {
        for (p, &sp) in states.iter().enumerate() {
            a[q][p] = (m[(sp, sq)] + m[(sq, sp)]) * 0.5;
        }
    }
    for _sweep in 0..60 {
        let mut off = 0.0;
        for (p, _) in states.iter().enumerate() {
            for column in &a[p + 1..n] {
                off += column[p] * column[p];
            }
        }
        if off == 0.0 || !off.is_finite() {
            break;
        }
        // Indices into the packed block: rows and columns move together.
        #[allow(clippy::needless_range_loop)]
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[q][p];
                if apq == 0.0 {
                    continue;
                }
                let (app, aqq) = (a[p][p], a[q][q]);
                // Skip rotations below relative precision of both diagonals.
                if apq.abs() <= 1e-300 || apq.abs() < f64::EPSILON * 1e-2 * (app.abs() * aqq.abs()).sqrt() {
                    a[q][p] = 0.0;
                    a[p][q] = 0.0;
                    continue;
                }
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                let tau = s / (1.0 + c);
                // Rutishauser's form of the rotation: the pivot pair annihilated exactly, the
                // diagonal moved by `t a_pq`, every other entry of rows (and, mirrored, columns)
                // p and q rotated once as a correction `s (… + τ …)` of its old value.
                let h = t * apq;
                a[p][p] = app - h;
                a[q][q] = aqq + h;
                a[q][p] = 0.0;
                a[p][q] = 0.0;
                for r in (0..n).filter(|r| *r != p && *r != q) {
                    let (g, k) = (a[r][p], a[r][q]);
                    let (rp, rq) = (g - s * (k + g * tau), k + s * (g - k * tau));
                    a[r][p] = rp;
                    a[p][r] = rp;
                    a[r][q] = rq;
                    a[q][r] = rq;
                }
            }
        }
    }
    let mut diagonal: [f64; N] = std::array::from_fn(|i| (m[(i, i)] + m[(i, i)]) * 0.5);
    for (p, &sp) in states.iter().enumerate() {
        diagonal[sp] = a[p][p];
    }
    diagonal
}

/// Conditioning of `p` with process weight `v`.
pub fn conditioning<const N: usize>(p: &Matrix<N>, v: &Matrix<N>) -> Conditioning {
    let ep = symmetric_eigenvalues(p);
    let ev = symmetric_eigenvalues(v);
    spectrum(ep[0], ep[N - 1], ev[0], N)
}

/// The figures from the extreme eigenvalues of `P` and the smallest of `V`, for `n` states.
/// Below `n ε p_M` an eigenvalue is round-off (it may even come out negative): `P` is singular
/// to working precision there, so the smallest eigenvalue is reported as at least 0 and the
/// condition number as at most `1/(n ε)` — a finite number that says "singular", never ∞.
fn spectrum(p_min: f64, p_max: f64, v_min: f64, n: usize) -> Conditioning {
    let floor = p_max * n as f64 * f64::EPSILON;
    Conditioning {
        p_eigen_min: p_min.max(0.0),
        p_eigen_max: p_max,
        p_condition: if p_max > 0.0 { p_max / p_min.max(floor) } else { 1.0 },
        rate_bound: if p_max > 0.0 { v_min.max(0.0) / p_max } else { 0.0 },
    }
}

/// [`conditioning_masked`] for a model that knows the smallest eigenvalue of its `V` on the
/// states in use in closed form (`v_min`, e.g. `ClockBiasObserver::process_weight_eigen_min`):
/// only `P`'s spectrum is computed.
pub fn conditioning_with_v_min<const N: usize>(p: &Matrix<N>, v_min: f64, active: &[bool; N]) -> Conditioning {
    let inactive = active.iter().filter(|a| !**a).count();
    if inactive == 0 || inactive == N {
        let ep = symmetric_eigenvalues(p);
        return spectrum(ep[0], ep[N - 1], v_min, N);
    }
    let (p_min, p_max) = masked_extremes(p, active, inactive);
    spectrum(p_min, p_max, v_min, N - inactive)
}

/// The smallest and largest eigenvalue of `p` on the states where `active` is true (`inactive`
/// of them are not; `0 < inactive < N`), as [`conditioning_masked`] takes them.
fn masked_extremes<const N: usize>(p: &Matrix<N>, active: &[bool; N], inactive: usize) -> (f64, f64) {
    let ep = masked_spectrum(p, active, inactive);
    // The inactive states' eigenvalues are exact zeros, the smallest of a positive semi-definite
    // spectrum: drop that many from the bottom.
    // The active states' eigenvalues sit above them but for round-off, which may put a tiny
    // one below 0: take the smallest after the zeros' count, and the floor does the rest.
    (if ep[0] < 0.0 { ep[0] } else { ep[inactive] }, ep[N - 1])
}

/// The spectrum of `m` with its inactive rows and columns zeroed, ascending: Jacobi on the
/// active block alone (the same numbers, `jacobi_diagonal`), and exact zeros for the rest.
fn masked_spectrum<const N: usize>(m: &Matrix<N>, active: &[bool; N], inactive: usize) -> [f64; N] {
    let mut states = [0; N];
    for (slot, i) in states.iter_mut().zip((0..N).filter(|i| active[*i])) {
        *slot = i;
    }
    let diagonal = jacobi_diagonal(m, &states[..N - inactive]);
    let mut eig: [f64; N] = std::array::from_fn(|i| if active[i] { diagonal[i] } else { 0.0 });
    eig.sort_by(|x, y| x.total_cmp(y));
    eig
}

/// [`conditioning`] of the states where `active` is true: the others' rows and columns are
/// zeroed (their eigenvalues are then exactly 0) and left out of the spectrum.
pub fn conditioning_masked<const N: usize>(p: &Matrix<N>, v: &Matrix<N>, active: &[bool; N]) -> Conditioning {
    let inactive = active.iter().filter(|a| !**a).count();
    if inactive == N {
        return conditioning(p, v);
    }
    let (p_min, p_max) = masked_extremes(p, active, inactive);
    let ev = masked_spectrum(v, active, inactive);
    spectrum(p_min, p_max, ev[inactive], N - inactive)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn jacobi_matches_known_spectra_including_graded_ones() {
        let m = nalgebra::Matrix3::new(2.0, -1.0, 0.0, -1.0, 2.0, -1.0, 0.0, -1.0, 2.0);
        let e = symmetric_eigenvalues(&m);
        let s2 = 2.0_f64.sqrt();
        assert_relative_eq!(e[0], 2.0 - s2, epsilon = 1e-14);
        assert_relative_eq!(e[1], 2.0, epsilon = 1e-14);
        assert_relative_eq!(e[2], 2.0 + s2, epsilon = 1e-14);
        // Graded: a rotation of diag(1e-16, 1, 1e10) keeps its tiny eigenvalue positive.
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.9).into_inner();
        let d = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-16, 1.0, 1e10));
        let e = symmetric_eigenvalues(&(r * d * r.transpose()));
        assert_relative_eq!(e[2], 1e10, max_relative = 1e-12);
        assert_relative_eq!(e[1], 1.0, max_relative = 1e-6);
    }

    /// Rutishauser's rotations against nalgebra's symmetric eigen-solver on random symmetric
    /// matrices of the sizes the models use: the same spectrum to round-off of its largest.
    #[test]
    fn jacobi_matches_a_library_eigen_solver() {
        fn check<const N: usize>(seed: u64) {
            let mut state = seed;
            let mut next = || {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let b = Matrix::<N>::from_fn(|_, _| next());
            let m = b * b.transpose() + Matrix::<N>::identity() * next().abs();
            let ours = symmetric_eigenvalues(&m);
            let dynamic = nalgebra::DMatrix::from_fn(N, N, |i, j| m[(i, j)]);
            let mut theirs: Vec<f64> = dynamic.symmetric_eigenvalues().iter().copied().collect();
            theirs.sort_by(f64::total_cmp);
            let top = theirs[N - 1].abs();
            for (a, b) in ours.iter().zip(&theirs) {
                assert!((a - b).abs() <= 1e-13 * top, "N = {N}, seed {seed}: {ours:?} against {theirs:?}");
            }
        }
        for seed in 0..200 {
            check::<3>(seed);
            check::<5>(seed);
            check::<8>(seed);
        }
    }

    #[test]
    fn rate_bound_is_v_min_over_p_max() {
        let p = nalgebra::Matrix2::new(4.0, 0.0, 0.0, 1.0);
        let v = nalgebra::Matrix2::new(0.5, 0.0, 0.0, 0.2);
        let c = conditioning(&p, &v);
        assert_relative_eq!(c.rate_bound, 0.2 / 4.0);
        assert_relative_eq!(c.p_condition, 4.0);
    }

    mod closed_form_v_min {
        use nalgebra::Vector3;

        use super::*;
        use crate::observer::clock_bias::{InitialEstimate, Parameterisation};
        use crate::observer::epoch::{Epoch, Satellite};
        use crate::observer::tuning::PhysicalTuning;

        /// A static receiver and eight GNSS-like satellites, the first `gps` of them on clock 0 and
        /// the others on clock 1, at epochs `t`.
        fn epoch(t: f64, gps: usize) -> Epoch<3> {
            let receiver = Vector3::new(0.6, 0.3, 0.74).normalize() * 6.371e6;
            let directions = [(0.3, 0.2, 0.93), (-0.6, 0.1, 0.79), (0.1, -0.7, 0.7), (0.8, 0.4, 0.44)];
            let satellites = directions
                .iter()
                .chain(&[(-0.3, -0.5, 0.81), (0.5, -0.2, 0.84), (-0.8, 0.5, 0.33), (0.05, 0.9, 0.43)])
                .enumerate()
                .map(|(i, (x, y, z))| {
                    let position = receiver + Vector3::new(*x, *y, *z).normalize() * 2.2e7;
                    let clock = usize::from(i >= gps);
                    let range = (position - receiver).norm() + 1e4 + 30.0 * clock as f64;
                    Satellite { clock, ..Satellite::new(format!("S{i}"), position, None, range) }
                })
                .collect();
            Epoch { t_s: t, velocity: None, satellites }
        }

        /// The closed-form smallest eigenvalue of the physical `V` is Jacobi's to round-off, on one
        /// clock (every state in use) and on two of five groups (the others not).
        #[test]
        fn the_process_weights_smallest_eigenvalue_is_the_floor() {
            let start =
                InitialEstimate { position: Vector3::new(0.6, 0.3, 0.74).normalize() * 6.371e6, clock_bias_m: 0.0 };
            let mut one = crate::observer::clock_bias::ClockBias3::new(
                start.clone(),
                Parameterisation::Physical(PhysicalTuning::DEFAULT),
            )
            .unwrap();
            let mut several = crate::observer::clock_bias::ClockBiasObserver::<3, 13>::new(
                start,
                Parameterisation::Physical(PhysicalTuning::DEFAULT),
            )
            .unwrap();
            for k in 0..5 {
                one.process(&epoch(k as f64, 8)).unwrap();
                several.process(&epoch(k as f64, 5)).unwrap();
                let v = one.last_process_weight();
                let jacobi = conditioning(one.engine().covariance(), v);
                let closed = one.process_weight_eigen_min().unwrap() / jacobi.p_eigen_max;
                assert!((closed - jacobi.rate_bound).abs() <= 1e-6 * jacobi.rate_bound, "{closed} against {jacobi:?}");
                let active = several.active_states();
                assert_eq!(active.iter().filter(|a| **a).count(), 7);
                let jacobi = conditioning_masked(several.engine().covariance(), several.last_process_weight(), &active);
                let closed = several.process_weight_eigen_min().unwrap() / jacobi.p_eigen_max;
                assert!((closed - jacobi.rate_bound).abs() <= 1e-6 * jacobi.rate_bound, "{closed} against {jacobi:?}");
            }
        }
    }
}
