//! The parts of a fix every model shares, and the session's output settings they depend on:
//! the conditioning diagnostics of `P`, the frame (and the `frame: auto` decision), the
//! Earth-frame outputs (geodetic coordinates, the EGM96 geoid, the error to
//! `output.reference_position`, the local frame of HDOP/VDOP), the pseudorange geometry's DOPs
//! and uniqueness report, and the NMEA sentences. The models ([`super::clock_bias`],
//! [`super::position`]) assemble their fixes from these.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::geodesy;
use crate::observability::conditioning::Conditioning;
use crate::observability::excitation::ExcitationReport;
use crate::observability::{self, UniquenessReport, UniquenessTolerance};
use crate::persist::{persist_enum, persist_struct};
use crate::wire::{self, FieldError, Frame, SessionConfig};

/// Sources farther than this from the origin mark an Earth-fixed GNSS frame (`frame: auto`).
pub const AUTO_ECEF_MIN_SOURCE_RADIUS_M: f64 = 1.0e7;

/// Radius below which an ECEF reference point is refused: it would lie deep inside the Earth
/// (the lowest surface is ~6351 km from the centre), which is what latitude/longitude/height
/// or kilometres given as ECEF metres look like.
const MIN_REFERENCE_RADIUS_M: f64 = 6.0e6;
/// Radius above which it is refused: beyond geostationary orbit (42 164 km), which is what
/// millimetres or centimetres given as metres look like.
const MAX_REFERENCE_RADIUS_M: f64 = 5.0e7;

/// The reference point of `output.reference_position`, with the east-north-up rotation at
/// it, computed once.
#[derive(Clone, Copy, Debug)]
struct Reference {
    ecef: Vector3<f64>,
    enu: Matrix3<f64>,
}

impl Reference {
    /// `enu_error` of an ECEF position: the offset rotated into the reference's local frame.
    fn error(&self, position: &Vector3<f64>) -> wire::EnuError {
        let offset = position - self.ecef;
        let e = self.enu * offset;
        wire::EnuError { east: e.x, north: e.y, up: e.z, horizontal: e.x.hypot(e.y), distance: offset.norm() }
    }
}

/// A session's output settings and the state they keep (the frame decided).
#[derive(Clone, Debug)]
pub(crate) struct FixOutputs {
    frame: Frame,
    /// `output.reference_position`.
    reference: Option<Reference>,
    /// `output.nmea`.
    nmea: bool,
    /// `diagnostics.uniqueness_every`.
    uniqueness_every: u32,
    tolerance: UniquenessTolerance,
    /// The last uniqueness report and the geometry it was computed for (boxed: an idle session
    /// does not carry its room).
    last_uniqueness: Option<Box<UniquenessCache>>,
}

/// A uniqueness report and what it depends on: the offsets `zᵢ − x` (flattened, `D` per
/// satellite), the satellites' clocks and the clock bias (`observability::uniqueness`).
#[derive(Clone, Debug)]
struct UniquenessCache {
    report: wire::Uniqueness,
    offsets: Vec<f64>,
    clocks: Vec<usize>,
    clock_bias_m: f64,
}

/// The uniqueness test is redone when a satellite's offset from the position `zᵢ − x` has moved
/// by more than this fraction of its length (0.5%: a line of sight turned by 0.29°, or a range
/// changed by 0.5%), when the satellites or their clocks change, or when the clock bias has
/// moved by more than the same fraction of the farthest range; otherwise the fix repeats the
/// last report with the `t` it was computed at (`computed_t`). The report's singular values
/// and margin move by about the same fraction. GNSS satellites move their offsets by ~1.8·10⁻⁴
/// per second: at 1 Hz the test runs about once in 35 epochs (gps-static: at t = 0, 36, 106 s).
pub const UNIQUENESS_RECOMPUTE_FRACTION: f64 = 5e-3;

