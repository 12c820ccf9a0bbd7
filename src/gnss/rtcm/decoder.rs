//! The whole path from byte chunks to epochs and ephemerides, with one week reference and
//! every counter: [`Framer`] → [`decode_message`] → [`EpochAssembler`] and
//! [`BroadcastEphemeris::to_ephemeris`]. Still pure: the caller brings the bytes and, if it
//! has one, the time (RTCM 10403.3 gives MSMs only a time of week; see the module doc of
//! [`super`]).

use std::collections::BTreeMap;

use super::super::nav::{Ephemeris, Navigation};
use super::super::time::{GpsTime, SECONDS_PER_WEEK, gps_minus_utc_s};
use super::epoch::{EpochAssembler, EpochPart, RtcmEpoch, SignalObservation, time_ms};
use super::{Constellation, Framer, FramerStats, Message, MsmHeader, RtcmError, StationArp, decode_message};
use crate::persist::{persist_enum, persist_struct};

/// The time scale of the BeiDou MSM epoch time (DF427).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BeiDouMsmTime {
    /// BDT, as RTCM 10403.3 defines DF427 (GPS = BDT + 14 s).
    #[default]
    Bdt,
    /// GPS time: what some receivers wrote before the BeiDou MSMs were final (the 2012
    /// Trimble NetR9 recording in `fixtures/rtcm/` tags its BeiDou MSMs with the GPS time of
    /// week of the epoch they belong to).
    Gps,
}

/// How to decode a stream.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DecoderOptions {
    /// A time near the stream's (within half a week): dates MSM epochs before any Galileo or
    /// BeiDou ephemeris has, and resolves the 10-bit GPS/QZSS ephemeris week.
    pub reference_time: Option<GpsTime>,
    /// The time scale of DF427.
    pub beidou_msm_time: BeiDouMsmTime,
}

/// What a [`StreamDecoder`] hands out.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// A complete epoch.
    Epoch(Box<RtcmEpoch>),
    /// An ephemeris not seen before (same satellite, t_oe, IODE and Galileo clock: repeated
    /// broadcasts are not handed out again); `line` is the frame ordinal.
    Ephemeris(Box<Ephemeris>),
    /// A 1005/1006.
    Station(StationArp),
    /// A message with a good CRC that could not be decoded or used (the frame ordinal and
    /// message number with the error).
    Rejected {
        /// Frame ordinal (1-based).
        frame: usize,
        /// DF002, when there was one.
        message_type: Option<u16>,
        /// Why.
        error: RtcmError,
    },
}

/// The decoder's counters (beyond the framer's).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// The framer's counters.
    pub framer: FramerStats,
    /// Intact frames of message numbers not decoded, by number.
    pub unsupported_by_type: BTreeMap<u16, u64>,
    /// Decoded messages by number.
    pub decoded_by_type: BTreeMap<u16, u64>,
    /// Messages with a good CRC that failed to decode or convert, by number.
    pub rejected_by_type: BTreeMap<u16, u64>,
    /// Epochs emitted.
    pub epochs: u64,
    /// Observation messages dropped for coming after their epoch was emitted.
    pub stale_messages: u64,
    /// Observation messages dropped for want of a week reference.
    pub undated_messages: u64,
    /// New ephemerides handed out.
    pub ephemerides: u64,
    /// Ephemerides that repeated one already handed out.
    pub repeated_ephemerides: u64,
}

/// Keep at most this many ephemerides per satellite (the latest t_oe), so that memory stays
/// bounded on an endless stream (a satellite uploads a new one every 2 h at most).
pub const EPHEMERIDES_PER_SATELLITE: usize = 8;

/// Bytes in, epochs, ephemerides and station positions out.
#[derive(Clone, Debug)]
pub struct StreamDecoder {
    options: DecoderOptions,
    framer: Framer,
    assembler: EpochAssembler,
    /// The latest dated time: the hint, then epochs and absolute-week ephemerides.
    reference: Option<GpsTime>,
    ephemerides: Vec<Ephemeris>,
    station: Option<StationArp>,
    frames: usize,
    stats: DecoderStats,
    /// Scratch for one frame's events (frames are handed out by a callback).
    scratch: Vec<(usize, Result<Message, RtcmError>, Option<u16>)>,
}

/// The instant ≡ `ms` (mod `period_ms`) nearest `reference_ms`.
fn nearest_ms(reference_ms: i64, ms: i64, period_ms: i64) -> i64 {
    let base = reference_ms.div_euclid(period_ms) * period_ms + ms.rem_euclid(period_ms);
    let half = period_ms / 2;
    if base - reference_ms > half {
        base - period_ms
    } else if reference_ms - base > half {
        base + period_ms
    } else {
        base
    }
}

