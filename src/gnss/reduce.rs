//! From RINEX observations and broadcast ephemerides to the geometric model the observer
//! consumes: per epoch, each satellite's Earth-fixed position at transmit time rotated into
//! the frame of the receive time, and a pseudorange from which everything but the receiver
//! clock has been removed, so that `range_i = |x − position_i| + b` (fixtures/real/README.md).
//!
//! Per satellite (IS-GPS-200 §20.3.3.3.3.1, §20.3.3.4.3, §20.3.3.5.2.5):
//! 1. transmit time `t_tx = t_rx − P/c − Δt_sv(t_tx)` (receiver-clock time minus the
//!    pseudorange's flight time gives satellite time; the clock polynomial gives GPS time);
//! 2. the ephemeris of the satellite with t_oe nearest `t_tx`, healthy, within
//!    [`MAX_EPHEMERIS_AGE_S`] (Galileo: I/NAV preferred for E1 users);
//! 3. position and clock Δt_sv (with the relativistic term) at `t_tx` ([`super::ephemeris`]);
//! 4. rotation by Ω̇_e τ, τ = |position − x₀| / c, into the Earth-fixed frame of the
//!    receive time ([`rotate_for_flight_time`]);
//! 5. `range = P − c·T_GD + c·Δt_sv − I − T`: single-frequency group delay, Klobuchar
//!    ionosphere `I` (scaled by (f_L1/f)² off L1), Saastamoinen troposphere `T`, both at
//!    the approximate receiver position x₀, which also decides the elevation mask.
//!
//! The approximate position x₀ ([`CorrectionPosition`]): by default a snapshot weighted
//! least-squares solution of the same epoch, iterated with the corrections re-evaluated at
//! each iterate (RTKLIB's `pntpos` with its default error model), seeded by the previous
//! epoch's solution or the header's `APPROX POSITION XYZ`. That is how the fixtures'
//! `epochs.jsonl` were reduced: this module reproduces them to ~1e-7 m. With
//! [`CorrectionPosition::Header`] the header position is used as is (≤ 6 mm different on the
//! fixtures; wrong for a moving receiver).

use nalgebra::{Matrix4, Vector3, Vector4};

use super::atmosphere::{Site, Troposphere, klobuchar_delay_m};
use super::ephemeris::{
    SPEED_OF_LIGHT_M_PER_S, SatelliteState, clock_polynomial_s, position_velocity_and_clock, rotate_for_flight_time,
};
use super::nav::{Ephemeris, GalileoClock, Navigation};
use super::obs::{ObsEpoch, Observations};
use super::system::{SatId, System};
use super::time::GpsTime;
use crate::geodesy::{DEFAULT_ELEVATION_MASK_DEG, ecef_to_geodetic, enu_rotation};
use crate::observer;
use crate::persist::{persist_enum, persist_struct};

/// An ephemeris is used up to this far from its t_oe (s): the 4-hour curve-fit interval of
/// IS-GPS-200 §20.3.4.4 is centred on t_oe, and a daily file starts with ephemerides whose
/// t_oe is 2 h after its first epoch; 4 h leaves margin for late uploads.
pub const MAX_EPHEMERIS_AGE_S: f64 = 4.0 * 3600.0;
/// Snapshot iterations stop when the update is below this (m), as RTKLIB's `estpos`.
const SNAPSHOT_CONVERGED_M: f64 = 1e-4;
/// At most this many snapshot iterations (from the Earth's centre it takes ~6).
const SNAPSHOT_MAX_ITERATIONS: usize = 20;
/// The snapshot's fault gate: weighted post-fit χ² per degree of freedom above this is a fault.
/// RTKLIB's error model is conservative (its weighted χ²/dof on the fixtures is ≲ 0.3); 10
/// leaves real multipath alone and catches a 30 m blunder on an overhead satellite.
const SNAPSHOT_CHI2_PER_DOF: f64 = 10.0;
/// Satellites the snapshot's fault exclusion may leave out of one epoch.
const SNAPSHOT_MAX_EXCLUSIONS: usize = 3;
/// Below this height (m) an iterate is not near the Earth's surface: elevations, the mask and
/// the delay models are not applied (the first iterations of a solve from the centre).
const NEAR_SURFACE_MIN_HEIGHT_M: f64 = -1.0e5;
/// BeiDou B1I and GPS L1 carrier frequencies (Hz): Klobuchar's delay is for L1.
const F_L1_HZ: f64 = 1_575.42e6;
const F_B1I_HZ: f64 = 1_561.098e6;

