//! Every receiver right, and honest about it: a car without a velocity sensor, Doppler, three
//! constellations with their own clocks, a blunder in real data, a clock step with too few
//! satellites — each through a default session (`{"model": "clock_bias", "dimension": 3}`)
//! against an independent snapshot least-squares solution of the same epochs, and each with
//! the reported σ covering the error (no more than 2% of axis errors beyond 5σ).
//!
//! The snapshot solver here is written independently of the library: weighted Gauss–Newton on
//! the position and one clock per system, dynamic `nalgebra` matrices, from the Earth's centre.

use nalgebra::{DMatrix, DVector, Vector3};
use riccati_pnt::observer::Satellite;
use riccati_pnt::observer::refine::{ReceiverDynamics, RefineTuning};
use riccati_pnt::session::Session;
use riccati_pnt::session::convert::wire_epoch;
use riccati_pnt::sim::{GNSS_MULTI_INTER_SYSTEM_BIASES_M, ScenarioConfig, SimEpoch, generate_3d};
use riccati_pnt::wire;

use crate::statistics::cramer_rao_position_m;
use crate::support::{fixture, rms};

const DEFAULT_SESSION: &str = r#"{"model": "clock_bias", "dimension": 3}"#;

/// A run of scenario `name` with its defaults, changed by `change`.
fn scenario(name: &str, seed: u64, change: impl FnOnce(&mut ScenarioConfig)) -> Vec<SimEpoch<3>> {
    let mut cfg = ScenarioConfig { seed, ..ScenarioConfig::default_for(name).unwrap() };
    change(&mut cfg);
    generate_3d(name, &cfg).unwrap()
}

/// A default session over `epochs`: one fix per epoch.
fn default_session(epochs: &[riccati_pnt::observer::Epoch<3>]) -> Vec<wire::Fix> {
    let wire: Vec<wire::Epoch> = epochs.iter().map(|e| wire_epoch(e, None)).collect();
    let config: wire::SessionConfig = wire::decode(DEFAULT_SESSION).unwrap();
    let fixes = Session::new(config).unwrap().process_batch(&wire).unwrap();
    assert_eq!(fixes.len(), epochs.len());
    fixes
}

/// The clock group of a satellite: its system letter.
fn system_of(s: &Satellite<3>) -> char {
    s.id.chars().next().unwrap_or('-')
}

/// The independent snapshot solution of one epoch: weighted (by each satellite's σ, else
/// uniform) Gauss–Newton on `(x, b_g)` with one clock per system seen, from the Earth's centre;
/// the position. `None` with fewer satellites than unknowns.
fn snapshot(satellites: &[Satellite<3>]) -> Option<Vector3<f64>> {
    let mut systems: Vec<char> = satellites.iter().map(system_of).collect();
    systems.sort_unstable();
    systems.dedup();
    let unknowns = 3 + systems.len();
    if satellites.len() < unknowns {
        return None;
    }
    let mut z = DVector::<f64>::zeros(unknowns);
    for _ in 0..30 {
        let mut h = DMatrix::<f64>::zeros(satellites.len(), unknowns);
        let mut residual = DVector::<f64>::zeros(satellites.len());
        for (i, s) in satellites.iter().enumerate() {
            let w = 1.0 / s.range_sigma_m.unwrap_or(1.0);
            let x = Vector3::new(z[0], z[1], z[2]);
            let offset = x - s.position;
            let rho = offset.norm();
            let g = 3 + systems.iter().position(|&c| c == system_of(s)).unwrap();
            for j in 0..3 {
                h[(i, j)] = w * offset[j] / rho;
            }
            h[(i, g)] = w;
            residual[i] = w * (s.range_m - rho - z[g]);
        }
        let step = h.svd(true, true).solve(&residual, 1e-12).ok()?;
        z += &step;
        if step.norm() < 1e-6 {
            return Some(Vector3::new(z[0], z[1], z[2]));
        }
    }
    None
}

fn position_of(fix: &wire::Fix) -> Vector3<f64> {
    Vector3::from_column_slice(&fix.position)
}

/// The share of axis errors beyond `k` times the fix's own σ of that axis.
fn beyond_sigmas(fixes: &[wire::Fix], truths: &[Vector3<f64>], k: f64) -> f64 {
    let mut beyond = 0;
    for (fix, truth) in fixes.iter().zip(truths) {
        let error = position_of(fix) - truth;
        beyond += (0..3).filter(|&j| error[j].abs() > k * fix.sigma.position[j]).count();
    }
    beyond as f64 / (3 * fixes.len()) as f64
}