fn from_ms(ms: i64) -> GpsTime {
    GpsTime::new(ms.div_euclid(1000), ms.rem_euclid(1000) as f64 / 1000.0)
}

/// The GPS time of an MSM header's epoch, given a reference within half a week (half a day
/// for GLONASS without its day of week).
pub fn msm_epoch_time(header: &MsmHeader, reference: GpsTime, beidou: BeiDouMsmTime) -> GpsTime {
    let week_ms = SECONDS_PER_WEEK * 1000;
    let reference_ms = time_ms(reference);
    let tow_ms = i64::from(header.epoch_time_ms);
    let ms = match header.constellation {
        Some(Constellation::BeiDou) if beidou == BeiDouMsmTime::Bdt => {
            nearest_ms(reference_ms, tow_ms + 14_000, week_ms)
        }
        Some(_) => nearest_ms(reference_ms, tow_ms, week_ms),
        None => {
            // GLONASS time = UTC(SU) + 3 h; GPS = UTC + leap seconds (DF416, DF034).
            let leap_ms = i64::from(gps_minus_utc_s(reference)) * 1000;
            let day_ms = 86_400_000;
            match header.glonass_day_of_week {
                Some(dow @ 0..=6) => {
                    nearest_ms(reference_ms, i64::from(dow) * day_ms + tow_ms - 3 * 3_600_000 + leap_ms, week_ms)
                }
                _ => nearest_ms(reference_ms, tow_ms - 3 * 3_600_000 + leap_ms, day_ms),
            }
        }
    };
    from_ms(ms)
}

impl StreamDecoder {
    /// A decoder with nothing seen.
    pub fn new(options: DecoderOptions) -> Self {
        Self {
            options,
            framer: Framer::new(),
            assembler: EpochAssembler::new(),
            reference: options.reference_time,
            ephemerides: Vec::new(),
            station: None,
            frames: 0,
            stats: DecoderStats::default(),
            scratch: Vec::new(),
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> DecoderStats {
        let mut stats = self.stats.clone();
        stats.framer = self.framer.stats().clone();
        stats.stale_messages = self.assembler.stale_messages();
        stats
    }

    /// The time MSM times of week and 10-bit ephemeris weeks are dated against: the caller's
    /// hint, then the latest epoch or dated ephemeris; `None` until one is known.
    pub fn reference_time(&self) -> Option<GpsTime> {
        self.reference
    }

    /// Date the stream from `t` (within half a week of it) if nothing dates it yet: a caller
    /// that learns the time later (navigation data with full dates, a clock) hands it over
    /// before the next chunk. A reference already held is kept.
    pub fn suggest_reference_time(&mut self, t: GpsTime) {
        self.reference.get_or_insert(t);
    }

    /// Bytes held for a frame not yet complete (the start of a frame split across chunks).
    pub fn pending_bytes(&self) -> usize {
        self.framer.pending_len()
    }

    /// The last station position received.
    pub fn station(&self) -> Option<StationArp> {
        self.station
    }

    /// The ephemerides received so far as a navigation "file" for the reducer (sorted by
    /// satellite then t_oe; no Klobuchar coefficients: RTCM 3 does not carry them).
    pub fn navigation(&self) -> Navigation {
        let mut ephemerides = self.ephemerides.clone();
        ephemerides.sort_by(|a, b| a.sat.cmp(&b.sat).then(a.toe.seconds_since(b.toe).total_cmp(&0.0)));
        Navigation { version: 0.0, klobuchar: None, leap_seconds: None, ephemerides }
    }

    /// Take the next chunk of the stream; returns what it completed, in stream order.
    pub fn push(&mut self, chunk: &[u8]) -> Vec<Event> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut frames = self.frames;
        self.framer.push(chunk, |frame| {
            frames += 1;
            scratch.push((frames, decode_message(frame.payload()), frame.message_type()));
        });
        self.frames = frames;
        let mut events = Vec::new();
        for (frame, message, message_type) in scratch.drain(..) {
            self.handle(frame, message, message_type, &mut events);
        }
        self.scratch = scratch;
        events
    }

    /// The stream has ended: the unfinished frame is dropped and the epoch being gathered is
    /// handed out as it is.
    pub fn finish(&mut self) -> Vec<Event> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut frames = self.frames;
        self.framer.finish(|frame| {
            frames += 1;
            scratch.push((frames, decode_message(frame.payload()), frame.message_type()));
        });
        self.frames = frames;
        let mut events = Vec::new();
        for (frame, message, message_type) in scratch.drain(..) {
            self.handle(frame, message, message_type, &mut events);
        }
        self.scratch = scratch;
        if let Some(epoch) = self.assembler.finish() {
            self.stats.epochs += 1;
            events.push(Event::Epoch(Box::new(epoch)));
        }
        events
    }

