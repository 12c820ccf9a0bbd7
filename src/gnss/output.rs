//! Fixes out as text: NMEA 0183 (GGA, RMC, GSA), CSV and GeoJSON. Pure functions from
//! [`wire::Fix`] to strings; the CLI and the session (`output.nmea`) use them.
//!
//! - NMEA 0183 v4.10 (§"GGA", "RMC", "GSA"): sentences `$<talker><type>,…*hh`, the checksum
//!   the XOR of every byte between `$` and `*`; [`nmea`] ends each with CR LF.
//!   - Talker: `GP` (GPS, with SBAS), `GL` (GLONASS), `GA` (Galileo), `GB` (BeiDou) when every
//!     satellite used is of that system, `GN` otherwise.
//!   - GSA: one sentence per system and per 12 satellites, each with the 4.10 system id
//!     (1 GPS, 2 GLONASS, 3 Galileo, 4 BeiDou) and NMEA satellite numbers (GPS 1–32, SBAS
//!     PRN − 87 = 33–64 with GPS's system id (RINEX `S20` is PRN 120), GLONASS slot + 64 =
//!     65–96, Galileo 1–36, BeiDou 1–63). Systems NMEA 4.10 does not number (QZSS, NavIC) count in GGA but are
//!     not listed.
//!   - A fix from fewer satellites than a DOP needs (the observer propagating through an
//!     outage) is an estimate, flagged so: GGA quality 6 (estimated / dead reckoning), RMC
//!     status V with mode E, GSA mode 1. Otherwise quality 1, status A, mode A, GSA mode 3.
//!   - RMC's 4.10 navigational status field is V ("not provided").
//!   - Time is UTC ([`GpsTime::to_utc`]: the fix's `t` is GPS seconds since 1980-01-06,
//!     less GPS − UTC, rounded to the centisecond before it is split, a leap second printed
//!     as second 60); a `t` with no sensible calendar leaves the time and date fields empty.
//!   - HDOP/PDOP/VDOP are the fix's own DOPs. GGA's altitude is above mean sea level and its
//!     geoid separation the EGM96 undulation (the fix's `geodetic.height_msl_m` and
//!     `geoid_undulation_m`), so that altitude + separation is the ellipsoidal height, as GGA
//!     defines it; a fix without them gives the ellipsoidal height and separation 0.
//! - CSV: one header line ([`CSV_HEADER`]) then one row per fix.
//! - GeoJSON (RFC 7946): a FeatureCollection with the track as one LineString and a Point
//!   per fix, coordinates `[longitude, latitude, height]` (WGS-84).

use std::fmt::Write as _;

use super::time::{GpsTime, gps_minus_utc_s};
use crate::wire;

/// Metres per second in a knot (NMEA speeds are in knots).
const METRES_PER_SECOND_PER_KNOT: f64 = 1852.0 / 3600.0;

/// The NMEA checksum: XOR of the bytes of `body` (what lies between `$` and `*`).
pub fn nmea_checksum(body: &str) -> u8 {
    body.bytes().fold(0, |acc, b| acc ^ b)
}

/// `$body*hh` (no line terminator: [`nmea`] adds CR LF, the service's `nmea` field has none).
fn sentence(body: &str) -> String {
    format!("${body}*{:02X}", nmea_checksum(body))
}

/// `ddmm.mmmmm,N` / `dddmm.mmmmm,E` (minutes rounded first, so 59.999999' carries into degrees).
fn angle(value_deg: f64, degree_digits: usize, positive: char, negative: char) -> String {
    let hemisphere = if value_deg < 0.0 { negative } else { positive };
    let total_minutes = (value_deg.abs() * 60.0 * 1e5).round() / 1e5;
    let degrees = (total_minutes / 60.0).floor();
    let minutes = total_minutes - degrees * 60.0;
    format!("{:0dw$}{:08.5},{hemisphere}", degrees as u32, minutes, dw = degree_digits)
}

