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
    /// Each key's JSON text as a struct field writes it: `"key":`.
    fields: Vec<FieldText>,
}

/// A field's text (`"key":`, at most [`MAX_KEY_LEN`] + 3 bytes) padded to a fixed size: written
/// as one fixed-size copy and a shorter length ([`Json`]'s `put_padded`) rather than a `memcpy`
/// call of its own length (≈ 130 field names a fix).
struct FieldText {
    padded: [u8; FIELD_TEXT_PAD],
    len: usize,
}

/// The padded size of a [`FieldText`].
const FIELD_TEXT_PAD: usize = 32;
const _: () = assert!(MAX_KEY_LEN + 3 <= FIELD_TEXT_PAD);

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
        let fields = KEYS
            .iter()
            .map(|key| {
                let text = format!("\"{key}\":");
                let mut padded = [0u8; FIELD_TEXT_PAD];
                padded[..text.len()].copy_from_slice(text.as_bytes());
                FieldText { padded, len: text.len() }
            })
            .collect();
        KeyTable { slots, fields }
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
    out.clear();
    value.serialize(&mut Dual { json: Discard, compact: Compact(out) })
}

/// A value's JSON, appended to `json` (exactly `serde_json::to_writer`'s), and its compact JSON
/// in `compact` (cleared first), from one walk of the value: what the service does with each
/// new fix — the JSON for the reply and the subscribers, the compact form for the history.
pub fn to_json_and_compact<T: Serialize + ?Sized>(
    value: &T,
    json: &mut Vec<u8>,
    compact: &mut Vec<u8>,
) -> Result<(), serde_json::Error> {
    compact.clear();
    value.serialize(&mut Dual { json: Json(json), compact: Compact(compact) })
}

/// A value's JSON appended to `json`: `serde_json::to_writer`'s bytes, by the walk of
/// [`to_json_and_compact`] without the compact form (no escape scan of field names, no call per
/// small write) — for JSON that is not kept (`solve`'s lines). A raw JSON value
/// (`serde_json::value::RawValue`) is refused here as there; no fix type holds one.
pub fn to_json<T: Serialize + ?Sized>(value: &T, json: &mut Vec<u8>) -> Result<(), serde_json::Error> {
    value.serialize(&mut Dual { json: Json(json), compact: Discard })
}

/// Where [`Dual`] writes one of its two texts: the JSON ([`Json`]), the compact JSON
/// ([`Compact`]), or nowhere ([`Discard`]). The two buffers differ only in how a float is
/// written.
trait Text {
    fn put(&mut self, bytes: &[u8]);
    /// The first `len` bytes of `padded`.
    #[inline]
    fn put_padded(&mut self, padded: &[u8; FIELD_TEXT_PAD], len: usize) {
        self.put(&padded[..len]);
    }
    fn put_f64(&mut self, value: f64);
    fn put_f32(&mut self, value: f32);
}

/// The JSON text: floats as `serde_json` writes them.
struct Json<'a>(&'a mut Vec<u8>);

impl Text for Json<'_> {
    #[inline]
    fn put(&mut self, bytes: &[u8]) {
        self.0.extend_from_slice(bytes);
    }
    /// One fixed-size copy and a shorter length, not a `memcpy` call of `len` bytes.
    #[inline]
    fn put_padded(&mut self, padded: &[u8; FIELD_TEXT_PAD], len: usize) {
        let end = self.0.len() + len;
        self.0.extend_from_slice(padded);
        self.0.truncate(end);
    }
    #[inline]
    fn put_f64(&mut self, value: f64) {
        // `serde_json`'s own float text (writing to a Vec cannot fail).
        let _ = CompactFormatter.write_f64(&mut *self.0, value);
    }
    fn put_f32(&mut self, value: f32) {
        let _ = CompactFormatter.write_f32(&mut *self.0, value);
    }
}

/// The compact JSON: floats as a marker and their little-endian bytes.
struct Compact<'a>(&'a mut Vec<u8>);

