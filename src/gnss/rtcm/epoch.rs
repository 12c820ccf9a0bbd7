//! One observation epoch out of the several messages that carry it (RTCM 10403.3 §3.5.16
//! DF393 "multiple message bit", §3.5.2 DF005 "synchronous GNSS flag": 1 = more messages of
//! the same epoch follow, 0 = this is the last one).
//!
//! An epoch is complete when a message of its time arrives with the bit clear, or when a
//! message of a later time arrives (then the earlier epoch is emitted as it is: a lost
//! closing message costs one epoch of latency, not the epoch). A message older than, or of
//! the same time as, an epoch already emitted is counted as stale and dropped, so epochs
//! come out strictly in time order (the reducer and the observer need increasing times).
//!
//! The epoch is given two ways: the crate's [`ObsEpoch`] (the first-frequency code
//! pseudorange per GPS, Galileo and BeiDou satellite, chosen by the same code preference as
//! the RINEX reader, [`code_preference`]), which the reducer takes unchanged; and every
//! signal with its phase range, Doppler, C/N0 and lock time ([`SignalObservation`]), which
//! `ObsEpoch` has no room for — QZSS included, which the crate's `System` does not know.

use super::super::obs::{ObsEpoch, Pseudorange, code_preference};
use super::super::time::GpsTime;
use super::{Constellation, RtcmSat};
use crate::persist::{Layout, Persist, PersistError, Reader, Writer, persist_struct};

/// One signal of one satellite at one epoch, in physical units (from an MSM cell or a
/// 1002/1004 satellite block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalObservation {
    /// Satellite.
    pub sat: RtcmSat,
    /// MSM signal id (DF395 bit; for 1002/1004 the MSM id of the same signal).
    pub signal_id: u8,
    /// RINEX 3 band and attribute (`"1C"`), `None` for an id reserved in the 10403.3 tables.
    pub code: Option<&'static str>,
    /// Pseudorange (m).
    pub pseudorange_m: Option<f64>,
    /// Phase range (m): carrier phase times the wavelength, with the rough range's integer
    /// milliseconds (so it is close to the pseudorange).
    pub phase_range_m: Option<f64>,
    /// Phase-range rate (m/s), RTCM's Doppler (MSM5/7: DF399 + DF404): positive when the range
    /// grows; RINEX's Doppler in Hz is −this/λ ([`Self::doppler_hz`]).
    pub doppler_m_per_s: Option<f64>,
    /// Carrier-to-noise ratio (dB-Hz).
    pub cnr_dbhz: Option<f64>,
    /// The lock time indicator as sent (DF402, DF407, or DF013/DF019 for 1002/1004).
    pub lock_time_indicator: u16,
    /// The minimum continuous lock time it stands for (ms), `None` for a reserved value.
    pub min_lock_time_ms: Option<u32>,
    /// DF420 half-cycle ambiguity indicator.
    pub half_cycle_ambiguity: bool,
    /// The carrier frequency of the band (Hz), when known.
    pub carrier_frequency_hz: Option<f64>,
}

impl SignalObservation {
    /// The carrier wavelength (m).
    pub fn wavelength_m(&self) -> Option<f64> {
        self.carrier_frequency_hz.map(|f| super::super::ephemeris::SPEED_OF_LIGHT_M_PER_S / f)
    }

    /// Carrier phase in cycles (RINEX `L`).
    pub fn phase_cycles(&self) -> Option<f64> {
        Some(self.phase_range_m? / self.wavelength_m()?)
    }

    /// Doppler in Hz (RINEX `D`: positive for an approaching satellite).
    pub fn doppler_hz(&self) -> Option<f64> {
        Some(-self.doppler_m_per_s? / self.wavelength_m()?)
    }
}

/// What closed an epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Completion {
    /// A message of its time with the multiple-message bit clear (DF393 / DF005 = 0).
    LastMessage,
    /// A message of a later time.
    LaterMessage,
    /// The end of the stream ([`EpochAssembler::finish`]).
    EndOfStream,
}