/// 3-D errors of the fixes and of the snapshot solutions from epoch `from` on.
fn errors_against_snapshot(run: &[SimEpoch<3>], fixes: &[wire::Fix], from: usize) -> (Vec<f64>, Vec<f64>) {
    let mut ours = Vec::new();
    let mut snapshots = Vec::new();
    for (e, fix) in run.iter().zip(fixes).skip(from) {
        let position = snapshot(&e.epoch.satellites).expect("a snapshot at every epoch");
        ours.push((position_of(fix) - e.truth.position).norm());
        snapshots.push((position - e.truth.position).norm());
    }
    (ours, snapshots)
}

/// A car at up to 20 m/s, turning and accelerating at up to 2 m/s², σ = 1 m, no velocity in
/// the epochs: the default session follows it no worse than snapshot least squares (it was
/// 30 m RMS behind when the second stage was static); with Doppler (σ 0.05 m/s) it is well
/// under the snapshot's error and its velocity is right to decimetres per second.
#[test]
fn a_car_without_a_velocity_sensor_is_followed() {
    for with_doppler in [false, true] {
        let (mut ours, mut snapshots, mut velocity_errors, mut beyond) = (Vec::new(), Vec::new(), Vec::new(), 0.0);
        let seeds = [11, 12, 13];
        for seed in seeds {
            let run = scenario("gps-vehicle", seed, |c| {
                if !with_doppler {
                    c.range_rate_sigma_m_per_s = None;
                }
            });
            assert!(run.iter().all(|e| e.epoch.velocity.is_none()), "no velocity sensor");
            let epochs: Vec<_> = run.iter().map(|e| e.epoch.clone()).collect();
            let fixes = default_session(&epochs);
            let from = 10;
            let (o, s) = errors_against_snapshot(&run, &fixes, from);
            ours.extend(o);
            snapshots.extend(s);
            for (e, fix) in run.iter().zip(&fixes).skip(from) {
                let velocity = Vector3::from_column_slice(fix.velocity.as_ref().expect("a velocity in every fix"));
                velocity_errors.push((velocity - e.truth.velocity).norm());
                assert!(fix.sigma.velocity.is_some(), "a velocity σ in every fix");
            }
            let truths: Vec<_> = run.iter().map(|e| e.truth.position).collect();
            beyond += beyond_sigmas(&fixes[from..], &truths[from..], 5.0) / seeds.len() as f64;
        }
        let (ours, snapshot) = (rms(&ours), rms(&snapshots));
        let velocity = rms(&velocity_errors);
        eprintln!(
            "vehicle, Doppler {with_doppler}: 3-D RMS {ours:.2} m, snapshot {snapshot:.2} m (ratio {:.2}); velocity RMS {velocity:.3} m/s; beyond 5σ {:.2}%",
            ours / snapshot,
            100.0 * beyond
        );
        let bound = if with_doppler { 0.6 } else { 1.0 };
        assert!(ours <= bound * snapshot, "Doppler {with_doppler}: {ours} m against the snapshot's {snapshot} m");
        if with_doppler {
            assert!(velocity <= 0.3, "velocity RMS {velocity} m/s");
        }
        assert!(beyond <= 0.02, "Doppler {with_doppler}: {:.2}% of axis errors beyond 5σ", 100.0 * beyond);
    }
}

/// A static receiver with the default session — dynamics `auto`, not told it is static: after
/// 60 epochs its position RMS over 100 runs is within 1.3× the batch Cramér–Rao bound.
#[test]
fn a_static_receiver_keeps_its_cramer_rao_efficiency() {
    let (runs, n) = (100, 60);
    let (mut squares, mut bound, mut beyond) = (0.0, 0.0, 0.0);
    for seed in 0..runs {
        let run = scenario("gps-static", 4000 + seed, |c| c.duration_s = (n - 1) as f64);
        let epochs: Vec<_> = run.iter().map(|e| e.epoch.clone()).collect();
        let fixes = default_session(&epochs);
        squares += (position_of(&fixes[n - 1]) - run[n - 1].truth.position).norm_squared() / runs as f64;
        bound += cramer_rao_position_m(&run, n, 1.0) / runs as f64;
        let truths: Vec<_> = run.iter().map(|e| e.truth.position).collect();
        beyond += beyond_sigmas(&fixes[10..], &truths[10..], 5.0) / runs as f64;
    }
    let rms = squares.sqrt();
    eprintln!("static, default session: RMS {rms:.3} m, CRB {bound:.3} m, ratio {:.3}", rms / bound);
    assert!(rms / bound <= 1.3, "{rms} m against the bound {bound} m");
    assert!(beyond <= 0.02, "{:.2}% of axis errors beyond 5σ", 100.0 * beyond);
}