impl Text for Compact<'_> {
    #[inline]
    fn put(&mut self, bytes: &[u8]) {
        self.0.extend_from_slice(bytes);
    }
    #[inline]
    fn put_f64(&mut self, value: f64) {
        self.0.push(F64_MARKER);
        self.0.extend_from_slice(&value.to_le_bytes());
    }
    fn put_f32(&mut self, value: f32) {
        self.0.push(F32_MARKER);
        self.0.extend_from_slice(&value.to_le_bytes());
    }
}

/// No text of one kind: [`encode_into`] formats no float, [`to_json`] writes no compact JSON.
struct Discard;

impl Text for Discard {
    fn put(&mut self, _: &[u8]) {}
    fn put_padded(&mut self, _: &[u8; FIELD_TEXT_PAD], _: usize) {}
    fn put_f64(&mut self, _: f64) {}
    fn put_f32(&mut self, _: f32) {}
}

/// A serializer writing a value's JSON — `serde_json`'s compact text, byte for byte — and its
/// compact JSON beside it: the same bytes but for floats, which become tokens there, and object
/// keys of [`KEYS`], which become their index. Its own serializer rather than a
/// `serde_json::ser::Formatter`, so that a struct's field name, a `&'static str` known before it
/// is written, is looked up in [`KEYS`] and written without a scan for escapes
/// ([`static_key`]); strings are escaped as `serde_json` escapes them (its `CharEscape`s).
struct Dual<J, C> {
    json: J,
    compact: C,
}

type Error = serde_json::Error;

fn error(message: &str) -> Error {
    <Error as serde::ser::Error>::custom(message)
}

/// `serde_json`'s escape of each byte: 0 for none, else the escape (`b`, `t`, `n`, `f`, `r`,
/// `"`, `\\`, or `u` for `\u00XX`).
const fn escape_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut b = 0;
    while b < 0x20 {
        table[b] = b'u';
        b += 1;
    }
    table[0x08] = b'b';
    table[0x09] = b't';
    table[0x0A] = b'n';
    table[0x0C] = b'f';
    table[0x0D] = b'r';
    table[b'"' as usize] = b'"';
    table[b'\\' as usize] = b'\\';
    table
}

const ESCAPE: [u8; 256] = escape_table();

/// What a struct field's name is written as: its index in [`KEYS`], if it is one, with its
/// JSON text there (`"key":`), or else whether it needs no escape. A field name is a
/// `&'static str`, so its address names it: a small table per thread remembers the answer for
/// each address seen (a collision just looks the key up again).
#[derive(Clone, Copy)]
struct StaticKey {
    address: usize,
    len: usize,
    /// The key's index in [`KEYS`] and its field text.
    known: Option<(u8, &'static FieldText)>,
    /// Whether the name needs no escape (every field name of the fix types).
    plain: bool,
}

const STATIC_KEY_SLOTS: usize = 256;

thread_local! {
    static STATIC_KEYS: [std::cell::Cell<Option<StaticKey>>; STATIC_KEY_SLOTS] =
        const { [const { std::cell::Cell::new(None) }; STATIC_KEY_SLOTS] };
}

#[inline]
fn static_key(key: &'static str) -> StaticKey {
    let address = key.as_ptr() as usize;
    let slot = (address.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 56) % STATIC_KEY_SLOTS;
    let cached = STATIC_KEYS.with(|keys| keys[slot].get());
    match cached {
        Some(entry) if entry.address == address && entry.len == key.len() => entry,
        _ => {
            let entry = StaticKey {
                address,
                len: key.len(),
                known: key_index(key.as_bytes()).map(|i| (i, &key_table().fields[usize::from(i)])),
                plain: key.bytes().all(|b| ESCAPE[usize::from(b)] == 0),
            };
            STATIC_KEYS.with(|keys| keys[slot].set(Some(entry)));
            entry
        }
    }
}

impl<J: Text, C: Text> Dual<J, C> {
    /// The same bytes to both texts.
    #[inline]
    fn both(&mut self, bytes: &[u8]) {
        self.json.put(bytes);
        self.compact.put(bytes);
    }