impl UniquenessCache {
    /// Whether `report` still describes this geometry.
    fn holds<const D: usize>(
        &self,
        position: &SVector<f64, D>,
        satellites: &[SVector<f64, D>],
        clocks: &[usize],
        clock_bias_m: f64,
    ) -> bool {
        if self.clocks != clocks || self.offsets.len() != D * satellites.len() {
            return false;
        }
        let mut farthest = 0.0_f64;
        for (z, old) in satellites.iter().zip(self.offsets.chunks_exact(D)) {
            let offset = z - position;
            let old = SVector::<f64, D>::from_column_slice(old);
            let length = old.norm();
            farthest = farthest.max(length);
            let moved = (offset - old).norm();
            // A NaN anywhere is a change.
            if moved.is_nan() || moved > UNIQUENESS_RECOMPUTE_FRACTION * length {
                return false;
            }
        }
        (clock_bias_m - self.clock_bias_m).abs() <= UNIQUENESS_RECOMPUTE_FRACTION * farthest
    }
}

/// What an Earth-fixed frame adds to a fix.
pub(crate) struct EarthFrame<const D: usize> {
    /// The ECEF → east-north-up rotation at the fix (HDOP/VDOP).
    pub local: Option<SMatrix<f64, D, D>>,
    pub geodetic: Option<wire::Geodetic>,
    pub enu_error: Option<wire::EnuError>,
}

impl FixOutputs {
    /// Check the frame and the outputs against the model and dimension (a model that is not
    /// `clock_bias` in 3-D has no Earth-fixed frame), and the diagnostics' settings.
    pub(crate) fn new(config: &SessionConfig) -> Result<Self, FieldError> {
        if config.frame == Frame::Ecef && config.dimension != 3 {
            return Err(FieldError::new("frame", "an Earth-fixed frame needs dimension 3"));
        }
        let tolerance = super::config::uniqueness_tolerance(config)?;
        super::config::excitation_window(config)?;
        let (reference, nmea) = output_settings(config)?;
        Ok(Self {
            frame: config.frame,
            reference,
            nmea,
            uniqueness_every: config.diagnostics.uniqueness_every.unwrap_or(1),
            tolerance,
            last_uniqueness: None,
        })
    }

