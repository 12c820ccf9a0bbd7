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
    let state = orbit_state(eph, t);
    (state.position, state.clock_s)
}

/// A satellite's position, velocity, clock offset and clock drift at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteState {
    /// ECEF position of time `t` (m), [`position_and_clock`]'s.
    pub position: Vector3<f64>,
    /// Its rate in the rotating ECEF frame (m/s).
    pub velocity: Vector3<f64>,
    /// Clock offset Δt_sv with the relativistic term (s), [`position_and_clock`]'s.
    pub clock_s: f64,
    /// Its rate (s/s).
    pub clock_drift_s_per_s: f64,
}

/// [`position_and_clock`] with the rates of both: the time derivatives of Table 20-IV's
/// equations (`Ė = n / (1 − e cos E)`, `ν̇ = Ė √(1 − e²) / (1 − e cos E)`, the harmonic
/// corrections' `2ν̇ (c_s cos 2φ − c_c sin 2φ)`, `Ω̇ = Ω̇₀ − Ω̇_e`), from one evaluation of the
/// orbit — a BeiDou GEO's rotated frame by the central difference over ±0.5 s of its position
/// (three evaluations). The tests compare both with a high-order numerical derivative.
pub fn position_velocity_and_clock(eph: &Ephemeris, t: GpsTime) -> SatelliteState {
    if eph.sat.is_beidou_geo() {
        let state = orbit_state(eph, t);
        let (after, before) = (orbit_state(eph, t.plus_seconds(0.5)), orbit_state(eph, t.plus_seconds(-0.5)));
        return SatelliteState {
            velocity: after.position - before.position,
            clock_drift_s_per_s: after.clock_s - before.clock_s,
            ..state
        };
    }
    orbit_state(eph, t)
}

