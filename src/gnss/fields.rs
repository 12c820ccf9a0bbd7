//! Fixed-column field access for RINEX lines (RINEX 2.11 §A, 3.05 §A, 4.00 §A: every
//! record is a Fortran-style fixed-column line of ≤ 80 ASCII characters), with errors that
//! name the line and the field. Nothing here panics on short, blank or non-ASCII lines.

use std::fmt;

/// A malformed RINEX file: which file (when known), line (1-based), field, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    /// The file, when it was read through a `from_path` helper.
    pub file: Option<String>,
    /// 1-based line number (0: the file as a whole).
    pub line: usize,
    /// The field, as the RINEX specification names it (e.g. `"EPOCH/SAT flag"`, `"sqrt(A)"`).
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl ParseError {
    /// A problem with `field` at `line`.
    pub fn new(line: usize, field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self { file: None, line, field: field.into(), problem: problem.into() }
    }

    /// The same error, naming the file.
    pub fn in_file(mut self, file: impl Into<String>) -> Self {
        self.file = Some(file.into());
        self
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.file {
            write!(f, "{file}: ")?;
        }
        write!(f, "line {}: {}: {}", self.line, self.field, self.problem)
    }
}

impl std::error::Error for ParseError {}

/// One line of a RINEX file with its 1-based number.
#[derive(Clone, Copy, Debug)]
pub struct Line<'a> {
    /// The text, without the line terminator.
    pub text: &'a str,
    /// 1-based line number.
    pub number: usize,
}

impl<'a> Line<'a> {
    /// Columns `start..end` (0-based, end exclusive), clipped to the line; `""` past its end.
    /// A field that splits a multi-byte character (not ASCII, so not RINEX) is an error.
    pub fn columns(&self, start: usize, end: usize, field: &str) -> Result<&'a str, ParseError> {
        self.columns_named(start, end, || field.to_string())
    }

    /// [`Self::columns`] with the field's name made only for an error.
    fn columns_named(&self, start: usize, end: usize, field: impl FnOnce() -> String) -> Result<&'a str, ParseError> {
        let end = end.min(self.text.len());
        if start >= end {
            return Ok("");
        }
        self.text
            .get(start..end)
            .ok_or_else(|| ParseError::new(self.number, field(), "not ASCII text (RINEX files are ASCII)"))
    }

    /// The header label, columns 61–80 (RINEX §"header": `A20` at column 61), trimmed.
    pub fn label(&self) -> &'a str {
        self.columns(60, 80, "header label").unwrap_or("").trim()
    }

    /// A floating-point field (`F`/`D`/`E` formats; Fortran `D` exponents accepted);
    /// blank → `None`.
    pub fn float(&self, start: usize, end: usize, field: &str) -> Result<Option<f64>, ParseError> {
        self.float_named(start, end, || field.to_string())
    }

    /// [`Self::float`] with the field's name made only for an error (an observation's, which
    /// names the satellite and the code: thousands a file).
    pub fn float_named(&self, start: usize, end: usize, field: impl Fn() -> String) -> Result<Option<f64>, ParseError> {
        let text = trim(self.columns_named(start, end, &field)?);
        if text.is_empty() {
            return Ok(None);
        }
        parse_float(text).map(Some).ok_or_else(|| {
            ParseError::new(self.number, field(), format!("{text:?} (columns {}-{}) is not a number", start + 1, end))
        })
    }

    /// A required floating-point field.
    pub fn float_required(&self, start: usize, end: usize, field: &str) -> Result<f64, ParseError> {
        self.float(start, end, field)?.ok_or_else(|| {
            ParseError::new(self.number, field, format!("missing (columns {}-{} are blank)", start + 1, end))
        })
    }

    /// An integer field; blank → `None`.
    pub fn int(&self, start: usize, end: usize, field: &str) -> Result<Option<i64>, ParseError> {
        let text = trim(self.columns(start, end, field)?);
        if text.is_empty() {
            return Ok(None);
        }
        text.parse::<i64>().map(Some).map_err(|_| {
            ParseError::new(self.number, field, format!("{text:?} (columns {}-{}) is not an integer", start + 1, end))
        })
    }

    /// A required integer field.
    pub fn int_required(&self, start: usize, end: usize, field: &str) -> Result<i64, ParseError> {
        self.int(start, end, field)?.ok_or_else(|| {
            ParseError::new(self.number, field, format!("missing (columns {}-{} are blank)", start + 1, end))
        })
    }

    /// An error at this line.
    pub fn error(&self, field: &str, problem: impl Into<String>) -> ParseError {
        ParseError::new(self.number, field, problem)
    }
}

