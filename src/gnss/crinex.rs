//! Compact RINEX ("Hatanaka compression") back to RINEX observation text: Compact RINEX 1.0
//! (for RINEX 2.xx) and 3.0 (for RINEX 3.xx and 4.xx), written line for line as Hatanaka's
//! CRX2RNX 4.1.0 writes it.
//!
//! Specification: Y. Hatanaka, "A Compression Format and Tools for GNSS Observation Data",
//! Bulletin of the Geospatial Information Authority of Japan 55 (2008) 21–30, and the RNXCMP
//! 4.1.0 distribution (`RNXCMP.txt`, and its decoder `crx2rnx.c`, whose behaviour on every
//! record kind is what this module follows). The format, as read here:
//!
//! - **Header.** `CRINEX VERS   / TYPE` (`1.0` or `3.0` in columns 1–3), `CRINEX PROG / DATE`,
//!   then the RINEX header, written out with its trailing blanks removed. Its
//!   `# / TYPES OF OBSERV` (RINEX 2) or `SYS / # / OBS TYPES` (RINEX 3/4, per system) give the
//!   number of observation fields per satellite.
//! - **Epoch record**, as a *text difference* against the previous one: a space keeps the
//!   previous character, `&` turns it into a space, any other character replaces it, and a
//!   longer line extends it. A record starting with `&` (RINEX 2) or `>` (RINEX 3/4) is new,
//!   not a difference, and starts every satellite's data afresh. In Compact RINEX 1.0 the
//!   whole satellite list is on the one line (RINEX 2 writes it 12 per line, continued on lines
//!   indented by 32 columns); in 3.0 it starts in column 42. RINEX 2 epoch records are written
//!   with the clock offset in columns 69–80, RINEX 3/4 ones in columns 42–56.
//! - **Receiver clock offset**, one line: empty when there is none, else an integer in units of
//!   the offset's last decimal (`F12.9` in RINEX 2, `F15.12` in RINEX 3/4), differenced like an
//!   observation (below).
//! - **One line per satellite**: the observation fields separated by one space, each an integer
//!   in units of 0.001 (the last decimal of `F14.3`), empty for a missing observation. A field
//!   `n&value` starts an arc of difference order `n` (at most [`MAX_DIFF_ORDER`]): that epoch
//!   carries the value, the next its first difference, and so on up to the `n`-th difference,
//!   which every later epoch carries. A missing observation ends its arc; so does a satellite's
//!   absence from an epoch. After the last separator comes the string of LLI and signal-strength
//!   digits (two per field), text-differenced against the satellite's previous one.
//! - **Event flags 2–5** (and 6): the epoch record and the special records it announces pass
//!   through unchanged (header records among them may change the observation types); the next
//!   epoch record is then a new one. Compact RINEX 3.0 lines starting with `&` before an epoch
//!   record are skipped, and a line starting with DOS end-of-file (`^Z`) ends the data.
//!
//! CRX2RNX's ways of writing the text are kept: blanks at the end of every line are removed,
//! values below 1 lose their leading zero (`.123`, `-.123`; `.000012345678` for a clock
//! offset), and a missing observation's LLI and signal-strength columns stay blank in Compact
//! RINEX 1.0 but are written in 3.0. On the files RNX2CRX writes, the output is CRX2RNX's byte
//! for byte, but for one CRX2RNX bug: a negative clock offset whose lowest eight digits are
//! zeros is written as its value, where CRX2RNX 4.1.0 writes −0.000300000000 s as
//! `-.000200000000` (its sign digit comes from the lower eight digits). On other input this
//! module differs only where CRX2RNX would go wrong or stop:
//!
//! - anything CRX2RNX stops at with an error, *and* an epoch record it cannot read (which it
//!   skips, to the next new epoch record, with a warning and exit code 2) is a [`ParseError`]
//!   naming the line of the compressed text. So is a last line without its newline (a
//!   truncated file: CRX2RNX's "the file seems to be truncated", which it does not notice when
//!   that line is an event's epoch record);
//! - numbers are `-?[0-9]+` and nothing else (CRX2RNX's `atol` takes any prefix);
//! - a flag string shorter than its fields is blank-padded (CRX2RNX writes NUL bytes and loses
//!   the rest of the epoch);
//! - up to [`MAX_SATELLITES`] satellites per epoch (the RINEX `I3` count), not CRX2RNX's 100;
//!   its [`MAX_TYPES`] observation types per system are kept.
//!
//! Compact RINEX 3.1 (RNXCMP 4.2.0, for RINEX 4.02 with picosecond records) is not read: it is
//! an error naming the version, as it is for CRX2RNX 4.1.0.

use super::fields::ParseError;

/// The label of the first line of a Compact RINEX file (columns 61–80).
pub const CRINEX_LABEL: &str = "CRINEX VERS   / TYPE";
/// The highest order of difference an arc may have (CRX2RNX `MAX_DIFF_ORDER`).
pub const MAX_DIFF_ORDER: usize = 5;
/// The most observation types of one system (CRX2RNX and RNX2CRX `MAXTYPE`).
pub const MAX_TYPES: usize = 100;
/// The most satellites in one epoch: what the RINEX `I3` satellite count holds.
pub const MAX_SATELLITES: usize = 999;

/// Where the label of a header line starts (0-based column; RINEX §"header": `A20` at 61).
const LABEL_COLUMN: usize = 60;
/// What CRX2RNX compares of each label (its `strncmp` lengths).
const CRINEX_LABEL_PREFIX: &[u8] = b"CRINEX VERS   / TYP";
const RINEX_LABEL: &[u8] = b"RINEX VERSION / TYPE";
const END_OF_HEADER: &[u8] = b"END OF HEADER";
const TYPES_V2: &[u8] = b"# / TYPES OF OBSERV";
const TYPES_V3: &[u8] = b"SYS / # / OBS TYPES";
/// The column of the RINEX format version's integer digit (`F9.2`, `     3.05`).
const RINEX_VERSION_DIGIT: usize = 5;
/// A line starting with this ends the data (DOS end of file).
const DOS_EOF: u8 = 0x1a;
/// Observations: `F14.3`, as integers in units of 0.001.
const OBS_WIDTH: usize = 14;
const OBS_DECIMALS: u32 = 3;
/// CRX2RNX's range of an observation: its `%8ld` upper part above the five lowest digits
/// must fit in eight columns, so ten columns of integer part, sign included.
const OBS_MAX: i64 = 9_999_999_999_999;
const OBS_MIN: i64 = -999_999_999_999;
/// An LLI and a signal-strength column per observation.
const FLAGS_PER_FIELD: usize = 2;
/// RINEX 2 writes five observations per line.
const V2_FIELDS_PER_LINE: usize = 5;
/// RINEX 2 writes twelve satellites per epoch line; continuation lines are indented.
const V2_SATELLITES_PER_LINE: usize = 12;
const V2_CONTINUATION_INDENT: usize = 32;
/// The width of a satellite id in a satellite list (`G05`).
const SAT_ID_WIDTH: usize = 3;