/// UTC `hhmmss.ss` and `ddmmyy` of a GPS-seconds time (both empty without a calendar).
fn utc_fields(t_gps_s: f64) -> (String, String) {
    match GpsTime::from_seconds(t_gps_s).to_utc(2) {
        Some(u) => (
            format!("{:02}{:02}{}", u.hour, u.minute, u.seconds_text()),
            format!("{:02}{:02}{:02}", u.day, u.month, u.year.rem_euclid(100)),
        ),
        None => (String::new(), String::new()),
    }
}

fn dop_field(value: Option<f64>) -> String {
    value.map(|v| format!("{v:.2}")).unwrap_or_default()
}

/// NMEA 4.10 system ids (GSA field 18).
const SYSTEM_GPS: u8 = 1;
const SYSTEM_GLONASS: u8 = 2;
const SYSTEM_GALILEO: u8 = 3;
const SYSTEM_BEIDOU: u8 = 4;

/// The NMEA system id and satellite number of a satellite id (`G05` → (1, 5), `R07` → (2, 71),
/// SBAS `S20` (PRN 120) → (1, 33)); `None` for systems or numbers NMEA 4.10 does not cover.
fn nmea_satellite(id: &str) -> Option<(u8, u32)> {
    let mut chars = id.chars();
    let system = chars.next()?;
    let prn: u32 = chars.as_str().trim().parse().ok()?;
    match (system, prn) {
        ('G', 1..=32) => Some((SYSTEM_GPS, prn)),
        // RINEX numbers SBAS by PRN − 100 (S20 = PRN 120); NMEA by PRN − 87 (33–64).
        ('S', 20..=51) => Some((SYSTEM_GPS, prn + 13)),
        ('R', 1..=32) => Some((SYSTEM_GLONASS, prn + 64)),
        ('E', 1..=36) => Some((SYSTEM_GALILEO, prn)),
        ('C', 1..=63) => Some((SYSTEM_BEIDOU, prn)),
        _ => None,
    }
}

/// The talker of a fix: the one system's (`GP`, `GL`, `GA`, `GB`) when every satellite used
/// is of it, `GN` otherwise.
fn talker(fix: &wire::Fix) -> &'static str {
    let system = |id: &std::sync::Arc<str>| match id.chars().next() {
        Some('G' | 'S') => "GP",
        Some('R') => "GL",
        Some('E') => "GA",
        Some('C') => "GB",
        _ => "GN",
    };
    let mut systems = fix.satellites_used.iter().map(system);
    let first = systems.next().unwrap_or("GP");
    if systems.all(|s| s == first) { first } else { "GN" }
}

/// Whether the fix is an estimate rather than a GNSS fix: a prediction (the epoch not applied),
/// a fix coasting on fewer satellites than unknowns, or one without a DOP.
fn is_estimate(fix: &wire::Fix) -> bool {
    matches!(fix.quality, wire::Quality::Predicted | wire::Quality::Coasting)
        || fix.diagnostics.dop.is_none()
        || fix.satellites_used.len() < 4
}

/// GGA: time, position, fix quality (1 autonomous GNSS, 6 estimated), satellites used, HDOP,
/// altitude above mean sea level and geoid separation (EGM96). `None` when the fix has no
/// geodetic position (a local frame).
pub fn gga(fix: &wire::Fix) -> Option<String> {
    let g = fix.geodetic.as_ref()?;
    let (time, _) = utc_fields(fix.t);
    let hdop = dop_field(fix.diagnostics.dop.as_ref().and_then(|d| d.hdop));
    // Altitude above mean sea level and the geoid separation, so that their sum is the
    // ellipsoidal height; without a geoid, the ellipsoidal height and 0.
    let (altitude, separation) = match (g.height_msl_m, g.geoid_undulation_m) {
        (Some(msl), Some(n)) => (msl, n),
        _ => (g.height_m, 0.0),
    };
    let body = format!(
        "{}GGA,{time},{},{},{},{:02},{hdop},{:.3},M,{:.3},M,,",
        talker(fix),
        angle(g.latitude_deg, 2, 'N', 'S'),
        angle(g.longitude_deg, 3, 'E', 'W'),
        if is_estimate(fix) { 6 } else { 1 },
        fix.satellites_used.len().min(99),
        altitude,
        separation,
    );
    Some(sentence(&body))
}