    /// A string's quoted, escaped text, to both texts.
    fn string(&mut self, value: &str) {
        self.both(b"\"");
        self.string_contents(value);
        self.both(b"\"");
    }

    fn string_contents(&mut self, value: &str) {
        let bytes = value.as_bytes();
        let mut run = 0;
        for (i, &b) in bytes.iter().enumerate() {
            let escape = ESCAPE[usize::from(b)];
            if escape == 0 {
                continue;
            }
            self.both(&bytes[run..i]);
            run = i + 1;
            let char_escape = match escape {
                b'b' => serde_json::ser::CharEscape::Backspace,
                b't' => serde_json::ser::CharEscape::Tab,
                b'n' => serde_json::ser::CharEscape::LineFeed,
                b'f' => serde_json::ser::CharEscape::FormFeed,
                b'r' => serde_json::ser::CharEscape::CarriageReturn,
                b'"' => serde_json::ser::CharEscape::Quote,
                b'\\' => serde_json::ser::CharEscape::ReverseSolidus,
                _ => serde_json::ser::CharEscape::AsciiControl(b),
            };
            // At most `\u00XX`; writing to a slice of that size cannot fail.
            let mut escaped = [0u8; 6];
            let mut rest = &mut escaped[..];
            let _ = CompactFormatter.write_char_escape(&mut rest, char_escape);
            let written = 6 - rest.len();
            self.both(&escaped[..written]);
        }
        self.both(&bytes[run..]);
    }

    /// An object key that is text (a map's key, an enum variant's name): quoted and escaped in
    /// the JSON, its index in the compact JSON when it is one of [`KEYS`].
    fn text_key(&mut self, key: &str) {
        match key_index(key.as_bytes()) {
            Some(index) => {
                self.json.put(b"\"");
                self.json.put(key.as_bytes());
                self.json.put(b"\"");
                self.compact.put(&[KEY_MARKER, index]);
            }
            None => self.string(key),
        }
    }

    /// A struct field's name and the `:` after it.
    #[inline]
    fn field_key(&mut self, key: &'static str) {
        let entry = static_key(key);
        match entry.known {
            Some((index, field)) => {
                self.json.put_padded(&field.padded, field.len);
                self.compact.put(&[KEY_MARKER, index, b':']);
            }
            None if entry.plain => {
                self.both(b"\"");
                self.both(key.as_bytes());
                self.both(b"\":");
            }
            None => {
                self.text_key(key);
                self.both(b":");
            }
        }
    }

    fn integer(&mut self, text: &str) {
        self.both(text.as_bytes());
    }

    #[inline]
    fn f64(&mut self, value: f64) {
        if value.is_finite() {
            self.json.put_f64(value);
            self.compact.put_f64(value);
        } else {
            self.both(b"null");
        }
    }

    fn f32(&mut self, value: f32) {
        if value.is_finite() {
            self.json.put_f32(value);
            self.compact.put_f32(value);
        } else {
            self.both(b"null");
        }
    }
}

impl<J: Text, C: Text> Dual<J, C> {
    /// An enum variant holding a sequence or a struct: `{"variant":` then `open`, closed by
    /// `close`.
    fn open_variant<'s>(&'s mut self, variant: &'static str, open: &[u8], close: &'static [u8]) -> Compound<'s, J, C> {
        self.both(b"{");
        self.field_key(variant);
        self.both(open);
        Compound { dual: self, first: true, close }
    }
}

/// A sequence, map or struct being written: whether an element has been written yet, and how
/// it closes (`]`, `}`, or `}}` for an enum variant's object).
struct Compound<'s, J, C> {
    dual: &'s mut Dual<J, C>,
    first: bool,
    close: &'static [u8],
}

