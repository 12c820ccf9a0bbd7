//! The paper's simulations (§V) through the real engine: what the paper claims, checked on
//! every scenario where it holds — exponential decay of the Lyapunov function at the rates an
//! independent reference measured (docs/design.md §6), â → a, bounded noisy errors, scenario 3
//! the most accurate — and the one case where it does not hold (scenario 1 with a single
//! range: planar, not uniformly observable) flagged by the excitation diagnostics. The
//! engine's 1 kHz trajectories are checked against an independent fine-step integration.

use std::sync::OnceLock;

use nalgebra::Vector3;
use riccati_pnt::observer::SourceEpoch;
use riccati_pnt::observer::direction::DirectionVelocityBias;
use riccati_pnt::observer::linalg::{Matrix, Vector};
use riccati_pnt::observer::model::OutputModel;
use riccati_pnt::observer::position::PositionObserver;
use riccati_pnt::observer::range::RangeVelocityBias;
use riccati_pnt::observer::reference;
use riccati_pnt::reproduce::{Trace, reference_rate, run_all};
use riccati_pnt::sim::paper::{INITIAL_ESTIMATE_M, PaperRunConfig, PaperScenario, generate_paper};

/// Fitted rates agree with docs/design.md §6 to this (relative), as the issue asks.
const RATE_AGREEMENT: f64 = 0.2;
/// Noise-free â at 60 s is within this of a (m/s).
const BIAS_CONVERGED_M_PER_S: f64 = 1e-3;
/// Noisy steady-state RMS position error stays below this (m): σ = 5 cm position noise.
const NOISY_RMS_BOUND_M: f64 = 0.05;
/// Noisy position error never exceeds this over 30–60 s (m).
const NOISY_MAX_BOUND_M: f64 = 0.2;
/// Engine and reference integration (same held data) agree to this, relative to the largest
/// entry of the state and of P.
const REFERENCE_AGREEMENT: f64 = 1e-6;
/// Reference tolerance.
const REFERENCE_RTOL: f64 = 1e-11;

fn traces() -> &'static [Trace] {
    static TRACES: OnceLock<Vec<Trace>> = OnceLock::new();
    TRACES.get_or_init(|| run_all(&PaperRunConfig::PAPER).expect("every paper scenario runs"))
}

fn trace(name: &str) -> &'static Trace {
    traces().iter().find(|t| t.scenario.name() == name).unwrap_or_else(|| panic!("no trace {name}"))
}

/// The scenarios where the paper's claims hold (uniformly observable).
const OBSERVABLE: [&str; 7] = [
    "paper-1-direction",
    "paper-1-nonplanar-direction",
    "paper-1-nonplanar-range",
    "paper-2-direction",
    "paper-2-range",
    "paper-3-direction",
    "paper-3-range",
];

fn value_at(t: &Trace, time_s: f64) -> f64 {
    let i = t.t_s.iter().position(|s| *s >= time_s).unwrap();
    t.lyapunov[i]
}

#[test]
fn lyapunov_functions_decay_exponentially_at_the_reference_rates() {
    let mut checked = 0;
    for name in OBSERVABLE {
        let t = trace(name);
        let m = t.metrics();
        if let Some(expected) = reference_rate(&t.scenario) {
            let gap = (m.fitted_rate - expected).abs() / expected;
            assert!(gap < RATE_AGREEMENT, "{name}: fitted {:.3} /s vs reference {expected} /s", m.fitted_rate);
            checked += 1;
        }
        assert!(m.fitted_rate > 0.1, "{name}: rate {} /s is not a clear exponential decay", m.fitted_rate);
        // 𝒱 never increases over whole seconds (eq. (dV): 𝒱̇ ≤ −x̃ᵀP⁻¹VP⁻¹x̃ < 0) while it is
        // above the round-off of the discretisation.
        let mut previous = value_at(t, 0.0);
        for s in 1..=30 {
            let v = value_at(t, s as f64);
            assert!(v <= previous * (1.0 + 1e-9) || v < 1e-12, "{name}: 𝒱 rose from {previous:e} to {v:e} at {s} s");
            previous = v;
        }
    }
    assert_eq!(checked, 5, "docs/design.md §6 gives five reference rates");
}

#[test]
fn bias_estimates_converge_to_the_true_velocity_bias() {
    for name in OBSERVABLE {
        let t = trace(name);
        let last = *t.bias_estimate.last().unwrap();
        let error = (last - t.bias).norm();
        assert!(error < BIAS_CONVERGED_M_PER_S, "{name}: â(60) = {last:?}, |â − a| = {error:e}");
        assert!(t.bias.norm() > 1.0, "the paper's a = (0.33, 0.66, 0.99)");
    }
}

