//! GNSS receivers straight in: the options of a session that takes raw observations
//! (`"input": "gnss"`, [`GnssInputConfig`]), raw pseudoranges per epoch as JSON ([`RawBatch`]),
//! and what the observation and navigation endpoints report back ([`ObservationsReply`],
//! [`NavigationReply`], [`GnssInputInfo`]). RTCM 3 and RINEX bodies are bytes, not JSON; the
//! session layer (`session::gnss_input`) decodes, reduces and validates all of them.

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{ErrorCode, Fix};

/// What a session takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Input {
    /// Epochs with satellite positions and corrected ranges (`POST .../measurements`).
    #[default]
    Epochs,
    /// A GNSS receiver's raw observations (`POST .../observations`: RTCM 3, RINEX, raw JSON)
    /// and broadcast navigation data (`POST .../navigation`), reduced by the service.
    Gnss,
}

impl Input {
    /// Whether this is the default (epochs).
    pub fn is_epochs(&self) -> bool {
        *self == Input::Epochs
    }
}

/// A GPS time as week and time of week.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeekTow {
    /// GPS week, continuous since 1980-01-06 (no 1024-week roll-over), e.g. 1709.
    pub week: i64,
    /// Seconds of the week, `0 ≤ tow_s < 604800`.
    pub tow_s: f64,
}

/// The time scale a receiver writes into the BeiDou MSM epoch time (DF427).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BeiDouMsmTime {
    /// BeiDou time, as RTCM 10403.3 defines it (default).
    #[default]
    Bdt,
    /// GPS time, as some receivers wrote it before the BeiDou MSMs were final.
    Gps,
}

/// `"gnss"` of a session with `"input": "gnss"`: how its raw observations are decoded and
/// reduced. Every field optional.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GnssInputConfig {
    /// Systems to use, by RINEX letter (`G` GPS, `E` Galileo, `C` BeiDou; default `["G"]`).
    /// One clock bias serves them all: mixing systems adds their inter-system biases.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub systems: Option<Vec<String>>,
    /// Satellites below this elevation are left out (degrees; default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_mask_deg: Option<f64>,
    /// A time within half a week of the data: dates RTCM 3 times of week and 10-bit GPS
    /// ephemeris weeks. Default: the navigation data held, else the server's clock — a
    /// recording needs this (or its navigation data first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_time: Option<WeekTow>,
    /// The time scale of BeiDou MSM epoch times (default `bdt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beidou_msm_time: Option<BeiDouMsmTime>,
}

/// The satellites of a raw epoch, keyed by RINEX id (`"G05"`), in the order sent; written and
/// read as a JSON object. A key sent twice is kept twice here, so the session can refuse it
/// by name (`duplicate_satellite`) instead of keeping one silently.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SatelliteMap<T>(pub Vec<(String, T)>);

impl<T: Serialize> Serialize for SatelliteMap<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (key, value) in &self.0 {
            map.serialize_entry(key, value)?;
        }
        map.end()
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for SatelliteMap<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Entries<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for Entries<T> {
            type Value = SatelliteMap<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an object keyed by satellite id (\"G05\": {...})")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut access: A) -> Result<Self::Value, A::Error> {
                let mut entries = Vec::with_capacity(access.size_hint().unwrap_or(0));
                while let Some((key, value)) = access.next_entry::<String, T>()? {
                    entries.push((key, value));
                }
                Ok(SatelliteMap(entries))
            }
        }
        deserializer.deserialize_map(Entries(std::marker::PhantomData))
    }
}

/// One satellite's raw observation of an epoch: the first-frequency code (GPS L1 C/A, Galileo
/// E1, BeiDou B1I) as the receiver measured it, receiver clock included.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawObservation {
    /// Code pseudorange (m).
    pub pseudorange_m: f64,
    /// Doppler of the same signal (Hz, positive for an approaching satellite, as RINEX `D`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub doppler_hz: Option<f64>,
    /// Carrier-to-noise density of the same signal (dB-Hz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cn0_dbhz: Option<f64>,
}

/// One epoch of raw observations: its receive time (receiver clock, GPS time) as `time`
/// (week and time of week) or as `gps_time_s` (seconds since 1980-01-06), exactly one of them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEpoch {
    /// GPS week and time of week.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<WeekTow>,
    /// GPS seconds since 1980-01-06 00:00:00 (the `t` of the fixes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gps_time_s: Option<f64>,
    /// Per satellite id (`"G05"`, `"E11"`, `"C19"`; other systems are accepted and ignored).
    pub observations: SatelliteMap<RawObservation>,
}

/// Raw observations in (`POST .../observations` as JSON, a WebSocket text message to a GNSS
/// session).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBatch {
    /// Epochs in time order.
    pub epochs: Vec<RawEpoch>,
}

