//! The paper's simulations (§V) run through the real engine, and what they show: traces,
//! the fitted exponential rate of the Lyapunov function, errors, and (in [`figures`]) the
//! paper's figures as SVG plus a `summary.md` table. Runs and metrics are pure; only
//! [`figures`] and [`write_all`] touch the file system (driven by `riccati-pnt reproduce`).

pub mod figures;

use nalgebra::Vector3;

use crate::observability::excitation::{ExcitationReport, ExcitationTracker};
use crate::observer::ModelError;
use crate::observer::direction::DirectionVelocityBias;
use crate::observer::model::OutputModel;
use crate::observer::position::PositionObserver;
use crate::observer::range::RangeVelocityBias;
use crate::sim::SimError;
use crate::sim::paper::{INITIAL_ESTIMATE_M, Measurement, PaperEpoch, PaperRunConfig, PaperScenario, generate_paper};

/// The window over which the exponential rate is fitted (s), as in docs/design.md §6.
pub const RATE_FIT_WINDOW_S: (f64, f64) = (2.0, 30.0);
/// The window of the noisy steady-state RMS (s).
pub const STEADY_WINDOW_S: (f64, f64) = (30.0, 60.0);
/// The time of the reported noise-free error (s).
pub const ERROR_TIME_S: f64 = 30.0;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReproduceError {
    /// The scenario could not be generated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The observer refused an epoch (a bug: the data are synthetic).
    #[error("epoch {index}: {error}")]
    Model {
        /// Epoch index.
        index: usize,
        /// The model's error.
        error: ModelError,
    },
}

/// One run of a paper scenario: the truth, the estimates, 𝒱, excitation, per epoch.
#[derive(Clone, Debug)]
pub struct Trace {
    /// The scenario.
    pub scenario: PaperScenario,
    /// Epoch times (s).
    pub t_s: Vec<f64>,
    /// True positions.
    pub position: Vec<Vector3<f64>>,
    /// Estimated positions.
    pub estimate: Vec<Vector3<f64>>,
    /// Estimated velocity bias.
    pub bias_estimate: Vec<Vector3<f64>>,
    /// True velocity bias.
    pub bias: Vector3<f64>,
    /// The paper's Lyapunov function `𝒱 = X̃ᵀ P⁻¹ X̃` (eq. (dV)).
    pub lyapunov: Vec<f64>,
    /// The excitation report at the last epoch.
    pub excitation: ExcitationReport,
    /// Whether any epoch after the first window was flagged not uniformly observable.
    pub flagged_unobservable: bool,
    /// Source positions.
    pub sources: Vec<Vector3<f64>>,
}

/// Summary figures of a trace.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    /// `−slope` of `ln 𝒱` over [`RATE_FIT_WINDOW_S`] by least squares (1/s).
    pub fitted_rate: f64,
    /// `|x̂ − x|` at [`ERROR_TIME_S`] (m).
    pub error_at_30_s_m: f64,
    /// `|â − a|` at [`ERROR_TIME_S`] (m/s).
    pub bias_error_at_30_s: f64,
    /// RMS of `|x̂ − x|` over [`STEADY_WINDOW_S`] (m).
    pub steady_rms_m: f64,
    /// RMS of `|â − a|` over [`STEADY_WINDOW_S`] (m/s).
    pub steady_bias_rms: f64,
}

/// Run a paper scenario through the engine with the paper's tuning and `x̂(0)`, `â(0) = 0`.
pub fn run(scenario: &PaperScenario, cfg: &PaperRunConfig) -> Result<Trace, ReproduceError> {
    let epochs = generate_paper(scenario, cfg)?;
    match scenario.measurement {
        Measurement::Direction => run_model::<DirectionVelocityBias, 6>(scenario, &epochs),
        Measurement::Range => run_model::<RangeVelocityBias, 9>(scenario, &epochs),
    }
}

fn run_model<M: OutputModel<3, N>, const N: usize>(
    scenario: &PaperScenario,
    epochs: &[PaperEpoch],
) -> Result<Trace, ReproduceError> {
    let mut observer =
        PositionObserver::<M, 3, N>::new(Vector3::from(INITIAL_ESTIMATE_M), Vector3::zeros(), scenario.tuning())
            .map_err(|error| ReproduceError::Model { index: 0, error })?;
    let mut excitation = ExcitationTracker::<3, N>::for_model::<M>(crate::observability::excitation::DEFAULT_WINDOW_S);
    let n = epochs.len();
    let mut trace = Trace {
        scenario: *scenario,
        t_s: Vec::with_capacity(n),
        position: Vec::with_capacity(n),
        estimate: Vec::with_capacity(n),
        bias_estimate: Vec::with_capacity(n),
        bias: epochs.first().map_or_else(Vector3::zeros, |e| e.truth.velocity_bias),
        lyapunov: Vec::with_capacity(n),
        excitation: ExcitationReport::default(),
        flagged_unobservable: false,
        sources: scenario.sources(),
    };
    for (index, e) in epochs.iter().enumerate() {
        let fix = observer.process(&e.epoch).map_err(|error| ReproduceError::Model { index, error })?;
        let report = excitation.observe(&e.epoch, observer.last_dynamics(), observer.last_rate());
        if report.window_complete && !report.uniformly_observable {
            trace.flagged_unobservable = true;
        }
        trace.excitation = report;
        let truth = observer.true_state(&e.truth.position, &e.truth.velocity_bias);
        trace.lyapunov.push(observer.lyapunov(&truth));
        trace.t_s.push(e.epoch.t_s);
        trace.position.push(e.truth.position);
        trace.estimate.push(fix.position);
        trace.bias_estimate.push(fix.velocity_bias);
    }
    Ok(trace)
}