#[test]
fn noisy_errors_stay_bounded_and_scenario_3_has_the_smallest() {
    let noisy = |name: &str| trace(&format!("{name}-noisy"));
    for name in OBSERVABLE {
        let t = noisy(name);
        let m = t.metrics();
        assert!(m.steady_rms_m < NOISY_RMS_BOUND_M, "{name}: noisy RMS {} m", m.steady_rms_m);
        let worst = (0..t.t_s.len())
            .filter(|&i| t.t_s[i] >= 30.0)
            .map(|i| (t.estimate[i] - t.position[i]).norm())
            .fold(0.0, f64::max);
        assert!(worst < NOISY_MAX_BOUND_M, "{name}: noisy error reached {worst} m after 30 s");
        assert!(m.steady_bias_rms < 0.02, "{name}: noisy bias RMS {} m/s", m.steady_bias_rms);
    }
    let rms = |name: &str| noisy(name).metrics().steady_rms_m;
    for (model, others) in [
        ("direction", &["paper-1-direction", "paper-1-nonplanar-direction", "paper-2-direction"][..]),
        ("range", &["paper-1-nonplanar-range", "paper-2-range"][..]),
    ] {
        let best = rms(&format!("paper-3-{model}"));
        for other in others {
            assert!(best < rms(other), "{model}: scenario 3 RMS {best} m is not below {other}'s {} m", rms(other));
        }
    }
}

#[test]
fn the_planar_single_range_case_is_flagged_and_the_non_planar_variant_converges() {
    for name in ["paper-1-range", "paper-1-range-noisy"] {
        let t = trace(name);
        assert!(t.flagged_unobservable, "{name}: the planar curve must be flagged");
        assert!(!t.excitation.uniformly_observable, "{name}: last fix must carry the flag");
    }
    let planar = trace("paper-1-range").metrics();
    assert!(planar.error_at_30_s_m > 1.0, "planar single range: {} m at 30 s", planar.error_at_30_s_m);
    let variant = trace("paper-1-nonplanar-range").metrics();
    assert!(variant.error_at_30_s_m < 0.05, "non-planar: {} m at 30 s", variant.error_at_30_s_m);
    for name in OBSERVABLE {
        for suffix in ["", "-noisy"] {
            let t = trace(&format!("{name}{suffix}"));
            assert!(!t.flagged_unobservable, "{name}{suffix}: wrongly flagged ({:?})", t.excitation);
        }
    }
}

fn relative_gap<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
) -> f64 {
    (a - b).amax() / a.amax().max(b.amax())
}

/// The engine at 1 kHz against the reference Dormand–Prince integration of the continuous-time
/// observer with the same held data, chained from its own state (no re-synchronisation).
fn check_against_reference<M: OutputModel<3, N>, const N: usize>(name: &str, duration_s: f64) {
    let scenario = PaperScenario::from_name(name).unwrap();
    let cfg = PaperRunConfig { duration_s, ..PaperRunConfig::PAPER };
    let epochs: Vec<SourceEpoch<3>> = generate_paper(&scenario, &cfg).unwrap().into_iter().map(|e| e.epoch).collect();
    let mut observer =
        PositionObserver::<M, 3, N>::new(Vector3::from(INITIAL_ESTIMATE_M), Vector3::zeros(), scenario.tuning())
            .unwrap();
    let mut reference_state: Option<(Vector<N>, Matrix<N>)> = None;
    let mut previous_t = 0.0;
    let mut worst: f64 = 0.0;
    for e in &epochs {
        observer.process(e).unwrap();
        let (x, p) = match reference_state {
            None => (*observer.engine().state(), *observer.engine().covariance()),
            Some((x, p)) => reference::integrate(
                &x,
                &p,
                1.0,
                e.t_s - previous_t,
                observer.last_dynamics(),
                observer.last_rate(),
                REFERENCE_RTOL,
            ),
        };
        let gap = relative_gap(observer.engine().state(), &x).max(relative_gap(observer.engine().covariance(), &p));
        worst = worst.max(gap);
        reference_state = Some((x, p));
        previous_t = e.t_s;
    }
    assert!(worst < REFERENCE_AGREEMENT, "{name}: engine and reference differ by {worst:e} (relative)");
}

#[test]
fn noise_free_1_khz_trajectories_match_a_fine_step_integration() {
    check_against_reference::<DirectionVelocityBias, 6>("paper-1-direction", 10.0);
    check_against_reference::<RangeVelocityBias, 9>("paper-2-range", 10.0);
}
