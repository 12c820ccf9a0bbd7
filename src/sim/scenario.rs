//! Named scenarios: a source model (fixed anchors or a moving constellation), a
//! body trajectory and a clock, sampled into [`Epoch`]s with their truth.
//!
//! Measurement model, exactly the one the observers assume (no light time, no
//! Sagnac term, no atmosphere — those belong to real data, not to a test of
//! the observer):
//!
//!   ȳᵢ(t) = |x(t) − zᵢ(t)| + b(t) + σ·N(0, 1),   b(t) = b₀ + ḃ·t
//!
//! Epoch k is at t = k / rate (s), k = 0 … ⌊duration·rate⌋, so both ends of
//! the run are sampled. The epoch's `velocity` is the body's **mean** velocity
//! over the interval ending at the epoch, (x_k − x_{k−1}) / (t_k − t_{k−1}), as
//! the epoch type defines it; the first epoch carries the instantaneous
//! velocity; a static body gives `None`. [`Truth::velocity`] is instantaneous.
//! GNSS scenarios evaluate the constellation at start + t (start 0, except
//! [`GNSS_RISING_SETTING_START_S`]); their frame is ECEF.
//!
//! Randomness: one seed makes a master [`Rng`], from which the geometry (random
//! layouts) and the range noise get separate forked streams, so σ = 0 and
//! σ > 0 runs share their geometry. Noise is drawn for every range even when
//! σ = 0, which keeps the streams aligned and makes σ = 0 ranges exact.
//!
//! Epochs are produced lazily by [`Simulation`] (an iterator holding one
//! epoch's worth of state), so arbitrarily long runs need no more memory than
//! the caller keeps; [`generate_3d`] / [`generate_2d`] collect for convenience.

use std::fmt;
use std::str::FromStr;

use nalgebra::{SVector, Vector2, Vector3};

use super::constellation::WalkerConstellation;
use super::layouts;
use super::{Rng, SimError};
use crate::geodesy::{DEFAULT_ELEVATION_MASK_DEG, Geodetic, LocalHorizon, geodetic_to_ecef};
use crate::observer::{Epoch, Satellite};

/// The true state of the body and clock at an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth<const D: usize> {
    /// Body position x (m, scenario frame: ECEF for GNSS, room frame otherwise).
    pub position: SVector<f64, D>,
    /// Instantaneous body velocity ẋ (m/s); zero for a static body.
    pub velocity: SVector<f64, D>,
    /// Clock bias b (m) common to all ranges.
    pub clock_bias_m: f64,
    /// Clock drift ḃ (m/s).
    pub clock_drift_m_per_s: f64,
}

/// A simulated epoch: what an observer sees, and what is true.
#[derive(Clone, Debug, PartialEq)]
pub struct SimEpoch<const D: usize> {
    pub epoch: Epoch<D>,
    pub truth: Truth<D>,
}

/// What a scenario run is parameterised by. No `Default`: every scenario has
/// its own defaults ([`ScenarioConfig::default_for`]), and a silent generic one
/// would hide that choice.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioConfig {
    /// Seed of every random choice (layout and noise).
    pub seed: u64,
    /// Length of the run (s); epochs at both ends are included.
    pub duration_s: f64,
    /// Epoch rate (Hz).
    pub rate_hz: f64,
    /// Standard deviation of the additive white Gaussian range noise (m).
    pub range_sigma_m: f64,
    /// Clock bias b₀ at t = 0 (m).
    pub clock_bias_m: f64,
    /// Clock drift ḃ (m/s), constant over the run.
    pub clock_drift_m_per_s: f64,
    /// Elevation mask (degrees) for GNSS scenarios; ignored by near-field ones,
    /// where every anchor is always in view.
    pub elevation_mask_deg: f64,
    /// σ of the simulated pseudorange rates (m/s); `None`: the epochs carry no range rates.
    pub range_rate_sigma_m_per_s: Option<f64>,
}

/// Upper limit on the number of epochs of one run: a guard against a typo
/// (e.g. a rate in mHz given as Hz) turning into an endless run.
pub const MAX_EPOCHS: u64 = 1_000_000_000;

impl ScenarioConfig {
    /// The defaults of the named scenario.
    pub fn default_for(name: &str) -> Result<Self, SimError> {
        Ok(Scenario::from_name(name)?.default_config())
    }

    /// Checks every field's domain; the first violation is reported.
    pub fn validate(&self) -> Result<(), SimError> {
        let invalid = |field, value, reason| Err(SimError::InvalidConfig { field, value, reason });
        if !(self.duration_s.is_finite() && self.duration_s >= 0.0) {
            return invalid("duration_s", self.duration_s, "must be finite and non-negative");
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return invalid("rate_hz", self.rate_hz, "must be finite and positive");
        }
        if !(self.range_sigma_m.is_finite() && self.range_sigma_m >= 0.0) {
            return invalid("range_sigma_m", self.range_sigma_m, "must be finite and non-negative");
        }
        if !self.clock_bias_m.is_finite() {
            return invalid("clock_bias_m", self.clock_bias_m, "must be finite");
        }
        if !self.clock_drift_m_per_s.is_finite() {
            return invalid("clock_drift_m_per_s", self.clock_drift_m_per_s, "must be finite");
        }
        if let Some(sigma) = self.range_rate_sigma_m_per_s
            && !(sigma.is_finite() && sigma >= 0.0)
        {
            return invalid("range_rate_sigma_m_per_s", sigma, "must be finite and non-negative");
        }
        if !(-90.0..=90.0).contains(&self.elevation_mask_deg) {
            return invalid("elevation_mask_deg", self.elevation_mask_deg, "must be in [-90, 90]");
        }
        let intervals = self.duration_s * self.rate_hz;
        if intervals >= MAX_EPOCHS as f64 {
            return invalid("duration_s", self.duration_s, "duration × rate exceeds the epoch limit MAX_EPOCHS");
        }
        Ok(())
    }

    /// Number of epochs a run produces, ⌊duration·rate⌋ + 1. Assumes a valid config.
    pub fn epoch_count(&self) -> u64 {
        // The relative nudge keeps e.g. 3600 s × 0.1 Hz from flooring to 359
        // if the product rounds just below an integer.
        (self.duration_s * self.rate_hz * (1.0 + 1e-12)).floor() as u64 + 1
    }
}

