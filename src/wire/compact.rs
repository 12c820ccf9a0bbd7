//! Compact JSON: a value's JSON text with every floating-point number held as 9 bytes — the
//! marker `0xFF` and the number's bits, little-endian — instead of its 15 to 24 characters, and
//! every object key of the fix types ([`KEYS`]) as 2 bytes — `0xFD` and its index — instead of
//! itself in quotes. The service keeps its fix history this way (`server::registry`): a GNSS fix
//! repeats seven keys per satellite and holds about 120 numbers, so its compact form is well
//! under half its JSON, and the JSON is [`render`]ed from it only when a client asks for old
//! fixes.
//!
//! The markers cannot occur in JSON (`0xFD`–`0xFF` are never bytes of UTF-8), so the text is
//! unambiguous, and [`render`] formats each number exactly as `serde_json` does (its
//! `CompactFormatter`), so `render(encode(v)) == serde_json::to_string(v)` byte for byte. A key
//! not in [`KEYS`] stays text: the dictionary only decides how small a value gets.
//! [`from_json`] takes the other way, from JSON text that `serde_json` wrote (the durable
//! store's copy of a fix), to the bytes [`encode`] gives the value.

use std::io;
use std::sync::OnceLock;

use serde::Serialize;
use serde_json::ser::{CompactFormatter, Formatter};

/// The byte that starts a 64-bit float's 8 bytes.
const F64_MARKER: u8 = 0xFF;
/// The byte that starts a 32-bit float's 4 bytes.
const F32_MARKER: u8 = 0xFE;
/// The byte that starts a key's index in [`KEYS`] (one byte).
const KEY_MARKER: u8 = 0xFD;
/// The smallest marker: every byte from it up starts a token.
const FIRST_MARKER: u8 = KEY_MARKER;

/// The object keys held as an index: the field names of the fix types (`wire/fix.rs`). The
/// golden test checks that every key of every golden fix is here
/// (`tests/integration/golden.rs`), so a new field is not left as text unnoticed.
pub const KEYS: &[&str] = &[
    "applied",
    "azimuth_deg",
    "bias",
    "clock_bias",
    "clock_drift",
    "clock_groups",
    "clock_reacquisitions",
    "computed_t",
    "condition",
    "covariance",
    "criteria_agree",
    "diagnostics",
    "disagreement_m",
    "distance",
    "dop",
    "east",
    "elevation_deg",
    "engaged",
    "enu_error",
    "excitation",
    "exclusions",
    "gdop",
    "geodetic",
    "geoid_undulation_m",
    "grammian_lambda_max",
    "grammian_lambda_min",
    "hdop",
    "height_m",
    "height_msl_m",
    "horizontal",
    "id",
    "innovation",
    "innovation_rms",
    "inter_system_biases",
    "latitude_deg",
    "longitude_deg",
    "margin",
    "minimiser",
    "nis",
    "nis_gate",
    "nmea",
    "north",
    "observability_sigma_min",
    "p_condition",
    "p_eigen_max",
    "p_eigen_min",
    "pdop",
    "pe_lambda_max",
    "pe_lambda_min",
    "position",
    "quality",
    "range_rate_max",
    "range_rate_residual",
    "rank",
    "rate_bound",
    "refinement",
    "resets",
    "residual",
    "residuals",
    "riccati_clock_bias",
    "riccati_clock_steps",
    "riccati_position",
    "satellites",
    "satellites_excluded",
    "satellites_used",
    "scale",
    "sigma",
    "singular_values",
    "stage",
    "standardised",
    "static_probability",
    "t",
    "tdop",
    "tolerance",
    "uniformly_observable",
    "uniqueness",
    "unused_satellites",
    "up",
    "vdop",
    "velocity",
    "velocity_bias",
    "verdict",
    "window_complete",
    "window_s",
    // The keys of `inter_system_biases`: the satellite systems' letters.
    "G",
    "R",
    "E",
    "C",
    "J",
    "I",
    "S",
];

/// Slots of the open-addressing table of [`KEYS`] (at most half full).
const KEY_SLOTS: usize = 256;

/// Keys longer than this are never in [`KEYS`] (the longest is 23 bytes).
const MAX_KEY_LEN: usize = 24;