/// GPS, Galileo and BeiDou with −15 m and +40 m inter-system biases: the default session
/// (`clock_groups` `auto`) recovers both within 0.5 m, and its position is within 1.1× the
/// snapshot solution with one clock per system.
#[test]
fn three_constellations_get_their_own_clocks() {
    let (mut ours, mut snapshots) = (Vec::new(), Vec::new());
    for seed in [31, 32] {
        let run = scenario("gnss-multi", seed, |c| c.duration_s = 299.0);
        let epochs: Vec<_> = run.iter().map(|e| e.epoch.clone()).collect();
        let fixes = default_session(&epochs);
        let last = fixes.last().unwrap();
        for (system, truth) in GNSS_MULTI_INTER_SYSTEM_BIASES_M {
            let isb = &last.inter_system_biases[&system.to_string()];
            eprintln!("seed {seed}: {system}: {:.3} ± {:.3} m (truth {truth} m)", isb.bias, isb.sigma);
            assert!((isb.bias - truth).abs() <= 0.5, "{system}: {} m against {truth} m", isb.bias);
        }
        let (o, s) = errors_against_snapshot(&run, &fixes, 10);
        ours.extend(o);
        snapshots.extend(s);
        let truths: Vec<_> = run.iter().map(|e| e.truth.position).collect();
        let beyond = beyond_sigmas(&fixes[10..], &truths[10..], 5.0);
        assert!(beyond <= 0.02, "seed {seed}: {:.2}% beyond 5σ", 100.0 * beyond);
    }
    let (ours, snapshot) = (rms(&ours), rms(&snapshots));
    eprintln!("three constellations: RMS {ours:.3} m, per-system-clock snapshot {snapshot:.3} m");
    assert!(ours <= 1.1 * snapshot, "{ours} m against the snapshot's {snapshot} m");
}

/// A 1 ms receiver clock step (every range +299 792 m) and, from the same epoch, ten epochs
/// with three satellites only: every fix stays within 10 m, the three-satellite fixes say they
/// lean on the motion model, and the σ covers the error.
#[test]
fn a_clock_step_with_three_satellites_stays_within_10_m() {
    let mut run = scenario("gps-static", 41, |c| c.duration_s = 199.0);
    let (step_at, thin_until) = (100, 110);
    let keep: Vec<std::sync::Arc<str>> = run[step_at].epoch.satellites.iter().take(3).map(|s| s.id.clone()).collect();
    for (k, e) in run.iter_mut().enumerate().skip(step_at) {
        for s in &mut e.epoch.satellites {
            s.range_m += 299_792.458;
        }
        if k < thin_until {
            e.epoch.satellites.retain(|s| keep.contains(&s.id));
        }
    }
    let epochs: Vec<_> = run.iter().map(|e| e.epoch.clone()).collect();
    let fixes = default_session(&epochs);
    let errors: Vec<f64> = run.iter().zip(&fixes).map(|(e, f)| (position_of(f) - e.truth.position).norm()).collect();
    eprintln!(
        "around the step: {:?}",
        errors[step_at - 2..thin_until + 3].iter().map(|e| format!("{e:.1}")).collect::<Vec<_>>()
    );
    let worst = errors[20..].iter().cloned().fold(0.0, f64::max);
    assert!(worst <= 10.0, "worst fix after the start: {worst} m");
    for fix in &fixes[step_at..thin_until] {
        assert_ne!(fix.quality, wire::Quality::Refined, "t = {}: three satellites cannot make a refined fix", fix.t);
    }
    let truths: Vec<_> = run.iter().map(|e| e.truth.position).collect();
    let beyond = beyond_sigmas(&fixes[20..], &truths[20..], 5.0);
    assert!(beyond <= 0.02, "{:.2}% beyond 5σ", 100.0 * beyond);
}

