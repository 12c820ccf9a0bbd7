//! Small fixed-size linear-algebra helpers the engine needs and nalgebra does not offer:
//! a square-root factor of a symmetric positive *semi*-definite matrix, symmetrisation, and a
//! Cholesky inverse whose sums run in one fixed order whatever the size.
//!
//! Everything here is allocation-free and works on `SMatrix<f64, N, N>`.

use nalgebra::{SMatrix, SVector};

/// Square N×N matrix of `f64`.
pub type Matrix<const N: usize> = SMatrix<f64, N, N>;
/// Column N-vector of `f64`.
pub type Vector<const N: usize> = SVector<f64, N>;

/// Whether every number of a matrix or vector is finite, over its storage as a slice (nalgebra's
/// element iterator costs several times as much on the fixed-size matrices of an epoch).
pub fn all_finite<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C> + nalgebra::IsContiguous>(
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> bool {
    m.as_slice().iter().all(|v| v.is_finite())
}

/// `(M + Mᵀ)/2`: removes the round-off asymmetry every product of symmetric factors picks up.
/// Entry by entry, `(mᵢⱼ + mⱼᵢ) · 0.5` — nalgebra's `(m + mᵀ) * 0.5` to the bit, without its
/// two temporaries.
pub fn symmetrize<const N: usize>(m: &Matrix<N>) -> Matrix<N> {
    let a = m.as_slice();
    let mut out = Matrix::<N>::zeros();
    for (j, column) in out.as_mut_slice().chunks_exact_mut(N).enumerate() {
        for (i, y) in column.iter_mut().enumerate() {
            *y = (a[j * N + i] + a[i * N + j]) * 0.5;
        }
    }
    out
}

/// Whether `(x, p)` is an estimate a semi-definite engine takes: every number finite, `p`
/// symmetric to 10⁻⁹ of its largest entry (`|pᵢⱼ − pⱼᵢ| ≤ 10⁻⁹ max |p|`), no negative variance
/// — in one pass over `p`.
pub fn is_semidefinite_estimate<const N: usize>(x: &Vector<N>, p: &Matrix<N>) -> bool {
    let (x, p) = (x.as_slice(), p.as_slice());
    // `v · 0` is ±0 for a finite `v` and NaN otherwise: the sums stay zero exactly when every
    // number is finite. Four lanes each, which the compiler keeps in vector registers; the
    // largest magnitude by plain comparison (a NaN fails the sum anyway).
    let (mut probe, mut largest) = ([0.0_f64; 4], [0.0_f64; 4]);
    let mut lanes = p.chunks_exact(4);
    for chunk in &mut lanes {
        for k in 0..4 {
            probe[k] += chunk[k] * 0.0;
            let magnitude = chunk[k].abs();
            largest[k] = if magnitude > largest[k] { magnitude } else { largest[k] };
        }
    }
    for (k, v) in lanes.remainder().iter().enumerate() {
        probe[k] += v * 0.0;
        largest[k] = largest[k].max(v.abs());
    }
    let finite = probe.iter().sum::<f64>() + x.iter().map(|v| v * 0.0).sum::<f64>();
    if finite != 0.0 {
        return false;
    }
    let tolerance = 1e-9 * largest.iter().fold(0.0_f64, |m, v| m.max(*v));
    // Every pair within the tolerance: the largest asymmetry is (all finite, so no NaN).
    for j in 0..N {
        for i in j + 1..N {
            if (p[j * N + i] - p[i * N + j]).abs() > tolerance {
                return false;
            }
        }
    }
    (0..N).all(|i| p[i * N + i] >= 0.0)
}

/// A remaining diagonal below this fraction of its original value is a direction the pivots
/// already taken explain (to 1 part in 10⁹): [`psd_factor`] treats it as zero.
const DEPENDENT_FRACTION: f64 = 1e-9;

/// A factor `L` with `M = L Lᵀ` for a symmetric positive semi-definite `M`.
///
/// Outer-product Cholesky with diagonal pivoting: each step takes the largest remaining
/// diagonal, so a rank-deficient `M` (no information in some direction, zero process noise
/// on some component) yields zero columns instead of a failed factorisation. A remaining
/// diagonal at or below [`DEPENDENT_FRACTION`] of its own original value is treated as zero
/// (that direction is a combination of the ones already taken, up to round-off), as are
/// negative ones produced by round-off. The test is relative to each component's own scale, not to the largest
/// diagonal: a state whose clock is loosened to 10¹⁴ m² beside positions known to 10⁻² m²
/// keeps its positions (relative to the largest, they were dropped and their covariance
/// collapsed to zero). `L` is not triangular (the pivoting permutes it); callers only need
/// `M = L Lᵀ`.
pub fn psd_factor<const N: usize>(m: &Matrix<N>) -> Matrix<N> {
    let a = m.as_slice();
    // The symmetrised matrix's lower triangle (`work[i][j]`, `j ≤ i`), by rows: the downdates
    // below touch only the rows and columns not yet pivoted, and only one of each symmetric
    // pair — the same operations on the same numbers as on the whole matrix (`l[i]·l[j]` and
    // `l[j]·l[i]` are the same product), the rows already pivoted never being read again.
    let mut work = [[0.0_f64; N]; N];
    for (i, row) in work.iter_mut().enumerate() {
        for (j, w) in row.iter_mut().enumerate().take(i + 1) {
            *w = (a[j * N + i] + a[i * N + j]) * 0.5;
        }
    }
    let mut factor = Matrix::<N>::zeros();
    let max_diag = (0..N).map(|i| work[i][i]).fold(0.0_f64, f64::max);
    if max_diag.is_nan() || max_diag <= 0.0 || !max_diag.is_finite() {
        return factor;
    }
    let scale: [f64; N] = std::array::from_fn(|i| work[i][i]);
    let mut done = [false; N];
    for column in 0..N {
        let mut pivot = None;
        let mut best = 0.0;
        for i in 0..N {
            let d = work[i][i];
            if !done[i] && scale[i] > 0.0 && d > DEPENDENT_FRACTION * scale[i] && d > best {
                best = d;
                pivot = Some(i);
            }
        }
        let Some(p) = pivot else { break };
        done[p] = true;
        let inverse_root = 1.0 / best.sqrt();
        let mut l = [0.0_f64; N];
        for i in 0..N {
            if !done[i] {
                l[i] = if i > p { work[i][p] } else { work[p][i] } * inverse_root;
            }
        }
        l[p] = best.sqrt();
        // Rank-one downdate of the block not yet pivoted (the pivot's row and column leave it).
        for i in 0..N {
            if done[i] {
                continue;
            }
            for j in 0..=i {
                if !done[j] {
                    work[i][j] -= l[i] * l[j];
                }
            }
        }
        factor.set_column(column, &Vector::<N>::from(l));
    }
    factor
}

/// The inverse of a symmetric positive-definite `S ≥ I` (the capacitance matrices of the
/// engine, `I + Lᵀ Γ L`, are always at least the identity, so Cholesky cannot fail on them
/// except through non-finite input): `S = R Rᵀ` ([`cholesky`]), then `R Y = I` by forward and
/// `Rᵀ X = Y` by back substitution, column by column — nalgebra's `Cholesky::inverse`, step for
/// step, except that every sum runs in index order, one term after the other, whatever `N`.
/// nalgebra sums dot products of eight terms or more in another order than shorter ones (so an
/// 8-state second stage differed from the 12-state one by ~1e-9 m); here a matrix that is
/// another one with identity rows and columns inserted (a clock group not opened yet) gives
/// that one's inverse to the last bit, with the identity in the inserted places — and for
/// `N ≤ 8` the result is nalgebra's, bit for bit.
pub fn spd_inverse<const N: usize>(s: &Matrix<N>) -> Option<Matrix<N>> {
    Some(inverse_from_cholesky(&cholesky_leading(s, N)?, N))
}

/// [`spd_inverse`] of the leading `n × n` block of `s` (`n ≤ N`), the identity elsewhere: to the
/// last bit what [`spd_inverse`] gives for `s` with identity rows and columns past `n` (they add
/// exact zeros to every sum), at the cost of the block alone — a matrix of room for every clock
/// group packed onto the groups seen (`observability/dop.rs`).
pub fn spd_inverse_leading<const N: usize>(s: &Matrix<N>, n: usize) -> Option<Matrix<N>> {
    let n = n.min(N);
    // The usual block sizes (a 3-D position and one to three clocks; 2-D, one or two) at a
    // size known to the compiler, whose loops it unrolls; the same operations either way.
    match n {
        3 => spd_inverse_block::<3, N>(s),
        4 => spd_inverse_block::<4, N>(s),
        5 => spd_inverse_block::<5, N>(s),
        6 => spd_inverse_block::<6, N>(s),
        _ => Some(inverse_from_cholesky(&cholesky_leading(s, n)?, n)),
    }
}

/// [`spd_inverse_leading`] for `n = K`: the block copied out, inverted by [`spd_inverse`], put
/// back into the identity.
fn spd_inverse_block<const K: usize, const N: usize>(s: &Matrix<N>) -> Option<Matrix<N>> {
    let block = spd_inverse(&Matrix::<K>::from_fn(|i, j| s[(i, j)]))?;
    let mut out = Matrix::<N>::identity();
    for j in 0..K {
        for i in 0..K {
            out[(i, j)] = block[(i, j)];
        }
    }
    Some(out)
}

/// `S⁻¹` from the factor `R` of `S = R Rᵀ` ([`cholesky`]) on the leading `n × n` block:
/// [`spd_inverse`]'s substitutions, the identity past `n`.
fn inverse_from_cholesky<const N: usize>(r: &Matrix<N>, n: usize) -> Matrix<N> {
    let mut x = Matrix::<N>::identity();
    for j in 0..n {
        // Forward: R y = e_j.
        for i in 0..n {
            let coeff = x[(i, j)] / r[(i, i)];
            x[(i, j)] = coeff;
            for k in i + 1..n {
                x[(k, j)] -= coeff * r[(k, i)];
            }
        }
        // Back: Rᵀ x = y.
        for i in (0..n).rev() {
            let mut dot = 0.0;
            for k in i + 1..n {
                dot += r[(k, i)] * x[(k, j)];
            }
            x[(i, j)] = (x[(i, j)] - dot) / r[(i, i)];
        }
    }
    x
}

/// `ln det S` of a symmetric positive-definite `S`, `2 Σ ln Rᵢᵢ` from [`cholesky`] (as
/// [`spd_inverse`]: inserted identity rows and columns add exactly nothing).
pub fn spd_log_det<const N: usize>(s: &Matrix<N>) -> Option<f64> {
    let r = cholesky(s)?;
    Some(2.0 * (0..N).map(|i| r[(i, i)].ln()).sum::<f64>())
}

/// The lower-triangular `R` with `S = R Rᵀ` of the symmetric part of `S` (positive definite):
/// nalgebra's `Cholesky::new`, column by column, every sum in index order; `None` when a pivot
/// is not positive or not finite.
pub fn cholesky<const N: usize>(s: &Matrix<N>) -> Option<Matrix<N>> {
    cholesky_leading(s, N)
}

/// [`cholesky`] of the leading `n × n` block of `s`, the identity past `n`.
fn cholesky_leading<const N: usize>(s: &Matrix<N>, n: usize) -> Option<Matrix<N>> {
    // The symmetric part, `(sᵢⱼ + sⱼᵢ) · 0.5` ([`symmetrize`]'s numbers), read where needed.
    let sym = |i: usize, j: usize| (s[(i, j)] + s[(j, i)]) * 0.5;
    let mut r = Matrix::<N>::identity();
    for j in 0..n {
        let mut d = sym(j, j);
        for k in 0..j {
            d -= r[(j, k)] * r[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let pivot = d.sqrt();
        r[(j, j)] = pivot;
        for i in j + 1..n {
            let mut v = sym(i, j);
            for k in 0..j {
                v -= r[(i, k)] * r[(j, k)];
            }
            r[(i, j)] = v / pivot;
        }
    }
    all_finite(&r).then_some(r)
}

/// `L (I + Lᵀ M L)⁻¹ Lᵀ` for a PSD `M` and a factor `L` of a PSD matrix `A = L Lᵀ`:
/// the symmetric, cancellation-free form of `A (I + M A)⁻¹`, the Kalman "posterior
/// covariance" of a prior `A` combined with information `M`.
pub fn posterior<const N: usize>(factor: &Matrix<N>, information: &Matrix<N>) -> Option<Matrix<N>> {
    let capacitance = Matrix::<N>::identity() + factor.transpose() * information * factor;
    let inverse = spd_inverse(&capacitance)?;
    Some(symmetrize(&(factor * inverse * factor.transpose())))
}

/// Inverse of a general square matrix by Gauss–Jordan elimination with partial pivoting
/// (nalgebra's LU is not available for a generic `Const<N>`). `None` if singular.
pub fn inverse<const N: usize>(m: &Matrix<N>) -> Option<Matrix<N>> {
    let mut a = *m;
    let mut inv = Matrix::<N>::identity();
    for col in 0..N {
        let (pivot, value) = (col..N)
            .map(|r| (r, a[(r, col)].abs()))
            .fold((col, -1.0), |best, cand| if cand.1 > best.1 { cand } else { best });
        if value.is_nan() || value <= 0.0 || !value.is_finite() {
            return None;
        }
        a.swap_rows(col, pivot);
        inv.swap_rows(col, pivot);
        let d = 1.0 / a[(col, col)];
        for j in 0..N {
            a[(col, j)] *= d;
            inv[(col, j)] *= d;
        }
        for r in 0..N {
            if r != col {
                let f = a[(r, col)];
                if f != 0.0 {
                    for j in 0..N {
                        a[(r, j)] -= f * a[(col, j)];
                        inv[(r, j)] -= f * inv[(col, j)];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// `a b` summed exactly as nalgebra sums it — column `j` accumulates `b[(k, j)] · a[:, k]` for
/// ascending `k` — but skipping the terms where `b[(k, j)]` is zero or column `k` of `a` is: a
/// skipped term adds an exact zero, so for finite operands the product has the numbers of
/// `a * b` (up to the sign of an exact zero), at a fraction of the work when either factor is
/// sparse, as the second stage's are (`observer/kinematic.rs`: the clock groups not opened, a
/// static mode's velocity, transitions that are the identity but for a few entries).
pub fn mul_sparse<const N: usize>(a: &Matrix<N>, b: &Matrix<N>) -> Matrix<N> {
    let (a, b) = (a.as_slice(), b.as_slice());
    let used: [bool; N] = std::array::from_fn(|k| a[k * N..(k + 1) * N].iter().any(|v| *v != 0.0));
    let mut c = Matrix::<N>::zeros();
    let out = c.as_mut_slice();
    for j in 0..N {
        for k in 0..N {
            let bkj = b[j * N + k];
            if bkj == 0.0 || !used[k] {
                continue;
            }
            let column = &a[k * N..(k + 1) * N];
            for (y, x) in out[j * N..(j + 1) * N].iter_mut().zip(column) {
                *y += x * bkj;
            }
        }
    }
    c
}

/// `a x` as [`mul_sparse`] computes a product: nalgebra's order, the zero terms skipped.
pub fn mul_vec_sparse<const N: usize>(a: &Matrix<N>, x: &Vector<N>) -> Vector<N> {
    let a = a.as_slice();
    let mut y = Vector::<N>::zeros();
    for (k, xk) in x.iter().enumerate() {
        if *xk == 0.0 {
            continue;
        }
        for (yi, aik) in y.iter_mut().zip(&a[k * N..(k + 1) * N]) {
            *yi += aik * xk;
        }
    }
    y
}

/// Cholesky factor `R` of the leading `r × r` block of the packed symmetric `c` (lower
/// triangle, row by row: `c[i][j]`, `j ≤ i`), in place, and `ln det = 2 Σ ln Rᵢᵢ`; `None` when
/// a pivot is not positive and finite.
fn packed_cholesky<const N: usize>(c: &mut [[f64; N]; N], r: usize) -> Option<f64> {
    for j in 0..r {
        let mut d = c[j][j];
        for v in &c[j][..j] {
            d -= v * v;
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let pivot = d.sqrt();
        c[j][j] = pivot;
        let row_j = c[j];
        for row_i in c.iter_mut().take(r).skip(j + 1) {
            let mut v = row_i[j];
            for (x, y) in row_i[..j].iter().zip(&row_j[..j]) {
                v -= x * y;
            }
            row_i[j] = v / pivot;
        }
    }
    Some(2.0 * (0..r).map(|i| c[i][i].ln()).sum::<f64>())
}

/// [`posterior`] for the second stage, and `ln det(I + Lᵀ M L)` (`2 Σ ln Rᵢᵢ` of the
/// capacitance's Cholesky factor `R`, as [`spd_log_det`] takes it): one capacitance and one
/// factorisation for both — the posterior covariance and the likelihood of the information
/// (`observer/kinematic.rs`).
///
/// Only the columns of `L` in use take part (`r` of them: a static mode's velocity and the clock
/// groups not opened have none), so the capacitance is `r × r`, and the posterior is taken as
/// `W Wᵀ` with `W = L R⁻ᵀ` (`C = R Rᵀ`, so `L C⁻¹ Lᵀ = (L R⁻ᵀ)(L R⁻ᵀ)ᵀ`): one triangular solve
/// instead of an inverse and two products, symmetric and semi-definite by construction. Every
/// sum runs over the states in index order, so zero rows and columns (a state not in use, a
/// clock group not opened) add exact zeros: the same numbers whatever `N` (`widen`'s promise).
/// `None` when the capacitance does not factor (non-finite input).
pub fn posterior_and_log_det<const N: usize>(factor: &Matrix<N>, information: &Matrix<N>) -> Option<(Matrix<N>, f64)> {
    let columns = |m: &Matrix<N>| -> [[f64; N]; N] { std::array::from_fn(|c| std::array::from_fn(|k| m[(k, c)])) };
    let (l, m) = (columns(factor), columns(information));
    // The columns of L in use, ascending, packed: la[a] is column `active a`.
    let mut la = [[0.0_f64; N]; N];
    let mut r = 0;
    for column in &l {
        if column.iter().any(|v| *v != 0.0) {
            la[r] = *column;
            r += 1;
        }
    }
    // G = M L on the columns in use (g[a][k] = Σ_j m[k][j] la[a][j]), then by state: gt[k][a].
    let mut g = [[0.0_f64; N]; N];
    for a in 0..r {
        for j in 0..N {
            let lj = la[a][j];
            if lj == 0.0 {
                continue;
            }
            for k in 0..N {
                g[a][k] += m[j][k] * lj;
            }
        }
    }
    let gt: [[f64; N]; N] = std::array::from_fn(|k| std::array::from_fn(|a| g[a][k]));
    // The capacitance C = I + Lᵀ G and its Cholesky factor R (lower triangle), in place. Each
    // entry is its dot product over the states in index order, accumulated a row of C at a
    // time so that the products run side by side; from +0, which is the dot product (summed
    // from −0, as `Iterator::sum` does) plus the identity's 0 or 1: the same bits, signed
    // zeros included.
    let mut c = [[0.0_f64; N]; N];
    for a in 0..r {
        for k in 0..N {
            let lk = la[a][k];
            for b in 0..N {
                c[a][b] += lk * gt[k][b];
            }
        }
        c[a][a] += 1.0;
    }
    let log_det = packed_cholesky(&mut c, r)?;
    // W = L R⁻ᵀ by forward substitution (R wₖᵀ = row k of L), a column of W at a time: every
    // row's substitution runs side by side.
    let mut w = [[0.0_f64; N]; N];
    for a in 0..r {
        let mut v = la[a];
        for b in 0..a {
            let cab = c[a][b];
            for k in 0..N {
                v[k] -= cab * w[b][k];
            }
        }
        let pivot = c[a][a];
        w[a] = v.map(|vk| vk / pivot);
    }
    // P⁺ = W Wᵀ: column j is Σₐ W[j][a] W[·][a], from −0, a column at a time, on and below
    // the diagonal (`i ≥ j`); the products commute exactly, so the mirror is the same bits.
    let mut p = [[-0.0_f64; N]; N];
    for (j, column) in p.iter_mut().enumerate() {
        for wa in &w[..r] {
            let wja = wa[j];
            for (pi, wai) in column[j..].iter_mut().zip(&wa[j..]) {
                *pi += wai * wja;
            }
        }
    }
    let finite = p.iter().flatten().all(|v| v.is_finite()) && log_det.is_finite();
    finite.then(|| (Matrix::<N>::from_fn(|i, j| if i >= j { p[j][i] } else { p[i][j] }), log_det))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const TIGHT: f64 = 1e-12;

    /// The whole-matrix form `psd_factor` had (every entry downdated at every step): the
    /// reference it must equal bit for bit.
    fn psd_factor_whole<const N: usize>(m: &Matrix<N>) -> Matrix<N> {
        let mut work = symmetrize(m);
        let mut factor = Matrix::<N>::zeros();
        let max_diag = (0..N).map(|i| work[(i, i)]).fold(0.0_f64, f64::max);
        if max_diag.is_nan() || max_diag <= 0.0 || !max_diag.is_finite() {
            return factor;
        }
        let scale: [f64; N] = std::array::from_fn(|i| work[(i, i)]);
        let mut done = [false; N];
        for column in 0..N {
            let mut pivot = None;
            let mut best = 0.0;
            for i in 0..N {
                let d = work[(i, i)];
                if !done[i] && scale[i] > 0.0 && d > DEPENDENT_FRACTION * scale[i] && d > best {
                    best = d;
                    pivot = Some(i);
                }
            }
            let Some(p) = pivot else { break };
            done[p] = true;
            let scale = 1.0 / best.sqrt();
            let mut l = Vector::<N>::zeros();
            for i in 0..N {
                if !done[i] || i == p {
                    l[i] = work[(i, p)] * scale;
                }
            }
            l[p] = best.sqrt();
            for i in 0..N {
                for j in 0..N {
                    work[(i, j)] -= l[i] * l[j];
                }
            }
            for i in 0..N {
                work[(i, p)] = 0.0;
                work[(p, i)] = 0.0;
            }
            factor.set_column(column, &l);
        }
        factor
    }

    #[test]
    fn psd_factor_equals_the_whole_matrix_downdates_to_the_bit() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for case in 0..3000 {
            // Graded, rank-deficient and asymmetric-by-round-off matrices, zero rows, NaN.
            let rank = case % 9;
            let b = Matrix::<8>::from_fn(|i, j| if j < rank { next() * 10f64.powi((i as i32 * 3) - 9) } else { 0.0 });
            let mut m = b * b.transpose();
            if case % 5 == 0 {
                m[(1, 4)] += 1e-17 * next();
            }
            if case % 7 == 0 {
                m.row_mut(case % 8).fill(0.0);
                m.column_mut(case % 8).fill(0.0);
            }
            if case % 11 == 0 {
                m[(2, 3)] = f64::NAN;
            }
            let (got, want) = (psd_factor(&m), psd_factor_whole(&m));
            let bits = |x: &Matrix<8>| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "case {case}");
        }
    }

    /// The dot-product form `posterior_and_log_det` had before its sums ran side by side: the
    /// reference it must equal bit for bit.
    fn posterior_and_log_det_by_dots<const N: usize>(
        factor: &Matrix<N>,
        information: &Matrix<N>,
    ) -> Option<(Matrix<N>, f64)> {
        let (l, m) = (factor.as_slice(), information.as_slice());
        // The columns of L in use, ascending.
        let mut active = [0usize; N];
        let mut r = 0;
        for c in 0..N {
            if l[c * N..(c + 1) * N].iter().any(|v| *v != 0.0) {
                active[r] = c;
                r += 1;
            }
        }
        // G = M L on the columns in use: g[a][k] = Σ_j m[k][j] l[j][active a].
        let mut g = [[0.0_f64; N]; N];
        for (a, ga) in g.iter_mut().enumerate().take(r) {
            let column = &l[active[a] * N..(active[a] + 1) * N];
            for (j, lj) in column.iter().enumerate() {
                if *lj == 0.0 {
                    continue;
                }
                for (gk, mkj) in ga.iter_mut().zip(&m[j * N..(j + 1) * N]) {
                    *gk += mkj * lj;
                }
            }
        }
        // The capacitance C = I + Lᵀ G (lower triangle) and its Cholesky factor R, in place.
        let mut c = [[0.0_f64; N]; N];
        for a in 0..r {
            let la = &l[active[a] * N..(active[a] + 1) * N];
            for b in 0..=a {
                let dot: f64 = la.iter().zip(&g[b]).map(|(x, y)| x * y).sum();
                c[a][b] = dot + if a == b { 1.0 } else { 0.0 };
            }
        }
        let log_det = packed_cholesky(&mut c, r)?;
        // W = L R⁻ᵀ, row by row: R wₖᵀ = (row k of L)ᵀ by forward substitution.
        let mut w = [[0.0_f64; N]; N];
        for (k, wk) in w.iter_mut().enumerate() {
            for a in 0..r {
                let mut v = l[active[a] * N + k];
                for b in 0..a {
                    v -= c[a][b] * wk[b];
                }
                wk[a] = v / c[a][a];
            }
        }
        // P⁺ = W Wᵀ, one triangle computed and mirrored.
        let mut p = Matrix::<N>::zeros();
        for i in 0..N {
            for j in 0..=i {
                let v: f64 = w[i][..r].iter().zip(&w[j][..r]).map(|(x, y)| x * y).sum();
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
        (all_finite(&p) && log_det.is_finite()).then_some((p, log_det))
    }

    #[test]
    fn a_semidefinite_estimate_is_finite_symmetric_with_no_negative_variance() {
        let x = Vector::<7>::from_element(1.0);
        let p = sparse(3) * sparse(3).transpose();
        assert!(is_semidefinite_estimate(&x, &p));
        assert!(is_semidefinite_estimate(&Vector::<3>::zeros(), &Matrix::<3>::zeros()));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in [0, 13, 48] {
                let mut q = p;
                q.as_mut_slice()[at] = bad;
                assert!(!is_semidefinite_estimate(&x, &q), "{bad} at {at}");
            }
            let mut y = x;
            y[6] = bad;
            assert!(!is_semidefinite_estimate(&y, &p), "{bad} in x");
        }
        let mut asymmetric = p;
        asymmetric[(1, 0)] += 1e-6 * p.amax();
        assert!(!is_semidefinite_estimate(&x, &asymmetric));
        // The tolerance itself is accepted, the next number above it not; an asymmetry that
        // overflows is refused.
        let mut edge = Matrix::<3>::identity() * 4.0;
        edge[(1, 0)] = 1e-9 * 4.0;
        assert!(is_semidefinite_estimate(&Vector::<3>::zeros(), &edge));
        edge[(1, 0)] = (1e-9_f64 * 4.0).next_up();
        assert!(!is_semidefinite_estimate(&Vector::<3>::zeros(), &edge));
        let mut huge = Matrix::<3>::identity();
        (huge[(2, 1)], huge[(1, 2)]) = (f64::MAX, -f64::MAX);
        assert!(!is_semidefinite_estimate(&Vector::<3>::zeros(), &huge));
        let mut negative = p;
        negative[(4, 4)] = -1e-30;
        assert!(!is_semidefinite_estimate(&x, &negative));
        // An odd size: the lanes' remainder is looked at too.
        let mut odd = Matrix::<5>::identity();
        assert!(is_semidefinite_estimate(&Vector::<5>::zeros(), &odd));
        odd[(4, 4)] = f64::NAN;
        assert!(!is_semidefinite_estimate(&Vector::<5>::zeros(), &odd));
    }

    #[test]
    fn psd_factor_reconstructs_full_rank_and_rank_deficient_matrices() {
        let a = nalgebra::Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let l = psd_factor(&a);
        assert_relative_eq!(l * l.transpose(), a, epsilon = TIGHT);

        let v = nalgebra::Vector3::new(1.0, -2.0, 0.5);
        let rank_one = v * v.transpose();
        let l = psd_factor(&rank_one);
        assert_relative_eq!(l * l.transpose(), rank_one, epsilon = TIGHT);

        let zero = nalgebra::Matrix3::<f64>::zeros();
        assert_eq!(psd_factor(&zero), zero);
    }

    /// A clock loosened to 10¹⁴ m² beside positions known to centimetres: the factor keeps the
    /// positions (a threshold relative to the largest diagonal dropped them, and the posterior
    /// covariance of the positions collapsed to zero).
    #[test]
    fn psd_factor_keeps_small_components_beside_huge_ones() {
        let a = nalgebra::Matrix3::new(1e14, 1e5, 0.0, 1e5, 0.05, 0.01, 0.0, 0.01, 0.04);
        let l = psd_factor(&a);
        let back = l * l.transpose();
        for (i, j) in [(1, 1), (1, 2), (2, 2)] {
            assert_relative_eq!(back[(i, j)], a[(i, j)], max_relative = 1e-9);
        }
        assert_relative_eq!(back[(0, 0)], a[(0, 0)], max_relative = 1e-12);
    }

    #[test]
    fn posterior_matches_the_textbook_formula() {
        let a = nalgebra::Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let m = nalgebra::Matrix3::new(2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5);
        let expected = a * (nalgebra::Matrix3::identity() + m * a).try_inverse().unwrap();
        let got = posterior(&psd_factor(&a), &m).unwrap();
        assert_relative_eq!(got, expected, epsilon = TIGHT);
    }

    /// A matrix with whole zero rows and columns and scattered zeros, like the second stage's.
    fn sparse(seed: u64) -> Matrix<7> {
        let mut state = seed;
        Matrix::<7>::from_fn(|i, j| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let value = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((state % 7) as i32 - 3);
            if i == 2 || j == 5 || (state >> 3).is_multiple_of(3) { 0.0 } else { value }
        })
    }

    #[test]
    fn sparse_products_are_nalgebras_to_the_bit() {
        for seed in 0..50 {
            let (a, b) = (sparse(seed), sparse(seed + 1000));
            assert_eq!(mul_sparse(&a, &b), a * b, "seed {seed}");
            assert_eq!(mul_sparse(&a.transpose(), &b), a.transpose() * b, "seed {seed}");
            let x = b.column(seed as usize % 7).into_owned();
            assert_eq!(mul_vec_sparse(&a, &x), a * x, "seed {seed}");
        }
    }

    /// A prior's factor and an information matrix, both with [`sparse`]'s zero rows.
    fn factor_and_information(seed: u64) -> (Matrix<7>, Matrix<7>) {
        let (a, b) = (sparse(seed), sparse(seed + 1000));
        (psd_factor(&(a * a.transpose())), b * b.transpose())
    }

    /// The second stage's posterior (`W Wᵀ` on the factor's columns in use) against the
    /// engine's (`L (I + LᵀML)⁻¹ Lᵀ` on all of them), its log-determinant against nalgebra's
    /// determinant; exactly symmetric, semi-definite, zero where the factor's rows are.
    #[test]
    fn the_second_stages_posterior_is_the_engines() {
        for seed in 0..50 {
            let (factor, information) = factor_and_information(seed);
            let (fast, log_det) = posterior_and_log_det(&factor, &information).unwrap();
            let engine = posterior(&factor, &information).unwrap();
            // The test matrices span six orders of magnitude (capacitances conditioned ~10¹⁰):
            // the two orders of operations agree to ~10⁻⁹ of each entry.
            assert_relative_eq!(fast, engine, epsilon = 1e-12 * engine.amax(), max_relative = 1e-7);
            assert_eq!(fast, fast.transpose(), "seed {seed}");
            assert!(fast.row(2).iter().all(|v| *v == 0.0), "seed {seed}: the zero row stays zero");
            assert!(fast.symmetric_eigenvalues().min() > -1e-12 * engine.amax(), "seed {seed}");
            let capacitance = Matrix::<7>::identity() + factor.transpose() * information * factor;
            assert_relative_eq!(log_det, capacitance.determinant().ln(), max_relative = 1e-10);
        }
        let nan = Matrix::<7>::from_element(f64::NAN);
        assert!(posterior_and_log_det(&psd_factor(&(sparse(1) * sparse(1).transpose())), &nan).is_none());
    }

    /// The sums run side by side, each in the order it had as a dot product: the same bits as
    /// the dot-product form, signed zeros included (half the cases with negative zeros in the
    /// factor and the information, and exact zeros where products cancel).
    #[test]
    fn the_second_stages_posterior_is_its_dot_product_form_to_the_bit() {
        for seed in 0..400 {
            let (mut factor, mut information) = factor_and_information(seed / 2);
            if seed % 2 == 1 {
                let mut state = seed;
                let mut negate_zeros = |m: &mut Matrix<7>| {
                    for v in m.iter_mut().filter(|v| **v == 0.0) {
                        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                        if state >> 63 == 1 {
                            *v = -0.0;
                        }
                    }
                };
                negate_zeros(&mut factor);
                negate_zeros(&mut information);
                // Entries of ±1 and ±0 alone: products cancel to exact zeros.
                factor.iter_mut().for_each(|v| *v = if *v == 0.0 { *v } else { v.signum() });
            }
            let (fast, log_det) = posterior_and_log_det(&factor, &information).unwrap();
            let (dots, dots_log_det) = posterior_and_log_det_by_dots(&factor, &information).unwrap();
            assert_eq!(log_det.to_bits(), dots_log_det.to_bits(), "seed {seed}");
            for (a, b) in fast.iter().zip(dots.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "seed {seed}");
            }
        }
        // A capacitance entry whose every product is −0 (a dot product of −0 plus the identity's
        // +0 is +0): it stays +0 through R and W into P.
        let factor = nalgebra::Matrix3::new(1.0, -0.0, 0.0, 0.0, -1.0, 0.0, -0.0, -0.0, 0.0);
        let information = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, 0.0));
        let (fast, _) = posterior_and_log_det(&factor, &information).unwrap();
        let (dots, _) = posterior_and_log_det_by_dots(&factor, &information).unwrap();
        for (a, b) in fast.iter().zip(dots.iter()) {
            assert_eq!(a.to_bits(), b.to_bits(), "{fast} against {dots}");
        }
    }

    /// States not in use — zero rows and columns inserted anywhere — change no number: the
    /// promise that a second stage widened for more clock groups keeps its fixes bit for bit.
    #[test]
    fn the_second_stages_posterior_ignores_zero_states_to_the_bit() {
        for seed in 0..20 {
            let (factor, information) = factor_and_information(seed);
            let (small, small_log_det) = posterior_and_log_det(&factor, &information).unwrap();
            // Into 9 states: zero states at 3 and 8.
            let place = |i: usize| if i < 3 { i } else { i + 1 };
            let mut wide_factor = Matrix::<9>::zeros();
            let mut wide_information = Matrix::<9>::zeros();
            for i in 0..7 {
                for j in 0..7 {
                    wide_factor[(place(i), place(j))] = factor[(i, j)];
                    wide_information[(place(i), place(j))] = information[(i, j)];
                }
            }
            let (wide, wide_log_det) = posterior_and_log_det(&wide_factor, &wide_information).unwrap();
            assert_eq!(wide_log_det.to_bits(), small_log_det.to_bits(), "seed {seed}");
            for i in 0..9 {
                for j in 0..9 {
                    let expected = match ((0..7).find(|k| place(*k) == i), (0..7).find(|k| place(*k) == j)) {
                        (Some(a), Some(b)) => small[(a, b)],
                        _ => 0.0,
                    };
                    assert_eq!(wide[(i, j)].to_bits(), expected.to_bits(), "seed {seed} ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn spd_inverse_and_log_det_match_nalgebra() {
        let a = nalgebra::Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let expected = a.try_inverse().unwrap();
        assert_relative_eq!(spd_inverse(&a).unwrap(), expected, epsilon = TIGHT);
        assert_relative_eq!(spd_log_det(&a).unwrap(), a.determinant().ln(), epsilon = TIGHT);
        assert!(spd_inverse(&-a).is_none());
        assert!(spd_log_det(&nalgebra::Matrix3::<f64>::zeros()).is_none());
    }

    /// Up to eight states the fixed order is nalgebra's: `spd_inverse` and `spd_log_det` are
    /// `Cholesky::inverse` and its log-determinant to the last bit (the one-clock first and
    /// second stages, 5 and 8 states in 3-D, keep the fixes they had).
    #[test]
    fn up_to_eight_states_spd_inverse_is_nalgebras_bit_for_bit() {
        fn check<const N: usize>() {
            let m = Matrix::<N>::from_fn(|i, j| ((i * 7 + j * 3) as f64).sin() + if i == j { N as f64 } else { 0.0 });
            let s = symmetrize(&(m * m.transpose() + Matrix::<N>::identity()));
            let theirs = nalgebra::Cholesky::new(s).unwrap();
            let ours = spd_inverse(&s).unwrap();
            for (a, b) in ours.iter().zip(theirs.inverse().iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "N = {N}");
            }
            let log_det = 2.0 * theirs.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
            assert_eq!(spd_log_det(&s).unwrap().to_bits(), log_det.to_bits(), "N = {N}");
        }
        check::<2>();
        check::<4>();
        check::<5>();
        check::<8>();
    }

    /// A matrix with identity rows and columns inserted (the unopened clock groups of the
    /// several-clock first stage) inverts to the smaller one's inverse bit for bit, the
    /// identity in the inserted places: the property the one-clock session's promotion to the
    /// several-clock one rests on.
    #[test]
    fn spd_inverse_of_a_matrix_with_inserted_identity_is_bit_identical() {
        let small = Matrix::<9>::from_fn(|i, j| {
            let (a, b) = (i as f64 + 1.0, j as f64 + 1.0);
            if i == j { 10.0 + a.sqrt() } else { 1.0 / (a + b) + 0.01 * (a * b).sin() }
        });
        let small = symmetrize(&small);
        // Insert unit rows/columns at 2, 7 and 10..13 of a 13 × 13 (the rest keeps its order).
        let inserted = [2, 7, 10, 11];
        let keep: Vec<usize> = (0..13).filter(|i| !inserted.contains(i)).collect();
        let mut big = Matrix::<13>::identity();
        for (a, &i) in keep.iter().enumerate() {
            for (b, &j) in keep.iter().enumerate() {
                big[(i, j)] = small[(a, b)];
            }
        }
        let (si, bi) = (spd_inverse(&small).unwrap(), spd_inverse(&big).unwrap());
        for (a, &i) in keep.iter().enumerate() {
            for (b, &j) in keep.iter().enumerate() {
                assert_eq!(bi[(i, j)].to_bits(), si[(a, b)].to_bits(), "({i}, {j})");
            }
        }
        for &i in &inserted {
            for j in 0..13 {
                assert_eq!(bi[(i, j)], if i == j { 1.0 } else { 0.0 });
            }
        }
        assert_eq!(spd_log_det(&big).unwrap().to_bits(), spd_log_det(&small).unwrap().to_bits());
    }

    /// The leading block's inverse is the whole matrix's with identity past the block, to the
    /// last bit, at every block size (the unrolled ones and the loops), and a block that is not
    /// positive definite is refused.
    #[test]
    fn spd_inverse_leading_is_the_padded_inverse_to_the_bit() {
        let full = symmetrize(&Matrix::<10>::from_fn(|i, j| {
            let (a, b) = (i as f64 + 1.0, j as f64 + 1.0);
            if i == j { 7.0 + a.sqrt() } else { 1.0 / (a + b) - 0.03 * (a * b).cos() }
        }));
        for n in 0..=10 {
            let padded = Matrix::<10>::from_fn(|i, j| {
                if i < n && j < n {
                    full[(i, j)]
                } else if i == j {
                    1.0
                } else {
                    0.0
                }
            });
            let (leading, reference) = (spd_inverse_leading(&full, n).unwrap(), spd_inverse(&padded).unwrap());
            for (a, b) in leading.iter().zip(reference.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "n = {n}");
            }
        }
        let mut indefinite = full;
        indefinite[(2, 2)] = -1.0;
        assert!(spd_inverse_leading(&indefinite, 4).is_none());
        assert!(spd_inverse_leading(&indefinite, 2).is_some(), "the block above the bad pivot is fine");
    }

    #[test]
    fn inverse_matches_nalgebra_and_detects_singularity() {
        let a = nalgebra::Matrix3::new(0.0, 2.0, 1.0, 1.0, 3.0, 0.2, 4.0, 0.2, 2.0);
        assert_relative_eq!(inverse(&a).unwrap(), a.try_inverse().unwrap(), epsilon = TIGHT);
        let singular = nalgebra::Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0);
        assert!(inverse(&singular).is_none());
    }
}
