//! The GNSS input of a session (`"input": "gnss"`): a receiver's raw observations — RTCM 3
//! bytes, RINEX observation files, raw JSON pseudoranges — reduced to Earth-fixed epochs by the
//! same `gnss` code as the command line, with the broadcast ephemerides the session holds.
//!
//! What it keeps between requests, all of it copied with the session (one copy per batch) so a
//! batch stays all or nothing:
//! - the navigation data (`Arc<Navigation>`, copied only when it changes), merged from every
//!   RINEX navigation file and RTCM ephemeris received — the newest broadcast of an ephemeris
//!   is used ([`Navigation::merge`]);
//! - two RTCM 3 decoders (`gnss::rtcm::StreamDecoder`), one for the observation stream and one
//!   for the navigation stream, each holding its unfinished frame and epoch across requests;
//! - the reducer's last solution (the seed of the next snapshot), the approximate position
//!   (RINEX `APPROX POSITION XYZ`, RTCM 1005/1006), and counters.
//!
//! Epochs without a usable ephemeris are not held back: they are reported as dropped, with the
//! reason, and fixes start with the first epoch the navigation data covers. RTCM 3 is a stream:
//! nothing in it refuses a request (garbage and corrupt frames are counted and skipped), and an
//! epoch the estimator refuses is dropped with its code. RINEX and JSON bodies are documents: a
//! malformed one, or one with an epoch the estimator refuses, is refused whole.

use std::sync::Arc;

use nalgebra::Vector3;

use crate::gnss::reduce::MAX_EPHEMERIS_AGE_S;
use crate::gnss::rtcm::{self, DecoderOptions, DecoderStats, Event, StreamDecoder};
use crate::gnss::{self, GpsTime, Navigation, ObsEpoch, Observations, Pseudorange, ReductionOptions, SatId};
use crate::observer;
use crate::wire::{self, DropReason, ErrorCode, FieldError, Frame, Input, Model, SessionConfig};

use super::SessionError;
use crate::persist::persist_struct;

/// At most this many remarks of one kind per reply (rejected messages on a corrupt stream
/// could otherwise make a reply of thousands).
const MAX_WARNINGS_PER_KIND: usize = 10;