/// Speed over ground (knots) and course (degrees true): from the fix's estimated velocity when
/// it has one (the course `None` when the horizontal speed is within 3σ of zero), else from the
/// previous fix to this one, both geodetic (`None` without a previous fix or with a
/// non-positive interval; the course `None` when the horizontal movement is within the two
/// fixes' combined 1-σ: a direction of noise is no course).
fn speed_and_course(previous: Option<&wire::Fix>, fix: &wire::Fix) -> Option<(f64, Option<f64>)> {
    let g = fix.geodetic.as_ref()?;
    let geodetic =
        crate::geodesy::Geodetic { latitude_deg: g.latitude_deg, longitude_deg: g.longitude_deg, height_m: g.height_m };
    if let (Some(v), Some(sigma)) = (fix.velocity.as_ref().filter(|v| v.len() == 3), fix.sigma.velocity.as_ref()) {
        let enu = crate::geodesy::enu_rotation(&geodetic) * nalgebra::Vector3::new(v[0], v[1], v[2]);
        let speed = enu.x.hypot(enu.y);
        let noise = sigma.iter().map(|s| s * s).sum::<f64>().sqrt();
        let course = enu.x.atan2(enu.y).to_degrees().rem_euclid(360.0);
        let course = (speed > 3.0 * noise).then_some(if course >= 359.95 { 0.0 } else { course });
        return Some((speed / METRES_PER_SECOND_PER_KNOT, course));
    }
    let previous = previous?;
    let dt = fix.t - previous.t;
    if dt.is_nan() || dt <= 0.0 || previous.position.len() != 3 || fix.position.len() != 3 {
        return None;
    }
    let here = nalgebra::Vector3::new(fix.position[0], fix.position[1], fix.position[2]);
    let there = nalgebra::Vector3::new(previous.position[0], previous.position[1], previous.position[2]);
    let enu = crate::geodesy::enu_rotation(&geodetic) * (here - there);
    let moved = enu.x.hypot(enu.y);
    let noise = fix.sigma.position.iter().chain(&previous.sigma.position).map(|s| s * s).sum::<f64>().sqrt();
    let course = enu.x.atan2(enu.y).to_degrees().rem_euclid(360.0);
    let course = (moved > noise).then_some(if course >= 359.95 { 0.0 } else { course });
    Some((moved / dt / METRES_PER_SECOND_PER_KNOT, course))
}

/// RMC: time, status (A valid, V for an estimate), position, speed and course over ground
/// (from `previous`, blank without it; the course blank too when the movement is within the
/// fixes' noise), UTC date, no magnetic variation, mode (A autonomous,
/// E estimated), navigational status V (not provided).
pub fn rmc(fix: &wire::Fix, previous: Option<&wire::Fix>) -> Option<String> {
    let g = fix.geodetic.as_ref()?;
    let (time, date) = utc_fields(fix.t);
    let (speed, course) = match speed_and_course(previous, fix) {
        Some((s, c)) => (format!("{s:.3}"), c.map(|c| format!("{c:.1}")).unwrap_or_default()),
        None => (String::new(), String::new()),
    };
    let (status, mode) = if is_estimate(fix) { ('V', 'E') } else { ('A', 'A') };
    let body = format!(
        "{}RMC,{time},{status},{},{},{speed},{course},{date},,,{mode},V",
        talker(fix),
        angle(g.latitude_deg, 2, 'N', 'S'),
        angle(g.longitude_deg, 3, 'E', 'W'),
    );
    Some(sentence(&body))
}