/// `text.trim()`, the common case by bytes: a field's ASCII blanks (`str::trim` decodes
/// characters), and `str::trim` itself when what is left starts or ends with anything but a
/// printable ASCII character (a vertical tab, a no-break space: white space too for it).
fn trim(text: &str) -> &str {
    let trimmed = text.trim_ascii();
    match (trimmed.as_bytes().first(), trimmed.as_bytes().last()) {
        (Some(first), Some(last)) if !(first.is_ascii_graphic() && last.is_ascii_graphic()) => text.trim(),
        _ => trimmed,
    }
}

/// Parse a Fortran number: `D`/`d` exponents become `E`.
pub fn parse_float(text: &str) -> Option<f64> {
    if let Some(value) = parse_short_decimal(text.as_bytes()) {
        return Some(value);
    }
    let value = match text.bytes().position(|b| b == b'D' || b == b'd') {
        // A navigation file's every number: the exponent letter swapped on the stack.
        Some(at) if text.len() <= 40 => {
            let mut buffer = [0u8; 40];
            buffer[..text.len()].copy_from_slice(text.as_bytes());
            buffer[at] = b'E';
            std::str::from_utf8(&buffer[..text.len()]).ok()?.parse::<f64>().ok()?
        }
        Some(_) => text.replace(['D', 'd'], "E").parse::<f64>().ok()?,
        None => text.parse::<f64>().ok()?,
    };
    value.is_finite().then_some(value)
}

/// Exact powers of ten, `10⁰ … 10²²` (every one an `f64` exactly).
const POWERS_OF_TEN: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

/// The shapes RINEX writes — `[+-]digits[.digits][(E|D|e|d)[+-]digits]`, an observation's
/// `F14.3` or a navigation record's `D19.12` — read in one pass when their digits make an
/// integer `m ≤ 2⁵³` and the decimal exponent `k` is within ±22: then `m` and `10^|k|` are
/// both exact `f64`s and one multiplication or division rounds once, so this is the correctly
/// rounded value — what `str::parse` gives, bit for bit (Clinger's fast path, which the
/// standard library takes too, after a general tokeniser that costs ~5× this). Anything else
/// (more digits, other exponents, other text) is `None`, for [`parse_float`]'s general path.
fn parse_short_decimal(bytes: &[u8]) -> Option<f64> {
    let (negative, body) = match bytes {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        _ => (false, bytes),
    };
    // The digits before and after the point, into one integer: wrapping, since more than 19
    // digits (which could wrap) go to the general path below anyway.
    let mut mantissa = 0u64;
    let digits_from = |mut i: usize, mantissa: &mut u64| {
        while let Some(d) = body.get(i).map(|b| b.wrapping_sub(b'0')).filter(|d| *d <= 9) {
            *mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
            i += 1;
        }
        i
    };
    let mut i = digits_from(0, &mut mantissa);
    let integer_digits = i;
    let mut fraction_digits = 0;
    if body.get(i) == Some(&b'.') {
        let end = digits_from(i + 1, &mut mantissa);
        fraction_digits = end - (i + 1);
        i = end;
    }
    let digits = integer_digits + fraction_digits;
    if digits == 0 || digits > 19 {
        return None;
    }
    let mut exponent = 0i32;
    if let Some(b'E' | b'e' | b'D' | b'd') = body.get(i) {
        i += 1;
        let exponent_negative = match body.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let mut value = 0u64;
        let end = digits_from(i, &mut value);
        // One to three digits: more are more than any exact case needs.
        if !(1..=3).contains(&(end - i)) {
            return None;
        }
        i = end;
        exponent = if exponent_negative { -(value as i32) } else { value as i32 };
    }
    if i != body.len() || mantissa > 1 << 53 {
        return None;
    }
    let k = exponent - fraction_digits as i32;
    let power = *POWERS_OF_TEN.get(k.unsigned_abs() as usize)?;
    // `m` is exact (≤ 2⁵³), so is the power: one rounding.
    let magnitude = if k < 0 { mantissa as f64 / power } else { mantissa as f64 * power };
    Some(if negative { -magnitude } else { magnitude })
}

/// Number the lines of a text (1-based), without terminators (`\n` or `\r\n`): `str::lines`,
/// numbered, with each line's end found by the `memchr` crate's vectorised search (the
/// standard library's searches a word at a time: ~1.4 instructions a byte of a RINEX file
/// against ~0.2).
pub fn lines(text: &str) -> Lines<'_> {
    Lines { rest: text, number: 0 }
}

/// The iterator of [`lines`].
pub struct Lines<'a> {
    rest: &'a str,
    number: usize,
}

impl<'a> Iterator for Lines<'a> {
    type Item = Line<'a>;

