//! Broadcast ionosphere (Klobuchar) and standard-atmosphere troposphere (Saastamoinen)
//! delays for single-frequency code ranges.

use std::f64::consts::PI;

use super::ephemeris::SPEED_OF_LIGHT_M_PER_S;
use super::nav::Klobuchar;

/// A receiver's geodetic position (radians, metres) as the delay models take it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Site {
    /// Geodetic latitude (rad).
    pub latitude_rad: f64,
    /// Longitude (rad).
    pub longitude_rad: f64,
    /// Ellipsoidal height (m).
    pub height_m: f64,
}

/// Klobuchar's broadcast model below this height only (m): it is a ground user's model.
const KLOBUCHAR_MIN_HEIGHT_M: f64 = -1000.0;

/// L1 ionospheric delay (m) of the broadcast Klobuchar model, IS-GPS-200 §20.3.3.5.2.5 and
/// Figure 20-4, at GPS time of week `tow_s`, for a satellite at `azimuth_rad` /
/// `elevation_rad`. Semicircle units inside, as the ICD writes it. Zero for satellites
/// below the horizon or a site far below the ellipsoid.
pub fn klobuchar_delay_m(k: &Klobuchar, tow_s: f64, site: &Site, azimuth_rad: f64, elevation_rad: f64) -> f64 {
    if site.height_m < KLOBUCHAR_MIN_HEIGHT_M || elevation_rad <= 0.0 {
        return 0.0;
    }
    let e = elevation_rad / PI; // semicircles
    // Earth-centred angle ψ, sub-ionospheric latitude φ_i, longitude λ_i (semicircles).
    let psi = 0.0137 / (e + 0.11) - 0.022;
    let phi_i = (site.latitude_rad / PI + psi * azimuth_rad.cos()).clamp(-0.416, 0.416);
    let lambda_i = site.longitude_rad / PI + psi * azimuth_rad.sin() / (phi_i * PI).cos();
    // Geomagnetic latitude φ_m, local time t.
    let phi_m = phi_i + 0.064 * ((lambda_i - 1.617) * PI).cos();
    let mut t = 43_200.0 * lambda_i + tow_s;
    t -= (t / 86_400.0).floor() * 86_400.0;
    // Obliquity factor F, amplitude AMP, period PER, phase x.
    let f = 1.0 + 16.0 * (0.53 - e).powi(3);
    let amp = (k.alpha[0] + phi_m * (k.alpha[1] + phi_m * (k.alpha[2] + phi_m * k.alpha[3]))).max(0.0);
    let per = (k.beta[0] + phi_m * (k.beta[1] + phi_m * (k.beta[2] + phi_m * k.beta[3]))).max(72_000.0);
    let x = 2.0 * PI * (t - 50_400.0) / per;
    let delay_s = if x.abs() < 1.57 { 5e-9 + amp * (1.0 + x * x * (-0.5 + x * x / 24.0)) } else { 5e-9 };
    SPEED_OF_LIGHT_M_PER_S * f * delay_s
}

/// Relative humidity of the standard atmosphere used with Saastamoinen's model (as RTKLIB).
pub const STANDARD_RELATIVE_HUMIDITY: f64 = 0.7;
/// The standard atmosphere is used for sites from 100 m below to 10 km above the ellipsoid.
const TROPOSPHERE_HEIGHT_RANGE_M: (f64, f64) = (-100.0, 1.0e4);

/// Tropospheric delay (m) of Saastamoinen's model (J. Saastamoinen, "Atmospheric correction
/// for the troposphere and stratosphere in radio ranging of satellites", Geophysical
/// Monograph 15, 1972) with a standard atmosphere: pressure 1013.25 hPa × (1 − 2.2557e-5 h)^5.2568,
/// temperature 15 °C − 6.5 °C/km, relative humidity 0.7 (RTKLIB `tropmodel`; the zenith
/// hydrostatic and wet delays mapped by 1/cos z). Zero below the horizon. The standard
/// atmosphere holds from −100 m to 10 km; a site outside (an iterate of a solve, a position
/// thrown off by a faulty range, an aircraft) is evaluated at the nearest end of that range
/// rather than given no troposphere at all — a delay that vanished for every satellite at once
/// would bias the whole fix by metres.
pub fn saastamoinen_delay_m(site: &Site, elevation_rad: f64) -> f64 {
    Troposphere::at(site).map_or(0.0, |t| t.delay_m(elevation_rad))
}