/// The named scenarios. Kebab-case names via [`Scenario::name`] / `FromStr`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Scenario {
    /// Receiver fixed at 45°N 7°E, 200 m; the GPS-like constellation above a 10° mask.
    GpsStatic,
    /// Receiver driving a 400 m-radius circle at 20 m/s about the same site.
    GpsMoving,
    /// A car on a street route at up to 20 m/s, accelerating and turning at up to 2 m/s², with
    /// no velocity sensor: the epochs carry no velocity, and range rates (Doppler).
    GpsVehicle,
    /// A static receiver seeing GPS, Galileo and BeiDou, each system's ranges with its own
    /// inter-system bias ([`GNSS_MULTI_INTER_SYSTEM_BIASES_M`]).
    GpsMultiConstellation,
    /// Static receiver over an hour at 0.1 Hz: satellites rise and set.
    GpsRisingSetting,
    /// Eight anchors in a 10 × 8 × 3 m room, body at rest.
    RoomStatic,
    /// The same room, body on a smooth non-planar (saddle) closed curve.
    RoomMoving,
    /// Six anchors on the walls of a 10 × 8 m room, body on an ellipse (2D).
    Room2d,
    /// The 2D room, body at rest.
    Room2dStatic,
    /// Degenerate: 8 sources all 6 m from the static body (w = 0).
    EqualDistance,
    /// Degenerate: 8 sources on one nappe of a 50° cone with apex at the body.
    Cone,
    /// Degenerate: 8 sources in the ceiling plane above the static body.
    Coplanar,
    /// Insufficient: n + 1 = 4 generic sources around the static body.
    Minimal,
}

/// Names in the order of [`Scenario::ALL`] (a test holds the two together).
const NAMES: [&str; 13] = [
    "gps-static",
    "gps-moving",
    "gps-vehicle",
    "gnss-multi",
    "gps-rising-setting",
    "room-static",
    "room-moving",
    "room-2d",
    "room-2d-static",
    "equal-distance",
    "cone",
    "coplanar",
    "minimal",
];

/// GNSS receiver site geodetic latitude (degrees north).
pub const GNSS_SITE_LAT_DEG: f64 = 45.0;
/// GNSS receiver site longitude (degrees east).
pub const GNSS_SITE_LON_DEG: f64 = 7.0;
/// GNSS receiver site ellipsoidal height (m).
pub const GNSS_SITE_HEIGHT_M: f64 = 200.0;
/// gps-moving: radius of the circular drive about the site (m).
pub const GNSS_DRIVE_RADIUS_M: f64 = 400.0;
/// gps-moving: constant speed along the circle (m/s).
pub const GNSS_DRIVE_SPEED_M_PER_S: f64 = 20.0;
/// gps-vehicle: σ of its simulated pseudorange rates (m/s), a good receiver's Doppler.
pub const GNSS_VEHICLE_RANGE_RATE_SIGMA_M_PER_S: f64 = 0.05;
/// gnss-multi: the inter-system biases of its ranges (m), by system letter (GPS is the
/// reference).
pub const GNSS_MULTI_INTER_SYSTEM_BIASES_M: [(char, f64); 2] = [('E', -15.0), ('C', 40.0)];
/// Constellation time (s) at which gps-rising-setting starts. Chosen by scanning
/// one-hour windows in steps of 900 s from t = 0 at the default site and mask:
/// this one sees 3 satellites rise and 2 set, and never fewer than 6 in view
/// (the window from 0 sees none rise). Other GNSS scenarios start at 0.
pub const GNSS_RISING_SETTING_START_S: f64 = 9900.0;
/// Body point of the static near-field scenarios (room frame, m): inside the
/// room, away from its symmetry planes.
pub const ROOM_BODY_3D_M: [f64; 3] = [3.7, 4.6, 1.2];
/// Body point of the static 2D room scenario (m).
pub const ROOM_BODY_2D_M: [f64; 2] = [3.7, 4.6];
/// Angular rate of the near-field trajectories (rad/s): a 12.6 s lap, ~1.5 m/s.
pub const ROOM_TRAJECTORY_RATE_RAD_PER_S: f64 = 0.5;

impl Scenario {
    /// Every scenario, in a fixed order.
    pub const ALL: [Scenario; 13] = [
        Scenario::GpsStatic,
        Scenario::GpsMoving,
        Scenario::GpsVehicle,
        Scenario::GpsMultiConstellation,
        Scenario::GpsRisingSetting,
        Scenario::RoomStatic,
        Scenario::RoomMoving,
        Scenario::Room2d,
        Scenario::Room2dStatic,
        Scenario::EqualDistance,
        Scenario::Cone,
        Scenario::Coplanar,
        Scenario::Minimal,
    ];

    /// The kebab-case name, e.g. `"gps-static"`.
    pub fn name(self) -> &'static str {
        let index = Self::ALL.iter().position(|&s| s == self).expect("ALL lists every variant");
        NAMES[index]
    }

    /// The scenario with this kebab-case name.
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        NAMES
            .iter()
            .position(|&n| n == name)
            .map(|i| Self::ALL[i])
            .ok_or_else(|| SimError::UnknownScenario { name: name.to_owned(), known: &NAMES })
    }

    /// Spatial dimension n of the scenario (2 or 3).
    pub fn dimension(self) -> usize {
        match self {
            Scenario::Room2d | Scenario::Room2dStatic => 2,
            _ => 3,
        }
    }

    /// Whether the sources are a GNSS constellation (ECEF frame, elevation mask).
    pub fn is_gnss(self) -> bool {
        matches!(
            self,
            Scenario::GpsStatic
                | Scenario::GpsMoving
                | Scenario::GpsRisingSetting
                | Scenario::GpsVehicle
                | Scenario::GpsMultiConstellation
        )
    }

    /// The scenario's default configuration.
    ///
    /// GNSS: σ = 1 m, b₀ = 1e5 m (≈ 0.33 ms), 10° mask, 1 Hz for 600 s
    /// (gps-rising-setting: 0.1 Hz for 3600 s). Near-field: σ = 0.05 m,
    /// b₀ = 3 m, 10 Hz for 60 s. Drift 0 and seed 1 everywhere.
    pub fn default_config(self) -> ScenarioConfig {
        let near_field = ScenarioConfig {
            seed: 1,
            duration_s: 60.0,
            rate_hz: 10.0,
            range_sigma_m: 0.05,
            clock_bias_m: 3.0,
            clock_drift_m_per_s: 0.0,
            elevation_mask_deg: DEFAULT_ELEVATION_MASK_DEG,
            range_rate_sigma_m_per_s: None,
        };
        let gnss = ScenarioConfig {
            duration_s: 600.0,
            rate_hz: 1.0,
            range_sigma_m: 1.0,
            clock_bias_m: 1e5,
            ..near_field.clone()
        };
        match self {
            Scenario::GpsStatic | Scenario::GpsMoving | Scenario::GpsMultiConstellation => gnss,
            Scenario::GpsVehicle => ScenarioConfig {
                range_rate_sigma_m_per_s: Some(GNSS_VEHICLE_RANGE_RATE_SIGMA_M_PER_S),
                clock_drift_m_per_s: 0.5,
                ..gnss
            },
            Scenario::GpsRisingSetting => ScenarioConfig { duration_s: 3600.0, rate_hz: 0.1, ..gnss },
            _ => near_field,
        }
    }

    /// A one-line description (for listings).
    pub fn description(self) -> &'static str {
        match self {
            Scenario::GpsStatic => "static receiver at 45N 7E, 200 m; GPS-like 24/6/1 Walker constellation",
            Scenario::GpsMoving => "receiver driving a 400 m circle at 20 m/s; GPS-like constellation",
            Scenario::GpsVehicle => {
                "car on a street route, 0-20 m/s, turns and accelerations up to 2 m/s^2; no velocity, Doppler"
            }
            Scenario::GpsMultiConstellation => {
                "static receiver, GPS + Galileo + BeiDou, each system with its own inter-system bias"
            }
            Scenario::GpsRisingSetting => "static receiver for an hour at 0.1 Hz; satellites rise and set",
            Scenario::RoomStatic => "8 anchors in a 10 x 8 x 3 m room; static body",
            Scenario::RoomMoving => "8 anchors in a 10 x 8 x 3 m room; body on a non-planar closed curve",
            Scenario::Room2d => "6 wall anchors in a 10 x 8 m room (2D); body on an ellipse",
            Scenario::Room2dStatic => "6 wall anchors in a 10 x 8 m room (2D); static body",
            Scenario::EqualDistance => "degenerate: 8 sources equidistant (6 m) from the static body",
            Scenario::Cone => "degenerate: 8 sources on one nappe of a 50 deg cone, apex at the body",
            Scenario::Coplanar => "degenerate: 8 sources in the ceiling plane above the body",
            Scenario::Minimal => "insufficient: n + 1 = 4 generic sources, static body",
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = SimError;
    fn from_str(name: &str) -> Result<Self, SimError> {
        Scenario::from_name(name)
    }
}

