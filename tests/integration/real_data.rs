//! The two real GPS stations (fixtures/real, copied from shared/data/real with their README):
//! the default session (Riccati observer + supervised second stage), from a cold start at the
//! Earth's centre with zero clock bias, is within 10 m in the first 3 epochs and over the last
//! half hour no worse than the snapshot least-squares solution of the same epochs, in 3-D and
//! horizontally; the pure paper observer (refinement off) converges too, less accurately.

use riccati_pnt::session::Session;
use riccati_pnt::wire::{self, SessionConfig};

use crate::support::{enu_offset, fixture, quantile, reference_position, rms, snapshot_solutions};

struct Station {
    dir: &'static str,
    /// Bound on the pure observer's 3-D RMS error over the last half hour (m), from the
    /// measured values in the README with a margin.
    max_riccati_rms_3d_m: f64,
    /// The receiver clock's drift (m/s), read off the snapshot clock column.
    drift_m_per_s: f64,
}

const STATIONS: [Station; 2] = [
    Station { dir: "nya1_2024124", max_riccati_rms_3d_m: 4.0, drift_m_per_s: 0.0 },
    // The 0759 receiver's clock drifts by ~420 m/s; the pure observer (no drift state) follows
    // it through its clock random walk, at the price of a lag that leaks into the vertical:
    // ~41 m RMS (README). The second stage, with its drift state, is what users get.
    Station { dir: "gsi0759_2005092", max_riccati_rms_3d_m: 60.0, drift_m_per_s: 420.0 },
];

pub struct Summary {
    pub errors_3d: Vec<f64>,
    pub errors_horizontal: Vec<f64>,
    pub snapshot_errors_3d: Vec<f64>,
    pub snapshot_errors_horizontal: Vec<f64>,
    pub last_drift_m_per_s: Option<f64>,
    /// Distance of each fix to the epoch's snapshot solution (m).
    pub gaps_to_snapshot: Vec<f64>,
    /// 3-D scatter of the snapshot solutions about their mean over the last half hour (m).
    pub snapshot_scatter_m: f64,
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// Horizontal error: east and north of the point in the reference's local frame.
fn horizontal(point: &[f64], reference: &[f64; 3]) -> f64 {
    let [east, north, _] = enu_offset(reference, point);
    east.hypot(north)
}

pub fn run(dir: &str, session: &str) -> Summary {
    let config: SessionConfig = wire::decode(session).unwrap();
    let mut session = Session::new(config).unwrap();
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/epochs.jsonl"))).unwrap();
    let epochs: Vec<wire::Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
    let fixes = session.process_batch(&epochs).unwrap();
    let reference = reference_position(dir);
    let snapshots = snapshot_solutions(dir);
    assert_eq!(snapshots.len(), fixes.len());
    let tail = &snapshots[snapshots.len() / 2..];
    let mean: Vec<f64> = (0..3).map(|j| tail.iter().map(|s| s[j]).sum::<f64>() / tail.len() as f64).collect();
    let snapshot_scatter_m = (tail.iter().map(|s| distance(s, &mean).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
    Summary {
        gaps_to_snapshot: fixes.iter().zip(&snapshots).map(|(f, s)| distance(&f.position, s)).collect(),
        snapshot_scatter_m,
        errors_3d: fixes.iter().map(|f| distance(&f.position, &reference)).collect(),
        errors_horizontal: fixes.iter().map(|f| horizontal(&f.position, &reference)).collect(),
        snapshot_errors_3d: snapshots.iter().map(|s| distance(s, &reference)).collect(),
        snapshot_errors_horizontal: snapshots.iter().map(|s| horizontal(s, &reference)).collect(),
        last_drift_m_per_s: fixes.last().and_then(|f| f.clock_drift),
    }
}

const DEFAULT_SESSION: &str = r#"{"model": "clock_bias", "dimension": 3}"#;
const PURE_OBSERVER_SESSION: &str = r#"{"model": "clock_bias", "dimension": 3, "refinement": {"enabled": false}}"#;

#[test]
fn default_session_beats_the_snapshot_solution_on_both_real_stations_from_a_cold_start() {
    for station in &STATIONS {
        let s = run(station.dir, DEFAULT_SESSION);
        let half = s.errors_3d.len() / 2;
        let (rms_3d, rms_h) = (rms(&s.errors_3d[half..]), rms(&s.errors_horizontal[half..]));
        let (snap_3d, snap_h) = (rms(&s.snapshot_errors_3d[half..]), rms(&s.snapshot_errors_horizontal[half..]));
        eprintln!(
            "{}: 3-D RMS {rms_3d:.2} m (snapshot {snap_3d:.2}), horizontal {rms_h:.2} m (snapshot {snap_h:.2}), p95 {:.2} m, first {:.1} m",
            station.dir,
            quantile(&s.errors_3d[half..], 0.95),
            s.errors_3d[0]
        );
        assert!(rms_3d <= snap_3d, "{}: 3-D RMS {rms_3d} m > snapshot {snap_3d} m", station.dir);
        assert!(rms_h <= snap_h, "{}: horizontal RMS {rms_h} m > snapshot {snap_h} m", station.dir);
        for (k, e) in s.errors_3d[..3].iter().enumerate() {
            assert!(*e < 10.0, "{}: fix {k} is {e} m off", station.dir);
        }
        // Epoch by epoch, within the snapshot's own scatter (3σ of its 3-D spread).
        let worst_gap = s.gaps_to_snapshot[3..].iter().cloned().fold(0.0, f64::max);
        assert!(
            worst_gap < 3.0 * s.snapshot_scatter_m,
            "{}: {worst_gap} m from the snapshot (its scatter {} m)",
            station.dir,
            s.snapshot_scatter_m
        );
        let drift = s.last_drift_m_per_s.expect("the second stage reports the drift");
        assert!((drift - station.drift_m_per_s).abs() < 5.0, "{}: drift {drift} m/s", station.dir);
    }
}

#[test]
fn pure_observer_converges_on_both_real_stations_from_a_cold_start() {
    for station in &STATIONS {
        let s = run(station.dir, PURE_OBSERVER_SESSION);
        let half = s.errors_3d.len() / 2;
        let rms_3d = rms(&s.errors_3d[half..]);
        eprintln!("{} (pure observer): 3-D RMS {rms_3d:.2} m", station.dir);
        assert!(rms_3d < station.max_riccati_rms_3d_m, "{}: 3-D RMS {rms_3d} m", station.dir);
        // A cold start 6 400 km away is gone after the first epoch.
        assert!(s.errors_3d[0] < 1000.0, "{}: first fix {} m off", station.dir, s.errors_3d[0]);
        assert!(s.last_drift_m_per_s.is_none(), "the pure observer has no drift state");
    }
}