/// The two layouts of RINEX epoch records (RINEX 2.11 table A2; RINEX 3.05/4.00 table A3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// ` yy mm dd hh mm ss.sssssss  f nnn` + 12 satellites, clock offset at columns 69–80.
    Rinex2,
    /// `> yyyy mm dd hh mm ss.sssssss  f nnn` + 6 blanks, clock offset at columns 42–56.
    Rinex3,
}

impl Layout {
    /// The first character of a compressed epoch record that is new rather than a difference.
    fn new_record(self) -> u8 {
        match self {
            Layout::Rinex2 => b'&',
            Layout::Rinex3 => b'>',
        }
    }

    /// The first character of a RINEX epoch record.
    fn record_start(self) -> u8 {
        match self {
            Layout::Rinex2 => b' ',
            Layout::Rinex3 => b'>',
        }
    }

    /// The column of the epoch flag (`I1`).
    fn flag_column(self) -> usize {
        match self {
            Layout::Rinex2 => 28,
            Layout::Rinex3 => 31,
        }
    }

    /// The column where the satellite count (`I3`) starts.
    fn count_column(self) -> usize {
        self.flag_column() + 1
    }

    /// The column where the satellite list starts.
    fn list_column(self) -> usize {
        match self {
            Layout::Rinex2 => 32,
            Layout::Rinex3 => 41,
        }
    }

    /// How much of the epoch record is written before the clock offset.
    fn clock_column(self) -> usize {
        match self {
            Layout::Rinex2 => 68,
            Layout::Rinex3 => 41,
        }
    }

    /// Decimals of the receiver clock offset (`F12.9`, `F15.12`).
    fn clock_decimals(self) -> u32 {
        match self {
            Layout::Rinex2 => 9,
            Layout::Rinex3 => 12,
        }
    }
}

/// Compact RINEX 1.0 leaves the flags of a missing observation blank; 3.0 writes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Version {
    V1,
    V3,
}

/// One line of the compressed text, as CRX2RNX's `fgets` reads it.
#[derive(Clone, Copy, Debug)]
struct Record<'a> {
    /// Without the line terminator (`\n` or `\r\n`).
    text: &'a str,
    /// 1-based line number.
    number: usize,
    /// Whether a newline ended it (the last line of a text may lack one).
    terminated: bool,
}

impl<'a> Record<'a> {
    fn bytes(&self) -> &'a [u8] {
        self.text.as_bytes()
    }

    fn error(&self, field: &str, problem: impl Into<String>) -> ParseError {
        ParseError::new(self.number, field, problem)
    }

    /// The text, which is to be differenced, if it is ASCII.
    fn ascii(&self, field: &str) -> Result<&'a [u8], ParseError> {
        if self.text.is_ascii() {
            Ok(self.bytes())
        } else {
            Err(self.error(field, "not ASCII text (Compact RINEX records are ASCII)"))
        }
    }
}

/// The compressed text, line by line.
struct Reader<'a> {
    rest: &'a str,
    number: usize,
}

impl<'a> Reader<'a> {
    /// The next line, `None` at the end of the text.
    fn next(&mut self) -> Option<Record<'a>> {
        if self.rest.is_empty() {
            return None;
        }
        self.number += 1;
        let (text, terminated) = match self.rest.split_once('\n') {
            Some((line, rest)) => {
                self.rest = rest;
                (line.strip_suffix('\r').unwrap_or(line), true)
            }
            None => (std::mem::take(&mut self.rest), false),
        };
        Some(Record { text, number: self.number, terminated })
    }

    /// A line that must follow, whole (CRX2RNX's `read_chk_line`).
    fn record(&mut self, field: &str) -> Result<Record<'a>, ParseError> {
        match self.next() {
            Some(record) if record.terminated => Ok(record),
            Some(record) => Err(record.error(field, "the line has no end: the file is truncated")),
            None => Err(ParseError::new(self.number, field, "the file ends here: it is truncated")),
        }
    }

    /// The next line that is not a Compact RINEX 3.0 escape line (`&` first).
    fn next_skipping_escapes(&mut self, version: Version) -> Option<Record<'a>> {
        loop {
            let record = self.next()?;
            if !(version == Version::V3 && record.bytes().first() == Some(&b'&')) {
                return Some(record);
            }
        }
    }
}

/// The decompressed RINEX text, and where each of its lines came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Decompressed {
    /// The RINEX observation text, every line ending in `\n`.
    pub text: String,
    /// For each line of `text`, the 1-based line of the compressed text it was written from.
    sources: Vec<usize>,
}

impl Decompressed {
    /// The line of the compressed text that the 1-based `line` of [`Self::text`] was written
    /// from (0 for 0 or a line past the end).
    pub fn source_line(&self, line: usize) -> usize {
        line.checked_sub(1).and_then(|i| self.sources.get(i)).copied().unwrap_or(0)
    }

    /// An error found in [`Self::text`], moved to the compressed line it came from; its problem
    /// names the line of the decompressed text.
    pub fn locate(&self, mut error: ParseError) -> ParseError {
        if error.line > 0 {
            error.problem = format!("{} (line {} of the decompressed RINEX text)", error.problem, error.line);
            error.line = self.source_line(error.line);
        }
        error
    }
}

/// Decompress a Compact RINEX 1.0 or 3.0 file to the RINEX observation text CRX2RNX writes.
/// Errors name the line of `text`.
pub fn decompress(text: &str) -> Result<String, ParseError> {
    decompress_mapped(text).map(|d| d.text)
}

/// [`decompress`], keeping for each output line the line of `text` it was written from.
pub fn decompress_mapped(text: &str) -> Result<Decompressed, ParseError> {
    let mut decoder = Decoder::new(text);
    decoder.header()?;
    decoder.data()?;
    let Output { text: bytes, sources } = decoder.out;
    // Lines passed through are whole lines of `text`, everything else is ASCII: UTF-8 by
    // construction, checked rather than assumed.
    let text = String::from_utf8(bytes)
        .map_err(|_| ParseError::new(0, "Compact RINEX", "the decompressed text is not UTF-8"))?;
    Ok(Decompressed { text, sources })
}

/// The RINEX text being written.
struct Output {
    text: Vec<u8>,
    sources: Vec<usize>,
}

impl Output {
    /// End the current line, written from compressed line `source`.
    fn end(&mut self, source: usize) {
        self.text.push(b'\n');
        self.sources.push(source);
    }

