//! Shared helpers: run an observer over a simulated run, read fixtures, summarise errors.

use nalgebra::SVector;
use riccati_pnt::observer::{ClockBiasObserver, InitialEstimate, Parameterisation, PhysicalTuning};
use riccati_pnt::sim::SimEpoch;

pub use crate::statistics::static_tuning;

/// Run a physical-tuned observer from `start` over `run`; position errors per epoch (m).
pub fn position_errors<const D: usize, const N: usize>(
    run: &[SimEpoch<D>],
    start: InitialEstimate<D>,
    tuning: PhysicalTuning,
) -> Vec<f64> {
    let mut observer = ClockBiasObserver::<D, N>::new(start, Parameterisation::Physical(tuning)).unwrap();
    run.iter()
        .map(|e| {
            let fix = observer.process(&e.epoch).unwrap();
            (fix.position - e.truth.position).norm()
        })
        .collect()
}

/// A cold start: the origin and zero clock bias.
pub fn cold_start<const D: usize>() -> InitialEstimate<D> {
    InitialEstimate { position: SVector::<f64, D>::zeros(), clock_bias_m: 0.0 }
}

/// Root mean square.
pub fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// The `q`-quantile (0..1) by sorting.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Path of a repository fixture.
pub fn fixture(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(path)
}

/// Run the real binary with `args` and `stdin` piped in; the whole output.
pub fn run_binary(args: &[&str], stdin: &[u8]) -> std::process::Output {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    // Write from a thread: a large input must not deadlock against a full stdout pipe.
    let mut pipe = child.stdin.take().unwrap();
    let input = stdin.to_vec();
    let writer = std::thread::spawn(move || pipe.write_all(&input));
    let output = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    output
}

/// The station's reference ECEF position (`fixtures/real/DIR/reference.json`, metres).
pub fn reference_position(dir: &str) -> [f64; 3] {
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/reference.json"))).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let p = &v["reference_position_ecef_m"];
    [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap()]
}

/// The `geo_ls_{x,y,z}` columns of `spp_reference.csv`: the snapshot least-squares solution
/// of the station's `epochs.jsonl`, epoch by epoch.
pub fn snapshot_solutions(dir: &str) -> Vec<[f64; 3]> {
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

/// East, north, up of `point` relative to `reference` (ECEF, metres), in the frame at the
/// reference's WGS-84 normal — written here independently of the library's geodesy: the
/// geodetic latitude by the classical fixed-point iteration on φ = atan2(z, p (1 − e² N/(N+h)))
/// (the library uses Bowring's parametric-latitude iteration).
pub fn enu_offset(reference: &[f64; 3], point: &[f64]) -> [f64; 3] {
    const A: f64 = 6_378_137.0;
    const F: f64 = 1.0 / 298.257_223_563;
    let e2 = F * (2.0 - F);
    let [x, y, z] = *reference;
    let p = x.hypot(y);
    let lambda = y.atan2(x);
    let mut phi = z.atan2(p * (1.0 - e2));
    for _ in 0..20 {
        let n = A / (1.0 - e2 * phi.sin().powi(2)).sqrt();
        let h = p / phi.cos() - n;
        phi = z.atan2(p * (1.0 - e2 * n / (n + h)));
    }
    let d = [point[0] - x, point[1] - y, point[2] - z];
    let east = [-lambda.sin(), lambda.cos(), 0.0];
    let north = [-phi.sin() * lambda.cos(), -phi.sin() * lambda.sin(), phi.cos()];
    let up = [phi.cos() * lambda.cos(), phi.cos() * lambda.sin(), phi.sin()];
    let dot = |u: [f64; 3]| u[0] * d[0] + u[1] * d[1] + u[2] * d[2];
    [dot(east), dot(north), dot(up)]
}
