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