/// Raw observations for a GNSS session.
#[derive(Clone, Copy, Debug)]
pub enum ObservationInput<'a> {
    /// The next bytes of the session's RTCM 3 observation stream (any chunk: frames may be
    /// split across requests).
    Rtcm(&'a [u8]),
    /// The RTCM 3 observation stream has ended: the unfinished frame is dropped and the epoch
    /// being gathered is reduced as it is (the command line at the end of a file).
    RtcmEnd,
    /// A RINEX observation file (2.10–4.xx, or Compact RINEX), gzipped or not.
    Rinex(&'a [u8]),
    /// Raw pseudoranges per epoch.
    Json(&'a wire::RawBatch),
}

/// Navigation data for a GNSS session.
#[derive(Clone, Copy, Debug)]
pub enum NavigationInput<'a> {
    /// A RINEX navigation file (2/3/4), gzipped or not.
    Rinex(&'a [u8]),
    /// The next bytes of the session's RTCM 3 navigation stream (1019, 1042, 1044, 1045, 1046).
    Rtcm(&'a [u8]),
}

/// What the caller bounds and knows.
#[derive(Clone, Copy, Debug)]
pub struct InputContext {
    /// Most epochs one request may carry (more: the request is refused, nothing applied).
    pub max_epochs: usize,
    /// Most bytes of RINEX text, after gunzip (a gzip bomb is refused, not inflated).
    pub max_text_bytes: usize,
    /// The caller's clock, if it has one: dates an RTCM stream when neither the session's
    /// `gnss.reference_time` nor its navigation data can.
    pub now: Option<GpsTime>,
}

impl Default for InputContext {
    fn default() -> Self {
        Self { max_epochs: usize::MAX, max_text_bytes: usize::MAX, now: None }
    }
}

/// What raw observations gave.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationOutcome {
    /// The fixes, the dropped epochs, the RTCM counters and the remarks.
    pub reply: wire::ObservationsReply,
    /// New ephemerides taken from the stream.
    pub ephemerides_accepted: u64,
    /// Ephemeris messages that could not be used.
    pub ephemerides_rejected: u64,
}

/// One epoch of an input, reduced or not.
pub(super) enum Item {
    /// Ready for the estimator.
    Epoch {
        /// The reduced epoch.
        epoch: observer::Epoch<3>,
        /// RINEX: the line of its epoch record.
        line: Option<usize>,
        /// JSON: its index in the batch.
        index: usize,
    },
    /// Gave no fix.
    Dropped(wire::DroppedEpoch),
}

/// An input reduced, before the estimator.
pub(super) struct Prepared {
    pub items: Vec<Item>,
    /// A stream (RTCM): an epoch the estimator refuses is dropped; a document (RINEX, JSON):
    /// it refuses the request.
    pub stream: bool,
    pub rtcm: Option<wire::RtcmCounts>,
    pub warnings: Vec<String>,
    pub ephemerides_accepted: u64,
    pub ephemerides_rejected: u64,
}

/// The GNSS input of a session.
#[derive(Clone, Debug)]
pub(crate) struct GnssInput {
    options: ReductionOptions,
    /// `gnss.reference_time`.
    reference: Option<GpsTime>,
    nav: Arc<Navigation>,
    observations: StreamDecoder,
    navigation: StreamDecoder,
    /// RINEX `APPROX POSITION XYZ` or RTCM 1005/1006: where corrections are evaluated when an
    /// epoch has no snapshot solution of its own and none came before.
    approximate: Option<[f64; 3]>,
    /// The reducer's last snapshot solution.
    previous: Option<Vector3<f64>>,
    epochs_reduced: u64,
    epochs_dropped: u64,
    /// Whether the observation stream was dated by the caller's clock, and whether the reply
    /// said so yet (once, with the first epoch).
    clock_dated: bool,
    clock_said: bool,
}

/// The refusal of a GNSS session object at `path`.
fn config_error(path: &str, message: impl Into<String>) -> FieldError {
    FieldError::new(path, message)
}

/// A document refused as a whole (no line) with `code`.
pub(super) fn input_error(code: ErrorCode, path: &str, message: impl Into<String>) -> SessionError {
    SessionError::InvalidInput { error: FieldError::with_code(code, path, message), line: None }
}

/// A RINEX problem: the line and what is wrong.
fn rinex_error(e: &gnss::GnssError) -> SessionError {
    let line = match e {
        gnss::GnssError::Parse(p) => Some(p.line).filter(|l| *l > 0),
        _ => None,
    };
    SessionError::InvalidInput { error: FieldError::with_code(ErrorCode::InvalidRinex, "", e.to_string()), line }
}

/// Counters of a decoder between two snapshots.
fn counts(before: &DecoderStats, after: &DecoderStats, pending: usize) -> wire::RtcmCounts {
    let total = |m: &std::collections::BTreeMap<u16, u64>| m.values().sum::<u64>();
    wire::RtcmCounts {
        bytes: after.framer.bytes_in - before.framer.bytes_in,
        frames: after.framer.frames_ok - before.framer.frames_ok,
        crc_errors: after.framer.crc_errors - before.framer.crc_errors,
        bytes_skipped: after.framer.bytes_skipped - before.framer.bytes_skipped,
        unknown_messages: total(&after.unsupported_by_type) - total(&before.unsupported_by_type),
        rejected_messages: total(&after.rejected_by_type) - total(&before.rejected_by_type),
        undated_messages: after.undated_messages - before.undated_messages,
        stale_messages: after.stale_messages - before.stale_messages,
        epochs: after.epochs - before.epochs,
        ephemerides: after.ephemerides - before.ephemerides,
        repeated_ephemerides: after.repeated_ephemerides - before.repeated_ephemerides,
        pending_bytes: pending as u64,
    }
}

/// Whether an RTCM message number is a broadcast ephemeris.
fn is_ephemeris_message(message_type: Option<u16>) -> bool {
    matches!(message_type, Some(1019 | 1020 | 1042 | 1044 | 1045 | 1046))
}

/// A GPS time as week and time of week.
fn week_tow(t: GpsTime) -> wire::WeekTow {
    wire::WeekTow { week: t.week(), tow_s: t.tow() }
}

/// Remarks of one kind, at most [`MAX_WARNINGS_PER_KIND`] of them, then how many more.
struct Remarks {
    shown: Vec<String>,
    more: usize,
}

impl Remarks {
    fn new() -> Self {
        Self { shown: Vec::new(), more: 0 }
    }

    fn push(&mut self, remark: String) {
        if self.shown.len() < MAX_WARNINGS_PER_KIND {
            self.shown.push(remark);
        } else {
            self.more += 1;
        }
    }

    fn into_warnings(mut self, out: &mut Vec<String>) {
        if self.more > 0 {
            self.shown.push(format!("… and {} more like these", self.more));
        }
        out.append(&mut self.shown);
    }
}

impl GnssInput {
    /// The GNSS input a session object asks for: `None` for `input: epochs` (which then may not
    /// have `gnss` options), or the refusal of a GNSS session that is not the clock-bias model
    /// in 3-D with an Earth-fixed frame, or of bad options (at their path).
    pub(crate) fn new(config: &SessionConfig) -> Result<Option<Self>, FieldError> {
        if config.input == Input::Epochs {
            return match config.gnss {
                Some(_) => Err(config_error("gnss", "GNSS options need \"input\": \"gnss\"")),
                None => Ok(None),
            };
        }
        if config.model != Model::ClockBias {
            return Err(config_error(
                "model",
                "a session with \"input\": \"gnss\" estimates position and clock bias from pseudoranges: model clock_bias",
            ));
        }
        if config.dimension != 3 {
            return Err(FieldError::with_code(
                ErrorCode::WrongDimension,
                "dimension",
                "a session with \"input\": \"gnss\" is 3-D (Earth-fixed)",
            ));
        }
        if config.frame == Frame::Local {
            return Err(config_error(
                "frame",
                "a session with \"input\": \"gnss\" is Earth-fixed: frame ecef (or auto)",
            ));
        }
        let options = config.gnss.clone().unwrap_or_default();
        let mut reduction = ReductionOptions::gps();
        if let Some(systems) = &options.systems {
            if systems.is_empty() {
                return Err(config_error("gnss.systems", "give at least one system (G, E or C)"));
            }
            let mut parsed = Vec::new();
            for (i, letter) in systems.iter().enumerate() {
                let one =
                    gnss::parse_systems(letter).ok().filter(|s| s.len() == 1 && letter.trim().len() == 1).ok_or_else(
                        || config_error(&format!("gnss.systems[{i}]"), format!("{letter:?} is not G, E or C")),
                    )?;
                if !parsed.contains(&one[0]) {
                    parsed.push(one[0]);
                }
            }
            parsed.sort();
            reduction.systems = parsed;
        }
        if let Some(mask) = options.elevation_mask_deg {
            if !(mask.is_finite() && (-90.0..=90.0).contains(&mask)) {
                return Err(config_error("gnss.elevation_mask_deg", "must be an elevation in degrees (-90 to 90)"));
            }
            reduction.elevation_mask_deg = mask;
        }
        let reference = match options.reference_time {
            None => None,
            Some(w) => {
                if !(0..10_000).contains(&w.week) {
                    return Err(config_error(
                        "gnss.reference_time.week",
                        "must be a GPS week (0 to 9999, no roll-over)",
                    ));
                }
                if !(w.tow_s.is_finite() && (0.0..604_800.0).contains(&w.tow_s)) {
                    return Err(config_error("gnss.reference_time.tow_s", "must be a time of week (0 to 604800 s)"));
                }
                Some(GpsTime::from_week_tow(w.week, w.tow_s))
            }
        };
        let beidou_msm_time = match options.beidou_msm_time.unwrap_or_default() {
            wire::BeiDouMsmTime::Bdt => rtcm::BeiDouMsmTime::Bdt,
            wire::BeiDouMsmTime::Gps => rtcm::BeiDouMsmTime::Gps,
        };
        let decoder = DecoderOptions { reference_time: reference, beidou_msm_time };
        Ok(Some(Self {
            options: reduction,
            reference,
            nav: Arc::new(Navigation::empty()),
            observations: StreamDecoder::new(decoder),
            navigation: StreamDecoder::new(decoder),
            approximate: None,
            previous: None,
            epochs_reduced: 0,
            epochs_dropped: 0,
            clock_dated: false,
            clock_said: false,
        }))
    }

    /// What `GET /v1/sessions/{id}` shows.
    pub(crate) fn info(&self) -> wire::GnssInputInfo {
        let stats = self.observations.stats();
        wire::GnssInputInfo {
            epochs_reduced: self.epochs_reduced,
            epochs_dropped: self.epochs_dropped,
            ephemerides: self.nav.ephemerides.len() as u64,
            satellites: self.nav.satellites() as u64,
            klobuchar: self.nav.klobuchar.is_some(),
            reference_time: self.observations.reference_time().or(self.reference).map(week_tow),
            rtcm: counts(&DecoderStats::default(), &stats, self.observations.pending_bytes()),
        }
    }

    /// Count what the estimator made of the prepared epochs.
    pub(super) fn tally(&mut self, reduced: u64, dropped: u64) {
        self.epochs_reduced += reduced;
        self.epochs_dropped += dropped;
    }

    /// Navigation data in: merged into what the session holds.
    pub(super) fn take_navigation(
        &mut self,
        input: NavigationInput<'_>,
        context: &InputContext,
    ) -> Result<wire::NavigationReply, SessionError> {
        let mut reply = wire::NavigationReply {
            accepted: 0,
            replaced: 0,
            repeated: 0,
            rejected: 0,
            ephemerides: 0,
            satellites: 0,
            klobuchar: false,
            rtcm: None,
            warnings: Vec::new(),
        };
        match input {
            NavigationInput::Rinex(bytes) => {
                let text = gnss::text_of(bytes, "the body", context.max_text_bytes).map_err(|e| rinex_error(&e))?;
                let parsed = Navigation::parse(&text).map_err(|e| rinex_error(&gnss::GnssError::Parse(e)))?;
                if parsed.ephemerides.is_empty() {
                    reply.warnings.push(format!(
                        "the file holds no ephemeris of GPS, Galileo or BeiDou (RINEX {:.2})",
                        parsed.version
                    ));
                }
                let merged = Arc::make_mut(&mut self.nav).merge(parsed);
                reply.accepted = merged.added as u64;
                reply.replaced = merged.replaced as u64;
                reply.repeated = merged.repeated as u64;
            }
            NavigationInput::Rtcm(bytes) => {
                self.date(true, context.now);
                let before = self.navigation.stats();
                let mut rejected = Remarks::new();
                let mut observations = 0usize;
                for event in self.navigation.push(bytes) {
                    match event {
                        Event::Ephemeris(e) => {
                            let merged = self.merge_one(*e);
                            reply.accepted += merged.added as u64;
                            reply.replaced += merged.replaced as u64;
                            reply.repeated += merged.repeated as u64;
                        }
                        Event::Rejected { frame, message_type, error } => {
                            if is_ephemeris_message(message_type) {
                                reply.rejected += 1;
                            }
                            rejected.push(format!("frame {frame}: {error}"));
                        }
                        Event::Epoch(_) => observations += 1,
                        Event::Station(s) => self.station(s),
                    }
                }
                let after = self.navigation.stats();
                let counts = counts(&before, &after, self.navigation.pending_bytes());
                reply.repeated += counts.repeated_ephemerides;
                reply.rtcm = Some(counts);
                rejected.into_warnings(&mut reply.warnings);
                if observations > 0 {
                    reply.warnings.push(format!(
                        "{observations} observation epochs on the navigation stream were ignored: post them to .../observations"
                    ));
                }
            }
        }
        reply.ephemerides = self.nav.ephemerides.len() as u64;
        reply.satellites = self.nav.satellites() as u64;
        reply.klobuchar = self.nav.klobuchar.is_some();
        Ok(reply)
    }

    /// Raw observations in, reduced epochs (or the reason they gave none) out.
    pub(super) fn take_observations(
        &mut self,
        input: ObservationInput<'_>,
        context: &InputContext,
    ) -> Result<Prepared, SessionError> {
        match input {
            ObservationInput::Rtcm(bytes) => Ok(self.rtcm(Some(bytes), context)),
            ObservationInput::RtcmEnd => Ok(self.rtcm(None, context)),
            ObservationInput::Rinex(bytes) => {
                let text = gnss::text_of(bytes, "the body", context.max_text_bytes).map_err(|e| rinex_error(&e))?;
                let obs = Observations::parse(&text).map_err(|e| rinex_error(&gnss::GnssError::Parse(e)))?;
                if obs.epochs.len() > context.max_epochs {
                    return Err(SessionError::TooManyEpochs { got: obs.epochs.len(), limit: context.max_epochs });
                }
                if obs.approx_position_m.is_some() {
                    self.approximate = obs.approx_position_m;
                }
                let mut prepared = self.prepared(false);
                for (index, epoch) in obs.epochs.iter().enumerate() {
                    let item = self.reduce(epoch, Some(epoch.line), index, None);
                    prepared.items.push(item);
                }
                Ok(prepared)
            }
            ObservationInput::Json(batch) => {
                if batch.epochs.len() > context.max_epochs {
                    return Err(SessionError::TooManyEpochs { got: batch.epochs.len(), limit: context.max_epochs });
                }
                let (epochs, ignored) = raw_epochs(batch)?;
                let mut prepared = self.prepared(false);
                if !ignored.is_empty() {
                    prepared.warnings.push(format!(
                        "observations of {} (not evaluated: GPS, Galileo and BeiDou are) were ignored",
                        ignored.iter().collect::<String>()
                    ));
                }
                for (index, epoch) in epochs.iter().enumerate() {
                    let item = self.reduce(epoch, None, index, Some(format!("epochs[{index}]")));
                    prepared.items.push(item);
                }
                Ok(prepared)
            }
        }
    }

    fn prepared(&self, stream: bool) -> Prepared {
        Prepared {
            items: Vec::new(),
            stream,
            rtcm: None,
            warnings: Vec::new(),
            ephemerides_accepted: 0,
            ephemerides_rejected: 0,
        }
    }

    /// The remark every reply of a session without Klobuchar coefficients carries, once it
    /// reduced something.
    pub(super) fn klobuchar_warning(&self, prepared: &mut Prepared) {
        let reduced = prepared.items.iter().any(|i| matches!(i, Item::Epoch { .. }));
        if reduced && self.nav.klobuchar.is_none() {
            prepared.warnings.push(
                "no Klobuchar coefficients (RTCM 3 does not carry them): no ionospheric delay removed; post a RINEX \
                 navigation file with them to .../navigation"
                    .to_string(),
            );
        }
    }

    /// Date an RTCM stream that nothing dates yet: from the navigation data held (full dates),
    /// else from the caller's clock.
    fn date(&mut self, navigation_stream: bool, now: Option<GpsTime>) {
        let decoder = if navigation_stream { &mut self.navigation } else { &mut self.observations };
        if decoder.reference_time().is_some() {
            return;
        }
        if let Some(t) = self.nav.latest_toe() {
            decoder.suggest_reference_time(t);
        } else if let Some(now) = now {
            decoder.suggest_reference_time(now);
            if !navigation_stream {
                self.clock_dated = true;
            }
        }
    }

    fn merge_one(&mut self, eph: gnss::Ephemeris) -> gnss::Merged {
        let mut one = Navigation::empty();
        one.ephemerides.push(eph);
        Arc::make_mut(&mut self.nav).merge(one)
    }

    fn station(&mut self, s: rtcm::StationArp) {
        if self.approximate.is_none() && s.arp_ecef_m.iter().any(|v| *v != 0.0) {
            self.approximate = Some(s.arp_ecef_m);
        }
    }

    /// The next RTCM bytes (`None`: the end of the stream) through the decoder; each epoch is
    /// reduced with the ephemerides received before it in the stream.
    fn rtcm(&mut self, bytes: Option<&[u8]>, context: &InputContext) -> Prepared {
        self.date(false, context.now);
        let before = self.observations.stats();
        let events = match bytes {
            Some(bytes) => self.observations.push(bytes),
            None => self.observations.finish(),
        };
        let mut prepared = self.prepared(true);
        let mut rejected = Remarks::new();
        let mut index = 0;
        for event in events {
            match event {
                Event::Epoch(e) => {
                    let item = self.reduce(&e.obs, None, index, None);
                    prepared.items.push(item);
                    index += 1;
                }
                Event::Ephemeris(e) => {
                    let merged = self.merge_one(*e);
                    prepared.ephemerides_accepted += merged.added as u64;
                }
                Event::Rejected { frame, message_type, error } => {
                    if is_ephemeris_message(message_type) {
                        prepared.ephemerides_rejected += 1;
                    }
                    rejected.push(format!("frame {frame}: {error}"));
                }
                Event::Station(s) => self.station(s),
            }
        }
        let after = self.observations.stats();
        let counts = counts(&before, &after, self.observations.pending_bytes());
        if counts.undated_messages > 0 {
            prepared.warnings.push(format!(
                "{} observation messages could not be dated (RTCM 3 gives only a time of week): give the session \
                 gnss.reference_time, or post navigation data first",
                counts.undated_messages
            ));
        }
        if self.clock_dated && !self.clock_said && counts.epochs > 0 {
            self.clock_said = true;
            if let Some(t) = self.observations.reference_time() {
                let (y, mo, d, ..) = t.calendar();
                prepared.warnings.push(format!(
                    "the stream's times of week were dated by the clock (week {}, {y}-{mo:02}-{d:02}): for a recording, \
                     give the session gnss.reference_time",
                    t.week()
                ));
            }
        }
        rejected.into_warnings(&mut prepared.warnings);
        prepared.rtcm = Some(counts);
        prepared
    }

    /// Reduce one epoch with the navigation data held now; `index` is its place in the request.
    fn reduce(&mut self, epoch: &ObsEpoch, line: Option<usize>, index: usize, path: Option<String>) -> Item {
        let mut reducer = gnss::Reducer::new(&self.nav, self.approximate, self.options.clone()).resume(self.previous);
        let outcome = reducer.reduce(epoch);
        self.previous = reducer.previous();
        let dropped = |reason: DropReason, message: String| {
            Item::Dropped(wire::DroppedEpoch {
                t: epoch.time.seconds(),
                reason,
                message,
                code: None,
                line,
                path: path.clone(),
            })
        };
        let observed: Vec<SatId> =
            epoch.pseudoranges.iter().map(|p| p.sat).filter(|s| self.options.systems.contains(&s.system)).collect();
        if observed.is_empty() {
            let letters: String = self.options.systems.iter().map(|s| s.letter()).collect();
            return dropped(DropReason::NoSatellites, format!("no observation of the selected systems ({letters})"));
        }
        match outcome {
            Ok(r) if !r.epoch.satellites.is_empty() => Item::Epoch { epoch: r.epoch, line, index },
            Ok(r) => {
                let below =
                    r.excluded.iter().filter(|(_, why)| matches!(why, gnss::Exclusion::BelowMask { .. })).count();
                if below == 0 {
                    dropped(DropReason::NoEphemeris, self.no_ephemeris(&observed))
                } else {
                    dropped(
                        DropReason::NoSatellites,
                        format!(
                            "no satellite left: {below} of the {} observed below the {}° mask, the others without a \
                             healthy ephemeris",
                            observed.len(),
                            self.options.elevation_mask_deg
                        ),
                    )
                }
            }
            Err(d) => {
                let covered = observed.iter().any(|sat| {
                    self.nav.of(*sat).iter().any(|e| epoch.time.seconds_since(e.toe).abs() <= MAX_EPHEMERIS_AGE_S)
                });
                if covered {
                    dropped(DropReason::NoPosition, d.reason)
                } else {
                    dropped(DropReason::NoEphemeris, self.no_ephemeris(&observed))
                }
            }
        }
    }

    fn no_ephemeris(&self, observed: &[SatId]) -> String {
        let ids: Vec<String> = observed.iter().take(6).map(SatId::to_string).collect();
        let more = if observed.len() > 6 { ", …" } else { "" };
        format!(
            "no healthy ephemeris within {:.0} h for any of the {} satellites observed ({}{more}; {} ephemerides held): post \
             navigation data to .../navigation, or wait for the stream's ephemeris messages",
            MAX_EPHEMERIS_AGE_S / 3600.0,
            observed.len(),
            ids.join(", "),
            self.nav.ephemerides.len()
        )
    }
}

/// The observation epochs of a raw JSON batch (every value checked, satellites sorted), and
/// the system letters it had that are not evaluated.
fn raw_epochs(batch: &wire::RawBatch) -> Result<(Vec<ObsEpoch>, std::collections::BTreeSet<char>), SessionError> {
    let mut ignored = std::collections::BTreeSet::new();
    let mut epochs: Vec<ObsEpoch> = Vec::with_capacity(batch.epochs.len());
    for (index, raw) in batch.epochs.iter().enumerate() {
        let refuse = |error: FieldError| SessionError::InvalidEpoch { index, error };
        let (time, field) = match (raw.time, raw.gps_time_s) {
            (Some(w), None) => {
                if !(0..10_000).contains(&w.week) {
                    return Err(refuse(FieldError::new("time.week", "must be a GPS week (0 to 9999, no roll-over)")));
                }
                if !(w.tow_s.is_finite() && (0.0..604_800.0).contains(&w.tow_s)) {
                    return Err(refuse(FieldError::new("time.tow_s", "must be a time of week (0 to 604800 s)")));
                }
                (GpsTime::from_week_tow(w.week, w.tow_s), "time")
            }
            (None, Some(s)) => {
                if !(s.is_finite() && (0.0..1e10).contains(&s)) {
                    return Err(refuse(FieldError::new(
                        "gps_time_s",
                        "must be GPS seconds since 1980-01-06 (0 to 1e10)",
                    )));
                }
                (GpsTime::from_seconds(s), "gps_time_s")
            }
            (Some(_), Some(_)) => {
                return Err(refuse(FieldError::with_code(
                    ErrorCode::InvalidField,
                    "time",
                    "give the epoch's time once: time {week, tow_s} or gps_time_s, not both",
                )));
            }
            (None, None) => {
                return Err(refuse(FieldError::with_code(
                    ErrorCode::InvalidField,
                    "time",
                    "missing: give time {week, tow_s} or gps_time_s",
                )));
            }
        };
        if let Some(last) = epochs.last()
            && time.seconds_since(last.time) <= 0.0
        {
            return Err(refuse(FieldError::with_code(
                ErrorCode::NonMonotonicTime,
                field,
                format!("epoch time {} s is not after the previous epoch ({} s)", time.seconds(), last.time.seconds()),
            )));
        }
        let mut pseudoranges: Vec<Pseudorange> = Vec::with_capacity(raw.observations.0.len());
        for (key, o) in &raw.observations.0 {
            let at = |field: &str| format!("observations.{key}{field}");
            let sat = SatId::parse(key)
                .ok()
                .filter(|_| key.len() == 3 && key.starts_with(['G', 'R', 'E', 'J', 'C', 'I', 'S']))
                .ok_or_else(|| {
                    refuse(FieldError::new(at(""), format!("{key:?} is not a satellite id (G05, E11, C19)")))
                })?;
            let Some(sat) = sat else {
                ignored.insert(key.chars().next().unwrap_or('?'));
                continue;
            };
            if pseudoranges.iter().any(|p| p.sat == sat) {
                return Err(refuse(FieldError::with_code(
                    ErrorCode::DuplicateSatellite,
                    at(""),
                    format!("{sat} appears twice in the epoch"),
                )));
            }
            if !(o.pseudorange_m.is_finite() && (1e6..=1e8).contains(&o.pseudorange_m)) {
                return Err(refuse(FieldError::new(
                    at(".pseudorange_m"),
                    "not a GNSS code pseudorange (1e6 to 1e8 m)",
                )));
            }
            if let Some(d) = o.doppler_hz
                && !(d.is_finite() && d.abs() <= 1e5)
            {
                return Err(refuse(FieldError::new(at(".doppler_hz"), "not a Doppler shift (|D| ≤ 1e5 Hz)")));
            }
            if let Some(c) = o.cn0_dbhz
                && !(c.is_finite() && (0.0..=120.0).contains(&c))
            {
                return Err(refuse(FieldError::new(at(".cn0_dbhz"), "not a C/N0 (0 to 120 dB-Hz)")));
            }
            pseudoranges.push(Pseudorange {
                sat,
                range_m: o.pseudorange_m,
                doppler_hz: o.doppler_hz,
                cn0_dbhz: o.cn0_dbhz,
            });
        }
        pseudoranges.sort_by_key(|p| p.sat);
        epochs.push(ObsEpoch { time, line: 0, flag: 0, pseudoranges });
    }
    Ok((epochs, ignored))
}

// Snapshots (`crate::persist`).
persist_struct!([] GnssInput {
    options, reference, nav, observations, navigation, approximate, previous, epochs_reduced, epochs_dropped,
    clock_dated, clock_said,
});
// What the service remembers of a reply under an idempotency key (`server/snapshot.rs`).
persist_struct!([] ObservationOutcome { reply, ephemerides_accepted, ephemerides_rejected });
super::persist_json!(wire::ObservationsReply);
super::persist_json!(wire::NavigationReply);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::Session;

    const GMSD7: &[u8] = include_bytes!("../../fixtures/rtcm/GMSD7_20121014.rtcm3");
    const GMSD7_RINEX_GZ: &[u8] = include_bytes!("../../fixtures/rtcm/GMSD7_20121014_bdt.obs.gz");
    const GMSD7_NAV: &[u8] = include_bytes!("../../fixtures/rtcm/GMSD7_20121014.nav");

    fn session(json: &str) -> Result<Session, SessionError> {
        Session::new(wire::decode(json).unwrap())
    }

    fn gmsd7() -> Session {
        session(
            r#"{"model": "clock_bias", "dimension": 3, "input": "gnss",
                "gnss": {"reference_time": {"week": 1710, "tow_s": 0}, "beidou_msm_time": "gps"}}"#,
        )
        .unwrap()
    }

    fn refusal(json: &str) -> (ErrorCode, String) {
        let e = session(json).unwrap_err();
        (e.code(), e.path())
    }

    #[test]
    fn a_gnss_session_is_the_clock_bias_model_in_3_d_earth_fixed() {
        let gnss = r#""input": "gnss""#;
        for (json, code, path) in [
            (format!(r#"{{"model": "clock_bias", "dimension": 2, {gnss}}}"#), ErrorCode::WrongDimension, "dimension"),
            (format!(r#"{{"model": "range", "dimension": 3, {gnss}}}"#), ErrorCode::InvalidValue, "model"),
            (
                format!(r#"{{"model": "clock_bias", "dimension": 3, "frame": "local", {gnss}}}"#),
                ErrorCode::InvalidValue,
                "frame",
            ),
            (r#"{"model": "clock_bias", "dimension": 3, "gnss": {}}"#.to_string(), ErrorCode::InvalidValue, "gnss"),
            (
                format!(r#"{{"model": "clock_bias", "dimension": 3, {gnss}, "gnss": {{"systems": ["G", "R"]}}}}"#),
                ErrorCode::InvalidValue,
                "gnss.systems[1]",
            ),
            (
                format!(r#"{{"model": "clock_bias", "dimension": 3, {gnss}, "gnss": {{"elevation_mask_deg": 95}}}}"#),
                ErrorCode::InvalidValue,
                "gnss.elevation_mask_deg",
            ),
            (
                format!(
                    r#"{{"model": "clock_bias", "dimension": 3, {gnss}, "gnss": {{"reference_time": {{"week": 1710, "tow_s": 604800}}}}}}"#
                ),
                ErrorCode::InvalidValue,
                "gnss.reference_time.tow_s",
            ),
        ] {
            assert_eq!(refusal(&json), (code, path.to_string()), "{json}");
        }
        let ok =
            session(r#"{"model": "clock_bias", "dimension": 3, "input": "gnss", "gnss": {"systems": ["C", "G"]}}"#);
        assert_eq!(ok.unwrap().gnss.unwrap().options.systems, [gnss::System::Gps, gnss::System::BeiDou]);
    }

    #[test]
    fn each_session_takes_only_its_own_input() {
        let epochs = session(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
        let context = InputContext::default();
        let e = epochs.apply_observations(ObservationInput::Rtcm(GMSD7), &context).unwrap_err();
        assert_eq!((e.code(), e.path()), (ErrorCode::WrongInput, "input".to_string()));
        let e = epochs.apply_navigation(NavigationInput::Rinex(GMSD7_NAV), &context).unwrap_err();
        assert_eq!(e.code(), ErrorCode::WrongInput);
        let e = gmsd7().apply(&[]).unwrap_err();
        assert_eq!((e.code(), e.path()), (ErrorCode::WrongInput, "input".to_string()));
    }

    /// The reduced epochs of the RINEX file, posted as raw JSON pseudoranges: the same fixes.
    #[test]
    fn raw_json_pseudoranges_give_the_fixes_of_the_rinex_file_they_come_from() {
        let context = InputContext::default();
        let mut by_rinex = gmsd7();
        by_rinex.process_navigation(NavigationInput::Rinex(GMSD7_NAV), &context).unwrap();
        let mut by_json = by_rinex.clone();
        let rinex = by_rinex.process_observations(ObservationInput::Rinex(GMSD7_RINEX_GZ), &context).unwrap().reply;
        assert_eq!((rinex.fixes.len(), rinex.dropped.len()), (256, 1));
        assert_eq!(rinex.dropped[0].reason, DropReason::NoSatellites, "{:?}", rinex.dropped[0]);
        assert_eq!(rinex.dropped[0].line, Some(40));
        let text = gnss::text_of(GMSD7_RINEX_GZ, "", usize::MAX).unwrap();
        let obs = Observations::parse(&text).unwrap();
        let epochs = obs
            .epochs
            .iter()
            .map(|e| wire::RawEpoch {
                time: (e.time.week() % 2 == 0).then(|| wire::WeekTow { week: e.time.week(), tow_s: e.time.tow() }),
                gps_time_s: (e.time.week() % 2 == 1).then(|| e.time.seconds()),
                observations: wire::SatelliteMap(
                    e.pseudoranges
                        .iter()
                        .map(|p| {
                            let o = wire::RawObservation {
                                pseudorange_m: p.range_m,
                                doppler_hz: p.doppler_hz,
                                cn0_dbhz: p.cn0_dbhz,
                            };
                            (p.sat.to_string(), o)
                        })
                        .chain([(
                            "R01".to_string(),
                            wire::RawObservation { pseudorange_m: 2e7, doppler_hz: None, cn0_dbhz: None },
                        )])
                        .collect(),
                ),
            })
            .collect();
        let batch = wire::RawBatch { epochs };
        let json = by_json.process_observations(ObservationInput::Json(&batch), &context).unwrap().reply;
        // The RINEX header's approximate position seeds the first snapshot there, the JSON's
        // first snapshot starts from the Earth's centre: both converge to 1e-4 m, which moves the
        // elevations, hence the satellites' σ, at round-off. The first epoch has 4 satellites,
        // too few for the Riccati observer's embedding (5 unknowns): its cold-start fix along the
        // unobserved direction is set by the prior and moves kilometres for a 1e-16 change of a
        // weight, and the second stage engaged from it by centimetres — well inside its σ.
        assert_eq!(json.fixes.len(), rinex.fixes.len());
        for (a, b) in json.fixes.iter().zip(&rinex.fixes) {
            assert_eq!((a.t, &a.satellites_used), (b.t, &b.satellites_used));
            let d = (0..3).map(|k| (a.position[k] - b.position[k]).powi(2)).sum::<f64>().sqrt();
            let sigma = a.sigma.position.iter().map(|s| s * s).sum::<f64>().sqrt();
            assert!(
                d < 0.02 * sigma && (a.clock_bias - b.clock_bias).abs() < 0.02 * sigma,
                "{}: {d} m, σ {sigma} m",
                a.t
            );
        }
        assert_eq!(json.dropped[0].path.as_deref(), Some("epochs[0]"));
        assert!(json.warnings.iter().any(|w| w.contains("observations of R")), "{:?}", json.warnings);
        let info = by_json.gnss_info().unwrap();
        assert_eq!((info.epochs_reduced, info.epochs_dropped, info.ephemerides), (256, 1, 15));
        // Too many epochs for the request: refused whole.
        let tight = InputContext { max_epochs: 100, ..context };
        let e = gmsd7().apply_observations(ObservationInput::Json(&batch), &tight).unwrap_err();
        assert_eq!(e, SessionError::TooManyEpochs { got: 257, limit: 100 });
    }

    #[test]
    fn raw_json_is_checked_value_by_value_and_refused_whole() {
        let context = InputContext::default();
        let s = gmsd7();
        let check = |json: &str, code: ErrorCode, path: &str| {
            let batch: wire::RawBatch = wire::decode(json).unwrap();
            let e = s.apply_observations(ObservationInput::Json(&batch), &context).unwrap_err();
            assert_eq!((e.code(), e.path()), (code, path.to_string()), "{json}: {e}");
        };
        let g = r#"{"pseudorange_m": 2.1e7}"#;
        check(
            &format!(r#"{{"epochs": [{{"observations": {{"G05": {g}}}}}]}}"#),
            ErrorCode::InvalidField,
            "epochs[0].time",
        );
        check(
            r#"{"epochs": [{"gps_time_s": 1e9, "time": {"week": 1, "tow_s": 0}, "observations": {}}]}"#,
            ErrorCode::InvalidField,
            "epochs[0].time",
        );
        check(
            &format!(r#"{{"epochs": [{{"gps_time_s": 1e9, "observations": {{"G05": {g}, "G05": {g}}}}}]}}"#),
            ErrorCode::DuplicateSatellite,
            "epochs[0].observations.G05",
        );
        check(
            &format!(r#"{{"epochs": [{{"gps_time_s": 1e9, "observations": {{"X05": {g}}}}}]}}"#),
            ErrorCode::InvalidValue,
            "epochs[0].observations.X05",
        );
        check(
            r#"{"epochs": [{"gps_time_s": 1e9, "observations": {"G05": {"pseudorange_m": 12}}}]}"#,
            ErrorCode::InvalidValue,
            "epochs[0].observations.G05.pseudorange_m",
        );
        check(
            r#"{"epochs": [{"gps_time_s": 1e9, "observations": {"G05": {"pseudorange_m": 2.1e7, "cn0_dbhz": -3}}}]}"#,
            ErrorCode::InvalidValue,
            "epochs[0].observations.G05.cn0_dbhz",
        );
        check(
            r#"{"epochs": [{"gps_time_s": 1e9, "observations": {}}, {"gps_time_s": 1e9, "observations": {}}]}"#,
            ErrorCode::NonMonotonicTime,
            "epochs[1].gps_time_s",
        );
        check(
            r#"{"epochs": [{"time": {"week": 1710, "tow_s": -1}, "observations": {}}]}"#,
            ErrorCode::InvalidValue,
            "epochs[0].time.tow_s",
        );
    }

    /// Without `reference_time` or navigation data, the caller's clock dates the stream, and the
    /// reply says so once; navigation data with full dates date it otherwise.
    #[test]
    fn a_stream_is_dated_by_the_navigation_data_else_by_the_clock() {
        let undated = || {
            session(r#"{"model": "clock_bias", "dimension": 3, "input": "gnss", "gnss": {"beidou_msm_time": "gps"}}"#)
                .unwrap()
        };
        let now = GpsTime::from_calendar(2012, 10, 14, 1, 0, 0.0);
        let context = InputContext { now: Some(now), ..InputContext::default() };
        let mut s = undated();
        let first = s.process_observations(ObservationInput::Rtcm(&GMSD7[..50_000]), &context).unwrap().reply;
        assert_eq!(
            first.warnings.iter().filter(|w| w.contains("dated by the clock (week 1710, 2012-10-14)")).count(),
            1
        );
        let rest = s.process_observations(ObservationInput::Rtcm(&GMSD7[50_000..]), &context).unwrap().reply;
        assert!(!rest.warnings.iter().any(|w| w.contains("dated by the clock")), "{:?}", rest.warnings);
        assert_eq!(first.fixes.len() + rest.fixes.len(), 76);
        // No clock, no reference, no navigation data: nothing can be dated, and the reply says why.
        let mut s = undated();
        let reply = s.process_observations(ObservationInput::Rtcm(GMSD7), &InputContext::default()).unwrap().reply;
        assert!(reply.fixes.is_empty() && reply.dropped.is_empty());
        assert!(reply.rtcm.unwrap().undated_messages > 1000);
        assert!(reply.warnings.iter().any(|w| w.contains("could not be dated")), "{:?}", reply.warnings);
        // The navigation file's dates win over a wrong clock.
        let mut s = undated();
        s.process_navigation(NavigationInput::Rinex(GMSD7_NAV), &context).unwrap();
        let wrong = InputContext { now: Some(GpsTime::from_calendar(2026, 12, 16, 0, 0, 0.0)), ..context };
        let reply = s.process_observations(ObservationInput::Rtcm(GMSD7), &wrong).unwrap().reply;
        assert_eq!(reply.fixes.len(), 257);
        assert_eq!(s.gnss_info().unwrap().reference_time.map(|w| w.week), Some(1710));
    }

    /// Observations before their ephemerides: dropped with the reason, then fixes start as soon
    /// as the navigation data arrive — whatever the chunking.
    #[test]
    fn epochs_before_their_ephemerides_are_dropped_and_fixes_start_when_they_come() {
        let context = InputContext::default();
        let mut s = gmsd7();
        let first = s.process_observations(ObservationInput::Rtcm(&GMSD7[..40_000]), &context).unwrap().reply;
        assert!(first.fixes.is_empty());
        assert!(!first.dropped.is_empty());
        // No ephemeris at all at first, then too few for a solution.
        assert_eq!(first.dropped[0].reason, DropReason::NoEphemeris);
        assert!(first.dropped[0].message.contains("no healthy ephemeris"), "{}", first.dropped[0].message);
        let last = first.dropped.last().unwrap();
        assert_eq!(last.reason, DropReason::NoPosition, "{}", last.message);
        let rtcm = first.rtcm.unwrap();
        assert_eq!((rtcm.bytes, rtcm.crc_errors), (40_000, 0));
        assert!(rtcm.pending_bytes > 0 && rtcm.unknown_messages > 0, "{rtcm:?}");
        s.process_navigation(NavigationInput::Rinex(GMSD7_NAV), &context).unwrap();
        let rest = s.process_observations(ObservationInput::Rtcm(&GMSD7[40_000..]), &context).unwrap().reply;
        assert!(rest.dropped.is_empty(), "{:?}", rest.dropped);
        assert_eq!(first.dropped.len() + rest.fixes.len(), 257);
        assert!(rest.warnings.iter().any(|w| w.contains("Klobuchar")), "{:?}", rest.warnings);
        // The stream's own 1019s were merged as repeats of the file's.
        assert_eq!(s.gnss_info().unwrap().ephemerides, 15);
    }
}
