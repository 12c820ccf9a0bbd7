//! The two real GPS stations (fixtures/real, copied from shared/data/real with their README):
//! the default session, from a cold start at the Earth's centre with zero clock bias,
//! converges and stays near the snapshot least-squares solution of the same epochs.

use riccati_pnt::session::Session;
use riccati_pnt::wire::{self, SessionConfig};

use crate::support::{fixture, quantile, rms};

struct Station {
    dir: &'static str,
    /// Bound on the 3-D RMS error over the last half hour (m), from the measured values in
    /// the README with a margin.
    max_rms_3d_m: f64,
    /// Bound on the distance to the epoch's snapshot solution after the first epochs (m).
    max_gap_to_snapshot_m: f64,
}

const STATIONS: [Station; 2] = [
    Station { dir: "nya1_2024124", max_rms_3d_m: 4.0, max_gap_to_snapshot_m: 15.0 },
    // The 0759 receiver's clock drifts by ~418 m/s; the default clock random walk follows it
    // epoch by epoch, at the price of noise (README, "Real data").
    Station { dir: "gsi0759_2005092", max_rms_3d_m: 30.0, max_gap_to_snapshot_m: 60.0 },
];

pub struct Summary {
    pub errors_3d: Vec<f64>,
    pub snapshot_errors_3d: Vec<f64>,
    pub gaps_to_snapshot: Vec<f64>,
}

fn reference_position(dir: &str) -> [f64; 3] {
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/reference.json"))).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let p = &v["reference_position_ecef_m"];
    [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap()]
}

/// The `geo_ls_{x,y,z}` columns of spp_reference.csv, epoch by epoch.
fn snapshot_solutions(dir: &str) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/spp_reference.csv"))).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ix, iy, iz) = (col("geo_ls_x"), col("geo_ls_y"), col("geo_ls_z"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            [f[ix].parse().unwrap(), f[iy].parse().unwrap(), f[iz].parse().unwrap()]
        })
        .collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

pub fn run_default(dir: &str) -> Summary {
    let config: SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let mut session = Session::new(config).unwrap();
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/epochs.jsonl"))).unwrap();
    let epochs: Vec<wire::Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
    let fixes = session.process_batch(&epochs).unwrap();
    let reference = reference_position(dir);
    let snapshots = snapshot_solutions(dir);
    assert_eq!(snapshots.len(), fixes.len());
    Summary {
        errors_3d: fixes.iter().map(|f| distance(&f.position, &reference)).collect(),
        snapshot_errors_3d: snapshots.iter().map(|s| distance(s, &reference)).collect(),
        gaps_to_snapshot: fixes.iter().zip(&snapshots).map(|(f, s)| distance(&f.position, s)).collect(),
    }
}

#[test]
fn default_session_converges_on_both_real_stations_from_a_cold_start() {
    for station in &STATIONS {
        let s = run_default(station.dir);
        let half = s.errors_3d.len() / 2;
        let rms_3d = rms(&s.errors_3d[half..]);
        eprintln!(
            "{}: 3-D RMS {rms_3d:.2} m (snapshot {:.2} m), p95 {:.2} m, first {:.1} m",
            station.dir,
            rms(&s.snapshot_errors_3d[half..]),
            quantile(&s.errors_3d[half..], 0.95),
            s.errors_3d[0]
        );
        assert!(rms_3d < station.max_rms_3d_m, "{}: 3-D RMS {rms_3d} m", station.dir);
        let worst_gap = s.gaps_to_snapshot[3..].iter().cloned().fold(0.0, f64::max);
        assert!(worst_gap < station.max_gap_to_snapshot_m, "{}: {worst_gap} m from the snapshot", station.dir);
        // A cold start 6 400 km away is gone after the first epoch.
        assert!(s.errors_3d[0] < 1000.0, "{}: first fix {} m off", station.dir, s.errors_3d[0]);
    }
}
