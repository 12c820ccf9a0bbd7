//! Source layouts: the near-field anchor rooms, and the degenerate geometries of
//! the paper's static uniqueness condition (Lemma "proposition", item 1).
//!
//! For a motionless body at x with sources zᵢ at distances dᵢ and unit vectors
//! rᵢ = (x − zᵢ)/dᵢ, the static observer is guaranteed to converge only if no w
//! satisfies d₁(1 + wᵀr₁) = … = d_l(1 + wᵀr_l), i.e. (zᵢ − z₁)ᵀw = dᵢ − d₁ has
//! no solution. Each generator below builds a layout whose defining property is
//! stated with the w that solves that system (or the reason it is degenerate),
//! so tests of the uniqueness verdicts know what to expect:
//!
//! | layout           | property                          | verdict expected        |
//! |------------------|-----------------------------------|-------------------------|
//! | [`equal_distance`] | all dᵢ equal                    | ambiguous, w = 0        |
//! | [`cone`]         | all zᵢ on one nappe, apex x       | ambiguous, w = μ / cos θ |
//! | [`coplanar`]     | all zᵢ in one hyperplane          | coplanar (rank G < n)   |
//! | [`minimal`]      | l = n + 1 affinely independent    | insufficient (l < n+2)  |
//!
//! The generators are generic over the dimension D where the geometry is
//! (in 2D a "plane" is a line and a "cone" is a pair of rays). Randomness comes
//! only from the `Rng` passed in.

use std::ops::RangeInclusive;

use nalgebra::{SVector, Vector2, Vector3};

use super::{Rng, SimError};

/// Inside dimensions of the 3D anchor room (m): x = length, y = width, z = height.
pub const ROOM_3D_SIZE_M: [f64; 3] = [10.0, 8.0, 3.0];
/// Inside dimensions of the 2D anchor room (m).
pub const ROOM_2D_SIZE_M: [f64; 2] = [10.0, 8.0];

/// Eight anchors in a 10 m × 8 m × 3 m room (floor corner at the origin):
/// four high near the corners, four on the walls, at deliberately uneven
/// heights and offsets so that no symmetry makes the geometry special.
///
/// The set is non-coplanar (any four of the corner ones already are) and,
/// for a body anywhere in the room's interior, generic for the uniqueness test.
pub fn room_anchors_3d() -> Vec<Vector3<f64>> {
    vec![
        Vector3::new(0.10, 0.10, 2.90),
        Vector3::new(9.90, 0.15, 2.50),
        Vector3::new(9.85, 7.90, 2.85),
        Vector3::new(0.15, 7.85, 2.40),
        Vector3::new(5.20, 0.05, 0.35),
        Vector3::new(9.95, 3.70, 1.20),
        Vector3::new(4.60, 7.95, 0.60),
        Vector3::new(0.05, 4.30, 1.60),
    ]
}

/// Six anchors on the walls of a 10 m × 8 m room (corner at the origin),
/// unevenly spaced for the same reason as [`room_anchors_3d`].
pub fn room_anchors_2d() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(0.0, 1.5),
        Vector2::new(0.0, 6.2),
        Vector2::new(4.7, 8.0),
        Vector2::new(10.0, 6.6),
        Vector2::new(10.0, 2.1),
        Vector2::new(3.9, 0.0),
    ]
}

/// `l` sources at exactly `radius_m` from `center`, in directions uniform on the
/// sphere. Degenerate: w = 0 solves the uniqueness system.
pub fn equal_distance<const D: usize>(
    center: &SVector<f64, D>,
    radius_m: f64,
    l: usize,
    rng: &mut Rng,
) -> Result<Vec<SVector<f64, D>>, SimError> {
    positive("radius_m", radius_m)?;
    Ok((0..l).map(|_| center + radius_m * rng.unit_vector::<D>()).collect())
}

