//! The paper's position models (§III directions, §IV ranges) on the one engine: the analytic
//! CRE solutions the paper states for directions, convergence of every model in 2-D and 3-D
//! with one and several sources, and the errors a model gives for the wrong measurement kind.

use nalgebra::{SVector, Vector2, Vector3};
use riccati_pnt::observer::direction::{Direction, Direction3, DirectionVelocityBias};
use riccati_pnt::observer::model::OutputModel;
use riccati_pnt::observer::position::{PositionObserver, ProcessWeight};
use riccati_pnt::observer::range::{Range, RangeVelocityBias};
use riccati_pnt::observer::{MatrixSpec, ModelError, PaperTuning};
use riccati_pnt::observer::{Source, SourceEpoch};

/// The analytic CRE solutions hold to this (relative, max entry).
const ANALYTIC: f64 = 1e-9;
/// Noise-free runs from 10 m away converge below this (m) within their duration (a factor
/// 1000; the rates are those of the geometry and of these tunings, 0.1–0.3 /s).
const CONVERGED_M: f64 = 1e-2;

fn tuning(p0: f64, q: f64, v: f64) -> PaperTuning {
    PaperTuning { k: 1.0, p0: MatrixSpec::Scalar(p0), q: MatrixSpec::Scalar(q), v: MatrixSpec::Scalar(v), alpha: None }
}

/// Epochs of a body on `body(t)` seen from `sources`, measured velocity `ẋ − a` (mean over
/// the interval), at `rate_hz` for `duration_s`.
fn epochs<const D: usize>(
    body: impl Fn(f64) -> SVector<f64, D>,
    sources: &[SVector<f64, D>],
    bias: SVector<f64, D>,
    rate_hz: f64,
    duration_s: f64,
) -> Vec<(SourceEpoch<D>, SVector<f64, D>)> {
    let count = (duration_s * rate_hz).round() as usize + 1;
    (0..count)
        .map(|k| {
            let t = k as f64 / rate_hz;
            let x = body(t);
            let dt = 1.0 / rate_hz;
            let mean = if k == 0 { (body(dt) - x) / dt } else { (x - body(t - dt)) / dt };
            let sources = sources
                .iter()
                .enumerate()
                .map(|(i, z)| Source {
                    id: format!("S{i}").into(),
                    position: *z,
                    range_m: Some((x - z).norm()),
                    direction: Some((x - z) / (x - z).norm()),
                })
                .collect();
            (SourceEpoch { t_s: t, velocity: Some(mean - bias), sources }, x)
        })
        .collect()
}

fn circle3(t: f64) -> Vector3<f64> {
    Vector3::new(20.0 * t.cos() - 15.0, 20.0 * t.sin(), 6.0 - 2.0 * (2.0 * t).cos())
}

fn ellipse2(t: f64) -> Vector2<f64> {
    Vector2::new(5.0 + 3.0 * t.cos(), 4.0 + 2.0 * t.sin())
}

/// Run and return the final position error and velocity-bias error.
fn converge<M: OutputModel<D, N>, const D: usize, const N: usize>(
    run: &[(SourceEpoch<D>, SVector<f64, D>)],
    start: SVector<f64, D>,
    bias: SVector<f64, D>,
    tuning: PaperTuning,
) -> (f64, f64) {
    let mut observer = PositionObserver::<M, D, N>::new(start, SVector::zeros(), tuning).unwrap();
    let mut last = None;
    for (e, _) in run {
        last = Some(observer.process(e).unwrap());
        let p = observer.engine().covariance();
        assert_eq!(p, &p.transpose(), "P not symmetric");
        assert!(nalgebra::Cholesky::new(*p).is_some(), "P not positive definite");
    }
    let fix = last.unwrap();
    let truth = run.last().unwrap().1;
    let bias_error = if M::ESTIMATES_VELOCITY_BIAS { (fix.velocity_bias - bias).norm() } else { 0.0 };
    ((fix.position - truth).norm(), bias_error)
}