/// GSA: mode A (automatic), fix mode (3 3-D, 1 for an estimate), up to 12 satellite
/// numbers, PDOP, HDOP, VDOP, system id: one sentence per system and per 12 satellites.
pub fn gsa(fix: &wire::Fix) -> Vec<String> {
    let dop = fix.diagnostics.dop.as_ref();
    let dops = format!(
        "{},{},{}",
        dop_field(dop.map(|d| d.pdop)),
        dop_field(dop.and_then(|d| d.hdop)),
        dop_field(dop.and_then(|d| d.vdop))
    );
    let mut satellites: Vec<(u8, u32)> = fix.satellites_used.iter().filter_map(|id| nmea_satellite(id)).collect();
    satellites.sort_unstable();
    let talker = talker(fix);
    let mode = if is_estimate(fix) { 1 } else { 3 };
    let sentence_of = |system: u8, numbers: &[(u8, u32)]| {
        let mut body = format!("{talker}GSA,A,{mode}");
        for k in 0..12 {
            body.push(',');
            if let Some((_, n)) = numbers.get(k) {
                let _ = write!(body, "{n:02}");
            }
        }
        let _ = write!(body, ",{dops},{system}");
        sentence(&body)
    };
    if satellites.is_empty() {
        return vec![sentence_of(SYSTEM_GPS, &[])];
    }
    satellites
        .chunk_by(|a, b| a.0 == b.0)
        .flat_map(|of_system| of_system.chunks(12).map(|numbers| sentence_of(numbers[0].0, numbers)))
        .collect()
}

/// GGA, RMC and GSA (one per system) of one fix, in that order, without line terminators
/// (empty for a fix without a geodetic position). `previous` gives RMC its speed and course.
pub fn nmea_sentences(fix: &wire::Fix, previous: Option<&wire::Fix>) -> Vec<String> {
    let (Some(gga), Some(rmc)) = (gga(fix), rmc(fix, previous)) else {
        return Vec::new();
    };
    let mut out = vec![gga, rmc];
    out.extend(gsa(fix));
    out
}

/// [`nmea_sentences`] as NMEA 0183 text: each sentence ended by CR LF.
pub fn nmea(fix: &wire::Fix, previous: Option<&wire::Fix>) -> String {
    nmea_sentences(fix, previous).iter().map(|s| format!("{s}\r\n")).collect()
}

/// The CSV header: time (GPS s), ECEF position (m), geodetic (deg, deg, m), clock bias (m)
/// and drift (m/s), 1-σ of x, y, z, clock bias and drift, satellites used, PDOP, HDOP, and the
/// east/north/up error to the session's reference point (m; empty without one), and the
/// height above mean sea level (EGM96, m).
pub const CSV_HEADER: &str = "t,x,y,z,lat,lon,h,clock_bias,clock_drift,sigma_x,sigma_y,sigma_z,sigma_clock_bias,sigma_clock_drift,satellites_used,pdop,hdop,east,north,up,h_msl";

/// One CSV row (no line terminator); absent values are empty fields.
pub fn csv_row(fix: &wire::Fix) -> String {
    let opt = |v: Option<f64>, digits: usize| v.map(|v| format!("{v:.digits$}")).unwrap_or_default();
    let p = |i: usize| opt(fix.position.get(i).copied(), 4);
    let s = |i: usize| opt(fix.sigma.position.get(i).copied(), 4);
    let g = fix.geodetic.as_ref();
    let dop = fix.diagnostics.dop.as_ref();
    let enu = fix.enu_error.as_ref();
    format!(
        "{:.3},{},{},{},{},{},{},{:.4},{},{},{},{},{:.4},{},{},{},{},{},{},{},{}",
        fix.t,
        p(0),
        p(1),
        p(2),
        opt(g.map(|g| g.latitude_deg), 9),
        opt(g.map(|g| g.longitude_deg), 9),
        opt(g.map(|g| g.height_m), 4),
        fix.clock_bias,
        opt(fix.clock_drift, 4),
        s(0),
        s(1),
        s(2),
        fix.sigma.clock_bias,
        opt(fix.sigma.clock_drift, 4),
        fix.satellites_used.len(),
        opt(dop.map(|d| d.pdop), 3),
        opt(dop.and_then(|d| d.hdop), 3),
        opt(enu.map(|e| e.east), 4),
        opt(enu.map(|e| e.north), 4),
        opt(enu.map(|e| e.up), 4),
        opt(g.and_then(|g| g.height_msl_m), 4),
    )
}