/// Receiver clock steps of 1 ms either way and an arbitrary 12.3 km: the paper's observer
/// (the first stage, `diagnostics.refinement.riccati_position`) takes the step out — three
/// epochs later it is within 10 m of where it is without the step (where it was 330 m off and
/// still 259 m off half an hour later before it could) — and the default fix never leaves
/// metre level.
#[test]
fn the_first_stage_absorbs_a_clock_step_within_three_epochs() {
    let clean = scenario("gps-static", 43, |c| c.duration_s = 159.0);
    let step_at = 120;
    let first_stage = |fixes: &[wire::Fix]| -> Vec<Vector3<f64>> {
        let refinement = |f: &wire::Fix| f.diagnostics.refinement.clone().expect("second-stage diagnostics");
        fixes.iter().map(|f| Vector3::from_column_slice(&refinement(f).riccati_position)).collect()
    };
    let without = first_stage(&default_session(&clean.iter().map(|e| e.epoch.clone()).collect::<Vec<_>>()));
    for step_m in [299_792.458, -299_792.458, 12_345.6] {
        let mut run = clean.clone();
        for e in run.iter_mut().skip(step_at) {
            for s in &mut e.epoch.satellites {
                s.range_m += step_m;
            }
        }
        let epochs: Vec<_> = run.iter().map(|e| e.epoch.clone()).collect();
        let fixes = default_session(&epochs);
        let gaps: Vec<f64> = first_stage(&fixes).iter().zip(&without).map(|(a, b)| (a - b).norm()).collect();
        let output: Vec<f64> =
            run.iter().zip(&fixes).map(|(e, f)| (position_of(f) - e.truth.position).norm()).collect();
        eprintln!(
            "step {step_m} m: first stage moved by {:?} m at the step and after",
            gaps[step_at..step_at + 5].iter().map(|e| format!("{e:.1}")).collect::<Vec<_>>()
        );
        let worst_gap = gaps[step_at + 3..].iter().cloned().fold(0.0, f64::max);
        assert!(
            worst_gap <= 10.0,
            "step {step_m} m: the first stage is {worst_gap} m off its course after three epochs"
        );
        let worst = output[20..].iter().cloned().fold(0.0, f64::max);
        assert!(worst <= 3.0, "step {step_m} m: a fix {worst} m off");
        let steps = fixes.last().unwrap().diagnostics.refinement.as_ref().unwrap().riccati_clock_steps;
        assert_eq!(steps, 1, "step {step_m} m: one step seen");
    }
}

/// NYA1's reference position (IGS, ECEF m): `fixtures/real/nya1_2024124/reference.json`.
const NYA1: [f64; 3] = [1202434.1303, 252632.2212, 6237772.4351];

/// NYA1's RINEX files, reduced as the CLI reduces them, with `change` applied to the raw
/// observations first.
fn nya1_reduced(change: impl FnOnce(&mut riccati_pnt::gnss::Observations)) -> Vec<riccati_pnt::observer::Epoch<3>> {
    use riccati_pnt::gnss;
    let dir = "real/nya1_2024124";
    let mut observations =
        gnss::Observations::from_path(fixture(&format!("{dir}/NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx")))
            .unwrap();
    let navigation =
        gnss::Navigation::from_path(fixture(&format!("{dir}/NYA100NOR_S_20241240000_01D_GN.rnx"))).unwrap();
    change(&mut observations);
    let options = gnss::ReductionOptions::gps();
    gnss::reduce(&observations, &navigation, &options).epochs.into_iter().map(|e| e.epoch).collect()
}

/// +300 m on one high satellite's raw pseudorange for 10 epochs of the real NYA1 file: the
/// correction snapshot leaves it out, the estimator excludes it, and every fix from the first
/// minute on stays within 3 m of the station.
#[test]
fn a_blunder_in_real_rinex_stays_within_3_m() {
    let clean = nya1_reduced(|_| {});
    // The highest satellite at epoch 60: the one whose range moves the fix most.
    let reference = Vector3::from(NYA1);
    let from = 60;
    let elevation = |s: &Satellite<3>| (s.position - reference).normalize().dot(&reference.normalize());
    let faulty = clean[from].satellites.iter().max_by(|a, b| elevation(a).total_cmp(&elevation(b))).unwrap().id.clone();
    let faulted = nya1_reduced(|obs| {
        for e in obs.epochs.iter_mut().skip(from).take(10) {
            for p in e.pseudoranges.iter_mut().filter(|p| *p.sat.to_string() == *faulty) {
                p.range_m += 300.0;
            }
        }
    });
    let fixes = default_session(&faulted);
    let errors: Vec<f64> = fixes.iter().map(|f| (position_of(f) - reference).norm()).collect();
    let worst = errors[2..].iter().cloned().fold(0.0, f64::max);
    let during = errors[from..from + 10].iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "NYA1, +300 m on {faulty} for 10 epochs: worst during {during:.2} m, after the first minute {worst:.2} m"
    );
    assert!(worst <= 3.0, "worst {worst} m");
    for fix in &fixes[from..from + 10] {
        assert!(!fix.satellites_used.contains(&faulty), "t = {}: the blunder is used", fix.t);
    }
}