#[test]
fn direction_cre_converges_to_sqrt_kv_over_kq_identity_with_v_kv_projection() {
    // Paper §II.C after Corollary "corollary2": Q = k_q I, V = k_v Π_y ⇒ P → √(k_v/k_q) I.
    let (k_q, k_v) = (4.0, 0.04);
    let run = epochs(circle3, &[Vector3::zeros()], Vector3::zeros(), 100.0, 60.0);
    let mut observer = Direction3::new(Vector3::new(4.0, 6.0, 12.0), Vector3::zeros(), tuning(5.0, k_q, 0.0))
        .unwrap()
        .with_process_weight(ProcessWeight::Information(k_v / k_q));
    for (e, _) in &run {
        observer.process(e).unwrap();
    }
    let expected = nalgebra::Matrix3::identity() * (k_v / k_q).sqrt();
    let gap = (observer.engine().covariance() - expected).amax() / expected.amax();
    assert!(gap < 1e-6, "P = {} (gap {gap:e})", observer.engine().covariance());
    assert!((observer.position() - run.last().unwrap().1).norm() < CONVERGED_M);
}

#[test]
fn direction_cre_keeps_p_identity_with_v_delta_for_several_sources() {
    // §III.C remark: V = Δ(t) = Σ Π_{yᵢ} Q_ii Π_{yᵢ} makes P = I a solution, p.e. or not.
    let sources = [Vector3::zeros(), Vector3::new(10.0, 10.0, 0.0), Vector3::new(0.0, 10.0, 10.0)];
    let run = epochs(circle3, &sources, Vector3::zeros(), 200.0, 30.0);
    let mut observer = Direction3::new(Vector3::new(4.0, 6.0, 12.0), Vector3::zeros(), tuning(1.0, 1.5, 0.0))
        .unwrap()
        .with_process_weight(ProcessWeight::Information(1.0));
    for (e, _) in &run {
        observer.process(e).unwrap();
        let gap = (observer.engine().covariance() - nalgebra::Matrix3::identity()).amax();
        assert!(gap < ANALYTIC, "t = {}: P drifted from I by {gap:e}", e.t_s);
    }
    let error = (observer.position() - run.last().unwrap().1).norm();
    assert!(error < CONVERGED_M, "error {error:e} m");
}

#[test]
fn every_model_converges_in_3d_with_one_and_several_sources() {
    let bias = Vector3::new(0.33, 0.66, 0.99);
    let start = Vector3::new(4.0, 6.0, 12.0);
    let one = [Vector3::zeros()];
    let four =
        [Vector3::zeros(), Vector3::new(10.0, 10.0, 0.0), Vector3::new(0.0, 10.0, 10.0), Vector3::new(10.0, 0.0, 10.0)];
    let unbiased_one = epochs(circle3, &one, Vector3::zeros(), 200.0, 60.0);
    let biased_one = epochs(circle3, &one, bias, 200.0, 60.0);
    let biased_four = epochs(circle3, &four, bias, 200.0, 60.0);
    let unbiased_four = epochs(circle3, &four, Vector3::zeros(), 200.0, 60.0);
    let cases: Vec<(&str, (f64, f64))> = vec![
        ("direction, 1 source", converge::<Direction, 3, 3>(&unbiased_one, start, bias, tuning(100.0, 1.5, 0.1))),
        ("direction, 4 sources", converge::<Direction, 3, 3>(&unbiased_four, start, bias, tuning(100.0, 1.5, 0.1))),
        (
            "direction_velocity_bias, 1 source",
            converge::<DirectionVelocityBias, 3, 6>(&biased_one, start, bias, tuning(100.0, 1.5, 0.1)),
        ),
        (
            "direction_velocity_bias, 4 sources",
            converge::<DirectionVelocityBias, 3, 6>(&biased_four, start, bias, tuning(100.0, 1.5, 0.1)),
        ),
        ("range, 1 source", converge::<Range, 3, 4>(&unbiased_one, start, bias, tuning(100.0, 1.5, 0.1))),
        (
            "range_velocity_bias, 1 source",
            converge::<RangeVelocityBias, 3, 9>(&biased_one, start, bias, tuning(100.0, 1.5, 0.1)),
        ),
        (
            "range_velocity_bias, 4 sources",
            converge::<RangeVelocityBias, 3, 9>(&biased_four, start, bias, tuning(100.0, 1.5, 0.1)),
        ),
    ];
    for (name, (position_error, bias_error)) in cases {
        assert!(position_error < CONVERGED_M, "{name}: position error {position_error:e} m");
        assert!(bias_error < CONVERGED_M, "{name}: bias error {bias_error:e} m/s");
    }
}