/// The kebab-case names of every scenario.
pub fn scenario_names() -> &'static [&'static str] {
    &NAMES
}

/// The spatial dimension of a named scenario, `None` if the name is unknown.
pub fn dimension_of(name: &str) -> Option<usize> {
    Scenario::from_name(name).ok().map(Scenario::dimension)
}

/// A lazily generated run: yields one [`SimEpoch`] per epoch, in time order.
pub struct Simulation<const D: usize> {
    sources: Box<dyn Sources<D>>,
    trajectory: Box<dyn Trajectory<D>>,
    noise: Rng,
    range_sigma_m: f64,
    clock_bias_m: f64,
    clock_drift_m_per_s: f64,
    rate_hz: f64,
    next_index: u64,
    epoch_count: u64,
    /// (t_s, position) of the previous epoch, for the mean velocity.
    previous: Option<(f64, SVector<f64, D>)>,
    /// Sources seen at the previous epoch: a capacity hint only.
    last_source_count: usize,
    /// σ of the simulated range rates, if any.
    range_rate_sigma_m_per_s: Option<f64>,
    /// Whether the epochs carry the body's mean velocity (a velocity sensor).
    report_velocity: bool,
    /// Bias added to the ranges of each system (by the id's first letter).
    inter_system_biases_m: &'static [(char, f64)],
}

impl<const D: usize> fmt::Debug for Simulation<D> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Simulation")
            .field("dimension", &D)
            .field("next_index", &self.next_index)
            .field("epoch_count", &self.epoch_count)
            .finish_non_exhaustive()
    }
}

impl<const D: usize> Simulation<D> {
    fn new(
        cfg: &ScenarioConfig,
        sources: Box<dyn Sources<D>>,
        trajectory: Box<dyn Trajectory<D>>,
        noise: Rng,
    ) -> Result<Self, SimError> {
        cfg.validate()?;
        Ok(Self {
            sources,
            trajectory,
            noise,
            range_sigma_m: cfg.range_sigma_m,
            clock_bias_m: cfg.clock_bias_m,
            clock_drift_m_per_s: cfg.clock_drift_m_per_s,
            rate_hz: cfg.rate_hz,
            next_index: 0,
            epoch_count: cfg.epoch_count(),
            previous: None,
            last_source_count: 0,
            range_rate_sigma_m_per_s: cfg.range_rate_sigma_m_per_s,
            report_velocity: true,
            inter_system_biases_m: &[],
        })
    }

    /// Epochs without the body's velocity (no velocity sensor).
    fn without_velocity(mut self) -> Self {
        self.report_velocity = false;
        self
    }

    /// Ranges of each system biased by its inter-system bias.
    fn with_inter_system_biases(mut self, biases: &'static [(char, f64)]) -> Self {
        self.inter_system_biases_m = biases;
        self
    }
}

impl<const D: usize> Iterator for Simulation<D> {
    type Item = SimEpoch<D>;

