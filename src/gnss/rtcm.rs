//! RTCM 3 (RTCM Standard 10403.3) from a byte stream to the crate's own GNSS types: bytes in,
//! typed messages, [`Ephemeris`](super::Ephemeris) records and [`ObsEpoch`](super::ObsEpoch)
//! epochs out. Pure: no I/O, no clock, no async; malformed input is a named [`RtcmError`] or
//! a counter, never a panic.
//!
//! ```text
//! chunks ──► Framer (§4: 0xD3, length, CRC-24Q, resync) ──► decode_message (§3.5)
//!        ──► MSM4–7 / 1002 / 1004 ──► EpochAssembler (multiple-message bit) ──► RtcmEpoch { obs: ObsEpoch, signals }
//!        ──► 1019 / 1042 / 1044 / 1045 / 1046 ──► BroadcastEphemeris::to_ephemeris ──► nav::Ephemeris
//!        ──► 1005 / 1006 ──► StationArp
//! StreamDecoder = all of the above with a week reference and counters.
//! ```
//!
//! - [`framer`]: frames out of arbitrary chunks (§4, Table 4-1), bounded to one frame of memory.
//! - [`crc`]: CRC-24Q (§4).
//! - [`msm`]: Multiple Signal Messages 4–7 of GPS (1074–1077), Galileo (1094–1097), QZSS
//!   (1114–1117) and BeiDou (1124–1127) (§3.5.16, Tables 3.5-78 to 3.5-91), signal ids to
//!   RINEX codes (Tables 3.5-91, 3.5-99, 3.5-105, 3.5-108); the headers of the other MSMs.
//! - [`legacy`]: GPS L1/L2 observables 1002 and 1004 (§3.5.2, Tables 3.5-2 to 3.5-5).
//! - [`ephemeris`]: 1019 GPS, 1042 BeiDou, 1044 QZSS, 1045 Galileo F/NAV, 1046 Galileo
//!   I/NAV (§3.5.6, §3.5.13–3.5.15) converted into [`super::Ephemeris`].
//! - [`station`]: 1005/1006 antenna reference point (§3.5.3, Tables 3.5-6, 3.5-7).
//! - [`epoch`]: assembling the messages of one epoch (DF393 / DF005) into an `ObsEpoch`.
//! - [`decoder`]: [`StreamDecoder`], the whole path with counters.
//!
//! **Why a decoder of our own, not the `rtcm-rs` crate.** `rtcm-rs` 0.11.0 (M. Håkansson,
//! MIT OR Apache-2.0, last release 2024-04-28, 11 releases since 2023-06; depends only on
//! `crc-any` and `tinyvec`, `no_std`, no unsafe) is a good message codec: it decodes every
//! 10403.4 message including MSM1–7 of all systems (with the multiple-message bit as a
//! plain field, DF393) and 1019/1042/1044/1045/1046, and it encodes them too. It is used here
//! as a dev-dependency to cross-check this decoder on the real recording. It was not taken as
//! the decoder because what this crate needs is mostly what it does not do: it finds frames
//! only in one contiguous slice (`next_msg_frame`; no state across chunks, no counters of CRC
//! errors or skipped bytes — the caller would write the framer anyway); it gives MSM fields
//! as separate rough/fine values in milliseconds, leaving the pseudorange, phase range and
//! Doppler assembly, the invalid markers, the signal-id-to-RINEX mapping and the epoch
//! assembly to the caller; its ephemerides are raw fields in semicircles with 10-bit weeks,
//! so the conversion into `nav::Ephemeris` (radians, GPS time, week roll-over, BeiDou's 14 s
//! and 1356 weeks, Galileo's data sources and BGD choice, URA/SISA in metres, RINEX health
//! layout) is ours either way; its fixed-capacity containers make every message type a
//! large value (`Message` is an enum of all of them); it keeps several ephemeris fields
//! (a_f1, a_f2, Δn, C_rs, C_rc, …) in `f32`; and it rejects a whole MSM as `Corrupt` when one
//! signal id is reserved in its table (the real QZSS 1117s of `fixtures/rtcm/` carry id 6:
//! RTKLIB and this decoder keep the other five signals). The bit-level decoding it would save
//! is the smaller part (about 1 000 of the module's 2 400 non-test lines, written here from
//! the 10403.3 tables), and a second, independent decoder is worth more as a check.
//!
//! **Time.** MSMs and 1002/1004 carry only a time of week in their system's time scale
//! (DF004 GPS, DF248 Galileo, DF427 BeiDou BDT = GPS − 14 s, DF428 QZSS; §3.5.16 Table
//! 3.5-78). The week comes from a reference (a [`GpsTime`](super::GpsTime) hint from the
//! caller, then every dated epoch and ephemeris): the time of week is put in the week that
//! lands within half a week of the reference (RTKLIB `adjweek`), so a stream that runs
//! across a week boundary rolls over correctly, and so does a 10-bit GPS/QZSS ephemeris
//! week (DF076, DF452: the 1024-week era nearest the reference). Galileo (DF289, GST week,
//! 12 bits) and BeiDou (DF489, BDT week, 13 bits) weeks are absolute and can serve as the
//! first reference. Without any reference, MSM epochs and GPS/QZSS ephemerides cannot be
//! dated and are counted, not guessed.