/// A key of at most [`MAX_KEY_LEN`] bytes as three words which with its length tell it from
/// every other such key: bytes 0–7, 8–15 and the last eight; for a key under 8 bytes, its
/// first and last four (overlapping; under 4, its first, middle and last byte) — every byte
/// is in some word, so two keys of one length with the same words are the same key.
fn key_words(key: &[u8]) -> [u64; 3] {
    let word = |bytes: &[u8]| u64::from_le_bytes(bytes.try_into().unwrap_or_default());
    let half = |bytes: &[u8]| u64::from(u32::from_le_bytes(bytes.try_into().unwrap_or_default()));
    let n = key.len();
    match n {
        0 => [0; 3],
        1..4 => [u64::from(key[0]) | u64::from(key[n / 2]) << 8 | u64::from(key[n - 1]) << 16, 0, 0],
        4..8 => [half(&key[..4]) | half(&key[n - 4..]) << 32, 0, 0],
        8..16 => [word(&key[..8]), 0, word(&key[n - 8..])],
        _ => [word(&key[..8]), word(&key[8..16]), word(&key[n - 8..])],
    }
}

/// A key's slot: a multiplicative hash of its words and length.
fn key_slot(words: &[u64; 3], len: usize) -> usize {
    let mixed = (words[0].wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ words[1].wrapping_mul(0x1656_67B1_9E37_79F9)
        ^ words[2].wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ len as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (mixed >> 56) as usize % KEY_SLOTS
}

/// The table of [`KEYS`]: per slot, the key's words, its length and its index + 1 (0: empty;
/// linear probing).
struct KeyTable {
    slots: [([u64; 3], u8, u8); KEY_SLOTS],
}

fn key_table() -> &'static KeyTable {
    static TABLE: OnceLock<KeyTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut slots = [([0u64; 3], 0u8, 0u8); KEY_SLOTS];
        for (index, key) in KEYS.iter().enumerate() {
            let words = key_words(key.as_bytes());
            let mut slot = key_slot(&words, key.len());
            while slots[slot].2 != 0 {
                slot = (slot + 1) % KEY_SLOTS;
            }
            slots[slot] = (words, key.len() as u8, (index + 1) as u8);
        }
        KeyTable { slots }
    })
}

/// The index of `key` (its JSON text between the quotes) in [`KEYS`].
fn key_index(key: &[u8]) -> Option<u8> {
    if key.is_empty() || key.len() > MAX_KEY_LEN {
        return None;
    }
    let table = key_table();
    let words = key_words(key);
    let mut slot = key_slot(&words, key.len());
    loop {
        let (entry_words, len, entry) = &table.slots[slot];
        if *entry == 0 {
            return None;
        }
        if *entry_words == words && usize::from(*len) == key.len() {
            return Some(entry - 1);
        }
        slot = (slot + 1) % KEY_SLOTS;
    }
}

/// A value's compact JSON.
pub fn encode<T: Serialize + ?Sized>(value: &T) -> Result<Box<[u8]>, serde_json::Error> {
    let mut out = Vec::with_capacity(1024);
    encode_into(value, &mut out)?;
    Ok(out.into_boxed_slice())
}

/// A value's compact JSON in `out` (cleared first): with one scratch buffer for many values,
/// each value's bytes can then be allocated once at their size.
pub fn encode_into<T: Serialize + ?Sized>(value: &T, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
    to_json_and_compact(value, &mut io::sink(), out)
}

/// A value's JSON, appended to `json` (exactly `serde_json::to_writer`'s), and its compact JSON
/// in `compact` (cleared first), from one walk of the value: what the service does with each
/// new fix — the JSON for the reply and the subscribers, the compact form for the history.
pub fn to_json_and_compact<T: Serialize + ?Sized, W: io::Write>(
    value: &T,
    json: &mut W,
    compact: &mut Vec<u8>,
) -> Result<(), serde_json::Error> {
    compact.clear();
    value.serialize(&mut serde_json::Serializer::with_formatter(json, Dual { compact, key_start: 0 }))
}

/// `serde_json`'s compact formatter, writing the JSON to the serializer's writer and the compact
/// JSON beside it: the same bytes but for floats, which become tokens there, and keys of
/// [`KEYS`], which become their index once written. A non-finite float never reaches it
/// (`serde_json` writes `null` for those itself).
struct Dual<'a> {
    compact: &'a mut Vec<u8>,
    /// Where the key being written starts in `compact`.
    key_start: usize,
}

/// Formatter methods that write the same to both texts.
macro_rules! mirrored {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        fn $name<W: ?Sized + io::Write>(&mut self, writer: &mut W $(, $arg: $ty)*) -> io::Result<()> {
            CompactFormatter.$name(writer $(, $arg)*)?;
            CompactFormatter.$name(&mut *self.compact $(, $arg)*)
        }
    )*};
}