    fn line(&mut self, text: &[u8], source: usize) {
        self.text.extend_from_slice(text);
        self.end(source);
    }

    fn spaces(&mut self, n: usize) {
        self.text.resize(self.text.len() + n, b' ');
    }

    /// Remove the blanks at the end of the line being written.
    fn trim_blanks(&mut self) {
        let end = self.text.iter().rposition(|&c| c != b' ').map_or(0, |i| i + 1);
        self.text.truncate(end);
    }
}

/// One observation's arc: difference order, and the value with its differences.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Arc {
    /// The order of difference reached; −1 before the first value (and for a missing field).
    order: i8,
    /// The order the arc was started with; −1 for a missing field.
    arc_order: i8,
    /// `u[0]` is what the line carried, `u[k]` its (order − k)-th difference, `u[order]` the value.
    u: [i64; MAX_DIFF_ORDER + 1],
}

impl Arc {
    const MISSING: Arc = Arc { order: -1, arc_order: -1, u: [0; MAX_DIFF_ORDER + 1] };

    /// A value or difference as read, continuing `previous` if not started here.
    fn read(start: Option<i8>, carried: i64, previous: &Arc) -> Arc {
        let (order, arc_order) = match start {
            Some(n) => (-1, n),
            None => (previous.order, previous.arc_order),
        };
        let mut u = [0; MAX_DIFF_ORDER + 1];
        u[0] = carried;
        Arc { order, arc_order, u }
    }

    /// Undo the differencing against the previous epoch's arc: the value, `None` for a missing
    /// field, `Err(())` on overflow.
    fn integrate(&mut self, previous: &Arc) -> Result<Option<i64>, ()> {
        if self.arc_order < 0 {
            return Ok(None);
        }
        // While the arc builds up, the k-th difference adds the previous (k-1)-th; after, the k-th.
        let shift = if self.order < self.arc_order {
            self.order += 1;
            0
        } else {
            1
        };
        let order = usize::try_from(self.order).map_err(|_| ())?.min(MAX_DIFF_ORDER);
        for k in 0..order {
            self.u[k + 1] = self.u[k].checked_add(previous.u[k + shift]).ok_or(())?;
        }
        Ok(Some(self.u[order]))
    }
}

/// A satellite of the current or the previous epoch.
#[derive(Clone, Debug, Default)]
struct Sat {
    id: [u8; SAT_ID_WIDTH],
    /// Index in the previous epoch, if it was there.
    previous: Option<usize>,
    /// The line of its data.
    line: usize,
    fields: Vec<Arc>,
    /// LLI and signal strength, two per field.
    flags: Vec<u8>,
}

/// The receiver clock offset's arc (CRX2RNX's `clk1`, `clk0`, `clk_order`, `clk_arc_order`).
struct Clock {
    current: Arc,
    previous: Arc,
    /// Whether the current epoch has one.
    present: bool,
}

struct Decoder<'a> {
    reader: Reader<'a>,
    out: Output,
    version: Version,
    layout: Layout,
    /// RINEX 2: the number of observation types.
    types_v2: usize,
    /// RINEX 3/4: the number of observation types by system letter.
    types_v3: [Option<usize>; 256],
    /// The epoch record as restored so far (the base of the next text difference).
    epoch: Vec<u8>,
    previous: Vec<Sat>,
    previous_count: usize,
    current: Vec<Sat>,
    /// The current epoch's flag difference strings, one per satellite.
    diffs: Vec<&'a [u8]>,
    clock: Clock,
}

/// `atoi` as CRX2RNX uses it on fixed columns: leading white space, an optional sign, the
/// digits up to the first other character (0 without any), saturating.
fn atoi(text: &[u8]) -> i64 {
    let blanks = text.iter().take_while(|c| matches!(c, b' ' | b'\t' | b'\n' | 0x0b | 0x0c | b'\r')).count();
    let mut rest = &text[blanks..];
    let negative = rest.first() == Some(&b'-');
    if matches!(rest.first(), Some(b'-' | b'+')) {
        rest = &rest[1..];
    }
    let magnitude = rest
        .iter()
        .take_while(|c| c.is_ascii_digit())
        .fold(0i64, |v, c| v.saturating_mul(10).saturating_add(i64::from(c - b'0')));
    if negative { -magnitude } else { magnitude }
}

/// A Compact RINEX integer: `-?[0-9]+`, at most 18 digits.
fn integer(text: &[u8]) -> Option<i64> {
    const MAX_DIGITS: usize = 18;
    let (negative, digits) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, text),
    };
    if digits.is_empty() || digits.len() > MAX_DIGITS || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let magnitude = digits.iter().fold(0i64, |v, c| v * 10 + i64::from(c - b'0'));
    Some(if negative { -magnitude } else { magnitude })
}

/// A field: `n&value` starts an arc of order `n`, a bare value continues one.
fn field_value(text: &[u8]) -> Result<(Option<i8>, i64), String> {
    let (start, number) = match text {
        [n, b'&', rest @ ..] => {
            let order = n.wrapping_sub(b'0');
            if usize::from(order) > MAX_DIFF_ORDER {
                return Err(format!(
                    "{:?}: the arc order must be a digit 0-{MAX_DIFF_ORDER}",
                    String::from_utf8_lossy(text)
                ));
            }
            (Some(order as i8), rest)
        }
        _ => (None, text),
    };
    let value = integer(number).ok_or_else(|| format!("{:?} is not an integer", String::from_utf8_lossy(text)))?;
    Ok((start, value))
}

/// CRX2RNX's `repair`: apply the text difference `diff` to `base`.
fn repair(base: &mut Vec<u8>, diff: &[u8]) {
    let common = base.len().min(diff.len());
    for (b, &d) in base.iter_mut().zip(&diff[..common]) {
        match d {
            b' ' => {}
            b'&' => *b = b' ',
            _ => *b = d,
        }
    }
    base.extend(diff[common..].iter().map(|&d| if d == b'&' { b' ' } else { d }));
}

/// CRX2RNX's `CHOP_BLANK`: without trailing blanks, but never shorter than one character.
fn chop_blanks(line: &[u8]) -> &[u8] {
    let mut end = line.len();
    while end > 1 && line[end - 1] == b' ' {
        end -= 1;
    }
    &line[..end]
}

/// The label of a header line (columns 61 on), `""` if there is none.
fn label(line: &[u8]) -> &[u8] {
    line.get(LABEL_COLUMN..).unwrap_or(b"")
}

/// An observation in CRX2RNX's `F14.3` (`.123` below 1). `false` if it does not fit.
fn push_observation(out: &mut Vec<u8>, value: i64) -> bool {
    if !(OBS_MIN..=OBS_MAX).contains(&value) {
        return false;
    }
    push_fixed(out, value, OBS_DECIMALS, OBS_WIDTH);
    true
}

