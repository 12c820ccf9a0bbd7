//! RINEX navigation files: broadcast ephemerides of GPS, Galileo and BeiDou, and the
//! Klobuchar coefficients of the header.
//!
//! Versions: RINEX 2.10/2.11 GPS navigation (`N`; §A4 "GPS navigation message file", the
//! `ION ALPHA`/`ION BETA` header lines), RINEX 3.0x (§A6–A13: `IONOSPHERIC CORR` `GPSA`/`GPSB`,
//! records `A1,I2.2,1X,I4,5(1X,I2.2),3D19.12` then `4X,4D19.12` "broadcast orbit" lines) and
//! RINEX 4.00 (§A "navigation data": `> EPH G01 LNAV` record headers before the RINEX 3 body,
//! `> ION G.. LNAV` Klobuchar records). Records of other systems (GLONASS, SBAS, QZSS,
//! NavIC) and other message types (CNAV, CNV2, ...) are skipped. Fortran `D` exponents are
//! read as `E`.

use super::fields::{self, Line, ParseError};
use super::system::{SatId, System};
use super::time::{BDT_MINUS_GPS_S, BDT_WEEK_OFFSET, GpsTime};
use crate::persist::{persist_enum, persist_struct};

/// The Klobuchar single-frequency ionosphere coefficients (IS-GPS-200 §20.3.3.5.1.7:
/// αₙ in s, s/semicircle, …; βₙ in s, s/semicircle, …).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Klobuchar {
    /// α₀…α₃.
    pub alpha: [f64; 4],
    /// β₀…β₃.
    pub beta: [f64; 4],
}

/// Which clock pair a Galileo record's af0–af2 refer to (RINEX 3.05 §A8 "data sources"
/// bits 8 and 9; Galileo OS SIS ICD §5.1.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GalileoClock {
    /// I/NAV: clock for the (E1, E5b) pair; an E1-only user applies BGD(E1, E5b).
    E1E5b,
    /// F/NAV: clock for the (E1, E5a) pair; an E1-only user applies BGD(E1, E5a).
    E1E5a,
}

/// One broadcast ephemeris: the Keplerian elements and clock polynomial of
/// IS-GPS-200 Table 20-III / 20-I (the same quantities for Galileo and BeiDou, in their
/// own time scales). Every time here is converted to GPS time except `toe_s`, which is
/// the raw time of week in the system's own week (needed by the Ω term of Table 20-IV).
#[derive(Clone, Debug, PartialEq)]
pub struct Ephemeris {
    /// Satellite.
    pub sat: SatId,
    /// Clock reference time t_oc, GPS time.
    pub toc: GpsTime,
    /// Ephemeris reference time t_oe, GPS time.
    pub toe: GpsTime,
    /// t_oe as seconds of the system's week (BDT for BeiDou).
    pub toe_s: f64,
    /// Clock bias a_f0 (s).
    pub af0: f64,
    /// Clock drift a_f1 (s/s).
    pub af1: f64,
    /// Clock drift rate a_f2 (s/s²).
    pub af2: f64,
    /// Issue of data (IODE, Galileo IODnav, BeiDou AODE).
    pub iode: f64,
    /// C_rs (m).
    pub crs: f64,
    /// Δn (rad/s).
    pub delta_n: f64,
    /// M₀ (rad).
    pub m0: f64,
    /// C_uc (rad).
    pub cuc: f64,
    /// Eccentricity e.
    pub e: f64,
    /// C_us (rad).
    pub cus: f64,
    /// √A (√m).
    pub sqrt_a: f64,
    /// C_ic (rad).
    pub cic: f64,
    /// Ω₀ (rad).
    pub omega0: f64,
    /// C_is (rad).
    pub cis: f64,
    /// i₀ (rad).
    pub i0: f64,
    /// C_rc (m).
    pub crc: f64,
    /// ω (rad).
    pub omega: f64,
    /// Ω̇ (rad/s).
    pub omega_dot: f64,
    /// IDOT (rad/s).
    pub idot: f64,
    /// Signal accuracy (GPS URA, Galileo SISA, BeiDou URA), metres.
    pub accuracy_m: f64,
    /// Health word as broadcast (GPS: 6-bit health, 0 = healthy; Galileo: E1-B/E5a/E5b
    /// DVS and HS bits; BeiDou SatH1).
    pub health: u32,
    /// The group delay a single-frequency user of the first-frequency code subtracts (s):
    /// GPS T_GD (IS-GPS-200 §20.3.3.3.3.2), Galileo BGD(E1, E5b) or BGD(E1, E5a) matching
    /// `galileo_clock`, BeiDou T_GD1 (B1I).
    pub group_delay_s: f64,
    /// Galileo only: the clock pair of af0–af2.
    pub galileo_clock: Option<GalileoClock>,
    /// First line of the record in its file.
    pub line: usize,
}

