//! The paper's simulations (§V) as named scenarios, with the settings the paper leaves open
//! filled as docs/design.md §6 says.
//!
//! Common to all (paper §V): 3-D, velocity bias `a = (0.33, 0.66, 0.99)` m/s, `x(0) = (5, 0, 4)`,
//! `x̂(0) = (4, 6, 12)`, `â(0) = 0`, `k = 1`, `P(0) = 100 I`, `Q = 1.5 I` (per output component),
//! `V = 0.01 diag(1,1,1,0,0,0) + 0.001 I₆` (directions), `V = 0.01 diag(1,1,1,0,0,0,10,0,0) +
//! 0.001 I₉` (ranges); epochs at 1 kHz for 60 s. Noisy variants: Gaussian noise of σ 0.1 m/s on
//! the measured velocity and of σ 0.05 m on the body position the directions and ranges are
//! computed from (the paper prints "m/s"; it is a position, docs/design.md §6).
//!
//! * `paper-1-*` — "Lissajous" `x(t) = (20 cos t − 15, 20 sin t, −2 cos t + 6)`, one source at
//!   the origin for both measurement kinds. The curve is **planar** (`x₁ + 10 x₃ = 45`), which
//!   leaves the single-range biased observer not uniformly observable (docs/design.md §6);
//!   `paper-1-nonplanar-*` uses `x₃ = 6 − 2 cos 2t` instead, and converges.
//! * `paper-2-*` — circle `x(t) = (20 cos t − 15, 20 sin t, 4)`; directions: the origin;
//!   ranges: the origin and `(0, 0, 10)` (the paper's unnamed second source needs a vertical
//!   offset, since the acceleration is horizontal).
//! * `paper-3-*` — motionless body at `x(0)`; directions: `(0,0,0)`, `(10,10,0)`; ranges: the
//!   tetrahedron `(0,0,0)`, `(10,10,0)`, `(0,10,10)`, `(10,0,10)`.
//!
//! Names: `paper-{1,2,3}-{direction,range}[-noisy]`, `paper-1-nonplanar-{direction,range}[-noisy]`.
//! Epoch `velocity` is the measured `u = ẋ − a` as the mean over the interval ending at the
//! epoch (the first epoch: instantaneous), plus noise.

use nalgebra::Vector3;

use super::{Rng, SimError};
use crate::observer::MatrixSpec;
use crate::observer::PaperTuning;
use crate::observer::epoch::{Source, SourceEpoch};

/// The paper's velocity bias `a` (m/s).
pub const VELOCITY_BIAS_M_PER_S: [f64; 3] = [0.33, 0.66, 0.99];
/// The paper's initial estimate `x̂(0)` (m).
pub const INITIAL_ESTIMATE_M: [f64; 3] = [4.0, 6.0, 12.0];
/// The paper's `x(0)` (m): every trajectory starts here.
pub const INITIAL_POSITION_M: [f64; 3] = [5.0, 0.0, 4.0];
/// Epoch rate (Hz).
pub const PAPER_RATE_HZ: f64 = 1000.0;
/// Duration (s).
pub const PAPER_DURATION_S: f64 = 60.0;
/// Velocity noise σ of the noisy variants (m/s).
pub const VELOCITY_SIGMA_M_PER_S: f64 = 0.1;
/// Position noise σ the noisy measurements are computed from (m).
pub const POSITION_SIGMA_M: f64 = 0.05;
/// `ε_v` of the paper's `V`.
pub const EPSILON_V: f64 = 0.001;

/// Which measurement a paper scenario produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measurement {
    /// Bearings (`direction_velocity_bias` model).
    Direction,
    /// Ranges (`range_velocity_bias` model).
    Range,
}

/// The body motion of a paper scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    /// Scenario 1: the paper's planar "Lissajous" curve.
    Lissajous,
    /// Scenario 1, non-planar variant: `x₃ = 6 − 2 cos 2t`.
    NonPlanarLissajous,
    /// Scenario 2: circle in the plane `x₃ = 4`.
    Circle,
    /// Scenario 3: at rest at `x(0)`.
    Motionless,
}

/// One named paper scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaperScenario {
    /// 1, 2 or 3.
    pub number: u8,
    /// Body motion.
    pub motion: Motion,
    /// Measurement kind.
    pub measurement: Measurement,
    /// Noisy variant.
    pub noisy: bool,
}

/// Names of every paper scenario.
pub fn paper_scenario_names() -> Vec<String> {
    let mut names = Vec::new();
    for base in ["paper-1", "paper-1-nonplanar", "paper-2", "paper-3"] {
        for m in ["direction", "range"] {
            for noise in ["", "-noisy"] {
                names.push(format!("{base}-{m}{noise}"));
            }
        }
    }
    names
}

