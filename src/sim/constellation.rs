//! A GPS-like Walker constellation in an Earth-fixed frame, seen from a
//! [`LocalHorizon`] of the crate's one geodesy module.
//!
//! The orbits are ideal: circular Keplerian orbits about a point-mass Earth,
//! no J2, no eccentricity. That is all the observers need (moving sources whose
//! positions and velocities are known exactly); it is not an ephemeris model.
//! The Earth-fixed frame is the inertial frame rotated by ω_E·t about z, with
//! the two frames aligned at t = 0 (a Greenwich sidereal angle of zero).

use nalgebra::{Matrix3, Vector3};

use super::SimError;
use crate::geodesy::LocalHorizon;

/// Earth's gravitational parameter GM (m³/s², IS-GPS-200 / WGS-84 value).
pub const EARTH_GM_M3_PER_S2: f64 = 3.986_004_418e14;
/// Earth's rotation rate ω_E (rad/s, WGS-84).
pub const EARTH_ROTATION_RAD_PER_S: f64 = 7.292_115_146_7e-5;
/// Nominal GPS orbit radius (m): semi-major axis of a half-sidereal-day orbit.
pub const GPS_ORBIT_RADIUS_M: f64 = 26_559_700.0;
/// Inclination of the GPS orbital planes (degrees).
pub const GPS_INCLINATION_DEG: f64 = 55.0;
/// Nominal Galileo orbit radius (m) and inclination (degrees).
pub const GALILEO_ORBIT_RADIUS_M: f64 = 29_599_801.0;
/// See [`GALILEO_ORBIT_RADIUS_M`].
pub const GALILEO_INCLINATION_DEG: f64 = 56.0;
/// Nominal BeiDou MEO orbit radius (m) and inclination (degrees).
pub const BEIDOU_MEO_ORBIT_RADIUS_M: f64 = 27_906_100.0;
/// See [`BEIDOU_MEO_ORBIT_RADIUS_M`].
pub const BEIDOU_MEO_INCLINATION_DEG: f64 = 55.0;
/// A Walker delta constellation i: T/P/F of circular orbits.
///
/// Plane j (0-based) has right ascension of the ascending node Ω_j = j·360°/P;
/// satellite k in it starts at argument of latitude u = k·360°/S + j·F·360°/T
/// (S = T/P satellites per plane). Satellite index = j·S + k, id `{system}{index+1:02}`.
#[derive(Clone, Debug, PartialEq)]
pub struct WalkerConstellation {
    /// System letter of the ids (`G` unless [`Self::with_system`]).
    system: char,
    planes: usize,
    sats_per_plane: usize,
    phasing: usize,
    inclination_rad: f64,
    radius_m: f64,
    mean_motion_rad_per_s: f64,
}

impl WalkerConstellation {
    /// 24 satellites, 6 planes, 4 per plane, 55°, radius 26 559.7 km, Walker
    /// 55°: 24/6/1 — the textbook nominal GPS constellation.
    pub fn gps_like() -> Self {
        Self::new(24, 6, 1, GPS_INCLINATION_DEG, GPS_ORBIT_RADIUS_M).expect("the nominal GPS parameters are valid")
    }

    /// Galileo's nominal Walker 56°: 24/3/1 at 29 599.8 km, ids `E01`…
    pub fn galileo_like() -> Self {
        Self::new(24, 3, 1, GALILEO_INCLINATION_DEG, GALILEO_ORBIT_RADIUS_M)
            .expect("the nominal Galileo parameters are valid")
            .with_system('E')
    }

    /// BeiDou's MEO Walker 55°: 24/3/1 at 27 906.1 km, ids `C01`…
    pub fn beidou_like() -> Self {
        Self::new(24, 3, 1, BEIDOU_MEO_INCLINATION_DEG, BEIDOU_MEO_ORBIT_RADIUS_M)
            .expect("the nominal BeiDou parameters are valid")
            .with_system('C')
    }

    /// The same constellation with ids of system `system`.
    pub fn with_system(mut self, system: char) -> Self {
        self.system = system;
        self
    }

    /// A Walker delta constellation `inclination_deg: total/planes/phasing`.
    ///
    /// Errors unless `planes` divides `total`, `phasing < planes`, the
    /// inclination is in [0°, 180°] and the radius is positive and finite.
    pub fn new(
        total: usize,
        planes: usize,
        phasing: usize,
        inclination_deg: f64,
        radius_m: f64,
    ) -> Result<Self, SimError> {
        let layout =
            |parameter, value: usize, reason| SimError::InvalidLayout { parameter, value: value as f64, reason };
        if planes == 0 || total == 0 || !total.is_multiple_of(planes) {
            return Err(layout("planes", planes, "must be positive and divide the total number of satellites"));
        }
        if phasing >= planes {
            return Err(layout("phasing", phasing, "Walker phasing F must be below the number of planes"));
        }
        if !(0.0..=180.0).contains(&inclination_deg) {
            return Err(SimError::InvalidLayout {
                parameter: "inclination_deg",
                value: inclination_deg,
                reason: "must be in [0, 180]",
            });
        }
        if !(radius_m.is_finite() && radius_m > 0.0) {
            return Err(SimError::InvalidLayout {
                parameter: "radius_m",
                value: radius_m,
                reason: "must be positive and finite",
            });
        }
        Ok(Self {
            system: 'G',
            planes,
            sats_per_plane: total / planes,
            phasing,
            inclination_rad: inclination_deg.to_radians(),
            radius_m,
            mean_motion_rad_per_s: (EARTH_GM_M3_PER_S2 / radius_m.powi(3)).sqrt(),
        })
    }