/// `l` sources on one nappe of the circular cone with apex `apex`, axis `axis`
/// and half-angle `half_angle_deg`:
///
///   zᵢ = apex + dᵢ·(cos θ · μ + sin θ · eᵢ),   μ = axis/|axis|, eᵢ ⟂ μ unit,
///
/// so the nappe opens from the apex **in the direction of `axis`** (μ points from
/// the body towards the sources; for GNSS with μ = up this is "all satellites at
/// elevation 90° − θ"). Distances dᵢ are uniform in `distances_m`, directions eᵢ
/// uniform around the axis (in 2D: either edge of the sector at random).
///
/// Degenerate: with rᵢ = −(cos θ μ + sin θ eᵢ), w = μ / cos θ gives wᵀrᵢ = −1,
/// so every dᵢ(1 + wᵀrᵢ) is 0. (The paper prints μ / sin θ, which is right only
/// when θ is the elevation, i.e. the angle from the plane ⟂ μ.)
pub fn cone<const D: usize>(
    apex: &SVector<f64, D>,
    axis: &SVector<f64, D>,
    half_angle_deg: f64,
    distances_m: RangeInclusive<f64>,
    l: usize,
    rng: &mut Rng,
) -> Result<Vec<SVector<f64, D>>, SimError> {
    if D < 2 {
        return Err(SimError::InvalidLayout {
            parameter: "dimension",
            value: D as f64,
            reason: "a cone needs at least two dimensions",
        });
    }
    let mu = unit("axis", axis)?;
    if !(half_angle_deg > 0.0 && half_angle_deg < 90.0) {
        return Err(SimError::InvalidLayout {
            parameter: "half_angle_deg",
            value: half_angle_deg,
            reason: "must be strictly between 0 and 90",
        });
    }
    let (d_min_m, d_max_m) = distance_bounds(&distances_m)?;
    let (sin_t, cos_t) = half_angle_deg.to_radians().sin_cos();
    Ok((0..l)
        .map(|_| {
            let d_m = rng.uniform_in(d_min_m, d_max_m);
            let e = perpendicular_unit(&mu, rng);
            apex + d_m * (cos_t * mu + sin_t * e)
        })
        .collect())
}

/// `l` sources in the hyperplane through `point_on_plane` with normal `normal`
/// (a plane in 3D, a line in 2D): uniform in the cube of half-side `extent_m`
/// about the point, projected onto the plane. Degenerate: rank G < n.
pub fn coplanar<const D: usize>(
    point_on_plane: &SVector<f64, D>,
    normal: &SVector<f64, D>,
    extent_m: f64,
    l: usize,
    rng: &mut Rng,
) -> Result<Vec<SVector<f64, D>>, SimError> {
    let nu = unit("normal", normal)?;
    positive("extent_m", extent_m)?;
    Ok((0..l)
        .map(|_| {
            let offset = SVector::<f64, D>::from_fn(|_, _| rng.uniform_in(-extent_m, extent_m));
            point_on_plane + offset - nu.dot(&offset) * nu
        })
        .collect())
}

/// n + 1 = D + 1 affinely independent sources in the cube of half-side
/// `spread_m` about `center`: the fewest that fix a static position up to the
/// clock bias, one short of the paper's l ≥ n + 2.
///
/// Independence is not left to chance: a draw is rejected unless every
/// Gram–Schmidt residual of the differences zᵢ − z₀ exceeds a tenth of
/// `spread_m`, so the simplex is never a sliver.
pub fn minimal<const D: usize>(
    center: &SVector<f64, D>,
    spread_m: f64,
    rng: &mut Rng,
) -> Result<Vec<SVector<f64, D>>, SimError> {
    positive("spread_m", spread_m)?;
    loop {
        let points: Vec<SVector<f64, D>> =
            (0..=D).map(|_| center + SVector::<f64, D>::from_fn(|_, _| rng.uniform_in(-spread_m, spread_m))).collect();
        let differences: Vec<SVector<f64, D>> = points[1..].iter().map(|p| p - points[0]).collect();
        if min_gram_schmidt_residual(&differences) > 0.1 * spread_m {
            return Ok(points);
        }
    }
}

/// The smallest norm left when each vector is orthogonalised against the
/// previous ones: zero exactly when the vectors are linearly dependent, and a
/// length (m) that says how far from dependent they are.
pub fn min_gram_schmidt_residual<const D: usize>(vectors: &[SVector<f64, D>]) -> f64 {
    let mut basis: Vec<SVector<f64, D>> = Vec::with_capacity(vectors.len());
    let mut smallest = f64::INFINITY;
    for v in vectors {
        let mut residual = *v;
        // Two passes: classical Gram–Schmidt loses orthogonality once; twice is enough.
        for _ in 0..2 {
            for q in &basis {
                residual -= q.dot(&residual) * q;
            }
        }
        let norm = residual.norm();
        smallest = smallest.min(norm);
        if norm > 0.0 {
            basis.push(residual / norm);
        }
    }
    smallest
}

