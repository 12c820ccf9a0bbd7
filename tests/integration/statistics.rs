//! The statistics harness: Monte Carlo runs of synthetic scenarios through the estimators,
//! the Cramér–Rao bound of each run, and an independent reference EKF. Shared by the
//! integration tests (`refinement.rs`) and `examples/monte_carlo.rs` (which includes this file
//! with `#[path]`), so the figures in the README and the asserted ones come from one code.

#![allow(dead_code)] // each includer uses a different subset

use nalgebra::{Matrix3, Vector3};
use riccati_pnt::observer::refine::RefineTuning;
use riccati_pnt::observer::supervised::SupervisedClockBias;
use riccati_pnt::observer::{InitialEstimate, Parameterisation, PhysicalTuning};
use riccati_pnt::sim::{ScenarioConfig, SimEpoch, generate_3d};

/// Physical tuning for a receiver known to be static (no position random walk).
pub fn static_tuning(range_sigma_m: f64) -> PhysicalTuning {
    PhysicalTuning { range_sigma_m, position_random_walk_m2_per_s: 0.0, ..PhysicalTuning::DEFAULT }
}

/// The default estimator (`refine`) or the pure paper observer with `tuning`.
pub fn estimator(start: InitialEstimate<3>, tuning: PhysicalTuning, refine: bool) -> SupervisedClockBias<3, 5, 8> {
    let second = refine.then(|| RefineTuning::for_ranges(tuning.range_sigma_m, tuning.position_random_walk_m2_per_s));
    SupervisedClockBias::new(start, Parameterisation::Physical(tuning), second).unwrap()
}

/// Output position error at every epoch of a run.
pub fn errors(run: &[SimEpoch<3>], mut estimator: SupervisedClockBias<3, 5, 8>) -> Vec<f64> {
    run.iter()
        .map(|e| {
            let (fix, refined) = estimator.process(&e.epoch).unwrap();
            let position = refined.map_or(fix.position, |r| r.position);
            (position - e.truth.position).norm()
        })
        .collect()
}

/// Epochs `0..epochs` of scenario `name` at 1 Hz (GNSS) or its own rate, noise σ `sigma_m`.
pub fn scenario_run(name: &str, seed: u64, epochs: usize, sigma_m: f64) -> Vec<SimEpoch<3>> {
    let defaults = ScenarioConfig::default_for(name).unwrap();
    let cfg =
        ScenarioConfig { seed, range_sigma_m: sigma_m, duration_s: (epochs - 1) as f64 / defaults.rate_hz, ..defaults };
    generate_3d(name, &cfg).unwrap()
}

/// Cramér–Rao bound on the position after the first `n` epochs of `run`, static receiver,
/// clock bias a free parameter at every epoch: `J = Σₖ Gₖᵀ (I − 𝟙𝟙ᵀ/lₖ) Gₖ / σ²` with `Gₖ` the
/// unit lines of sight at the truth (eliminating `bₖ` is the Schur complement); returns
/// `√tr J⁻¹` (m).
pub fn cramer_rao_position_m(run: &[SimEpoch<3>], n: usize, sigma_m: f64) -> f64 {
    let mut information = Matrix3::<f64>::zeros();
    for e in &run[..n] {
        let lines: Vec<Vector3<f64>> =
            e.epoch.satellites.iter().map(|s| (e.truth.position - s.position).normalize()).collect();
        let mean: Vector3<f64> = lines.iter().sum::<Vector3<f64>>() / lines.len() as f64;
        for g in &lines {
            let centred = g - mean;
            information += centred * centred.transpose() / (sigma_m * sigma_m);
        }
    }
    information.try_inverse().unwrap().trace().sqrt()
}

/// Monte Carlo of a static scenario with the static setting: `runs` noise realisations; RMS
/// over runs of the position error after each of `at` epochs, and the mean Cramér–Rao bound
/// at those counts.
pub fn monte_carlo(name: &str, sigma_m: f64, runs: u64, at: &[usize], refine: bool) -> Vec<(f64, f64)> {
    let epochs = *at.iter().max().unwrap();
    let mut sum_squares = vec![0.0; at.len()];
    let mut bounds = vec![0.0; at.len()];
    for seed in 0..runs {
        let run = scenario_run(name, 1000 + seed, epochs, sigma_m);
        // The simulated noise is exactly σ: the first stage's bias compensation is right here.
        let mut tuning = PhysicalTuning { bias_compensation: true, ..static_tuning(sigma_m) };
        if !run[0].epoch.satellites.iter().all(|s| s.position.norm() > 1e7) {
            // Near field: priors on the scale of a room.
            tuning.initial_position_sigma_m = 100.0;
            tuning.initial_clock_sigma_m = 10.0;
        }
        let e = errors(&run, estimator(cold_start(), tuning, refine));
        for (k, &n) in at.iter().enumerate() {
            sum_squares[k] += e[n - 1] * e[n - 1];
            bounds[k] += cramer_rao_position_m(&run, n, sigma_m) / runs as f64;
        }
    }
    sum_squares.iter().zip(&bounds).map(|(s, b)| ((s / runs as f64).sqrt(), *b)).collect()
}