impl Ephemeris {
    /// Whether the satellite is flagged healthy for a user of the first-frequency code:
    /// GPS all health bits zero (IS-GPS-200 §20.3.3.3.1.4); Galileo the DVS/HS bits of the
    /// signal the clock refers to zero (OS SIS ICD §5.1.9.3: E1-B bits 0–2 for I/NAV, E5a
    /// bits 3–5 for F/NAV); BeiDou SatH1 = 0 (B1I ICD §5.2.4.6).
    pub fn healthy(&self) -> bool {
        match (self.sat.system, self.galileo_clock) {
            (System::Galileo, Some(GalileoClock::E1E5a)) => self.health & 0b111_000 == 0,
            (System::Galileo, _) => self.health & 0b111 == 0,
            _ => self.health == 0,
        }
    }
}

/// A parsed navigation file.
#[derive(Clone, Debug, PartialEq)]
pub struct Navigation {
    /// RINEX version (2.10, 3.05, 4.00, …).
    pub version: f64,
    /// GPS Klobuchar coefficients from the header (RINEX 2 `ION ALPHA/BETA`, RINEX 3
    /// `IONOSPHERIC CORR GPSA/GPSB`) or, in RINEX 4, the first `> ION G.. LNAV` record.
    pub klobuchar: Option<Klobuchar>,
    /// `LEAP SECONDS` of the header, if given.
    pub leap_seconds: Option<i32>,
    /// Ephemerides of the supported systems, sorted by satellite then t_oe.
    pub ephemerides: Vec<Ephemeris>,
}