    fn reject(&mut self, frame: usize, message_type: Option<u16>, error: RtcmError, events: &mut Vec<Event>) {
        *self.stats.rejected_by_type.entry(message_type.unwrap_or(0)).or_default() += 1;
        events.push(Event::Rejected { frame, message_type, error });
    }

    fn handle(
        &mut self,
        frame: usize,
        message: Result<Message, RtcmError>,
        message_type: Option<u16>,
        events: &mut Vec<Event>,
    ) {
        let message = match message {
            Ok(m) => m,
            Err(RtcmError::Unsupported { message_type }) => {
                *self.stats.unsupported_by_type.entry(message_type).or_default() += 1;
                return;
            }
            Err(error) => return self.reject(frame, message_type, error, events),
        };
        let message_type = message_type.unwrap_or(0);
        *self.stats.decoded_by_type.entry(message_type).or_default() += 1;
        match message {
            Message::Msm(m) => {
                let signals = m.observations();
                self.observe(frame, &m.header, &signals, events);
            }
            Message::MsmHeaderOnly(h) => self.observe(frame, &h, &[], events),
            Message::Legacy(l) => {
                let Some(reference) = self.reference else {
                    self.stats.undated_messages += 1;
                    return;
                };
                let week_ms = SECONDS_PER_WEEK * 1000;
                let time = from_ms(nearest_ms(time_ms(reference), i64::from(l.tow_ms), week_ms));
                let signals = l.observations();
                let part = EpochPart {
                    time,
                    station_id: l.station_id,
                    message_type,
                    multiple_message: l.synchronous,
                    signals: &signals,
                    frame,
                };
                self.assemble(part, events);
            }
            Message::Ephemeris(e) => match e.to_ephemeris(self.reference) {
                Ok(mut eph) => {
                    eph.line = frame;
                    if self.reference.is_none() {
                        self.reference = Some(eph.toe);
                    }
                    self.store(eph, events);
                }
                Err(error) => self.reject(frame, Some(message_type), error, events),
            },
            Message::Station(s) => {
                self.station = Some(s);
                events.push(Event::Station(s));
            }
        }
    }

    fn observe(&mut self, frame: usize, header: &MsmHeader, signals: &[SignalObservation], events: &mut Vec<Event>) {
        let Some(reference) = self.reference else {
            self.stats.undated_messages += 1;
            return;
        };
        let time = msm_epoch_time(header, reference, self.options.beidou_msm_time);
        let part = EpochPart {
            time,
            station_id: header.station_id,
            message_type: header.message_type,
            multiple_message: header.multiple_message,
            signals,
            frame,
        };
        self.assemble(part, events);
    }

    fn assemble(&mut self, part: EpochPart<'_>, events: &mut Vec<Event>) {
        let mut out = Vec::new();
        self.assembler.push(part, &mut out);
        for epoch in out {
            self.reference = Some(epoch.time);
            self.stats.epochs += 1;
            events.push(Event::Epoch(Box::new(epoch)));
        }
    }

    fn store(&mut self, eph: Ephemeris, events: &mut Vec<Event>) {
        let same = |e: &Ephemeris| {
            e.sat == eph.sat && e.toe == eph.toe && e.iode == eph.iode && e.galileo_clock == eph.galileo_clock
        };
        if self.ephemerides.iter().any(same) {
            self.stats.repeated_ephemerides += 1;
            return;
        }
        self.stats.ephemerides += 1;
        self.ephemerides.push(eph.clone());
        let of_sat = self.ephemerides.iter().filter(|e| e.sat == eph.sat).count();
        if of_sat > EPHEMERIDES_PER_SATELLITE {
            let oldest = self
                .ephemerides
                .iter()
                .enumerate()
                .filter(|(_, e)| e.sat == eph.sat)
                .min_by(|a, b| a.1.toe.seconds_since(b.1.toe).total_cmp(&0.0))
                .map(|(i, _)| i);
            if let Some(i) = oldest {
                self.ephemerides.remove(i);
            }
        }
        events.push(Event::Ephemeris(Box::new(eph)));
    }
}

// Snapshots (`crate::persist`): what a decoder keeps between chunks. `scratch` is emptied by
// every call that fills it.
persist_enum!([] BeiDouMsmTime { 0 => Bdt, 1 => Gps });
persist_struct!([] DecoderOptions { reference_time, beidou_msm_time });
persist_struct!([] DecoderStats {
    framer, unsupported_by_type, decoded_by_type, rejected_by_type, epochs, stale_messages, undated_messages,
    ephemerides, repeated_ephemerides,
});
persist_struct!([] StreamDecoder { options, framer, assembler, reference, ephemerides, station, frames, stats }
    scratch { scratch });
