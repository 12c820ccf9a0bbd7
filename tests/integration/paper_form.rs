//! The paper's α-form (l + 1 outputs, weight Q) is the per-satellite form with weight TᵀQT,
//! T = [αᵀ; I − ξαᵀ] and c = Σαᵢzᵢ (docs/design.md §2): checked to round-off, on the information
//! each epoch and on the whole trajectory, with an independent per-satellite implementation.

use nalgebra::{DMatrix, Vector3};
use riccati_pnt::observer::linalg::{Matrix, Vector};
use riccati_pnt::observer::{
    ClockBias3, Dynamics, Information, InitialEstimate, MatrixSpec, PaperTuning, Parameterisation, RiccatiEngine,
};
use riccati_pnt::sim::ScenarioConfig;

/// Agreement of the two forms (relative to the largest entry).
const ROUND_OFF: f64 = 1e-10;

fn relative_gap<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
) -> f64 {
    (a - b).amax() / a.amax().max(b.amax())
}

#[test]
fn paper_alpha_form_equals_per_satellite_rows_weighted_by_t_transpose_q_t() {
    let anchors = riccati_pnt::sim::layouts::room_anchors_3d();
    let l = 6;
    let body = Vector3::new(3.7, 4.6, 1.2);
    let cfg = ScenarioConfig {
        range_sigma_m: 0.0,
        duration_s: 5.0,
        rate_hz: 50.0,
        ..ScenarioConfig::default_for("room-static").unwrap()
    };
    let run: Vec<_> = riccati_pnt::sim::simulate_static(&anchors[..l], body, &cfg).unwrap().collect();

    // A non-uniform α and a full, well-conditioned Q on the l + 1 outputs.
    let alpha: Vec<f64> = (0..l).map(|i| (1.0 + i as f64) / ((l * (l + 1)) as f64 / 2.0)).collect();
    let q = DMatrix::<f64>::from_fn(l + 1, l + 1, |i, j| {
        if i == j { 1.5 + 0.1 * i as f64 } else { 0.05 / (1.0 + (i + j) as f64) }
    });
    let q_rows: Vec<Vec<f64>> = (0..=l).map(|i| (0..=l).map(|j| q[(i, j)]).collect()).collect();
    let tuning = PaperTuning {
        k: 1.0,
        p0: MatrixSpec::Scalar(100.0),
        q: MatrixSpec::Full(q_rows),
        v: MatrixSpec::Diagonal(vec![0.01, 0.01, 0.01, 0.001, 0.001]),
        alpha: Some(alpha.clone()),
    };
    let start = InitialEstimate { position: Vector3::new(4.0, 6.0, 12.0), clock_bias_m: 0.5 };
    let mut paper = ClockBias3::new(start.clone(), Parameterisation::Paper(tuning.clone())).unwrap();

    // Independent per-satellite form.
    let c: Vector3<f64> = anchors[..l].iter().zip(&alpha).map(|(z, a)| z * *a).sum();
    let mut t = DMatrix::<f64>::zeros(l + 1, l);
    for i in 0..l {
        t[(0, i)] = alpha[i];
        for j in 0..l {
            t[(j + 1, i)] = if i == j { 1.0 } else { 0.0 } - alpha[i];
        }
    }
    let w = t.transpose() * &q * &t;
    let x0 = start.position;
    let s0 = 0.5 * x0.norm_squared() - c.dot(&x0) - 0.5 * start.clock_bias_m.powi(2);
    let state0 = Vector::<5>::new(x0.x, x0.y, x0.z, s0, start.clock_bias_m);
    let mut engine = RiccatiEngine::new(state0, Matrix::<5>::identity() * 100.0, 1.0).unwrap();
    let v = Matrix::<5>::from_diagonal(&Vector::<5>::new(0.01, 0.01, 0.01, 0.001, 0.001));

    let mut previous_t = None;
    for e in &run {
        let mut rows = Vec::new();
        let mut outputs = Vec::new();
        for s in &e.epoch.satellites {
            let z = s.position;
            rows.push(Vector::<5>::new(c.x - z.x, c.y - z.y, c.z - z.z, 1.0, s.range_m));
            outputs.push(0.5 * s.range_m * s.range_m - 0.5 * z.norm_squared());
        }
        let mut per_satellite = Information::<5>::zero();
        per_satellite.add_rows_weighted(&rows, &outputs, |i, j| w[(i, j)]);
        let alpha_form = paper.paper_information(&e.epoch, &tuning);
        assert!(relative_gap(&alpha_form.matrix, &per_satellite.matrix) < ROUND_OFF, "H differs");
        assert!(relative_gap(&alpha_form.vector, &per_satellite.vector) < ROUND_OFF, "h differs");

        paper.process(&e.epoch).unwrap();
        if let Some(t0) = previous_t {
            engine.propagate(e.epoch.t_s - t0, &Dynamics::still(v), &per_satellite).unwrap();
        }
        previous_t = Some(e.epoch.t_s);
        assert!(
            relative_gap(paper.engine().state(), engine.state()) < ROUND_OFF,
            "state differs at t = {}: {} vs {}",
            e.epoch.t_s,
            paper.engine().state(),
            engine.state()
        );
        assert!(relative_gap(paper.engine().covariance(), engine.covariance()) < ROUND_OFF);
    }
    // And the paper's observer did its job on this static, unique geometry.
    assert!((paper.position() - body).norm() < (start.position - body).norm() * 0.5);
}
