//! Satellite position and clock from a broadcast ephemeris.
//!
//! GPS: IS-GPS-200 §20.3.3.4.3, Table 20-IV (user algorithm for ephemeris determination)
//! and §20.3.3.3.3.1 (satellite clock correction Δt_sv = a_f0 + a_f1 (t − t_oc) +
//! a_f2 (t − t_oc)² + Δt_r, relativistic term Δt_r = F e √A sin E_k, F = −2√μ / c²).
//! Galileo (OS SIS ICD §5.1.1, §5.1.4) uses the same algorithm with μ = 3.986004418e14.
//! BeiDou (B1I ICD §5.2.4.12, table 5-11) too with its own μ and Ω̇_e, except that the
//! geostationary satellites are computed in a frame inclined by −5° and rotated.

use nalgebra::Vector3;

use super::nav::Ephemeris;
use super::system::System;
use super::time::GpsTime;

/// Speed of light (m/s), IS-GPS-200 §20.3.4.3.
pub const SPEED_OF_LIGHT_M_PER_S: f64 = 299_792_458.0;
/// WGS-84 Earth rotation rate Ω̇_e (rad/s), IS-GPS-200 Table 20-IV; also the rate of the
/// Earth-fixed frame for the Sagnac rotation of every system.
pub const EARTH_ROTATION_RAD_PER_S: f64 = 7.292_115_146_7e-5;
/// GPS μ (m³/s²), IS-GPS-200 Table 20-IV.
const GPS_MU: f64 = 3.986_005e14;
/// Galileo μ (m³/s²), OS SIS ICD table 55; BeiDou CGCS2000 μ, B1I ICD table 5-11.
const GALILEO_BEIDOU_MU: f64 = 3.986_004_418e14;
/// BeiDou CGCS2000 Earth rotation rate (rad/s), B1I ICD table 5-11.
const BEIDOU_EARTH_ROTATION_RAD_PER_S: f64 = 7.292_115e-5;
/// Kepler's equation is solved to this (rad), as in RTKLIB.
const KEPLER_TOLERANCE_RAD: f64 = 1e-13;
/// Newton iterations at most (converges in ≤ 6 for e < 0.1).
const KEPLER_MAX_ITERATIONS: usize = 30;

/// The gravitational constant and Earth rotation rate of a system's ephemeris algorithm.
fn constants(system: System) -> (f64, f64) {
    match system {
        System::Gps => (GPS_MU, EARTH_ROTATION_RAD_PER_S),
        System::Galileo => (GALILEO_BEIDOU_MU, EARTH_ROTATION_RAD_PER_S),
        System::BeiDou => (GALILEO_BEIDOU_MU, BEIDOU_EARTH_ROTATION_RAD_PER_S),
    }
}

/// The clock polynomial a_f0 + a_f1 Δt + a_f2 Δt² at SV time `t` (no relativistic term), with
/// Δt = t − t_oc corrected for the polynomial itself (IS-GPS-200 §20.3.3.3.3.1: "t is GPS
/// system time", so the SV time is corrected by Δt_sv first; two fixed-point iterations,
/// as RTKLIB `eph2clk`).
pub fn clock_polynomial_s(eph: &Ephemeris, t_sv: GpsTime) -> f64 {
    let ts = t_sv.seconds_since(eph.toc);
    let mut t = ts;
    for _ in 0..2 {
        t = ts - (eph.af0 + eph.af1 * t + eph.af2 * t * t);
    }
    eph.af0 + eph.af1 * t + eph.af2 * t * t
}

/// Satellite position (ECEF of time `t`, m) and clock offset Δt_sv including the
/// relativistic term (s), at GPS time `t` (IS-GPS-200 Table 20-IV, §20.3.3.3.3.1).
/// The group delay is not included (§20.3.3.3.3.2: the user subtracts T_GD for L1 only).
pub fn position_and_clock(eph: &Ephemeris, t: GpsTime) -> (Vector3<f64>, f64) {
    let (mu, omega_e) = constants(eph.sat.system);
    let a = eph.sqrt_a * eph.sqrt_a;
    let tk = t.seconds_since(eph.toe);
    // Corrected mean motion and mean anomaly.
    let n = (mu / (a * a * a)).sqrt() + eph.delta_n;
    let m = eph.m0 + n * tk;
    // Kepler's equation M = E − e sin E by Newton's method.
    let mut e_k = m;
    let mut previous = 0.0;
    for _ in 0..KEPLER_MAX_ITERATIONS {
        if (e_k - previous).abs() <= KEPLER_TOLERANCE_RAD {
            break;
        }
        previous = e_k;
        e_k -= (e_k - eph.e * e_k.sin() - m) / (1.0 - eph.e * e_k.cos());
    }
    let (sin_e, cos_e) = e_k.sin_cos();
    // True anomaly, argument of latitude, second-harmonic corrections.
    let nu = ((1.0 - eph.e * eph.e).sqrt() * sin_e).atan2(cos_e - eph.e);
    let phi = nu + eph.omega;
    let (sin_2phi, cos_2phi) = (2.0 * phi).sin_cos();
    let u = phi + eph.cus * sin_2phi + eph.cuc * cos_2phi;
    let r = a * (1.0 - eph.e * cos_e) + eph.crs * sin_2phi + eph.crc * cos_2phi;
    let i = eph.i0 + eph.idot * tk + eph.cis * sin_2phi + eph.cic * cos_2phi;
    let (x_orb, y_orb) = (r * u.cos(), r * u.sin());
    let (sin_i, cos_i) = i.sin_cos();
    let position = if eph.sat.is_beidou_geo() {
        // B1I ICD table 5-11: Ω in the inertial frame, then R_Z(Ω̇_e t_k) R_X(−5°).
        let omega = eph.omega0 + eph.omega_dot * tk - omega_e * eph.toe_s;
        let (sin_o, cos_o) = omega.sin_cos();
        let g =
            Vector3::new(x_orb * cos_o - y_orb * cos_i * sin_o, x_orb * sin_o + y_orb * cos_i * cos_o, y_orb * sin_i);
        let (sin_5, cos_5) = (-5.0_f64).to_radians().sin_cos();
        let (sin_z, cos_z) = (omega_e * tk).sin_cos();
        let (gy, gz) = (g.y * cos_5 + g.z * sin_5, -g.y * sin_5 + g.z * cos_5);
        Vector3::new(g.x * cos_z + gy * sin_z, -g.x * sin_z + gy * cos_z, gz)
    } else {
        // Corrected longitude of the ascending node in the Earth-fixed frame.
        let omega = eph.omega0 + (eph.omega_dot - omega_e) * tk - omega_e * eph.toe_s;
        let (sin_o, cos_o) = omega.sin_cos();
        Vector3::new(x_orb * cos_o - y_orb * cos_i * sin_o, x_orb * sin_o + y_orb * cos_i * cos_o, y_orb * sin_i)
    };
    let tc = t.seconds_since(eph.toc);
    // Δt_r = F e √A sin E_k with F = −2√μ/c², written −2√(μA) e sin E / c².
    let relativistic = -2.0 * (mu * a).sqrt() * eph.e * sin_e / (SPEED_OF_LIGHT_M_PER_S * SPEED_OF_LIGHT_M_PER_S);
    (position, eph.af0 + eph.af1 * tc + eph.af2 * tc * tc + relativistic)
}

