//! WGS-84 geodesy, the one copy the crate has: ECEF ⇄ geodetic coordinates, the local
//! east-north-up frame ([`enu_rotation`], [`LocalHorizon`]), elevation/azimuth of a satellite
//! and the elevation mask, and the EGM96 geoid (heights above mean sea level). The simulator
//! places receivers and masks satellites with it, the RINEX reduction evaluates delays with it,
//! and the diagnostics express DOPs and fixes in the local frame with it.
//!
//! The bottom of the math core: it uses no other module of the crate. Pure math; non-finite
//! input gives non-finite output, never a panic.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis, metres.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// Semi-minor axis `b = a(1 − f)`, metres.
const WGS84_B_M: f64 = WGS84_A_M * (1.0 - WGS84_F);
/// First eccentricity squared `e² = f(2 − f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
const E2: f64 = WGS84_E2;

/// Elevation mask used when none is given (degrees), by the simulator and the RINEX reduction
/// alike: the usual receiver default, below which multipath and the troposphere make real
/// ranges unreliable.
pub const DEFAULT_ELEVATION_MASK_DEG: f64 = 10.0;
/// Second eccentricity squared `e'² = e²/(1 − e²)`.
const EP2: f64 = E2 / (1.0 - E2);

/// Bowring iterations are stopped when the latitude moves by less than this
/// (radians; 1e-14 rad is 6e-8 m on the surface, 3e-7 m at GNSS altitude).
const LATITUDE_CONVERGENCE_RAD: f64 = 1e-14;
/// Hard cap on iterations. Bowring's iteration converges in 2–3 steps from
/// the surface to beyond GNSS altitudes; the cap only bounds pathological
/// (deep-interior or non-finite) input.
const MAX_ITERATIONS: usize = 16;

/// Geodetic coordinates on the WGS-84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude, degrees, in [−90, 90].
    pub latitude_deg: f64,
    /// Longitude, degrees, in (−180, 180].
    pub longitude_deg: f64,
    /// Height above the ellipsoid, metres.
    pub height_m: f64,
}

/// ECEF (metres) to geodetic, by Bowring's iteration on the parametric
/// latitude, iterated to convergence (so it is exact, not Bowring's one-step
/// approximation): better than 1e-6 m from the surface to GNSS altitudes.
///
/// Special points: on the polar axis the longitude is 0 and the latitude
/// ±90°; at the Earth's centre the result is latitude 0, longitude 0,
/// height −a. Within ~43 km of the centre (inside the evolute of the meridian
/// ellipse, `e²a` across) several normals pass through a point and the
/// geodetic latitude is not unique; one of them is returned.
pub fn ecef_to_geodetic(ecef: &Vector3<f64>) -> Geodetic {
    let p = ecef.x.hypot(ecef.y);
    let z = ecef.z.abs();
    let longitude = ecef.y.atan2(ecef.x);

    // Parametric latitude β and geodetic latitude φ, on the northern half;
    // the sign of z is restored at the end so the poles are symmetric.
    let mut beta = z.atan2((1.0 - WGS84_F) * p);
    let mut phi = beta;
    for _ in 0..MAX_ITERATIONS {
        let (sin_b, cos_b) = beta.sin_cos();
        // max(0): near the centre the denominator turns negative and atan2
        // would leave [0, π/2]; clamping keeps φ a valid normal's latitude.
        let next = (z + EP2 * WGS84_B_M * sin_b.powi(3)).atan2((p - E2 * WGS84_A_M * cos_b.powi(3)).max(0.0));
        let moved = (next - phi).abs();
        phi = next;
        beta = ((1.0 - WGS84_F) * phi.sin()).atan2(phi.cos());
        // NaN input stops here too: it can never converge.
        if moved <= LATITUDE_CONVERGENCE_RAD || moved.is_nan() {
            break;
        }
    }
    let (sin_phi, cos_phi) = phi.sin_cos();
    // h = p cos φ + z sin φ − a √(1 − e² sin² φ): well conditioned at every
    // latitude, unlike p/cos φ − N near the poles or z/sin φ − N(1−e²) near
    // the equator.
    let height_m = p * cos_phi + z * sin_phi - WGS84_A_M * (1.0 - E2 * sin_phi * sin_phi).sqrt();
    Geodetic { latitude_deg: phi.to_degrees().copysign(ecef.z), longitude_deg: longitude.to_degrees(), height_m }
}

