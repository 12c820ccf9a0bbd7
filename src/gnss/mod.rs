//! Real GNSS files in: RINEX observation and navigation files reduced to the epochs the
//! observer consumes (`observer::Epoch<3>`, which a session takes directly), and fixes out as
//! NMEA 0183, CSV or GeoJSON.
//!
//! ```text
//! obs text ──► Observations::parse ─┐
//!                                   ├─► reduce() ──► ReducedEpoch { epoch: observer::Epoch<3> }
//! nav text ──► Navigation::parse ───┘                 └─► session (or session::convert::wire_epoch: epochs.jsonl)
//! wire::Fix ──► output::{nmea, csv_row, geojson}
//! ```
//!
//! - [`obs`]: RINEX 2.10/2.11/3.0x/4.00 observation files (first-frequency code of GPS,
//!   Galileo, BeiDou; epoch flags; RINEX 2 multi-line satellite lists), also as Compact RINEX.
//! - [`crinex`]: Compact RINEX 1.0/3.0 (Hatanaka) decompression, as CRX2RNX does it.
//! - [`nav`]: RINEX 2/3/4 navigation files (GPS LNAV, Galileo I/NAV and F/NAV, BeiDou D1/D2;
//!   Klobuchar coefficients).
//! - [`ephemeris`]: IS-GPS-200 Table 20-IV orbits and §20.3.3.3.3.1 clocks.
//! - [`atmosphere`]: Klobuchar (IS-GPS-200 §20.3.3.5.2.5) and Saastamoinen delays.
//! - [`reduce`](mod@reduce): the reduction itself (transmit time, Sagnac rotation, clock, group
//!   delay, delays, elevation mask; snapshot least squares for the correction position).
//! - [`output`]: NMEA GGA/RMC/GSA, CSV and GeoJSON from `wire::Fix`.
//! - [`rtcm`]: RTCM 3 (10403.3) streams: framing with CRC-24Q, MSM4–7 and 1002/1004
//!   observations assembled into `ObsEpoch`s, 1019/1042/1044/1045/1046 ephemerides into
//!   `Ephemeris`, 1005/1006 station positions. Bytes in, no I/O.
//! - [`time`]: GPS time as whole + fractional seconds, weeks, leap seconds.
//!
//! Parsing is from `&str`; only the `from_path` helpers open files, and they read gzip-compressed
//! files (`.gz`, recognised by their first two bytes, RFC 1952) as well as plain ones.
//! Malformed input is an error naming the line and the field ([`ParseError`]), never a panic.
//!
//! **Why a parser of our own, not the `rinex` crate.** The maintained RINEX crate is
//! `rinex` 0.24 (nav-solutions, formerly rtk-rs/georust). It does build offline from
//! crates.io with rustc 1.95, but: it is MPL-2.0, a file-level copyleft licence, not
//! MIT/Apache-2.0 like this crate; with the `obs,nav` features it pulls in the ANISE
//! astrodynamics toolkit, hifitime, geo, ICU and dhall (221 crates; a cold
//! `cargo build --release -j1` took 10 min 40 s on this 2-core machine, versus a few
//! seconds for this module); and its ephemeris evaluation does not expose the exact
//! transmit-time, Sagnac and clock choices that the fixtures were reduced with. What we
//! need (C1/C1C-class pseudoranges, epoch flags and broadcast ephemerides with `D`
//! exponents) comes to about 700 lines of fixed-column parsing, written here against the
//! RINEX 2.11, 3.05 and 4.00 specifications and checked on both fixture files.

pub mod atmosphere;
pub mod crinex;
pub mod ephemeris;
pub mod fields;
pub mod nav;
pub mod obs;
pub mod output;
pub mod reduce;
pub mod rtcm;
pub mod system;
pub mod time;

pub use fields::ParseError;
pub use nav::{Ephemeris, Klobuchar, Merged, Navigation};
pub use obs::{ObsEpoch, Observations, Pseudorange};
pub use reduce::{
    CorrectionPosition, DroppedEpoch, Exclusion, PositionSource, ReducedEpoch, Reducer, Reduction, ReductionOptions,
    Snapshot, reduce,
};
pub use system::{SatId, System, parse_systems};
pub use time::GpsTime;