/// A clock offset in CRX2RNX's `F12.9`/`F15.12`: at most two columns before the point, sign
/// included, and no `0` there. `false` if it does not fit.
fn push_clock(out: &mut Vec<u8>, value: i64, decimals: u32) -> bool {
    const INTEGER_COLUMNS: usize = 2;
    let scale = 10i64.pow(decimals);
    if !(-10 * scale < value && value < 100 * scale) {
        return false;
    }
    push_fixed(out, value, decimals, INTEGER_COLUMNS + 1 + decimals as usize);
    true
}

/// `value` × 10^−decimals right-aligned in `width` columns, without a `0` before the point;
/// the caller has checked that it fits.
fn push_fixed(out: &mut Vec<u8>, value: i64, decimals: u32, width: usize) {
    const MAX_WIDTH: usize = 24;
    let mut buffer = [b' '; MAX_WIDTH];
    let width = width.min(MAX_WIDTH);
    let field = &mut buffer[..width];
    let mut magnitude = value.unsigned_abs();
    let mut i = width;
    for _ in 0..decimals {
        i -= 1;
        field[i] = b'0' + (magnitude % 10) as u8;
        magnitude /= 10;
    }
    i -= 1;
    field[i] = b'.';
    while magnitude > 0 && i > 0 {
        i -= 1;
        field[i] = b'0' + (magnitude % 10) as u8;
        magnitude /= 10;
    }
    if value < 0 && i > 0 {
        field[i - 1] = b'-';
    }
    out.extend_from_slice(field);
}

impl<'a> Decoder<'a> {
    fn new(text: &'a str) -> Self {
        // RINEX text is about 3.4 times its Compact RINEX; a line is about 50 characters.
        const EXPANSION: usize = 4;
        const LINE_LENGTH: usize = 50;
        Decoder {
            reader: Reader { rest: text, number: 0 },
            out: Output {
                text: Vec::with_capacity(text.len().saturating_mul(EXPANSION)),
                sources: Vec::with_capacity(text.len().saturating_mul(EXPANSION) / LINE_LENGTH),
            },
            version: Version::V1,
            layout: Layout::Rinex2,
            types_v2: 0,
            types_v3: [None; 256],
            epoch: Vec::new(),
            previous: Vec::new(),
            previous_count: 0,
            current: Vec::new(),
            diffs: Vec::new(),
            // CRX2RNX starts with order 0 of an arc of order 0.
            clock: Clock {
                current: Arc { order: 0, arc_order: 0, ..Arc::MISSING },
                previous: Arc::MISSING,
                present: false,
            },
        }
    }

    /// The two Compact RINEX lines, then the RINEX header, written out.
    fn header(&mut self) -> Result<(), ParseError> {
        let first = match self.reader.next() {
            None => return Err(ParseError::new(0, "CRINEX VERS / TYPE", "empty file")),
            Some(first) if !first.terminated => {
                return Err(first.error("CRINEX VERS / TYPE", "the line has no end: the file is truncated"));
            }
            Some(first) => first,
        };
        let bytes = first.bytes();
        if !label(bytes).starts_with(CRINEX_LABEL_PREFIX) {
            return Err(first.error("CRINEX VERS / TYPE", "not a Compact RINEX file (no CRINEX VERS / TYPE label)"));
        }
        self.version = match bytes.get(..3) {
            Some(b"1.0") => Version::V1,
            Some(b"3.0") => Version::V3,
            _ => {
                let version = first.text.get(..20).unwrap_or(first.text).trim();
                return Err(first.error(
                    "CRINEX VERS / TYPE",
                    format!("Compact RINEX version {version:?} is not supported (1.0 and 3.0)"),
                ));
            }
        };
        self.reader.record("CRINEX PROG / DATE")?;
        let rinex = self.reader.record("RINEX VERSION / TYPE")?;
        let line = chop_blanks(rinex.bytes());
        self.layout = match (label(line).starts_with(RINEX_LABEL), line.get(RINEX_VERSION_DIGIT)) {
            (true, Some(b'2')) => Layout::Rinex2,
            (true, Some(b'3' | b'4')) => Layout::Rinex3,
            _ => {
                return Err(rinex.error(
                    "RINEX VERSION / TYPE",
                    "the third line must be the RINEX VERSION / TYPE line of a RINEX 2.xx, 3.xx or 4.xx file",
                ));
            }
        };
        self.out.line(line, rinex.number);
        loop {
            let record = self.reader.record("END OF HEADER")?;
            let line = chop_blanks(record.bytes());
            self.out.line(line, record.number);
            self.header_record(line, &record)?;
            if label(line).starts_with(END_OF_HEADER) {
                return Ok(());
            }
        }
    }

    /// Observation types from a header line (also inside the data, after an event flag).
    fn header_record(&mut self, line: &[u8], record: &Record<'_>) -> Result<(), ParseError> {
        let check = |count: i64, field: &str| {
            usize::try_from(count).ok().filter(|n| *n <= MAX_TYPES).ok_or_else(|| {
                record.error(field, format!("{count} observation types (0-{MAX_TYPES}: CRX2RNX's limit)"))
            })
        };
        let label = label(line);
        if label.starts_with(TYPES_V2) && line.get(RINEX_VERSION_DIGIT).is_some_and(|c| *c != b' ') {
            self.types_v2 = check(atoi(line), "# / TYPES OF OBSERV")?;
        } else if label.starts_with(TYPES_V3) {
            // A1,2X,I3: the system letter, then the count (continuation lines have no letter).
            const COUNT_COLUMN: usize = 3;
            if let Some(&letter) = line.first().filter(|c| **c != b' ') {
                let count = atoi(line.get(COUNT_COLUMN..).unwrap_or(b""));
                self.types_v3[usize::from(letter)] = Some(check(count, "SYS / # / OBS TYPES")?);
            }
        }
        Ok(())
    }

    /// Epoch after epoch to the end of the text.
    fn data(&mut self) -> Result<(), ParseError> {
        while let Some(mut record) = self.reader.next_skipping_escapes(self.version) {
            let new = loop {
                let bytes = record.bytes();
                if bytes.first() == Some(&self.layout.new_record()) {
                    match bytes.get(self.layout.flag_column()) {
                        Some(b'0' | b'1') => break true,
                        Some(_) => match self.event(record)? {
                            Some(next) => record = next,
                            None => return Ok(()),
                        },
                        None => return Err(record.error("epoch record", "too short to hold the epoch flag")),
                    }
                } else if bytes.first() == Some(&DOS_EOF) {
                    return Ok(());
                } else {
                    break false;
                }
            };
            self.epoch(record, new)?;
        }
        Ok(())
    }