impl<J: Text, C: Text> Compound<'_, J, C> {
    #[inline]
    fn separate(&mut self) {
        if !std::mem::take(&mut self.first) {
            self.dual.both(b",");
        }
    }

    fn end(self) -> Result<(), Error> {
        self.dual.both(self.close);
        Ok(())
    }
}

macro_rules! integers {
    ($($name:ident: $ty:ty,)*) => {$(
        fn $name(self, value: $ty) -> Result<(), Error> {
            self.integer(itoa::Buffer::new().format(value));
            Ok(())
        }
    )*};
}

impl<'s, J: Text, C: Text> serde::Serializer for &'s mut Dual<J, C> {
    type Ok = ();
    type Error = Error;
    type SerializeSeq = Compound<'s, J, C>;
    type SerializeTuple = Compound<'s, J, C>;
    type SerializeTupleStruct = Compound<'s, J, C>;
    type SerializeTupleVariant = Compound<'s, J, C>;
    type SerializeMap = Compound<'s, J, C>;
    type SerializeStruct = Compound<'s, J, C>;
    type SerializeStructVariant = Compound<'s, J, C>;

    fn serialize_bool(self, value: bool) -> Result<(), Error> {
        self.both(if value { b"true" } else { b"false" });
        Ok(())
    }

    integers! {
        serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64, serialize_i128: i128,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64, serialize_u128: u128,
    }

    fn serialize_f32(self, value: f32) -> Result<(), Error> {
        self.f32(value);
        Ok(())
    }

    fn serialize_f64(self, value: f64) -> Result<(), Error> {
        self.f64(value);
        Ok(())
    }

    fn serialize_char(self, value: char) -> Result<(), Error> {
        self.string(value.encode_utf8(&mut [0; 4]));
        Ok(())
    }

    fn serialize_str(self, value: &str) -> Result<(), Error> {
        self.string(value);
        Ok(())
    }

    fn serialize_bytes(self, value: &[u8]) -> Result<(), Error> {
        use serde::ser::SerializeSeq;
        let mut seq = self.serialize_seq(Some(value.len()))?;
        for b in value {
            seq.serialize_element(b)?;
        }
        seq.end()
    }

    fn serialize_none(self) -> Result<(), Error> {
        self.both(b"null");
        Ok(())
    }

    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), Error> {
        value.serialize(self)
    }

    fn serialize_unit(self) -> Result<(), Error> {
        self.serialize_none()
    }

    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), Error> {
        self.serialize_none()
    }

    fn serialize_unit_variant(self, _name: &'static str, _index: u32, variant: &'static str) -> Result<(), Error> {
        self.string(variant);
        Ok(())
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _name: &'static str, value: &T) -> Result<(), Error> {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), Error> {
        self.both(b"{");
        self.field_key(variant);
        value.serialize(&mut *self)?;
        self.both(b"}");
        Ok(())
    }

    fn serialize_seq(self, _len: Option<usize>) -> Result<Self::SerializeSeq, Error> {
        self.both(b"[");
        Ok(Compound { dual: self, first: true, close: b"]" })
    }

    fn serialize_tuple(self, len: usize) -> Result<Self::SerializeTuple, Error> {
        self.serialize_seq(Some(len))
    }

    fn serialize_tuple_struct(self, _name: &'static str, len: usize) -> Result<Self::SerializeTupleStruct, Error> {
        self.serialize_seq(Some(len))
    }

    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Ok(self.open_variant(variant, b"[", b"]}"))
    }

    fn serialize_map(self, _len: Option<usize>) -> Result<Self::SerializeMap, Error> {
        self.both(b"{");
        Ok(Compound { dual: self, first: true, close: b"}" })
    }

    fn serialize_struct(self, name: &'static str, _len: usize) -> Result<Self::SerializeStruct, Error> {
        // `serde_json`'s raw JSON text (`RawValue`) serialises as a struct of this name, which
        // its own serializer writes verbatim: refused here rather than written as a struct (no
        // fix type holds one).
        if name == "$serde_json::private::RawValue" {
            return Err(error("a raw JSON value (serde_json::value::RawValue) has no compact form"));
        }
        self.serialize_map(None)
    }

    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Ok(self.open_variant(variant, b"{", b"}}"))
    }
}