impl Navigation {
    /// Parse a RINEX 2.10/2.11, 3.0x or 4.00 navigation file.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let mut lines = fields::lines(text).peekable();
        let (first, version) = fields::version_line(&mut lines)?;
        // RINEX 2 GPS navigation files are type "N" (GLONASS ones are "G").
        let kind = first.columns(20, 21, "file type")?;
        if kind != "N" {
            return Err(first.error("file type", format!("{kind:?} is not a navigation file (\"N\")")));
        }
        let mut nav = Navigation { version, klobuchar: None, leap_seconds: None, ephemerides: Vec::new() };
        let (mut alpha, mut beta) = (None, None);
        loop {
            let line = lines.next().ok_or_else(|| ParseError::new(0, "END OF HEADER", "the header never ends"))?;
            match line.label() {
                "END OF HEADER" => break,
                "ION ALPHA" => alpha = Some(four(&line, 2, 12, "ION ALPHA")?),
                "ION BETA" => beta = Some(four(&line, 2, 12, "ION BETA")?),
                "IONOSPHERIC CORR" => match line.columns(0, 4, "correction type")? {
                    "GPSA" => alpha = Some(four(&line, 5, 12, "IONOSPHERIC CORR GPSA")?),
                    "GPSB" => beta = Some(four(&line, 5, 12, "IONOSPHERIC CORR GPSB")?),
                    _ => {}
                },
                "LEAP SECONDS" => {
                    nav.leap_seconds = line.int(0, 6, "LEAP SECONDS")?.map(|v| v as i32);
                }
                _ => {}
            }
        }
        if let (Some(alpha), Some(beta)) = (alpha, beta) {
            nav.klobuchar = Some(Klobuchar { alpha, beta });
        }
        if version < 3.0 {
            parse_v2_records(&mut lines, &mut nav)?;
        } else if version < 4.0 {
            parse_v3_records(&mut lines, &mut nav)?;
        } else {
            parse_v4_records(&mut lines, &mut nav)?;
        }
        nav.ephemerides.sort_by(|a, b| a.sat.cmp(&b.sat).then(a.toe.seconds_since(b.toe).total_cmp(&0.0)));
        Ok(nav)
    }

    /// No navigation data: no ephemeris, no Klobuchar coefficients (what a session starts from).
    pub fn empty() -> Self {
        Navigation { version: 0.0, klobuchar: None, leap_seconds: None, ephemerides: Vec::new() }
    }

    /// Merge newer navigation data in (a session's ephemerides arrive over time: a RINEX file, an
    /// RTCM stream's 1019/1042/1045/1046…). An ephemeris with the same satellite, t_oe, issue of
    /// data and Galileo clock as one held is the same broadcast: identical, it is a repeat and
    /// nothing changes; different, the newer one replaces it (the newest valid upload is used).
    /// Records of `other` that repeat each other are kept once; otherwise every record of
    /// `other` is kept, in its order, so a file merged into empty navigation data gives what
    /// [`Navigation::parse`] gave. `other`'s Klobuchar coefficients and leap seconds, when it has
    /// them, replace the held ones. At most [`MAX_EPHEMERIDES_PER_SATELLITE`] are kept per
    /// satellite (the latest t_oe), so an endless stream stays bounded.
    pub fn merge(&mut self, other: Navigation) -> Merged {
        let mut merged = Merged::default();
        let held = self.ephemerides.len();
        for eph in other.ephemerides {
            let same = |e: &Ephemeris| {
                e.sat == eph.sat && e.toe == eph.toe && e.iode == eph.iode && e.galileo_clock == eph.galileo_clock
            };
            // Among the records held before this merge (sorted, so those of the satellite are one run).
            let (start, end) = (
                self.ephemerides[..held].partition_point(|e| e.sat < eph.sat),
                self.ephemerides[..held].partition_point(|e| e.sat <= eph.sat),
            );
            if let Some(i) = (start..end).find(|&i| same(&self.ephemerides[i])) {
                if same_broadcast(&self.ephemerides[i], &eph) {
                    merged.repeated += 1;
                } else {
                    self.ephemerides[i] = eph;
                    merged.replaced += 1;
                }
                continue;
            }
            // `other` is sorted (as `parse` gives it): its repeats are among the last ones taken.
            let mut recent = self.ephemerides[held..].iter().rev().take_while(|e| e.sat == eph.sat && e.toe == eph.toe);
            if recent.any(|e| same(e) && same_broadcast(e, &eph)) {
                merged.repeated += 1;
                continue;
            }
            self.ephemerides.push(eph);
            merged.added += 1;
        }
        if merged.added > 0 {
            // Stable: records of one satellite and t_oe keep their arrival order.
            self.ephemerides.sort_by(|a, b| a.sat.cmp(&b.sat).then(a.toe.seconds_since(b.toe).total_cmp(&0.0)));
            merged.dropped = self.keep_latest(MAX_EPHEMERIDES_PER_SATELLITE);
        }
        if other.klobuchar.is_some() {
            self.klobuchar = other.klobuchar;
        }
        if other.leap_seconds.is_some() {
            self.leap_seconds = other.leap_seconds;
        }
        if self.version == 0.0 {
            self.version = other.version;
        }
        merged
    }

    /// Keep at most `per_satellite` ephemerides of each satellite, the latest t_oe; returns how
    /// many were dropped.
    fn keep_latest(&mut self, per_satellite: usize) -> usize {
        let before = self.ephemerides.len();
        let mut keep = vec![true; before];
        let mut start = 0;
        while start < before {
            let sat = self.ephemerides[start].sat;
            let end = start + self.ephemerides[start..].iter().take_while(|e| e.sat == sat).count();
            // Sorted by t_oe within the satellite: the oldest are first.
            for flag in keep.iter_mut().take(end.saturating_sub(per_satellite).max(start)).skip(start) {
                *flag = false;
            }
            start = end;
        }
        let mut flags = keep.into_iter();
        self.ephemerides.retain(|_| flags.next().unwrap_or(true));
        before - self.ephemerides.len()
    }

    /// Satellites with at least one ephemeris.
    pub fn satellites(&self) -> usize {
        let mut count = 0;
        let mut last = None;
        for e in &self.ephemerides {
            if last != Some(e.sat) {
                count += 1;
                last = Some(e.sat);
            }
        }
        count
    }

    /// The latest t_oe held, if any.
    pub fn latest_toe(&self) -> Option<GpsTime> {
        self.ephemerides.iter().map(|e| e.toe).reduce(|a, b| if b.seconds_since(a) > 0.0 { b } else { a })
    }

    /// The ephemerides of one satellite (sorted by t_oe).
    pub fn of(&self, sat: SatId) -> &[Ephemeris] {
        let start = self.ephemerides.partition_point(|e| e.sat < sat);
        let end = self.ephemerides.partition_point(|e| e.sat <= sat);
        &self.ephemerides[start..end]
    }
}

/// At most this many ephemerides are kept per satellite by [`Navigation::merge`]: Galileo
/// uploads one every 10 minutes, so a day of I/NAV and F/NAV records (≈ 290) is nearly all of
/// them, and a session that runs for weeks still holds at most ~100 satellites × 256.
pub const MAX_EPHEMERIDES_PER_SATELLITE: usize = 256;

/// What [`Navigation::merge`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Merged {
    /// New ephemerides.
    pub added: usize,
    /// Ephemerides that replaced a different one of the same broadcast (satellite, t_oe, issue of data).
    pub replaced: usize,
    /// Ephemerides already held as they are.
    pub repeated: usize,
    /// Old ephemerides dropped to keep [`MAX_EPHEMERIDES_PER_SATELLITE`].
    pub dropped: usize,
}