    /// The frame of a pseudorange epoch with satellites at `positions`: local in 2-D; in 3-D
    /// under `frame: auto` decided at the first epoch (Earth-fixed when every source is beyond
    /// [`AUTO_ECEF_MIN_SOURCE_RADIUS_M`]), refused at `satellites` when it comes out local but
    /// the outputs need an Earth-fixed one.
    pub(crate) fn decide_frame<'a, const D: usize>(
        &mut self,
        mut positions: impl Iterator<Item = &'a SVector<f64, D>>,
    ) -> Result<Frame, FieldError> {
        if D != 3 {
            return Ok(Frame::Local);
        }
        if self.frame == Frame::Auto {
            let far = positions.all(|p| p.norm() > AUTO_ECEF_MIN_SOURCE_RADIUS_M);
            self.frame = if far { Frame::Ecef } else { Frame::Local };
            if !far && (self.reference.is_some() || self.nmea) {
                return Err(FieldError::new(
                    "satellites",
                    format!(
                        "sources within {:.0} km of the origin make the frame local, but the session's output \
                         (reference_position, nmea) needs an Earth-fixed one: create the session with frame ecef \
                         and ECEF sources, or without output",
                        AUTO_ECEF_MIN_SOURCE_RADIUS_M / 1e3
                    ),
                ));
            }
        }
        Ok(self.frame)
    }

    /// Geodetic coordinates (with the geoid), the error to the reference point and the local
    /// rotation of a fix at `position` in `frame`: all absent unless the frame is Earth-fixed.
    pub(crate) fn earth<const D: usize>(&self, frame: Frame, position: &SVector<f64, D>) -> EarthFrame<D> {
        if frame != Frame::Ecef || D != 3 {
            return EarthFrame { local: None, geodetic: None, enu_error: None };
        }
        let p3 = Vector3::new(position[0], position[1], position[2]);
        let g = geodesy::ecef_to_geodetic(&p3);
        let r = geodesy::enu_rotation(&g);
        let undulation = geodesy::geoid_undulation_m(g.latitude_deg, g.longitude_deg);
        EarthFrame {
            local: Some(SMatrix::<f64, D, D>::from_fn(|i, j| r[(i, j)])),
            geodetic: Some(wire::Geodetic {
                latitude_deg: g.latitude_deg,
                longitude_deg: g.longitude_deg,
                height_m: g.height_m,
                geoid_undulation_m: undulation,
                height_msl_m: undulation.map(|n| g.height_m - n),
            }),
            enu_error: self.reference.map(|reference| reference.error(&p3)),
        }
    }

    /// The uniqueness report at `position` with clock bias `clock_bias_m` on the epochs the
    /// cadence (`diagnostics.uniqueness_every`) selects; `epoch_count` epochs came before, the
    /// epoch is at `t`. Redone only when the geometry has moved
    /// ([`UNIQUENESS_RECOMPUTE_FRACTION`]); else the last report, with its `computed_t`.
    pub(crate) fn uniqueness<const D: usize>(
        &mut self,
        epoch_count: u64,
        t: f64,
        position: &SVector<f64, D>,
        satellites: &[SVector<f64, D>],
        clocks: &[usize],
        clock_bias_m: f64,
    ) -> Option<wire::Uniqueness> {
        let due = self.uniqueness_every > 0 && epoch_count.is_multiple_of(u64::from(self.uniqueness_every));
        if !due {
            return None;
        }
        if let Some(cache) = &self.last_uniqueness
            && cache.holds(position, satellites, clocks, clock_bias_m)
        {
            return Some(cache.report.clone());
        }
        let mut report = uniqueness_to_wire(&observability::uniqueness_with_clocks(
            position,
            satellites,
            clocks,
            clock_bias_m,
            self.tolerance,
        ));
        report.computed_t = Some(t);
        self.last_uniqueness = Some(Box::new(UniquenessCache {
            report: report.clone(),
            offsets: satellites.iter().flat_map(|z| (z - position).iter().copied().collect::<Vec<_>>()).collect(),
            clocks: clocks.to_vec(),
            clock_bias_m,
        }));
        Some(report)
    }

    /// Attach the NMEA sentences (`output.nmea`) to a fix; `previous` gives RMC its speed.
    pub(crate) fn attach_nmea(&self, fix: &mut wire::Fix, previous: Option<&wire::Fix>) {
        // Every fix has a geodetic position when `nmea` is on (`output_settings` and the
        // frame-auto refusal see to it).
        debug_assert!(!self.nmea || fix.geodetic.is_some());
        if self.nmea {
            fix.nmea = Some(crate::gnss::output::nmea_sentences(fix, previous));
        }
    }
}

/// DOPs of a pseudorange geometry at `position` with the satellites' clocks (TDOP of clock
/// `reference`; `local`: the east-north-up rotation, for HDOP/VDOP).
pub(crate) fn dop<const D: usize>(
    position: &SVector<f64, D>,
    satellites: &[SVector<f64, D>],
    clocks: &[usize],
    reference: usize,
    local: Option<&SMatrix<f64, D, D>>,
) -> Option<wire::Dop> {
    observability::dop_with_clocks(position, satellites, Some(clocks), reference, local).map(|d| wire::Dop {
        gdop: d.gdop,
        pdop: d.pdop,
        tdop: d.tdop,
        hdop: d.hdop,
        vdop: d.vdop,
    })
}