impl<J: Text, C: Text> serde::ser::SerializeSeq for Compound<'_, J, C> {
    type Ok = ();
    type Error = Error;

    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Error> {
        self.separate();
        value.serialize(&mut *self.dual)
    }

    fn end(self) -> Result<(), Error> {
        Compound::end(self)
    }
}

/// The sequence-like forms, as [`serde::ser::SerializeSeq`].
macro_rules! as_seq {
    ($($trait:ident::$method:ident,)*) => {$(
        impl<J: Text, C: Text> serde::ser::$trait for Compound<'_, J, C> {
            type Ok = ();
            type Error = Error;

            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Error> {
                serde::ser::SerializeSeq::serialize_element(self, value)
            }

            fn end(self) -> Result<(), Error> {
                Compound::end(self)
            }
        }
    )*};
}

as_seq! {
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field,
}

impl<J: Text, C: Text> serde::ser::SerializeMap for Compound<'_, J, C> {
    type Ok = ();
    type Error = Error;

    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), Error> {
        self.separate();
        key.serialize(MapKey { dual: &mut *self.dual })?;
        self.dual.both(b":");
        Ok(())
    }

    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Error> {
        value.serialize(&mut *self.dual)
    }

    fn end(self) -> Result<(), Error> {
        Compound::end(self)
    }
}

/// The struct forms: each field's name is a `&'static str` ([`Dual::field_key`]).
macro_rules! as_struct {
    ($($trait:ident,)*) => {$(
        impl<J: Text, C: Text> serde::ser::$trait for Compound<'_, J, C> {
            type Ok = ();
            type Error = Error;

            fn serialize_field<T: Serialize + ?Sized>(&mut self, key: &'static str, value: &T) -> Result<(), Error> {
                self.separate();
                self.dual.field_key(key);
                value.serialize(&mut *self.dual)
            }

            fn end(self) -> Result<(), Error> {
                Compound::end(self)
            }
        }
    )*};
}

as_struct! {
    SerializeStruct,
    SerializeStructVariant,
}

/// A map's key, as `serde_json` writes one: a string as itself, a number or a bool quoted;
/// anything else is an error.
struct MapKey<'s, J, C> {
    dual: &'s mut Dual<J, C>,
}

impl<J: Text, C: Text> MapKey<'_, J, C> {
    fn quoted(self, text: &str) -> Result<(), Error> {
        self.dual.text_key(text);
        Ok(())
    }

    /// A float key, its text written by `write` (refused when not finite, as `serde_json` does).
    fn float(self, finite: bool, write: impl FnOnce(&mut Vec<u8>)) -> Result<(), Error> {
        if !finite {
            return Err(error("float key must be finite (got NaN or +/-inf)"));
        }
        let mut text = Vec::new();
        write(&mut text);
        self.quoted(std::str::from_utf8(&text).unwrap_or_default())
    }
}

macro_rules! integer_keys {
    ($($name:ident: $ty:ty,)*) => {$(
        fn $name(self, value: $ty) -> Result<(), Error> {
            self.quoted(itoa::Buffer::new().format(value))
        }
    )*};
}

