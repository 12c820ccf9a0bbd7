//! The command line, run as a user runs it: the real binary, JSON lines through pipes,
//! errors on stderr with a non-zero exit code.

use std::process::Output;

use riccati_pnt::wire::{self, Fix, Uniqueness};

use crate::support::{fixture, rms, run_binary};

/// Run with `stdin` piped in; the whole output.
fn run(args: &[&str], stdin: &[u8]) -> Output {
    run_binary(args, stdin)
}

fn stdout_of(output: &Output) -> String {
    assert!(output.status.success(), "failed: {}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8(output.stdout.clone()).unwrap()
}

fn fixes_of(output: &Output) -> Vec<Fix> {
    stdout_of(output).lines().map(|l| wire::decode(l).unwrap()).collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

#[test]
fn help_lists_every_command() {
    let help = stdout_of(&run(&["--help"], b""));
    for command in ["serve", "solve", "simulate", "check"] {
        assert!(help.contains(command), "--help lacks {command}:\n{help}");
    }
    let list = stdout_of(&run(&["simulate", "--list"], b""));
    for scenario in ["gps-static", "gps-moving", "room-2d", "coplanar"] {
        assert!(list.lines().any(|l| l == scenario), "--list lacks {scenario}:\n{list}");
    }
}

/// `simulate | solve`: every epoch gets a fix, and the fixes reach the simulated truth.
#[test]
fn simulated_runs_piped_into_solve_converge_to_the_truth() {
    let cases = [
        ("gps-moving", "gnss-default.json", 1e-3, 3),
        ("room-2d", "room-2d.json", 1e-6, 2),
        ("room-static", "paper-room.json", 1e-5, 3),
    ];
    for (scenario, session, tolerance_m, dimension) in cases {
        let epochs =
            stdout_of(&run(&["simulate", "--scenario", scenario, "--sigma-m", "0", "--duration-s", "60"], b""));
        let truths: Vec<wire::Epoch> = epochs.lines().map(|l| wire::decode(l).unwrap()).collect();
        let session_path = fixture(&format!("sessions/{session}"));
        let fixes = fixes_of(&run(&["solve", "--session", session_path.to_str().unwrap()], epochs.as_bytes()));
        assert_eq!(fixes.len(), truths.len(), "{scenario}: one fix per epoch");
        let last = fixes.last().unwrap();
        assert_eq!(last.position.len(), dimension);
        let truth = truths.last().unwrap().truth.as_ref().unwrap();
        let error = distance(&last.position, &truth.position);
        assert!(error < tolerance_m, "{scenario} with {session}: final error {error} m");
        assert!(last.diagnostics.p_eigen_min > 0.0, "{scenario}: P positive definite");
    }
}

/// The NYA1 fixture through `solve`, from a file argument: Earth-frame outputs and metres.
#[test]
fn solve_reads_the_real_station_from_a_file() {
    let session = fixture("sessions/gnss-default.json");
    let epochs = fixture("real/nya1_2024124/epochs.jsonl");
    let fixes = fixes_of(&run(&["solve", "--session", session.to_str().unwrap(), epochs.to_str().unwrap()], b""));
    assert_eq!(fixes.len(), 120);
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/reference.json")).unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let reference: Vec<f64> =
        reference["reference_position_ecef_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let errors: Vec<f64> = fixes[60..].iter().map(|f| distance(&f.position, &reference)).collect();
    assert!(rms(&errors) < 4.0, "last-half RMS {} m", rms(&errors));
    let last = fixes.last().unwrap();
    let geodetic = last.geodetic.as_ref().expect("ECEF frame gives geodetic output");
    assert!((geodetic.latitude_deg - 78.93).abs() < 0.01, "Ny-Ålesund latitude {}", geodetic.latitude_deg);
    let dop = last.diagnostics.dop.as_ref().expect("DOPs with enough satellites");
    assert!(dop.hdop.is_some() && dop.vdop.is_some(), "HDOP/VDOP in the Earth frame");
    assert!(last.diagnostics.uniqueness.as_ref().is_some_and(|u| u.verdict == "unique"));
}

#[test]
fn check_reports_the_verdict_of_a_query() {
    let query = fixture("sessions/check-unique.json");
    let report: Uniqueness = wire::decode(&stdout_of(&run(&["check", query.to_str().unwrap()], b""))).unwrap();
    assert_eq!(report.verdict, "unique");
    let coplanar = br#"{"position": [1, 2, 0], "satellites": [
        {"position": [0, 0, 0]}, {"position": [5, 0, 0]}, {"position": [0, 5, 0]},
        {"position": [5, 5, 0]}, {"position": [2, 7, 0]}]}"#;
    let report: Uniqueness = wire::decode(&stdout_of(&run(&["check"], coplanar))).unwrap();
    assert_eq!(report.verdict, "coplanar");
}

/// Bad input: a non-zero exit and a message naming the line and the field; nothing on stdout
/// after the last good epoch.
#[test]
fn bad_input_names_the_line_and_the_field() {
    let session = fixture("sessions/room-2d.json");
    let session = session.to_str().unwrap();
    let good = |t: f64| {
        format!(
            r#"{{"t": {t}, "satellites": [{{"id": "a", "position": [0, 0], "range": 3}}, {{"id": "b", "position": [5, 0], "range": 4}}, {{"id": "c", "position": [0, 5], "range": 4}}, {{"id": "d", "position": [5, 5], "range": 5}}]}}"#
        )
    };
    let cases: [(String, &str); 4] = [
        (r#"{"t": 2, "satellites": [{"id": "a", "position": [0, 0], "range": "far"}]}"#.into(), "satellites[0].range"),
        (
            r#"{"t": 2, "satellites": [{"id": "a", "position": [0, 0, 1], "range": 3}]}"#.into(),
            "satellites[0].position",
        ),
        (good(0.5), "t"),
        (good(2.0).replace(r#""id": "b""#, r#""id": "a""#), "satellites[1].id"),
    ];
    for (third, field) in cases {
        let input = format!("{}\n{}\n{third}\n{}\n", good(0.0), good(1.0), good(3.0));
        let output = run(&["solve", "--session", session], input.as_bytes());
        assert!(!output.status.success(), "accepted bad line {third}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr.contains("line 3") && stderr.contains(field),
            "{third}: stderr does not name line 3 / {field}: {stderr}"
        );
        assert_eq!(String::from_utf8_lossy(&output.stdout).lines().count(), 2, "the two good epochs were solved");
    }
    let output = run(&["solve", "--session", fixture("real/nya1_2024124/reference.json").to_str().unwrap()], b"");
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("invalid session"));
}

/// `-` is stdin, for the epochs of `solve` and the query of `check`.
#[test]
fn a_dash_means_stdin() {
    let session = fixture("sessions/gnss-default.json");
    let epochs = std::fs::read(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let fixes = fixes_of(&run(&["solve", "--session", session.to_str().unwrap(), "-"], &epochs));
    assert_eq!(fixes.len(), 120);
    let query = std::fs::read(fixture("sessions/check-unique.json")).unwrap();
    let report: Uniqueness = wire::decode(&stdout_of(&run(&["check", "-"], &query))).unwrap();
    assert_eq!(report.verdict, "unique");
}

/// `solve … | head -1`: the first fix, then a quiet exit — no "Broken pipe", success.
#[test]
fn solve_into_head_exits_quietly() {
    let binary = env!("CARGO_BIN_EXE_riccati-pnt");
    let session = fixture("sessions/gnss-default.json");
    let epochs = fixture("real/nya1_2024124/epochs.jsonl");
    // 120 fixes are ~400 kB: far more than a pipe holds, so solve is still writing when head
    // has gone.
    let script =
        format!("set -o pipefail; '{binary}' solve --session '{}' '{}' | head -1", session.display(), epochs.display());
    let output = std::process::Command::new("bash").args(["-c", &script]).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "exit {:?}: {stderr}", output.status);
    assert!(!stderr.to_lowercase().contains("broken pipe") && stderr.is_empty(), "{stderr}");
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1);
    wire::decode::<Fix>(stdout.trim()).unwrap();
    // The same for the other writers of stdout.
    let script = format!("set -o pipefail; '{binary}' simulate --scenario gps-moving --duration-s 3000 | head -1");
    let output = std::process::Command::new("bash").args(["-c", &script]).output().unwrap();
    assert!(output.status.success() && output.stderr.is_empty(), "{}", String::from_utf8_lossy(&output.stderr));
}

/// On a pipe, each fix is written as soon as its epoch is read: `solve` works as a live
/// filter (the next epoch is not sent until the previous fix came back).
#[test]
fn solve_flushes_each_fix_to_a_pipe() {
    use std::io::{BufRead, BufReader, Write};
    use std::process::{Command, Stdio};
    let session = fixture("sessions/gnss-default.json");
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
        .args(["solve", "--session", session.to_str().unwrap(), "--format", "nmea"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let (sender, lines) = std::sync::mpsc::channel();
    let stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if sender.send(line.unwrap()).is_err() {
                break;
            }
        }
    });
    for (i, epoch) in text.lines().take(3).enumerate() {
        writeln!(stdin, "{epoch}").unwrap();
        stdin.flush().unwrap();
        // GGA, RMC, GSA of this epoch, while stdin is still open.
        let sentences: Vec<String> = (0..3)
            .map(|_| lines.recv_timeout(std::time::Duration::from_secs(20)).expect("a fix per epoch, at once"))
            .collect();
        assert!(sentences[0].starts_with("$GPGGA") && sentences[1].starts_with("$GPRMC"), "epoch {i}: {sentences:?}");
        assert!(sentences[2].starts_with("$GPGSA"), "epoch {i}: {sentences:?}");
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    reader.join().unwrap();
}

/// Piped stderr gets no progress bar and no colour codes, however long the run.
#[test]
fn no_progress_bars_or_colours_off_a_terminal() {
    let session = fixture("sessions/gnss-default.json");
    let obs = fixture("real/gsi0759_2005092/07590920.05o");
    let nav = fixture("real/gsi0759_2005092/07590920.05n");
    let output = run(
        &[
            "solve",
            "--session",
            session.to_str().unwrap(),
            "--rinex-obs",
            obs.to_str().unwrap(),
            "--rinex-nav",
            nav.to_str().unwrap(),
        ],
        b"",
    );
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains('\r') && !stderr.contains('\u{1b}'), "{stderr:?}");
}

/// `--systems G,E,C` with a navigation file of GPS only: a warning per missing system, so
/// the user knows why those satellites never appear.
#[test]
fn requested_systems_without_ephemerides_are_warned_about() {
    let obs = fixture("real/gsi0759_2005092/07590920.05o");
    let nav = fixture("real/gsi0759_2005092/07590920.05n");
    let output =
        run(&["rinex", "--obs", obs.to_str().unwrap(), "--nav", nav.to_str().unwrap(), "--systems", "G,E,C"], b"");
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("no Galileo ephemeris (E)"), "{stderr}");
    assert!(stderr.contains("no BeiDou ephemeris (C)"), "{stderr}");
    assert!(!stderr.contains("no Gps ephemeris"), "{stderr}");
    let output = run(&["rinex", "--obs", obs.to_str().unwrap(), "--nav", nav.to_str().unwrap()], b"");
    assert!(!String::from_utf8_lossy(&output.stderr).contains("ephemeris ("));
}

/// On a terminal (a pty from util-linux's `script`, where there is one), long runs show their
/// progress on stderr.
#[test]
fn progress_shows_on_a_terminal() {
    let Ok(status) = std::process::Command::new("script").arg("--version").output() else {
        eprintln!("SKIPPED progress_shows_on_a_terminal: no `script` (util-linux) to make a pty");
        return;
    };
    assert!(status.status.success());
    let command = format!(
        "'{}' solve --session '{}' --rinex-obs '{}' --rinex-nav '{}' > /dev/null",
        env!("CARGO_BIN_EXE_riccati-pnt"),
        fixture("sessions/gnss-default.json").display(),
        fixture("real/gsi0759_2005092/07590920.05o").display(),
        fixture("real/gsi0759_2005092/07590920.05n").display(),
    );
    let output = std::process::Command::new("script")
        .args(["-qec", &command, "/dev/null"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let screen = String::from_utf8_lossy(&output.stdout);
    assert!(screen.contains("reading") && screen.contains("07590920.05o"), "{screen:?}");
}