/// Table 20-IV and its time derivatives (the velocity and drift are left at zero for a BeiDou
/// GEO, whose caller differences positions instead).
fn orbit_state(eph: &Ephemeris, t: GpsTime) -> SatelliteState {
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
    let (sin_u, cos_u) = u.sin_cos();
    let (x_orb, y_orb) = (r * cos_u, r * sin_u);
    let (sin_i, cos_i) = i.sin_cos();
    let tc = t.seconds_since(eph.toc);
    // Δt_r = F e √A sin E_k with F = −2√μ/c², written −2√(μA) e sin E / c².
    let relativistic_scale = -2.0 * (mu * a).sqrt() * eph.e / (SPEED_OF_LIGHT_M_PER_S * SPEED_OF_LIGHT_M_PER_S);
    let clock_s = eph.af0 + eph.af1 * tc + eph.af2 * tc * tc + relativistic_scale * sin_e;
    if eph.sat.is_beidou_geo() {
        // B1I ICD table 5-11: Ω in the inertial frame, then R_Z(Ω̇_e t_k) R_X(−5°).
        let omega = eph.omega0 + eph.omega_dot * tk - omega_e * eph.toe_s;
        let (sin_o, cos_o) = omega.sin_cos();
        let g =
            Vector3::new(x_orb * cos_o - y_orb * cos_i * sin_o, x_orb * sin_o + y_orb * cos_i * cos_o, y_orb * sin_i);
        let (sin_5, cos_5) = (-5.0_f64).to_radians().sin_cos();
        let (sin_z, cos_z) = (omega_e * tk).sin_cos();
        let (gy, gz) = (g.y * cos_5 + g.z * sin_5, -g.y * sin_5 + g.z * cos_5);
        let position = Vector3::new(g.x * cos_z + gy * sin_z, -g.x * sin_z + gy * cos_z, gz);
        return SatelliteState { position, velocity: Vector3::zeros(), clock_s, clock_drift_s_per_s: 0.0 };
    }
    // Corrected longitude of the ascending node in the Earth-fixed frame.
    let omega_rate = eph.omega_dot - omega_e;
    let omega = eph.omega0 + omega_rate * tk - omega_e * eph.toe_s;
    let (sin_o, cos_o) = omega.sin_cos();
    let position =
        Vector3::new(x_orb * cos_o - y_orb * cos_i * sin_o, x_orb * sin_o + y_orb * cos_i * cos_o, y_orb * sin_i);
    // The rates.
    let e_rate = n / (1.0 - eph.e * cos_e);
    let phi_rate = e_rate * (1.0 - eph.e * eph.e).sqrt() / (1.0 - eph.e * cos_e);
    let harmonic = |sine: f64, cosine: f64| 2.0 * phi_rate * (sine * cos_2phi - cosine * sin_2phi);
    let u_rate = phi_rate + harmonic(eph.cus, eph.cuc);
    let r_rate = a * eph.e * sin_e * e_rate + harmonic(eph.crs, eph.crc);
    let i_rate = eph.idot + harmonic(eph.cis, eph.cic);
    let (x_orb_rate, y_orb_rate) = (r_rate * cos_u - r * u_rate * sin_u, r_rate * sin_u + r * u_rate * cos_u);
    let velocity = Vector3::new(
        x_orb_rate * cos_o - y_orb_rate * cos_i * sin_o + y_orb * sin_i * sin_o * i_rate - omega_rate * position.y,
        x_orb_rate * sin_o + y_orb_rate * cos_i * cos_o - y_orb * sin_i * cos_o * i_rate + omega_rate * position.x,
        y_orb_rate * sin_i + y_orb * cos_i * i_rate,
    );
    let clock_drift_s_per_s = eph.af1 + 2.0 * eph.af2 * tc + relativistic_scale * cos_e * e_rate;
    SatelliteState { position, velocity, clock_s, clock_drift_s_per_s }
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

    /// The rates of the position and the clock at `t` by a fourth-order central difference
    /// (step 1 s: truncation ~1e-9 m/s for an orbit, round-off ~1e-8 m/s).
    fn numerical_rates(eph: &Ephemeris, t: GpsTime) -> (Vector3<f64>, f64) {
        let at = |dt: f64| position_and_clock(eph, t.plus_seconds(dt));
        let (p1, c1, p2, c2) = (at(1.0), at(-1.0), at(2.0), at(-2.0));
        ((8.0 * (p1.0 - c1.0) - (p2.0 - c2.0)) / 12.0, (8.0 * (p1.1 - c1.1) - (p2.1 - c2.1)) / 12.0)
    }

    /// The analytic rates against [`numerical_rates`], at times across the ephemeris' validity.
    #[test]
    fn velocity_and_clock_drift_are_the_derivatives_of_position_and_clock() {
        let nav = Navigation::parse(RECORD).unwrap();
        let eph = &nav.ephemerides[0];
        for minutes in [-120.0, -30.0, 0.0, 30.0, 90.0, 120.0] {
            let t = eph.toe.plus_seconds(60.0 * minutes);
            let state = position_velocity_and_clock(eph, t);
            let (velocity, drift) = numerical_rates(eph, t);
            assert!((state.velocity - velocity).norm() < 1e-6, "{minutes} min: {} against {velocity}", state.velocity);
            assert!(
                (state.clock_drift_s_per_s - drift).abs() < 1e-17,
                "{minutes} min: {} against {drift}",
                state.clock_drift_s_per_s
            );
            assert_eq!((state.position, state.clock_s), position_and_clock(eph, t));
        }
    }

    /// The same for every ephemeris of the CIBG broadcast file (GPS, Galileo, BeiDou MEO, IGSO
    /// and GEO — a GEO's velocity is the central difference it always was), an hour either side
    /// of its toe.
    #[test]
    fn every_systems_rates_are_the_derivatives() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/real/cibg_2024010/BRDC00IGS_R_20240100000_01D_MN_GEC_0000-0200.rnx.gz"
        );
        let nav = Navigation::from_path(path).unwrap();
        let (mut worst_velocity, mut worst_drift, mut geo) = (0.0_f64, 0.0_f64, 0);
        let mut systems = std::collections::BTreeSet::new();
        for eph in &nav.ephemerides {
            systems.insert(eph.sat.system.letter());
            geo += usize::from(eph.sat.is_beidou_geo());
            for minutes in [-60.0, 0.0, 60.0] {
                let t = eph.toe.plus_seconds(60.0 * minutes);
                let state = position_velocity_and_clock(eph, t);
                let (velocity, drift) = numerical_rates(eph, t);
                // A GEO's velocity is itself a central difference (±0.5 s): 1e-5 m/s.
                let bound = if eph.sat.is_beidou_geo() { 1e-4 } else { 1e-6 };
                assert!(
                    (state.velocity - velocity).norm() < bound,
                    "{}: {} against {velocity}",
                    eph.sat,
                    state.velocity
                );
                worst_velocity = worst_velocity.max((state.velocity - velocity).norm());
                worst_drift = worst_drift.max((state.clock_drift_s_per_s - drift).abs());
            }
        }
        assert!(worst_drift < 1e-17, "{worst_drift}");
        assert_eq!((systems.len(), geo > 0), (3, true), "{systems:?}, {geo} GEO");
        eprintln!(
            "{} ephemerides: velocity within {worst_velocity:.1e} m/s, drift {worst_drift:.1e}",
            nav.ephemerides.len()
        );
    }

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