/// The elevation mask the reduction applies unless told otherwise (the crate's one default).
pub use crate::geodesy::DEFAULT_ELEVATION_MASK_DEG;

use std::io::Read;
use std::path::Path;

/// A RINEX file could not be read or parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum GnssError {
    /// Malformed content: file, line and field.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// The file starts as gzip but its stream is corrupt or truncated.
    #[error("{path}: corrupt gzip stream: {message}")]
    Gzip {
        /// The file.
        path: String,
        /// What the decoder found.
        message: String,
    },
}

/// The first two bytes of every gzip member (RFC 1952 §2.3.1: ID1 = 31, ID2 = 139).
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// The first two bytes of a Unix `compress` (`.Z`, LZW) file, still common in older archives.
const UNIX_COMPRESS_MAGIC: [u8; 2] = [0x1f, 0x9d];

/// A file's text: gunzipped if it is gzip (every member, as `gunzip` does), as is otherwise.
fn read(path: &Path) -> Result<String, GnssError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GnssError::Io { path: name.clone(), message: e.to_string() })?;
    if !bytes.starts_with(&GZIP_MAGIC) && !bytes.starts_with(&UNIX_COMPRESS_MAGIC) {
        // Plain text: the bytes read become the string, not a copy of them.
        return Ok(String::from_utf8(bytes).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned()));
    }
    text_of(&bytes, &name, usize::MAX).map(std::borrow::Cow::into_owned)
}

/// The text of a RINEX file's bytes (a file read, an uploaded body): gunzipped if it is gzip
/// (every member, as `gunzip` does; recognised by its first two bytes), as is otherwise, and at
/// most `max_len` bytes of it — a gzip stream that inflates beyond is refused, not inflated.
/// `name` names the source in errors; plain UTF-8 is borrowed, not copied. Pure: no I/O.
pub fn text_of<'a>(bytes: &'a [u8], name: &str, max_len: usize) -> Result<std::borrow::Cow<'a, str>, GnssError> {
    if bytes.starts_with(&UNIX_COMPRESS_MAGIC) {
        return Err(GnssError::Io {
            path: name.to_string(),
            message: "Unix compress (.Z) files are not read: uncompress it (gzip -d reads .Z too)".into(),
        });
    }
    let too_long =
        || GnssError::Gzip { path: name.to_string(), message: format!("the text is longer than {max_len} bytes") };
    // RINEX is ASCII; a stray non-UTF-8 byte in a comment should not make the file unreadable.
    // (`from_utf8` first, then `from_utf8_lossy`: the strict validation runs a word at a time
    // over ASCII, the lossy one a byte at a time — 4% of a whole `solve` of NYA1.)
    if !bytes.starts_with(&GZIP_MAGIC) {
        if bytes.len() > max_len {
            return Err(too_long());
        }
        return Ok(match std::str::from_utf8(bytes) {
            Ok(valid) => std::borrow::Cow::Borrowed(valid),
            Err(_) => String::from_utf8_lossy(bytes),
        });
    }
    let mut out = Vec::new();
    let limit = u64::try_from(max_len).unwrap_or(u64::MAX).saturating_add(1);
    flate2::read::MultiGzDecoder::new(bytes)
        .take(limit)
        .read_to_end(&mut out)
        .map_err(|e| GnssError::Gzip { path: name.to_string(), message: e.to_string() })?;
    if out.len() > max_len {
        return Err(too_long());
    }
    Ok(std::borrow::Cow::Owned(
        String::from_utf8(out).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned()),
    ))
}

impl Observations {
    /// Read and parse an observation file (RINEX or Compact RINEX, either of them gzipped);
    /// errors name the file.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, GnssError> {
        let path = path.as_ref();
        Self::parse(&read(path)?).map_err(|e| GnssError::Parse(e.in_file(path.display().to_string())))
    }
}

impl Navigation {
    /// Read and parse a navigation file (gzipped or not); errors name the file.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, GnssError> {
        let path = path.as_ref();
        Self::parse(&read(path)?).map_err(|e| GnssError::Parse(e.in_file(path.display().to_string())))
    }
}