/// Where the delays and the elevation mask are evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CorrectionPosition {
    /// The epoch's own snapshot least-squares solution (falls back to the previous epoch's or
    /// the header's position when the epoch has fewer than 4 usable satellites).
    Snapshot,
    /// The header's `APPROX POSITION XYZ` when present (else as `Snapshot`).
    Header,
}

/// What to reduce and how.
#[derive(Clone, Debug, PartialEq)]
pub struct ReductionOptions {
    /// Satellites below this elevation (degrees) are dropped.
    pub elevation_mask_deg: f64,
    /// Systems to use. Each system's signals reach the receiver with its own hardware delay
    /// and the system's own time offset: a session's `clock_groups` (`auto` or `by_system`)
    /// gives each system its own clock; the correction snapshot here keeps one clock and
    /// leaves the inter-system biases in its residuals (metres: enough to place the delays).
    pub systems: Vec<System>,
    /// Where the delays and the mask are evaluated.
    pub correction_position: CorrectionPosition,
}

impl ReductionOptions {
    /// GPS only, 10° mask, corrections at the snapshot solution: how the fixtures were reduced.
    pub fn gps() -> Self {
        Self {
            elevation_mask_deg: DEFAULT_ELEVATION_MASK_DEG,
            systems: vec![System::Gps],
            correction_position: CorrectionPosition::Snapshot,
        }
    }
}

/// Why an observed satellite is not in a reduced epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Exclusion {
    /// No ephemeris within [`MAX_EPHEMERIS_AGE_S`] of the transmit time.
    NoEphemeris,
    /// Only ephemerides flagged unhealthy.
    Unhealthy,
    /// Below the elevation mask.
    BelowMask {
        /// Elevation (degrees).
        elevation_deg: f64,
    },
}

/// The snapshot least-squares solution of one epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    /// Position (ECEF m).
    pub position_m: Vector3<f64>,
    /// Receiver clock bias (m).
    pub clock_bias_m: f64,
    /// Satellites used.
    pub satellites: usize,
    /// Iterations taken.
    pub iterations: usize,
    /// Weighted post-fit χ² of the satellites used (the residuals of the last iterate, a
    /// correction of less than [`SNAPSHOT_CONVERGED_M`] away from the solution).
    pub chi2: f64,
}

/// Where an epoch's corrections were evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PositionSource {
    /// The epoch's own snapshot solution.
    Snapshot,
    /// The previous epoch's solution (this one had too few satellites).
    PreviousEpoch,
    /// The header's `APPROX POSITION XYZ`.
    Header,
}

/// A satellite of a reduced epoch, with what was removed from its pseudorange.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteDetail {
    /// Satellite.
    pub sat: SatId,
    /// Elevation (degrees) at the correction position.
    pub elevation_deg: f64,
    /// Azimuth (degrees from north, clockwise).
    pub azimuth_deg: f64,
    /// Satellite clock c·Δt_sv added (m), relativistic term included.
    pub satellite_clock_m: f64,
    /// Group delay c·T_GD subtracted (m).
    pub group_delay_m: f64,
    /// Ionospheric delay subtracted (m).
    pub ionosphere_m: f64,
    /// Tropospheric delay subtracted (m).
    pub troposphere_m: f64,
    /// Line of the ephemeris record used in the navigation file.
    pub ephemeris_line: usize,
}

