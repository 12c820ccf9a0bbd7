//! The clock-bias observer on synthetic constellations: global convergence from a cold
//! start, moving receivers, satellites rising and setting, near-field exponential decay,
//! translation invariance, P symmetric positive definite throughout.

use nalgebra::{SVector, Vector3};
use riccati_pnt::observer::{
    ClockBiasObserver, Epoch, InitialEstimate, MatrixSpec, PaperTuning, Parameterisation, PhysicalTuning,
};
use riccati_pnt::sim::{ScenarioConfig, SimEpoch, generate_2d, generate_3d};

use crate::support::{cold_start, position_errors, rms, static_tuning};

/// "Converged" for noise-free GNSS runs: the 1 mm.
const NOISE_FREE_GNSS_M: f64 = 1e-3;
/// Noise-free near-field runs converge to round-off of a 10 m room.
const NOISE_FREE_ROOM_M: f64 = 1e-9;
/// Exactness of translation invariance (relative to the shift, round-off of the subtraction).
const TRANSLATION_M: f64 = 1e-9;

fn config(name: &str, sigma_m: f64) -> ScenarioConfig {
    ScenarioConfig { range_sigma_m: sigma_m, ..ScenarioConfig::default_for(name).unwrap() }
}

fn assert_spd<const N: usize>(p: &nalgebra::SMatrix<f64, N, N>) {
    assert_eq!(p, &p.transpose(), "P not symmetric");
    assert!(nalgebra::Cholesky::new(*p).is_some(), "P not positive definite");
}

/// Run and check P at every epoch; returns the per-epoch position errors.
fn run_checked<const D: usize, const N: usize>(
    run: &[SimEpoch<D>],
    start: InitialEstimate<D>,
    parameterisation: Parameterisation,
) -> Vec<f64> {
    let mut observer = ClockBiasObserver::<D, N>::new(start, parameterisation).unwrap();
    run.iter()
        .map(|e| {
            let fix = observer.process(&e.epoch).unwrap();
            assert_spd(observer.engine().covariance());
            (fix.position - e.truth.position).norm()
        })
        .collect()
}

#[test]
fn static_gps_receiver_converges_from_the_earths_centre_below_a_millimetre() {
    // Truth: clock bias 1e5 m; the observer starts at the Earth's centre with b = 0.
    let run = generate_3d("gps-static", &config("gps-static", 0.0)).unwrap();
    assert_eq!(run[0].truth.clock_bias_m, 1e5);
    let errors = run_checked::<3, 5>(&run, cold_start(), Parameterisation::Physical(static_tuning(1.0)));
    assert!(
        errors.iter().all(|&e| e < NOISE_FREE_GNSS_M),
        "max error {:e} m",
        errors.iter().cloned().fold(0.0, f64::max)
    );
}

#[test]
fn moving_gps_receiver_is_tracked_exactly_with_mean_velocity() {
    let run = generate_3d("gps-moving", &config("gps-moving", 0.0)).unwrap();
    assert!(run[5].epoch.velocity.unwrap().norm() > 19.0, "the scenario drives at 20 m/s");
    let errors = run_checked::<3, 5>(&run, cold_start(), Parameterisation::Physical(PhysicalTuning::DEFAULT));
    assert!(
        errors.iter().all(|&e| e < NOISE_FREE_GNSS_M),
        "max error {:e} m",
        errors.iter().cloned().fold(0.0, f64::max)
    );
}

#[test]
fn the_hold_form_lags_a_moving_receiver_by_a_first_order_error() {
    // docs/design.md §1: holding the epoch's ranges over the interval before it is exact only for
    // a motionless body; this is why the physical default is continuous–discrete.
    let run = generate_3d("gps-moving", &config("gps-moving", 0.0)).unwrap();
    let hold = PhysicalTuning { form: riccati_pnt::observer::Form::Hold, ..PhysicalTuning::DEFAULT };
    let errors = position_errors::<3, 5>(&run, cold_start(), hold);
    let steady = rms(&errors[100..]);
    assert!(steady > 1.0 && steady < 50.0, "hold-form steady error {steady} m");
}

#[test]
fn satellites_rising_and_setting_mid_run_are_absorbed() {
    let run = generate_3d("gps-rising-setting", &config("gps-rising-setting", 0.0)).unwrap();
    let ids = |e: &Epoch<3>| e.satellites.iter().map(|s| s.id.clone()).collect::<std::collections::BTreeSet<_>>();
    let changes = run.windows(2).filter(|w| ids(&w[0].epoch) != ids(&w[1].epoch)).count();
    assert!(changes >= 4, "the run must see satellites rise and set ({changes} set changes)");
    let errors = run_checked::<3, 5>(&run, cold_start(), Parameterisation::Physical(static_tuning(1.0)));
    assert!(
        errors.iter().all(|&e| e < NOISE_FREE_GNSS_M),
        "max error {:e} m",
        errors.iter().cloned().fold(0.0, f64::max)
    );
}