/// The fixes as a GeoJSON FeatureCollection: the track (a LineString, when two or more fixes
/// have a geodetic position) and one Point per fix with its time (GPS s and UTC ISO 8601),
/// clock, σ, satellites used, DOPs, stage, east/north/up error and height above mean sea
/// level. Fixes without a geodetic position are left out.
pub fn geojson(fixes: &[wire::Fix]) -> String {
    use serde_json::{Value, json};
    let located: Vec<(&wire::Fix, &wire::Geodetic)> =
        fixes.iter().filter_map(|f| f.geodetic.as_ref().map(|g| (f, g))).collect();
    let coordinates = |g: &wire::Geodetic| json!([g.longitude_deg, g.latitude_deg, g.height_m]);
    let mut features: Vec<Value> = Vec::with_capacity(located.len() + 1);
    if located.len() >= 2 {
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": located.iter().map(|(_, g)| coordinates(g)).collect::<Vec<_>>()},
            "properties": {"name": "track", "fixes": located.len()},
        }));
    }
    for (fix, g) in &located {
        let dop = fix.diagnostics.dop.as_ref();
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": coordinates(g)},
            "properties": {
                "t": fix.t,
                "utc": GpsTime::from_seconds(fix.t).to_utc(3).map(|u| u.iso8601()),
                "clock_bias_m": fix.clock_bias,
                "clock_drift_m_per_s": fix.clock_drift,
                "sigma_position_m": fix.sigma.position,
                "satellites_used": fix.satellites_used,
                "pdop": dop.map(|d| d.pdop),
                "hdop": dop.and_then(|d| d.hdop),
                "stage": fix.stage,
                "enu_error_m": fix.enu_error.as_ref().map(|e| [e.east, e.north, e.up]),
                "height_msl_m": g.height_msl_m,
            },
        }));
    }
    json!({"type": "FeatureCollection", "features": features}).to_string()
}