/// Rotate an Earth-fixed position by the Earth's rotation during the signal's flight
/// `tau_s`, into the Earth-fixed frame of the receive time (IS-GPS-200 §20.3.3.4.3.3.2,
/// the Sagnac / Earth-rotation correction): R_Z(Ω̇_e τ).
pub fn rotate_for_flight_time(position: &Vector3<f64>, tau_s: f64) -> Vector3<f64> {
    let (s, c) = (EARTH_ROTATION_RAD_PER_S * tau_s).sin_cos();
    Vector3::new(c * position.x + s * position.y, -s * position.x + c * position.y, position.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::nav::Navigation;

    /// PRN 3 of 2005-04-02, toe 00:00 (fixtures/real/gsi0759_2005092/07590920.05n).
    const RECORD: &str = "     2.10           N: GPS NAV DATA                         RINEX VERSION / TYPE
                                                            END OF HEADER
 3 05  4  2  0  0  0.0 9.673088788990D-05 3.069544618480D-12 0.000000000000D+00
    8.300000000000D+01 1.968750000000D+01 5.376652456590D-09 2.471116819930D+00
    1.018866896630D-06 6.735791102980D-03 7.564201951030D-06 5.153730749130D+03
    5.184000000000D+05-1.005828380580D-07 5.354931929380D-01-6.519258022310D-08
    9.274337998890D-01 2.158750000000D+02 6.038989687590D-01-8.278916219240D-09
   -1.525063547670D-10 1.000000000000D+00 1.316000000000D+03 0.000000000000D+00
    0.000000000000D+00 0.000000000000D+00-4.190951585770D-09 5.950000000000D+02
    5.112180000000D+05
";

    #[test]
    fn orbit_radius_speed_and_clock_are_physical() {
        let nav = Navigation::parse(RECORD).unwrap();
        let eph = &nav.ephemerides[0];
        let t = GpsTime::from_calendar(2005, 4, 2, 0, 30, 0.0);
        let (p, clock) = position_and_clock(eph, t);
        let (p2, _) = position_and_clock(eph, t.plus_seconds(1.0));
        // A GPS orbit: radius a(1 ± e), speed ~3.9 km/s in the Earth-fixed frame.
        let a = eph.sqrt_a * eph.sqrt_a;
        assert!((p.norm() - a).abs() < a * eph.e * 1.01, "{}", p.norm());
        let speed = (p2 - p).norm();
        assert!((1_000.0..4_500.0).contains(&speed), "{speed}");
        // The clock polynomial, plus a relativistic term below 2√(μA)e/c² ≈ 15 ns for e = 0.0067.
        let poly = eph.af0 + eph.af1 * 1800.0;
        assert!((clock - poly).abs() < 2.0 * (GPS_MU * a).sqrt() * eph.e / SPEED_OF_LIGHT_M_PER_S.powi(2) * 1.0001);
        assert!((clock_polynomial_s(eph, t) - poly).abs() < 1e-15);
    }

    #[test]
    fn flight_time_rotation_is_about_the_z_axis() {
        let p = Vector3::new(2.0e7, 1.0e7, 1.5e7);
        let q = rotate_for_flight_time(&p, 0.075);
        assert!((q.norm() - p.norm()).abs() < 1e-6);
        assert_eq!(q.z, p.z);
        // Ω̇_e τ |p_xy| ≈ 7.29e-5 × 0.075 × 2.24e7 ≈ 122 m, westward (the Earth turns east).
        assert!(((q - p).norm() - 122.3).abs() < 0.5, "{}", (q - p).norm());
    }
}