    /// An epoch with flag 2-6: it and its special records pass through; returns the next epoch
    /// record, which must be new (`None` at the end of the text).
    fn event(&mut self, first: Record<'a>) -> Result<Option<Record<'a>>, ParseError> {
        const MIN_EVENT_LENGTH: usize = 29;
        let mut record = first;
        loop {
            if !record.terminated {
                return Err(record.error("epoch record", "the line has no end: the file is truncated"));
            }
            let line = chop_blanks(record.bytes());
            self.out.text.push(self.layout.record_start());
            self.out.line(line.get(1..).unwrap_or(b""), record.number);
            if line.len() > MIN_EVENT_LENGTH {
                let count = atoi(line.get(self.layout.count_column()..).unwrap_or(b""));
                for _ in 0..count.max(0) {
                    let special = self.reader.record("special records")?;
                    let line = chop_blanks(special.bytes());
                    self.out.line(line, special.number);
                    self.header_record(line, &special)?;
                }
            }
            let Some(next) = self.reader.next_skipping_escapes(self.version) else {
                return Ok(None);
            };
            let bytes = next.bytes();
            let flag = bytes.get(self.layout.flag_column()).copied();
            if bytes.first() != Some(&self.layout.new_record())
                || bytes.len() < MIN_EVENT_LENGTH
                || !flag.is_some_and(|c| c.is_ascii_digit())
            {
                return Err(next.error(
                    "epoch record",
                    format!(
                        "after an event the epoch record must be new (start with '{}')",
                        self.layout.new_record() as char
                    ),
                ));
            }
            if matches!(flag, Some(b'0' | b'1')) {
                return Ok(Some(next));
            }
            record = next;
        }
    }

    /// An epoch with flag 0 or 1: the epoch record, the clock offset and each satellite's line.
    fn epoch(&mut self, record: Record<'a>, new: bool) -> Result<(), ParseError> {
        let layout = self.layout;
        let diff = record.ascii("epoch record")?;
        if new {
            self.epoch.clear();
            self.previous_count = 0;
        }
        repair(&mut self.epoch, diff);
        // CRX2RNX's test of a restored record: its first character, the two blanks before the
        // epoch flag, and the flag a digit.
        let flag = layout.flag_column();
        if self.epoch.first() != Some(&layout.record_start())
            || self.epoch.get(flag - 2..flag) != Some(b"  ")
            || !self.epoch.get(flag).is_some_and(|c| c.is_ascii_digit())
        {
            return Err(record.error(
                "epoch record",
                format!(
                    "{:?} is not an epoch record (CRX2RNX would skip to the next new one)",
                    String::from_utf8_lossy(&self.epoch)
                ),
            ));
        }
        self.epoch.truncate(chop_blanks(&self.epoch).len());
        let count = atoi(self.epoch.get(layout.count_column()..).unwrap_or(b""));
        let count = usize::try_from(count)
            .ok()
            .filter(|n| *n <= MAX_SATELLITES)
            .ok_or_else(|| record.error("number of satellites", format!("{count} (0-{MAX_SATELLITES})")))?;
        let list = layout.list_column();
        if count > 0 && self.epoch.len() < list + SAT_ID_WIDTH * count {
            let listed = self.epoch.len().saturating_sub(list) / SAT_ID_WIDTH;
            return Err(record.error("satellite list", format!("{count} satellites announced, {listed} listed")));
        }
        if self.current.len() < count {
            self.current.resize_with(count, Sat::default);
        }
        for (i, sat) in self.current[..count].iter_mut().enumerate() {
            let start = list + SAT_ID_WIDTH * i;
            sat.id.copy_from_slice(&self.epoch[start..start + SAT_ID_WIDTH]);
            let types = match layout {
                Layout::Rinex2 => Some(self.types_v2),
                Layout::Rinex3 => self.types_v3[usize::from(sat.id[0])],
            };
            let Some(types) = types else {
                return Err(record.error(
                    "satellite list",
                    format!(
                        "{}: its system has no SYS / # / OBS TYPES in the header",
                        String::from_utf8_lossy(&sat.id)
                    ),
                ));
            };
            sat.fields.clear();
            sat.fields.resize(types, Arc::MISSING);
            sat.previous = self.previous[..self.previous_count].iter().position(|p| p.id == sat.id);
        }
        self.read_clock()?;
        let mut diffs = std::mem::take(&mut self.diffs);
        diffs.clear();
        for i in 0..count {
            diffs.push(self.read_satellite(i)?);
        }
        self.write_epoch_record(&record, count)?;
        self.write_observations(count, &diffs)?;
        self.diffs = diffs;
        std::mem::swap(&mut self.previous, &mut self.current);
        self.previous_count = count;
        self.clock.previous = self.clock.current;
        Ok(())
    }

    /// The receiver clock offset line.
    fn read_clock(&mut self) -> Result<(), ParseError> {
        const FIELD: &str = "receiver clock offset";
        let record = self.reader.record(FIELD)?;
        let clock = &mut self.clock;
        let bytes = record.bytes();
        clock.present = !bytes.is_empty();
        if !clock.present {
            clock.current.order = -1;
            return Ok(());
        }
        let (start, value) = field_value(bytes).map_err(|e| record.error(FIELD, e))?;
        if let Some(order) = start {
            clock.current.order = -1;
            clock.current.arc_order = order;
        }
        clock.current.u[0] = value;
        clock.current.integrate(&clock.previous).map_err(|()| record.error(FIELD, "the offset overflows"))?;
        Ok(())
    }

    /// Satellite `i`'s line: its fields as read; returns its flag difference string.
    fn read_satellite(&mut self, i: usize) -> Result<&'a [u8], ParseError> {
        let record = self.reader.record("observations")?;
        let bytes = record.ascii("observations")?;
        let sat = &mut self.current[i];
        sat.line = record.number;
        let previous = sat.previous.map(|p| &self.previous[p]);
        let name = String::from_utf8_lossy(&sat.id);
        let mut rest = bytes;
        for (j, arc) in sat.fields.iter_mut().enumerate() {
            let field = match rest.iter().position(|&c| c == b' ') {
                Some(end) => {
                    let field = &rest[..end];
                    rest = &rest[end + 1..];
                    field
                }
                None => std::mem::take(&mut rest),
            };
            if field.is_empty() {
                *arc = Arc::MISSING;
                continue;
            }
            let what = || format!("observation {} of {name}", j + 1);
            let (start, value) = field_value(field).map_err(|e| record.error(&what(), e))?;
            let before = match (start, previous) {
                (Some(_), _) => &Arc::MISSING,
                (None, None) => {
                    return Err(record.error(&what(), "a satellite new in this epoch, but its arc is not started (n&)"));
                }
                (None, Some(p)) => match p.fields.get(j) {
                    Some(a) if a.arc_order >= 0 => a,
                    _ => {
                        return Err(
                            record.error(&what(), "missing in the previous epoch, but its arc is not started (n&)")
                        );
                    }
                },
            };
            *arc = Arc::read(start, value, before);
        }
        Ok(rest)
    }