/// The real NYA1 epochs (their corrected ranges and their real errors) moved along a drive: a
/// 2 km circle at 20 m/s about the station, each range re-computed for the moving antenna
/// (`ρ' = ρ + |x(t) − s| − |x₀ − s|`). The default session, not told it moves, is within 1.05×
/// the snapshot solution of the same moved epochs.
#[test]
fn a_real_station_moved_along_a_drive_is_followed() {
    let text = std::fs::read_to_string(fixture("real/nya1_2024124/epochs.jsonl")).unwrap();
    let station = Vector3::from(NYA1);
    let up = station.normalize();
    let east = Vector3::z().cross(&up).normalize();
    let north = up.cross(&east);
    let (radius, speed) = (2000.0, 20.0);
    let t0 = None::<f64>;
    let mut t_first = t0;
    let mut epochs = Vec::new();
    let mut truths = Vec::new();
    for line in text.lines() {
        let e: wire::Epoch = wire::decode(line).unwrap();
        let t = e.t;
        let dt = t - *t_first.get_or_insert(t);
        let angle = speed * dt / radius;
        let x = station + (east * angle.cos() + north * angle.sin() - east) * radius;
        let satellites = e
            .satellites
            .iter()
            .map(|s| {
                let position = Vector3::from_column_slice(&s.position);
                let range = s.range.unwrap() + (x - position).norm() - (station - position).norm();
                Satellite::new(s.id.clone(), position, None, range)
            })
            .collect();
        epochs.push(riccati_pnt::observer::Epoch { t_s: t, velocity: None, satellites });
        truths.push(x);
    }
    let fixes = default_session(&epochs);
    let from = 10;
    let ours: Vec<f64> = fixes.iter().zip(&truths).skip(from).map(|(f, x)| (position_of(f) - x).norm()).collect();
    let snapshots: Vec<f64> =
        epochs.iter().zip(&truths).skip(from).map(|(e, x)| (snapshot(&e.satellites).unwrap() - x).norm()).collect();
    let (ours, snapshot) = (rms(&ours), rms(&snapshots));
    let beyond = beyond_sigmas(&fixes[from..], &truths[from..], 5.0);
    eprintln!(
        "NYA1 driven: RMS {ours:.3} m, snapshot {snapshot:.3} m, ratio {:.3}; beyond 5σ {:.2}%",
        ours / snapshot,
        100.0 * beyond
    );
    assert!(ours <= 1.05 * snapshot, "{ours} m against the snapshot's {snapshot} m");
    assert!(beyond <= 0.02, "{:.2}% beyond 5σ", 100.0 * beyond);
}

