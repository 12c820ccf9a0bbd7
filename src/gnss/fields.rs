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
        let text = self.columns_named(start, end, &field)?.trim();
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
        let text = self.columns(start, end, field)?.trim();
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

/// Parse a Fortran number: `D`/`d` exponents become `E`.
pub fn parse_float(text: &str) -> Option<f64> {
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

/// Number the lines of a text (1-based), without terminators (`\n` or `\r\n`).
pub fn lines(text: &str) -> impl Iterator<Item = Line<'_>> {
    text.lines().enumerate().map(|(i, text)| Line { text, number: i + 1 })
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
    }

    #[test]
    fn non_ascii_is_an_error_not_a_panic() {
        let line = Line { text: "ab\u{e9}cd", number: 3 };
        assert!(line.columns(0, 3, "f").is_err());
        assert_eq!(line.columns(0, 2, "f").unwrap(), "ab");
    }
}
