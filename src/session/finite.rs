//! The last line of defence of the contract "no non-finite number ever leaves the service": a fix
//! is checked as it would be written — by serialising it — so every field counts, including
//! fields added later. serde_json writes NaN and ±∞ as `null`, and a fix has no other `null`
//! (every optional field of [`wire::Fix`] is skipped when absent), so a `null` is a non-finite
//! number; NMEA sentences are text and are checked for `NaN`/`inf` themselves. Only on a failure
//! is the fix walked again to name the first offending field.

use std::io;

use serde::Serialize;
use serde_json::ser::Formatter;

use crate::wire;

/// serde_json's compact formatting, but a `null` is an error; the text goes nowhere, so the
/// numbers are not formatted at all (serde_json hands a formatter only finite floats: NaN and
/// ±∞ are written by `write_null`).
struct RefuseNull;

impl Formatter for RefuseNull {
    fn write_null<W: ?Sized + io::Write>(&mut self, _writer: &mut W) -> io::Result<()> {
        Err(io::Error::other("non-finite"))
    }

    fn write_f64<W: ?Sized + io::Write>(&mut self, _writer: &mut W, _value: f64) -> io::Result<()> {
        Ok(())
    }

    fn write_f32<W: ?Sized + io::Write>(&mut self, _writer: &mut W, _value: f32) -> io::Result<()> {
        Ok(())
    }

    fn write_u64<W: ?Sized + io::Write>(&mut self, _writer: &mut W, _value: u64) -> io::Result<()> {
        Ok(())
    }

    fn write_i64<W: ?Sized + io::Write>(&mut self, _writer: &mut W, _value: i64) -> io::Result<()> {
        Ok(())
    }

    fn write_u32<W: ?Sized + io::Write>(&mut self, _writer: &mut W, _value: u32) -> io::Result<()> {
        Ok(())
    }
}

/// The JSON path of the first non-finite number of `fix` (`diagnostics.p_condition`,
/// `residuals[2].innovation`, `nmea[0]`), or `None` when every number is finite.
pub(crate) fn non_finite_path(fix: &wire::Fix) -> Option<String> {
    if let Some(at) = first_null(fix) {
        return Some(at);
    }
    let bad_sentence = |s: &String| s.contains("NaN") || s.contains("inf");
    fix.nmea.as_ref().and_then(|n| n.iter().position(bad_sentence)).map(|i| format!("nmea[{i}]"))
}

/// The path of the first number of `value` that serialises as `null` (NaN, ±∞), for a type
/// that never serialises a `null` otherwise; `None` when there is none.
pub(crate) fn first_null<T: Serialize>(value: &T) -> Option<String> {
    let mut serializer = serde_json::Serializer::with_formatter(io::sink(), RefuseNull);
    if value.serialize(&mut serializer).is_ok() {
        return None;
    }
    fn walk(value: &serde_json::Value, at: &str) -> Option<String> {
        match value {
            serde_json::Value::Null => Some(at.to_string()),
            serde_json::Value::Array(items) => {
                items.iter().enumerate().find_map(|(i, v)| walk(v, &format!("{at}[{i}]")))
            }
            serde_json::Value::Object(map) => map.iter().find_map(|(k, v)| {
                let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                walk(v, &path)
            }),
            _ => None,
        }
    }
    Some(serde_json::to_value(value).ok().and_then(|v| walk(&v, "")).unwrap_or_default())
}