impl PaperScenario {
    /// Parse a name such as `paper-2-range-noisy`.
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        let unknown = || SimError::UnknownScenario {
            name: name.to_owned(),
            known: &["paper-{1,2,3}-{direction,range}[-noisy]", "paper-1-nonplanar-{direction,range}[-noisy]"],
        };
        let rest = name.strip_prefix("paper-").ok_or_else(unknown)?;
        let (rest, noisy) = match rest.strip_suffix("-noisy") {
            Some(r) => (r, true),
            None => (rest, false),
        };
        let (base, measurement) = if let Some(b) = rest.strip_suffix("-direction") {
            (b, Measurement::Direction)
        } else if let Some(b) = rest.strip_suffix("-range") {
            (b, Measurement::Range)
        } else {
            return Err(unknown());
        };
        let (number, motion) = match base {
            "1" => (1, Motion::Lissajous),
            "1-nonplanar" => (1, Motion::NonPlanarLissajous),
            "2" => (2, Motion::Circle),
            "3" => (3, Motion::Motionless),
            _ => return Err(unknown()),
        };
        Ok(Self { number, motion, measurement, noisy })
    }

    /// The scenario's name.
    pub fn name(&self) -> String {
        let base = match self.motion {
            Motion::Lissajous => "paper-1",
            Motion::NonPlanarLissajous => "paper-1-nonplanar",
            Motion::Circle => "paper-2",
            Motion::Motionless => "paper-3",
        };
        let m = match self.measurement {
            Measurement::Direction => "direction",
            Measurement::Range => "range",
        };
        format!("{base}-{m}{}", if self.noisy { "-noisy" } else { "" })
    }

    /// The model that observes it (`direction_velocity_bias` or `range_velocity_bias`).
    pub fn model_name(&self) -> &'static str {
        match self.measurement {
            Measurement::Direction => "direction_velocity_bias",
            Measurement::Range => "range_velocity_bias",
        }
    }

    /// True position and velocity at `t_s`.
    pub fn body(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = t_s.sin_cos();
        match self.motion {
            Motion::Lissajous => {
                (Vector3::new(20.0 * c - 15.0, 20.0 * s, -2.0 * c + 6.0), Vector3::new(-20.0 * s, 20.0 * c, 2.0 * s))
            }
            Motion::NonPlanarLissajous => {
                let (s2, c2) = (2.0 * t_s).sin_cos();
                (Vector3::new(20.0 * c - 15.0, 20.0 * s, 6.0 - 2.0 * c2), Vector3::new(-20.0 * s, 20.0 * c, 4.0 * s2))
            }
            Motion::Circle => (Vector3::new(20.0 * c - 15.0, 20.0 * s, 4.0), Vector3::new(-20.0 * s, 20.0 * c, 0.0)),
            Motion::Motionless => (Vector3::from(INITIAL_POSITION_M), Vector3::zeros()),
        }
    }

    /// The source points.
    pub fn sources(&self) -> Vec<Vector3<f64>> {
        let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
        match (self.number, self.measurement) {
            (1, _) | (2, Measurement::Direction) => vec![v(0.0, 0.0, 0.0)],
            (2, Measurement::Range) => vec![v(0.0, 0.0, 0.0), v(0.0, 0.0, 10.0)],
            (3, Measurement::Direction) => vec![v(0.0, 0.0, 0.0), v(10.0, 10.0, 0.0)],
            _ => vec![v(0.0, 0.0, 0.0), v(10.0, 10.0, 0.0), v(0.0, 10.0, 10.0), v(10.0, 0.0, 10.0)],
        }
    }

    /// The paper's tuning for this scenario's model (paper §V).
    pub fn tuning(&self) -> PaperTuning {
        let (p0, v) = match self.measurement {
            Measurement::Direction => {
                (100.0, vec![0.01 + EPSILON_V, 0.01 + EPSILON_V, 0.01 + EPSILON_V, EPSILON_V, EPSILON_V, EPSILON_V])
            }
            Measurement::Range => {
                let mut d = vec![EPSILON_V; 9];
                for entry in &mut d[..3] {
                    *entry += 0.01;
                }
                d[6] += 0.1;
                (100.0, d)
            }
        };
        PaperTuning {
            k: 1.0,
            p0: MatrixSpec::Scalar(p0),
            q: MatrixSpec::Scalar(1.5),
            v: MatrixSpec::Diagonal(v),
            alpha: None,
        }
    }
}

/// What is true at a paper epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperTruth {
    /// Body position (m).
    pub position: Vector3<f64>,
    /// Body velocity ẋ (m/s).
    pub velocity: Vector3<f64>,
    /// Velocity bias `a` (m/s).
    pub velocity_bias: Vector3<f64>,
}

/// A paper epoch and its truth.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperEpoch {
    /// What the observer sees.
    pub epoch: SourceEpoch<3>,
    /// What is true.
    pub truth: PaperTruth,
}