pub fn cold_start() -> InitialEstimate<3> {
    InitialEstimate { position: Vector3::zeros(), clock_bias_m: 0.0 }
}

/// An independent textbook EKF on `[x, b, d]` (dynamic nalgebra matrices, covariance form,
/// Joseph update), started at the truth with the true clock: the locally optimal benchmark a
/// classical solver reaches when it is handed the answer.
pub struct ReferenceEkf {
    x: nalgebra::DVector<f64>,
    p: nalgebra::DMatrix<f64>,
    q: [f64; 3],
    sigma_m: f64,
    t: f64,
}

impl ReferenceEkf {
    pub fn new(e: &SimEpoch<3>, q: [f64; 3], sigma_m: f64) -> Self {
        let t = &e.truth;
        let x = nalgebra::DVector::from_vec(vec![
            t.position[0],
            t.position[1],
            t.position[2],
            t.clock_bias_m,
            t.clock_drift_m_per_s,
        ]);
        let p = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1.0, 1.0, 1.0, 0.01]));
        Self { x, p, q, sigma_m, t: e.epoch.t_s }
    }

    pub fn step(&mut self, e: &SimEpoch<3>) -> Vector3<f64> {
        use nalgebra::{DMatrix, DVector};
        let dt = e.epoch.t_s - self.t;
        self.t = e.epoch.t_s;
        // x += u dt; b += d dt; discretised white-noise process (exact for this model).
        let u = e.epoch.velocity.unwrap_or_else(Vector3::zeros);
        let mut f = DMatrix::<f64>::identity(5, 5);
        f[(3, 4)] = dt;
        let mut x = &f * &self.x;
        for j in 0..3 {
            x[j] += u[j] * dt;
        }
        let [qx, qb, qd] = self.q;
        let mut qm = DMatrix::<f64>::zeros(5, 5);
        for j in 0..3 {
            qm[(j, j)] = qx * dt;
        }
        qm[(3, 3)] = qb * dt + qd * dt.powi(3) / 3.0;
        qm[(3, 4)] = qd * dt * dt / 2.0;
        qm[(4, 3)] = qd * dt * dt / 2.0;
        qm[(4, 4)] = qd * dt;
        let p = &f * &self.p * f.transpose() + qm;
        let l = e.epoch.satellites.len();
        let mut h = DMatrix::<f64>::zeros(l, 5);
        let mut nu = DVector::<f64>::zeros(l);
        for (i, s) in e.epoch.satellites.iter().enumerate() {
            let offset = Vector3::new(x[0], x[1], x[2]) - s.position;
            let d = offset.norm();
            for j in 0..3 {
                h[(i, j)] = offset[j] / d;
            }
            h[(i, 3)] = 1.0;
            nu[i] = s.range_m - (d + x[3]);
        }
        let r = DMatrix::<f64>::identity(l, l) * (self.sigma_m * self.sigma_m);
        let s = &h * &p * h.transpose() + &r;
        let k = &p * h.transpose() * s.try_inverse().unwrap();
        self.x = x + &k * nu;
        let i_kh = DMatrix::<f64>::identity(5, 5) - &k * &h;
        self.p = &i_kh * p * i_kh.transpose() + &k * r * k.transpose();
        Vector3::new(self.x[0], self.x[1], self.x[2])
    }
}

/// Moving receiver with the default moving setting from a cold start against the reference
/// EKF started at the truth: RMS position error of both over epochs `from..epochs`, `runs`
/// realisations of `name`.
pub fn moving_against_ekf(name: &str, sigma_m: f64, runs: u64, epochs: usize, from: usize) -> (f64, f64) {
    let tuning = PhysicalTuning { range_sigma_m: sigma_m, ..PhysicalTuning::DEFAULT };
    let refine = RefineTuning::for_ranges(sigma_m, tuning.position_random_walk_m2_per_s);
    let q =
        [refine.position_random_walk_m2_per_s, refine.clock_random_walk_m2_per_s, refine.drift_random_walk_m2_per_s3];
    let (mut ours, mut reference, mut count) = (0.0, 0.0, 0.0);
    for seed in 0..runs {
        let run = scenario_run(name, 500 + seed, epochs, sigma_m);
        let e = errors(&run, estimator(cold_start(), tuning.clone(), true));
        let mut ekf = ReferenceEkf::new(&run[0], q, sigma_m);
        for (k, epoch) in run.iter().enumerate().skip(1) {
            let position = ekf.step(epoch);
            if k >= from {
                ours += e[k] * e[k];
                reference += (position - epoch.truth.position).norm_squared();
                count += 1.0;
            }
        }
    }
    ((ours / count).sqrt(), (reference / count).sqrt())
}
