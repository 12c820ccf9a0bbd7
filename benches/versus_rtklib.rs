//! riccati-pnt against RTKLIB's single-point solver, side by side in one run, on the same
//! RINEX files (`fixtures/real/`: NYA1, RINEX 3.05, 120 epochs of 10–12 GPS satellites; GEONET
//! 0759, RINEX 2.10, 120 epochs of 6–8): `cargo bench --bench versus_rtklib`.
//!
//! RTKLIB is `rnx2rtkp` (2.4.3, the Debian package `rtklib`), run as single point positioning
//! with the same settings as `riccati-pnt solve`'s defaults: `-p 0 -sys G -m 10` (GPS,
//! 10° mask, broadcast Klobuchar ionosphere and Saastamoinen troposphere, RTKLIB's defaults);
//! without it on `PATH` (or at `$RNX2RTKP`) the bench says so and stops. Each row is the
//! median over [`RUNS`] alternating runs, per epoch:
//!
//! * **process, whole file** — the two programs as a user runs them, RINEX files in (page
//!   cache), solutions out (to a scratch file; riccati-pnt's JSON fixes, RTKLIB's `.pos`
//!   text): `riccati-pnt solve --session session.json --rinex-obs … --rinex-nav …` (the
//!   session `{"model":"clock_bias","dimension":3}`) against `rnx2rtkp -p 0 -sys G -m 10 -o … obs nav`;
//! * **RTKLIB solver alone** — `rnx2rtkp`'s whole-file time less that of the same command with
//!   a time window holding no epoch (`-ts`/`-te` a day later: start-up, reading and parsing
//!   the files, no solution), so only its per-epoch solving and output; the generous figure
//!   for RTKLIB;
//! * **riccati-pnt in process** — `Observations::parse`, `Navigation::parse`, `gnss::reduce`,
//!   every epoch through the default session to its `wire::Fix` and its JSON line, in this
//!   process (no start-up), and its session stage alone (epochs already reduced).
//!
//! The ratios are RTKLIB's time over riccati-pnt's. Wall-clock figures on a shared machine
//! are noisy: run it on a quiet one, or several times, and read the medians.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use riccati_pnt::gnss::{self, Navigation, Observations, ReductionOptions};
use riccati_pnt::session::Session;
use riccati_pnt::wire;

/// Runs of each measurement; the median is reported.
const RUNS: usize = 21;
/// In-process repetitions per run (a file takes well under a millisecond of solving).
const IN_PROCESS_REPEATS: usize = 5;
const SESSION: &str = r#"{"model":"clock_bias","dimension":3}"#;

struct Station {
    name: &'static str,
    dir: &'static str,
    obs: &'static str,
    nav: &'static str,
    /// A day after the file's epochs, for RTKLIB's empty window (`-ts`, `-te`).
    empty_window: [&'static str; 4],
}

const STATIONS: [Station; 2] = [
    Station {
        name: "NYA1 2024-124",
        dir: "nya1_2024124",
        obs: "NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx",
        nav: "NYA100NOR_S_20241240000_01D_GN.rnx",
        empty_window: ["2024/05/04", "00:00:00", "2024/05/04", "00:10:00"],
    },
    Station {
        name: "0759 2005-092",
        dir: "gsi0759_2005092",
        obs: "07590920.05o",
        nav: "07590920.05n",
        empty_window: ["2005/04/03", "00:00:00", "2005/04/03", "00:10:00"],
    },
];

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn rnx2rtkp() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("RNX2RTKP") {
        return Some(PathBuf::from(path)).filter(|p| p.is_file());
    }
    std::env::var_os("PATH")?.to_str()?.split(':').map(|d| Path::new(d).join("rnx2rtkp")).find(|p| p.is_file())
}

/// Wall time of one run of `command` (its output to `out`, its progress lines discarded).
fn time_process(command: &mut Command) -> Duration {
    let start = Instant::now();
    let status = command.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null()).status().expect("runs");
    let elapsed = start.elapsed();
    assert!(status.success(), "{command:?}: {status}");
    elapsed
}

/// Solutions (non-comment lines) RTKLIB wrote.
fn rtklib_solutions(pos: &Path) -> usize {
    std::fs::read_to_string(pos)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('%') && !l.trim().is_empty())
        .count()
}

/// riccati-pnt in this process: parse, reduce, solve, serialise every fix (the whole file);
/// and the session stage alone on the reduced epochs. Per run, over [`IN_PROCESS_REPEATS`].
fn riccati_in_process(obs: &str, nav: &str) -> (usize, Duration, Duration) {
    let config: wire::SessionConfig = wire::decode(SESSION).unwrap();
    let whole = || {
        let obs = Observations::parse(obs).expect("fixture parses");
        let nav = Navigation::parse(nav).expect("fixture parses");
        let reduced = gnss::reduce(&obs, &nav, &ReductionOptions::gps()).epochs;
        let mut session = Session::new(config.clone()).unwrap();
        let mut bytes = 0;
        for e in &reduced {
            let fix = session.process_earth_epoch(&e.epoch).unwrap();
            bytes += serde_json::to_string(fix).unwrap().len();
        }
        (reduced, bytes)
    };
    let (reduced, _) = whole();
    let start = Instant::now();
    for _ in 0..IN_PROCESS_REPEATS {
        std::hint::black_box(whole());
    }
    let whole_time = start.elapsed() / IN_PROCESS_REPEATS as u32;
    let start = Instant::now();
    for _ in 0..IN_PROCESS_REPEATS {
        let mut session = Session::new(config.clone()).unwrap();
        for e in &reduced {
            std::hint::black_box(session.process_earth_epoch(&e.epoch).unwrap());
        }
    }
    (reduced.len(), whole_time, start.elapsed() / IN_PROCESS_REPEATS as u32)
}