    #[inline]
    fn next(&mut self) -> Option<Line<'a>> {
        if self.rest.is_empty() {
            return None;
        }
        self.number += 1;
        let text = match memchr::memchr(b'\n', self.rest.as_bytes()) {
            Some(end) => {
                // `\n` is one byte: both halves are on character boundaries.
                let (line, rest) = (&self.rest[..end], &self.rest[end + 1..]);
                self.rest = rest;
                line.strip_suffix('\r').unwrap_or(line)
            }
            // The last line without a terminator keeps a bare `\r`, as `str::lines` does.
            None => std::mem::take(&mut self.rest),
        };
        Some(Line { text, number: self.number })
    }
}

/// The first line of a RINEX file, `RINEX VERSION / TYPE`, and its version (F9.2), checked to
/// be one this crate reads (2.10–4.xx); the caller checks the file type (column 21).
pub fn version_line<'a>(lines: &mut impl Iterator<Item = Line<'a>>) -> Result<(Line<'a>, f64), ParseError> {
    let first = lines.next().ok_or_else(|| ParseError::new(0, "RINEX VERSION / TYPE", "empty file"))?;
    if first.label() != "RINEX VERSION / TYPE" {
        return Err(first.error("RINEX VERSION / TYPE", "the first line must be the RINEX VERSION / TYPE header line"));
    }
    let version = first.float_required(0, 9, "RINEX version")?;
    if !(2.0..5.0).contains(&version) {
        return Err(first.error("RINEX version", format!("version {version} is not supported (2.10-4.xx)")));
    }
    Ok((first, version))
}