impl Trace {
    /// The summary figures.
    pub fn metrics(&self) -> Metrics {
        let in_window = |t: f64, (a, b): (f64, f64)| t >= a && t <= b;
        // Least-squares slope of ln 𝒱 against t.
        let points: Vec<(f64, f64)> = self
            .t_s
            .iter()
            .zip(&self.lyapunov)
            .filter(|(t, v)| in_window(**t, RATE_FIT_WINDOW_S) && **v > 0.0 && v.is_finite())
            .map(|(t, v)| (*t, v.ln()))
            .collect();
        let count = points.len().max(1) as f64;
        let (mt, mv) = points.iter().fold((0.0, 0.0), |(a, b), (t, v)| (a + t / count, b + v / count));
        let (cov, var) =
            points.iter().fold((0.0, 0.0), |(c, s), (t, v)| (c + (t - mt) * (v - mv), s + (t - mt) * (t - mt)));
        let fitted_rate = if var > 0.0 { -cov / var } else { f64::NAN };
        let at = self.t_s.iter().position(|t| *t >= ERROR_TIME_S).unwrap_or(self.t_s.len().saturating_sub(1));
        let rms = |values: &mut dyn Iterator<Item = f64>| {
            let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
            if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() }
        };
        let steady = |i: &usize| in_window(self.t_s[*i], STEADY_WINDOW_S);
        Metrics {
            fitted_rate,
            error_at_30_s_m: (self.estimate[at] - self.position[at]).norm(),
            bias_error_at_30_s: (self.bias_estimate[at] - self.bias).norm(),
            steady_rms_m: rms(&mut (0..self.t_s.len())
                .filter(steady)
                .map(|i| (self.estimate[i] - self.position[i]).norm())),
            steady_bias_rms: rms(&mut (0..self.t_s.len())
                .filter(steady)
                .map(|i| (self.bias_estimate[i] - self.bias).norm())),
        }
    }
}

/// The fitted rates docs/design.md §6 measured on an independent reference for the same
/// settings (noise-free, 2–30 s), where it gives one.
pub fn reference_rate(scenario: &PaperScenario) -> Option<f64> {
    use crate::sim::paper::Motion;
    match (scenario.motion, scenario.measurement) {
        (Motion::Lissajous | Motion::Circle, Measurement::Direction) => Some(0.31),
        (Motion::Motionless, Measurement::Direction) => Some(0.36),
        (Motion::Circle, Measurement::Range) => Some(0.21),
        (Motion::Motionless, Measurement::Range) => Some(0.28),
        _ => None,
    }
}

/// The scenario bases `reproduce` runs, with their figure titles.
pub const BASES: [(&str, &str); 4] = [
    ("paper-1", "Scenario 1"),
    ("paper-1-nonplanar", "Scenario 1, non-planar variant"),
    ("paper-2", "Scenario 2"),
    ("paper-3", "Scenario 3"),
];

/// Run every paper scenario (all bases × both models × noise-free and noisy), in parallel
/// over the available cores.
pub fn run_all(cfg: &PaperRunConfig) -> Result<Vec<Trace>, ReproduceError> {
    let mut scenarios = Vec::new();
    for (base, _) in BASES {
        for model in ["direction", "range"] {
            for noise in ["", "-noisy"] {
                scenarios.push(PaperScenario::from_name(&format!("{base}-{model}{noise}"))?);
            }
        }
    }
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(scenarios.len());
    let results: Vec<Result<Trace, ReproduceError>> = std::thread::scope(|scope| {
        let chunks: Vec<Vec<(usize, PaperScenario)>> =
            (0..workers).map(|w| scenarios.iter().copied().enumerate().skip(w).step_by(workers).collect()).collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| scope.spawn(move || chunk.into_iter().map(|(i, s)| (i, run(&s, cfg))).collect::<Vec<_>>()))
            .collect();
        let mut all: Vec<(usize, Result<Trace, ReproduceError>)> =
            handles.into_iter().flat_map(|h| h.join().expect("a reproduce worker panicked")).collect();
        all.sort_by_key(|(i, _)| *i);
        all.into_iter().map(|(_, r)| r).collect()
    });
    results.into_iter().collect()
}

/// Run everything and write the figures and `summary.md` into `out`; returns the files.
pub fn write_all(
    out: &std::path::Path,
    cfg: &PaperRunConfig,
) -> Result<Vec<std::path::PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out)?;
    let traces = run_all(cfg)?;
    let find = |name: String| traces.iter().find(|t| t.scenario.name() == name).expect("run_all runs every name");
    let mut files = Vec::new();
    let mut rows = Vec::new();
    for (base, title) in BASES {
        let set = figures::ScenarioTraces {
            base,
            title,
            direction: find(format!("{base}-direction")),
            range: find(format!("{base}-range")),
            direction_noisy: find(format!("{base}-direction-noisy")),
            range_noisy: find(format!("{base}-range-noisy")),
        };
        files.extend(figures::write_scenario(out, &set)?);
        for (clean, noisy) in [(set.direction, set.direction_noisy), (set.range, set.range_noisy)] {
            rows.push(figures::SummaryRow {
                base,
                model: clean.scenario.model_name(),
                sources: clean.sources.len(),
                clean: clean.metrics(),
                noisy: noisy.metrics(),
                reference_rate: reference_rate(&clean.scenario),
                flagged_unobservable: clean.flagged_unobservable,
            });
        }
    }
    let summary = out.join("summary.md");
    std::fs::write(&summary, figures::summary(&rows, &files))?;
    files.push(summary);
    Ok(files)
}