/// A unit vector uniform among those perpendicular to the unit vector `mu`.
fn perpendicular_unit<const D: usize>(mu: &SVector<f64, D>, rng: &mut Rng) -> SVector<f64, D> {
    loop {
        let v = rng.unit_vector::<D>();
        let p = v - mu.dot(&v) * mu;
        let norm = p.norm();
        // Rejecting near-parallel draws keeps the normalisation well conditioned.
        if norm > 1e-6 {
            return p / norm;
        }
    }
}

fn positive(parameter: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidLayout { parameter, value, reason: "must be positive and finite" })
    }
}

fn unit<const D: usize>(parameter: &'static str, v: &SVector<f64, D>) -> Result<SVector<f64, D>, SimError> {
    let norm = v.norm();
    if norm.is_finite() && norm > 0.0 {
        Ok(v / norm)
    } else {
        Err(SimError::InvalidLayout {
            parameter,
            value: norm,
            reason: "must be a finite non-zero vector (its norm is shown)",
        })
    }
}

fn distance_bounds(distances_m: &RangeInclusive<f64>) -> Result<(f64, f64), SimError> {
    let (lo, hi) = (*distances_m.start(), *distances_m.end());
    positive("distances_m.start", lo)?;
    positive("distances_m.end", hi)?;
    if hi < lo {
        return Err(SimError::InvalidLayout {
            parameter: "distances_m.end",
            value: hi,
            reason: "must not be below the start of the range",
        });
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round-off allowance for near-field geometry (m): lengths of ~10 m.
    const GEOMETRY_TOL_M: f64 = 1e-12;

    /// Residual (m) of the uniqueness system (zᵢ − z₁)ᵀw = dᵢ − d₁ at a given w.
    fn uniqueness_residual<const D: usize>(
        body: &SVector<f64, D>,
        sources: &[SVector<f64, D>],
        w: &SVector<f64, D>,
    ) -> f64 {
        let d1 = (body - sources[0]).norm();
        sources[1..].iter().map(|z| ((z - sources[0]).dot(w) - ((body - z).norm() - d1)).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn room_layouts_are_inside_and_non_degenerate() {
        let anchors = room_anchors_3d();
        assert_eq!(anchors.len(), 8);
        for a in &anchors {
            for k in 0..3 {
                assert!((0.0..=ROOM_3D_SIZE_M[k]).contains(&a[k]));
            }
        }
        let diffs: Vec<_> = anchors[1..].iter().map(|a| a - anchors[0]).collect();
        // Far from coplanar: a residual of tens of centimetres at least.
        assert!(min_gram_schmidt_residual(&diffs[..3]) > 0.3);
        let anchors_2d = room_anchors_2d();
        assert_eq!(anchors_2d.len(), 6);
        for a in &anchors_2d {
            assert!((0.0..=ROOM_2D_SIZE_M[0]).contains(&a.x));
            assert!((0.0..=ROOM_2D_SIZE_M[1]).contains(&a.y));
        }
        // At a generic body point the room is not degenerate: w = 0 fails by metres.
        let body = Vector3::new(3.7, 4.6, 1.2);
        assert!(uniqueness_residual(&body, &anchors, &Vector3::zeros()) > 0.5);
    }

    #[test]
    fn equal_distance_has_equal_distances() {
        let mut rng = Rng::seed_from(11);
        let center = Vector3::new(1.0, 2.0, 3.0);
        let sources = equal_distance(&center, 6.0, 8, &mut rng).unwrap();
        assert_eq!(sources.len(), 8);
        for z in &sources {
            assert!(((z - center).norm() - 6.0).abs() < GEOMETRY_TOL_M);
        }
        assert!(uniqueness_residual(&center, &sources, &Vector3::zeros()) < 1e-12);
        let sources_2d = equal_distance(&Vector2::new(0.0, 0.0), 3.0, 5, &mut rng).unwrap();
        for z in &sources_2d {
            assert!((z.norm() - 3.0).abs() < GEOMETRY_TOL_M);
        }
        assert!(equal_distance(&center, 0.0, 3, &mut rng).is_err());
    }

    #[test]
    fn cone_sources_make_the_half_angle_and_satisfy_w_mu_over_cos() {
        let mut rng = Rng::seed_from(12);
        let apex = Vector3::new(3.0, 4.0, 1.0);
        let axis = Vector3::new(0.2, -0.1, 1.0);
        let mu = axis.normalize();
        let theta_deg: f64 = 50.0;
        let sources = cone(&apex, &axis, theta_deg, 3.0..=9.0, 8, &mut rng).unwrap();
        let mut distances = Vec::new();
        for z in &sources {
            let d = z - apex;
            // Angle from the axis (on the +μ nappe, so never 180° − θ).
            let angle_deg = (d.dot(&mu) / d.norm()).acos().to_degrees();
            assert!((angle_deg - theta_deg).abs() < 1e-10, "{angle_deg}");
            assert!((3.0..=9.0).contains(&d.norm()));
            distances.push(d.norm());
        }
        // Distances differ, so this is not the equal-distance case in disguise.
        let spread =
            distances.iter().cloned().fold(f64::MIN, f64::max) - distances.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread > 1.0);
        let w = mu / theta_deg.to_radians().cos();
        assert!(uniqueness_residual(&apex, &sources, &w) < 1e-12);
        // The paper's μ / sin θ does not solve it for θ ≠ 45°.
        let w_paper = mu / theta_deg.to_radians().sin();
        assert!(uniqueness_residual(&apex, &sources, &w_paper) > 1e-2);

        // 2D: the sources lie on the two edges of the sector.
        let apex2 = Vector2::new(0.0, 0.0);
        let axis2 = Vector2::new(0.0, 1.0);
        let s2 = cone(&apex2, &axis2, 30.0, 2.0..=5.0, 6, &mut rng).unwrap();
        for z in &s2 {
            assert!(((z.y / z.norm()).acos().to_degrees() - 30.0).abs() < 1e-10);
        }
        let w2 = axis2 / 30f64.to_radians().cos();
        assert!(uniqueness_residual(&apex2, &s2, &w2) < 1e-12);

        assert!(cone(&apex, &Vector3::zeros(), 30.0, 1.0..=2.0, 3, &mut rng).is_err());
        assert!(cone(&apex, &axis, 90.0, 1.0..=2.0, 3, &mut rng).is_err());
        assert!(cone(&apex, &axis, 30.0, 2.0..=1.0, 3, &mut rng).is_err());
    }

    #[test]
    fn coplanar_sources_lie_in_the_plane() {
        let mut rng = Rng::seed_from(13);
        let p = Vector3::new(5.0, 4.0, 2.9);
        let normal = Vector3::new(0.1, 0.0, 1.0);
        let sources = coplanar(&p, &normal, 5.0, 8, &mut rng).unwrap();
        let nu = normal.normalize();
        for z in &sources {
            assert!((z - p).dot(&nu).abs() < GEOMETRY_TOL_M);
        }
        // Rank of the differences is exactly 2: the third residual vanishes.
        let diffs: Vec<_> = sources[1..].iter().map(|z| z - sources[0]).collect();
        assert!(min_gram_schmidt_residual(&diffs[..2]) > 0.1);
        assert!(min_gram_schmidt_residual(&diffs) < 1e-12);
    }

    #[test]
    fn minimal_is_n_plus_one_independent_sources() {
        let mut rng = Rng::seed_from(14);
        let c = Vector3::new(3.0, 3.0, 1.0);
        let sources = minimal(&c, 5.0, &mut rng).unwrap();
        assert_eq!(sources.len(), 4);
        let diffs: Vec<_> = sources[1..].iter().map(|z| z - sources[0]).collect();
        assert!(min_gram_schmidt_residual(&diffs) > 0.5);
        let s2 = minimal(&Vector2::new(0.0, 0.0), 5.0, &mut rng).unwrap();
        assert_eq!(s2.len(), 3);
    }

    #[test]
    fn layouts_are_reproducible_for_a_seed() {
        let make = || {
            let mut rng = Rng::seed_from(99);
            cone(&Vector3::zeros(), &Vector3::z(), 40.0, 1.0..=2.0, 5, &mut rng).unwrap()
        };
        assert_eq!(make(), make());
    }
}