/// Why an epoch gave no fix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// No satellite observed has an ephemeris within 4 h (navigation data not there yet).
    NoEphemeris,
    /// No snapshot solution and no approximate position to evaluate the corrections at.
    NoPosition,
    /// No satellite of the selected systems left (none observed, or all below the mask).
    NoSatellites,
    /// The estimator refused the reduced epoch (`code` says why); RTCM streams only — a
    /// RINEX or JSON document with such an epoch is refused whole.
    Refused,
}

impl DropReason {
    /// The reason as the contract spells it (`"no_ephemeris"`, ...), the same as its serde name.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::NoEphemeris => "no_ephemeris",
            Self::NoPosition => "no_position",
            Self::NoSatellites => "no_satellites",
            Self::Refused => "refused",
        }
    }
}

/// An epoch that gave no fix, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroppedEpoch {
    /// Receive time (GPS seconds since 1980-01-06).
    pub t: f64,
    /// Why.
    pub reason: DropReason,
    /// What exactly.
    pub message: String,
    /// With `refused`: the estimator's error code.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<ErrorCode>,
    /// RINEX: the line of the epoch record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    /// JSON: the epoch's place in the batch (`epochs[3]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}

/// What an RTCM 3 stream brought (in a reply: this request's bytes; in [`GnssInputInfo`]: the
/// whole stream so far).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RtcmCounts {
    /// Bytes received.
    pub bytes: u64,
    /// Frames with a good CRC-24Q.
    pub frames: u64,
    /// Frames whose CRC failed (each skipped; the search resumes after its first byte).
    pub crc_errors: u64,
    /// Bytes not part of an intact frame (garbage, corrupt frames).
    pub bytes_skipped: u64,
    /// Intact frames of message types not decoded (counted, skipped).
    pub unknown_messages: u64,
    /// Intact frames that could not be decoded or used (e.g. an implausible ephemeris).
    pub rejected_messages: u64,
    /// Observation messages with no week reference to date them (dropped).
    pub undated_messages: u64,
    /// Observation messages that came after their epoch had been completed (dropped).
    pub stale_messages: u64,
    /// Epochs assembled.
    pub epochs: u64,
    /// New ephemerides.
    pub ephemerides: u64,
    /// Ephemerides repeating one already received.
    pub repeated_ephemerides: u64,
    /// Bytes of an unfinished frame held for the next request or message.
    pub pending_bytes: u64,
}

/// Reply of `POST .../observations`: a fix per epoch that gave one, the epochs that gave none
/// with their reason, and what the RTCM 3 decoder saw.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationsReply {
    /// The fixes, in time order.
    pub fixes: Vec<Fix>,
    /// Epochs that gave no fix.
    pub dropped: Vec<DroppedEpoch>,
    /// RTCM 3 bodies: what this body's bytes brought.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtcm: Option<RtcmCounts>,
    /// Remarks (no Klobuchar coefficients, ignored systems, rejected messages, …).
    pub warnings: Vec<String>,
}

/// Reply of `POST .../navigation`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NavigationReply {
    /// New ephemerides taken.
    pub accepted: u64,
    /// Ephemerides that replaced a different one of the same broadcast (satellite, t_oe,
    /// issue of data): the newest is used.
    pub replaced: u64,
    /// Ephemerides already held.
    pub repeated: u64,
    /// RTCM ephemeris messages that could not be used (implausible orbit, no week reference).
    pub rejected: u64,
    /// Ephemerides the session now holds.
    pub ephemerides: u64,
    /// Satellites with at least one.
    pub satellites: u64,
    /// Whether the session holds Klobuchar coefficients (RINEX navigation headers carry them,
    /// RTCM 3 does not: without them no ionospheric delay is removed).
    pub klobuchar: bool,
    /// RTCM 3 bodies: what this body's bytes brought.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtcm: Option<RtcmCounts>,
    /// Remarks.
    pub warnings: Vec<String>,
}

/// The GNSS input of a session (`GET /v1/sessions/{id}`, `"input": "gnss"` only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssInputInfo {
    /// Epochs reduced and processed.
    pub epochs_reduced: u64,
    /// Epochs that gave no fix.
    pub epochs_dropped: u64,
    /// Ephemerides held.
    pub ephemerides: u64,
    /// Satellites with at least one.
    pub satellites: u64,
    /// Whether Klobuchar coefficients are held.
    pub klobuchar: bool,
    /// The time RTCM times of week are dated against (`null`: none yet).
    pub reference_time: Option<WeekTow>,
    /// The RTCM 3 observation stream so far.
    pub rtcm: RtcmCounts,
}