    /// The RINEX epoch record, with its clock offset and (RINEX 2) continuation lines.
    fn write_epoch_record(&mut self, record: &Record<'_>, count: usize) -> Result<(), ParseError> {
        let layout = self.layout;
        let epoch = &self.epoch;
        let head = &epoch[..epoch.len().min(layout.clock_column())];
        let out = &mut self.out;
        if self.clock.present {
            out.text.extend_from_slice(head);
            if layout == Layout::Rinex2 {
                out.spaces(layout.clock_column() - head.len());
            }
            let value = usize::try_from(self.clock.current.order).ok().and_then(|k| self.clock.current.u.get(k));
            let value = value.copied();
            let fits = value.is_some_and(|v| push_clock(&mut out.text, v, layout.clock_decimals()));
            if !fits {
                return Err(ParseError::new(
                    record.number + 1,
                    "receiver clock offset",
                    "the offset does not fit the RINEX format",
                ));
            }
            out.end(record.number);
        } else if layout == Layout::Rinex2 {
            out.line(head, record.number);
        } else {
            out.line(chop_blanks(head), record.number);
        }
        if layout == Layout::Rinex2 {
            let continued = &epoch[head.len()..];
            for chunk in continued
                .chunks(SAT_ID_WIDTH * V2_SATELLITES_PER_LINE)
                .take(count.div_ceil(V2_SATELLITES_PER_LINE).saturating_sub(1))
            {
                out.spaces(V2_CONTINUATION_INDENT);
                out.line(chunk, record.number);
            }
        }
        Ok(())
    }