/// Whether two ephemerides are the same broadcast values (the file line or frame they came
/// from aside).
fn same_broadcast(a: &Ephemeris, b: &Ephemeris) -> bool {
    Ephemeris { line: b.line, ..a.clone() } == *b
}

/// Four `D12.4` values starting at column `start` (header lines).
fn four(line: &Line<'_>, start: usize, width: usize, field: &str) -> Result<[f64; 4], ParseError> {
    let mut v = [0.0; 4];
    for (k, slot) in v.iter_mut().enumerate() {
        let name = format!("{field}[{k}]");
        *slot = line.float_required(start + k * width, start + (k + 1) * width, &name)?;
    }
    Ok(v)
}

/// The 31 numbers of a GPS/Galileo/BeiDou record: af0–af2 then 7 × 4 orbit values.
type Values = [f64; 31];

/// Names of the 31 values, for error messages (IS-GPS-200 / RINEX 3.05 table A6 order).
const VALUE_NAMES: [&str; 31] = [
    "af0",
    "af1",
    "af2",
    "IODE",
    "Crs",
    "Delta n",
    "M0",
    "Cuc",
    "e",
    "Cus",
    "sqrt(A)",
    "Toe",
    "Cic",
    "OMEGA0",
    "Cis",
    "i0",
    "Crc",
    "omega",
    "OMEGA DOT",
    "IDOT",
    "codes/data sources",
    "week",
    "L2P flag/spare",
    "SV accuracy",
    "SV health",
    "TGD/BGD E5a/TGD1",
    "IODC/BGD E5b/TGD2",
    "transmission time",
    "fit interval",
    "spare",
    "spare",
];

/// Read the 7 broadcast-orbit lines of a record into `values[3..]`; `indent` is 3 (RINEX 2)
/// or 4 (RINEX 3/4). Blank fields are 0 (spare fields may be blank; the last line may be short).
fn orbit_lines<'a>(
    lines: &mut impl Iterator<Item = Line<'a>>,
    values: &mut Values,
    indent: usize,
    header: &Line<'_>,
) -> Result<(), ParseError> {
    for row in 0..7 {
        let line = lines.next().ok_or_else(|| {
            header.error("broadcast orbit", format!("the record ends after {row} of its 7 broadcast-orbit lines"))
        })?;
        for k in 0..4 {
            let index = 3 + row * 4 + k;
            let start = indent + 19 * k;
            values[index] = line.float(start, start + 19, VALUE_NAMES[index])?.unwrap_or(0.0);
        }
    }
    Ok(())
}

fn parse_v2_records<'a>(lines: &mut impl Iterator<Item = Line<'a>>, nav: &mut Navigation) -> Result<(), ParseError> {
    while let Some(line) = lines.next() {
        if line.text.trim().is_empty() {
            continue;
        }
        // I2 PRN, 1X,I2.2 yy, 4(1X,I2) mm dd hh mi, F5.1 sec, 3D19.12 (RINEX 2.11 table A4).
        let prn = line.int_required(0, 2, "PRN")?;
        let sat = SatId::parse(&format!("G{prn:02}"))
            .map_err(|e| line.error("PRN", e))?
            .ok_or_else(|| line.error("PRN", "not a GPS satellite"))?;
        let yy = line.int_required(2, 5, "epoch year")?;
        let year = if yy < 80 {
            2000 + yy
        } else if yy < 100 {
            1900 + yy
        } else {
            yy
        };
        let toc = calendar(&line, year, [(5, 8), (8, 11), (11, 14), (14, 17)], (17, 22))?;
        nav.ephemerides.push(record_values(sat, toc, line, 22, lines, 3)?);
    }
    Ok(())
}

/// The rest of a record after its epoch: af0–af2 as `3D19.12` from column `clock_start` of
/// the first line, then the orbit lines (indented by `indent`), as an ephemeris.
fn record_values<'a>(
    sat: SatId,
    toc: GpsTime,
    line: Line<'a>,
    clock_start: usize,
    lines: &mut impl Iterator<Item = Line<'a>>,
    indent: usize,
) -> Result<Ephemeris, ParseError> {
    let mut values: Values = [0.0; 31];
    for k in 0..3 {
        let start = clock_start + 19 * k;
        values[k] = line.float_required(start, start + 19, VALUE_NAMES[k])?;
    }
    orbit_lines(lines, &mut values, indent, &line)?;
    ephemeris(sat, toc, &values, &line)
}

