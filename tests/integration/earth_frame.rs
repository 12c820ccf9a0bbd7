//! Earth-frame outputs of a session (`"output"`): the east/north/up error to a reference point
//! and NMEA 0183 sentences on every fix. Checked against this file's own geodesy
//! (`support::enu_offset`) and its own reading of the sentences; the service path is in
//! `server.rs`.

use riccati_pnt::session::Session;
use riccati_pnt::sim::{ScenarioConfig, generate_3d};
use riccati_pnt::wire::{self, Epoch, Fix};

use crate::support::{enu_offset, fixture, reference_position, run_binary};

const METRES_PER_SECOND_PER_KNOT: f64 = 1852.0 / 3600.0;

fn session(json: &str) -> Session {
    Session::new(wire::decode(json).unwrap()).unwrap()
}

/// The path of the field a session object is refused for.
fn refused(json: &str) -> (String, String) {
    let e = Session::new(wire::decode(json).unwrap()).map(|_| ()).unwrap_err();
    assert!(matches!(e, riccati_pnt::session::SessionError::InvalidConfig(_)), "{e}");
    (e.field().path.clone(), e.field().message.clone())
}

fn nya1_epochs() -> Vec<Epoch> {
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    text.lines().map(|l| wire::decode(l).unwrap()).collect()
}

