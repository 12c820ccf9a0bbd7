//! Classical GNSS dilution of precision (GDOP, PDOP, TDOP, HDOP, VDOP) of a
//! pseudorange geometry, so users can compare the observer's diagnostics with
//! the numbers they know (docs/design.md §4).
//!
//! Owns [`dop`] and [`Dop`]. Pure math, allocation-free: the normal matrix is
//! accumulated in a fixed `(3 + MAX_CLOCK_GROUPS)²` for every dimension `D ≤ 3`,
//! packed onto the unknowns present (position, the clock groups seen), each
//! satellite's row on its `D + 1` non-zero entries.

use nalgebra::{SMatrix, SVector};

use crate::observer::epoch::MAX_CLOCK_GROUPS;
use crate::observer::linalg::spd_inverse_leading;

/// Room in the normal matrix: three position components and every clock.
const UNKNOWNS: usize = 3 + MAX_CLOCK_GROUPS;

/// Largest accepted condition number of the normal matrix `GᵀG`.
///
/// Why: the inverse carries a relative error of about `1e-16 · κ`, so above
/// `1e12` the DOPs would be wrong in their fourth digit. It is tested through
/// the cheap bound `κ ≤ trace(GᵀG) · trace((GᵀG)⁻¹) ≤ (D + 1)² κ`.
pub const MAX_CONDITION: f64 = 1e12;

/// Tolerance on `‖R Rᵀ − I‖` (Frobenius) for `local_frame` to be accepted as
/// a rotation. A frame built from `f64` trigonometry is orthonormal to
/// ~1e-15; `1e-6` only rejects frames that are not rotations at all.
pub const LOCAL_FRAME_TOLERANCE: f64 = 1e-6;

/// Most position unknowns (`D ≤ 3`): a row has at most `MAX_DIMENSION + 1` non-zeros.
const MAX_DIMENSION: usize = 3;

/// Dilution-of-precision factors (dimensionless: σ of the estimate per unit σ
/// of pseudorange noise, for unit-weight, uncorrelated ranges).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dop {
    /// `sqrt(trace((GᵀG)⁻¹))`: position and clock together.
    pub gdop: f64,
    /// `sqrt` of the trace of the position block.
    pub pdop: f64,
    /// `sqrt` of the clock element.
    pub tdop: f64,
    /// `sqrt(var_e + var_n)` in the local frame; `None` without a valid frame.
    pub hdop: Option<f64>,
    /// `sqrt(var_u)` in the local frame; `None` without a valid frame.
    pub vdop: Option<f64>,
}

/// DOPs of the pseudorange geometry seen from `position`.
///
/// The geometry matrix `G` has one row `[−eᵢᵀ, 1]` per satellite, `eᵢ` the
/// unit line of sight from `position` to satellite `i`; the DOPs are read off
/// `(GᵀG)⁻¹`. `local_frame` is a rotation whose rows are east, north, up (e.g.
/// [`crate::geodesy::enu_rotation`]); it is used only for `D = 3`, where
/// `HDOP`/`VDOP` come from `R Σ_pos Rᵀ`. For other `D`, or a frame that is not
/// finite and orthonormal to [`LOCAL_FRAME_TOLERANCE`], they are `None`.
///
/// Returns `None` when there are fewer than `D + 1` satellites, `D > 3`, any
/// input is non-finite (or a satellite's offset from `position` overflows), a
/// satellite coincides with `position` (its line of sight is undefined), or
/// `GᵀG` is singular or conditioned worse than [`MAX_CONDITION`] — e.g. every
/// satellite at one elevation, the pseudorange counterpart of the cone case of
/// [`super::uniqueness::uniqueness`]. Never panics.
pub fn dop<const D: usize>(
    position: &SVector<f64, D>,
    satellites: &[SVector<f64, D>],
    local_frame: Option<&SMatrix<f64, D, D>>,
) -> Option<Dop> {
    dop_with_clocks(position, satellites, None, 0, local_frame)
}