/// `A1,I2.2,1X,I4,5(1X,I2.2)` then af0–af2 as `3D19.12` (RINEX 3.05 table A6).
fn v3_record<'a>(
    line: Line<'a>,
    lines: &mut impl Iterator<Item = Line<'a>>,
    nav: &mut Navigation,
) -> Result<(), ParseError> {
    let sat = SatId::parse(line.columns(0, 3, "satellite")?).map_err(|e| line.error("satellite", e))?;
    let Some(sat) = sat else {
        // Another system: skip its continuation lines (they start with blanks; see caller).
        return Ok(());
    };
    let year = line.int_required(3, 8, "epoch year")?;
    let toc = calendar(&line, year, [(8, 11), (11, 14), (14, 17), (17, 20)], (20, 23))?;
    nav.ephemerides.push(record_values(sat, toc, line, 23, lines, 4)?);
    Ok(())
}

fn parse_v3_records<'a>(
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    nav: &mut Navigation,
) -> Result<(), ParseError> {
    while let Some(line) = lines.next() {
        if line.text.trim().is_empty() {
            continue;
        }
        let letter = line.text.chars().next().unwrap_or(' ');
        if letter == ' ' {
            return Err(line.error("satellite", "a record must start with a system letter in column 1"));
        }
        if System::from_letter(letter).is_some() {
            v3_record(line, lines, nav)?;
        } else {
            // GLONASS, SBAS, QZSS, NavIC...: skip the record's continuation lines.
            while lines.peek().is_some_and(|l| l.text.starts_with(' ')) {
                lines.next();
            }
        }
    }
    Ok(())
}

fn parse_v4_records<'a>(
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    nav: &mut Navigation,
) -> Result<(), ParseError> {
    while let Some(line) = lines.next() {
        if line.text.trim().is_empty() {
            continue;
        }
        if !line.text.starts_with('>') {
            return Err(line.error("record type", "a RINEX 4 record must start with \"> EPH\", \"> ION\", ..."));
        }
        // "> EPH G01 LNAV" (RINEX 4.00 §A "navigation data record"): type, satellite, message.
        let kind = line.columns(2, 5, "record type")?;
        let sat_field = line.columns(6, 9, "satellite")?;
        let message = line.columns(10, 14, "message type")?.trim();
        let wanted = match (kind, sat_field.chars().next()) {
            ("EPH", Some('G')) => message == "LNAV",
            ("EPH", Some('E')) => message == "INAV" || message == "FNAV",
            ("EPH", Some('C')) => message == "D1" || message == "D2",
            ("ION", Some('G')) => message == "LNAV",
            _ => false,
        };
        if !wanted {
            while lines.peek().is_some_and(|l| !l.text.starts_with('>')) {
                lines.next();
            }
            continue;
        }
        let body = lines.next().ok_or_else(|| line.error("record", "a record header without a body"))?;
        if kind == "ION" {
            // 4X,I4,5(1X,I2.2) time, then α₀ α₁ α₂ / α₃ β₀ β₁ β₂ / β₃ region (D19.12).
            let mut v = [0.0; 8];
            for (k, slot) in v.iter_mut().enumerate().take(3) {
                *slot = body.float_required(23 + 19 * k, 42 + 19 * k, "Klobuchar alpha")?;
            }
            for row in 0..2 {
                let l = lines.next().ok_or_else(|| body.error("ION record", "the Klobuchar record is cut short"))?;
                for k in 0..4 {
                    let index = 3 + row * 4 + k;
                    if index < 8 {
                        v[index] = l.float_required(4 + 19 * k, 23 + 19 * k, "Klobuchar coefficient")?;
                    }
                }
            }
            if nav.klobuchar.is_none() {
                nav.klobuchar = Some(Klobuchar { alpha: [v[0], v[1], v[2], v[3]], beta: [v[4], v[5], v[6], v[7]] });
            }
            continue;
        }
        v3_record(body, lines, nav)?;
    }
    Ok(())
}

/// The time of a record's first line: `year` plus month, day, hour, minute (column ranges)
/// and the seconds field.
fn calendar(
    line: &Line<'_>,
    year: i64,
    parts: [(usize, usize); 4],
    second: (usize, usize),
) -> Result<GpsTime, ParseError> {
    let [month, day, hour, minute] = parts.map(|(a, b)| line.int_required(a, b, "epoch"));
    let sec = line.float_required(second.0, second.1, "epoch second")?;
    let (m, d, h, mi) = fields::check_calendar(line, month?, day?, hour?, minute?, sec)?;
    if !(1980..=2200).contains(&year) {
        return Err(line.error("epoch year", format!("{year} is not a plausible year")));
    }
    Ok(GpsTime::from_calendar(year as i32, m, d, h, mi, sec))
}