mod bits;
pub mod crc;
pub mod decoder;
pub mod ephemeris;
pub mod epoch;
pub mod framer;
pub mod legacy;
pub mod msm;
pub mod station;

#[cfg(test)]
mod encoder;
#[cfg(test)]
mod tests;

use std::fmt;

use super::system::{SatId, System};
use crate::persist::{persist_enum, persist_struct};

pub use decoder::{BeiDouMsmTime, DecoderOptions, DecoderStats, Event, StreamDecoder};
pub use ephemeris::BroadcastEphemeris;
pub use epoch::{Completion, EpochAssembler, EpochPart, RtcmEpoch, SignalObservation};
pub use framer::{Frame, Framer, FramerStats, MAX_FRAME_LEN};
pub use legacy::LegacyObservations;
pub use msm::{MsmHeader, MsmKind, MsmMessage, MsmSatellite, MsmSignal};
pub use station::StationArp;

/// The speed of light times 1 ms (m): the unit of MSM ranges (RTCM 10403.3 DF397–DF406 are
/// in milliseconds of light travel).
pub const RANGE_MS_M: f64 = 299_792.458;

/// An RTCM 3 message that could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RtcmError {
    /// The message has fewer bits than its fields need.
    #[error("message {message_type}: needs {bits_needed} bits, the message has {bits_available}")]
    Truncated {
        /// DF002.
        message_type: u16,
        /// Bits needed so far.
        bits_needed: usize,
        /// Bits in the message.
        bits_available: usize,
    },
    /// The message is too short to carry a message number (DF002, 12 bits).
    #[error("a message of {len} bytes has no message number")]
    NoMessageNumber {
        /// Bytes in the message.
        len: usize,
    },
    /// A message number this decoder does not decode.
    #[error("message {message_type} is not decoded")]
    Unsupported {
        /// DF002.
        message_type: u16,
    },
    /// An MSM whose satellite and signal masks give more than 64 cells (RTCM 10403.3 DF396).
    #[error("message {message_type}: {satellites} satellites × {signals} signals exceed the 64 cells of DF396")]
    TooManyCells {
        /// DF002.
        message_type: u16,
        /// Satellites in DF394.
        satellites: usize,
        /// Signals in DF395.
        signals: usize,
    },
    /// A satellite number outside its system's range (e.g. QZSS DF429 = 0).
    #[error("message {message_type}: satellite id {id} is not a satellite of the system")]
    BadSatellite {
        /// DF002.
        message_type: u16,
        /// The satellite id field.
        id: u8,
    },
    /// A GPS or QZSS time (10-bit week, or an MSM time of week) with no week reference yet.
    #[error("message {message_type}: no week reference to date it (give a reference time)")]
    NoWeekReference {
        /// DF002.
        message_type: u16,
    },
    /// An ephemeris whose orbit is not that of a GNSS satellite.
    #[error("message {message_type} of {sat}: {field} = {value} is not plausible ({why})")]
    ImplausibleEphemeris {
        /// DF002.
        message_type: u16,
        /// The satellite.
        sat: RtcmSat,
        /// The field, as RTCM 10403.3 names it.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The range expected.
        why: &'static str,
    },
}