/// [`saastamoinen_delay_m`] split at what depends on the site alone: its hydrostatic and wet
/// zenith delays, computed once per site (the standard atmosphere's `powf` and `exp` and the
/// latitude's cosine), then mapped by `1/cos z` for each satellite — the same numbers, the
/// same operations in the same order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Troposphere {
    /// `0.0022768 p / (1 − 0.00266 cos 2φ − 0.00028 h/km)` (m).
    hydrostatic_zenith_m: f64,
    /// `0.002277 (1255/T + 0.05) e` (m).
    wet_zenith_m: f64,
}

impl Troposphere {
    /// The zenith delays at `site`; `None` (no troposphere) for a site of no finite height.
    pub fn at(site: &Site) -> Option<Self> {
        if !site.height_m.is_finite() {
            return None;
        }
        let h = site.height_m.clamp(TROPOSPHERE_HEIGHT_RANGE_M.0, TROPOSPHERE_HEIGHT_RANGE_M.1).max(0.0);
        let pressure_hpa = 1013.25 * (1.0 - 2.2557e-5 * h).powf(5.2568);
        let temperature_k = 15.0 - 6.5e-3 * h + 273.16;
        let vapour_hpa =
            6.108 * STANDARD_RELATIVE_HUMIDITY * ((17.15 * temperature_k - 4684.0) / (temperature_k - 38.45)).exp();
        Some(Self {
            hydrostatic_zenith_m: 0.0022768 * pressure_hpa
                / (1.0 - 0.00266 * (2.0 * site.latitude_rad).cos() - 0.00028 * h / 1e3),
            wet_zenith_m: 0.002277 * (1255.0 / temperature_k + 0.05) * vapour_hpa,
        })
    }

    /// The delay of a satellite at `elevation_rad` (m); zero below the horizon.
    pub fn delay_m(&self, elevation_rad: f64) -> f64 {
        if elevation_rad <= 0.0 {
            return 0.0;
        }
        let mapping = (PI / 2.0 - elevation_rad).cos();
        self.hydrostatic_zenith_m / mapping + self.wet_zenith_m / mapping
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEA_LEVEL: Site = Site { latitude_rad: 0.6, longitude_rad: 2.4, height_m: 0.0 };

    #[test]
    fn saastamoinen_zenith_delay_is_about_2_4_m_at_sea_level() {
        let zenith = saastamoinen_delay_m(&SEA_LEVEL, PI / 2.0);
        assert!((2.3..2.6).contains(&zenith), "{zenith}");
        // ~1/sin(el) at 10°: 5.76 × the zenith delay.
        let low = saastamoinen_delay_m(&SEA_LEVEL, 10f64.to_radians());
        assert!((low / zenith - 1.0 / 10f64.to_radians().sin()).abs() < 1e-9);
        assert_eq!(saastamoinen_delay_m(&SEA_LEVEL, -0.1), 0.0);
        // Outside the standard atmosphere's heights: the nearest end of its range, never 0.
        let at = |height_m| saastamoinen_delay_m(&Site { height_m, ..SEA_LEVEL }, 1.0);
        assert_eq!(at(-6.4e6), at(0.0));
        assert_eq!(at(-500.0), at(0.0));
        assert_eq!(at(3.0e4), at(1.0e4));
        assert!(at(1.0e4) > 0.0);
    }

    #[test]
    fn klobuchar_night_floor_and_day_peak() {
        // All α zero: only the 5 ns night-time floor, times the obliquity factor.
        let k = Klobuchar { alpha: [0.0; 4], beta: [72_000.0, 0.0, 0.0, 0.0] };
        let zenith = klobuchar_delay_m(&k, 0.0, &SEA_LEVEL, 0.0, PI / 2.0);
        let f = 1.0 + 16.0 * (0.53f64 - 0.5).powi(3);
        assert!((zenith - SPEED_OF_LIGHT_M_PER_S * 5e-9 * f).abs() < 1e-12);
        // α₀ = 1e-8 s at 14:00 local time adds c × 1e-8 × F at the peak.
        let k = Klobuchar { alpha: [1e-8, 0.0, 0.0, 0.0], beta: [72_000.0, 0.0, 0.0, 0.0] };
        let site = Site { latitude_rad: 0.0, longitude_rad: 0.0, height_m: 0.0 };
        let peak = klobuchar_delay_m(&k, 50_400.0, &site, 0.0, PI / 2.0);
        assert!((peak - SPEED_OF_LIGHT_M_PER_S * 1.5e-8 * f).abs() < 1e-9, "{peak}");
        assert_eq!(klobuchar_delay_m(&k, 50_400.0, &site, 0.0, -0.1), 0.0);
    }
}