/// The EGM96 geoid undulation `N` at a point (metres of the geoid above the WGS-84
/// ellipsoid): the height above mean sea level is `h − N`. Interpolated (bicubic,
/// [`geoid_cubic`]) in NGA's 15′ grid of the degree-360 synthesis, `src/geoid/egm96-15.i16`
/// (721 × 1440 nodes, 5 mm units, 2 MB embedded; how it was made and checked:
/// `src/geoid/README.md`). Against the full synthesis (the `egm96` crate, ~1 ms a point) at
/// 20 000 uniformly random points on the sphere (`cargo run --release --example geoid_grid --
/// --statistics`): RMS 7.3 mm, max 0.15 m (the worst in the
/// steepest geoid, the Andes and the trenches); the tests hold RMS < 1 cm and max < 0.25 m on
/// 2 000 of them, and NGA's own interpolation check values to 1 cm. About 20 ns a call, so
/// every fix computes it afresh. `None` for non-finite input; latitudes beyond ±90° are
/// clamped, longitudes taken modulo 360°.
pub fn geoid_undulation_m(latitude_deg: f64, longitude_deg: f64) -> Option<f64> {
    if !(latitude_deg.is_finite() && longitude_deg.is_finite()) {
        return None;
    }
    Some(geoid_cubic(latitude_deg.clamp(-90.0, 90.0), longitude_deg.rem_euclid(360.0)))
}

/// The 15′ EGM96 grid: [`GEOID_ROWS`] rows from 90° N to 90° S, [`GEOID_COLS`] columns from
/// 0° E eastwards (360° not repeated), each node `round(N / GEOID_UNIT_M)` as a little-endian
/// i16 (`src/geoid/README.md`).
static GEOID_GRID: &[u8; 2 * GEOID_ROWS * GEOID_COLS] = include_bytes!("geoid/egm96-15.i16");
const GEOID_ROWS: usize = 721;
const GEOID_COLS: usize = 1440;
/// Grid spacing (degrees).
const GEOID_STEP_DEG: f64 = 0.25;
/// The stored unit (m): quantisation ≤ 2.5 mm.
const GEOID_UNIT_M: f64 = 0.005;

/// Node `(row, col)` of the grid in metres, for any row in −1…GEOID_ROWS (across a pole, a
/// row continues on the opposite meridian) and any column (modulo the circle).
fn geoid_node(row: isize, col: isize) -> f64 {
    let last = GEOID_ROWS as isize - 1;
    let (row, col) = match row {
        r if r < 0 => (-r, col + GEOID_COLS as isize / 2),
        r if r > last => (2 * last - r, col + GEOID_COLS as isize / 2),
        r => (r, col),
    };
    let i = 2 * (row as usize * GEOID_COLS + col.rem_euclid(GEOID_COLS as isize) as usize);
    f64::from(i16::from_le_bytes([GEOID_GRID[i], GEOID_GRID[i + 1]])) * GEOID_UNIT_M
}

/// Catmull–Rom cubic convolution weights (Keys 1981, `a = −½`) of the four nodes around a
/// point at fraction `t` ∈ [0, 1] between the middle two: exact at nodes, C¹, third order.
fn cubic_weights(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [0.5 * (-t3 + 2.0 * t2 - t), 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0), 0.5 * (-3.0 * t3 + 4.0 * t2 + t), 0.5 * (t3 - t2)]
}

