//! The supervised second stage (`observer::refine`): locally optimal accuracy, global
//! convergence kept, recovery from what breaks a classical filter.
//!
//! The statistics harness is [`monte_carlo`]: runs of a scenario with independent noise, the
//! RMS position error at chosen epochs, and the Cramér–Rao bound of those epochs for the
//! static pseudorange model with a free clock bias per epoch.

use nalgebra::{Matrix3, Vector3};
use riccati_pnt::observer::refine::RefineTuning;
use riccati_pnt::observer::supervised::SupervisedClockBias;
use riccati_pnt::observer::{InitialEstimate, Parameterisation, PhysicalTuning};
use riccati_pnt::sim::{ScenarioConfig, SimEpoch, generate_3d};

use crate::support::static_tuning;

const SIGMA_M: f64 = 1.0;

fn estimator(start: InitialEstimate<3>, tuning: PhysicalTuning, refine: bool) -> SupervisedClockBias<3, 5> {
    let second = refine.then(|| RefineTuning::for_ranges(tuning.range_sigma_m, tuning.position_random_walk_m2_per_s));
    SupervisedClockBias::new(start, Parameterisation::Physical(tuning), second).unwrap()
}

/// Output position error at every epoch of a run.
fn errors(run: &[SimEpoch<3>], mut estimator: SupervisedClockBias<3, 5>) -> Vec<f64> {
    run.iter()
        .map(|e| {
            let (fix, refined) = estimator.process(&e.epoch).unwrap();
            let position = refined.map_or(fix.position, |r| r.position);
            (position - e.truth.position).norm()
        })
        .collect()
}

fn static_run(seed: u64, epochs: usize) -> Vec<SimEpoch<3>> {
    let cfg = ScenarioConfig {
        seed,
        range_sigma_m: SIGMA_M,
        duration_s: (epochs - 1) as f64,
        rate_hz: 1.0,
        ..ScenarioConfig::default_for("gps-static").unwrap()
    };
    generate_3d("gps-static", &cfg).unwrap()
}

/// Cramér–Rao bound on the position after the first `n` epochs of `run`, static receiver,
/// clock bias a free parameter at every epoch: `J = Σₖ Gₖᵀ (I − 𝟙𝟙ᵀ/lₖ) Gₖ / σ²` with `Gₖ` the
/// unit lines of sight at the truth (eliminating `bₖ` is the Schur complement); returns
/// `√tr J⁻¹` (m).
fn cramer_rao_position_m(run: &[SimEpoch<3>], n: usize) -> f64 {
    let mut information = Matrix3::<f64>::zeros();
    for e in &run[..n] {
        let lines: Vec<Vector3<f64>> =
            e.epoch.satellites.iter().map(|s| (e.truth.position - s.position).normalize()).collect();
        let mean: Vector3<f64> = lines.iter().sum::<Vector3<f64>>() / lines.len() as f64;
        for g in &lines {
            let centred = g - mean;
            information += centred * centred.transpose() / (SIGMA_M * SIGMA_M);
        }
    }
    information.try_inverse().unwrap().trace().sqrt()
}

/// Monte Carlo: `runs` noise realisations; RMS over runs of the position error at each of
/// `at` (epoch counts), and the bound at those counts.
fn monte_carlo(runs: u64, at: &[usize], refine: bool) -> Vec<(f64, f64)> {
    let epochs = *at.iter().max().unwrap();
    let mut sum_squares = vec![0.0; at.len()];
    let mut bounds = vec![0.0; at.len()];
    for seed in 0..runs {
        let run = static_run(1000 + seed, epochs);
        let e = errors(&run, estimator(cold_start(), static_tuning(SIGMA_M), refine));
        for (k, &n) in at.iter().enumerate() {
            sum_squares[k] += e[n - 1] * e[n - 1];
            bounds[k] += cramer_rao_position_m(&run, n) / runs as f64;
        }
    }
    sum_squares.iter().zip(&bounds).map(|(s, b)| ((s / runs as f64).sqrt(), *b)).collect()
}

fn cold_start() -> InitialEstimate<3> {
    InitialEstimate { position: Vector3::zeros(), clock_bias_m: 0.0 }
}

/// Static GPS-like receiver, σ_ρ = 1 m, static setting, 200 runs: after 10 and 100 epochs the
/// default estimator's position RMS is within 1.2× of the Cramér–Rao bound (and not below it
/// by more than Monte Carlo scatter); the pure observer is far above it.
#[test]
fn static_receiver_reaches_the_cramer_rao_bound() {
    let at = [10, 100];
    let refined = monte_carlo(200, &at, true);
    let pure = monte_carlo(50, &at, false);
    for (k, n) in at.iter().enumerate() {
        let (rms, bound) = refined[k];
        let (pure_rms, _) = pure[k];
        eprintln!(
            "N = {n}: refined RMS {rms:.3} m, CRB {bound:.3} m, ratio {:.3}; pure observer {pure_rms:.3} m, ratio {:.1}",
            rms / bound,
            pure_rms / bound
        );
        assert!(rms / bound < 1.2, "N = {n}: {rms} m against the bound {bound} m");
        // 200 runs: the RMS estimate scatters by ~1/√(2·200) ≈ 5%; 0.85 is far below that.
        assert!(rms / bound > 0.85, "N = {n}: {rms} m below the bound {bound} m: the bound or the test is wrong");
        assert!(pure_rms / bound > 3.0, "N = {n}: the pure observer is expected far from the bound");
    }
}