#[test]
fn noisy_static_gps_run_settles_to_metres() {
    let run = generate_3d("gps-static", &config("gps-static", 1.0)).unwrap();
    let errors = position_errors::<3, 5>(&run, cold_start(), static_tuning(1.0));
    let steady = rms(&errors[errors.len() / 2..]);
    // The exact linearisation's dilution (PDOP ~83, docs/design.md §2) averaged over ~300 epochs.
    assert!(steady < 10.0, "steady RMS {steady} m");
}

fn paper_tuning(n_state: usize) -> PaperTuning {
    let _ = n_state;
    PaperTuning {
        k: 1.0,
        p0: MatrixSpec::Scalar(100.0),
        q: MatrixSpec::Scalar(1.5),
        v: MatrixSpec::Scalar(1e-3),
        alpha: None,
    }
}

/// The paper's Lyapunov function 𝒱 = X̃ᵀ P⁻¹ X̃ (paper eq. (dV)) with the true augmented state.
fn lyapunov<const D: usize, const N: usize>(
    observer: &ClockBiasObserver<D, N>,
    truth: &SimEpoch<D>,
    c: &SVector<f64, D>,
) -> f64 {
    let x = truth.truth.position;
    let b = truth.truth.clock_bias_m;
    let mut x_true = nalgebra::SVector::<f64, N>::zeros();
    for j in 0..D {
        x_true[j] = x[j];
    }
    x_true[D] = 0.5 * x.norm_squared() - c.dot(&x) - 0.5 * b * b;
    x_true[D + 1] = b;
    let e = x_true - observer.engine().state();
    let p_inv = observer.engine().covariance().try_inverse().unwrap();
    (e.transpose() * p_inv * e)[0]
}

/// Near-field static body with the paper's tuning (P(0) = 100 I, Q = 1.5 I, V = 1e-3 I):
/// for l = 5..8 anchors 𝒱 never increases (eq. (dV)) and decays exponentially, at a fitted
/// rate above the guaranteed bound v_m / sup p_M (docs/design.md §4).
#[test]
fn near_field_static_paper_observer_converges_exponentially_for_5_to_8_anchors() {
    let anchors = riccati_pnt::sim::layouts::room_anchors_3d();
    let body = Vector3::new(3.7, 4.6, 1.2);
    let v_min = 1e-3;
    for l in 5..=anchors.len() {
        let cfg = ScenarioConfig {
            range_sigma_m: 0.0,
            duration_s: 60.0,
            rate_hz: 20.0,
            ..ScenarioConfig::default_for("room-static").unwrap()
        };
        let run: Vec<_> = riccati_pnt::sim::simulate_static(&anchors[..l], body, &cfg).unwrap().collect();
        let c: Vector3<f64> = anchors[..l].iter().sum::<Vector3<f64>>() / l as f64;
        let start = InitialEstimate { position: Vector3::new(0.0, 0.0, 0.0), clock_bias_m: 0.0 };
        let mut observer = ClockBiasObserver::<3, 5>::new(start, Parameterisation::Paper(paper_tuning(5))).unwrap();
        let mut values = Vec::new();
        let mut sup_p_max: f64 = 0.0;
        for e in &run {
            observer.process(&e.epoch).unwrap();
            assert_spd(observer.engine().covariance());
            let spectrum = riccati_pnt::observability::conditioning::conditioning(
                observer.engine().covariance(),
                observer.last_process_weight(),
            );
            sup_p_max = sup_p_max.max(spectrum.p_eigen_max);
            values.push((e.epoch.t_s, lyapunov(&observer, e, &c)));
        }
        for w in values.windows(2).skip(1) {
            assert!(w[1].1 <= w[0].1 * (1.0 + 1e-9), "l = {l}: 𝒱 increased at t = {}", w[1].0);
        }
        let (t0, v0) = values[20];
        let (t1, v1) = *values.last().unwrap();
        let rate = -(v1 / v0).ln() / (t1 - t0);
        let bound = v_min / sup_p_max;
        assert!(rate >= bound, "l = {l}: fitted rate {rate} /s below the guaranteed {bound} /s");
        assert!(rate > 0.01, "l = {l}: fitted rate {rate} /s is not a clear exponential decay");
        assert!(v1 < 0.5 * v0, "l = {l}: 𝒱 fell only from {v0} to {v1}");
    }
}

