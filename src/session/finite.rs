//! The last line of defence of the contract "no non-finite number ever leaves the service": a fix
//! is checked as it would be written — by serialising it, through a serializer that only looks
//! at the numbers (`FiniteCheck`) — so every field counts, including fields added later.
//! serde_json writes NaN and ±∞ as `null`, and a fix has no other `null` (every optional field of
//! [`wire::Fix`] is skipped when absent), so a `null` is a non-finite number; NMEA sentences are
//! text and are checked for `NaN`/`inf` themselves. Only on a failure is the fix walked again to
//! name the first offending field.

use serde::Serialize;
use serde::ser;

use crate::wire;

/// A serializer that writes nothing and looks only at the numbers: `Err` at the first NaN or
/// ±∞ (which serde_json would write as `null`). Every field of a type is visited as serialising
/// it would visit it, so a field added later counts without being named here; the text is never
/// made (the numbers are not formatted, the keys not escaped).
#[derive(Clone, Copy)]
struct FiniteCheck;

/// The one error [`FiniteCheck`] gives (or whatever a type's own `Serialize` reports).
#[derive(Debug)]
struct NonFinite;

impl std::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a non-finite number")
    }
}

impl std::error::Error for NonFinite {}

impl ser::Error for NonFinite {
    fn custom<T: std::fmt::Display>(_message: T) -> Self {
        NonFinite
    }
}

/// A number's verdict.
fn finite(value: f64) -> Result<(), NonFinite> {
    if value.is_finite() { Ok(()) } else { Err(NonFinite) }
}

/// `Ok(())` for every scalar serialize method but the floats.
macro_rules! accept {
    ($($method:ident: $t:ty),*) => {
        $(fn $method(self, _value: $t) -> Result<(), NonFinite> {
            Ok(())
        })*
    };
}

impl ser::Serializer for FiniteCheck {
    type Ok = ();
    type Error = NonFinite;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    accept!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64, serialize_char: char,
        serialize_str: &str, serialize_bytes: &[u8]);

    fn serialize_f32(self, value: f32) -> Result<(), NonFinite> {
        finite(f64::from(value))
    }

    fn serialize_f64(self, value: f64) -> Result<(), NonFinite> {
        finite(value)
    }

    fn serialize_none(self) -> Result<(), NonFinite> {
        Ok(())
    }

    fn serialize_some<T: ?Sized + Serialize>(self, value: &T) -> Result<(), NonFinite> {
        value.serialize(self)
    }

    fn serialize_unit(self) -> Result<(), NonFinite> {
        Ok(())
    }

    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), NonFinite> {
        Ok(())
    }

    fn serialize_unit_variant(self, _name: &'static str, _index: u32, _variant: &'static str) -> Result<(), NonFinite> {
        Ok(())
    }

    fn serialize_newtype_struct<T: ?Sized + Serialize>(self, _name: &'static str, value: &T) -> Result<(), NonFinite> {
        value.serialize(self)
    }

    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        value: &T,
    ) -> Result<(), NonFinite> {
        value.serialize(self)
    }

    fn serialize_seq(self, _len: Option<usize>) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_tuple(self, _len: usize) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_tuple_struct(self, _name: &'static str, _len: usize) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_map(self, _len: Option<usize>) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Self, NonFinite> {
        Ok(self)
    }

    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self, NonFinite> {
        Ok(self)
    }
}

/// The compound parts of [`FiniteCheck`]: each element, field, key and value checked in turn.
macro_rules! compound {
    ($($trait:ident :: $method:ident $(($key:ident))?),*) => {
        $(impl ser::$trait for FiniteCheck {
            type Ok = ();
            type Error = NonFinite;

            fn $method<T: ?Sized + Serialize>(&mut self, $($key: &'static str,)? value: &T) -> Result<(), NonFinite> {
                $(let _ = $key;)?
                value.serialize(*self)
            }

            fn end(self) -> Result<(), NonFinite> {
                Ok(())
            }
        })*
    };
}

compound!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field,
    SerializeStruct::serialize_field(key),
    SerializeStructVariant::serialize_field(key)
);

impl ser::SerializeMap for FiniteCheck {
    type Ok = ();
    type Error = NonFinite;

    fn serialize_key<T: ?Sized + Serialize>(&mut self, key: &T) -> Result<(), NonFinite> {
        key.serialize(*self)
    }

    fn serialize_value<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), NonFinite> {
        value.serialize(*self)
    }

    fn end(self) -> Result<(), NonFinite> {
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
    if value.serialize(FiniteCheck).is_ok() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::Session;

    /// A fix of a small 2-D session, every number finite.
    fn a_fix() -> wire::Fix {
        let config = wire::decode(r#"{"model": "clock_bias", "dimension": 2, "frame": "local"}"#).unwrap();
        let mut session = Session::new(config).unwrap();
        let epoch: wire::Epoch = wire::decode(
            r#"{"t": 0, "satellites": [{"id": "a", "position": [0, 0], "range": 3}, {"id": "b", "position": [5, 0], "range": 4}, {"id": "c", "position": [0, 5], "range": 4}, {"id": "d", "position": [5, 5], "range": 5}]}"#,
        )
        .unwrap();
        session.process_epoch(&epoch).unwrap().clone()
    }

    /// Every non-finite number is found wherever it sits — a vector, a nested struct, an
    /// option, an element of a list of structs — and named by its JSON path; a finite fix
    /// passes.
    #[test]
    fn a_non_finite_number_anywhere_is_found_and_named() {
        let fix = a_fix();
        assert_eq!(non_finite_path(&fix), None);
        type Spoil = fn(&mut wire::Fix);
        let cases: [(&str, Spoil); 5] = [
            ("position[1]", |f| f.position[1] = f64::NAN),
            ("clock_bias", |f| f.clock_bias = f64::INFINITY),
            ("diagnostics.p_condition", |f| f.diagnostics.p_condition = f64::NAN),
            ("residuals[2].innovation", |f| f.residuals[2].innovation = f64::NEG_INFINITY),
            ("clock_drift", |f| f.clock_drift = Some(f64::NAN)),
        ];
        for (path, spoil) in cases {
            let mut bad = fix.clone();
            spoil(&mut bad);
            assert_eq!(non_finite_path(&bad).as_deref(), Some(path));
        }
        let mut bad = fix;
        bad.nmea = Some(vec!["$GPGGA,ok".into(), "$GPGGA,NaN".into()]);
        assert_eq!(non_finite_path(&bad).as_deref(), Some("nmea[1]"));
    }
}