fn us(d: Duration, epochs: usize) -> f64 {
    d.as_secs_f64() * 1e6 / epochs as f64
}

fn main() {
    // `cargo bench` passes `--bench`; nothing here takes arguments.
    let Some(rtklib) = rnx2rtkp() else {
        println!(
            "versus_rtklib: skipped — rnx2rtkp (RTKLIB, Debian package `rtklib`) is not on PATH; set RNX2RTKP to its path"
        );
        return;
    };
    let riccati = PathBuf::from(env!("CARGO_BIN_EXE_riccati-pnt"));
    let scratch = std::env::temp_dir().join(format!("versus_rtklib-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let session_file = scratch.join("session.json");
    std::fs::write(&session_file, SESSION).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/real");
    println!("riccati-pnt vs RTKLIB ({}), median of {RUNS} runs, µs per epoch", rtklib.display());
    println!(
        "| file | epochs (ours / RTKLIB's) | riccati-pnt process | rnx2rtkp process | ratio | RTKLIB solver alone | ratio | riccati-pnt in process (session alone) | ratio to solver alone |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for station in &STATIONS {
        let dir = root.join(station.dir);
        let (obs, nav) = (dir.join(station.obs), dir.join(station.nav));
        let (ours_out, pos) = (scratch.join("fixes.jsonl"), scratch.join("out.pos"));
        let ours = || {
            let mut c = Command::new(&riccati);
            c.args(["solve", "--session"]).arg(&session_file).arg("--rinex-obs").arg(&obs).arg("--rinex-nav").arg(&nav);
            c.stdout(std::fs::File::create(&ours_out).unwrap());
            c
        };
        let theirs = |window: bool| {
            let mut c = Command::new(&rtklib);
            c.args(["-p", "0", "-sys", "G", "-m", "10", "-o"]).arg(&pos);
            if window {
                let [ds, ts, de, te] = station.empty_window;
                c.args(["-ts", ds, ts, "-te", de, te]);
            }
            c.arg(&obs).arg(&nav);
            c
        };
        let (obs_text, nav_text) = (std::fs::read_to_string(&obs).unwrap(), std::fs::read_to_string(&nav).unwrap());
        let (mut t_ours, mut t_theirs, mut t_empty, mut t_in, mut t_session) = (vec![], vec![], vec![], vec![], vec![]);
        let mut epochs = 0;
        for _ in 0..RUNS {
            let mut c = ours();
            let start = Instant::now();
            assert!(c.stderr(Stdio::null()).status().unwrap().success());
            t_ours.push(start.elapsed());
            t_theirs.push(time_process(&mut theirs(false)));
            t_empty.push(time_process(&mut theirs(true)));
            let (n, whole, session) = riccati_in_process(&obs_text, &nav_text);
            (epochs, t_in, t_session) = (n, [t_in, vec![whole]].concat(), [t_session, vec![session]].concat());
        }
        let ours_fixes = std::fs::read_to_string(&ours_out).unwrap().lines().count();
        time_process(&mut theirs(false));
        let theirs_fixes = rtklib_solutions(&pos);
        std::fs::remove_file(&pos).ok();
        time_process(&mut theirs(true));
        // RTKLIB reads and parses the files, finds no epoch in the window and writes nothing.
        assert_eq!(rtklib_solutions(&pos), 0, "the empty window holds no epoch");
        let (ours, theirs, empty) = (median(t_ours), median(t_theirs), median(t_empty));
        let solver = theirs.saturating_sub(empty);
        let (in_process, session) = (median(t_in), median(t_session));
        let per = |d| us(d, epochs);
        println!(
            "| {} | {ours_fixes} / {theirs_fixes} | {:.1} | {:.1} | {:.1}× | {:.1} | {:.1}× | {:.1} ({:.1}) | {:.1}× |",
            station.name,
            us(ours, ours_fixes),
            us(theirs, theirs_fixes),
            theirs.as_secs_f64() / theirs_fixes as f64 / (ours.as_secs_f64() / ours_fixes as f64),
            us(solver, theirs_fixes),
            solver.as_secs_f64() / theirs_fixes as f64 / (ours.as_secs_f64() / ours_fixes as f64),
            per(in_process),
            per(session),
            solver.as_secs_f64() / theirs_fixes as f64 / (in_process.as_secs_f64() / epochs as f64),
        );
    }
    std::fs::remove_dir_all(&scratch).ok();
}