/// GPS − UTC (s) at a GPS-seconds time, for callers that label output in UTC.
pub fn leap_seconds_at(t_gps_s: f64) -> i32 {
    gps_minus_utc_s(GpsTime::from_seconds(t_gps_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fix as the session writes it: NYA1's first epoch (2024-05-03 00:00:00 GPS =
    /// 2024-05-02 23:59:42 UTC), position near the station.
    fn fix(t: f64, latitude_deg: f64, longitude_deg: f64) -> wire::Fix {
        let text = format!(
            r#"{{"t": {t}, "position": [1202433.9, 252632.0, 6237772.3], "clock_bias": -0.92, "clock_drift": 0.01,
            "stage": "refined", "quality": "refined", "applied": true, "satellites_used": ["G05", "G07", "G13", "G30"], "residuals": [],
            "sigma": {{"position": [0.5, 0.4, 1.2], "clock_bias": 1.1, "clock_drift": 0.05}},
            "geodetic": {{"latitude_deg": {latitude_deg}, "longitude_deg": {longitude_deg}, "height_m": 83.991}},
            "diagnostics": {{"p_eigen_min": 1.0, "p_eigen_max": 2.0, "p_condition": 2.0, "rate_bound": 0.1,
            "innovation_rms": 1.0, "scale": 1.0, "dop": {{"gdop": 1.9, "pdop": 1.673, "tdop": 0.9, "hdop": 0.764, "vdop": 1.488}}}}}}"#
        );
        wire::decode(&text).unwrap()
    }

    #[test]
    fn checksum_of_a_known_sentence() {
        // The widely quoted example GGA sentence with its published checksum 47.
        let body = "GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,";
        assert_eq!(nmea_checksum(body), 0x47);
    }

    #[test]
    fn gga_fields_hand_checked() {
        // 78.929554362° = 78° 55.77326'; 11.865294876° = 11° 51.91769'.
        let gga = gga(&fix(1_398_729_600.0, 78.929_554_362, 11.865_294_876)).unwrap();
        let body = "GPGGA,235942.00,7855.77326,N,01151.91769,E,1,04,0.76,83.991,M,0.000,M,,";
        assert_eq!(gga, format!("${body}*{:02X}", nmea_checksum(body)));
        // Southern and western hemispheres; minutes that round up carry into degrees.
        let gga = super::gga(&fix(1_398_729_600.0, -33.999_999_999, -70.5)).unwrap();
        assert!(gga.contains(",3400.00000,S,07030.00000,W,"), "{gga}");
    }

    #[test]
    fn rmc_and_gsa_fields() {
        let first = fix(796_435_200.0, 35.160_874_654, 139.613_828_298);
        let rmc = rmc(&first, None).unwrap();
        // 2005-04-02 00:00:00 GPS = 2005-04-01 23:59:47 UTC (13 leap seconds).
        assert!(rmc.starts_with("$GPRMC,235947.00,A,3509.65248,N,13936.82970,E,,,010405,,,A,V*"), "{rmc}");
        let gsa = gsa(&first);
        assert_eq!(gsa.len(), 1);
        assert!(gsa[0].starts_with("$GPGSA,A,3,05,07,13,30,,,,,,,,,1.67,0.76,1.49,1*"), "{}", gsa[0]);
        let body = &gsa[0][1..gsa[0].len() - 3];
        assert_eq!(&gsa[0][gsa[0].len() - 2..], format!("{:02X}", nmea_checksum(body)));
        // A second fix 30 s later and 15.4 m north: 0.5 m/s ≈ 0.972 knots, course 0°.
        let mut second = fix(796_435_230.0, 35.160_874_654, 139.613_828_298);
        let g = second.geodetic.as_ref().unwrap();
        let north = crate::geodesy::enu_rotation(&crate::geodesy::Geodetic {
            latitude_deg: g.latitude_deg,
            longitude_deg: g.longitude_deg,
            height_m: g.height_m,
        })
        .row(1)
        .transpose();
        for (k, p) in second.position.iter_mut().enumerate() {
            *p += 15.0 * north[k];
        }
        let rmc = super::rmc(&second, Some(&first)).unwrap();
        assert!(rmc.contains(",0.972,0.0,020405,"), "{rmc}");
        // Half a metre in 30 s, within the fixes' σ (1.9 m combined): a speed, no course.
        let mut still = fix(796_435_230.0, 35.160_874_654, 139.613_828_298);
        for (k, p) in still.position.iter_mut().enumerate() {
            *p += 0.5 * north[k];
        }
        assert!(super::rmc(&still, Some(&first)).unwrap().contains(",0.032,,020405,"));
    }

    #[test]
    fn multi_system_fixes_use_gn_and_one_gsa_per_system() {
        let mut f = fix(1_398_729_600.0, 78.9, 11.9);
        f.satellites_used = vec!["G05".into(), "E11".into(), "E12".into(), "C19".into()];
        let gsa = gsa(&f);
        assert_eq!(gsa.len(), 3);
        assert!(gsa[1].starts_with("$GNGSA,A,3,11,12,") && gsa[1].contains(",3*"), "{}", gsa[1]);
        assert!(super::gga(&f).unwrap().starts_with("$GNGGA,"));
    }

    #[test]
    fn gga_altitude_is_above_mean_sea_level_with_the_geoid_separation() {
        let mut f = fix(1_398_729_600.0, 78.929_554_362, 11.865_294_876);
        let g = f.geodetic.as_mut().unwrap();
        (g.geoid_undulation_m, g.height_msl_m) = (Some(36.623), Some(83.991 - 36.623));
        let gga = gga(&f).unwrap();
        assert!(gga.contains(",1,04,0.76,47.368,M,36.623,M,,*"), "{gga}");
        assert!(csv_row(&f).ends_with(",47.3680"), "{}", csv_row(&f));
    }

    #[test]
    fn gsa_numbers_satellites_the_nmea_way_twelve_to_a_sentence() {
        let mut f = fix(1_398_729_600.0, 78.9, 11.9);
        // 14 GPS satellites: two GSA sentences, 12 + 2; GGA counts all 14.
        f.satellites_used = (1..=14).map(|p| format!("G{p:02}").into()).collect();
        let gsa = gsa(&f);
        assert_eq!(gsa.len(), 2, "{gsa:?}");
        assert!(gsa[0].starts_with("$GPGSA,A,3,01,02,03,04,05,06,07,08,09,10,11,12,1.67,"), "{}", gsa[0]);
        assert!(gsa[1].starts_with("$GPGSA,A,3,13,14,,,,,,,,,,,1.67,"), "{}", gsa[1]);
        assert!(super::gga(&f).unwrap().contains(",1,14,0.76,"));
        // GLONASS slots are 65-96, SBAS PRN 120 is 33 (GPS system id), QZSS is not listed.
        f.satellites_used = vec!["G05".into(), "S20".into(), "R01".into(), "R24".into(), "J02".into()];
        let gsa = super::gsa(&f);
        assert_eq!(gsa.len(), 2, "{gsa:?}");
        assert!(gsa[0].starts_with("$GNGSA,A,3,05,33,,") && gsa[0].contains(",1*"), "{}", gsa[0]);
        assert!(gsa[1].starts_with("$GNGSA,A,3,65,88,,") && gsa[1].contains(",2*"), "{}", gsa[1]);
        // One system other than GPS: its own talker.
        f.satellites_used = vec!["E11".into(), "E12".into(), "E19".into(), "E24".into()];
        assert!(super::gga(&f).unwrap().starts_with("$GAGGA,"));
        f.satellites_used = vec!["C19".into(), "C20".into(), "C21".into(), "C22".into()];
        assert!(super::rmc(&f, None).unwrap().starts_with("$GBRMC,"));
    }

    #[test]
    fn a_fix_without_enough_satellites_is_flagged_as_an_estimate() {
        let mut f = fix(1_398_729_600.0, 78.9, 11.9);
        f.satellites_used.truncate(2);
        f.diagnostics.dop = None;
        let gga = gga(&f).unwrap();
        assert!(gga.contains(",E,6,02,,"), "{gga}");
        let rmc = rmc(&f, None).unwrap();
        assert!(rmc.contains(",V,7854.00000,N,") && rmc.contains(",,,E,V*"), "{rmc}");
        assert!(gsa(&f)[0].starts_with("$GPGSA,A,1,05,07,,"), "{:?}", gsa(&f));
    }

    #[test]
    fn times_round_before_splitting_and_leap_seconds_print_60() {
        // GPS 2017-01-01 00:00:17 is the leap second UTC 2016-12-31 23:59:60.
        let leap = GpsTime::from_calendar(2017, 1, 1, 0, 0, 17.0).seconds();
        assert_eq!(utc_fields(leap), ("235960.00".to_string(), "311216".to_string()));
        assert_eq!(utc_fields(leap + 1.0), ("000000.00".to_string(), "010117".to_string()));
        // 23:59:59.996 UTC rounds to the next day, not to "235960.00".
        let late = GpsTime::from_calendar(2024, 5, 3, 0, 0, 17.996).seconds();
        assert_eq!(utc_fields(late), ("000000.00".to_string(), "030524".to_string()));
        // A time with no calendar: empty fields, no panic.
        assert_eq!(utc_fields(-1e300), (String::new(), String::new()));
        assert!(gga(&fix(f64::MAX, 78.9, 11.9)).unwrap().starts_with("$GPGGA,,7854"));
        let later = GpsTime::from_calendar(2024, 5, 3, 0, 0, 17.9996).seconds();
        let v: serde_json::Value = serde_json::from_str(&geojson(&[fix(later, 78.9, 11.9)])).unwrap();
        assert_eq!(v["features"][0]["properties"]["utc"], "2024-05-03T00:00:00.000Z");
    }

    #[test]
    fn csv_and_geojson() {
        let fixes = [fix(1_398_729_600.0, 78.9, 11.9), fix(1_398_729_630.0, 78.9, 11.9)];
        let row = csv_row(&fixes[0]);
        assert_eq!(row.split(',').count(), CSV_HEADER.split(',').count());
        assert!(row.starts_with("1398729600.000,1202433.9000,252632.0000,6237772.3000,78.900000000,"), "{row}");
        assert!(row.ends_with(",4,1.673,0.764,,,,"), "{row}");
        let mut with_reference = fixes[0].clone();
        with_reference.enu_error =
            Some(wire::EnuError { east: 0.5, north: -1.25, up: 2.0, horizontal: 1.346, distance: 2.41 });
        assert!(csv_row(&with_reference).ends_with(",0.764,0.5000,-1.2500,2.0000,"));
        let v: serde_json::Value = serde_json::from_str(&geojson(&fixes)).unwrap();
        assert_eq!(v["type"], "FeatureCollection");
        assert_eq!(v["features"][0]["geometry"]["type"], "LineString");
        assert_eq!(v["features"][0]["geometry"]["coordinates"][1][0], 11.9);
        assert_eq!(v["features"][1]["properties"]["utc"], "2024-05-02T23:59:42.000Z");
        assert_eq!(v["features"].as_array().unwrap().len(), 3);
        assert_eq!(leap_seconds_at(1_398_729_600.0), 18);
    }
}