/// One assembled epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct RtcmEpoch {
    /// Receive time (receiver clock), GPS time.
    pub time: GpsTime,
    /// DF003 of the first message.
    pub station_id: u16,
    /// The epoch as the RINEX reader gives it: first-frequency pseudoranges of the GPS,
    /// Galileo and BeiDou satellites, sorted; `line` is the ordinal (1-based) of the epoch's
    /// first frame in the stream, `flag` 0.
    pub obs: ObsEpoch,
    /// Every signal of every message of the epoch, sorted by satellite then signal id.
    pub signals: Vec<SignalObservation>,
    /// The message numbers that made it, in arrival order.
    pub message_types: Vec<u16>,
    /// What closed it.
    pub completion: Completion,
}

/// What one message brings to an epoch.
#[derive(Clone, Copy, Debug)]
pub struct EpochPart<'a> {
    /// The epoch (GPS time).
    pub time: GpsTime,
    /// DF003.
    pub station_id: u16,
    /// DF002.
    pub message_type: u16,
    /// DF393 / DF005: more messages of this epoch follow.
    pub multiple_message: bool,
    /// Its signals (empty for a header-only MSM, which still closes an epoch).
    pub signals: &'a [SignalObservation],
    /// The message's frame ordinal in the stream (1-based).
    pub frame: usize,
}

/// An epoch being gathered.
#[derive(Clone, Debug)]
struct Pending {
    time_ms: i64,
    time: GpsTime,
    station_id: u16,
    first_frame: usize,
    signals: Vec<SignalObservation>,
    message_types: Vec<u16>,
}

/// Gathers the messages of each epoch (RTCM 10403.3 DF393 / DF005).
#[derive(Clone, Debug, Default)]
pub struct EpochAssembler {
    pending: Option<Pending>,
    last_emitted_ms: Option<i64>,
    stale_messages: u64,
}

/// Milliseconds since the GPS origin (RTCM epoch times are whole milliseconds).
pub(crate) fn time_ms(t: GpsTime) -> i64 {
    (t.seconds_since(GpsTime::new(0, 0.0)) * 1000.0).round() as i64
}

impl EpochAssembler {
    /// Nothing gathered yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Messages dropped because an epoch of their time or later had already been emitted.
    pub fn stale_messages(&self) -> u64 {
        self.stale_messages
    }

    /// Add one message's part of an epoch. Completed epochs are pushed to `out` in time order.
    pub fn push(&mut self, part: EpochPart<'_>, out: &mut Vec<RtcmEpoch>) {
        let EpochPart { time, station_id, message_type, multiple_message, signals, frame } = part;
        let ms = time_ms(time);
        if self.last_emitted_ms.is_some_and(|last| ms <= last) {
            self.stale_messages += 1;
            return;
        }
        if let Some(p) = &self.pending
            && ms > p.time_ms
        {
            out.extend(self.emit(Completion::LaterMessage));
        }
        let p = self.pending.get_or_insert_with(|| Pending {
            time_ms: ms,
            time,
            station_id,
            first_frame: frame,
            signals: Vec::new(),
            message_types: Vec::new(),
        });
        p.signals.extend_from_slice(signals);
        p.message_types.push(message_type);
        if !multiple_message {
            out.extend(self.emit(Completion::LastMessage));
        }
    }

    /// The stream has ended: the epoch being gathered, if any, as it is.
    pub fn finish(&mut self) -> Option<RtcmEpoch> {
        self.emit(Completion::EndOfStream)
    }

    fn emit(&mut self, completion: Completion) -> Option<RtcmEpoch> {
        let mut p = self.pending.take()?;
        self.last_emitted_ms = Some(p.time_ms);
        p.signals.sort_by_key(|s| (s.sat, s.signal_id));
        p.signals.dedup_by_key(|s| (s.sat, s.signal_id));
        Some(RtcmEpoch {
            time: p.time,
            station_id: p.station_id,
            obs: first_frequency(p.time, p.first_frame, &p.signals),
            signals: p.signals,
            message_types: p.message_types,
            completion,
        })
    }
}