#[test]
fn near_field_noise_free_runs_converge_to_round_off_in_2d_and_3d() {
    let run3 = generate_3d("room-moving", &config("room-moving", 0.0)).unwrap();
    let start3 = InitialEstimate { position: Vector3::new(50.0, -30.0, 10.0), clock_bias_m: 0.0 };
    let e3 = run_checked::<3, 5>(
        &run3,
        start3,
        Parameterisation::Physical(PhysicalTuning { range_sigma_m: 0.05, ..PhysicalTuning::DEFAULT }),
    );
    assert!(
        e3[5..].iter().all(|&e| e < NOISE_FREE_ROOM_M),
        "3-D max {:e}",
        e3[5..].iter().cloned().fold(0.0, f64::max)
    );
    let run2 = generate_2d("room-2d", &config("room-2d", 0.0)).unwrap();
    let start2 = InitialEstimate { position: nalgebra::Vector2::new(-20.0, 40.0), clock_bias_m: 0.0 };
    let e2 = run_checked::<2, 4>(
        &run2,
        start2,
        Parameterisation::Physical(PhysicalTuning { range_sigma_m: 0.05, ..PhysicalTuning::DEFAULT }),
    );
    assert!(
        e2[5..].iter().all(|&e| e < NOISE_FREE_ROOM_M),
        "2-D max {:e}",
        e2[5..].iter().cloned().fold(0.0, f64::max)
    );
}

fn shifted(run: &[SimEpoch<3>], shift: &Vector3<f64>) -> Vec<Epoch<3>> {
    run.iter()
        .map(|e| {
            let mut epoch = e.epoch.clone();
            for s in &mut epoch.satellites {
                s.position += shift;
            }
            epoch
        })
        .collect()
}

#[test]
fn fixes_are_exactly_translation_invariant() {
    for (name, tuning) in [
        ("room-moving", Parameterisation::Physical(PhysicalTuning { range_sigma_m: 0.05, ..PhysicalTuning::DEFAULT })),
        ("room-static", Parameterisation::Paper(paper_tuning(5))),
    ] {
        let run = generate_3d(name, &config(name, 0.05)).unwrap();
        let shift = Vector3::new(1234.5, -2345.25, 512.0);
        let start = Vector3::new(1.0, 2.0, 0.5);
        let mut a =
            ClockBiasObserver::<3, 5>::new(InitialEstimate { position: start, clock_bias_m: 0.0 }, tuning.clone())
                .unwrap();
        let mut b = ClockBiasObserver::<3, 5>::new(
            InitialEstimate { position: start + shift, clock_bias_m: 0.0 },
            tuning.clone(),
        )
        .unwrap();
        for (e, moved) in run.iter().zip(shifted(&run, &shift)) {
            let fa = a.process(&e.epoch).unwrap();
            let fb = b.process(&moved).unwrap();
            let gap = (fb.position - shift - fa.position).norm();
            assert!(gap < TRANSLATION_M * shift.norm(), "{name}: fixes differ by {gap:e} m after the shift");
            assert!((fa.clock_bias_m - fb.clock_bias_m).abs() < TRANSLATION_M * shift.norm());
        }
    }
}

/// The exact linearisation's errors-in-variables bias: a static room receiver at σ = 5 cm,
/// pure observer, no position process noise, 600 epochs. Without compensation the estimate
/// settles ~15 cm off (a bias: it scales with σ², not σ/√N); with it, within its noise.
#[test]
fn bias_compensation_removes_the_errors_in_variables_bias() {
    let cfg = ScenarioConfig { seed: 4, range_sigma_m: 0.05, ..ScenarioConfig::default_for("room-static").unwrap() };
    let run = generate_3d("room-static", &cfg).unwrap();
    let tuning = |bias_compensation| PhysicalTuning {
        range_sigma_m: 0.05,
        position_random_walk_m2_per_s: 0.0,
        initial_position_sigma_m: 100.0,
        initial_clock_sigma_m: 10.0,
        bias_compensation,
        ..PhysicalTuning::DEFAULT
    };
    let tail = |errors: Vec<f64>| rms(&errors[errors.len() - 100..]);
    let plain = tail(position_errors::<3, 5>(&run, cold_start(), tuning(false)));
    let compensated = tail(position_errors::<3, 5>(&run, cold_start(), tuning(true)));
    eprintln!("room-static σ = 5 cm: plain {plain:.4} m, compensated {compensated:.4} m");
    assert!(plain > 0.08, "the bias is expected without compensation: {plain} m");
    assert!(compensated < 0.05 && compensated < plain / 3.0, "compensated: {compensated} m");
}