/// The text formats of `solve --format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// One `wire::Fix` JSON object per line.
    Json,
    /// GGA, RMC, GSA sentences per fix.
    Nmea,
    /// [`CSV_HEADER`] then one row per fix.
    Csv,
    /// One GeoJSON FeatureCollection at the end.
    GeoJson,
}

impl std::str::FromStr for Format {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "json" => Ok(Self::Json),
            "nmea" => Ok(Self::Nmea),
            "csv" => Ok(Self::Csv),
            "geojson" => Ok(Self::GeoJson),
            other => Err(format!("unknown format {other:?} (json, nmea, csv, geojson)")),
        }
    }
}

/// Turns a stream of fixes into text in one [`Format`]: [`Self::start`], then
/// [`Self::push`] per fix, then [`Self::finish`]; each returns what to write next. It keeps
/// the previous fix (RMC's speed and course) and, for GeoJSON, every fix.
#[derive(Clone, Debug)]
pub struct FixWriter {
    format: Format,
    previous: Option<wire::Fix>,
    collected: Vec<wire::Fix>,
    /// The last JSON line's length: the next one's buffer is allocated at about its size
    /// rather than grown from empty (six reallocations and copies of a 4 kB fix).
    json_len: usize,
}

impl FixWriter {
    /// A writer in `format`.
    pub fn new(format: Format) -> Self {
        Self { format, previous: None, collected: Vec::new(), json_len: 0 }
    }