/// Bicubic interpolation of the grid at latitude ∈ [−90, 90], longitude ∈ [0, 360): the 4 × 4
/// nodes around the point, Catmull–Rom weights in each direction.
fn geoid_cubic(latitude_deg: f64, longitude_deg: f64) -> f64 {
    let y = (90.0 - latitude_deg) / GEOID_STEP_DEG;
    let x = longitude_deg / GEOID_STEP_DEG;
    // At 90° S the point is the end of the last interval, not the start of one past it.
    let row = (y.floor() as isize).min(GEOID_ROWS as isize - 2);
    let col = x.floor() as isize;
    let (wy, wx) = (cubic_weights(y - row as f64), cubic_weights(x - col as f64));
    let mut n = 0.0;
    for (i, wy) in wy.iter().enumerate() {
        let r = row - 1 + i as isize;
        let along: f64 = wx.iter().enumerate().map(|(j, wx)| wx * geoid_node(r, col - 1 + j as isize)).sum();
        n += wy * along;
    }
    n
}

/// Geodetic to ECEF, metres.
pub fn geodetic_to_ecef(g: &Geodetic) -> Vector3<f64> {
    let (sin_phi, cos_phi) = g.latitude_deg.to_radians().sin_cos();
    let (sin_lambda, cos_lambda) = g.longitude_deg.to_radians().sin_cos();
    // Prime-vertical radius of curvature N(φ).
    let n = WGS84_A_M / (1.0 - E2 * sin_phi * sin_phi).sqrt();
    Vector3::new(
        (n + g.height_m) * cos_phi * cos_lambda,
        (n + g.height_m) * cos_phi * sin_lambda,
        (n * (1.0 - E2) + g.height_m) * sin_phi,
    )
}

/// The ECEF → local rotation at `g`: rows east, north, up (up = ellipsoid
/// normal).
pub fn enu_rotation(g: &Geodetic) -> Matrix3<f64> {
    let (sin_phi, cos_phi) = g.latitude_deg.to_radians().sin_cos();
    let (sin_lambda, cos_lambda) = g.longitude_deg.to_radians().sin_cos();
    Matrix3::new(
        -sin_lambda,
        cos_lambda,
        0.0,
        -sin_phi * cos_lambda,
        -sin_phi * sin_lambda,
        cos_phi,
        cos_phi * cos_lambda,
        cos_phi * sin_lambda,
        sin_phi,
    )
}

/// `point − reference` in the east-north-up frame at `reference`, metres.
pub fn ecef_to_enu(reference: &Vector3<f64>, point: &Vector3<f64>) -> Vector3<f64> {
    enu_rotation(&ecef_to_geodetic(reference)) * (point - reference)
}

/// Elevation (degrees, [−90, 90]) and azimuth (degrees clockwise from north,
/// [0, 360)) of `satellite` seen from `receiver`, both ECEF metres. A
/// satellite at the receiver gives (0, 0).
pub fn elevation_azimuth_deg(receiver: &Vector3<f64>, satellite: &Vector3<f64>) -> (f64, f64) {
    elevation_azimuth_of_enu_deg(&ecef_to_enu(receiver, satellite))
}

/// Elevation and azimuth (degrees, as [`elevation_azimuth_deg`]) of a line of sight given in
/// the local east-north-up frame: with the rotation of the receiver's frame computed once,
/// `elevation_azimuth_of_enu_deg(&(r * (satellite − receiver)))` is `elevation_azimuth_deg`
/// to the bit, without a geodetic conversion per satellite.
pub fn elevation_azimuth_of_enu_deg(enu: &Vector3<f64>) -> (f64, f64) {
    let elevation = enu.z.atan2(enu.x.hypot(enu.y)).to_degrees();
    let azimuth = enu.x.atan2(enu.y).to_degrees();
    // rem_euclid maps −0.0 and tiny negatives into [0, 360); a value that
    // rounds up to 360 is folded back.
    let azimuth = azimuth.rem_euclid(360.0);
    (elevation, if azimuth >= 360.0 { 0.0 } else { azimuth })
}

/// The local east-north-up frame at a point: its origin and the rotation into it (rows east,
/// north, up; up is the ellipsoid normal, not the geocentric direction, which differs by up to
/// 0.19°). Cheap to copy; build it once per receiver position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalHorizon {
    origin_m: Vector3<f64>,
    ecef_to_enu: Matrix3<f64>,
}

impl LocalHorizon {
    /// The horizon at a geodetic point.
    pub fn from_geodetic(g: &Geodetic) -> Self {
        Self { origin_m: geodetic_to_ecef(g), ecef_to_enu: enu_rotation(g) }
    }