#[test]
fn every_model_converges_in_2d() {
    let bias = Vector2::new(0.2, -0.4);
    let start = Vector2::new(-3.0, 9.0);
    let three = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(0.0, 8.0)];
    let static_three = epochs(|_| Vector2::new(3.7, 4.6), &three, Vector2::zeros(), 50.0, 30.0);
    let moving_one = epochs(ellipse2, &three[..1], Vector2::zeros(), 200.0, 60.0);
    let biased = epochs(ellipse2, &three, bias, 200.0, 60.0);
    let t = tuning(100.0, 1.5, 0.1);
    let cases: Vec<(&str, (f64, f64))> = vec![
        ("direction, static, 3 sources", converge::<Direction, 2, 2>(&static_three, start, bias, t.clone())),
        ("direction, moving, 1 source", converge::<Direction, 2, 2>(&moving_one, start, bias, t.clone())),
        ("direction_velocity_bias", converge::<DirectionVelocityBias, 2, 4>(&biased, start, bias, t.clone())),
        ("range, static, 3 sources", converge::<Range, 2, 3>(&static_three, start, bias, t.clone())),
        ("range, moving, 1 source", converge::<Range, 2, 3>(&moving_one, start, bias, t.clone())),
        ("range_velocity_bias", converge::<RangeVelocityBias, 2, 7>(&biased, start, bias, t)),
    ];
    for (name, (position_error, bias_error)) in cases {
        assert!(position_error < CONVERGED_M, "{name}: position error {position_error:e} m");
        assert!(bias_error < CONVERGED_M, "{name}: bias error {bias_error:e} m/s");
    }
}

#[test]
fn a_model_given_the_wrong_measurement_kind_names_the_missing_field() {
    let mut e = epochs(circle3, &[Vector3::zeros(), Vector3::x()], Vector3::zeros(), 10.0, 0.0).remove(0).0;
    e.sources[1].direction = None;
    let mut d = Direction3::new(Vector3::zeros(), Vector3::zeros(), tuning(1.0, 1.0, 0.0)).unwrap();
    match d.process(&e) {
        Err(ModelError::BadSatellite { index: 1, field: "direction", problem }) => assert!(problem.contains("missing")),
        other => panic!("expected a missing direction, got {other:?}"),
    }
    e.sources[0].range_m = None;
    let mut r =
        PositionObserver::<Range, 3, 4>::new(Vector3::zeros(), Vector3::zeros(), tuning(1.0, 1.0, 0.0)).unwrap();
    assert!(matches!(r.process(&e), Err(ModelError::BadSatellite { index: 0, field: "range", .. })));
    // A rejected epoch changes nothing: the next good one is still the first.
    e.sources[0].range_m = Some(1.0);
    assert!(r.process(&e).is_ok());
}

#[test]
fn tuning_shapes_are_checked_against_the_models_outputs() {
    let e = epochs(circle3, &[Vector3::zeros(), Vector3::x()], Vector3::zeros(), 10.0, 0.0).remove(0).0;
    // Directions: l·n = 6 outputs; ranges: l + 1 = 3.
    let mut t = tuning(1.0, 1.0, 0.0);
    t.q = MatrixSpec::Diagonal(vec![1.0; 6]);
    assert!(Direction3::new(Vector3::zeros(), Vector3::zeros(), t.clone()).unwrap().process(&e).is_ok());
    let mut r = PositionObserver::<Range, 3, 4>::new(Vector3::zeros(), Vector3::zeros(), t.clone()).unwrap();
    assert!(matches!(r.process(&e), Err(ModelError::PaperShape { .. })));
    t.q = MatrixSpec::Diagonal(vec![1.0; 3]);
    assert!(
        PositionObserver::<Range, 3, 4>::new(Vector3::zeros(), Vector3::zeros(), t.clone())
            .unwrap()
            .process(&e)
            .is_ok()
    );
    t.p0 = MatrixSpec::Diagonal(vec![1.0; 3]);
    assert!(PositionObserver::<RangeVelocityBias, 3, 9>::new(Vector3::zeros(), Vector3::zeros(), t).is_err());
}

// ---------------------------------------------------------------------------------------------
// Sessions: model selection by "model", measurement kinds, excitation in the fixes

fn session(json: &str) -> riccati_pnt::session::Session {
    riccati_pnt::session::Session::new(riccati_pnt::wire::decode(json).unwrap()).unwrap()
}

const PAPER_TUNING: &str = r#""tuning": {"paper": {"k": 1, "p0": 100, "q": 1.5, "v": 0.1}}"#;

