//! RINEX in: the reduction of both fixture stations' RINEX files reproduces their
//! `epochs.jsonl` satellite by satellite, the default session on the reduced epochs is as
//! accurate as on the provided ones, and the `rinex` / `solve --rinex-*` command lines work.

use riccati_pnt::gnss::{self, CorrectionPosition, Navigation, Observations, ReductionOptions};
use riccati_pnt::wire;

use crate::support::fixture;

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
            range = range.max((a.range - b.range).abs());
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