/// Check `output` against the model, dimension and frame; the reference point, if any.
fn output_settings(config: &SessionConfig) -> Result<(Option<Reference>, bool), FieldError> {
    let Some(output) = &config.output else {
        return Ok((None, false));
    };
    let earth_fixed = config.model == wire::Model::ClockBias && config.dimension == 3 && config.frame != Frame::Local;
    let needs_earth_fixed = |field: &str| {
        FieldError::new(
            format!("output.{field}"),
            "needs an Earth-fixed frame: model clock_bias, dimension 3, frame ecef or auto",
        )
    };
    let reference = match &output.reference_position {
        None => None,
        Some(_) if !earth_fixed => return Err(needs_earth_fixed("reference_position")),
        Some(p) if p.len() != 3 => {
            return Err(FieldError::with_code(
                wire::ErrorCode::WrongDimension,
                "output.reference_position",
                format!("expected 3 components (ECEF x, y, z in metres), got {}", p.len()),
            ));
        }
        Some(p) => {
            let ecef = Vector3::new(p[0], p[1], p[2]);
            if !ecef.iter().all(|v| v.is_finite())
                || !(MIN_REFERENCE_RADIUS_M..=MAX_REFERENCE_RADIUS_M).contains(&ecef.norm())
            {
                return Err(FieldError::new(
                    "output.reference_position",
                    format!(
                        "must be ECEF metres, {:.0} to {:.0} km from the Earth's centre (not latitude/longitude, \
                         not kilometres or millimetres)",
                        MIN_REFERENCE_RADIUS_M / 1e3,
                        MAX_REFERENCE_RADIUS_M / 1e3
                    ),
                ));
            }
            Some(Reference { ecef, enu: geodesy::enu_rotation(&geodesy::ecef_to_geodetic(&ecef)) })
        }
    };
    let nmea = output.nmea.unwrap_or(false);
    if nmea && !earth_fixed {
        return Err(needs_earth_fixed("nmea"));
    }
    Ok((reference, nmea))
}

/// The diagnostics every model has: the spectrum of `P` and the eq. (dV) rate bound, the
/// innovation RMS and the length scale; the model-specific ones empty.
pub(crate) fn conditioning_diagnostics(cond: &Conditioning, innovation_rms: f64, scale: f64) -> wire::Diagnostics {
    wire::Diagnostics {
        p_eigen_min: cond.p_eigen_min,
        p_eigen_max: cond.p_eigen_max,
        // A numerically singular `P` (p_eigen_min ≤ 0: a direction the data do not observe, e.g.
        // coplanar sources) has an infinite condition number, which is no JSON number: reported
        // as the largest finite one, so the fix is kept and `p_eigen_min` says why.
        p_condition: if cond.p_condition.is_finite() { cond.p_condition } else { f64::MAX },
        rate_bound: cond.rate_bound,
        innovation_rms,
        scale,
        dop: None,
        uniqueness: None,
        refinement: None,
        excitation: None,
    }
}

/// The uniqueness report in the contract's terms.
pub(crate) fn uniqueness_to_wire(r: &UniquenessReport) -> wire::Uniqueness {
    wire::Uniqueness {
        verdict: r.verdict.as_str().to_string(),
        margin: r.margin_m,
        rank: r.rank,
        singular_values: r.singular_values.clone(),
        minimiser: r.minimiser.clone(),
        observability_sigma_min: r.observability_sigma_min,
        criteria_agree: r.criteria_agree(),
        tolerance: r.tolerance,
        satellites: r.satellites,
        clock_groups: r.clock_groups,
        unused_satellites: r.unused_satellites,
        computed_t: None,
    }
}

/// The excitation report in the contract's terms.
pub(crate) fn excitation_to_wire(r: &ExcitationReport) -> wire::Excitation {
    wire::Excitation {
        condition: r.condition.to_string(),
        window_s: r.window_s,
        window_complete: r.window_complete,
        pe_lambda_min: r.pe_lambda_min,
        pe_lambda_max: r.pe_lambda_max,
        range_rate_max: r.range_rate_max,
        grammian_lambda_min: r.grammian_lambda_min,
        grammian_lambda_max: r.grammian_lambda_max,
        uniformly_observable: r.uniformly_observable,
    }
}

// Snapshots (`crate::persist`).
persist_enum!([] Frame { 0 => Auto, 1 => Ecef, 2 => Local });
persist_struct!([] Reference { ecef, enu });
persist_struct!([] UniquenessCache { report, offsets, clocks, clock_bias_m });
persist_struct!([] FixOutputs { frame, reference, nmea, uniqueness_every, tolerance, last_uniqueness });
super::persist_json!(wire::Uniqueness);