/// Build an ephemeris from a record's values, converting times to GPS time, and check the
/// orbit is physical (a bad value is reported with its field).
fn ephemeris(sat: SatId, toc_system: GpsTime, v: &Values, line: &Line<'_>) -> Result<Ephemeris, ParseError> {
    let bad = |index: usize, why: &str| line.error(VALUE_NAMES[index], format!("{} {why}", v[index]));
    if !(v[10] > 1000.0 && v[10] < 10_000.0) {
        return Err(bad(10, "is not the square root of a GNSS orbit's semi-major axis (1e3..1e4 √m)"));
    }
    if !(0.0..0.5).contains(&v[8]) {
        return Err(bad(8, "is not a GNSS orbit's eccentricity (0 <= e < 0.5)"));
    }
    if !(0.0..=604_800.0).contains(&v[11]) {
        return Err(bad(11, "is not a time of week (0..604800 s)"));
    }
    if !(v[21] >= 0.0 && v[21] < 10_000.0 && v[21].fract() == 0.0) {
        return Err(bad(21, "is not a week number"));
    }
    if !(v[24] >= 0.0 && v[24] < 4.3e9) {
        return Err(bad(24, "is not a health word"));
    }
    let (toc, toe, galileo_clock, group_delay_s) = match sat.system {
        System::Gps => (toc_system, GpsTime::from_week_tow(v[21] as i64, v[11]), None, v[25]),
        System::Galileo => {
            // Data sources bit 9: af0-af2 for (E1, E5b) (I/NAV); bit 8: (E1, E5a) (F/NAV).
            let sources = v[20] as u32;
            let clock = if sources & (1 << 9) != 0 || (sources & 0b101 != 0 && sources & (1 << 8) == 0) {
                GalileoClock::E1E5b
            } else {
                GalileoClock::E1E5a
            };
            let bgd = if clock == GalileoClock::E1E5b { v[26] } else { v[25] };
            // GST is aligned to GPS time; the RINEX Galileo week is aligned to the GPS week.
            (toc_system, GpsTime::from_week_tow(v[21] as i64, v[11]), Some(clock), bgd)
        }
        System::BeiDou => {
            // BDT = GPS − 14 s, BDT week 0 = GPS week 1356.
            let toe = GpsTime::from_week_tow(v[21] as i64 + BDT_WEEK_OFFSET, v[11]).plus_seconds(-BDT_MINUS_GPS_S);
            (toc_system.plus_seconds(-BDT_MINUS_GPS_S), toe, None, v[25])
        }
    };
    // The week field goes with t_oe; put t_oe in the week nearest t_oc (RTKLIB adjweek),
    // which also repairs 1024-week roll-overs in old files.
    let toe = toc.nearest_tow(toe.tow());
    Ok(Ephemeris {
        sat,
        toc,
        toe,
        toe_s: v[11],
        af0: v[0],
        af1: v[1],
        af2: v[2],
        iode: v[3],
        crs: v[4],
        delta_n: v[5],
        m0: v[6],
        cuc: v[7],
        e: v[8],
        cus: v[9],
        sqrt_a: v[10],
        cic: v[12],
        omega0: v[13],
        cis: v[14],
        i0: v[15],
        crc: v[16],
        omega: v[17],
        omega_dot: v[18],
        idot: v[19],
        accuracy_m: v[23],
        health: v[24] as u32,
        group_delay_s,
        galileo_clock,
        line: line.number,
    })
}

// Snapshots (`crate::persist`): a GNSS session's navigation data.
persist_struct!([] Klobuchar { alpha, beta });
persist_enum!([] GalileoClock { 0 => E1E5b, 1 => E1E5a });
persist_struct!([] Ephemeris {
    sat, toc, toe, toe_s, af0, af1, af2, iode, crs, delta_n, m0, cuc, e, cus, sqrt_a, cic, omega0, cis, i0, crc,
    omega, omega_dot, idot, accuracy_m, health, group_delay_s, galileo_clock, line,
});
persist_struct!([] Navigation { version, klobuchar, leap_seconds, ephemerides });

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::ephemeris::position_and_clock;

    const GPS_RECORD: &str = "G05 2024 05 03 02 00 00-1.713121309876E-04-1.364242052659E-12 0.000000000000E+00
     4.200000000000E+01-9.562500000000E+00 4.543403536708E-09 1.651359513615E+00
    -5.774199962616E-07 1.256587530952E-02 7.808208465576E-06 5.153678092957E+03
     4.392000000000E+05-2.402812242508E-07 1.466243505647E+00 4.656612873077E-08
     9.623062617470E-01 2.312500000000E+02 7.882833055638E-01-8.204627469952E-09
    -3.828730910582E-10 1.000000000000E+00 2.312000000000E+03 0.000000000000E+00
     2.000000000000E+00 0.000000000000E+00 1.862645149231E-09 4.200000000000E+01
     4.320180000000E+05 4.000000000000E+00