    /// The horizon at an ECEF point.
    pub fn at(position_m: &Vector3<f64>) -> Self {
        Self { origin_m: *position_m, ecef_to_enu: enu_rotation(&ecef_to_geodetic(position_m)) }
    }

    /// The origin (ECEF, m).
    pub fn origin_m(&self) -> Vector3<f64> {
        self.origin_m
    }

    /// The ellipsoidal normal (ECEF unit vector).
    pub fn up(&self) -> Vector3<f64> {
        self.ecef_to_enu.row(2).transpose()
    }

    /// Rotation taking ECEF vectors to (east, north, up).
    pub fn ecef_to_enu(&self) -> Matrix3<f64> {
        self.ecef_to_enu
    }

    /// ECEF position of a point given in local ENU coordinates (m) about the origin.
    pub fn enu_to_ecef(&self, enu_m: &Vector3<f64>) -> Vector3<f64> {
        self.origin_m + self.ecef_to_enu.transpose() * enu_m
    }

    /// Elevation of `target_m` (ECEF) above the local horizon plane (degrees, −90…90). A
    /// target at the origin itself has elevation 0 by convention.
    pub fn elevation_deg(&self, target_m: &Vector3<f64>) -> f64 {
        let line_of_sight = target_m - self.origin_m;
        let distance_m = line_of_sight.norm();
        if distance_m == 0.0 {
            return 0.0;
        }
        // Clamped so round-off can never push asin outside its domain.
        (self.up().dot(&line_of_sight) / distance_m).clamp(-1.0, 1.0).asin().to_degrees()
    }