impl<J: Text, C: Text> serde::Serializer for MapKey<'_, J, C> {
    type Ok = ();
    type Error = Error;
    type SerializeSeq = serde::ser::Impossible<(), Error>;
    type SerializeTuple = serde::ser::Impossible<(), Error>;
    type SerializeTupleStruct = serde::ser::Impossible<(), Error>;
    type SerializeTupleVariant = serde::ser::Impossible<(), Error>;
    type SerializeMap = serde::ser::Impossible<(), Error>;
    type SerializeStruct = serde::ser::Impossible<(), Error>;
    type SerializeStructVariant = serde::ser::Impossible<(), Error>;

    fn serialize_str(self, value: &str) -> Result<(), Error> {
        self.quoted(value)
    }

    fn serialize_char(self, value: char) -> Result<(), Error> {
        self.quoted(value.encode_utf8(&mut [0; 4]))
    }

    fn serialize_bool(self, value: bool) -> Result<(), Error> {
        self.quoted(if value { "true" } else { "false" })
    }

    integer_keys! {
        serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64, serialize_i128: i128,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64, serialize_u128: u128,
    }

    // A float key is text in both forms (as `from_json` reads the JSON back): its JSON text.
    fn serialize_f32(self, value: f32) -> Result<(), Error> {
        // Writing to a Vec cannot fail.
        self.float(value.is_finite(), |text| drop(CompactFormatter.write_f32(text, value)))
    }

    fn serialize_f64(self, value: f64) -> Result<(), Error> {
        self.float(value.is_finite(), |text| drop(CompactFormatter.write_f64(text, value)))
    }

    fn serialize_unit_variant(self, _name: &'static str, _index: u32, variant: &'static str) -> Result<(), Error> {
        self.quoted(variant)
    }

    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _name: &'static str, value: &T) -> Result<(), Error> {
        value.serialize(self)
    }

    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), Error> {
        value.serialize(self)
    }

    fn serialize_bytes(self, _: &[u8]) -> Result<(), Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_none(self) -> Result<(), Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_unit(self) -> Result<(), Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_unit_struct(self, _: &'static str) -> Result<(), Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeStruct, Error> {
        Err(key_must_be_a_string())
    }

    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(key_must_be_a_string())
    }
}