    /// Text before the first fix (the CSV header).
    pub fn start(&self) -> String {
        match self.format {
            Format::Csv => format!("{CSV_HEADER}\n"),
            _ => String::new(),
        }
    }

    /// The text of one fix. Only NMEA made here keeps the fix (RMC's speed and course of the
    /// next one), only GeoJSON collects it: the other formats copy nothing.
    pub fn push(&mut self, fix: &wire::Fix) -> String {
        match self.format {
            Format::Json => {
                let mut line = Vec::with_capacity(self.json_len + self.json_len / 8 + 64);
                if wire::compact::to_json(fix, &mut line).is_err() {
                    return String::new();
                }
                line.push(b'\n');
                self.json_len = line.len();
                // serde_json writes UTF-8 only.
                String::from_utf8(line).unwrap_or_default()
            }
            // The session's own sentences when it made them (`output.nmea`), else from here.
            Format::Nmea => match &fix.nmea {
                Some(sentences) => sentences.iter().map(|s| format!("{s}\r\n")).collect(),
                None => {
                    let text = nmea(fix, self.previous.as_ref());
                    self.previous = Some(fix.clone());
                    text
                }
            },
            Format::Csv => csv_row(fix) + "\n",
            Format::GeoJson => {
                self.collected.push(fix.clone());
                String::new()
            }
        }
    }

    /// Text after the last fix (the GeoJSON document).
    pub fn finish(self) -> String {
        match self.format {
            Format::GeoJson => geojson(&self.collected) + "\n",
            _ => String::new(),
        }
    }
}
