//! Position from range measurements, paper §IV, with the output `½|x − zᵢ|²` made linear by
//! state augmentation.
//!
//! Both models use the paper's multi-source outputs (§IV.C) with a reference point `c = Σαᵢzᵢ`
//! fixed at the first epoch: per source `mᵢ = ½ȳᵢ² − ½|zᵢ|² = (c − zᵢ)ᵀx + y₀`, with
//! `y₀ = ½|x|² − cᵀx`, and the paper's `l + 1` outputs
//!
//! ```text
//! y = [y₀, yⱼ − y₀ − ½|zⱼ|²] = [αᵀm, mⱼ − αᵀm],   C = [[0, 1, …], [D(α)Zᵀ, 0, …]]
//! ```
//!
//! weighted by the paper's `Q` (`(l + 1) × (l + 1)`). With one source (`c = z₁`, `D(α) = 0`)
//! this is exactly §IV.A's `[x, y]` observer in coordinates centred on the source (the
//! second output row is zero); while the source set stays the one of the first epoch it is
//! the paper's eq. (system-multiple-range) to the letter, and when it changes the rows stay
//! exact (the y₀-row gains `(c − Σαz)ᵀ` in its x-block) with no change of state meaning.
//!
//! * [`Range`] — `X = [x, y₀]`, `A = [[0, 0], [uᵀ, 0]]`, `ū = [u, −cᵀu]` (eqs. (model_range2),
//!   (system-multiple-range));
//! * [`RangeVelocityBias`] — `X = [x, a, y₀, aᵀx, |a|²]` (eq. (model_range3) and §IV.C.2),
//!   `ẏ₀ = uᵀx − cᵀa + aᵀx − cᵀu`, `d(aᵀx)/dt = uᵀa + |a|²`. The paper's a-block of `C` is
//!   `0_{l×n}` (it prints `0_{1×n}`, docs/design.md §6).

use nalgebra::SVector;

use super::engine::Dynamics;
use super::epoch::{Source, SourceEpoch};
use super::linalg::{Matrix, Vector};
use super::model::{Measurement, Measures, OutputModel};
use super::position::PositionObserver;

/// Ranges with an unbiased velocity (paper §IV.A, §IV.C.1): state `[x, y₀]`, `N = D + 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Range;

/// Ranges with a constant velocity bias (paper §IV.B, §IV.C.2): `[x, a, y₀, aᵀx, |a|²]`,
/// `N = 2D + 3`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RangeVelocityBias;

/// `y₀ = ½|x|² − cᵀx`.
fn y0<const D: usize>(x: &SVector<f64, D>, c: &SVector<f64, D>) -> f64 {
    0.5 * x.norm_squared() - c.dot(x)
}

/// `c = Σαᵢzᵢ` (uniform α by default).
fn weighted_centre<const D: usize>(epoch: &SourceEpoch<D>, alpha: Option<&[f64]>) -> SVector<f64, D> {
    let uniform = 1.0 / epoch.sources.len() as f64;
    epoch.sources.iter().enumerate().map(|(i, s)| s.position * alpha.map_or(uniform, |a| a[i])).sum()
}

/// Ranges as outputs: the paper's `l + 1` outputs `[αᵀm, mⱼ − αᵀm]` about `c = Σαᵢzᵢ`; the
/// residual is `ȳᵢ − |x − zᵢ|`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ranges;

impl Measures for Ranges {
    const MEASUREMENT: Measurement = Measurement::Range;

    fn outputs<const D: usize, const N: usize>(
        epoch: &SourceEpoch<D>,
        c: &SVector<f64, D>,
        alpha: Option<&[f64]>,
        y0_index: usize,
        rows: &mut Vec<Vector<N>>,
        ys: &mut Vec<f64>,
    ) {
        // Per-source rows `[(c − zᵢ)ᵀ, …, 1 at y₀, …]` and `mᵢ = ½(ȳᵢ − |zᵢ|)(ȳᵢ + |zᵢ|)`, combined
        // into `[αᵀm, mⱼ − αᵀm]` with rows `[αᵀC_m, C_m,j − αᵀC_m]`.
        let uniform = 1.0 / epoch.sources.len() as f64;
        let per_source = |s: &Source<D>| {
            let r = s.range_m.expect("validated: range present");
            let z = s.position.norm();
            let mut row = Vector::<N>::zeros();
            for j in 0..D {
                row[j] = c[j] - s.position[j];
            }
            row[y0_index] = 1.0;
            (row, 0.5 * (r - z) * (r + z))
        };
        let (mut row0, mut out0) = (Vector::<N>::zeros(), 0.0);
        for (i, s) in epoch.sources.iter().enumerate() {
            let w = alpha.map_or(uniform, |a| a[i]);
            let (row, m) = per_source(s);
            row0 += row * w;
            out0 += m * w;
        }
        rows.push(row0);
        ys.push(out0);
        for s in &epoch.sources {
            let (row, m) = per_source(s);
            rows.push(row - row0);
            ys.push(m - out0);
        }
    }