/// One reduced epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct ReducedEpoch {
    /// Receive time (receiver clock), GPS time.
    pub time: GpsTime,
    /// The observer's input: `t_s` is `time` in GPS seconds since 1980-01-06.
    pub epoch: observer::Epoch<3>,
    /// Per satellite of `epoch`, in the same order.
    pub details: Vec<SatelliteDetail>,
    /// Where the delays and the mask were evaluated (ECEF m).
    pub correction_position_m: Vector3<f64>,
    /// Which position that is.
    pub position_source: PositionSource,
    /// The snapshot solution, when it was computed and converged.
    pub snapshot: Option<Snapshot>,
    /// Observed satellites of the selected systems left out, and why.
    pub excluded: Vec<(SatId, Exclusion)>,
    /// Line of the epoch record in the observation file.
    pub line: usize,
}

/// An epoch that could not be reduced.
#[derive(Clone, Debug, PartialEq)]
pub struct DroppedEpoch {
    /// Receive time.
    pub time: GpsTime,
    /// Line of the epoch record.
    pub line: usize,
    /// Why.
    pub reason: String,
}

/// The result of reducing a file.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Reduction {
    /// Reduced epochs, in time order.
    pub epochs: Vec<ReducedEpoch>,
    /// Epochs that could not be reduced (no position to evaluate corrections at).
    pub dropped: Vec<DroppedEpoch>,
    /// File-level remarks (e.g. no Klobuchar coefficients: no ionosphere removed).
    pub warnings: Vec<String>,
}

/// A satellite with what does not depend on the receiver position.
struct Candidate<'a> {
    sat: SatId,
    eph: &'a Ephemeris,
    /// Position at transmit time, Earth-fixed frame of the transmit time.
    position_tx: Vector3<f64>,
    /// Velocity in that frame (m/s), by a central difference of the orbit over ±0.5 s.
    velocity_tx: Vector3<f64>,
    /// The Doppler's pseudorange rate with the satellite clock's rate put back (m/s), when the
    /// epoch has the Doppler of the signal: `−λ·D + c·ḋt_sv` ([`pseudorange_rate_m_per_s`]).
    range_rate_m_per_s: Option<f64>,
    /// P − c·T_GD + c·Δt_sv (m).
    range_without_delays_m: f64,
    satellite_clock_m: f64,
    group_delay_m: f64,
    /// Klobuchar delay scale (f_L1/f)².
    iono_scale: f64,
}

/// A candidate seen from a receiver position.
struct Seen {
    position: Vector3<f64>,
    elevation_rad: f64,
    azimuth_rad: f64,
    ionosphere_m: f64,
    troposphere_m: f64,
}

/// The geometry of a receiver position: its site and ENU rotation, when near the surface.
struct Receiver {
    position: Vector3<f64>,
    local: Option<Local>,
}

/// A receiver near the surface: where the delay models evaluate it.
struct Local {
    site: Site,
    /// ECEF → east/north/up.
    enu: nalgebra::Matrix3<f64>,
    /// The site's zenith delays (Saastamoinen), once for all its satellites.
    troposphere: Option<Troposphere>,
}

impl Receiver {
    fn at(position: Vector3<f64>) -> Self {
        let g = ecef_to_geodetic(&position);
        let local = (g.height_m > NEAR_SURFACE_MIN_HEIGHT_M && g.height_m.is_finite()).then(|| {
            let site = Site {
                latitude_rad: g.latitude_deg.to_radians(),
                longitude_rad: g.longitude_deg.to_radians(),
                height_m: g.height_m,
            };
            Local { site, enu: enu_rotation(&g), troposphere: Troposphere::at(&site) }
        });
        Self { position, local }
    }
}

/// Selects ephemerides and reduces epochs one at a time (it keeps the previous solution).
pub struct Reducer<'a> {
    nav: &'a Navigation,
    options: ReductionOptions,
    header_position: Option<Vector3<f64>>,
    previous: Option<Vector3<f64>>,
}