/// The real mixed station CIBG (GPS, Galileo, BeiDou, Doppler; `fixtures/real/cibg_2024010`)
/// reduced with `--systems G,E,C` and a 15° mask: the default session gives each system its
/// own clock (both inter-system biases reported, with σ), its mean vertical is within 0.8 m of
/// the GPS-only solution's (RTKLIB: −0.29 m between its two), and its σ covers its error.
#[test]
fn a_real_mixed_station_gets_one_clock_per_system() {
    use riccati_pnt::gnss::{self, System};
    let dir = "real/cibg_2024010";
    let observations =
        gnss::Observations::from_path(fixture(&format!("{dir}/CIBG00IDN_R_20240100000_01H_30S_MO.rnx.gz"))).unwrap();
    let navigation =
        gnss::Navigation::from_path(fixture(&format!("{dir}/BRDC00IGS_R_20240100000_01D_MN_GEC_0000-0200.rnx.gz")))
            .unwrap();
    let reference = [-1837002.6324, 6065627.3591, -716183.2731];
    let solve = |systems: Vec<System>| {
        let options = gnss::ReductionOptions { elevation_mask_deg: 15.0, systems, ..gnss::ReductionOptions::gps() };
        let epochs: Vec<_> =
            gnss::reduce(&observations, &navigation, &options).epochs.into_iter().map(|e| e.epoch).collect();
        assert_eq!(epochs.len(), 120);
        assert!(epochs.iter().all(|e| e.satellites.iter().all(|s| s.range_rate_m_per_s.is_some())), "Doppler reduced");
        default_session(&epochs)
    };
    let gps = solve(vec![System::Gps]);
    let mixed = solve(vec![System::Gps, System::Galileo, System::BeiDou]);
    let mean_up = |fixes: &[wire::Fix]| {
        fixes.iter().map(|f| crate::support::enu_offset(&reference, &f.position)[2]).sum::<f64>() / fixes.len() as f64
    };
    let (up_gps, up_mixed) = (mean_up(&gps), mean_up(&mixed));
    let last = mixed.last().unwrap();
    eprintln!(
        "CIBG: mean up GPS {up_gps:.3} m, G+E+C {up_mixed:.3} m (difference {:.3} m; RTKLIB -0.294 m); inter-system biases {:?}",
        up_mixed - up_gps,
        last.inter_system_biases
    );
    assert!((up_mixed - up_gps).abs() <= 0.8, "mean vertical moved by {} m", up_mixed - up_gps);
    for system in ["E", "C"] {
        let isb = &last.inter_system_biases[system];
        assert!(isb.sigma > 0.0 && isb.sigma < 1.0, "{system}: σ {}", isb.sigma);
    }
    let truths = vec![Vector3::from(reference); mixed.len()];
    for (name, fixes) in [("GPS", &gps), ("G+E+C", &mixed)] {
        let beyond = beyond_sigmas(&fixes[10..], &truths[10..], 5.0);
        assert!(beyond <= 0.02, "{name}: {:.2}% beyond 5σ", 100.0 * beyond);
    }
}

/// The second stage with one dynamics preset, from a cold start (the first stage's static
/// tuning for `static`, its default otherwise).
fn preset_estimator(dynamics: ReceiverDynamics) -> riccati_pnt::observer::supervised::SupervisedClockBias<3, 5, 8> {
    use riccati_pnt::observer::{Parameterisation, PhysicalTuning};
    let tuning = if dynamics == ReceiverDynamics::Static {
        crate::statistics::static_tuning(1.0)
    } else {
        PhysicalTuning { range_sigma_m: 1.0, ..PhysicalTuning::DEFAULT }
    };
    let refine = RefineTuning { dynamics, ..RefineTuning::for_ranges(1.0, tuning.position_random_walk_m2_per_s) };
    riccati_pnt::observer::supervised::SupervisedClockBias::new(
        crate::statistics::cold_start(),
        Parameterisation::Physical(tuning),
        Some(refine),
    )
    .unwrap()
}

/// The clock model of the second stage's defaults: `(q_b, q_d)`.
fn clock_model() -> (f64, f64) {
    let r = RefineTuning::for_ranges(1.0, 0.0);
    (r.clock_random_walk_m2_per_s, r.drift_random_walk_m2_per_s3)
}