impl Formatter for Dual<'_> {
    mirrored! {
        write_null();
        write_bool(value: bool);
        write_i8(value: i8);
        write_i16(value: i16);
        write_i32(value: i32);
        write_i64(value: i64);
        write_i128(value: i128);
        write_u8(value: u8);
        write_u16(value: u16);
        write_u32(value: u32);
        write_u64(value: u64);
        write_u128(value: u128);
        write_number_str(value: &str);
        begin_string();
        end_string();
        write_string_fragment(fragment: &str);
        begin_array();
        end_array();
        begin_array_value(first: bool);
        end_array_value();
        begin_object();
        end_object();
        begin_object_value();
        end_object_value();
        write_raw_fragment(fragment: &str);
    }

    fn write_char_escape<W: ?Sized + io::Write>(
        &mut self,
        writer: &mut W,
        char_escape: serde_json::ser::CharEscape,
    ) -> io::Result<()> {
        let start = self.compact.len();
        CompactFormatter.write_char_escape(&mut *self.compact, char_escape)?;
        writer.write_all(&self.compact[start..])
    }

    fn write_f64<W: ?Sized + io::Write>(&mut self, writer: &mut W, value: f64) -> io::Result<()> {
        CompactFormatter.write_f64(writer, value)?;
        self.compact.push(F64_MARKER);
        self.compact.extend_from_slice(&value.to_le_bytes());
        Ok(())
    }

    fn write_f32<W: ?Sized + io::Write>(&mut self, writer: &mut W, value: f32) -> io::Result<()> {
        CompactFormatter.write_f32(writer, value)?;
        self.compact.push(F32_MARKER);
        self.compact.extend_from_slice(&value.to_le_bytes());
        Ok(())
    }

    fn begin_object_key<W: ?Sized + io::Write>(&mut self, writer: &mut W, first: bool) -> io::Result<()> {
        CompactFormatter.begin_object_key(writer, first)?;
        CompactFormatter.begin_object_key(&mut *self.compact, first)?;
        self.key_start = self.compact.len();
        Ok(())
    }

    fn end_object_key<W: ?Sized + io::Write>(&mut self, writer: &mut W) -> io::Result<()> {
        CompactFormatter.end_object_key(writer)?;
        if let Some(quoted) = self.compact.get(self.key_start..)
            && quoted.len() >= 2
            && quoted[0] == b'"'
            && let Some(index) = key_index(&quoted[1..quoted.len() - 1])
        {
            self.compact.truncate(self.key_start);
            self.compact.extend_from_slice(&[KEY_MARKER, index]);
        }
        Ok(())
    }
}

/// The JSON text of compact JSON, appended to `out`. Only the appended text is checked, so a
/// page of many fixes rendered into one string costs each fix once.
///
/// # Errors
/// Bytes that are not compact JSON from [`encode`] or [`from_json`] (a token cut short, a key
/// index out of range, or text that is not UTF-8) give an error and leave `out` as it was.
pub fn render_into(compact: &[u8], out: &mut String) -> Result<(), RenderError> {
    let mut bytes = Vec::with_capacity(compact.len() * 2);
    let mut rest = compact;
    while let Some(at) = rest.iter().position(|b| *b >= FIRST_MARKER) {
        bytes.extend_from_slice(&rest[..at]);
        let tail = &rest[at + 1..];
        // Writing to a Vec cannot fail.
        rest = match rest[at] {
            F64_MARKER => {
                let (value, tail) = tail.split_first_chunk::<8>().ok_or(RenderError)?;
                CompactFormatter.write_f64(&mut bytes, f64::from_le_bytes(*value)).map_err(|_| RenderError)?;
                tail
            }
            F32_MARKER => {
                let (value, tail) = tail.split_first_chunk::<4>().ok_or(RenderError)?;
                CompactFormatter.write_f32(&mut bytes, f32::from_le_bytes(*value)).map_err(|_| RenderError)?;
                tail
            }
            _ => {
                let (index, tail) = tail.split_first().ok_or(RenderError)?;
                let key = KEYS.get(usize::from(*index)).ok_or(RenderError)?;
                bytes.push(b'"');
                bytes.extend_from_slice(key.as_bytes());
                bytes.push(b'"');
                tail
            }
        };
    }
    bytes.extend_from_slice(rest);
    out.push_str(std::str::from_utf8(&bytes).map_err(|_| RenderError)?);
    Ok(())
}