    /// Every satellite's observations, restored, with their flags.
    fn write_observations(&mut self, count: usize, diffs: &[&[u8]]) -> Result<(), ParseError> {
        let layout = self.layout;
        let out = &mut self.out;
        for (sat, diff) in self.current[..count].iter_mut().zip(diffs) {
            if layout == Layout::Rinex3 {
                out.text.extend_from_slice(&sat.id);
            }
            let types = sat.fields.len();
            let previous = sat.previous.map(|p| &self.previous[p]);
            sat.flags.clear();
            if let Some(p) = previous {
                sat.flags.extend_from_slice(&p.flags[..p.flags.len().min(FLAGS_PER_FIELD * types)]);
            }
            repair(&mut sat.flags, diff);
            sat.flags.resize(FLAGS_PER_FIELD * types, b' ');
            for (j, arc) in sat.fields.iter_mut().enumerate() {
                let before = previous.and_then(|p| p.fields.get(j)).unwrap_or(&Arc::MISSING);
                let error = |problem: &str| {
                    ParseError::new(
                        sat.line,
                        format!("observation {} of {}", j + 1, String::from_utf8_lossy(&sat.id)),
                        problem,
                    )
                };
                let flag = &mut sat.flags[FLAGS_PER_FIELD * j..FLAGS_PER_FIELD * (j + 1)];
                match arc.integrate(before).map_err(|()| error("the value overflows"))? {
                    Some(value) => {
                        if !push_observation(&mut out.text, value) {
                            return Err(error("the value does not fit the RINEX format (F14.3)"));
                        }
                        out.text.extend_from_slice(flag);
                    }
                    None if self.version == Version::V1 => {
                        out.spaces(OBS_WIDTH + FLAGS_PER_FIELD);
                        flag.fill(b' ');
                    }
                    None => {
                        out.spaces(OBS_WIDTH);
                        out.text.extend_from_slice(flag);
                    }
                }
                if j + 1 == types || (layout == Layout::Rinex2 && (j + 1) % V2_FIELDS_PER_LINE == 0) {
                    out.trim_blanks();
                    out.end(sat.line);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two Compact RINEX lines and a RINEX header.
    fn compact(crinex: &str, rinex_header: &str) -> String {
        format!(
            "{crinex:<20}{:<40}{CRINEX_LABEL}\n{:<40}{:<20}CRINEX PROG / DATE\n{rinex_header}",
            "COMPACT RINEX FORMAT", "RNX2CRX ver.4.1.0", "03-May-24 00:00"
        )
    }

    const GPS_C1C: &str = "     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    1 C1C                                                  SYS / # / OBS TYPES
                                                            END OF HEADER
";

    const GPS_C1C_L1C: &str = "     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    2 C1C L1C                                              SYS / # / OBS TYPES
                                                            END OF HEADER
";

    fn data_of(text: &str) -> &str {
        let end = text.find("END OF HEADER\n").expect("a header") + "END OF HEADER\n".len();
        &text[end..]
    }

    /// One pseudorange over six epochs, an arc of order 3. Values (mm): 21834790641, then
    /// first differences 1000, 1200, 1400, 1610, 1820; second 200, 200, 210, 210; third 0, 10,
    /// 0. The line carries the value, then Δ¹, Δ², and Δ³ from the fourth epoch on.
    #[test]
    fn an_arc_of_order_3_carries_the_value_then_its_differences() {
        let crx = compact("3.0", GPS_C1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n\n3&21834790641 &8\n"
            + "                   3\n\n1000\n"
            + "                 1 &\n\n200\n"
            + "                   3\n\n0\n"
            + "                 2 &\n\n10\n"
            + "                   3\n\n0\n";
        let rinex = decompress(&crx).unwrap();
        assert_eq!(
            data_of(&rinex),
            "> 2024 05 03 00 00  0.0000000  0  1
G05  21834790.641 8
> 2024 05 03 00 00 30.0000000  0  1
G05  21834791.641 8
> 2024 05 03 00 01  0.0000000  0  1
G05  21834792.841 8
> 2024 05 03 00 01 30.0000000  0  1
G05  21834794.241 8
> 2024 05 03 00 02  0.0000000  0  1
G05  21834795.851 8
> 2024 05 03 00 02 30.0000000  0  1
G05  21834797.671 8
"
        );
        // The header passes through.
        assert!(rinex.starts_with(GPS_C1C));
    }

    /// The text difference: a space keeps, `&` blanks, anything else replaces, longer extends.
    #[test]
    fn text_differences() {
        let mut epoch = b"> 2024 05 03 00 00 30.0000000  0 12".to_vec();
        repair(&mut epoch, b"                 1 &");
        assert_eq!(epoch, b"> 2024 05 03 00 01  0.0000000  0 12");
        repair(&mut epoch, format!("{:34}9{:6}G05&E11", "", "").as_bytes());
        assert_eq!(epoch, b"> 2024 05 03 00 01  0.0000000  0 19      G05 E11");
        let mut empty = Vec::new();
        repair(&mut empty, b"&&18");
        assert_eq!(empty, b"  18");
        assert_eq!(chop_blanks(b"G05   "), b"G05");
        assert_eq!(chop_blanks(b"    "), b" ");
        assert_eq!(chop_blanks(b""), b"");
    }

    /// A missing C1C (empty field) ends its arc; it comes back with `3&`. The flags "␣817"
    /// become "␣␣␣7" (difference "␣&&"), then "␣8␣7" (difference "␣8"). Compact RINEX 3.0
    /// writes a missing observation's flags (blank here).
    #[test]
    fn a_missing_observation_ends_its_arc_and_flags_are_text_differences() {
        let crx = compact("3.0", GPS_C1C_L1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n\n3&21834790641 3&114742641639 &817\n"
            + "                   3\n\n 1000  &&\n"
            + "                 1 &\n\n3&21834792000 0  8\n";
        assert_eq!(
            data_of(&decompress(&crx).unwrap()),
            "> 2024 05 03 00 00  0.0000000  0  1
G05  21834790.641 8 114742641.63917
> 2024 05 03 00 00 30.0000000  0  1
G05                 114742642.639 7
> 2024 05 03 00 01  0.0000000  0  1
G05  21834792.000 8 114742643.639 7
"
        );
        // A value for the missing field without a new arc cannot be restored.
        let bad = compact("3.0", GPS_C1C_L1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n\n3&21834790641 3&114742641639 &817\n"
            + "                   3\n\n 1000  &&\n"
            + "                 1 &\n\n1359 0  8\n";
        let err = decompress(&bad).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (14, "observation 1 of G05"), "{err}");
        assert!(err.problem.contains("missing in the previous epoch"), "{err}");
    }

    /// RINEX 2 (Compact RINEX 1.0): 13 satellites on one compressed line become 12 plus a
    /// continuation line; the clock offset (F12.9, 3&123456789 then Δ¹ 1000) goes to columns
    /// 69-80 without a leading zero.
    #[test]
    fn rinex2_epoch_records_with_clock_offset_and_continuation_lines() {
        let header = "     2.11           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE
     1    C1                                                # / TYPES OF OBSERV
                                                            END OF HEADER
";
        let list: String = (1..=13).map(|k| format!("G{k:02}")).collect();
        let mut crx = compact("1.0", header) + "&24  5  3  0  0  0.0000000  0 13" + &list + "\n3&123456789\n";
        let mut expected = format!(" 24  5  3  0  0  0.0000000  0 13{}  .123456789\n{:32}G13\n", &list[..36], "");
        for k in 1..=13 {
            crx += &format!("3&{}\n", 20_000_000_000i64 + 1000 * k);
            expected += &format!("  {}.000\n", 20_000_000 + k);
        }
        // G13 sets: count 13 -> 12, its id blanked with "&&&"; every range +0.5 m.
        crx += &format!("{:16}3{:14}2{:36}&&&\n1000\n", "", "", "");
        expected += &format!(" 24  5  3  0  0 30.0000000  0 12{}  .123457789\n", &list[..36]);
        for k in 1..=12 {
            crx += "500\n";
            expected += &format!("  {}.500\n", 20_000_000 + k);
        }
        assert_eq!(data_of(&decompress(&crx).unwrap()), expected);
    }

    /// RINEX 2: five observations per line, blank fields with blank flags (Compact RINEX 1.0
    /// blanks the flags of a missing field, so a returning L2 writes its "7" again), trailing
    /// blanks removed, and a value below 1 without its leading zero.
    #[test]
    fn rinex2_five_observations_per_line_and_missing_fields() {
        let header = "     2.11           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE
     6    C1    L1    L2    P2    S1    S2                  # / TYPES OF OBSERV
                                                            END OF HEADER
";
        let crx = compact("1.0", header)
            + "&24  5  3  0  0  0.0000000  0  1G05\n\n"
            + "3&21834790641 3&114742641639 3&89409919741 3&21834797094 3&47300 3&46800   18 7\n"
            + "                3\n\n1000 1000  1000  100\n"
            + "              1 &\n\n0 0 3&89409921741 0 3&47500 -47250      7     5\n";
        assert_eq!(
            data_of(&decompress(&crx).unwrap()),
            " 24  5  3  0  0  0.0000000  0  1G05
  21834790.641   114742641.63918  89409919.741 7  21834797.094          47.300
        46.800
 24  5  3  0  0 30.0000000  0  1G05
  21834791.641   114742642.63918                  21834798.094
        46.900
 24  5  3  0  1  0.0000000  0  1G05
  21834792.641   114742643.63918  89409921.741 7  21834799.094          47.500
         -.250 5
"
        );
    }

    /// A flag-4 epoch and its two special records pass through (one announces Galileo's
    /// types, so that E11 can follow); a Compact RINEX 3.0 escape line (`&`) is skipped; the
    /// next epoch record is new and starts every arc anew.
    #[test]
    fn events_pass_through_and_the_next_epoch_starts_anew() {
        let crx = compact("3.0", GPS_C1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n\n3&21834790641 &&\n"
            + "> 2024 05 03 00 00 15.0000000  4  2\n"
            + "ANTENNA REPLACED                                            COMMENT\n"
            + "E    1 C1C                                                  SYS / # / OBS TYPES\n"
            + "& an escape line\n"
            + "> 2024 05 03 00 00 30.0000000  0  2      G05E11\n\n3&21834791641 &&\n3&23000000500 &5\n";
        let rinex = decompress_mapped(&crx).unwrap();
        assert_eq!(
            data_of(&rinex.text),
            "> 2024 05 03 00 00  0.0000000  0  1
G05  21834790.641
> 2024 05 03 00 00 15.0000000  4  2
ANTENNA REPLACED                                            COMMENT
E    1 C1C                                                  SYS / # / OBS TYPES
> 2024 05 03 00 00 30.0000000  0  2
G05  21834791.641
E11  23000000.500 5
"
        );
        // Each output line comes from its compressed line (the header lines too).
        let sources: Vec<usize> = (1..=rinex.text.lines().count()).map(|l| rinex.source_line(l)).collect();
        assert_eq!(sources, [3, 4, 5, 6, 8, 9, 10, 11, 13, 15, 16]);
        assert_eq!(rinex.source_line(0), 0);
        assert_eq!(rinex.source_line(99), 0);
        // After an event the epoch record must be new.
        let bad = crx.replace("> 2024 05 03 00 00 30", "  2024 05 03 00 00 30");
        let err = decompress(&bad).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (13, "epoch record"), "{err}");
    }

    /// Clock offsets -0.0003, -0.000300000001, +0.0003, -1 s (F15.12, in ps): 3&-300000000,
    /// then Δ¹ = -1, Δ² = 600000002, Δ³ = -1001500000003 (what RNX2CRX wrote).
    #[test]
    fn clock_offsets_are_differenced_and_written_as_their_value() {
        let crx = compact("3.0", GPS_C1C_L1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n3&-300000000\n3&21834790641 3&114742641639 &&18\n"
            + "                   3\n-1\n0 0\n"
            + "                 1 &\n600000002\n0 0\n"
            + "                   3\n-1001500000003\n0 0\n";
        let rinex = decompress(&crx).unwrap();
        let clocks: Vec<&str> = rinex.lines().filter(|l| l.starts_with('>')).map(|l| &l[41..]).collect();
        // CRX2RNX 4.1.0 writes the first as " -.000200000000": its sign trick fails when the
        // lowest eight digits are zeros.
        assert_eq!(clocks, [" -.000300000000", " -.000300000001", "  .000300000000", "-1.000000000000"]);
    }

    #[test]
    fn observations_and_clock_offsets_are_written_as_crx2rnx_writes_them() {
        let observation = |v: i64| {
            let mut out = Vec::new();
            push_observation(&mut out, v).then(|| String::from_utf8(out).unwrap())
        };
        for (value, text) in [
            (0, "          .000"),
            (1, "          .001"),
            (-1, "         -.001"),
            (999, "          .999"),
            (1000, "         1.000"),
            (-1234, "        -1.234"),
            (12_345, "        12.345"),
            (-99_999, "       -99.999"),
            (100_000, "       100.000"),
            (21_834_790_641, "  21834790.641"),
            (OBS_MAX, "9999999999.999"),
            (OBS_MIN, "-999999999.999"),
        ] {
            assert_eq!(observation(value).as_deref(), Some(text), "{value}");
        }
        assert_eq!(observation(OBS_MAX + 1), None);
        assert_eq!(observation(OBS_MIN - 1), None);
        let clock = |v: i64, decimals: u32| {
            let mut out = Vec::new();
            push_clock(&mut out, v, decimals).then(|| String::from_utf8(out).unwrap())
        };
        for (value, decimals, text) in [
            (0, 12, "  .000000000000"),
            (123_456_789, 9, "  .123456789"),
            (-1, 9, " -.000000001"),
            (5_000_000_000, 9, " 5.000000000"),
            (99_999_999_999, 9, "99.999999999"),
            (-9_999_999_999, 9, "-9.999999999"),
        ] {
            assert_eq!(clock(value, decimals).as_deref(), Some(text), "{value}");
        }
        assert_eq!(clock(100_000_000_000, 9), None);
        assert_eq!(clock(-10_000_000_000, 9), None);
    }

    #[test]
    fn malformed_files_are_errors_naming_line_and_field() {
        let good = compact("3.0", GPS_C1C_L1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n\n3&21834790641 3&114742641639 &817\n";
        let error = |text: &str| decompress(text).unwrap_err();
        // The last line without its newline: truncated.
        let err = error(good.trim_end_matches('\n'));
        assert_eq!((err.line, err.field.as_str()), (8, "observations"), "{err}");
        assert!(err.problem.contains("truncated"), "{err}");
        // The file ends before the clock line.
        let cut = &good[..good.find("G05\n").unwrap() + 4];
        assert_eq!(error(cut).field, "receiver clock offset");
        // A satellite new in the epoch without n&.
        let err = error(&good.replace("3&21834790641 3&", "21834790641 3&"));
        assert_eq!((err.line, err.field.as_str()), (8, "observation 1 of G05"), "{err}");
        // Not an integer; an arc order above 5; a value F14.3 cannot hold.
        assert!(error(&good.replace("3&21834790641", "3&2183479x641")).problem.contains("not an integer"));
        assert!(error(&good.replace("3&21834790641", "6&21834790641")).problem.contains("arc order"));
        assert!(error(&good.replace("3&21834790641", "3&99999999999999999")).problem.contains("does not fit"));
        // A system without types in the header.
        assert!(error(&good.replace("G05\n", "E05\n")).problem.contains("SYS / # / OBS TYPES"));
        // More satellites announced than listed.
        assert_eq!(error(&good.replace("0  1      G05", "0  2      G05")).field, "satellite list");
        // Not an epoch record.
        assert_eq!(error(&good.replace("0.0000000  0  1", "0.0000000x 0  1")).field, "epoch record");
        // Not Compact RINEX; version 3.1 (picosecond records); RINEX 5.
        assert_eq!(error("").line, 0);
        assert!(error(GPS_C1C).problem.contains("not a Compact RINEX file"));
        assert!(error(&good.replacen("3.0 ", "3.1 ", 1)).problem.contains("\"3.1\" is not supported"));
        assert_eq!(error(&good.replacen("     3.04", "     5.00", 1)).field, "RINEX VERSION / TYPE");
        // Too many observation types (CRX2RNX's limit).
        assert!(error(&good.replacen("G    2", "G  101", 1)).problem.contains("101 observation types"));
    }

    /// Every truncation of a file is an error or the decompression of a shorter file: a prefix
    /// of the whole output, ending at an epoch.
    #[test]
    fn a_truncated_file_is_an_error_or_a_prefix() {
        let crx = compact("3.0", GPS_C1C_L1C)
            + "> 2024 05 03 00 00  0.0000000  0  1      G05\n3&-300000000\n3&21834790641 3&114742641639 &&18\n"
            + "> 2024 05 03 00 00 15.0000000  4  1\n"
            + "ANTENNA REPLACED                                            COMMENT\n"
            + "> 2024 05 03 00 00 30.0000000  0  2      G05G07\n\n3&21834791641 3&114742641639 &&18\n"
            + "3&21000000000  &&18\n"
            + "                 1 &\n\n1000 1000\n1000\n";
        let whole = decompress(&crx).unwrap();
        let mut line_counts = std::collections::BTreeSet::new();
        for cut in 0..crx.len() {
            if let Ok(text) = decompress(&crx[..cut]) {
                assert!(whole.starts_with(&text), "cut at {cut}:\n{text}");
                line_counts.insert(text.lines().count());
            }
        }
        // The header (3 lines), the first epoch (+2), the event (+2), the second epoch (+3):
        // a cut anywhere else is an error.
        assert_eq!(line_counts.into_iter().collect::<Vec<_>>(), [3, 5, 7, 10]);
        assert_eq!(whole.lines().count(), 13);
    }
}