fn key_must_be_a_string() -> Error {
    error("key must be a string")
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
        let mut alone = b"prefix ".to_vec();
        to_json(&value, &mut alone).unwrap();
        assert_eq!(alone, json);
    }

    /// Every form of serde's data model through derived types — struct fields (the static-key
    /// path, twice so its per-thread memory is used), every kind of enum variant, tagged enums,
    /// skipped and absent options, chars, bytes, tuples, maps with string, integer and bool keys,
    /// every ASCII control character and non-ASCII text — written as `serde_json` writes it, with
    /// the compact bytes that its JSON reads back to (no finite `f32` here: its token is not the
    /// one `from_json` gives); a key that is not a string is an error, as it is for `serde_json`.
    #[test]
    fn the_serializer_is_serde_jsons_for_every_form_of_the_data_model() {
        #[derive(Serialize)]
        enum Kind {
            Unit,
            Newtype(f64),
            Tuple(u8, f32),
            Struct { residual: f64, id: &'static str },
        }
        #[derive(Serialize)]
        #[serde(tag = "type", rename_all = "snake_case")]
        enum Tagged {
            Fix { t: f64 },
            Other,
        }
        #[derive(Serialize)]
        struct Unit;
        #[derive(Serialize)]
        struct Wrapper(Vec<i64>);
        #[derive(Serialize)]
        struct All {
            t: f64,
            #[serde(skip_serializing_if = "Option::is_none")]
            skipped: Option<f64>,
            absent: Option<f64>,
            #[serde(rename = "quoted \"key\"\n")]
            odd: char,
            kinds: Vec<Kind>,
            tagged: [Tagged; 2],
            unit: Unit,
            wrapper: Wrapper,
            tuple: (bool, i128, u128),
            #[serde(with = "serde_bytes_as_seq")]
            bytes: Vec<u8>,
            by_text: BTreeMap<String, f64>,
            by_number: BTreeMap<i32, Option<f64>>,
            by_bool: BTreeMap<bool, ()>,
            text: String,
            empty: Vec<f64>,
            nothing: BTreeMap<String, f64>,
        }
        mod serde_bytes_as_seq {
            pub fn serialize<S: serde::Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
                s.serialize_bytes(bytes)
            }
        }
        let controls: String = (0u8..0x20).map(char::from).chain("\"\\/\u{7f}é\u{263A}\u{1F600}".chars()).collect();
        let value = All {
            t: 0.1,
            skipped: None,
            absent: None,
            odd: '\u{1F600}',
            kinds: vec![
                Kind::Unit,
                Kind::Newtype(-0.0),
                Kind::Tuple(7, f32::NAN),
                Kind::Struct { residual: 1e-300, id: "G05" },
            ],
            tagged: [Tagged::Fix { t: 1.5 }, Tagged::Other],
            unit: Unit,
            wrapper: Wrapper(vec![i64::MIN, 0, 3]),
            tuple: (true, i128::MIN, u128::MAX),
            bytes: vec![0, 127, 255],
            by_text: BTreeMap::from([("residual".into(), 0.5), (controls.clone(), f64::INFINITY)]),
            by_number: BTreeMap::from([(-3, Some(2.5)), (12, None)]),
            by_bool: BTreeMap::from([(false, ()), (true, ())]),
            text: controls,
            empty: Vec::new(),
            nothing: BTreeMap::new(),
        };
        for _ in 0..2 {
            let (mut json, mut compact) = (Vec::new(), Vec::new());
            to_json_and_compact(&value, &mut json, &mut compact).unwrap();
            let expected = serde_json::to_string(&value).unwrap();
            assert_eq!(String::from_utf8(json).unwrap(), expected);
            assert_eq!(compact, from_json(&expected).as_ref());
            assert_eq!(render(&compact).unwrap(), expected);
            assert_eq!(encode(&value).unwrap().as_ref(), compact.as_slice());
            let mut alone = Vec::new();
            to_json(&value, &mut alone).unwrap();
            assert_eq!(String::from_utf8(alone).unwrap(), expected);
        }
        // Float keys (a hand-written map: std's maps cannot key by float) are text in both
        // forms; a raw JSON value is refused, not written as a struct.
        struct FloatKeys;
        impl Serialize for FloatKeys {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                use serde::ser::SerializeMap;
                let mut map = s.serialize_map(Some(3))?;
                map.serialize_entry(&0.5_f64, &1.0)?;
                map.serialize_entry(&-1e300_f64, &2.5)?;
                map.serialize_entry(&0.1_f32, &3)?;
                map.end()
            }
        }
        let (mut json, mut compact) = (Vec::new(), Vec::new());
        to_json_and_compact(&FloatKeys, &mut json, &mut compact).unwrap();
        let expected = serde_json::to_string(&FloatKeys).unwrap();
        assert_eq!(String::from_utf8(json).unwrap(), expected);
        assert_eq!(compact, from_json(&expected).as_ref());
        assert_eq!(render(&compact).unwrap(), expected);
        let mut alone = Vec::new();
        to_json(&FloatKeys, &mut alone).unwrap();
        assert_eq!(String::from_utf8(alone).unwrap(), expected);
        let raw = serde_json::value::RawValue::from_string("[1, 2.5]".into()).unwrap();
        assert!(encode(&raw).is_err());
        assert!(to_json(&raw, &mut Vec::new()).is_err());
        let bad: BTreeMap<Vec<u8>, f64> = BTreeMap::from([(vec![1], 1.0)]);
        assert!(serde_json::to_string(&bad).is_err());
        assert!(encode(&bad).is_err());
        assert!(to_json(&bad, &mut Vec::new()).is_err());
        let nested: BTreeMap<String, BTreeMap<i8, f64>> = BTreeMap::from([("x".into(), BTreeMap::from([(1, 2.0)]))]);
        assert_eq!(render(&encode(&nested).unwrap()).unwrap(), serde_json::to_string(&nested).unwrap());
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