    fn next(&mut self) -> Option<SimEpoch<D>> {
        if self.next_index >= self.epoch_count {
            return None;
        }
        // Time from the index, not by accumulating dt, so long runs don't drift.
        let t_s = self.next_index as f64 / self.rate_hz;
        self.next_index += 1;

        let (position, velocity) = self.trajectory.state(t_s);
        let epoch_velocity = if self.trajectory.is_static() || !self.report_velocity {
            None
        } else {
            Some(match self.previous {
                Some((t_prev_s, x_prev)) => (position - x_prev) / (t_s - t_prev_s),
                None => velocity,
            })
        };
        self.previous = Some((t_s, position));

        let clock_bias_m = self.clock_bias_m + self.clock_drift_m_per_s * t_s;
        let mut satellites = Vec::with_capacity(self.last_source_count);
        self.sources.observe(t_s, &position, &mut satellites);
        self.last_source_count = satellites.len();
        for satellite in &mut satellites {
            // observe() left the geometric range in range_m.
            let system = satellite.id.chars().next();
            let isb = self.inter_system_biases_m.iter().find(|(c, _)| Some(*c) == system).map_or(0.0, |(_, b)| *b);
            satellite.range_m += clock_bias_m + isb + self.range_sigma_m * self.noise.gaussian();
        }
        if let Some(sigma) = self.range_rate_sigma_m_per_s {
            for satellite in &mut satellites {
                // ẏ = uᵀ(v − ż) + ḃ, u the unit line of sight from the source to the body.
                let los = position - satellite.position;
                let distance = los.norm();
                let relative = velocity - satellite.velocity.unwrap_or_else(SVector::zeros);
                let along = if distance > 0.0 { los.dot(&relative) / distance } else { 0.0 };
                satellite.range_rate_m_per_s = Some(along + self.clock_drift_m_per_s + sigma * self.noise.gaussian());
                satellite.range_rate_sigma_m_per_s = Some(sigma.max(1e-6));
            }
        }

        Some(SimEpoch {
            epoch: Epoch { t_s, velocity: epoch_velocity, satellites },
            truth: Truth { position, velocity, clock_bias_m, clock_drift_m_per_s: self.clock_drift_m_per_s },
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        // epoch_count ≤ MAX_EPOCHS + 1, which fits any usize of ≥ 32 bits.
        let remaining = (self.epoch_count - self.next_index) as usize;
        (remaining, Some(remaining))
    }
}

impl<const D: usize> ExactSizeIterator for Simulation<D> {}

/// A lazy run of a named 3D scenario.
pub fn simulate_3d(name: &str, cfg: &ScenarioConfig) -> Result<Simulation<3>, SimError> {
    let scenario = Scenario::from_name(name)?;
    cfg.validate()?;
    let mut master = Rng::seed_from(cfg.seed);
    let mut layout_rng = master.fork();
    let noise = master.fork();
    let room_body = Vector3::from(ROOM_BODY_3D_M);
    let anchors = |positions: Vec<Vector3<f64>>| -> Box<dyn Sources<3>> { Box::new(Anchors::new(positions)) };
    let at_rest = |x: Vector3<f64>| -> Box<dyn Trajectory<3>> { Box::new(Stationary(x)) };
    let gnss = |start_s| -> Box<dyn Sources<3>> {
        Box::new(Gnss {
            constellations: vec![WalkerConstellation::gps_like()],
            mask_deg: cfg.elevation_mask_deg,
            start_s,
        })
    };
    let site_geodetic =
        Geodetic { latitude_deg: GNSS_SITE_LAT_DEG, longitude_deg: GNSS_SITE_LON_DEG, height_m: GNSS_SITE_HEIGHT_M };
    let site = || geodetic_to_ecef(&site_geodetic);

    let (sources, trajectory): (Box<dyn Sources<3>>, Box<dyn Trajectory<3>>) = match scenario {
        Scenario::GpsStatic => (gnss(0.0), at_rest(site())),
        Scenario::GpsRisingSetting => (gnss(GNSS_RISING_SETTING_START_S), at_rest(site())),
        Scenario::GpsMoving => (
            gnss(0.0),
            Box::new(SurfaceCircle {
                center: LocalHorizon::from_geodetic(&site_geodetic),
                radius_m: GNSS_DRIVE_RADIUS_M,
                rate_rad_per_s: GNSS_DRIVE_SPEED_M_PER_S / GNSS_DRIVE_RADIUS_M,
            }),
        ),
        Scenario::GpsVehicle => {
            let route = Route::street(LocalHorizon::from_geodetic(&site_geodetic));
            return Ok(Simulation::new(cfg, gnss(0.0), Box::new(route), noise)?.without_velocity());
        }
        Scenario::GpsMultiConstellation => {
            let sources = Box::new(Gnss {
                constellations: vec![
                    WalkerConstellation::gps_like(),
                    WalkerConstellation::galileo_like(),
                    WalkerConstellation::beidou_like(),
                ],
                mask_deg: cfg.elevation_mask_deg,
                start_s: 0.0,
            });
            return Ok(Simulation::new(cfg, sources, at_rest(site()), noise)?
                .with_inter_system_biases(&GNSS_MULTI_INTER_SYSTEM_BIASES_M));
        }
        Scenario::RoomStatic => (anchors(layouts::room_anchors_3d()), at_rest(room_body)),
        Scenario::RoomMoving => (
            anchors(layouts::room_anchors_3d()),
            // x = (5 + 3 cos ωt, 4 + 2.5 sin ωt, 1.5 + 0.5 sin 2ωt): a saddle
            // curve (z is affine in (x−5)(y−4)), so not planar — unlike the
            // paper's scenario-1 "Lissajous", which lies in a plane.
            Box::new(Lissajous {
                center: Vector3::new(5.0, 4.0, 1.5),
                amplitude_m: Vector3::new(3.0, 2.5, 0.5),
                harmonic: Vector3::new(1.0, 1.0, 2.0),
                phase_rad: Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                rate_rad_per_s: ROOM_TRAJECTORY_RATE_RAD_PER_S,
            }),
        ),
        Scenario::EqualDistance => {
            (anchors(layouts::equal_distance(&room_body, 6.0, 8, &mut layout_rng)?), at_rest(room_body))
        }
        Scenario::Cone => (
            anchors(layouts::cone(&room_body, &Vector3::new(0.2, -0.1, 1.0), 50.0, 3.0..=9.0, 8, &mut layout_rng)?),
            at_rest(room_body),
        ),
        Scenario::Coplanar => (
            anchors(layouts::coplanar(&Vector3::new(5.0, 4.0, 2.9), &Vector3::z(), 5.0, 8, &mut layout_rng)?),
            at_rest(room_body),
        ),
        Scenario::Minimal => {
            (anchors(layouts::minimal(&Vector3::new(5.0, 4.0, 1.5), 5.0, &mut layout_rng)?), at_rest(room_body))
        }
        Scenario::Room2d | Scenario::Room2dStatic => {
            return Err(SimError::WrongDimension { name: scenario.name(), dimension: 2, requested: 3 });
        }
    };
    Simulation::new(cfg, sources, trajectory, noise)
}

/// A lazy run of a named 2D scenario.
pub fn simulate_2d(name: &str, cfg: &ScenarioConfig) -> Result<Simulation<2>, SimError> {
    let scenario = Scenario::from_name(name)?;
    cfg.validate()?;
    let mut master = Rng::seed_from(cfg.seed);
    // Forked in the same order as in 3D, though no 2D layout is random yet, so
    // that adding one later does not change existing noise streams.
    let _layout_rng = master.fork();
    let noise = master.fork();
    let sources: Box<dyn Sources<2>> = Box::new(Anchors::new(layouts::room_anchors_2d()));
    let trajectory: Box<dyn Trajectory<2>> = match scenario {
        Scenario::Room2d => Box::new(Lissajous {
            center: Vector2::new(5.0, 4.0),
            amplitude_m: Vector2::new(3.0, 2.0),
            harmonic: Vector2::new(1.0, 1.0),
            phase_rad: Vector2::new(std::f64::consts::FRAC_PI_2, 0.0),
            rate_rad_per_s: ROOM_TRAJECTORY_RATE_RAD_PER_S,
        }),
        Scenario::Room2dStatic => Box::new(Stationary(Vector2::from(ROOM_BODY_2D_M))),
        other => {
            return Err(SimError::WrongDimension { name: other.name(), dimension: other.dimension(), requested: 2 });
        }
    };
    Simulation::new(cfg, sources, trajectory, noise)
}

/// All epochs of a named 3D scenario.
pub fn generate_3d(name: &str, cfg: &ScenarioConfig) -> Result<Vec<SimEpoch<3>>, SimError> {
    Ok(simulate_3d(name, cfg)?.collect())
}

/// All epochs of a named 2D scenario.
pub fn generate_2d(name: &str, cfg: &ScenarioConfig) -> Result<Vec<SimEpoch<2>>, SimError> {
    Ok(simulate_2d(name, cfg)?.collect())
}

/// A lazy run with caller-chosen fixed anchors (ids `A1`, `A2`, …) and a body at
/// rest at `body`: the building block for custom uniqueness tests. The
/// configuration's elevation mask is ignored.
pub fn simulate_static<const D: usize>(
    anchors: &[SVector<f64, D>],
    body: SVector<f64, D>,
    cfg: &ScenarioConfig,
) -> Result<Simulation<D>, SimError> {
    cfg.validate()?;
    let mut master = Rng::seed_from(cfg.seed);
    let _layout_rng = master.fork();
    let noise = master.fork();
    Simulation::new(cfg, Box::new(Anchors::new(anchors.to_vec())), Box::new(Stationary(body)), noise)
}

/// Where the sources are at a time, and which of them the body sees.
/// `Send + Sync` so that a [`Simulation`] can move to a worker thread.
trait Sources<const D: usize>: Send + Sync {
    /// Appends the sources seen from `body` at `t_s`, in a fixed order, with
    /// `range_m` set to the geometric distance |body − zᵢ|.
    fn observe(&self, t_s: f64, body: &SVector<f64, D>, out: &mut Vec<Satellite<D>>);
}

/// Fixed anchors, always in view. Velocity is known: zero.
struct Anchors<const D: usize> {
    ids: Vec<String>,
    positions: Vec<SVector<f64, D>>,
}

impl<const D: usize> Anchors<D> {
    fn new(positions: Vec<SVector<f64, D>>) -> Self {
        let ids = (1..=positions.len()).map(|i| format!("A{i}")).collect();
        Self { ids, positions }
    }
}

impl<const D: usize> Sources<D> for Anchors<D> {
    fn observe(&self, _t_s: f64, body: &SVector<f64, D>, out: &mut Vec<Satellite<D>>) {
        out.extend(
            self.ids
                .iter()
                .zip(&self.positions)
                .map(|(id, z)| Satellite::new(id.clone(), *z, Some(SVector::zeros()), (body - z).norm())),
        );
    }
}

/// The constellations seen above the elevation mask, from the local horizon
/// (ellipsoidal normal) of the body's current position.
struct Gnss {
    constellations: Vec<WalkerConstellation>,
    mask_deg: f64,
    /// Constellation time at session time 0 (s).
    start_s: f64,
}

impl Sources<3> for Gnss {
    fn observe(&self, t_s: f64, body: &Vector3<f64>, out: &mut Vec<Satellite<3>>) {
        let horizon = LocalHorizon::at(body);
        for constellation in &self.constellations {
            out.extend(
                constellation
                    .visible(&horizon, self.start_s + t_s, self.mask_deg)
                    .map(|(i, z, v)| Satellite::new(constellation.id(i), z, Some(v), (body - z).norm())),
            );
        }
    }
}

/// The body's true motion.
trait Trajectory<const D: usize>: Send + Sync {
    /// Position (m) and instantaneous velocity (m/s) at `t_s`.
    fn state(&self, t_s: f64) -> (SVector<f64, D>, SVector<f64, D>);
    /// Whether the body never moves (its epochs then carry no velocity).
    fn is_static(&self) -> bool {
        false
    }
}

struct Stationary<const D: usize>(SVector<f64, D>);

impl<const D: usize> Trajectory<D> for Stationary<D> {
    fn state(&self, _t_s: f64) -> (SVector<f64, D>, SVector<f64, D>) {
        (self.0, SVector::zeros())
    }
    fn is_static(&self) -> bool {
        true
    }
}

/// xⱼ(t) = cⱼ + aⱼ sin(mⱼ ω t + φⱼ): a closed smooth curve for integer mⱼ.
struct Lissajous<const D: usize> {
    center: SVector<f64, D>,
    amplitude_m: SVector<f64, D>,
    harmonic: SVector<f64, D>,
    phase_rad: SVector<f64, D>,
    rate_rad_per_s: f64,
}

impl<const D: usize> Trajectory<D> for Lissajous<D> {
    fn state(&self, t_s: f64) -> (SVector<f64, D>, SVector<f64, D>) {
        let mut position = self.center;
        let mut velocity = SVector::zeros();
        for j in 0..D {
            let w = self.harmonic[j] * self.rate_rad_per_s;
            let (s, c) = (w * t_s + self.phase_rad[j]).sin_cos();
            position[j] += self.amplitude_m[j] * s;
            velocity[j] = self.amplitude_m[j] * w * c;
        }
        (position, velocity)
    }
}

/// A circle in the local horizontal (east–north) plane of a site, at constant
/// speed. "On the surface" to within r²/2R ≈ 1.3 cm for r = 400 m, which no
/// observer test can tell from the ellipsoid.
struct SurfaceCircle {
    center: LocalHorizon,
    radius_m: f64,
    rate_rad_per_s: f64,
}

impl Trajectory<3> for SurfaceCircle {
    fn state(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = (self.rate_rad_per_s * t_s).sin_cos();
        let enu_m = Vector3::new(self.radius_m * c, self.radius_m * s, 0.0);
        let enu_velocity = self.radius_m * self.rate_rad_per_s * Vector3::new(-s, c, 0.0);
        (self.center.enu_to_ecef(&enu_m), self.center.ecef_to_enu().transpose() * enu_velocity)
    }
}

/// One piece of a [`Route`]: straight with a constant along-track acceleration, or a turn at
/// constant speed and rate.
#[derive(Clone, Copy, Debug)]
struct Leg {
    duration_s: f64,
    acceleration_m_per_s2: f64,
    turn_rate_rad_per_s: f64,
}

/// A car's drive in the local horizontal plane of a site: legs of straight acceleration and
/// constant-speed turns, each exact in closed form, repeated; position and velocity continuous.
struct Route {
    center: LocalHorizon,
    legs: Vec<Leg>,
    /// At the start of each leg: time, east-north position, heading (rad from east), speed.
    starts: Vec<(f64, nalgebra::Vector2<f64>, f64, f64)>,
    lap_s: f64,
    /// Position and heading at the end of a lap (the next lap starts there).
    lap_shift: (nalgebra::Vector2<f64>, f64),
}

impl Route {
    /// A street drive: from rest, accelerate at 2 m/s² to 20 m/s, cruise, turn left at
    /// 2 m/s² lateral, brake to 10 m/s, turn right hard, accelerate, cruise, brake to a stop,
    /// wait — about 2 minutes a lap, every acceleration ≤ 2 m/s².
    fn street(center: LocalHorizon) -> Self {
        let straight =
            |duration_s, acceleration_m_per_s2| Leg { duration_s, acceleration_m_per_s2, turn_rate_rad_per_s: 0.0 };
        // A turn of `angle` at speed v with lateral acceleration 2 m/s²: rate 2/v.
        let turn = |angle: f64, v: f64| {
            let rate = 2.0 / v;
            Leg {
                duration_s: angle.abs() / rate,
                acceleration_m_per_s2: 0.0,
                turn_rate_rad_per_s: rate * angle.signum(),
            }
        };
        use std::f64::consts::FRAC_PI_2;
        let legs = vec![
            straight(5.0, 0.0),
            straight(10.0, 2.0),
            straight(15.0, 0.0),
            turn(FRAC_PI_2, 20.0),
            straight(10.0, 0.0),
            straight(5.0, -2.0),
            turn(-std::f64::consts::PI, 10.0),
            straight(5.0, 2.0),
            straight(20.0, 0.0),
            turn(FRAC_PI_2, 20.0),
            straight(10.0, -2.0),
            straight(5.0, 0.0),
        ];
        let mut starts = Vec::with_capacity(legs.len());
        let (mut t, mut p, mut heading, mut speed) = (0.0, nalgebra::Vector2::zeros(), 0.0, 0.0);
        for leg in &legs {
            starts.push((t, p, heading, speed));
            let (q, h, v) = Self::advance(leg, p, heading, speed, leg.duration_s);
            (t, p, heading, speed) = (t + leg.duration_s, q, h, v);
        }
        Self { center, legs, starts, lap_s: t, lap_shift: (p, heading) }
    }

    /// Position, heading and speed `tau` seconds into `leg` from (p, heading, speed).
    fn advance(
        leg: &Leg,
        p: nalgebra::Vector2<f64>,
        heading: f64,
        speed: f64,
        tau: f64,
    ) -> (nalgebra::Vector2<f64>, f64, f64) {
        let direction = |h: f64| nalgebra::Vector2::new(h.cos(), h.sin());
        if leg.turn_rate_rad_per_s == 0.0 {
            let distance = speed * tau + 0.5 * leg.acceleration_m_per_s2 * tau * tau;
            (p + direction(heading) * distance, heading, speed + leg.acceleration_m_per_s2 * tau)
        } else {
            // Constant speed on a circle of radius v/ω.
            let w = leg.turn_rate_rad_per_s;
            let h = heading + w * tau;
            let offset = nalgebra::Vector2::new(h.sin() - heading.sin(), heading.cos() - h.cos()) * (speed / w);
            (p + offset, h, speed)
        }
    }

    /// East-north position and velocity at `t_s`.
    fn local(&self, t_s: f64) -> (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>) {
        let laps = (t_s / self.lap_s).floor();
        let tau_lap = t_s - laps * self.lap_s;
        let k = self.starts.iter().rposition(|s| s.0 <= tau_lap).unwrap_or(0);
        let (t0, p0, h0, v0) = self.starts[k];
        let (p, h, v) = Self::advance(&self.legs[k], p0, h0, v0, tau_lap - t0);
        // Each lap starts where the last ended, turned by its net heading change.
        let (mut shift, mut turn) = (nalgebra::Vector2::zeros(), 0.0);
        for _ in 0..laps as usize {
            shift += nalgebra::Rotation2::new(turn) * self.lap_shift.0;
            turn += self.lap_shift.1;
        }
        let rotation = nalgebra::Rotation2::new(turn);
        (shift + rotation * p, rotation * nalgebra::Vector2::new(h.cos(), h.sin()) * v)
    }
}

impl Trajectory<3> for Route {
    fn state(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (p, v) = self.local(t_s);
        let enu_m = Vector3::new(p.x, p.y, 0.0);
        let enu_velocity = Vector3::new(v.x, v.y, 0.0);
        (self.center.enu_to_ecef(&enu_m), self.center.ecef_to_enu().transpose() * enu_velocity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// Round-off of a range at GNSS scale (m): |x − z| ~ 2.5e7 m, so a few ulps.
    const GNSS_RANGE_TOL_M: f64 = 1e-7;

    fn noise_free(name: &str) -> ScenarioConfig {
        ScenarioConfig { range_sigma_m: 0.0, ..ScenarioConfig::default_for(name).unwrap() }
    }

    #[test]
    fn simulation_can_move_between_threads() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Simulation<3>>();
        assert_send_sync::<Simulation<2>>();
    }

    #[test]
    fn names_and_variants_agree() {
        assert_eq!(scenario_names().len(), Scenario::ALL.len());
        for (name, scenario) in scenario_names().iter().zip(Scenario::ALL) {
            assert_eq!(scenario.name(), *name);
            assert_eq!(name.parse::<Scenario>().unwrap(), scenario);
            assert_eq!(scenario.to_string(), *name);
            assert_eq!(dimension_of(name), Some(scenario.dimension()));
        }
        assert_eq!(dimension_of("room-2d"), Some(2));
        assert_eq!(dimension_of("nope"), None);
        let err = generate_3d("nope", &Scenario::RoomStatic.default_config()).unwrap_err();
        assert!(matches!(err, SimError::UnknownScenario { .. }));
        assert!(err.to_string().contains("gps-static, gps-moving"));
        let cfg = ScenarioConfig::default_for("room-2d").unwrap();
        assert!(matches!(
            generate_3d("room-2d", &cfg),
            Err(SimError::WrongDimension { dimension: 2, requested: 3, .. })
        ));
        assert!(matches!(
            generate_2d("room-static", &cfg),
            Err(SimError::WrongDimension { dimension: 3, requested: 2, .. })
        ));
    }

    #[test]
    fn invalid_configs_are_diagnosed() {
        let base = Scenario::RoomStatic.default_config();
        let check = |cfg: ScenarioConfig, field: &str| match generate_3d("room-static", &cfg) {
            Err(SimError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected InvalidConfig({field}), got {other:?}"),
        };
        check(ScenarioConfig { rate_hz: 0.0, ..base.clone() }, "rate_hz");
        check(ScenarioConfig { rate_hz: f64::NAN, ..base.clone() }, "rate_hz");
        check(ScenarioConfig { range_sigma_m: -1.0, ..base.clone() }, "range_sigma_m");
        check(ScenarioConfig { duration_s: -1.0, ..base.clone() }, "duration_s");
        check(ScenarioConfig { duration_s: 1e12, ..base.clone() }, "duration_s");
        check(ScenarioConfig { clock_bias_m: f64::INFINITY, ..base.clone() }, "clock_bias_m");
        check(ScenarioConfig { clock_drift_m_per_s: f64::NAN, ..base.clone() }, "clock_drift_m_per_s");
        check(ScenarioConfig { elevation_mask_deg: 95.0, ..base }, "elevation_mask_deg");
    }

    #[test]
    fn every_scenario_generates_well_formed_epochs() {
        for &name in scenario_names() {
            let cfg = ScenarioConfig { duration_s: 20.0, ..ScenarioConfig::default_for(name).unwrap() };
            let expected = cfg.epoch_count() as usize;
            let (count, min_sources) = match dimension_of(name).unwrap() {
                3 => summarize(&generate_3d(name, &cfg).unwrap()),
                _ => summarize(&generate_2d(name, &cfg).unwrap()),
            };
            assert_eq!(count, expected, "{name}");
            let need = if name == "minimal" { 4 } else { 5 };
            assert!(min_sources >= need, "{name}: only {min_sources} sources");
        }
    }

    /// Epoch count and fewest sources, checking time order and unique ids.
    fn summarize<const D: usize>(epochs: &[SimEpoch<D>]) -> (usize, usize) {
        let mut previous_t_s = f64::NEG_INFINITY;
        let mut min_sources = usize::MAX;
        for e in epochs {
            assert!(e.epoch.t_s > previous_t_s);
            previous_t_s = e.epoch.t_s;
            let ids: HashSet<_> = e.epoch.satellites.iter().map(|s| &s.id).collect();
            assert_eq!(ids.len(), e.epoch.satellites.len(), "duplicate ids");
            min_sources = min_sources.min(e.epoch.satellites.len());
        }
        (epochs.len(), min_sources)
    }

    #[test]
    fn same_seed_same_output_and_other_seed_other_noise() {
        for name in ["gps-moving", "room-moving", "cone"] {
            let cfg = ScenarioConfig { duration_s: 10.0, ..ScenarioConfig::default_for(name).unwrap() };
            let a = generate_3d(name, &cfg).unwrap();
            let b = generate_3d(name, &cfg).unwrap();
            // Bitwise: compare the bits, not just ==, so −0.0 vs 0.0 would show.
            let bits = |v: &[SimEpoch<3>]| -> Vec<u64> {
                v.iter().flat_map(|e| e.epoch.satellites.iter().map(|s| s.range_m.to_bits())).collect()
            };
            assert_eq!(a, b, "{name}");
            assert_eq!(bits(&a), bits(&b), "{name}");
            let c = generate_3d(name, &ScenarioConfig { seed: 2, ..cfg }).unwrap();
            assert_ne!(bits(&a), bits(&c), "{name}: seed ignored");
        }
        let cfg2 = ScenarioConfig { duration_s: 5.0, ..Scenario::Room2d.default_config() };
        assert_eq!(generate_2d("room-2d", &cfg2).unwrap(), generate_2d("room-2d", &cfg2).unwrap());
    }

    #[test]
    fn noise_free_ranges_are_exact_and_bias_drifts() {
        for name in ["gps-static", "gps-moving", "room-moving", "coplanar"] {
            let cfg = ScenarioConfig { duration_s: 30.0, clock_drift_m_per_s: 0.25, ..noise_free(name) };
            for e in generate_3d(name, &cfg).unwrap() {
                let b = cfg.clock_bias_m + 0.25 * e.epoch.t_s;
                assert_eq!(e.truth.clock_bias_m, b);
                assert_eq!(e.truth.clock_drift_m_per_s, 0.25);
                for s in &e.epoch.satellites {
                    // Exactly: σ·N = 0 adds nothing, and the same expression is used.
                    assert_eq!(s.range_m, (e.truth.position - s.position).norm() + b, "{name}");
                }
            }
        }
        for e in generate_2d("room-2d", &noise_free("room-2d")).unwrap() {
            for s in &e.epoch.satellites {
                let expected = (e.truth.position - s.position).norm() + e.truth.clock_bias_m;
                assert_eq!(s.range_m, expected);
            }
        }
    }

    #[test]
    fn noise_has_the_configured_sigma_and_shares_geometry() {
        let cfg = ScenarioConfig { duration_s: 60.0, ..Scenario::RoomStatic.default_config() };
        let noisy = generate_3d("room-static", &cfg).unwrap();
        let clean = generate_3d("room-static", &ScenarioConfig { range_sigma_m: 0.0, ..cfg.clone() }).unwrap();
        let residuals: Vec<f64> = noisy
            .iter()
            .zip(&clean)
            .flat_map(|(n, c)| {
                assert_eq!(n.truth, c.truth);
                n.epoch
                    .satellites
                    .iter()
                    .zip(&c.epoch.satellites)
                    .map(|(a, b)| {
                        assert_eq!(a.position, b.position);
                        a.range_m - b.range_m
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        let n = residuals.len() as f64; // 601 epochs × 8 anchors
        let rms = (residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        // Relative standard error of an RMS is 1/sqrt(2n) ≈ 1.1%; allow 5%.
        assert!((rms / cfg.range_sigma_m - 1.0).abs() < 0.05, "rms {rms}");
    }

    #[test]
    fn gnss_visibility_respects_the_mask_and_is_complete() {
        let constellation = WalkerConstellation::gps_like();
        for mask_deg in [10.0, 25.0] {
            let cfg = ScenarioConfig {
                duration_s: 300.0,
                rate_hz: 0.1,
                elevation_mask_deg: mask_deg,
                ..noise_free("gps-moving")
            };
            for e in generate_3d("gps-moving", &cfg).unwrap() {
                let horizon = LocalHorizon::at(&e.truth.position);
                let seen: HashSet<&str> = e.epoch.satellites.iter().map(|s| &*s.id).collect();
                for i in 0..constellation.len() {
                    let (z, v) = constellation.position_velocity_ecef(i, e.epoch.t_s);
                    let id = constellation.id(i);
                    let above = horizon.elevation_deg(&z) >= mask_deg;
                    assert_eq!(seen.contains(id.as_str()), above, "{id} at {}", e.epoch.t_s);
                    if let Some(s) = e.epoch.satellites.iter().find(|s| *s.id == *id) {
                        assert_eq!(s.position, z);
                        assert_eq!(s.velocity, Some(v));
                    }
                }
            }
        }
    }

    #[test]
    fn gnss_receiver_is_on_the_surface_at_the_site() {
        let x = generate_3d("gps-static", &noise_free("gps-static")).unwrap()[0].truth.position;
        let g = crate::geodesy::ecef_to_geodetic(&x);
        assert!((g.latitude_deg - 45.0).abs() < 1e-9 && (g.longitude_deg - 7.0).abs() < 1e-9);
        assert!((g.height_m - 200.0).abs() < 1e-6);
        for e in generate_3d("gps-moving", &noise_free("gps-moving")).unwrap() {
            let h = crate::geodesy::ecef_to_geodetic(&e.truth.position).height_m;
            // The circle lies in the tangent plane: ≤ r²/2R ≈ 1.3 cm above the site height.
            assert!((h - 200.0).abs() < 0.02, "{h}");
            assert!((e.truth.velocity.norm() - GNSS_DRIVE_SPEED_M_PER_S).abs() < 1e-9);
        }
    }

    #[test]
    fn satellites_rise_and_set_in_gps_rising_setting() {
        let epochs = generate_3d("gps-rising-setting", &noise_free("gps-rising-setting")).unwrap();
        assert_eq!(epochs.len(), 361);
        let (mut rises, mut sets) = (0, 0);
        for pair in epochs.windows(2) {
            let before: HashSet<&str> = pair[0].epoch.satellites.iter().map(|s| &*s.id).collect();
            let after: HashSet<&str> = pair[1].epoch.satellites.iter().map(|s| &*s.id).collect();
            rises += after.difference(&before).count();
            sets += before.difference(&after).count();
        }
        assert!(rises >= 1 && sets >= 1, "rises {rises}, sets {sets}");
        // Enough for the static uniqueness condition (l ≥ n + 2) throughout.
        assert!(epochs.iter().all(|e| e.epoch.satellites.len() >= 5));
    }

    #[test]
    fn epoch_velocity_is_the_mean_velocity_over_the_interval() {
        for name in ["gps-moving", "room-moving"] {
            let epochs = generate_3d(name, &noise_free(name)).unwrap();
            check_mean_velocity(&epochs, name);
        }
        check_mean_velocity(&generate_2d("room-2d", &noise_free("room-2d")).unwrap(), "room-2d");
        for name in ["gps-static", "room-static", "cone"] {
            for e in generate_3d(name, &noise_free(name)).unwrap().iter().take(5) {
                assert_eq!(e.epoch.velocity, None, "{name}");
                assert_eq!(e.truth.velocity, Vector3::zeros());
            }
        }
    }

    fn check_mean_velocity<const D: usize>(epochs: &[SimEpoch<D>], name: &str) {
        assert_eq!(epochs[0].epoch.velocity, Some(epochs[0].truth.velocity), "{name}");
        for pair in epochs.windows(2) {
            let dt_s = pair[1].epoch.t_s - pair[0].epoch.t_s;
            let mean = (pair[1].truth.position - pair[0].truth.position) / dt_s;
            assert_eq!(pair[1].epoch.velocity, Some(mean), "{name}");
            // And it differs from the instantaneous velocity only by the
            // curvature of the path over dt (|a| dt / 2 at most).
            let v = pair[1].epoch.velocity.unwrap();
            assert!((v - pair[1].truth.velocity).norm() < 1.0, "{name}");
        }
    }

    #[test]
    fn room_moving_curve_is_inside_the_room_and_not_planar() {
        let epochs = generate_3d("room-moving", &noise_free("room-moving")).unwrap();
        let mean = epochs.iter().map(|e| e.truth.position).sum::<Vector3<f64>>() / epochs.len() as f64;
        let mut scatter = nalgebra::Matrix3::zeros();
        for e in &epochs {
            for k in 0..3 {
                assert!((0.0..=layouts::ROOM_3D_SIZE_M[k]).contains(&e.truth.position[k]));
            }
            let d = e.truth.position - mean;
            scatter += d * d.transpose();
        }
        let eig = nalgebra::SymmetricEigen::new(scatter / epochs.len() as f64);
        // Smallest spread direction still has ~0.35 m RMS (z amplitude 0.5 m / √2).
        assert!(eig.eigenvalues.min().sqrt() > 0.2, "{}", eig.eigenvalues);
    }

    #[test]
    fn degenerate_scenarios_keep_their_defining_property() {
        let body = Vector3::from(ROOM_BODY_3D_M);
        let first = |name: &str| generate_3d(name, &noise_free(name)).unwrap().remove(0);
        let ranges_minus_bias = |e: &SimEpoch<3>| -> Vec<f64> {
            e.epoch.satellites.iter().map(|s| s.range_m - e.truth.clock_bias_m).collect()
        };

        let e = first("equal-distance");
        assert_eq!(e.truth.position, body);
        for d in ranges_minus_bias(&e) {
            assert!((d - 6.0).abs() < 1e-12);
        }

        let e = first("cone");
        let mu = Vector3::new(0.2, -0.1, 1.0).normalize();
        for s in &e.epoch.satellites {
            let d = s.position - body;
            assert!(((d.dot(&mu) / d.norm()).acos().to_degrees() - 50.0).abs() < 1e-10);
        }

        let e = first("coplanar");
        for s in &e.epoch.satellites {
            assert!((s.position.z - 2.9).abs() < 1e-12);
        }

        let e = first("minimal");
        assert_eq!(e.epoch.satellites.len(), 4);
    }

    #[test]
    fn custom_static_run_and_gnss_scale_rounding() {
        let anchors = layouts::room_anchors_2d();
        let cfg = ScenarioConfig { range_sigma_m: 0.0, duration_s: 1.0, ..Scenario::Room2d.default_config() };
        let body = Vector2::new(2.0, 3.0);
        let run = simulate_static(&anchors, body, &cfg).unwrap();
        assert_eq!(run.len(), 11);
        for e in run {
            assert_eq!(e.epoch.satellites.len(), 6);
            assert_eq!(&*e.epoch.satellites[0].id, "A1");
            assert_eq!(e.epoch.velocity, None);
        }
        // At GNSS scale the geometric range recomputed by a caller agrees to round-off.
        for e in generate_3d("gps-static", &noise_free("gps-static")).unwrap().iter().take(3) {
            for s in &e.epoch.satellites {
                let r = (e.truth.position - s.position).norm() + e.truth.clock_bias_m;
                assert!((s.range_m - r).abs() < GNSS_RANGE_TOL_M);
            }
        }
    }
}