#[test]
fn output_settings_that_cannot_apply_are_refused_with_their_path() {
    let (path, message) = refused(r#"{"model": "clock_bias", "dimension": 2, "output": {"nmea": true}}"#);
    assert_eq!(path, "output.nmea");
    assert!(message.contains("Earth-fixed"), "{message}");
    let (path, _) = refused(
        r#"{"model": "clock_bias", "dimension": 3, "frame": "local", "output": {"reference_position": [6378137, 0, 0]}}"#,
    );
    assert_eq!(path, "output.reference_position");
    let (path, _) = refused(
        r#"{"model": "direction", "dimension": 3, "tuning": {"paper": {"k": 1, "p0": 1, "q": 1, "v": 1}}, "output": {"nmea": true}}"#,
    );
    assert_eq!(path, "output.nmea");
    let (path, message) =
        refused(r#"{"model": "clock_bias", "dimension": 3, "output": {"reference_position": [6378137, 0]}}"#);
    assert_eq!(path, "output.reference_position");
    assert!(message.contains("3 components"), "{message}");
    // Latitude, longitude, height where ECEF metres belong.
    let (path, message) =
        refused(r#"{"model": "clock_bias", "dimension": 3, "output": {"reference_position": [78.93, 11.87, 84.0]}}"#);
    assert_eq!(path, "output.reference_position");
    assert!(message.contains("latitude"), "{message}");
    // Millimetres where metres belong (NYA1's position × 1000).
    let (path, message) = refused(
        r#"{"model": "clock_bias", "dimension": 3, "output": {"reference_position": [1202434130.3, 252632221.2, 6237772435.1]}}"#,
    );
    assert_eq!(path, "output.reference_position");
    assert!(message.contains("millimetres"), "{message}");
    // Unknown settings are named too.
    let e = wire::decode::<wire::SessionConfig>(r#"{"model": "clock_bias", "dimension": 3, "output": {"nmae": true}}"#)
        .unwrap_err();
    assert!(e.to_string().contains("output.nmae"), "{e}");
}

/// A reference point 1 km east of a static receiver: once converged, every fix reports
/// (−1000, 0, 0) within its own σ, and `distance` is the plain ECEF distance.
#[test]
fn enu_error_to_a_point_one_kilometre_east_of_the_receiver() {
    let cfg =
        ScenarioConfig { range_sigma_m: 0.5, duration_s: 300.0, ..ScenarioConfig::default_for("gps-static").unwrap() };
    let run = generate_3d("gps-static", &cfg).unwrap();
    let truth: Vec<f64> = run[0].truth.position.as_slice().to_vec();
    let (x, y) = (truth[0], truth[1]);
    let east = [-y / x.hypot(y), x / x.hypot(y), 0.0];
    let reference: Vec<f64> = (0..3).map(|k| truth[k] + 1000.0 * east[k]).collect();
    let config = format!(
        r#"{{"model": "clock_bias", "dimension": 3, "output": {{"reference_position": [{}, {}, {}]}}}}"#,
        reference[0], reference[1], reference[2]
    );
    let epochs: Vec<Epoch> = run.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
    let fixes = session(&config).process_batch(&epochs).unwrap();
    let reference: [f64; 3] = reference.try_into().unwrap();
    for fix in &fixes {
        let e = fix.enu_error.as_ref().expect("frame auto resolved to ECEF: enu_error on every fix");
        let expected = enu_offset(&reference, &fix.position);
        assert!((e.east - expected[0]).abs() < 1e-6 && (e.north - expected[1]).abs() < 1e-6);
        assert!((e.up - expected[2]).abs() < 1e-6);
        let d: f64 = fix.position.iter().zip(&reference).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        assert!((e.distance - d).abs() < 1e-6);
    }
    for fix in &fixes[fixes.len() / 2..] {
        let e = fix.enu_error.as_ref().unwrap();
        // 1 km east is not exactly on the receiver's horizon: the point sits ~80 mm above it
        // (1000² / 2R) — within σ, but stated so the test reads right.
        let sigma = fix.sigma.position.iter().cloned().fold(0.0, f64::max);
        assert!((e.east + 1000.0).abs() < 5.0 * sigma, "east {} (σ {sigma})", e.east);
        assert!(e.north.abs() < 5.0 * sigma && (e.up + 0.08).abs() < 5.0 * sigma, "{e:?} (σ {sigma})");
    }
    // A local (room) constellation under frame auto cannot give Earth-frame outputs: the
    // epoch that would make the frame local is refused, naming its satellites, and nothing
    // changes; the same session without `output` runs.
    let room = ScenarioConfig { duration_s: 2.0, ..ScenarioConfig::default_for("room-static").unwrap() };
    let epochs: Vec<Epoch> = generate_3d("room-static", &room)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect();
    for output in [r#"{"reference_position": [6378137, 0, 0]}"#, r#"{"nmea": true}"#] {
        let mut s = session(&format!(r#"{{"model": "clock_bias", "dimension": 3, "output": {output}}}"#));
        let e = s.process_batch(&epochs).unwrap_err();
        assert_eq!((e.code().as_str(), e.path().as_str()), ("invalid_value", "epochs[0].satellites"), "{e}");
        assert!(e.field().message.contains("frame ecef"), "{e}");
        assert_eq!(s.counters().epochs, 0);
    }
    assert!(session(r#"{"model": "clock_bias", "dimension": 3}"#).process_batch(&epochs).is_ok());
}

/// `$body*hh` with the checksum checked here: the body's fields.
fn fields(sentence: &str) -> Vec<&str> {
    assert!(sentence.starts_with('$') && !sentence.ends_with('\n'), "{sentence:?}");
    let (body, checksum) = sentence[1..].rsplit_once('*').expect("a checksum");
    let xor = body.bytes().fold(0u8, |a, b| a ^ b);
    assert_eq!(checksum, format!("{xor:02X}"), "{sentence}");
    body.split(',').collect()
}

/// `ddmm.mmmmm` / `dddmm.mmmmm` and a hemisphere to signed degrees.
fn degrees(value: &str, hemisphere: &str, degree_digits: usize) -> f64 {
    let d: f64 = value[..degree_digits].parse().unwrap();
    let m: f64 = value[degree_digits..].parse().unwrap();
    let v = d + m / 60.0;
    if hemisphere == "S" || hemisphere == "W" { -v } else { v }
}

fn check_sentences(fix: &Fix, previous: Option<&Fix>) {
    let sentences = fix.nmea.as_ref().expect("output.nmea: every ECEF fix carries sentences");
    assert_eq!(sentences.len(), 3, "GGA, RMC, one GSA (GPS only): {sentences:?}");
    let g = fix.geodetic.as_ref().unwrap();
    let dop = fix.diagnostics.dop.as_ref().unwrap();

    let gga = fields(&sentences[0]);
    assert_eq!(gga[0], "GPGGA");
    assert!((degrees(gga[2], gga[3], 2) - g.latitude_deg).abs() < 1e-7, "{gga:?}");
    assert!((degrees(gga[4], gga[5], 3) - g.longitude_deg).abs() < 1e-7, "{gga:?}");
    assert_eq!(gga[6], "1");
    assert_eq!(gga[7].parse::<usize>().unwrap(), fix.satellites_used.len());
    assert_eq!(gga[8], format!("{:.2}", dop.hdop.unwrap()));
    // Altitude above mean sea level plus geoid separation is the ellipsoidal height; the
    // session's cached EGM96 undulation is the one at this fix to 0.1 m.
    let (altitude, separation) = (gga[9].parse::<f64>().unwrap(), gga[11].parse::<f64>().unwrap());
    assert!((altitude + separation - g.height_m).abs() < 2e-3, "{gga:?}");
    let n = riccati_pnt::geodesy::geoid_undulation_m(g.latitude_deg, g.longitude_deg).unwrap();
    assert!((separation - n).abs() < 0.1, "separation {separation} m, EGM96 here {n} m");
    assert_eq!(g.geoid_undulation_m.map(|u| format!("{u:.3}")), Some(gga[11].to_string()));

    let rmc = fields(&sentences[1]);
    assert_eq!((rmc[0], rmc[2], rmc[1]), ("GPRMC", "A", gga[1]));
    // Speed over ground: the fix's estimated velocity when it has one, else the movement from
    // the previous fix.
    match (&fix.velocity, previous) {
        (Some(v), _) => {
            let at = fix.position[..].try_into().unwrap();
            let ahead: Vec<f64> = fix.position.iter().zip(v).map(|(x, v)| x + v).collect();
            let [e, n, _] = enu_offset(&at, &ahead);
            let knots = e.hypot(n) / METRES_PER_SECOND_PER_KNOT;
            assert!((rmc[7].parse::<f64>().unwrap() - knots).abs() < 1.5e-3, "{rmc:?} vs {knots}");
        }
        (None, None) => assert_eq!((rmc[7], rmc[8]), ("", "")),
        (None, Some(p)) => {
            let [e, n, _] = enu_offset(&p.position[..].try_into().unwrap(), &fix.position);
            let knots = e.hypot(n) / (fix.t - p.t) / METRES_PER_SECOND_PER_KNOT;
            assert!((rmc[7].parse::<f64>().unwrap() - knots).abs() < 1.5e-3, "{rmc:?} vs {knots}");
        }
    }

    let gsa = fields(&sentences[2]);
    assert_eq!((gsa[0], gsa[1], gsa[2]), ("GPGSA", "A", "3"));
    let prns: Vec<String> = gsa[3..15].iter().filter(|p| !p.is_empty()).map(|p| format!("G{p}")).collect();
    let used: Vec<String> = fix.satellites_used.iter().take(12).map(|id| id.to_string()).collect();
    assert_eq!(prns, used);
    assert_eq!(
        gsa[15..18],
        [format!("{:.2}", dop.pdop), format!("{:.2}", dop.hdop.unwrap()), format!("{:.2}", dop.vdop.unwrap())]
    );
}

#[test]
fn nmea_on_every_fix_of_a_real_station_whatever_the_batching() {
    let config = r#"{"model": "clock_bias", "dimension": 3, "output": {"nmea": true}}"#;
    let epochs = nya1_epochs();
    let whole = session(config).process_batch(&epochs).unwrap();
    // 2024-05-03 00:00:00 GPS is 2024-05-02 23:59:42 UTC (18 leap seconds).
    let first_gga = fields(&whole[0].nmea.as_ref().unwrap()[0]);
    assert_eq!(first_gga[1], "235942.00");
    assert_eq!(fields(&whole[0].nmea.as_ref().unwrap()[1])[9], "020524");
    for (k, fix) in whole.iter().enumerate() {
        check_sentences(fix, k.checked_sub(1).map(|p| &whole[p]));
    }
    // RMC's speed and course come from the previous fix, also across batches.
    let mut s = session(config);
    let mut pieces = Vec::new();
    for range in [0..1, 1..8, 8..60, 60..epochs.len()] {
        pieces.extend(s.process_batch(&epochs[range]).unwrap());
    }
    assert_eq!(pieces, whole);
    // The same sentences as the command line's `--format nmea`.
    let session_path = fixture("sessions/gnss-default.json");
    let epochs_path = fixture("real/nya1_2024124/epochs.jsonl");
    let out = run_binary(
        &["solve", "--session", session_path.to_str().unwrap(), "--format", "nmea", epochs_path.to_str().unwrap()],
        b"",
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let from_fields: String = whole.iter().flat_map(|f| f.nmea.as_ref().unwrap()).map(|s| format!("{s}\r\n")).collect();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), from_fields);
}

/// `solve --reference-position` adds the east/north/up columns to the CSV.
#[test]
fn solve_reference_position_fills_the_csv_east_north_up_columns() {
    let reference = reference_position("nya1_2024124");
    let session_path = fixture("sessions/gnss-default.json");
    let epochs_path = fixture("real/nya1_2024124/epochs.jsonl");
    let reference_arg = format!("{},{},{}", reference[0], reference[1], reference[2]);
    let args = [
        "solve",
        "--session",
        session_path.to_str().unwrap(),
        "--format",
        "csv",
        "--reference-position",
        &reference_arg,
        epochs_path.to_str().unwrap(),
    ];
    let out = run_binary(&args, b"");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
    assert_eq!(rows.len(), 120);
    for row in &rows {
        let expected = enu_offset(&reference, &[row[col("x")], row[col("y")], row[col("z")]]);
        // The CSV prints positions and ENU to 0.1 mm.
        for (k, name) in ["east", "north", "up"].iter().enumerate() {
            assert!((row[col(name)] - expected[k]).abs() < 2e-4, "{name}: {} vs {}", row[col(name)], expected[k]);
        }
    }
    // A malformed reference is refused before anything runs.
    let out = run_binary(&["solve", "--session", session_path.to_str().unwrap(), "--reference-position", "1,2,3"], b"");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("output.reference_position"));
}

/// Every residual of an Earth-fixed fix says where its satellite stands in the fix's sky,
/// against an independent east/north/up; a local frame has no sky.
#[test]
fn residuals_carry_the_satellites_azimuth_and_elevation() {
    let epochs = nya1_epochs();
    let mut s = session(r#"{"model": "clock_bias", "dimension": 3}"#);
    let fixes = s.process_batch(&epochs[..20]).unwrap();
    let mut checked = 0;
    for (fix, epoch) in fixes.iter().zip(&epochs) {
        let receiver = [fix.position[0], fix.position[1], fix.position[2]];
        for r in &fix.residuals {
            let satellite = epoch.satellites.iter().find(|s| *s.id == *r.id).unwrap();
            let [e, n, u] = enu_offset(&receiver, &satellite.position);
            let elevation = u.atan2(e.hypot(n)).to_degrees();
            let azimuth = e.atan2(n).to_degrees().rem_euclid(360.0);
            let (az, el) = (r.azimuth_deg.expect("azimuth"), r.elevation_deg.expect("elevation"));
            assert!((el - elevation).abs() < 2e-3, "{}: elevation {el} vs {elevation}", r.id);
            let d = (az - azimuth).rem_euclid(360.0);
            assert!(d.min(360.0 - d) < 2e-3, "{}: azimuth {az} vs {azimuth}", r.id);
            assert!((0.0..360.0).contains(&az));
            // The fixture was reduced with the 10° mask at the snapshot position.
            assert!(el > 9.0, "{}: elevation {el} below the mask", r.id);
            checked += 1;
        }
    }
    assert!(checked > 150, "{checked} residuals checked");
    let mut local = session(r#"{"model": "clock_bias", "dimension": 2, "frame": "local"}"#);
    let epoch: Epoch = wire::decode(
        r#"{"t": 0, "satellites": [{"id": "a", "position": [0, 0], "range": 3}, {"id": "b", "position": [5, 0], "range": 4}, {"id": "c", "position": [0, 5], "range": 4}]}"#,
    )
    .unwrap();
    let fix = local.process_epoch(&epoch).unwrap();
    assert!(fix.residuals.iter().all(|r| r.azimuth_deg.is_none() && r.elevation_deg.is_none()));
}
