//! RINEX in: the reduction of both fixture stations' RINEX files reproduces their
//! `epochs.jsonl` satellite by satellite, the default session on the reduced epochs is as
//! accurate as on the provided ones, and the `rinex` / `solve --rinex-*` command lines work;
//! Compact RINEX and gzip are read as the files they compress.

use std::process::{Command, Output};

use nalgebra::Vector3;
use riccati_pnt::gnss::output::{CSV_HEADER, nmea_checksum};
use riccati_pnt::gnss::{self, CorrectionPosition, GnssError, Navigation, Observations, ReductionOptions, crinex};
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
        let ours = riccati_pnt::session::convert::wire_epoch(&ours.epoch, None);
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
        let epochs: Vec<wire::Epoch> =
            reduction.epochs.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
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

// ---------------------------------------------------------------------------------------------
// Compact RINEX (Hatanaka) and gzip

/// Each station's observation file as Compact RINEX, made with RNX2CRX 4.1.0
/// (fixtures/real/README.md): NYA1's (CRINEX 3.0) gzipped, 0759's (CRINEX 1.0) plain.
const COMPACT_OBS: [&str; 2] = ["NYA100NOR_S_20241240000_01H_30S_MO_first1h.crx.gz", "07590920.05d"];

/// A file's text, gunzipped here with flate2 if it is gzip (independently of the library's reader).
fn text_of(path: &std::path::Path) -> String {
    use std::io::Read;
    let bytes = std::fs::read(path).unwrap();
    if path.extension().is_some_and(|e| e == "gz") {
        let mut text = String::new();
        flate2::read::GzDecoder::new(bytes.as_slice()).read_to_string(&mut text).unwrap();
        text
    } else {
        String::from_utf8(bytes).unwrap()
    }
}

/// `Ok` if the two texts are equal, else the first line where they differ.
fn same_text(ours: &str, theirs: &str) -> Result<(), String> {
    match ours.lines().zip(theirs.lines()).enumerate().find(|(_, (a, b))| a != b) {
        Some((i, (a, b))) => Err(format!("line {}:\n ours   {a:?}\n theirs {b:?}", i + 1)),
        None if ours != theirs => {
            Err(format!("{} vs {} lines (or line ends)", ours.lines().count(), theirs.lines().count()))
        }
        None => Ok(()),
    }
}

/// The real CRX2RNX (4.1.0) restores both fixtures to their original RINEX files byte for byte
/// (trailing blanks included; checksums in fixtures/real/README.md), so the original is what
/// CRX2RNX wrote, and ours must equal it exactly.
#[test]
fn compact_rinex_fixtures_decompress_to_what_crx2rnx_wrote() {
    for (files, compact) in FILES.iter().zip(COMPACT_OBS) {
        let crx = text_of(&path(files.dir, compact));
        let ours = crinex::decompress(&crx).unwrap_or_else(|e| panic!("{compact}: {e}"));
        let crx2rnx = std::fs::read_to_string(path(files.dir, files.obs)).unwrap();
        same_text(&ours, &crx2rnx).unwrap_or_else(|e| panic!("{compact}: {e}"));
        eprintln!("{compact}: {} bytes -> {} bytes, identical to CRX2RNX", crx.len(), ours.len());
    }
}

fn without_lines(mut reduction: gnss::Reduction) -> gnss::Reduction {
    reduction.epochs.iter_mut().for_each(|e| e.line = 0);
    reduction.dropped.iter_mut().for_each(|d| d.line = 0);
    reduction
}

/// Through `Observations::from_path` (gzip, then Compact RINEX), both stations give the plain
/// files' observations and reduce to the same epochs: the same satellites, bit for bit the same
/// positions and ranges. Epoch lines are those of the compressed file.
#[test]
fn compact_rinex_fixtures_reduce_to_the_same_epochs_as_the_plain_files() {
    let all_systems = ReductionOptions { systems: gnss::System::ALL.to_vec(), ..ReductionOptions::gps() };
    for (files, compact) in FILES.iter().zip(COMPACT_OBS) {
        let plain = Observations::from_path(path(files.dir, files.obs)).unwrap();
        let ours = Observations::from_path(path(files.dir, compact)).unwrap();
        assert_eq!(ours.epochs.len(), plain.epochs.len(), "{compact}");
        assert_eq!(
            (ours.version, &ours.marker, ours.approx_position_m),
            (plain.version, &plain.marker, plain.approx_position_m)
        );
        for (a, b) in ours.epochs.iter().zip(&plain.epochs) {
            assert_eq!(
                (a.time, a.flag, &a.pseudoranges),
                (b.time, b.flag, &b.pseudoranges),
                "{compact} line {}",
                a.line
            );
        }
        // Epoch lines: the compressed file's epoch records, in order ('&'/'>' starts the first).
        let crx = text_of(&path(files.dir, compact));
        let first = crx.lines().nth(ours.epochs[0].line - 1).unwrap();
        assert!(first.starts_with(['&', '>']), "{compact}: line {}: {first:?}", ours.epochs[0].line);
        assert!(ours.epochs.windows(2).all(|w| w[0].line < w[1].line));
        let nav = Navigation::from_path(path(files.dir, files.nav)).unwrap();
        for options in [ReductionOptions::gps(), all_systems.clone()] {
            let (a, b) = (gnss::reduce(&ours, &nav, &options), gnss::reduce(&plain, &nav, &options));
            let wire = |r: &gnss::Reduction| {
                r.epochs
                    .iter()
                    .map(|e| serde_json::to_string(&riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).unwrap())
                    .collect::<Vec<_>>()
            };
            assert_eq!(wire(&a), wire(&b), "{compact}: {:?}", options.systems);
            assert!(!a.epochs.is_empty());
            assert_eq!(without_lines(a), without_lines(b), "{compact}: {:?}", options.systems);
        }
    }
}