/// The JSON text of compact JSON ([`render_into`] into a new string).
pub fn render(compact: &[u8]) -> Result<String, RenderError> {
    let mut out = String::new();
    render_into(compact, &mut out)?;
    Ok(out)
}

/// Bytes that are not compact JSON.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("not compact JSON (a token cut short, a key index out of range, or text that is not UTF-8)")]
pub struct RenderError;

/// Compact JSON from JSON text: every number outside a string that has a fraction or an
/// exponent (how `serde_json` writes every float, and never an integer) becomes a token, and so
/// does every key of [`KEYS`] (a string followed by `:`). For
/// text `serde_json` wrote from a value, this is [`encode`] of that value — its float format is
/// the shortest that reads back to the same number, so formatting the number read gives the
/// same text — and [`render`] gives the text back. Any other text is kept as it is (a number that
/// does not read as a finite `f64` stays text), so this never fails.
pub fn from_json(json: &str) -> Box<[u8]> {
    let text = json.as_bytes();
    let mut out = Vec::with_capacity(text.len());
    let mut i = 0;
    while i < text.len() {
        let b = text[i];
        if b == b'"' {
            let end = string_end(text, i);
            let is_key = text.get(end) == Some(&b':') && end - i >= 2;
            match is_key.then(|| key_index(&text[i + 1..end - 1])).flatten() {
                Some(index) => out.extend_from_slice(&[KEY_MARKER, index]),
                None => out.extend_from_slice(&text[i..end]),
            }
            i = end;
        } else if b == b'-' || b.is_ascii_digit() {
            let end = i + text[i..]
                .iter()
                .take_while(|c| matches!(c, b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E'))
                .count();
            let number = &json[i..end];
            match number.contains(['.', 'e', 'E']).then(|| number.parse::<f64>()) {
                Some(Ok(value)) if value.is_finite() => {
                    out.push(F64_MARKER);
                    out.extend_from_slice(&value.to_le_bytes());
                }
                _ => out.extend_from_slice(number.as_bytes()),
            }
            i = end;
        } else {
            out.push(b);
            i += 1;
        }
    }
    out.into_boxed_slice()
}

/// The index just past the string that starts at `text[start] == b'"'` (the end of the text if it
/// is not closed).
fn string_end(text: &[u8], start: usize) -> usize {
    let mut i = start + 1;
    while i < text.len() {
        match text[i] {
            b'\\' => i += 2,
            b'"' => return i + 1,
            _ => i += 1,
        }
    }
    text.len()
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use serde_json::json;

    use super::*;

    /// Floats of every kind: integers, fractions, the smallest subnormal, the extremes, −0.
    fn awkward_floats() -> Vec<f64> {
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1.0 / 3.0,
            1e21,
            1e-7,
            123_456_789.012_345_68,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            1398729600.0,
            -0.885204683055361,
        ];
        // A deterministic sweep of bit patterns (every exponent, assorted mantissas).
        let mut bits: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            bits ^= bits << 13;
            bits ^= bits >> 7;
            bits ^= bits << 17;
            let value = f64::from_bits(bits);
            if value.is_finite() {
                values.push(value);
            }
        }
        values
    }

    #[test]
    fn rendering_gives_serde_jsons_text_byte_for_byte() {
        let floats = awkward_floats();
        let value = json!({
            "floats": floats,
            "ints": [0, -1, u64::MAX, i64::MIN],
            "text": "quote \" backslash \\ 1.5 e3 \u{263A} \u{1F600} \n",
            "nested": [{"a": 1.5, "b": [null, true, false, -2.5e-300]}],
        });
        let compact = encode(&value).unwrap();
        assert_eq!(render(&compact).unwrap(), serde_json::to_string(&value).unwrap());
        // Floats as Rust values, not through `Value`: f32 too, and non-finite ones as null.
        #[derive(Serialize)]
        struct Typed {
            a: f64,
            b: f32,
            c: Vec<f64>,
            d: BTreeMap<String, f64>,
        }
        let typed = Typed {
            a: f64::NAN,
            b: 0.1,
            c: vec![f64::INFINITY, 2.0, -0.0],
            d: BTreeMap::from([("x".into(), 1.25), ("y".into(), f64::NEG_INFINITY)]),
        };
        assert_eq!(render(&encode(&typed).unwrap()).unwrap(), serde_json::to_string(&typed).unwrap());
    }

    #[test]
    fn one_walk_writes_serde_jsons_text_and_the_compact_bytes() {
        let value = json!({"floats": awkward_floats(), "text": "\u{1} tab\t \"q\" \u{263A}", "id": [1, -2]});
        let (mut json, mut compact) = (b"prefix ".to_vec(), vec![1, 2, 3]);
        to_json_and_compact(&value, &mut json, &mut compact).unwrap();
        assert_eq!(json, [b"prefix ".as_slice(), serde_json::to_string(&value).unwrap().as_bytes()].concat());
        assert_eq!(compact, encode(&value).unwrap().as_ref());
        assert_eq!(render(&compact).unwrap().as_bytes(), &json[7..]);
    }

    #[test]
    fn json_that_serde_json_wrote_reads_back_to_the_same_compact_bytes() {
        let value = json!({
            "floats": awkward_floats(),
            "ints": [0, 17, -3, u64::MAX],
            "strings": ["1.5", "-2e5", "\\\"3.25\"", ""],
        });
        let text = serde_json::to_string(&value).unwrap();
        let compact = from_json(&text);
        assert_eq!(compact, encode(&value).unwrap());
        assert_eq!(render(&compact).unwrap(), text);
        // The compact form is much smaller for a float-heavy value.
        assert!(compact.len() * 3 < text.len() * 2, "{} against {}", compact.len(), text.len());
    }

    #[test]
    fn every_key_has_its_index_and_others_stay_text() {
        assert!(KEYS.len() * 2 <= KEY_SLOTS && KEYS.len() < usize::from(FIRST_MARKER));
        assert!(KEYS.iter().all(|k| !k.is_empty() && k.len() <= MAX_KEY_LEN));
        for (i, key) in KEYS.iter().enumerate() {
            assert_eq!(key_index(key.as_bytes()), Some(i as u8), "{key}");
            assert_eq!(encode(&json!({ *key: 1 })).unwrap().as_ref(), [b'{', KEY_MARKER, i as u8, b':', b'1', b'}']);
        }
        for other in [
            "",
            "x",
            "residualz",
            "clock_bias_",
            "observability_sigma_mix",
            "a longer key than any of the dictionary's",
        ] {
            assert_eq!(key_index(other.as_bytes()), None, "{other}");
        }
        // A key with any one byte changed is the key it then spells, or none: every byte of
        // every length is in the words the table compares.
        for key in KEYS {
            for at in 0..key.len() {
                for b in [b'a', b'z', b'_', b'0', b'G', 0xC3] {
                    let mut other = key.as_bytes().to_vec();
                    other[at] = b;
                    let spelled = KEYS.iter().position(|k| k.as_bytes() == other.as_slice()).map(|i| i as u8);
                    assert_eq!(key_index(&other), spelled, "{key} with {b:#x} at {at}");
                }
            }
        }
        // A key that is a value stays a value; a numeric map key stays text.
        let value = json!({"id": "residual", "residual": ["id"], "7": 1.5});
        let compact = encode(&value).unwrap();
        assert_eq!(render(&compact).unwrap(), serde_json::to_string(&value).unwrap());
        assert_eq!(from_json(&serde_json::to_string(&value).unwrap()), compact);
        let numeric: BTreeMap<u32, f64> = BTreeMap::from([(3, 0.5), (12, -1.0)]);
        assert_eq!(render(&encode(&numeric).unwrap()).unwrap(), serde_json::to_string(&numeric).unwrap());
    }

    #[test]
    fn text_that_is_not_a_float_is_kept() {
        for text in ["", "{", "\"open string 1.5", "[1.2.3, -, 1e, 1e999, 00.5]", "{\"a\":\"\\", "1.5"] {
            let rendered = render(&from_json(text)).unwrap();
            let expected = if text == "1.5" { "1.5".to_string() } else { text.replace("00.5", "0.5") };
            assert_eq!(rendered, expected, "{text}");
        }
    }

    #[test]
    fn bytes_that_are_not_compact_json_are_an_error_and_leave_the_output() {
        let mut out = String::from("kept");
        assert_eq!(render_into(&[b'[', F64_MARKER, 1, 2, 3], &mut out), Err(RenderError));
        assert_eq!(render_into(&[b'[', F32_MARKER, 1], &mut out), Err(RenderError));
        assert_eq!(render_into(&[b'"', 0xC3, b'"'], &mut out), Err(RenderError));
        assert_eq!(render_into(&[b'{', KEY_MARKER], &mut out), Err(RenderError));
        assert_eq!(render_into(&[b'{', KEY_MARKER, KEYS.len() as u8], &mut out), Err(RenderError));
        assert_eq!(out, "kept");
        render_into(b"[1]", &mut out).unwrap();
        assert_eq!(out, "kept[1]");
    }
}
