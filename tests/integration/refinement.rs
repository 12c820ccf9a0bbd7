//! The supervised second stage (`observer::refine`): locally optimal accuracy, global
//! convergence kept, recovery from what breaks a classical filter.
//!
//! The statistics harness (Monte Carlo, Cramér–Rao bound, reference EKF) is in
//! `statistics.rs`, shared with `examples/monte_carlo.rs`.

use nalgebra::Vector3;
use riccati_pnt::observer::{InitialEstimate, PhysicalTuning};
use riccati_pnt::sim::{ScenarioConfig, generate_3d};

use crate::statistics::{cold_start, errors, estimator, monte_carlo, moving_against_ekf, scenario_run, static_tuning};

const SIGMA_M: f64 = 1.0;

/// Static GPS-like receiver, σ_ρ = 1 m, static setting, 200 runs: after 10 and 100 epochs the
/// default estimator's position RMS is within 1.2× of the Cramér–Rao bound (and not below it
/// by more than Monte Carlo scatter); the pure observer is far above it.
#[test]
fn static_receiver_reaches_the_cramer_rao_bound() {
    let at = [10, 100];
    let refined = monte_carlo("gps-static", SIGMA_M, 200, &at, true);
    let pure = monte_carlo("gps-static", SIGMA_M, 50, &at, false);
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
    let run = scenario_run("gps-static", 7, 300, SIGMA_M);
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
    let mut run = scenario_run("gps-static", 3, 120, SIGMA_M);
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

/// Moving GPS receiver (20 m/s, measured velocity), σ_ρ = 1 m, the default moving setting,
/// 100 runs from a cold start: over the last 200 of 300 epochs the default estimator's
/// position RMS is within 1.2× of the reference EKF's, started at the truth.
#[test]
fn moving_receiver_matches_an_ekf_started_at_the_truth() {
    let (ours, reference) = moving_against_ekf("gps-moving", SIGMA_M, 100, 300, 100);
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
        let run = scenario_run("gps-static", 3000 + seed, 100, SIGMA_M);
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
    let run = scenario_run("gps-static", 5, 30, SIGMA_M);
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
            riccati_pnt::session::convert::wire_epoch(&epoch, None)
        })
        .collect();
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let fixes = Session::new(config).unwrap().process_batch(&epochs).unwrap();
    for fix in &fixes {
        let verdict = &fix.diagnostics.uniqueness.as_ref().unwrap().verdict;
        assert_ne!(verdict, "unique", "t = {}: four satellites reported unique", fix.t);
    }
}

/// Run a default session over `epochs` with `fault_m` added to satellite `faulty` from index
/// `from` on; the fixes.
fn with_fault(
    epochs: &[riccati_pnt::wire::Epoch],
    faulty: &str,
    from: usize,
    fault_m: f64,
) -> Vec<riccati_pnt::wire::Fix> {
    use riccati_pnt::session::Session;
    use riccati_pnt::wire;
    let mut epochs = epochs.to_vec();
    for e in epochs.iter_mut().skip(from) {
        for s in e.satellites.iter_mut().filter(|s| &*s.id == faulty) {
            if let Some(range) = s.range.as_mut() {
                *range += fault_m;
            }
        }
    }
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    Session::new(config).unwrap().process_batch(&epochs).unwrap()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// A 100 m step on one satellite of a synthetic static receiver: the satellite is excluded at
/// every epoch from the step on, reported with its residual, and the fix is not dragged.
#[test]
fn a_faulty_satellite_is_excluded_and_does_not_drag_the_fix() {
    use riccati_pnt::wire;
    let run = scenario_run("gps-static", 21, 200, SIGMA_M);
    let epochs: Vec<wire::Epoch> =
        run.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
    let faulty = run[100].epoch.satellites[0].id.clone();
    let clean = with_fault(&epochs, &faulty, 100, 0.0);
    let faulted = with_fault(&epochs, &faulty, 100, 100.0);
    let mut excluded = 0;
    let mut present = 0;
    for (k, fix) in faulted.iter().enumerate().skip(100) {
        if !run[k].epoch.satellites.iter().any(|s| s.id == faulty) {
            continue;
        }
        present += 1;
        if fix.satellites_excluded == [faulty.clone()] {
            excluded += 1;
            let r = fix.residuals.iter().find(|r| r.id == faulty).unwrap();
            assert!((r.residual - 100.0).abs() < 10.0, "epoch {k}: residual {} m", r.residual);
        }
        assert!(!fix.satellites_used.contains(&faulty) || fix.satellites_excluded.is_empty());
        let error = distance(&fix.position, run[k].truth.position.as_slice());
        let clean_error = distance(&clean[k].position, run[k].truth.position.as_slice());
        assert!(error < clean_error + 1.0, "epoch {k}: {error} m against {clean_error} m clean");
    }
    eprintln!("excluded at {excluded} of {present} epochs");
    assert!(present > 50 && excluded == present, "excluded at {excluded} of {present} epochs");
    assert!(clean.iter().all(|f| f.satellites_excluded.is_empty()), "a clean run excludes nothing");
}

/// The same on the real NYA1 data: a 100 m step on one satellite half-way; the last-half RMS
/// stays below the clean snapshot solution's, and the satellite is excluded every epoch.
#[test]
fn a_faulty_satellite_on_real_data_is_excluded() {
    use riccati_pnt::wire;
    let text = std::fs::read_to_string(crate::support::fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let epochs: Vec<wire::Epoch> = text.lines().map(|l| wire::decode(l).unwrap()).collect();
    let faulty = epochs[60].satellites[3].id.clone();
    let fixes = with_fault(&epochs, &faulty, 60, 100.0);
    let reference = [1202434.1303, 252632.2212, 6237772.4351];
    let errors: Vec<f64> = fixes[60..].iter().map(|f| distance(&f.position, &reference)).collect();
    let rms = crate::support::rms(&errors);
    let excluded = fixes[60..]
        .iter()
        .zip(&epochs[60..])
        .filter(|(f, e)| {
            e.satellites.iter().any(|s| s.id == faulty) && f.satellites_excluded.iter().map(|id| &**id).eq([&*faulty])
        })
        .count();
    let present = epochs[60..].iter().filter(|e| e.satellites.iter().any(|s| s.id == faulty)).count();
    eprintln!("NYA1 with a 100 m fault on {faulty}: last-half RMS {rms:.2} m, excluded {excluded}/{present}");
    assert!(rms < 1.28, "RMS {rms} m");
    assert_eq!(excluded, present);
}