/// From the Earth's centre, from the antipode, and from 10 000 km off with the clock 10⁵ m off,
/// every run ends at the same accuracy.
#[test]
fn global_convergence_is_kept_from_any_start() {
    let run = static_run(7, 300);
    let truth = run[0].truth.position;
    let truth_bias = run[0].truth.clock_bias_m;
    let off = truth + Vector3::new(1.0, -1.0, 0.5).normalize() * 1.0e7;
    let starts = [
        ("Earth's centre", InitialEstimate { position: Vector3::zeros(), clock_bias_m: 0.0 }),
        ("antipode", InitialEstimate { position: -truth, clock_bias_m: 0.0 }),
        ("10 000 km off, clock 1e5 m off", InitialEstimate { position: off, clock_bias_m: truth_bias + 1.0e5 }),
    ];
    let finals: Vec<f64> = starts
        .iter()
        .map(|(name, start)| {
            let e = errors(&run, estimator(start.clone(), static_tuning(SIGMA_M), true));
            let last = *e.last().unwrap();
            eprintln!("{name}: first fix {:.1} m, after 300 epochs {last:.3} m", e[0]);
            assert!(e[2] < 10.0, "{name}: third fix {} m off", e[2]);
            last
        })
        .collect();
    let best = finals.iter().cloned().fold(f64::INFINITY, f64::min);
    let worst = finals.iter().cloned().fold(0.0, f64::max);
    assert!(worst < 1.0, "final errors {finals:?}");
    assert!(worst - best < 0.05, "starts end at different accuracies: {finals:?}");
}

/// A 1 ms receiver clock jump (all ranges +299 792 m) breaks the second stage's prediction:
/// its NIS gate fails, the clock is re-acquired with the position kept, and the fixes stay at
/// metre level — while the first stage, which has no such logic, takes its time.
#[test]
fn a_clock_jump_is_absorbed_by_clock_reacquisition() {
    let mut run = static_run(3, 120);
    for e in run.iter_mut().skip(60) {
        for s in &mut e.epoch.satellites {
            s.range_m += 299_792.458;
        }
    }
    let mut estimator =
        estimator(cold_start(), PhysicalTuning { range_sigma_m: SIGMA_M, ..PhysicalTuning::DEFAULT }, true);
    let mut errors = Vec::new();
    for e in &run {
        let (fix, refined) = estimator.process(&e.epoch).unwrap();
        errors.push((refined.map_or(fix.position, |r| r.position) - e.truth.position).norm());
    }
    let second = estimator.second_stage().unwrap();
    eprintln!(
        "reacquisitions {}, resets {}, errors around the jump {:?}",
        second.clock_reacquisitions(),
        second.resets(),
        &errors[58..64]
    );
    assert_eq!(second.clock_reacquisitions(), 1, "the jump is seen once");
    assert!(second.is_engaged(), "the second stage stays engaged");
    let worst_after = errors[60..].iter().cloned().fold(0.0, f64::max);
    assert!(worst_after < 5.0, "after the jump: {worst_after} m");
}

/// An independent textbook EKF on `[x, b, d]` (dynamic nalgebra matrices, covariance form,
/// Joseph update), started at the truth with the true clock: the locally optimal benchmark a
/// classical solver reaches when it is handed the answer.
struct ReferenceEkf {
    x: nalgebra::DVector<f64>,
    p: nalgebra::DMatrix<f64>,
    q: [f64; 3],
    sigma_m: f64,
    t: f64,
}