    /// Number of satellites T.
    pub fn len(&self) -> usize {
        self.planes * self.sats_per_plane
    }

    /// Always false for a constructed constellation; here for clippy's
    /// `len_without_is_empty` and for symmetry with collections.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Identifier of satellite `sat_index`: `"G01"` for index 0.
    pub fn id(&self, sat_index: usize) -> String {
        format!("{}{:02}", self.system, sat_index + 1)
    }

    /// Orbit radius (m).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// Mean motion n = √(GM / r³) (rad/s).
    pub fn mean_motion_rad_per_s(&self) -> f64 {
        self.mean_motion_rad_per_s
    }

    /// Orbital period 2π/n (s): 43 077 s at the nominal GPS radius, 5 s short
    /// of the half sidereal day (43 082 s) real GPS orbits are tuned to.
    pub fn period_s(&self) -> f64 {
        std::f64::consts::TAU / self.mean_motion_rad_per_s
    }

    /// Position (m) and velocity (m/s) of satellite `sat_index` at `t_s` in the
    /// inertial frame (Earth-centred, aligned with the Earth-fixed frame at t = 0).
    ///
    /// # Panics
    /// If `sat_index >= self.len()` (as slice indexing does).
    pub fn position_velocity_inertial(&self, sat_index: usize, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        assert!(sat_index < self.len(), "satellite index {sat_index} out of range for {} satellites", self.len());
        let plane = sat_index / self.sats_per_plane;
        let slot = sat_index % self.sats_per_plane;
        let total = self.len() as f64;
        let raan_rad = std::f64::consts::TAU * plane as f64 / self.planes as f64;
        let u0_rad =
            std::f64::consts::TAU * (slot as f64 / self.sats_per_plane as f64 + (plane * self.phasing) as f64 / total);
        let u_rad = u0_rad + self.mean_motion_rad_per_s * t_s;

        let (sin_o, cos_o) = raan_rad.sin_cos();
        let (sin_i, cos_i) = self.inclination_rad.sin_cos();
        let (sin_u, cos_u) = u_rad.sin_cos();
        // r = R3(−Ω)·R1(−i)·(r cos u, r sin u, 0): the orbit-plane circle
        // rotated by inclination about the node line, then by Ω about z.
        let position = self.radius_m
            * Vector3::new(cos_o * cos_u - sin_o * sin_u * cos_i, sin_o * cos_u + cos_o * sin_u * cos_i, sin_u * sin_i);
        let speed_m_per_s = self.radius_m * self.mean_motion_rad_per_s;
        let velocity = speed_m_per_s
            * Vector3::new(
                -cos_o * sin_u - sin_o * cos_u * cos_i,
                -sin_o * sin_u + cos_o * cos_u * cos_i,
                cos_u * sin_i,
            );
        (position, velocity)
    }

    /// Position (m) and velocity (m/s) of satellite `sat_index` at `t_s` in the
    /// Earth-fixed frame: the inertial state rotated by −ω_E·t about z, the
    /// velocity including the frame rotation (v_e = R·v_i − ω × r_e).
    ///
    /// # Panics
    /// If `sat_index >= self.len()`.
    pub fn position_velocity_ecef(&self, sat_index: usize, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (r_i, v_i) = self.position_velocity_inertial(sat_index, t_s);
        let (sin_t, cos_t) = (EARTH_ROTATION_RAD_PER_S * t_s).sin_cos();
        let inertial_to_fixed = Matrix3::new(cos_t, sin_t, 0.0, -sin_t, cos_t, 0.0, 0.0, 0.0, 1.0);
        let r_e = inertial_to_fixed * r_i;
        let omega = Vector3::new(0.0, 0.0, EARTH_ROTATION_RAD_PER_S);
        let v_e = inertial_to_fixed * v_i - omega.cross(&r_e);
        (r_e, v_e)
    }

