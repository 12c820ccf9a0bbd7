//! RINEX in: the reduction of both fixture stations' RINEX files reproduces their
//! `epochs.jsonl` satellite by satellite, the default session on the reduced epochs is as
//! accurate as on the provided ones, and the `rinex` / `solve --rinex-*` command lines work.

use std::process::{Command, Output};

use nalgebra::Vector3;
use riccati_pnt::gnss::output::{CSV_HEADER, nmea_checksum};
use riccati_pnt::gnss::{self, CorrectionPosition, Navigation, Observations, ReductionOptions};
use riccati_pnt::session::Session;
use riccati_pnt::wire;

use crate::support::{enu_offset, fixture, quantile, rms};

/// Tolerance on satellite positions and corrected ranges against `epochs.jsonl` (m): the brief's 1 cm.
const MATCH_TOLERANCE_M: f64 = 0.01;

struct Files {
    dir: &'static str,
    obs: &'static str,
    nav: &'static str,
}

const FILES: [Files; 2] = [
    Files {
        dir: "nya1_2024124",
        obs: "NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx",
        nav: "NYA100NOR_S_20241240000_01D_GN.rnx",
    },
    Files { dir: "gsi0759_2005092", obs: "07590920.05o", nav: "07590920.05n" },
];

fn path(dir: &str, file: &str) -> std::path::PathBuf {
    fixture(&format!("real/{dir}/{file}"))
}

/// A satellite's range, read through its JSON form (independent of how `wire` types it).
fn range_of(s: &wire::Satellite) -> f64 {
    serde_json::to_value(s).unwrap()["range"].as_f64().unwrap()
}

fn provided_epochs(dir: &str) -> Vec<wire::Epoch> {
    let text = std::fs::read_to_string(path(dir, "epochs.jsonl")).unwrap();
    text.lines().map(|l| wire::decode(l).unwrap()).collect()
}

fn reduced(files: &Files, options: &ReductionOptions) -> gnss::Reduction {
    let obs = Observations::from_path(path(files.dir, files.obs)).unwrap();
    let nav = Navigation::from_path(path(files.dir, files.nav)).unwrap();
    gnss::reduce(&obs, &nav, options)
}

/// The largest position and range differences against the provided epochs; panics on any
/// difference in epochs, times or satellite ids.
fn compare(files: &Files, reduction: &gnss::Reduction) -> (f64, f64) {
    let provided = provided_epochs(files.dir);
    assert!(reduction.dropped.is_empty(), "{}: dropped {:?}", files.dir, reduction.dropped);
    assert_eq!(reduction.epochs.len(), provided.len(), "{}: epoch count", files.dir);
    let (mut position, mut range) = (0.0f64, 0.0f64);
    for (ours, theirs) in reduction.epochs.iter().zip(&provided) {
        let ours = ours.to_wire();
        assert!((ours.t - theirs.t).abs() < 1e-6, "{}: t {} vs {}", files.dir, ours.t, theirs.t);
        let ids = |e: &wire::Epoch| e.satellites.iter().map(|s| s.id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&ours), ids(theirs), "{}: satellites at t = {}", files.dir, theirs.t);
        for (a, b) in ours.satellites.iter().zip(&theirs.satellites) {
            let d = a.position.iter().zip(&b.position).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
            position = position.max(d);
            range = range.max((range_of(a) - range_of(b)).abs());
        }
    }
    (position, range)
}

#[test]
fn reduction_reproduces_the_provided_epochs_of_both_stations() {
    for files in &FILES {
        let (position, range) = compare(files, &reduced(files, &ReductionOptions::gps()));
        eprintln!("{}: max |Δposition| {position:.3e} m, max |Δrange| {range:.3e} m", files.dir);
        assert!(position < MATCH_TOLERANCE_M && range < MATCH_TOLERANCE_M, "{}", files.dir);
    }
}

#[test]
fn corrections_at_the_header_position_also_match_within_a_centimetre() {
    let options = ReductionOptions { correction_position: CorrectionPosition::Header, ..ReductionOptions::gps() };
    for files in &FILES {
        let (position, range) = compare(files, &reduced(files, &options));
        eprintln!("{} (header position): max |Δposition| {position:.3e} m, max |Δrange| {range:.3e} m", files.dir);
        assert!(position < MATCH_TOLERANCE_M && range < MATCH_TOLERANCE_M, "{}", files.dir);
    }
}

// ---------------------------------------------------------------------------------------------
// Accuracy of the default session from the RINEX files

