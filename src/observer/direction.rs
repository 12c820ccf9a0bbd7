//! Position from direction (bearing) measurements, paper §III: `yᵢ = (x − zᵢ)/|x − zᵢ|`,
//! written as the linear output `Π_{yᵢ} x = Π_{yᵢ} zᵢ` (eq. (model_direction2) and its
//! multi-source form (model_biased_multi)), `Π_y = I − y yᵀ`.
//!
//! * [`Direction`] — measured velocity unbiased: `X = x`, `A = 0`, `ū = u`, `C` the stacked
//!   `Π_{yᵢ}`, so `CᵀQC = Δ(t) = Σ Π_{yᵢ} Q_ii Π_{yᵢ}` (§III.A, §III.C remark);
//! * [`DirectionVelocityBias`] — `X = [x, a]`, `A = [[0, I], [0, 0]]`, `ū = [u, 0]`,
//!   `C = diag(Π_{yᵢ}) C̄`, `C̄ = [I 0; …]` (§III.B eq. (model_direction3), §III.C).
//!
//! Uniform observability needs the p.e. condition (persistent) on `Σ Π_{yᵢ}` (Corollary
//! "corollary2", Lemma "extension"); see [`crate::observability::excitation`].

use nalgebra::SVector;

use super::engine::Dynamics;
use super::epoch::{Source, SourceEpoch};
use super::linalg::{Matrix, Vector};
use super::model::{Measurement, Measures, OutputModel, projection};
use super::position::PositionObserver;

/// Bearings with an unbiased velocity (paper §III.A): state `x`, `N = D`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Direction;

/// Bearings with a constant velocity bias `a` (paper §III.B, §III.C): state `[x, a]`, `N = 2D`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirectionVelocityBias;

/// Bearings as outputs: per source the rows `Π_{yᵢ}` (padded to `N`) and outputs `Π_{yᵢ} zᵢ`,
/// `D` per source (the velocity bias enters through `A` only); the residual is the distance
/// from `x` to the measured bearing line, `|Π_{yᵢ}(x − zᵢ)|`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bearings;

impl Measures for Bearings {
    const MEASUREMENT: Measurement = Measurement::Direction;

    fn outputs<const D: usize, const N: usize>(
        epoch: &SourceEpoch<D>,
        _c: &SVector<f64, D>,
        _alpha: Option<&[f64]>,
        _y0_index: usize,
        rows: &mut Vec<Vector<N>>,
        ys: &mut Vec<f64>,
    ) {
        for s in &epoch.sources {
            let y = s.direction.expect("validated: direction present");
            let pi = projection(&y);
            let pz = pi * s.position;
            for j in 0..D {
                rows.push(Vector::<N>::from_fn(|k, _| if k < D { pi[(j, k)] } else { 0.0 }));
                ys.push(pz[j]);
            }
        }
    }

    fn output_count<const D: usize>(l: usize) -> usize {
        l * D
    }

    fn reference<const D: usize>(_epoch: &SourceEpoch<D>, _alpha: Option<&[f64]>) -> SVector<f64, D> {
        SVector::zeros()
    }

    fn residual_m<const D: usize>(source: &Source<D>, x: &SVector<f64, D>) -> f64 {
        source.direction.map_or(f64::NAN, |y| (projection(&y) * (x - source.position)).norm())
    }
}

impl<const D: usize> OutputModel<D, D> for Direction {
    const NAME: &'static str = "direction";
    const ESTIMATES_VELOCITY_BIAS: bool = false;
    const STATE_SIZE: usize = D;
    const Y0_INDEX: usize = 0;
    type Measures = Bearings;

    fn state(x: &SVector<f64, D>, _a: &SVector<f64, D>, _c: &SVector<f64, D>) -> Vector<D> {
        *x
    }

    fn dynamics(u: &SVector<f64, D>, _c: &SVector<f64, D>, v: Matrix<D>) -> Dynamics<D> {
        Dynamics { a: Matrix::<D>::zeros(), u_bar: *u, v }
    }
}

impl<const D: usize, const N: usize> OutputModel<D, N> for DirectionVelocityBias {
    const NAME: &'static str = "direction_velocity_bias";
    const ESTIMATES_VELOCITY_BIAS: bool = true;
    const STATE_SIZE: usize = 2 * D;
    const Y0_INDEX: usize = 0;
    type Measures = Bearings;

    fn state(x: &SVector<f64, D>, a: &SVector<f64, D>, _c: &SVector<f64, D>) -> Vector<N> {
        Vector::<N>::from_fn(|k, _| if k < D { x[k] } else { a[k - D] })
    }

    fn dynamics(u: &SVector<f64, D>, _c: &SVector<f64, D>, v: Matrix<N>) -> Dynamics<N> {
        let mut a = Matrix::<N>::zeros();
        for j in 0..D {
            a[(j, D + j)] = 1.0;
        }
        let u_bar = Vector::<N>::from_fn(|k, _| if k < D { u[k] } else { 0.0 });
        Dynamics { a, u_bar, v }
    }
}

/// Bearings, unbiased velocity, 2-D.
pub type Direction2 = PositionObserver<Direction, 2, 2>;
/// Bearings, unbiased velocity, 3-D.
pub type Direction3 = PositionObserver<Direction, 3, 3>;
/// Bearings with velocity bias, 2-D.
pub type DirectionVelocityBias2 = PositionObserver<DirectionVelocityBias, 2, 4>;
/// Bearings with velocity bias, 3-D.
pub type DirectionVelocityBias3 = PositionObserver<DirectionVelocityBias, 3, 6>;