/// [`dop`] with several receiver clocks: satellite `i`'s range is biased by clock `clocks[i]`
/// (`< MAX_CLOCK_GROUPS`; `None`: one clock), each clock an unknown of `G` (row `[−eᵢᵀ, 1 at
/// its clock]`); TDOP and GDOP are of clock `reference`. `None` also with fewer satellites than
/// unknowns (`D` + the clocks seen).
pub fn dop_with_clocks<const D: usize>(
    position: &SVector<f64, D>,
    satellites: &[SVector<f64, D>],
    clocks: Option<&[usize]>,
    reference: usize,
    local_frame: Option<&SMatrix<f64, D, D>>,
) -> Option<Dop> {
    let clock_of = |i: usize| clocks.map_or(0, |c| c[i]);
    if clocks.is_some_and(|c| c.len() != satellites.len() || c.iter().any(|g| *g >= MAX_CLOCK_GROUPS)) {
        return None;
    }
    let mut seen = [false; MAX_CLOCK_GROUPS];
    (0..satellites.len()).for_each(|i| seen[clock_of(i)] = true);
    let clocks_seen = seen.iter().filter(|s| **s).count();
    if D > MAX_DIMENSION
        || reference >= MAX_CLOCK_GROUPS
        || !seen[reference]
        || satellites.len() < D + clocks_seen
        || !position.iter().all(|v| v.is_finite())
    {
        return None;
    }
    // The normal matrix packed onto the unknowns present — position, then the clock groups
    // seen in group order (`slot`) —, the rest left out: with room for every group, the rest
    // would be identity rows and columns, which change no number of the block's inverse
    // (`linalg::spd_inverse_leading`), only its cost.
    let mut slot = [0usize; MAX_CLOCK_GROUPS];
    let mut next = D;
    for (g, _) in seen.iter().enumerate().filter(|(_, s)| **s) {
        slot[g] = next;
        next += 1;
    }
    let mut normal = SMatrix::<f64, UNKNOWNS, UNKNOWNS>::zeros();
    for (i, z) in satellites.iter().enumerate() {
        let line_of_sight = z - position;
        // A non-finite satellite, or one whose offset overflows, is unusable.
        if !line_of_sight.iter().all(|v| v.is_finite()) {
            return None;
        }
        // Normalise by the largest component first so `norm()` can neither
        // overflow nor underflow; zero means the satellite is at `position`.
        let largest = line_of_sight.amax();
        if largest == 0.0 {
            return None;
        }
        let direction = line_of_sight / largest;
        let direction = direction / direction.norm();
        // `normal += row rowᵀ` for the row `[−eᵢᵀ, 1 at its clock]` on its D + 1 non-zero
        // entries alone (the products with its zeros would add exact zeros).
        let mut row = [0.0_f64; MAX_DIMENSION + 1];
        let mut at = [0usize; MAX_DIMENSION + 1];
        for k in 0..D {
            (row[k], at[k]) = (-direction[k], k);
        }
        (row[D], at[D]) = (1.0, slot[clock_of(i)]);
        for (b, rb) in at[..=D].iter().zip(&row[..=D]) {
            for (a, ra) in at[..=D].iter().zip(&row[..=D]) {
                normal[(*a, *b)] += ra * rb;
            }
        }
    }
    let covariance = spd_inverse_leading(&normal, next)?;

    let position_variance: f64 = (0..D).map(|k| covariance[(k, k)]).sum();
    let clock_variance = covariance[(slot[reference], slot[reference])];
    // trace(GᵀG) over the real block is Σ(|eᵢ|² + 1) = 2l.
    let trace_normal = 2.0 * satellites.len() as f64;
    let trace_inverse = position_variance + clock_variance;
    if !(trace_inverse.is_finite() && trace_normal * trace_inverse <= MAX_CONDITION) {
        return None;
    }
    // Each diagonal element of an SPD inverse is positive; the max() only
    // guards sqrt against a round-off sign on a conditioning we accepted.
    let (hdop, vdop) = match local_frame {
        Some(frame) if D == 3 && is_rotation(frame) => {
            let sigma_pos = SMatrix::<f64, D, D>::from_fn(|i, j| covariance[(i, j)]);
            let local = frame * sigma_pos * frame.transpose();
            (Some((local[(0, 0)] + local[(1, 1)]).max(0.0).sqrt()), Some(local[(2, 2)].max(0.0).sqrt()))
        }
        _ => (None, None),
    };
    Some(Dop {
        gdop: trace_inverse.max(0.0).sqrt(),
        pdop: position_variance.max(0.0).sqrt(),
        tdop: clock_variance.max(0.0).sqrt(),
        hdop,
        vdop,
    })
}

