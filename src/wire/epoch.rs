//! Measurements in: [`Epoch`] (one epoch's sources), [`Batch`] (the body of
//! `POST .../measurements` and of a WebSocket message) and the simulation [`Truth`] that
//! synthetic epochs carry. Vectors are plain lists here; their lengths are checked against the
//! session's dimension when the session converts them (`session::convert`).

use std::cell::Cell;
use std::fmt;
use std::sync::Arc;

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};

/// Ids up to this many bytes are remembered ([`shared_id`]); real ones are a few characters.
const SHARED_ID_MAX_BYTES: usize = 16;
/// How many ids each thread remembers.
const SHARED_ID_SLOTS: usize = 64;

thread_local! {
    /// The ids this thread decoded last, by a hash of their text.
    static SHARED_IDS: [Cell<Option<Arc<str>>>; SHARED_ID_SLOTS] = const { [const { Cell::new(None) }; SHARED_ID_SLOTS] };
}

/// A satellite's id, shared with the same id decoded before on this thread: every epoch
/// repeats the same dozen ids, and serde's own `Arc<str>` costs two allocations and a free
/// each (a `String`, then the `Arc`), plus a free when the epoch is dropped. An id longer than
/// [`SHARED_ID_MAX_BYTES`] is allocated as usual (nothing large is kept), and a slot holds one
/// id at a time, so what is kept is bounded. The same value either way, and the same error
/// for a value that is not a string (`expected a string`).
fn shared_id<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Arc<str>, D::Error> {
    struct Id;
    impl Visitor<'_> for Id {
        type Value = Arc<str>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a string")
        }
        fn visit_str<E: de::Error>(self, id: &str) -> Result<Arc<str>, E> {
            Ok(share(id))
        }
        /// As serde's `String` takes them (not from JSON, which has no bytes).
        fn visit_bytes<E: de::Error>(self, id: &[u8]) -> Result<Arc<str>, E> {
            std::str::from_utf8(id).map(share).map_err(|_| E::invalid_value(de::Unexpected::Bytes(id), &self))
        }
    }
    deserializer.deserialize_str(Id)
}

fn share(id: &str) -> Arc<str> {
    if id.len() > SHARED_ID_MAX_BYTES {
        return Arc::from(id);
    }
    // FNV-1a of the text.
    let hash = id.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    SHARED_IDS.with(|slots| {
        let slot = &slots[(hash % SHARED_ID_SLOTS as u64) as usize];
        let shared = match slot.take() {
            Some(known) if *known == *id => known,
            _ => Arc::from(id),
        };
        slot.set(Some(Arc::clone(&shared)));
        shared
    })
}

/// One source seen at an epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Satellite {
    /// Stable id, e.g. `"G05"`.
    #[serde(deserialize_with = "shared_id")]
    pub id: Arc<str>,
    /// Source position (metres, session frame).
    pub position: super::Components,
    /// Source velocity (m/s), optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
    /// Range (metres): biased for `clock_bias`, geometric for `range` models; required by them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// Unit vector from the source to the body, for the direction models (required by them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<super::Components>,
    /// 1-σ of `range` (m); absent: the session's `range_sigma_m`. Residuals are standardised
    /// with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Pseudorange rate (m/s) as receivers report it (Doppler): `d/dt` of `range`, the receiver
    /// clock drift included. Used with the source's `velocity` (absent: a fixed source in a
    /// local frame; in an Earth-fixed frame the rate is then ignored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate: Option<f64>,
    /// 1-σ of `range_rate` (m/s); absent: 0.1 m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_rate_sigma: Option<f64>,
    /// Satellite system letter (`G` GPS, `R` GLONASS, `E` Galileo, `C` BeiDou, `J` QZSS,
    /// `I` NavIC, `S` SBAS): which receiver clock the range is biased by. Absent: the id's first
    /// letter when the id is a GNSS one (`G05`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system: Option<String>,
}

/// Truth attached to simulated epochs (ignored by the observer; used by tests and tools).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// True position (m).
    pub position: Vec<f64>,
    /// True velocity (m/s).
    pub velocity: Vec<f64>,
    /// True clock bias (m).
    pub clock_bias: f64,
    /// True clock drift (m/s).
    pub clock_drift: f64,
    /// True velocity bias `a` (m/s; paper scenarios), with `velocity` the true ẋ = u + a.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<Vec<f64>>,
}

/// One epoch of measurements.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Epoch {
    /// Time (s).
    pub t: f64,
    /// Measured body velocity over the interval ending at this epoch (m/s); absent = static.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<super::Components>,
    /// Sources.
    pub satellites: Vec<Satellite>,
    /// Simulation truth, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
}

/// A measurement batch (`POST .../measurements`, WebSocket message).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Batch {
    /// Epochs in time order.
    pub epochs: Vec<Epoch>,
    /// Makes a retried batch return the original reply instead of applying twice (the
    /// WebSocket's way; over HTTP the `Idempotency-Key` header, or this field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub idempotency_key: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn satellite(id: &str) -> String {
        format!(r#"{{"id": {}, "position": [1, 2, 3], "range": 4}}"#, serde_json::to_string(id).unwrap())
    }

    /// The same id decoded twice is one allocation, shared; another id, or a long one, is its
    /// own; the text is the text either way, escapes and all; a non-string is refused as serde
    /// refuses it for an `Arc<str>`.
    #[test]
    fn ids_are_shared_and_the_same_text() {
        let decode = |id: &str| serde_json::from_str::<Satellite>(&satellite(id)).unwrap().id;
        let (a, b) = (decode("G05"), decode("G05"));
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(&*a, "G05");
        assert!(!Arc::ptr_eq(&decode("G06"), &a));
        let long = "L".repeat(SHARED_ID_MAX_BYTES + 1);
        assert!(!Arc::ptr_eq(&decode(&long), &decode(&long)));
        assert_eq!(&*decode(&long), long);
        for odd in ["", "é\u{1F600}", "quote\"\\", "\u{0}\n"] {
            assert_eq!(&*decode(odd), odd);
            assert_eq!(&*decode(odd), odd, "a second time, from the thread's memory");
        }
        // Many ids through the same slots: each decodes to itself.
        for k in 0..1000 {
            let id = format!("X{k}");
            assert_eq!(&*decode(&id), id);
        }
        let refused = |json: &str| serde_json::from_str::<Satellite>(json).unwrap_err().to_string();
        let ours = refused(r#"{"id": 5, "position": [1], "range": 4}"#);
        #[derive(Debug, Deserialize)]
        struct Plain {
            #[allow(dead_code)]
            id: Arc<str>,
        }
        let plain = serde_json::from_str::<Plain>(r#"{"id": 5}"#).unwrap_err().to_string();
        // Bytes, as serde's own `Arc<str>` takes them.
        type Bytes<'a> = serde::de::value::BytesDeserializer<'a, serde::de::value::Error>;
        for bytes in [b"G05".as_slice(), b"\xff"] {
            let (theirs, ours) = (Arc::<str>::deserialize(Bytes::new(bytes)), shared_id(Bytes::new(bytes)));
            assert_eq!(ours.map_err(|e| e.to_string()), theirs.map_err(|e| e.to_string()));
        }
        let cut = |m: &str| m[..m.find(" at line").unwrap_or(m.len())].to_string();
        assert_eq!(cut(&ours), cut(&plain));
    }
}