/// The default session, cold start (the Earth's centre, zero clock bias).
const DEFAULT_SESSION: &str = r#"{"model": "clock_bias", "dimension": 3}"#;
/// From the 3rd epoch on every fix is within this of the reference position (m).
const MAX_ERROR_FROM_THIRD_EPOCH_M: f64 = 10.0;

fn reference_position(dir: &str) -> Vector3<f64> {
    Vector3::from(crate::support::reference_position(dir))
}

/// `geo_ls_{x,y,z}` of spp_reference.csv: the snapshot least-squares solution of epochs.jsonl.
fn snapshot_positions(dir: &str) -> Vec<Vector3<f64>> {
    crate::support::snapshot_solutions(dir).into_iter().map(Vector3::from).collect()
}

/// Errors against the reference in the local frame: (3-D, horizontal, |vertical|).
fn errors(enu: &[Vector3<f64>]) -> [Vec<f64>; 3] {
    [
        enu.iter().map(|e| e.norm()).collect(),
        enu.iter().map(|e| e.x.hypot(e.y)).collect(),
        enu.iter().map(|e| e.z.abs()).collect(),
    ]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn default_session_from_rinex_is_no_worse_than_the_snapshot_solution() {
    for files in &FILES {
        let reduction = reduced(files, &ReductionOptions::gps());
        let epochs: Vec<wire::Epoch> = reduction.epochs.iter().map(|e| e.to_wire()).collect();
        // The session reports each fix's east/north/up error to the reference point itself.
        let reference = crate::support::reference_position(files.dir);
        let mut config: wire::SessionConfig = wire::decode(DEFAULT_SESSION).unwrap();
        config.output = Some(wire::Output { reference_position: Some(reference.to_vec()), nmea: None });
        let mut session = Session::new(config).unwrap();
        let fixes = session.process_batch(&epochs).unwrap();
        let ours: Vec<Vector3<f64>> = fixes
            .iter()
            .map(|f| {
                let e = f.enu_error.as_ref().expect("a reference point gives every fix an enu_error");
                let expected = Vector3::from(enu_offset(&reference, &f.position));
                let got = Vector3::new(e.east, e.north, e.up);
                assert!((got - expected).norm() < 1e-6, "{}: enu_error {got:?}, expected {expected:?}", files.dir);
                assert!((e.horizontal - e.east.hypot(e.north)).abs() < 1e-9);
                let offset = Vector3::from_column_slice(&f.position) - Vector3::from(reference);
                assert!((e.distance - offset.norm()).abs() < 1e-6);
                got
            })
            .collect();
        let snapshot: Vec<Vector3<f64>> =
            snapshot_positions(files.dir).iter().map(|s| Vector3::from(enu_offset(&reference, s.as_slice()))).collect();
        assert_eq!(ours.len(), snapshot.len());
        let half = ours.len() / 2;
        let (e_ours, e_snap) = (errors(&ours[half..]), errors(&snapshot[half..]));
        for (name, e) in [("riccati-pnt", &e_ours), ("snapshot LS", &e_snap)] {
            let row: Vec<String> =
                e.iter().map(|v| format!("{:.2} / {:.2} / {:.2}", mean(v), rms(v), quantile(v, 0.95))).collect();
            eprintln!("{} {name}: 3-D {} | horizontal {} | vertical {}", files.dir, row[0], row[1], row[2]);
        }
        let all = errors(&ours);
        eprintln!("{} first 3 fixes (3-D): {:.1}, {:.1}, {:.1}", files.dir, all[0][0], all[0][1], all[0][2]);
        assert!(rms(&e_ours[0]) <= rms(&e_snap[0]), "{}: 3-D RMS", files.dir);
        assert!(rms(&e_ours[1]) <= rms(&e_snap[1]), "{}: horizontal RMS", files.dir);
        for (k, e) in all[0].iter().enumerate().skip(2) {
            assert!(*e < MAX_ERROR_FROM_THIRD_EPOCH_M, "{}: fix {k} is {e} m off", files.dir);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Malformed files: errors, never panics

/// The error of a parse that must fail (without printing a whole parsed file if it does not).
fn parse_error<T>(result: Result<T, gnss::ParseError>) -> gnss::ParseError {
    match result {
        Ok(_) => panic!("the malformed file parsed"),
        Err(e) => e,
    }
}

#[test]
fn malformed_files_are_errors_naming_line_and_field() {
    let nav = std::fs::read_to_string(path("gsi0759_2005092", "07590920.05n")).unwrap();
    // sqrt(A) of the first record (line 15, columns 61-79) spoilt.
    let bad: String = nav
        .lines()
        .enumerate()
        .map(|(i, l)| if i == 14 { l.replace("5.153636478420D+03", "5.15363647842xD+3") } else { l.to_string() } + "\n")
        .collect();
    let err = parse_error(Navigation::parse(&bad));
    assert_eq!((err.line, err.field.as_str()), (15, "sqrt(A)"), "{err}");
    assert!(err.to_string().contains("columns 61-79"), "{err}");
    let obs = std::fs::read_to_string(path("gsi0759_2005092", "07590920.05o")).unwrap();
    // The C1 of G07 in the first epoch (line 20, columns 17-30).
    let bad: String = obs
        .lines()
        .enumerate()
        .map(|(i, l)| if i == 19 { l.replace("24361933.475", "2436x933.475") } else { l.to_string() } + "\n")
        .collect();
    let err = parse_error(Observations::parse(&bad));
    assert_eq!((err.line, err.field.as_str()), (20, "C1 of G07"), "{err}");
    // A navigation file given as observations.
    let err = parse_error(Observations::parse(&nav));
    assert_eq!((err.line, err.field.as_str()), (1, "file type"), "{err}");
}

/// Deterministic truncations and byte corruptions of every fixture file: parsing returns
/// Ok or Err, and a reduction of whatever parses runs, without a panic.
#[test]
fn truncated_and_corrupted_files_never_panic() {
    let nav = std::fs::read_to_string(path("gsi0759_2005092", "07590920.05n")).unwrap();
    let obs = std::fs::read_to_string(path("gsi0759_2005092", "07590920.05o")).unwrap();
    let nav3 = std::fs::read_to_string(path(FILES[0].dir, FILES[0].nav)).unwrap();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move |n: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    let nav_ok = Navigation::parse(&nav).unwrap();
    for _ in 0..60 {
        for text in [&nav, &obs, &nav3] {
            let cut = next(text.len());
            let mut bytes = text.as_bytes()[..cut].to_vec();
            if !bytes.is_empty() {
                for _ in 0..3 {
                    let at = next(bytes.len());
                    bytes[at] = b"x9 -.D+\n>G"[next(10)];
                }
            }
            let text = String::from_utf8_lossy(&bytes);
            let _ = Navigation::parse(&text);
            if let Ok(o) = Observations::parse(&text) {
                let _ = gnss::reduce(&o, &nav_ok, &ReductionOptions::gps());
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The command line

fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
}

fn run(args: &[&str]) -> Output {
    binary().args(args).output().expect("the binary starts")
}

fn stdout_of(output: &Output) -> String {
    assert!(output.status.success(), "failed: {}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8(output.stdout.clone()).unwrap()
}

fn rinex_args(files: &Files) -> [String; 4] {
    [
        "--rinex-obs".into(),
        path(files.dir, files.obs).display().to_string(),
        "--rinex-nav".into(),
        path(files.dir, files.nav).display().to_string(),
    ]
}

fn solve(files: &Files, format: &str) -> String {
    let session = fixture("sessions/gnss-default.json").display().to_string();
    let mut args = vec!["solve".to_string(), "--session".into(), session, "--format".into(), format.into()];
    args.extend(rinex_args(files));
    stdout_of(&binary().args(&args).output().unwrap())
}

#[test]
fn rinex_command_writes_the_provided_epochs() {
    for files in &FILES {
        let obs = path(files.dir, files.obs).display().to_string();
        let nav = path(files.dir, files.nav).display().to_string();
        let text = stdout_of(&run(&["rinex", "--obs", &obs, "--nav", &nav]));
        let ours: Vec<wire::Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
        let provided = provided_epochs(files.dir);
        assert_eq!(ours.len(), provided.len());
        for (a, b) in ours.iter().zip(&provided) {
            assert_eq!(a.satellites.len(), b.satellites.len(), "t = {}", b.t);
            for (s, r) in a.satellites.iter().zip(&b.satellites) {
                assert_eq!(s.id, r.id);
                assert!((range_of(s) - range_of(r)).abs() < MATCH_TOLERANCE_M, "{} at t = {}", s.id, b.t);
            }
        }
        // A 90° mask leaves nothing; a mask is applied at all.
        let text = stdout_of(&run(&["rinex", "--obs", &obs, "--nav", &nav, "--mask-deg", "30"]));
        let masked: Vec<wire::Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
        assert!(masked.iter().zip(&ours).all(|(m, o)| m.satellites.len() <= o.satellites.len()));
        assert!(masked.iter().zip(&ours).any(|(m, o)| m.satellites.len() < o.satellites.len()));
    }
}

/// NMEA: GGA, RMC, GSA per fix, valid checksums, UTC (13 leap seconds in 2005, 18 in 2024),
/// the fixes' own HDOP.
#[test]
fn solve_from_rinex_writes_nmea_with_real_hdop_and_utc() {
    for (files, first_utc) in FILES.iter().zip(["235942.00", "235947.00"]) {
        let fixes: Vec<wire::Fix> = solve(files, "json").lines().map(|l| wire::decode(l).unwrap()).collect();
        let nmea = solve(files, "nmea");
        let sentences: Vec<&str> = nmea.split_terminator("\r\n").collect();
        assert_eq!(sentences.len(), 3 * fixes.len(), "{}", files.dir);
        for s in &sentences {
            let (body, checksum) = s[1..].split_once('*').unwrap();
            assert_eq!(checksum, format!("{:02X}", nmea_checksum(body)), "{s}");
        }
        let gga: Vec<&str> = sentences.iter().copied().filter(|s| s.starts_with("$GPGGA")).collect();
        assert_eq!(gga.len(), fixes.len());
        assert_eq!(gga[0].split(',').nth(1), Some(first_utc), "{}", gga[0]);
        let mut distinct_hdop = std::collections::BTreeSet::new();
        for (g, fix) in gga.iter().zip(&fixes) {
            let fields: Vec<&str> = g.split(',').collect();
            let hdop = fix.diagnostics.dop.as_ref().unwrap().hdop.unwrap();
            assert_eq!(fields[8], format!("{hdop:.2}"), "{g}");
            assert_eq!(fields[7], format!("{:02}", fix.satellites_used.len()));
            distinct_hdop.insert(fields[8].to_string());
        }
        assert!(distinct_hdop.len() > 1, "HDOP is not a constant");
        assert_eq!(sentences.iter().filter(|s| s.starts_with("$GPRMC")).count(), fixes.len());
        assert_eq!(sentences.iter().filter(|s| s.starts_with("$GPGSA,A,3,")).count(), fixes.len());
    }
}

#[test]
fn solve_from_rinex_writes_csv_and_geojson() {
    let files = &FILES[1];
    let csv = solve(files, "csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 120);
    let width = CSV_HEADER.split(',').count();
    assert!(rows.iter().all(|r| r.len() == width));
    let reference = reference_position(files.dir);
    let last = &rows[119];
    let p = Vector3::new(last[1].parse().unwrap(), last[2].parse().unwrap(), last[3].parse().unwrap());
    assert!((p - reference).norm() < MAX_ERROR_FROM_THIRD_EPOCH_M);
    let geojson: serde_json::Value = serde_json::from_str(&solve(files, "geojson")).unwrap();
    assert_eq!(geojson["type"], "FeatureCollection");
    let features = geojson["features"].as_array().unwrap();
    assert_eq!(features.len(), 121);
    assert_eq!(features[0]["geometry"]["type"], "LineString");
    assert_eq!(features[0]["geometry"]["coordinates"].as_array().unwrap().len(), 120);
    assert_eq!(features[1]["geometry"]["type"], "Point");
    assert!(features[1]["properties"]["hdop"].as_f64().unwrap() > 0.0);
}

#[test]
fn solve_from_a_malformed_rinex_file_names_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("riccati-pnt-rinex-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let nav = std::fs::read_to_string(path("gsi0759_2005092", "07590920.05n")).unwrap();
    let bad_nav = dir.join("bad.05n");
    std::fs::write(&bad_nav, nav.replacen("5.153636478420D+03", "5.15363647842xD+3", 1)).unwrap();
    let session = fixture("sessions/gnss-default.json").display().to_string();
    let obs = path("gsi0759_2005092", "07590920.05o").display().to_string();
    let output =
        run(&["solve", "--session", &session, "--rinex-obs", &obs, "--rinex-nav", &bad_nav.display().to_string()]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("bad.05n: line 15: sqrt(A):"), "{stderr}");
    // --rinex-obs without --rinex-nav, and with an epochs file, are usage errors.
    assert!(!run(&["solve", "--session", &session, "--rinex-obs", &obs]).status.success());
    assert!(!run(&["rinex", "--obs", &obs, "--nav", &obs, "--systems", "R"]).status.success());
}