/// Run settings (the paper's by default).
#[derive(Clone, Debug, PartialEq)]
pub struct PaperRunConfig {
    /// Seed of the noise.
    pub seed: u64,
    /// Duration (s).
    pub duration_s: f64,
    /// Epoch rate (Hz).
    pub rate_hz: f64,
}

impl PaperRunConfig {
    /// The paper's settings: 60 s at 1 kHz, seed 1.
    pub const PAPER: Self = Self { seed: 1, duration_s: PAPER_DURATION_S, rate_hz: PAPER_RATE_HZ };
}

/// Generate the epochs of a paper scenario.
pub fn generate_paper(scenario: &PaperScenario, cfg: &PaperRunConfig) -> Result<Vec<PaperEpoch>, SimError> {
    if !(cfg.rate_hz.is_finite() && cfg.rate_hz > 0.0) {
        return Err(SimError::InvalidConfig {
            field: "rate_hz",
            value: cfg.rate_hz,
            reason: "must be finite and positive",
        });
    }
    if !(cfg.duration_s.is_finite() && cfg.duration_s >= 0.0 && cfg.duration_s * cfg.rate_hz < 1e8) {
        return Err(SimError::InvalidConfig {
            field: "duration_s",
            value: cfg.duration_s,
            reason: "must be finite, non-negative, and below 1e8 epochs",
        });
    }
    let mut rng = Rng::seed_from(cfg.seed);
    let (sigma_u, sigma_x) = if scenario.noisy { (VELOCITY_SIGMA_M_PER_S, POSITION_SIGMA_M) } else { (0.0, 0.0) };
    let a = Vector3::from(VELOCITY_BIAS_M_PER_S);
    let sources = scenario.sources();
    let count = (cfg.duration_s * cfg.rate_hz * (1.0 + 1e-12)).floor() as usize + 1;
    let mut out = Vec::with_capacity(count);
    let mut previous: Option<(f64, Vector3<f64>)> = None;
    for k in 0..count {
        let t_s = k as f64 / cfg.rate_hz;
        let (x, xdot) = scenario.body(t_s);
        let mean_velocity = previous.map_or(xdot, |(t0, x0)| (x - x0) / (t_s - t0));
        previous = Some((t_s, x));
        let gaussian3 = |rng: &mut Rng| Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian());
        let u = mean_velocity - a + gaussian3(&mut rng) * sigma_u;
        let seen = x + gaussian3(&mut rng) * sigma_x;
        let epoch_sources = sources
            .iter()
            .enumerate()
            .map(|(i, z)| {
                let d = seen - z;
                let (range_m, direction) = match scenario.measurement {
                    Measurement::Direction => (None, Some(d / d.norm())),
                    Measurement::Range => (Some(d.norm()), None),
                };
                Source { id: format!("S{}", i + 1).into(), position: *z, range_m, direction }
            })
            .collect();
        out.push(PaperEpoch {
            epoch: SourceEpoch { t_s, velocity: Some(u), sources: epoch_sources },
            truth: PaperTruth { position: x, velocity: xdot, velocity_bias: a },
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for name in paper_scenario_names() {
            assert_eq!(PaperScenario::from_name(&name).unwrap().name(), name);
        }
        assert!(PaperScenario::from_name("paper-4-range").is_err());
        assert!(PaperScenario::from_name("paper-2-bearing").is_err());
    }

    #[test]
    fn scenario_one_is_planar_and_its_variant_is_not() {
        let planar = PaperScenario::from_name("paper-1-range").unwrap();
        let other = PaperScenario::from_name("paper-1-nonplanar-range").unwrap();
        for k in 0..100 {
            let t = 0.1 * k as f64;
            let x = planar.body(t).0;
            assert!((x.x + 10.0 * x.z - 45.0).abs() < 1e-12);
        }
        let x = other.body(1.0).0;
        assert!((x.x + 10.0 * x.z - 45.0).abs() > 1.0);
    }

    #[test]
    fn noise_free_measurements_are_exact_and_velocity_is_biased() {
        let s = PaperScenario::from_name("paper-2-range").unwrap();
        let run = generate_paper(&s, &PaperRunConfig { duration_s: 1.0, ..PaperRunConfig::PAPER }).unwrap();
        assert_eq!(run.len(), 1001);
        for e in &run[1..] {
            for src in &e.epoch.sources {
                assert!((src.range_m.unwrap() - (e.truth.position - src.position).norm()).abs() < 1e-12);
            }
        }
        let pair = &run[10..12];
        let mean = (pair[1].truth.position - pair[0].truth.position) * 1000.0;
        assert!((pair[1].epoch.velocity.unwrap() + pair[1].truth.velocity_bias - mean).norm() < 1e-9);
    }
}