    /// Whether `target_m` is at or above the elevation mask.
    pub fn is_visible(&self, target_m: &Vector3<f64>, mask_deg: f64) -> bool {
        self.elevation_deg(target_m) >= mask_deg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round-trip tolerance, metres (the brief's accuracy target).
    const ROUND_TRIP_TOL_M: f64 = 1e-6;
    /// Tolerance against the brief's approximate station coordinates. NYA1:
    /// half a unit in the last of its 4 decimals. 0759: its longitude is off
    /// by 1.3e-5° (1.2 m) from `atan2(y, x)` of its own ECEF, and its height
    /// by 1.6 m from what three independent methods agree on, so the brief's
    /// values are only trusted to ~2 m there.
    const NYA1_LAT_LON_TOL_DEG: f64 = 1e-4;
    const NYA1_HEIGHT_TOL_M: f64 = 0.5;
    const GEONET_LAT_LON_TOL_DEG: f64 = 2e-5;
    const GEONET_HEIGHT_TOL_M: f64 = 2.0;
    /// Tolerance against the golden values in [`STATIONS`].
    const GOLDEN_DEG_TOL: f64 = 1e-9;
    const GOLDEN_HEIGHT_TOL_M: f64 = 1e-4;
    /// Tolerance against the independent closed-form reference below, which
    /// agrees with this iteration to round-off.
    const REFERENCE_DEG_TOL: f64 = 1e-10;
    const REFERENCE_HEIGHT_TOL_M: f64 = 1e-6;

    /// Distance between two geodetic points, metres, via ECEF.
    fn distance_m(a: &Geodetic, b: &Geodetic) -> f64 {
        (geodetic_to_ecef(a) - geodetic_to_ecef(b)).norm()
    }

    #[test]
    fn geoid_matches_ngas_published_check_values() {
        // NGA's EGM96 test points for its interpolation program F477 (file outintpt.dat):
        // latitude, longitude (degrees east), undulation (m).
        let checks = [
            (38.628_155, 269.779_155, -31.628),
            (-14.621_217, 305.021_114, -2.969),
            (46.874_319, 102.448_729, -43.575),
            (-23.617_446, 133.874_712, 15.871),
            (38.625_473, 359.999_500, 50.066),
            (-0.466_744, 0.002_300, 17.329),
        ];
        for (lat, lon, expected) in checks {
            let n = geoid_undulation_m(lat, lon).unwrap();
            assert!((n - expected).abs() < 0.01, "({lat}, {lon}): {n} m, NGA {expected} m");
            // Longitude in (−180, 180] gives the same.
            let wrapped = geoid_undulation_m(lat, if lon > 180.0 { lon - 360.0 } else { lon }).unwrap();
            assert!((wrapped - n).abs() < 1e-9);
        }
        assert_eq!(geoid_undulation_m(f64::NAN, 0.0), None);
        assert_eq!(geoid_undulation_m(0.0, f64::INFINITY), None);
        assert!(geoid_undulation_m(90.0, 0.0).is_some() && geoid_undulation_m(-95.0, 0.0).is_some());
        // The poles are one value whatever the longitude.
        for pole in [90.0, -90.0] {
            let n = geoid_undulation_m(pole, 0.0).unwrap();
            for lon in [-179.0, -45.0, 33.3, 180.0] {
                assert!((geoid_undulation_m(pole, lon).unwrap() - n).abs() < 1e-9, "{pole} {lon}");
            }
        }
    }

    /// The grid against the full degree-360 synthesis (the `egm96` crate, a dev-dependency) at
    /// uniformly random points on the sphere, the poles and the grid's seam: the bounds the doc
    /// of [`geoid_undulation_m`] states.
    #[test]
    fn geoid_grid_matches_the_synthesis() {
        let mut state: u64 = 0x2545_F491_4F6C_DD1D;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut points: Vec<(f64, f64)> = vec![(90.0, 0.0), (-90.0, 0.0), (0.0, 0.0), (0.1, -0.1), (0.1, 359.99)];
        for _ in 0..2000 {
            let lat = (2.0 * uniform() - 1.0).asin().to_degrees();
            points.push((lat, 360.0 * uniform() - 180.0));
        }
        let (mut worst, mut sum_sq): (f64, f64) = (0.0, 0.0);
        for &(lat, lon) in &points {
            let d = geoid_undulation_m(lat, lon).unwrap() - egm96::egm96_compute_altitude_offset(lat, lon);
            worst = worst.max(d.abs());
            sum_sq += d * d;
        }
        let rms = (sum_sq / points.len() as f64).sqrt();
        assert!(rms < 0.01 && worst < 0.25, "grid vs synthesis: RMS {rms} m, max {worst} m");
        // The grid's nodes themselves are the synthesis up to the 2.5 mm quantisation.
        for (lat, lon) in [(35.25, 139.5), (-14.5, 305.0), (78.75, 11.75)] {
            let d = geoid_undulation_m(lat, lon).unwrap() - egm96::egm96_compute_altitude_offset(lat, lon);
            assert!(d.abs() <= 0.5 * GEOID_UNIT_M + 1e-9, "node ({lat}, {lon}): {d} m");
        }
    }

    #[test]
    fn round_trips() {
        for latitude_deg in [-90.0, -89.9999, -60.0, -30.0, -1e-7, 0.0, 1e-7, 0.3, 45.0, 78.93, 89.999_999, 90.0] {
            for longitude_deg in [-179.9, -90.0, 0.0, 11.8653, 139.6, 180.0] {
                for height_m in [-5_000.0, -30.0, 0.0, 84.0, 8_848.0, 4.0e5, 2.0e7, 3.6e7] {
                    let g = Geodetic { latitude_deg, longitude_deg, height_m };
                    let ecef = geodetic_to_ecef(&g);
                    let back = ecef_to_geodetic(&ecef);
                    let case = format!("{g:?} -> {back:?}");
                    assert!((back.height_m - height_m).abs() < ROUND_TRIP_TOL_M, "{case}");
                    assert!(distance_m(&g, &back) < ROUND_TRIP_TOL_M, "{case}");
                    assert!((geodetic_to_ecef(&back) - ecef).norm() < ROUND_TRIP_TOL_M, "{case}");
                    assert!((back.latitude_deg - latitude_deg).abs() < 1e-9, "{case}");
                }
            }
        }
    }

    #[test]
    fn poles_and_centre_are_finite() {
        let north = ecef_to_geodetic(&Vector3::new(0.0, 0.0, WGS84_B_M + 100.0));
        assert_eq!(north.latitude_deg, 90.0);
        assert!((north.height_m - 100.0).abs() < ROUND_TRIP_TOL_M, "{north:?}");
        let south = ecef_to_geodetic(&Vector3::new(0.0, 0.0, -WGS84_B_M));
        assert_eq!(south.latitude_deg, -90.0);
        assert!(south.height_m.abs() < ROUND_TRIP_TOL_M, "{south:?}");
        let centre = ecef_to_geodetic(&Vector3::zeros());
        assert_eq!(centre, Geodetic { latitude_deg: 0.0, longitude_deg: 0.0, height_m: -WGS84_A_M });
        for point in [Vector3::new(1.0, 0.0, 1.0), Vector3::new(1e4, 0.0, 1e3), Vector3::new(0.0, 0.0, 1.0)] {
            let g = ecef_to_geodetic(&point);
            assert!(g.latitude_deg.is_finite() && g.height_m.is_finite(), "{g:?}");
            assert!((-90.0..=90.0).contains(&g.latitude_deg), "{g:?}");
        }
    }

    /// Vermeille's closed form (J. Geodesy 76, 2002), an algorithm independent
    /// of the iteration above, for the golden values.
    fn vermeille(ecef: &Vector3<f64>) -> Geodetic {
        let (x, y, z) = (ecef.x, ecef.y, ecef.z);
        let a2 = WGS84_A_M * WGS84_A_M;
        let e4 = E2 * E2;
        let p = (x * x + y * y) / a2;
        let q = (1.0 - E2) / a2 * z * z;
        let r = (p + q - e4) / 6.0;
        let s = e4 * p * q / (4.0 * r.powi(3));
        let t = (1.0 + s + (s * (2.0 + s)).sqrt()).cbrt();
        let u = r * (1.0 + t + 1.0 / t);
        let v = (u * u + e4 * q).sqrt();
        let w = E2 * (u + v - q) / (2.0 * v);
        let k = (u + v + w * w).sqrt() - w;
        let dd = k * (x * x + y * y).sqrt() / (k + E2);
        let hyp = (dd * dd + z * z).sqrt();
        Geodetic {
            latitude_deg: (2.0 * z.atan2(dd + hyp)).to_degrees(),
            longitude_deg: y.atan2(x).to_degrees(),
            height_m: (k + E2 - 1.0) / k * hyp,
        }
    }

    /// A station: its ECEF, golden geodetic values, and the brief's.
    struct Station {
        name: &'static str,
        ecef_m: [f64; 3],
        /// [lat deg, lon deg, h m] from the ECEF by the textbook fixed-point
        /// iteration `φ ← atan2(z, p(1 − e²N/(N + h)))` (Python float64, 50
        /// iterations), agreeing with [`vermeille`] and with this module.
        golden: [f64; 3],
        /// [lat deg, lon deg, h m] as given in the brief (approximate).
        brief: [f64; 3],
        brief_lat_lon_tol_deg: f64,
        brief_height_tol_m: f64,
    }

    /// NYA1 (Ny-Ålesund, IGS) and GEONET 0759 (Japan).
    const STATIONS: [Station; 2] = [
        Station {
            name: "NYA1",
            ecef_m: [1202434.1303, 252632.2212, 6237772.4351],
            golden: [78.929_552_169_3, 11.865_303_570_4, 84.135_70],
            brief: [78.9295, 11.8653, 84.0],
            brief_lat_lon_tol_deg: NYA1_LAT_LON_TOL_DEG,
            brief_height_tol_m: NYA1_HEIGHT_TOL_M,
        },
        Station {
            name: "0759",
            ecef_m: [-3976219.1454, 3382371.6073, 3652511.1964],
            golden: [35.160_866_522_0, 139.613_842_696_8, 68.389_17],
            brief: [35.16087, 139.61383, 70.0],
            brief_lat_lon_tol_deg: GEONET_LAT_LON_TOL_DEG,
            brief_height_tol_m: GEONET_HEIGHT_TOL_M,
        },
    ];

    #[test]
    fn stations() {
        for station in &STATIONS {
            let name = station.name;
            let ecef = Vector3::from(station.ecef_m);
            let got = ecef_to_geodetic(&ecef);
            let got_array = [got.latitude_deg, got.longitude_deg, got.height_m];
            let reference = vermeille(&ecef);
            let reference_array = [reference.latitude_deg, reference.longitude_deg, reference.height_m];
            for k in 0..3 {
                let (deg_tol, m_tol) = (REFERENCE_DEG_TOL, REFERENCE_HEIGHT_TOL_M);
                let tol = if k < 2 { deg_tol } else { m_tol };
                assert!((got_array[k] - reference_array[k]).abs() < tol, "{name}: {got:?} vs {reference:?}");
                let tol = if k < 2 { GOLDEN_DEG_TOL } else { GOLDEN_HEIGHT_TOL_M };
                assert!((got_array[k] - station.golden[k]).abs() < tol, "{name}: {got:?} (golden)");
                let tol = if k < 2 { station.brief_lat_lon_tol_deg } else { station.brief_height_tol_m };
                assert!((got_array[k] - station.brief[k]).abs() <= tol, "{name}: {got:?} (brief)");
            }
        }
    }

    #[test]
    fn enu_frame_and_angles() {
        let site = Geodetic { latitude_deg: 35.16087, longitude_deg: 139.61383, height_m: 70.0 };
        let r = enu_rotation(&site);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-15);
        assert!((r.determinant() - 1.0).abs() < 1e-15);
        // "Up" is the ellipsoid normal: the direction in which h grows.
        let x = geodetic_to_ecef(&site);
        let above = geodetic_to_ecef(&Geodetic { height_m: site.height_m + 1000.0, ..site });
        let enu = ecef_to_enu(&x, &above);
        assert!((enu - Vector3::new(0.0, 0.0, 1000.0)).norm() < 1e-9, "{enu:?}");
        let (el, _) = elevation_azimuth_deg(&x, &above);
        assert!((el - 90.0).abs() < 1e-9);
        let north_point = x + r.transpose() * Vector3::new(0.0, 1.0e6, 1.0e6);
        let (el, az) = elevation_azimuth_deg(&x, &north_point);
        assert!((el - 45.0).abs() < 1e-9 && az.abs() < 1e-9, "{el} {az}");
        for (east, north, expected_az) in [(1.0, 0.0, 90.0), (0.0, -1.0, 180.0), (-1.0, 0.0, 270.0), (-1.0, 1.0, 315.0)]
        {
            let point = x + r.transpose() * Vector3::new(east * 1e5, north * 1e5, 0.0);
            let (el, az) = elevation_azimuth_deg(&x, &point);
            assert!(el.abs() < 1e-9 && (az - expected_az).abs() < 1e-9, "{az} vs {expected_az}");
        }
        assert_eq!(elevation_azimuth_deg(&x, &x), (0.0, 0.0));
    }

    #[test]
    fn horizon_elevations_of_zenith_and_horizon_targets() {
        let site = LocalHorizon::from_geodetic(&Geodetic { latitude_deg: 45.0, longitude_deg: 7.0, height_m: 200.0 });
        let zenith = site.origin_m() + 2.0e7 * site.up();
        assert!((site.elevation_deg(&zenith) - 90.0).abs() < 1e-6);
        let east = site.enu_to_ecef(&Vector3::new(1000.0, 0.0, 0.0));
        assert!(site.elevation_deg(&east).abs() < 1e-9);
        // Long enough (km) that ECEF round-off (~1e-9 m) is negligible in the angle.
        let up30 = site.enu_to_ecef(&Vector3::new(0.0, 1000.0 * 3.0f64.sqrt(), 1000.0));
        assert!((site.elevation_deg(&up30) - 30.0).abs() < 1e-9);
        // The horizon built from the ECEF point agrees with the geodetic one.
        let again = LocalHorizon::at(&site.origin_m());
        assert!((again.up() - site.up()).norm() < 1e-12);
        assert!(site.is_visible(&zenith, DEFAULT_ELEVATION_MASK_DEG));
        assert!(!site.is_visible(&east, DEFAULT_ELEVATION_MASK_DEG));
        assert_eq!(site.elevation_deg(&site.origin_m()), 0.0);
    }
}