";

    /// RINEX 3: a GPS, a GLONASS (skipped, 4 lines), a Galileo I/NAV and a BeiDou GEO record.
    fn rinex3() -> String {
        format!(
            "     3.05           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE
GPSA   1.9558E-08  2.2352E-08 -1.1921E-07 -1.1921E-07       IONOSPHERIC CORR
GPSB   1.2083E+05  9.8304E+04 -1.9661E+05 -6.5536E+04       IONOSPHERIC CORR
    18                                                      LEAP SECONDS
                                                            END OF HEADER
{GPS_RECORD}R01 2024 05 03 00 15 00 7.305387407541E-05 0.000000000000E+00 4.320000000000E+05
     1.234567890000E+04 1.000000000000E+00 0.000000000000E+00 0.000000000000E+00
     1.234567890000E+04 1.000000000000E+00 0.000000000000E+00 1.000000000000E+00
     1.234567890000E+04 1.000000000000E+00 0.000000000000E+00 0.000000000000E+00
E11 2024 05 03 00 10 00-5.638245004229E-04-7.531752999057E-12 0.000000000000E+00
     7.000000000000E+01-1.237500000000E+01 3.101557255011E-09 8.003950113505E-01
    -5.830079317093E-07 3.431456163526E-04 1.164898276329E-05 5.440625286102E+03
     4.326000000000E+05 1.862645149231E-09-1.479584357010E+00-1.303851604462E-08
     9.730697749473E-01 9.931250000000E+01-5.592617326290E-01-5.514515969010E-09
    -2.578678518924E-10 5.170000000000E+02 2.312000000000E+03 0.000000000000E+00
     3.120000000000E+00 0.000000000000E+00-1.396983861923E-09-1.629814505577E-09
     4.332250000000E+05
C01 2024 05 03 00 00 00 2.339561469853E-04 4.059241629813E-11 0.000000000000E+00
     1.000000000000E+00-4.437500000000E+02-2.643681587286E-09-2.871937930020E+00
    -1.452770084143E-05 6.775232823566E-04 1.989398151636E-05 6.493399734497E+03
     4.320000000000E+05-1.015327870846E-07-2.961468786993E+00-1.490116119385E-08
     8.089596279617E-02-4.509687500000E+02-1.283064327404E+00 1.157548216924E-09
    -1.328627627049E-10 0.000000000000E+00 9.560000000000E+02 0.000000000000E+00
     2.000000000000E+00 0.000000000000E+00-5.800000000000E-09-1.020000000000E-08
     4.320000000000E+05 1.000000000000E+00
"
        )
    }

    #[test]
    fn rinex3_mixed_records_and_time_scales() {
        let nav = Navigation::parse(&rinex3()).unwrap();
        assert_eq!(nav.leap_seconds, Some(18));
        assert_eq!(nav.klobuchar.unwrap().beta[1], 9.8304e4);
        let ids: Vec<String> = nav.ephemerides.iter().map(|e| e.sat.to_string()).collect();
        assert_eq!(ids, ["G05", "E11", "C01"]);
        let (g, e, c) = (&nav.ephemerides[0], &nav.ephemerides[1], &nav.ephemerides[2]);
        // GPS: t_oe 439200 s of week 2312 = 2024-05-03 02:00 GPS, T_GD from orbit 6.
        assert_eq!(g.toe, GpsTime::from_calendar(2024, 5, 3, 2, 0, 0.0));
        assert_eq!((g.group_delay_s, g.line), (1.862645149231e-9, 6));
        // Galileo: data sources 517 = I/NAV, so BGD(E1, E5b).
        assert_eq!(e.galileo_clock, Some(GalileoClock::E1E5b));
        assert_eq!(e.group_delay_s, -1.629814505577e-9);
        assert!(e.healthy());
        // BeiDou: t_oc and t_oe in BDT are 14 s behind GPS time; BDT week 956 = GPS week 2312.
        assert_eq!(c.toc, GpsTime::from_calendar(2024, 5, 3, 0, 0, 14.0));
        assert_eq!(c.toe, GpsTime::from_week_tow(2312, 432_014.0));
        assert_eq!(c.group_delay_s, -5.8e-9);
        assert_eq!(nav.of(c.sat).len(), 1);
    }

    #[test]
    fn beidou_geo_orbits_are_nearly_fixed_in_the_earth_frame() {
        let nav = Navigation::parse(&rinex3()).unwrap();
        let c = &nav.ephemerides[2];
        assert!(c.sat.is_beidou_geo());
        let (p0, _) = position_and_clock(c, c.toe);
        let (p1, _) = position_and_clock(c, c.toe.plus_seconds(60.0));
        // Radius ~42 160 km; Earth-fixed speed of an inclined GEO ~ i ω r ≈ 250 m/s, not the
        // ~3 km/s the MEO formula would give.
        assert!((p0.norm() - 4.2164e7).abs() < 5e5, "{}", p0.norm());
        let speed = (p1 - p0).norm() / 60.0;
        assert!(speed < 400.0, "{speed} m/s");
    }

    #[test]
    fn rinex4_eph_and_ion_records() {
        let text = format!(
            "     4.00           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE
                                                            END OF HEADER
> EPH G05 CNAV
G05 2024 05 03 02 00 00-1.713121309876E-04-1.364242052659E-12 0.000000000000E+00
     4.200000000000E+01-9.562500000000E+00 4.543403536708E-09 1.651359513615E+00
> ION G05 LNAV
    2024 05 03 00 00 00 1.955777406693E-08 2.235174179077E-08-1.192092895508E-07
    -1.192092895508E-07 1.208320000000E+05 9.830400000000E+04-1.966080000000E+05
    -6.553600000000E+04
> EPH G05 LNAV
{GPS_RECORD}> STO GP UTC
    2024 05 03 00 00 00
"
        );
        let nav = Navigation::parse(&text).unwrap();
        assert_eq!(nav.ephemerides.len(), 1);
        assert_eq!(nav.ephemerides[0].sqrt_a, 5.153678092957e3);
        let k = nav.klobuchar.unwrap();
        assert_eq!((k.alpha[3], k.beta[0], k.beta[3]), (-1.192092895508e-7, 1.20832e5, -6.5536e4));
    }

    /// Merging keeps one copy of a repeated broadcast, lets a different broadcast of the same
    /// satellite, t_oe and issue of data replace the held one, adds new ones in t_oe order, and
    /// a file merged into nothing is the file.
    #[test]
    fn merging_keeps_the_newest_broadcast_and_bounds_each_satellite() {
        let parsed = Navigation::parse(&rinex3()).unwrap();
        let mut nav = Navigation::empty();
        let m = nav.merge(parsed.clone());
        assert_eq!((m.added, m.replaced, m.repeated, m.dropped), (3, 0, 0, 0));
        assert_eq!(nav.ephemerides, parsed.ephemerides);
        assert_eq!((nav.klobuchar, nav.satellites()), (parsed.klobuchar, 3));
        // The same file again, then the GPS record re-broadcast with a new clock bias.
        let m = nav.merge(parsed.clone());
        assert_eq!((m.added, m.repeated), (0, 3));
        let mut update = Navigation::empty();
        let mut g05 = parsed.ephemerides[0].clone();
        g05.af0 += 1e-9;
        g05.line = 99;
        update.ephemerides.push(g05.clone());
        // A later t_oe of the same satellite is added after the held one.
        let mut later = parsed.ephemerides[0].clone();
        later.toe = later.toe.plus_seconds(7200.0);
        later.iode += 1.0;
        update.ephemerides.push(later.clone());
        let m = nav.merge(update);
        assert_eq!((m.added, m.replaced), (1, 1));
        assert_eq!(nav.of(g05.sat), [g05.clone(), later.clone()]);
        // Klobuchar coefficients stay unless new ones come.
        assert!(nav.klobuchar.is_some());
        assert_eq!(nav.latest_toe(), Some(later.toe));
        // At most MAX_EPHEMERIDES_PER_SATELLITE per satellite, the oldest dropped first.
        let mut many = Navigation::empty();
        for k in 0..(MAX_EPHEMERIDES_PER_SATELLITE + 3) {
            let mut e = later.clone();
            e.toe = later.toe.plus_seconds(600.0 * (k + 1) as f64);
            many.ephemerides.push(e);
        }
        let m = nav.merge(many);
        assert_eq!(m.dropped, 5);
        assert_eq!(nav.of(g05.sat).len(), MAX_EPHEMERIDES_PER_SATELLITE);
        assert_eq!(nav.of(g05.sat)[0].toe, later.toe.plus_seconds(600.0 * 4.0));
        assert_eq!(nav.satellites(), 3);
    }

    #[test]
    fn bad_records_name_their_line_and_field() {
        let header = "     3.05           N: GNSS NAV DATA    G: GPS              RINEX VERSION / TYPE
                                                            END OF HEADER
";
        let cut: String = GPS_RECORD.lines().take(5).map(|l| format!("{l}\n")).collect();
        let err = Navigation::parse(&format!("{header}{cut}")).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (3, "broadcast orbit"), "{err}");
        let eccentric = GPS_RECORD.replace("1.256587530952E-02", "7.256587530952E-01");
        let err = Navigation::parse(&format!("{header}{eccentric}")).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (3, "e"), "{err}");
        let err =
            Navigation::parse("     3.05           O: OBS              G: GPS              RINEX VERSION / TYPE\n")
                .unwrap_err();
        assert_eq!(err.field, "file type");
    }
}