/// Calendar fields checked for range (RINEX epochs): month 1–12, day 1–31, hour 0–23,
/// minute 0–59, second in [0, 61) (a leap-second epoch in UTC-tagged files).
pub fn check_calendar(
    line: &Line<'_>,
    month: i64,
    day: i64,
    hour: i64,
    minute: i64,
    second: f64,
) -> Result<(u32, u32, u32, u32), ParseError> {
    let check = |value: i64, low: i64, high: i64, field: &str| {
        if (low..=high).contains(&value) {
            Ok(value as u32)
        } else {
            Err(line.error(field, format!("{value} is outside {low}..={high}")))
        }
    };
    let m = check(month, 1, 12, "epoch month")?;
    let d = check(day, 1, 31, "epoch day")?;
    let h = check(hour, 0, 23, "epoch hour")?;
    let mi = check(minute, 0, 59, "epoch minute")?;
    if !(0.0..61.0).contains(&second) {
        return Err(line.error("epoch second", format!("{second} is outside [0, 61)")));
    }
    Ok((m, d, h, mi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fortran_numbers_and_blank_fields() {
        let line = Line { text: "    1.1180D-08  1.4900D-08 -5.9600d-08           ", number: 7 };
        assert_eq!(line.float(2, 14, "alpha0").unwrap(), Some(1.1180e-08));
        assert_eq!(line.float(26, 38, "alpha2").unwrap(), Some(-5.96e-08));
        assert_eq!(line.float(38, 50, "alpha3").unwrap(), None);
        assert_eq!(line.float(70, 90, "past the end").unwrap(), None);
        let err = line.float(10, 16, "alpha0").unwrap_err();
        assert_eq!(err.line, 7);
        assert!(err.to_string().contains("alpha0"), "{err}");
        assert!(parse_float("NaN").is_none() && parse_float("inf").is_none());
        // The exponent letter, short and long: the same numbers as with `E`.
        for text in ["-1.525063547670D-10", "5.153730749130d+03", "1D5", &format!("{}D-3", "9".repeat(50))] {
            assert_eq!(parse_float(text), text.replace(['D', 'd'], "E").parse().ok(), "{text}");
        }
        assert_eq!(parse_float("1.0D+01D"), None);
        // Blanks are what `str::trim` takes for white space, ASCII or not.
        for (text, blank) in
            [(" \x0b 1.5\x0b", false), ("\u{a0}1.5\u{3000}", false), ("\x0b\x0b\x0b", true), ("\t \u{85}", true)]
        {
            let line = Line { text, number: 1 };
            assert_eq!(line.float(0, 40, "f").unwrap(), (!blank).then_some(1.5), "{text:?}");
            assert_eq!(trim(text), text.trim(), "{text:?}");
        }
        for text in ["", " ", "1", " 1 ", "\x0c-2\r", "a b", " \u{a0}", "\u{e9}1 ", " 1\u{e9}"] {
            assert_eq!(trim(text), text.trim(), "{text:?}");
        }
    }

    /// [`parse_float`] before its fast path: the exponent letter swapped, then `str::parse`.
    fn general_parse_float(text: &str) -> Option<f64> {
        let value = text.replacen(['D', 'd'], "E", 1).parse::<f64>().ok()?;
        value.is_finite().then_some(value)
    }

    /// The one-pass reading of RINEX's shapes is `str::parse`'s value bit for bit (signed
    /// zeros included), on every shape RINEX writes and on text near them that it must leave
    /// to the general path: 200 000 generated fields, and crafted edge cases.
    #[test]
    fn the_short_decimal_path_is_the_general_parse_to_the_bit() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let same = |text: &str| {
            let (fast, general) = (parse_float(text), general_parse_float(text));
            assert_eq!(fast.map(f64::to_bits), general.map(f64::to_bits), "{text:?}");
            if let Some(value) = parse_short_decimal(text.as_bytes()) {
                assert_eq!(Some(value.to_bits()), general.map(f64::to_bits), "{text:?}");
            }
        };
        let (mut fast_taken, mut cases) = (0, 0);
        for _ in 0..200_000 {
            let r = next();
            let sign = if r & 64 == 0 { 1.0 } else { -1.0 };
            let text = match r % 4 {
                // An observation, F14.3 (pseudoranges, Dopplers, signal strengths).
                0 => format!("{:.3}", (next() % 40_000_000_000) as f64 / 1000.0 * sign),
                // A navigation record, D19.12: of a broadcast parameter's magnitude (10⁻¹³ to
                // 10⁸), or of any finite magnitude at all.
                1 | 2 => {
                    let value = if r % 4 == 1 {
                        (1.0 + (next() % 9_000_000) as f64 / 1e6) * 10f64.powi((next() % 22) as i32 - 13) * sign
                    } else {
                        f64::from_bits(next() >> 2) * sign
                    };
                    let text = format!("{value:.12E}");
                    let (mantissa, exponent) = text.split_once('E').unwrap();
                    let exponent: i32 = exponent.parse().unwrap();
                    format!("{mantissa}D{}{:02}", if exponent < 0 { '-' } else { '+' }, exponent.abs())
                }
                // Random digits, point and exponent anywhere.
                _ => {
                    let len = 1 + (next() % 24) as usize;
                    let alphabet = b"0123456789012345678901234567890123456789.-+EeDd x";
                    (0..len).map(|_| alphabet[(next() % alphabet.len() as u64) as usize] as char).collect()
                }
            };
            fast_taken += usize::from(parse_short_decimal(text.as_bytes()).is_some());
            cases += 1;
            same(&text);
        }
        for text in [
            "-0",
            "-0.000",
            "+0.0",
            "0",
            ".5",
            "5.",
            "-.5",
            "+.5",
            ".",
            "-",
            "+",
            "",
            "1e",
            "1e+",
            "1D-",
            "1.5D+01",
            "9007199254740992",
            "9007199254740993",
            "9007199254740993.0",
            "1e22",
            "1e23",
            "1e-22",
            "1e-23",
            "4.9406564584124654e-324",
            "1.7976931348623157e308",
            "1e309",
            "123456789012345678",
            "1234567890123456789",
            "12345678901234567890",
            "0.000000000000000000001",
            "1E0005",
            "1E005",
            "1.0.0",
            "1..0",
            "1e1.5",
            "1 ",
            " 1",
            "0x10",
            "1_0",
            "infinity",
            "-nan",
            "1.0D+01D",
            "00000000000000000001",
            "2.5E-1",
            "3.0d+2",
        ] {
            same(text);
        }
        // Most generated fields took the fast path, so it is what was compared.
        assert!(fast_taken * 5 > cases * 2, "{fast_taken} of {cases}");
    }

    #[test]
    fn non_ascii_is_an_error_not_a_panic() {
        let line = Line { text: "ab\u{e9}cd", number: 3 };
        assert!(line.columns(0, 3, "f").is_err());
        assert_eq!(line.columns(0, 2, "f").unwrap(), "ab");
    }

    /// [`lines`] is `str::lines`, numbered: every mix of `\n`, `\r\n`, bare `\r`, empty
    /// lines, a last line with and without its terminator, and multi-byte text.
    #[test]
    fn lines_are_the_standard_librarys() {
        let pieces = ["", "a", "\n", "\r\n", "\r", "é", "G05 1.5", "\n\n"];
        let mut rng = crate::sim::rng::Rng::seed_from(7);
        for _ in 0..3000 {
            let mut text = String::new();
            for _ in 0..rng.next_u64() % 9 {
                text.push_str(pieces[(rng.next_u64() % pieces.len() as u64) as usize]);
            }
            let ours: Vec<(usize, &str)> = lines(&text).map(|l| (l.number, l.text)).collect();
            let standard: Vec<(usize, &str)> = text.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
            assert_eq!(ours, standard, "{text:?}");
        }
    }
}