impl<'a> Reducer<'a> {
    /// A reducer over `nav`; `header_position` is the observation file's `APPROX POSITION XYZ`.
    pub fn new(nav: &'a Navigation, header_position: Option<[f64; 3]>, options: ReductionOptions) -> Self {
        let header_position = header_position.map(|p| Vector3::new(p[0], p[1], p[2]));
        Self { nav, options, header_position, previous: None }
    }

    /// Carry on from an earlier reducer's last solution ([`Self::previous`]): a long-lived owner
    /// whose navigation data change (a session taking new ephemerides at any time) keeps that
    /// solution and builds a reducer over its current `Navigation` for each epoch — the result
    /// is the same as one reducer over the whole run.
    pub fn resume(mut self, previous: Option<Vector3<f64>>) -> Self {
        self.previous = previous;
        self
    }

    /// The last epoch's snapshot solution: where the next epoch's solution starts, and where its
    /// corrections are evaluated if it has none of its own.
    pub fn previous(&self) -> Option<Vector3<f64>> {
        self.previous
    }

    /// The ephemeris for `sat` at (approximate) transmit time `t` (IS-GPS-200 §20.3.4.4:
    /// nearest t_oe; healthy; Galileo I/NAV before F/NAV).
    fn select(&self, sat: SatId, t: GpsTime) -> Result<&'a Ephemeris, Exclusion> {
        let mut best: Option<(u8, f64, &'a Ephemeris)> = None;
        let mut unhealthy = false;
        for eph in self.nav.of(sat) {
            let age = t.seconds_since(eph.toe).abs();
            if age > MAX_EPHEMERIS_AGE_S {
                continue;
            }
            if !eph.healthy() {
                unhealthy = true;
                continue;
            }
            let rank = u8::from(eph.galileo_clock == Some(GalileoClock::E1E5a));
            if best.is_none_or(|(r, a, _)| (rank, age) < (r, a)) {
                best = Some((rank, age, eph));
            }
        }
        best.map(|(_, _, e)| e).ok_or(if unhealthy { Exclusion::Unhealthy } else { Exclusion::NoEphemeris })
    }