fn wire_epochs(name: &str, duration_s: f64) -> Vec<riccati_pnt::wire::Epoch> {
    use riccati_pnt::sim::paper::{PaperRunConfig, PaperScenario, generate_paper};
    let cfg = PaperRunConfig { duration_s, rate_hz: 200.0, ..PaperRunConfig::PAPER };
    generate_paper(&PaperScenario::from_name(name).unwrap(), &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_source_epoch(&e.epoch, None))
        .collect()
}

#[test]
fn sessions_select_every_model_and_report_velocity_bias_and_excitation() {
    let cases = [("direction_velocity_bias", "paper-2-direction"), ("range_velocity_bias", "paper-3-range")];
    for (model, scenario) in cases {
        let mut s = session(&format!(
            r#"{{"model": "{model}", "dimension": 3, "initial": {{"position": [4, 6, 12], "velocity_bias": [0, 0, 0]}}, {PAPER_TUNING}}}"#
        ));
        let fixes = s.process_batch(&wire_epochs(scenario, 30.0)).unwrap();
        let last = fixes.last().unwrap();
        let bias = last.velocity_bias.as_ref().expect("the biased models report â");
        let error = ((bias[0] - 0.33).powi(2) + (bias[1] - 0.66).powi(2) + (bias[2] - 0.99).powi(2)).sqrt();
        assert!(error < 0.05, "{model}: â = {bias:?}");
        let excitation = last.diagnostics.excitation.as_ref().expect("position models report excitation");
        assert!(excitation.window_complete && excitation.uniformly_observable, "{model}: {excitation:?}");
        assert_eq!(last.clock_bias, 0.0);
    }
    // The unbiased models: no â in the fix; 2-D works too.
    let mut s = session(&format!(r#"{{"model": "range", "dimension": 3, {PAPER_TUNING}}}"#));
    let fix = s.process_batch(&wire_epochs("paper-3-range", 0.1)).unwrap().pop().unwrap();
    assert!(fix.velocity_bias.is_none());
    assert_eq!(fix.diagnostics.excitation.unwrap().condition, "velocity");
    assert!(
        riccati_pnt::session::Session::new(
            riccati_pnt::wire::decode(&format!(r#"{{"model": "direction", "dimension": 2, {PAPER_TUNING}}}"#)).unwrap()
        )
        .is_ok()
    );
}

#[test]
fn the_planar_single_range_session_is_flagged_in_its_fixes() {
    let mut s = session(&format!(
        r#"{{"model": "range_velocity_bias", "dimension": 3, "initial": {{"position": [4, 6, 12]}}, {PAPER_TUNING}}}"#
    ));
    let fixes = s.process_batch(&wire_epochs("paper-1-range", 20.0)).unwrap();
    let flagged = fixes.iter().filter(|f| {
        let e = f.diagnostics.excitation.as_ref().unwrap();
        e.window_complete && !e.uniformly_observable
    });
    assert!(flagged.count() > fixes.len() / 3, "the planar single-range run must be flagged once a window is full");
}

#[test]
fn sessions_name_the_missing_measurement_with_its_json_path() {
    use riccati_pnt::session::Session;
    use riccati_pnt::wire;
    let mut epochs = wire_epochs("paper-3-direction", 0.02);
    let mut s = session(&format!(r#"{{"model": "direction_velocity_bias", "dimension": 3, {PAPER_TUNING}}}"#));
    epochs[3].satellites[1].direction = None;
    epochs[3].satellites[1].range = Some(12.0);
    let e = s.process_batch(&epochs).unwrap_err();
    assert_eq!(e.path(), "epochs[3].satellites[1].direction", "{e}");
    assert!(e.field().message.contains("missing"), "{e}");
    assert_eq!(s.counters().epochs, 0, "a rejected batch changes nothing");
    // Ranges to a clock-bias session that get directions only.
    let mut clock = session(r#"{"model": "clock_bias", "dimension": 3}"#);
    let e = clock.process_batch(&wire_epochs("paper-3-direction", 0.0)).unwrap_err();
    assert_eq!(e.path(), "epochs[0].satellites[0].range", "{e}");
    // And a range model given directions.
    let mut r = session(&format!(r#"{{"model": "range", "dimension": 3, {PAPER_TUNING}}}"#));
    assert_eq!(r.process_batch(&epochs[..1]).unwrap_err().path(), "epochs[0].satellites[0].range");
    // The new models need the paper's tuning; only the biased ones take an initial â.
    let config = |json: &str| Session::new(wire::decode(json).unwrap()).map(|_| ()).unwrap_err().field().path.clone();
    assert_eq!(config(r#"{"model": "direction", "dimension": 3}"#), "tuning");
    assert_eq!(
        config(&format!(
            r#"{{"model": "range", "dimension": 3, "initial": {{"velocity_bias": [0, 0, 1]}}, {PAPER_TUNING}}}"#
        )),
        "initial.velocity_bias"
    );
    assert_eq!(
        config(&format!(
            r#"{{"model": "range_velocity_bias", "dimension": 3, "initial": {{"velocity_bias": [0, 1]}}, {PAPER_TUNING}}}"#
        )),
        "initial.velocity_bias"
    );
}

#[test]
fn clock_bias_sessions_report_c1_and_c2_when_a_window_is_given() {
    let run = riccati_pnt::sim::generate_3d(
        "room-moving",
        &riccati_pnt::sim::ScenarioConfig {
            duration_s: 15.0,
            ..riccati_pnt::sim::ScenarioConfig::default_for("room-moving").unwrap()
        },
    )
    .unwrap();
    let epochs: Vec<riccati_pnt::wire::Epoch> =
        run.iter().map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None)).collect();
    let mut plain = session(r#"{"model": "clock_bias", "dimension": 3}"#);
    assert!(plain.process_batch(&epochs[..2]).unwrap()[1].diagnostics.excitation.is_none());
    let mut s = session(r#"{"model": "clock_bias", "dimension": 3, "diagnostics": {"excitation_window_s": 5}}"#);
    let fixes = s.process_batch(&epochs).unwrap();
    let e = fixes.last().unwrap().diagnostics.excitation.clone().unwrap();
    assert_eq!(e.condition, "c1_c2");
    assert!(e.window_complete && e.uniformly_observable, "{e:?}");
    assert!(e.pe_lambda_min > 0.1, "C1 with 8 anchors in a room: {e:?}");
    assert!(e.range_rate_max.unwrap() > 0.1, "C2: the body moves at ~1.5 m/s: {e:?}");
}

/// `simulate --scenario paper-…` piped into `solve` with a position-model session, and the
/// CLI error for the wrong measurement kind.
#[test]
fn simulate_paper_scenarios_pipe_into_solve() {
    let run = crate::support::run_binary;
    let list = String::from_utf8(run(&["simulate", "--list"], b"").stdout).unwrap();
    assert!(list.lines().any(|l| l == "paper-1-range-noisy"), "{list}");
    let dir = std::env::temp_dir().join(format!("riccati-pnt-paper-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let session_path = dir.join("session.json");
    std::fs::write(
        &session_path,
        format!(r#"{{"model": "direction_velocity_bias", "dimension": 3, "initial": {{"position": [4, 6, 12]}}, {PAPER_TUNING}}}"#),
    )
    .unwrap();
    let session = session_path.to_str().unwrap();
    let epochs = run(&["simulate", "--scenario", "paper-3-direction", "--duration-s", "20", "--rate-hz", "200"], b"");
    assert!(epochs.status.success(), "{}", String::from_utf8_lossy(&epochs.stderr));
    let first: riccati_pnt::wire::Epoch =
        riccati_pnt::wire::decode(String::from_utf8_lossy(&epochs.stdout).lines().next().unwrap()).unwrap();
    assert!(first.satellites.iter().all(|s| s.direction.is_some() && s.range.is_none()));
    assert!(first.truth.as_ref().unwrap().velocity_bias.is_some());
    let solved = run(&["solve", "--session", session], &epochs.stdout);
    assert!(solved.status.success(), "{}", String::from_utf8_lossy(&solved.stderr));
    let text = String::from_utf8(solved.stdout).unwrap();
    let last: riccati_pnt::wire::Fix = riccati_pnt::wire::decode(text.lines().last().unwrap()).unwrap();
    let truth = [5.0, 0.0, 4.0];
    let error = last.position.iter().zip(truth).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
    assert!(error < 0.05, "final error {error} m");
    assert!(last.velocity_bias.is_some() && last.diagnostics.excitation.is_some());
    // Range epochs to a direction session: the CLI names the line and the field.
    let ranges = run(&["simulate", "--scenario", "paper-3-range", "--duration-s", "0"], b"");
    let failed = run(&["solve", "--session", session], &ranges.stdout);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(failed.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(stderr.contains("line 1: satellites[0].direction"), "{stderr}");
}