/// The systems whose RTCM observations and ephemerides are decoded. QZSS is decoded too, but
/// the crate's [`System`] has no QZSS: its signals stay in [`RtcmEpoch::signals`] and its
/// ephemerides are not converted (see [`RtcmSat::sat_id`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Constellation {
    /// GPS (MSM 1071–1077, 1002/1004, 1019).
    Gps,
    /// Galileo (MSM 1091–1097, 1045/1046).
    Galileo,
    /// QZSS (MSM 1111–1117, 1044).
    Qzss,
    /// BeiDou (MSM 1121–1127, 1042).
    BeiDou,
}

impl Constellation {
    /// The RINEX system letter.
    pub fn letter(self) -> char {
        match self {
            Constellation::Gps => 'G',
            Constellation::Galileo => 'E',
            Constellation::Qzss => 'J',
            Constellation::BeiDou => 'C',
        }
    }

    /// The crate's system, if it evaluates this one (not QZSS).
    pub fn system(self) -> Option<System> {
        match self {
            Constellation::Gps => Some(System::Gps),
            Constellation::Galileo => Some(System::Galileo),
            Constellation::BeiDou => Some(System::BeiDou),
            Constellation::Qzss => None,
        }
    }
}

/// A satellite as RTCM numbers it, in RINEX numbering: `prn` is the MSM satellite id (DF394
/// bit position, 1–64) or the ephemeris satellite id (DF009, DF252, DF488; QZSS DF429 1–10
/// is J01–J10, PRN 193–202).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct RtcmSat {
    /// System.
    pub constellation: Constellation,
    /// Satellite number within the system (RINEX: G05, E11, J01, C19).
    pub prn: u8,
}

impl RtcmSat {
    /// The crate's satellite id (for the reducer), `None` for QZSS and numbers above 99.
    pub fn sat_id(self) -> Option<SatId> {
        let system = self.constellation.system()?;
        (1..=99).contains(&self.prn).then_some(SatId { system, prn: self.prn })
    }
}

impl fmt::Display for RtcmSat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{:02}", self.constellation.letter(), self.prn)
    }
}

/// One decoded message.
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    /// An MSM4–7 of GPS, Galileo, QZSS or BeiDou (§3.5.16).
    Msm(MsmMessage),
    /// The header of another MSM (MSM1–3, or GLONASS, SBAS, NavIC MSMs), whose signals are not
    /// decoded but whose multiple-message bit still ends an epoch (§3.5.16, Table 3.5-78).
    MsmHeaderOnly(MsmHeader),
    /// GPS 1002/1004 (§3.5.2).
    Legacy(LegacyObservations),
    /// A Keplerian broadcast ephemeris: 1019, 1042, 1044, 1045, 1046.
    Ephemeris(Box<BroadcastEphemeris>),
    /// 1005/1006 (§3.5.3).
    Station(StationArp),
}

/// Whether `message_type` is decoded (fully, or its MSM header only).
pub fn is_supported(message_type: u16) -> bool {
    matches!(message_type, 1002 | 1004 | 1005 | 1006 | 1019 | 1042 | 1044 | 1045 | 1046)
        || msm::MsmKind::of(message_type).is_some()
        || msm::header_only_system(message_type).is_some()
}

/// Decode one message (a frame's payload, [`Frame::payload`]).
pub fn decode_message(payload: &[u8]) -> Result<Message, RtcmError> {
    let message_type = framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    match message_type {
        1002 | 1004 => legacy::decode(payload).map(Message::Legacy),
        1005 | 1006 => station::decode(payload).map(Message::Station),
        1019 | 1042 | 1044 | 1045 | 1046 => ephemeris::decode(payload).map(|e| Message::Ephemeris(Box::new(e))),
        t if msm::MsmKind::of(t).is_some() => msm::decode(payload).map(Message::Msm),
        t if msm::header_only_system(t).is_some() => msm::decode_header_only(payload).map(Message::MsmHeaderOnly),
        _ => Err(RtcmError::Unsupported { message_type }),
    }
}

// Snapshots (`crate::persist`).
persist_enum!([] Constellation { 0 => Gps, 1 => Galileo, 2 => Qzss, 3 => BeiDou });
persist_struct!([] RtcmSat { constellation, prn });