/// Whether `frame` is finite and orthonormal to [`LOCAL_FRAME_TOLERANCE`].
fn is_rotation<const D: usize>(frame: &SMatrix<f64, D, D>) -> bool {
    frame.iter().all(|v| v.is_finite())
        && (frame * frame.transpose() - SMatrix::<f64, D, D>::identity()).norm() <= LOCAL_FRAME_TOLERANCE
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesy::{Geodetic, enu_rotation, geodetic_to_ecef};
    use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};

    /// Agreement between two computations of the same DOP (relative).
    const DOP_TOL_REL: f64 = 1e-10;
    /// Satellite range used to place line-of-sight directions, metres.
    const RANGE_M: f64 = 2.0e7;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= DOP_TOL_REL * a.abs().max(b.abs()).max(1.0)
    }

    fn check_dop(case: &str, got: &Dop, expected: &Dop) {
        assert!(close(got.gdop, expected.gdop), "{case}: {got:?} vs {expected:?}");
        assert!(close(got.pdop, expected.pdop), "{case}: {got:?} vs {expected:?}");
        assert!(close(got.tdop, expected.tdop), "{case}: {got:?} vs {expected:?}");
        for (g, e) in [(got.hdop, expected.hdop), (got.vdop, expected.vdop)] {
            match (g, e) {
                (Some(g), Some(e)) => assert!(close(g, e), "{case}: {got:?} vs {expected:?}"),
                (None, None) => {}
                _ => panic!("{case}: {got:?} vs {expected:?}"),
            }
        }
    }

    /// Zenith plus three satellites on the horizon 120° apart, in ENU.
    ///
    /// By hand: GᵀG = [[3/2,0,0,0],[0,3/2,0,0],[0,0,1,−1],[0,0,−1,4]], whose
    /// inverse has var_e = var_n = 2/3, and from [[1,−1],[−1,4]]⁻¹ =
    /// [[4/3,1/3],[1/3,1/3]]: var_u = 4/3, var_t = 1/3. Hence GDOP = √3,
    /// PDOP = √(8/3), TDOP = √(1/3), HDOP = VDOP = √(4/3).
    fn textbook_enu_directions() -> [Vector3<f64>; 4] {
        let horizon = |azimuth_deg: f64| {
            let a = azimuth_deg.to_radians();
            Vector3::new(a.sin(), a.cos(), 0.0)
        };
        [Vector3::z(), horizon(0.0), horizon(120.0), horizon(240.0)]
    }

    fn textbook_expected() -> Dop {
        Dop {
            gdop: 3.0_f64.sqrt(),
            pdop: (8.0_f64 / 3.0).sqrt(),
            tdop: (1.0_f64 / 3.0).sqrt(),
            hdop: Some((4.0_f64 / 3.0).sqrt()),
            vdop: Some((4.0_f64 / 3.0).sqrt()),
        }
    }

    #[test]
    fn textbook_zenith_plus_three_on_horizon() {
        let sats = textbook_enu_directions().map(|e| RANGE_M * e);
        let got = dop(&Vector3::zeros(), &sats, Some(&Matrix3::identity())).unwrap();
        check_dop("ENU frame", &got, &textbook_expected());

        // The same geometry placed on the Earth and read in its ENU frame.
        let site = Geodetic { latitude_deg: 40.0, longitude_deg: -105.0, height_m: 1600.0 };
        let receiver = geodetic_to_ecef(&site);
        let rotation = enu_rotation(&site);
        let sats: Vec<_> =
            textbook_enu_directions().iter().map(|e| receiver + rotation.transpose() * (RANGE_M * e)).collect();
        let got = dop(&receiver, &sats, Some(&rotation)).unwrap();
        check_dop("ECEF with ENU frame", &got, &textbook_expected());

        // Extreme but finite scales give the same values: only directions count.
        for factor in [1e-300, 1e300] {
            let scaled = textbook_enu_directions().map(|e| factor * e);
            let got = dop(&Vector3::zeros(), &scaled, Some(&Matrix3::identity())).unwrap();
            check_dop("extreme scale", &got, &textbook_expected());
        }
    }

    /// Independent formula: GᵀG built row by row in a dynamic matrix and
    /// inverted by LU, against the padded-Cholesky path.
    fn reference<const D: usize>(x: &SVector<f64, D>, sats: &[SVector<f64, D>]) -> Dop {
        let g = DMatrix::from_fn(sats.len(), D + 1, |i, j| if j < D { -(sats[i] - x).normalize()[j] } else { 1.0 });
        let cov = (g.transpose() * &g).try_inverse().unwrap();
        let pos: f64 = (0..D).map(|k| cov[(k, k)]).sum();
        Dop { gdop: cov.trace().sqrt(), pdop: pos.sqrt(), tdop: cov[(D, D)].sqrt(), hdop: None, vdop: None }
    }

    #[test]
    fn agrees_with_independent_formula_and_ignores_order() {
        // A fixed, deterministic spread of directions (golden-angle spiral).
        let sats3: Vec<_> = (0..7)
            .map(|i| {
                let t = f64::from(i);
                let z = 0.1 + 0.85 * t / 6.0;
                let a = 2.399_963 * t;
                let h = (1.0 - z * z).sqrt();
                Vector3::new(1.0e6, 2.0e6, 6.0e6) + RANGE_M * Vector3::new(h * a.cos(), h * a.sin(), z)
            })
            .collect();
        let x3 = Vector3::new(1.0e6, 2.0e6, 6.0e6);
        let sats2: Vec<_> =
            (0..5).map(|i| 10.0 * Vector2::new((1.3 * f64::from(i)).cos(), (1.3 * f64::from(i)).sin())).collect();
        let x2 = Vector2::new(0.5, -0.2);

        let got3 = dop(&x3, &sats3, None).unwrap();
        check_dop("3D", &got3, &reference(&x3, &sats3));
        let got2 = dop(&x2, &sats2, None).unwrap();
        check_dop("2D", &got2, &reference(&x2, &sats2));

        let mut reversed3 = sats3.clone();
        reversed3.reverse();
        reversed3.rotate_left(2);
        check_dop("3D reordered", &dop(&x3, &reversed3, None).unwrap(), &got3);
        let mut reversed2 = sats2.clone();
        reversed2.swap(0, 3);
        check_dop("2D reordered", &dop(&x2, &reversed2, None).unwrap(), &got2);

        // Identities: GDOP² = PDOP² + TDOP², and a rotation keeps PDOP.
        assert!(close(got3.gdop.powi(2), got3.pdop.powi(2) + got3.tdop.powi(2)));
        let site = Geodetic { latitude_deg: 70.0, longitude_deg: 20.0, height_m: 0.0 };
        let with_frame = dop(&x3, &sats3, Some(&enu_rotation(&site))).unwrap();
        let (h, v) = (with_frame.hdop.unwrap(), with_frame.vdop.unwrap());
        assert!(close(h * h + v * v, got3.pdop.powi(2)));
    }

    #[test]
    fn none_when_unusable() {
        let x = Vector3::zeros();
        let sats = textbook_enu_directions().map(|e| RANGE_M * e);
        assert_eq!(dop(&x, &sats[..3], None), None, "too few (3D)");
        assert_eq!(dop(&x, &[] as &[Vector3<f64>], None), None, "none at all");
        let sats2 = [Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0)];
        assert_eq!(dop(&Vector2::zeros(), &sats2, None), None, "too few (2D)");

        // All at one elevation (a cone about "up"): GᵀG is singular.
        let cone: Vec<_> = (0..6)
            .map(|i| {
                let a = f64::from(i).to_radians() * 57.0;
                let el = 30.0_f64.to_radians();
                RANGE_M * Vector3::new(el.cos() * a.sin(), el.cos() * a.cos(), el.sin())
            })
            .collect();
        assert_eq!(dop(&x, &cone, None), None, "one elevation");

        let mut bad = sats.to_vec();
        bad.push(Vector3::new(f64::NAN, 1.0, 1.0));
        assert_eq!(dop(&x, &bad, None), None, "NaN satellite");
        assert_eq!(dop(&Vector3::new(f64::INFINITY, 0.0, 0.0), &sats, None), None, "inf position");
        let mut at_receiver = sats.to_vec();
        at_receiver.push(x);
        assert_eq!(dop(&x, &at_receiver, None), None, "satellite at receiver");
        let overflow = [Vector3::new(1.5e308, 0.0, 0.0); 4];
        assert_eq!(dop(&Vector3::new(-1.5e308, 0.0, 0.0), &overflow, None), None, "overflow");

        let four_d = [nalgebra::Vector4::<f64>::x(); 6];
        assert_eq!(dop(&nalgebra::Vector4::zeros(), &four_d, None), None, "D = 4");
    }

    #[test]
    fn local_dops_need_a_rotation_in_3d() {
        let sats = textbook_enu_directions().map(|e| RANGE_M * e);
        let x = Vector3::zeros();
        let plain = dop(&x, &sats, None).unwrap();
        assert_eq!((plain.hdop, plain.vdop), (None, None));
        let sheared = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let got = dop(&x, &sats, Some(&sheared)).unwrap();
        assert_eq!((got.hdop, got.vdop), (None, None), "not a rotation");
        let sats2 = [Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0), Vector2::new(-1.0, -1.0)];
        let got = dop(&Vector2::zeros(), &sats2, Some(&nalgebra::Matrix2::identity())).unwrap();
        assert_eq!((got.hdop, got.vdop), (None, None), "2D");
    }
}