    fn candidates(&self, epoch: &ObsEpoch, excluded: &mut Vec<(SatId, Exclusion)>) -> Vec<Candidate<'a>> {
        let mut out = Vec::with_capacity(epoch.pseudoranges.len());
        for p in &epoch.pseudoranges {
            if !self.options.systems.contains(&p.sat.system) {
                continue;
            }
            // Satellite time of transmission, then GPS time through the clock polynomial.
            let t_sv = epoch.time.plus_seconds(-p.range_m / SPEED_OF_LIGHT_M_PER_S);
            let eph = match self.select(p.sat, t_sv) {
                Ok(e) => e,
                Err(why) => {
                    excluded.push((p.sat, why));
                    continue;
                }
            };
            let t_tx = t_sv.plus_seconds(-clock_polynomial_s(eph, t_sv));
            let SatelliteState { position: position_tx, velocity: velocity_tx, clock_s, clock_drift_s_per_s } =
                position_velocity_and_clock(eph, t_tx);
            let satellite_clock_m = SPEED_OF_LIGHT_M_PER_S * clock_s;
            let group_delay_m = SPEED_OF_LIGHT_M_PER_S * eph.group_delay_s;
            let carrier_hz = carrier_hz(p.sat.system);
            let iono_scale = (F_L1_HZ / carrier_hz).powi(2);
            let range_rate_m_per_s = p
                .doppler_hz
                .and_then(|doppler_hz| pseudorange_rate_m_per_s(doppler_hz, carrier_hz, clock_drift_s_per_s));
            out.push(Candidate {
                sat: p.sat,
                eph,
                position_tx,
                velocity_tx,
                range_rate_m_per_s,
                range_without_delays_m: p.range_m - group_delay_m + satellite_clock_m,
                satellite_clock_m,
                group_delay_m,
                iono_scale,
            });
        }
        out
    }

    fn see(&self, c: &Candidate<'_>, receiver: &Receiver, tow_s: f64) -> Seen {
        let tau_s = (c.position_tx - receiver.position).norm() / SPEED_OF_LIGHT_M_PER_S;
        let position = rotate_for_flight_time(&c.position_tx, tau_s);
        let Some(Local { site, enu: rotation, troposphere }) = &receiver.local else {
            return Seen {
                position,
                elevation_rad: std::f64::consts::FRAC_PI_2,
                azimuth_rad: 0.0,
                ionosphere_m: 0.0,
                troposphere_m: 0.0,
            };
        };
        let enu = rotation * (position - receiver.position);
        let elevation_rad = enu.z.atan2(enu.x.hypot(enu.y));
        let azimuth_rad = enu.x.atan2(enu.y).rem_euclid(std::f64::consts::TAU);
        let ionosphere_m = self
            .nav
            .klobuchar
            .as_ref()
            .map_or(0.0, |k| c.iono_scale * klobuchar_delay_m(k, tow_s, site, azimuth_rad, elevation_rad));
        Seen {
            position,
            elevation_rad,
            azimuth_rad,
            ionosphere_m,
            troposphere_m: troposphere.map_or(0.0, |t| t.delay_m(elevation_rad)),
        }
    }

    /// The snapshot solution with fault exclusion: when the weighted post-fit χ² fails its
    /// gate ([`SNAPSHOT_CHI2_PER_DOF`] per degree of freedom), the satellite with the largest
    /// weighted residual is left out and the epoch solved again, up to
    /// [`SNAPSHOT_MAX_EXCLUSIONS`] satellites and never below 5 — so one wild range can move
    /// neither the position the delays are evaluated at nor the mask. Every satellite is still
    /// reduced (the estimator decides for itself); only the correction position is protected.
    fn protected_snapshot(&self, candidates: &[Candidate<'_>], start: Vector3<f64>, tow_s: f64) -> Option<Snapshot> {
        let mut used = vec![true; candidates.len()];
        let mut best = None;
        for _ in 0..=SNAPSHOT_MAX_EXCLUSIONS {
            let (snapshot, worst) = self.snapshot(candidates, &used, start, tow_s)?;
            let dof = snapshot.satellites.saturating_sub(4);
            let passes = dof == 0 || snapshot.chi2 <= SNAPSHOT_CHI2_PER_DOF * dof as f64;
            best = Some(snapshot);
            if passes || snapshot.satellites <= 5 {
                break;
            }
            match worst {
                Some(i) => used[i] = false,
                None => break,
            }
        }
        best
    }

    /// The snapshot weighted least-squares solution (RTKLIB `estpos`) with the candidates where
    /// `used` is true: Gauss–Newton on `(x, b)`, every delay and the mask re-evaluated at each
    /// iterate, weights from RTKLIB's default error model ([`pseudorange_variance_m2`]); and the
    /// candidate with the largest weighted post-fit residual.
    fn snapshot(
        &self,
        candidates: &[Candidate<'_>],
        used_candidates: &[bool],
        start: Vector3<f64>,
        tow_s: f64,
    ) -> Option<(Snapshot, Option<usize>)> {
        let mask_rad = self.options.elevation_mask_deg.to_radians();
        let mut x = start;
        let mut b = 0.0;
        for iteration in 1..=SNAPSHOT_MAX_ITERATIONS {
            let receiver = Receiver::at(x);
            let mut normal = Matrix4::<f64>::zeros();
            let mut rhs = Vector4::<f64>::zeros();
            let mut used = 0;
            let (mut chi2, mut worst, mut worst_score) = (0.0, None, 0.0);
            for (i, c) in candidates.iter().enumerate().filter(|(i, _)| used_candidates[*i]) {
                let seen = self.see(c, &receiver, tow_s);
                if receiver.local.is_some() && seen.elevation_rad < mask_rad {
                    continue;
                }
                let offset = x - seen.position;
                let rho = offset.norm();
                if rho.is_nan() || rho <= 0.0 {
                    continue;
                }
                let residual = c.range_without_delays_m - seen.ionosphere_m - seen.troposphere_m - (rho + b);
                let row = Vector4::new(offset.x / rho, offset.y / rho, offset.z / rho, 1.0);
                let weight = 1.0 / pseudorange_variance_m2(c.eph, seen.elevation_rad, seen.ionosphere_m);
                normal += row * row.transpose() * weight;
                rhs += row * (weight * residual);
                used += 1;
                // At the converged iterate these are the post-fit residuals.
                let score = weight * residual * residual;
                chi2 += score;
                if score > worst_score {
                    (worst, worst_score) = (Some(i), score);
                }
            }
            if used < 4 {
                return None;
            }
            let dx = normal.cholesky()?.solve(&rhs);
            if !dx.iter().all(|v| v.is_finite()) {
                return None;
            }
            x += dx.fixed_rows::<3>(0);
            b += dx[3];
            if dx.norm() < SNAPSHOT_CONVERGED_M {
                let snapshot =
                    Snapshot { position_m: x, clock_bias_m: b, satellites: used, iterations: iteration, chi2 };
                return Some((snapshot, worst));
            }
        }
        None
    }

    /// Reduce one epoch.
    pub fn reduce(&mut self, epoch: &ObsEpoch) -> Result<ReducedEpoch, DroppedEpoch> {
        let mut excluded = Vec::new();
        let candidates = self.candidates(epoch, &mut excluded);
        let tow_s = epoch.time.tow();
        let use_header = self.options.correction_position == CorrectionPosition::Header;
        let (position, source, snapshot) = match (use_header, self.header_position) {
            (true, Some(h)) => (h, PositionSource::Header, None),
            _ => {
                let start = self.previous.or(self.header_position).unwrap_or_else(Vector3::zeros);
                match self.protected_snapshot(&candidates, start, tow_s) {
                    Some(s) => (s.position_m, PositionSource::Snapshot, Some(s)),
                    None => match (self.previous, self.header_position) {
                        (Some(p), _) => (p, PositionSource::PreviousEpoch, None),
                        (None, Some(h)) => (h, PositionSource::Header, None),
                        (None, None) => {
                            return Err(DroppedEpoch {
                                time: epoch.time,
                                line: epoch.line,
                                reason: format!(
                                    "no snapshot solution ({} usable satellites) and no approximate position to evaluate corrections at",
                                    candidates.len()
                                ),
                            });
                        }
                    },
                }
            }
        };
        if snapshot.is_some() {
            self.previous = Some(position);
        }
        let receiver = Receiver::at(position);
        let mask_deg = self.options.elevation_mask_deg;
        let mut satellites = Vec::with_capacity(candidates.len());
        let mut details = Vec::with_capacity(candidates.len());
        for c in &candidates {
            let seen = self.see(c, &receiver, tow_s);
            let elevation_deg = seen.elevation_rad.to_degrees();
            if elevation_deg < mask_deg {
                excluded.push((c.sat, Exclusion::BelowMask { elevation_deg }));
                continue;
            }
            let tau_s = (c.position_tx - receiver.position).norm() / SPEED_OF_LIGHT_M_PER_S;
            let mut satellite = observer::Satellite::new(
                c.sat.to_string(),
                seen.position,
                Some(rotate_for_flight_time(&c.velocity_tx, tau_s)),
                c.range_without_delays_m - seen.ionosphere_m - seen.troposphere_m,
            );
            satellite.range_sigma_m = Some(range_sigma_m(c.eph, seen.elevation_rad, seen.ionosphere_m));
            if let Some(rate) = c.range_rate_m_per_s {
                satellite.range_rate_m_per_s = Some(rate);
                satellite.range_rate_sigma_m_per_s = Some(range_rate_sigma_m_per_s(seen.elevation_rad));
            }
            satellites.push(satellite);
            details.push(SatelliteDetail {
                sat: c.sat,
                elevation_deg,
                azimuth_deg: seen.azimuth_rad.to_degrees(),
                satellite_clock_m: c.satellite_clock_m,
                group_delay_m: c.group_delay_m,
                ionosphere_m: seen.ionosphere_m,
                troposphere_m: seen.troposphere_m,
                ephemeris_line: c.eph.line,
            });
        }
        Ok(ReducedEpoch {
            time: epoch.time,
            epoch: observer::Epoch { t_s: epoch.time.seconds(), velocity: None, satellites },
            details,
            correction_position_m: position,
            position_source: source,
            snapshot,
            excluded,
            line: epoch.line,
        })
    }
}

/// The carrier frequency of the signal whose code and Doppler are read for `system` (Hz):
/// GPS L1 C/A and Galileo E1 at 1575.42 MHz, BeiDou B1I at 1561.098 MHz
/// ([`super::obs::code_preference`]).
pub fn carrier_hz(system: System) -> f64 {
    match system {
        System::Gps | System::Galileo => F_L1_HZ,
        System::BeiDou => F_B1I_HZ,
    }
}

/// A Doppler observation as the pseudorange rate the estimator takes (m/s): `−λ·D`
/// (RINEX 3.05 §5.9: the Doppler is positive for an approaching satellite, so the range
/// shrinks), plus the satellite clock's rate `c·ḋt_sv` — the corrected range has the satellite
/// clock put back (`P + c·dt_sv`), so its rate has it too. `satellite_clock_drift_s_per_s` is
/// that clock's rate (the derivative of the broadcast polynomial with its relativistic term,
/// `ephemeris::position_velocity_and_clock`). The receiver clock's drift stays in: the
/// estimator solves for it. `None` for a Doppler that is not finite or faster than any
/// satellite could make it.
pub fn pseudorange_rate_m_per_s(doppler_hz: f64, carrier_hz: f64, satellite_clock_drift_s_per_s: f64) -> Option<f64> {
    let rate =
        -doppler_hz * SPEED_OF_LIGHT_M_PER_S / carrier_hz + SPEED_OF_LIGHT_M_PER_S * satellite_clock_drift_s_per_s;
    (rate.is_finite() && rate.abs() < MAX_PSEUDORANGE_RATE_M_PER_S).then_some(rate)
}

/// Pseudorange rates beyond this (m/s) are not a satellite's: a GNSS satellite's line-of-sight
/// speed stays below ~1 km/s for a ground receiver; an aircraft, a receiver clock drift of
/// 100 ppm (30 km/s) … a generous bound that still throws out garbage Doppler fields.
const MAX_PSEUDORANGE_RATE_M_PER_S: f64 = 1.0e5;

/// The σ a reduced pseudorange rate carries (m/s): `√(0.05² + (0.02/sin el)²)`. On the two
/// fixture stations with Doppler the post-fit residuals of the static receiver scatter by
/// 0.005–0.015 m/s (NYA1, D1C: about 0.004/sin el) and by 0.045–0.06 m/s (CIBG: GPS D1C,
/// Galileo D1X, BeiDou D2I); the model covers the noisier one (docs/refinement.md).
pub fn range_rate_sigma_m_per_s(elevation_rad: f64) -> f64 {
    let sin = elevation_rad.sin().max(0.05);
    RANGE_RATE_SIGMA_FLOOR_M_PER_S.hypot(RANGE_RATE_SIGMA_ZENITH_M_PER_S / sin)
}

/// The pseudorange rate's σ floor and its elevation term at the zenith (m/s): see
/// [`range_rate_sigma_m_per_s`].
const RANGE_RATE_SIGMA_FLOOR_M_PER_S: f64 = 0.05;
const RANGE_RATE_SIGMA_ZENITH_M_PER_S: f64 = 0.02;

/// The σ a reduced pseudorange carries to the estimator (m):
/// `√(1.8² + (0.3/sin el)² + (0.3·URA)²)` — a floor for what the broadcast models leave
/// (orbit, clock, ionosphere and troposphere model errors: 1.8 m), code noise and multipath
/// growing as 1/sin(el) (0.3 m at the zenith), and a third of the ephemeris URA/SISA (a
/// conservative broadcast bound). Calibrated on the two fixture stations: RTKLIB's own model
/// ([`pseudorange_variance_m2`], σ ≈ 2.5–4 m) and elevation terms of 0.5–1 m at the zenith both
/// made their last-half-hour RMS worse (NYA1 1.10 → 1.19–1.23 m, 0759 1.42 → 1.59–1.76 m), this
/// one leaves them within ±4% of uniform weights while telling low satellites apart.
pub fn range_sigma_m(eph: &Ephemeris, elevation_rad: f64, _ionosphere_m: f64) -> f64 {
    const FLOOR_M: f64 = 1.8;
    const ZENITH_NOISE_M: f64 = 0.3;
    const URA_FRACTION: f64 = 0.3;
    let sin_el = elevation_rad.sin().max(0.05);
    let ura = eph.accuracy_m.clamp(0.0, 6144.0);
    (FLOOR_M * FLOOR_M + (ZENITH_NOISE_M / sin_el).powi(2) + (URA_FRACTION * ura).powi(2)).sqrt()
}

/// RTKLIB's default pseudorange error model (m²), used to weight the snapshot solution:
/// `100² (0.003² + 0.003²/sin el)` (code/phase error ratio 100, a = b = 3 mm), the
/// ephemeris accuracy (URA rounded up to the IS-GPS-200 §20.3.3.3.1.3 table), a 0.3 m code
/// bias, half the Klobuchar delay and 0.3 m/(sin el + 0.1) of troposphere.
pub fn pseudorange_variance_m2(eph: &Ephemeris, elevation_rad: f64, ionosphere_m: f64) -> f64 {
    const URA_M: [f64; 15] =
        [2.4, 3.4, 4.85, 6.85, 9.65, 13.65, 24.0, 48.0, 96.0, 192.0, 384.0, 768.0, 1536.0, 3072.0, 6144.0];
    let sin_el = elevation_rad.sin().max(1e-3);
    let measurement = 100.0f64.powi(2) * (0.003f64.powi(2) + 0.003f64.powi(2) / sin_el);
    let ura = match eph.sat.system {
        System::Gps => URA_M.iter().copied().find(|u| *u >= eph.accuracy_m).unwrap_or(6144.0),
        _ => eph.accuracy_m.clamp(0.1, 6144.0),
    };
    measurement + ura * ura + 0.3f64.powi(2) + (0.5 * ionosphere_m).powi(2) + (0.3 / (sin_el + 0.1)).powi(2)
}

/// Reduce every epoch of an observation file.
pub fn reduce(obs: &Observations, nav: &Navigation, options: &ReductionOptions) -> Reduction {
    let mut reduction = Reduction::default();
    if nav.klobuchar.is_none() {
        reduction
            .warnings
            .push("the navigation file has no Klobuchar coefficients: no ionospheric delay removed".to_string());
    }
    let mut reducer = Reducer::new(nav, obs.approx_position_m, options.clone());
    for epoch in &obs.epochs {
        match reducer.reduce(epoch) {
            Ok(r) => reduction.epochs.push(r),
            Err(d) => reduction.dropped.push(d),
        }
    }
    reduction
}

// Snapshots (`crate::persist`).
persist_enum!([] CorrectionPosition { 0 => Snapshot, 1 => Header });
persist_struct!([] ReductionOptions { elevation_mask_deg, systems, correction_position });
