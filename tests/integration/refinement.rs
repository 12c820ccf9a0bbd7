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