/// The `ObsEpoch` of sorted signals: per GPS/Galileo/BeiDou satellite the pseudorange (with
/// the Doppler and C/N0 of the same signal) of the most preferred code present ([`code_preference`] of RINEX 3.04: C1C, C1W, C1P; C1C, C1X,
/// C1B; C2I, C2X, C2Q).
pub fn first_frequency(time: GpsTime, line: usize, signals: &[SignalObservation]) -> ObsEpoch {
    let mut pseudoranges = Vec::new();
    let mut start = 0;
    while start < signals.len() {
        let sat = signals[start].sat;
        let end = start + signals[start..].iter().take_while(|s| s.sat == sat).count();
        if let (Some(id), true) = (sat.sat_id(), sat.constellation != Constellation::Qzss) {
            let best = code_preference(id.system, 3.04).iter().find_map(|wanted| {
                signals[start..end]
                    .iter()
                    .find(|s| s.code.is_some_and(|c| wanted[1..] == *c) && s.pseudorange_m.is_some())
            });
            if let Some(s) = best
                && let Some(range_m) = s.pseudorange_m
            {
                pseudoranges.push(Pseudorange { sat: id, range_m, doppler_hz: s.doppler_hz(), cn0_dbhz: s.cnr_dbhz });
            }
        }
        start = end;
    }
    pseudoranges.sort_by_key(|p| p.sat);
    ObsEpoch { time, line, flag: 0, pseudoranges }
}

// Snapshots (`crate::persist`): an epoch still being assembled.
persist_struct!([] Pending { time_ms, time, station_id, first_frame, signals, message_types });
persist_struct!([] EpochAssembler { pending, last_emitted_ms, stale_messages });

/// By hand for `code`, a `&'static str` of the signal tables: written as its text and read back
/// as the table's own string.
impl Persist for SignalObservation {
    fn save(&self, w: &mut Writer) {
        let Self {
            sat,
            signal_id,
            code,
            pseudorange_m,
            phase_range_m,
            doppler_m_per_s,
            cnr_dbhz,
            lock_time_indicator,
            min_lock_time_ms,
            half_cycle_ambiguity,
            carrier_frequency_hz,
        } = self;
        sat.save(w);
        signal_id.save(w);
        code.map(str::to_string).save(w);
        pseudorange_m.save(w);
        phase_range_m.save(w);
        doppler_m_per_s.save(w);
        cnr_dbhz.save(w);
        lock_time_indicator.save(w);
        min_lock_time_ms.save(w);
        half_cycle_ambiguity.save(w);
        carrier_frequency_hz.save(w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let sat = RtcmSat::load(r)?;
        let signal_id = u8::load(r)?;
        let code = match Option::<String>::load(r)? {
            None => None,
            Some(text) => {
                Some(super::msm::signal_code(&text).ok_or_else(|| r.error(format!("{text:?} is not a signal code")))?)
            }
        };
        Ok(Self {
            sat,
            signal_id,
            code,
            pseudorange_m: Persist::load(r)?,
            phase_range_m: Persist::load(r)?,
            doppler_m_per_s: Persist::load(r)?,
            cnr_dbhz: Persist::load(r)?,
            lock_time_indicator: Persist::load(r)?,
            min_lock_time_ms: Persist::load(r)?,
            half_cycle_ambiguity: Persist::load(r)?,
            carrier_frequency_hz: Persist::load(r)?,
        })
    }

    fn layout(l: &mut Layout) {
        l.name("SignalObservation");
        RtcmSat::layout(l);
        for field in ["signal_id u8", "code Option<String>", "pseudorange_m", "phase_range_m", "doppler_m_per_s"] {
            l.name(field);
        }
        for field in ["cnr_dbhz", "lock_time_indicator u16", "min_lock_time_ms Option<u32>", "half_cycle_ambiguity"] {
            l.name(field);
        }
        l.name("carrier_frequency_hz");
    }
}