    fn output_count<const D: usize>(l: usize) -> usize {
        l + 1
    }

    fn reference<const D: usize>(epoch: &SourceEpoch<D>, alpha: Option<&[f64]>) -> SVector<f64, D> {
        weighted_centre(epoch, alpha)
    }

    fn residual_m<const D: usize>(source: &Source<D>, x: &SVector<f64, D>) -> f64 {
        source.range_m.map_or(f64::NAN, |r| r - (x - source.position).norm())
    }
}

impl<const D: usize, const N: usize> OutputModel<D, N> for Range {
    const NAME: &'static str = "range";
    const ESTIMATES_VELOCITY_BIAS: bool = false;
    const STATE_SIZE: usize = D + 1;
    const Y0_INDEX: usize = D;
    type Measures = Ranges;

    fn state(x: &SVector<f64, D>, _a: &SVector<f64, D>, c: &SVector<f64, D>) -> Vector<N> {
        Vector::<N>::from_fn(|k, _| if k < D { x[k] } else { y0(x, c) })
    }

    fn dynamics(u: &SVector<f64, D>, c: &SVector<f64, D>, v: Matrix<N>) -> Dynamics<N> {
        let mut dynamics = Dynamics::still(v);
        for j in 0..D {
            dynamics.a[(D, j)] = u[j];
            dynamics.u_bar[j] = u[j];
        }
        dynamics.u_bar[D] = -c.dot(u);
        dynamics
    }
}

impl RangeVelocityBias {
    /// Index of `y₀`, `aᵀx`, `|a|²` in the state.
    const fn indices(d: usize) -> (usize, usize, usize) {
        (2 * d, 2 * d + 1, 2 * d + 2)
    }
}

impl<const D: usize, const N: usize> OutputModel<D, N> for RangeVelocityBias {
    const NAME: &'static str = "range_velocity_bias";
    const ESTIMATES_VELOCITY_BIAS: bool = true;
    const STATE_SIZE: usize = 2 * D + 3;
    const Y0_INDEX: usize = 2 * D;
    type Measures = Ranges;

    fn state(x: &SVector<f64, D>, a: &SVector<f64, D>, c: &SVector<f64, D>) -> Vector<N> {
        let (iy, iax, iaa) = Self::indices(D);
        let mut s = Vector::<N>::zeros();
        for j in 0..D {
            s[j] = x[j];
            s[D + j] = a[j];
        }
        s[iy] = y0(x, c);
        s[iax] = a.dot(x);
        s[iaa] = a.norm_squared();
        s
    }

    fn dynamics(u: &SVector<f64, D>, c: &SVector<f64, D>, v: Matrix<N>) -> Dynamics<N> {
        let (iy, iax, iaa) = Self::indices(D);
        let mut dynamics = Dynamics::still(v);
        let a = &mut dynamics.a;
        for j in 0..D {
            a[(j, D + j)] = 1.0; // ẋ = u + a
            a[(iy, j)] = u[j]; // ẏ₀ = uᵀx − cᵀa + aᵀx − cᵀu
            a[(iy, D + j)] = -c[j];
            a[(iax, D + j)] = u[j]; // d(aᵀx)/dt = uᵀa + |a|²
            dynamics.u_bar[j] = u[j];
        }
        a[(iy, iax)] = 1.0;
        a[(iax, iaa)] = 1.0;
        dynamics.u_bar[iy] = -c.dot(u);
        dynamics
    }
}

/// Ranges, unbiased velocity, 2-D.
pub type Range2 = PositionObserver<Range, 2, 3>;
/// Ranges, unbiased velocity, 3-D.
pub type Range3 = PositionObserver<Range, 3, 4>;
/// Ranges with velocity bias, 2-D.
pub type RangeVelocityBias2 = PositionObserver<RangeVelocityBias, 2, 7>;
/// Ranges with velocity bias, 3-D.
pub type RangeVelocityBias3 = PositionObserver<RangeVelocityBias, 3, 9>;