    /// Indices of the satellites at or above `mask_deg` from `horizon` at `t_s`,
    /// in increasing order, with their Earth-fixed position and velocity.
    pub fn visible(
        &self,
        horizon: &LocalHorizon,
        t_s: f64,
        mask_deg: f64,
    ) -> impl Iterator<Item = (usize, Vector3<f64>, Vector3<f64>)> + '_ {
        let horizon = *horizon;
        (0..self.len()).filter_map(move |i| {
            let (r, v) = self.position_velocity_ecef(i, t_s);
            horizon.is_visible(&r, mask_deg).then_some((i, r, v))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesy::Geodetic;

    /// Tolerance of an orbit radius or position (m): round-off on ~2.7e7 m.
    const POSITION_TOL_M: f64 = 1e-6;

    #[test]
    fn orbit_radius_period_and_speed() {
        let c = WalkerConstellation::gps_like();
        assert_eq!(c.len(), 24);
        // 2π√(r³/GM) = 43 077.03 s for r = 26 559.7 km; half a sidereal day
        // (43 082.05 s) would need r = 26 561.75 km. The nominal radius is kept,
        // so the period is within 6 s of the ideal.
        let expected_s = std::f64::consts::TAU * (GPS_ORBIT_RADIUS_M.powi(3) / EARTH_GM_M3_PER_S2).sqrt();
        assert!((c.period_s() - expected_s).abs() < 1e-9);
        assert!((c.period_s() - 43_077.03).abs() < 0.01, "{}", c.period_s());
        assert!((c.period_s() - 43_082.05).abs() < 6.0);
        for i in 0..c.len() {
            for t_s in [0.0, 1234.5, 40_000.0] {
                let (r, v) = c.position_velocity_inertial(i, t_s);
                assert!((r.norm() - GPS_ORBIT_RADIUS_M).abs() < POSITION_TOL_M);
                // √(GM/r) ≈ 3873.9 m/s; circular, so v ⟂ r.
                assert!((v.norm() - 3873.9).abs() < 0.1, "{}", v.norm());
                assert!(r.dot(&v).abs() / (r.norm() * v.norm()) < 1e-14);
                // Earth-fixed radius is the same (a rotation about z).
                let (r_e, _) = c.position_velocity_ecef(i, t_s);
                assert!((r_e.norm() - GPS_ORBIT_RADIUS_M).abs() < POSITION_TOL_M);
            }
            // After one period the inertial position repeats.
            let (r0, _) = c.position_velocity_inertial(i, 0.0);
            let (r1, _) = c.position_velocity_inertial(i, c.period_s());
            assert!((r0 - r1).norm() < 1e-5);
        }
    }

    #[test]
    fn planes_inclination_and_ids() {
        let c = WalkerConstellation::gps_like();
        assert_eq!(c.id(0), "G01");
        assert_eq!(c.id(23), "G24");
        for i in 0..c.len() {
            let (r, v) = c.position_velocity_inertial(i, 0.0);
            let normal = r.cross(&v).normalize();
            // Orbit normal makes the inclination with the z axis.
            assert!((normal.z.acos().to_degrees() - 55.0).abs() < 1e-9);
        }
        // Satellites of one plane share the orbit normal; planes are 60° apart in RAAN.
        let normal = |i| {
            let (r, v) = c.position_velocity_inertial(i, 0.0);
            r.cross(&v).normalize()
        };
        assert!((normal(0) - normal(3)).norm() < 1e-12);
        // n = (sin Ω sin i, −cos Ω sin i, cos i), so Ω = atan2(n_x, −n_y).
        let node = |i: usize| {
            let n: Vector3<f64> = normal(i);
            n.x.atan2(-n.y).to_degrees()
        };
        let d_raan = (node(4) - node(0)).rem_euclid(360.0);
        assert!((d_raan - 60.0).abs() < 1e-9, "{d_raan}");
    }

    #[test]
    fn ecef_velocity_is_the_derivative_of_ecef_position() {
        let c = WalkerConstellation::gps_like();
        let h = 0.01;
        for i in [0, 7, 19] {
            let t = 500.0;
            let (_, v) = c.position_velocity_ecef(i, t);
            let (rp, _) = c.position_velocity_ecef(i, t + h);
            let (rm, _) = c.position_velocity_ecef(i, t - h);
            let v_fd = (rp - rm) / (2.0 * h);
            // Central difference error ~ |a| h²/6 ≈ 1e-6 m/s plus round-off
            // ~ 2.7e7·1e-16/h ≈ 3e-7 m/s.
            assert!((v - v_fd).norm() < 1e-4, "{}", (v - v_fd).norm());
        }
    }

    #[test]
    fn visible_respects_the_mask() {
        let c = WalkerConstellation::gps_like();
        let site = LocalHorizon::from_geodetic(&Geodetic { latitude_deg: 45.0, longitude_deg: 7.0, height_m: 200.0 });
        for t_s in [0.0, 3000.0, 20_000.0] {
            let visible: Vec<usize> = c.visible(&site, t_s, 10.0).map(|(i, _, _)| i).collect();
            for i in 0..c.len() {
                let (r, _) = c.position_velocity_ecef(i, t_s);
                assert_eq!(visible.contains(&i), site.elevation_deg(&r) >= 10.0);
            }
            assert!(visible.len() >= 4, "only {} visible", visible.len());
        }
    }

    #[test]
    fn rejects_invalid_walker_parameters() {
        assert!(WalkerConstellation::new(24, 5, 1, 55.0, GPS_ORBIT_RADIUS_M).is_err());
        assert!(WalkerConstellation::new(24, 6, 6, 55.0, GPS_ORBIT_RADIUS_M).is_err());
        assert!(WalkerConstellation::new(24, 6, 1, 200.0, GPS_ORBIT_RADIUS_M).is_err());
        assert!(WalkerConstellation::new(24, 6, 1, 55.0, -1.0).is_err());
    }
}