#[test]
fn rinex_command_reads_compact_and_gzipped_files_as_the_plain_ones() {
    let dir = std::env::temp_dir().join(format!("riccati-pnt-crinex-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (files, compact) in FILES.iter().zip(COMPACT_OBS) {
        let nav = path(files.dir, files.nav).display().to_string();
        // The navigation file gzipped too.
        let nav_gz = dir.join(format!("{}.gz", files.nav));
        let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut encoder, &std::fs::read(&nav).unwrap()).unwrap();
        std::fs::write(&nav_gz, encoder.finish().unwrap()).unwrap();
        let plain =
            stdout_of(&run(&["rinex", "--obs", &path(files.dir, files.obs).display().to_string(), "--nav", &nav]));
        let obs = path(files.dir, compact).display().to_string();
        assert_eq!(stdout_of(&run(&["rinex", "--obs", &obs, "--nav", &nav])), plain, "{compact}");
        assert_eq!(stdout_of(&run(&["rinex", "--obs", &obs, "--nav", &nav_gz.display().to_string()])), plain);
        assert_eq!(plain.lines().count(), 120);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A corrupt or truncated gzip stream is an error naming the file, in the library and the CLI.
#[test]
fn a_corrupt_gzip_file_is_an_error_naming_it() {
    let dir = std::env::temp_dir().join(format!("riccati-pnt-gzip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let gz = std::fs::read(path(FILES[0].dir, COMPACT_OBS[0])).unwrap();
    let mut flipped = gz.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x55;
    for (name, bytes) in [("truncated.crx.gz", &gz[..gz.len() / 2]), ("flipped.crx.gz", &flipped[..])] {
        let bad = dir.join(name);
        std::fs::write(&bad, bytes).unwrap();
        match Observations::from_path(&bad) {
            Err(e @ GnssError::Gzip { .. }) => {
                assert!(e.to_string().starts_with(&format!("{}: corrupt gzip stream: ", bad.display())), "{e}")
            }
            other => panic!("{name}: {other:?}"),
        }
        let nav = path(FILES[0].dir, FILES[0].nav).display().to_string();
        let output = run(&["rinex", "--obs", &bad.display().to_string(), "--nav", &nav]);
        assert!(!output.status.success());
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(name) && stderr.contains("corrupt gzip stream"), "{stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Truncations and byte corruptions of both Compact RINEX fixtures: decompression returns Ok or
/// Err without a panic; a truncated file is an error or gives a prefix of the whole text (the
/// epochs before the cut); whatever decompresses parses (Ok or Err) without a panic.
#[test]
fn truncated_and_corrupted_compact_rinex_never_panics() {
    const TRUNCATIONS: usize = 200;
    const CORRUPTIONS: usize = 200;
    /// What a corrupted byte becomes, three times in four (else any byte).
    const NOISE: &[u8] = b"&> -019\n\x1aG";
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move |n: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    for (files, compact) in FILES.iter().zip(COMPACT_OBS) {
        let crx = text_of(&path(files.dir, compact));
        let whole = crinex::decompress(&crx).unwrap();
        let line_ends: Vec<usize> = crx.match_indices('\n').map(|(i, _)| i + 1).collect();
        let (mut ok, mut err) = (0, 0);
        for k in 0..TRUNCATIONS {
            // Every other cut at the end of a line, where a shorter file may be whole.
            let cut = if k % 2 == 0 { next(crx.len()) } else { line_ends[next(line_ends.len())] };
            match crinex::decompress(&crx[..cut]) {
                Ok(text) => {
                    assert!(whole.starts_with(&text), "{compact}: cut at {cut} is not a prefix");
                    ok += 1;
                }
                Err(e) => {
                    assert!(e.line > 0 && e.line <= crx[..cut].lines().count().max(1), "{compact}: cut at {cut}: {e}");
                    err += 1;
                }
            }
        }
        for _ in 0..CORRUPTIONS {
            let mut bytes = crx.as_bytes().to_vec();
            for _ in 0..1 + next(3) {
                let at = next(bytes.len());
                bytes[at] = if next(4) == 0 { next(256) as u8 } else { NOISE[next(NOISE.len())] };
            }
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(rinex) = crinex::decompress(&text) {
                let _ = Observations::parse(&rinex);
            }
            let _ = Observations::parse(&text);
        }
        eprintln!("{compact}: {TRUNCATIONS} truncations: {ok} Ok (prefixes), {err} Err; {CORRUPTIONS} corruptions");
        assert!(ok > 0 && err > 0, "{compact}: {ok} Ok, {err} Err");
    }
}