/// Each dynamics preset on a receiver that moves exactly as its model says, with and without
/// Doppler, 150 runs each (their own seeds): the mean normalised estimation error squared of the position (3 degrees
/// of freedom), the velocity (3), the clock bias and the drift (1 each) at epochs 90 and 120
/// is inside the two-sided 99% interval of χ²(k·150)/150 — the covariances the fixes report
/// are the errors' own. `auto` is run on the vehicle's model, and only held to the upper end
/// (its mixture covariance may be conservative).
#[test]
fn every_dynamics_preset_reports_the_covariance_of_its_errors() {
    let runs = 150u64;
    let at = [90usize, 120];
    let presets = [
        (ReceiverDynamics::Static, 0.0),
        (ReceiverDynamics::Pedestrian, 0.5),
        (ReceiverDynamics::Vehicle, 4.0),
        (ReceiverDynamics::Airborne, 25.0),
        (ReceiverDynamics::Auto, 4.0),
    ];
    let interval = |k: f64| {
        let n = k * runs as f64;
        ((n - 2.576 * (2.0 * n).sqrt()) / runs as f64, (n + 2.576 * (2.0 * n).sqrt()) / runs as f64)
    };
    let mut failures = Vec::new();
    for (p, (dynamics, psd)) in presets.into_iter().enumerate() {
        for (d, doppler) in [None, Some(0.05)].into_iter().enumerate() {
            // [position, velocity, bias, drift] at each of `at`.
            let mut nees = [[0.0; 4]; 2];
            for seed in 0..runs {
                let run = crate::statistics::matched_run(
                    10_000 * (2 * p + d + 1) as u64 + seed,
                    120,
                    1.0,
                    doppler,
                    psd,
                    clock_model(),
                );
                let mut estimator = preset_estimator(dynamics);
                for (k, e) in run.iter().enumerate() {
                    let (_, refined) = estimator.process(&e.epoch).unwrap();
                    let Some(slot) = at.iter().position(|&n| n == k + 1) else { continue };
                    let r = refined.expect("engaged");
                    let ep = r.position - e.truth.position;
                    let ev = r.velocity - e.truth.velocity;
                    let (bias, bias_sigma) = r.first_clock();
                    let n = &mut nees[slot];
                    n[0] += ep.dot(&(r.position_covariance.try_inverse().unwrap() * ep)) / runs as f64;
                    if psd > 0.0 {
                        n[1] += ev.dot(&(r.velocity_covariance.try_inverse().unwrap() * ev)) / runs as f64;
                    }
                    n[2] += ((bias - e.truth.clock_bias_m) / bias_sigma).powi(2) / runs as f64;
                    n[3] += ((r.clock_drift_m_per_s - e.truth.clock_drift_m_per_s) / r.clock_drift_sigma_m_per_s)
                        .powi(2)
                        / runs as f64;
                }
            }
            for (slot, n) in nees.iter().enumerate() {
                eprintln!(
                    "{dynamics:?}, Doppler {doppler:?}, epoch {}: NEES position {:.2}, velocity {:.2}, bias {:.2}, drift {:.2}",
                    at[slot], n[0], n[1], n[2], n[3]
                );
                for (i, (name, dof)) in
                    [("position", 3.0), ("velocity", 3.0), ("bias", 1.0), ("drift", 1.0)].iter().enumerate()
                {
                    if i == 1 && psd == 0.0 {
                        continue;
                    }
                    let (low, high) = interval(*dof);
                    // `auto` reports the IMM's mixture covariance, which includes the spread
                    // between its modes' estimates: it may be conservative, never optimistic.
                    let low = if dynamics == ReceiverDynamics::Auto { 0.0 } else { low };
                    if !(low..high).contains(&n[i]) {
                        failures.push(format!(
                            "{dynamics:?} Doppler {doppler:?} epoch {}: {name} {:.2} not in {low:.2}..{high:.2}",
                            at[slot], n[i]
                        ));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The kinematic second stage (vehicle preset, on the vehicle's own model) against the
/// posterior Cramér–Rao bound of that model, with and without Doppler: over 100 runs the
/// position RMS at epoch 120 is within 1.2× the bound (and not below it by more than Monte
/// Carlo scatter).
#[test]
fn the_kinematic_filter_reaches_its_cramer_rao_bound() {
    let runs = 100u64;
    let n = 120;
    for doppler in [None, Some(0.05)] {
        let (mut squares, mut bound) = (0.0, 0.0);
        for seed in 0..runs {
            let run = crate::statistics::matched_run(9000 + seed, n, 1.0, doppler, 4.0, clock_model());
            let crb = crate::statistics::kinematic_crb_position_m(&run, 1.0, doppler, 4.0, clock_model());
            let mut estimator = preset_estimator(ReceiverDynamics::Vehicle);
            let mut last = None;
            for e in &run {
                last = estimator.process(&e.epoch).unwrap().1;
            }
            let r = last.expect("engaged");
            squares += (r.position - run[n - 1].truth.position).norm_squared() / runs as f64;
            bound += crb[n - 1].powi(2) / runs as f64;
        }
        let (rms, bound) = (squares.sqrt(), bound.sqrt());
        eprintln!("vehicle, Doppler {doppler:?}: RMS {rms:.3} m, posterior CRB {bound:.3} m, ratio {:.3}", rms / bound);
        assert!(rms / bound <= 1.2, "Doppler {doppler:?}: {rms} m against the bound {bound} m");
        assert!(
            rms / bound >= 0.85,
            "Doppler {doppler:?}: {rms} m below the bound {bound} m: the bound or the test is wrong"
        );
    }
}