impl ReferenceEkf {
    fn new(e: &SimEpoch<3>, q: [f64; 3], sigma_m: f64) -> Self {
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

    fn step(&mut self, e: &SimEpoch<3>) -> Vector3<f64> {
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

/// Moving GPS receiver (20 m/s, measured velocity), σ_ρ = 1 m, the default moving setting,
/// 100 runs from a cold start: over the last 200 of 300 epochs the default estimator's
/// position RMS is within 1.2× of the reference EKF's, started at the truth.
#[test]
fn moving_receiver_matches_an_ekf_started_at_the_truth() {
    let tuning = PhysicalTuning { range_sigma_m: SIGMA_M, ..PhysicalTuning::DEFAULT };
    let refine = RefineTuning::for_ranges(SIGMA_M, tuning.position_random_walk_m2_per_s);
    let q =
        [refine.position_random_walk_m2_per_s, refine.clock_random_walk_m2_per_s, refine.drift_random_walk_m2_per_s3];
    let (mut ours, mut reference, mut count) = (0.0, 0.0, 0.0);
    for seed in 0..100 {
        let cfg = ScenarioConfig {
            seed: 500 + seed,
            duration_s: 299.0,
            ..ScenarioConfig::default_for("gps-moving").unwrap()
        };
        let run = generate_3d("gps-moving", &cfg).unwrap();
        let e = errors(&run, estimator(cold_start(), tuning.clone(), true));
        let mut ekf = ReferenceEkf::new(&run[0], q, SIGMA_M);
        for (k, epoch) in run.iter().enumerate().skip(1) {
            let position = ekf.step(epoch);
            if k >= 100 {
                ours += e[k] * e[k];
                reference += (position - epoch.truth.position).norm_squared();
                count += 1.0;
            }
        }
    }
    let (ours, reference) = ((ours / count).sqrt(), (reference / count).sqrt());
    eprintln!("moving: ours {ours:.3} m, reference EKF {reference:.3} m, ratio {:.3}", ours / reference);
    assert!(ours / reference < 1.2, "{ours} m against the reference EKF's {reference} m");
}

/// The second stage's position covariance is honest: the normalised estimation error squared
/// `eᵀP⁻¹e`, averaged over 200 runs, stays inside the two-sided 99% interval of χ²(3·200)/200
/// at epochs 10, 50 and 100, static receiver, static setting.
#[test]
fn the_reported_covariance_is_consistent_with_the_errors() {
    let at = [10usize, 50, 100];
    let runs = 200;
    let mut nees = [0.0; 3];
    for seed in 0..runs {
        let run = static_run(3000 + seed, 100);
        let mut estimator = estimator(cold_start(), static_tuning(SIGMA_M), true);
        for (k, e) in run.iter().enumerate() {
            let (_, refined) = estimator.process(&e.epoch).unwrap();
            if let Some(slot) = at.iter().position(|&n| n == k + 1) {
                let r = refined.expect("engaged");
                let error = r.position - e.truth.position;
                nees[slot] += error.dot(&(r.position_covariance.try_inverse().unwrap() * error)) / runs as f64;
            }
        }
    }
    // χ²(600): mean 600, σ √1200; ±2.576σ, divided by the 200 runs.
    let (low, high) = ((600.0 - 2.576 * 1200f64.sqrt()) / 200.0, (600.0 + 2.576 * 1200f64.sqrt()) / 200.0);
    for (n, value) in at.iter().zip(nees) {
        eprintln!("epoch {n}: mean NEES {value:.3} (99% interval {low:.2}..{high:.2})");
        assert!((low..high).contains(&value), "epoch {n}: mean NEES {value}");
    }
}

/// Near-field anchors keep their accuracy: on the room scenarios the default estimator ends at
/// least as close to the truth as the pure observer.
#[test]
fn near_field_layouts_keep_their_accuracy() {
    for name in ["room-static", "room-moving"] {
        let cfg = ScenarioConfig { seed: 9, ..ScenarioConfig::default_for(name).unwrap() };
        let run = generate_3d(name, &cfg).unwrap();
        let tuning = PhysicalTuning {
            range_sigma_m: cfg.range_sigma_m,
            initial_position_sigma_m: 100.0,
            initial_clock_sigma_m: 10.0,
            ..PhysicalTuning::DEFAULT
        };
        let start = InitialEstimate { position: Vector3::zeros(), clock_bias_m: 0.0 };
        let half = run.len() / 2;
        let refined = crate::support::rms(&errors(&run, estimator(start.clone(), tuning.clone(), true))[half..]);
        let pure = crate::support::rms(&errors(&run, estimator(start, tuning, false))[half..]);
        eprintln!("{name}: refined RMS {refined:.4} m, pure observer {pure:.4} m");
        assert!(refined <= pure * 1.05, "{name}: {refined} m against the pure observer's {pure} m");
    }
}

/// Four satellites frozen in place: the pseudorange equations have a second (mirror) solution
/// and the static uniqueness condition cannot hold. Every fix says so instead of presenting
/// itself as unique.
#[test]
fn four_satellites_are_flagged_not_silently_trusted() {
    use riccati_pnt::session::Session;
    use riccati_pnt::wire;
    let run = static_run(5, 30);
    let frozen: Vec<_> = run[0].epoch.satellites[..4].to_vec();
    let epochs: Vec<wire::Epoch> = run
        .iter()
        .map(|e| {
            let mut epoch = e.epoch.clone();
            epoch.satellites = frozen
                .iter()
                .map(|s| riccati_pnt::observer::Satellite {
                    range_m: (e.truth.position - s.position).norm() + e.truth.clock_bias_m,
                    ..s.clone()
                })
                .collect();
            wire::Epoch::from_core(&epoch, None)
        })
        .collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let fixes = Session::new(config).unwrap().process_batch(&epochs).unwrap();
    for fix in &fixes {
        let verdict = &fix.diagnostics.uniqueness.as_ref().unwrap().verdict;
        assert_ne!(verdict, "unique", "t = {}: four satellites reported unique", fix.t);
    }
}
