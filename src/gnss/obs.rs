//! RINEX observation files: the first-frequency code pseudoranges of GPS, Galileo and BeiDou
//! per epoch (with the Doppler and signal strength of the same signal when the file has them),
//! and the header's approximate position.
//!
//! Versions: RINEX 2.10/2.11 (§A1–A2: `# / TYPES OF OBSERV` with continuation lines, epoch
//! records `1X,I2.2,4(1X,I2),F11.7,2X,I1,I3,12(A1,I2)` with the satellite list continued
//! on further lines for more than 12 satellites, observations `5(F14.3,I1,I1)` per line;
//! header records inside the data after event flags 3/4, which may change the observation
//! types) and RINEX 3.0x/4.00 (§A2–A3: `SYS / # / OBS TYPES`, epoch records
//! `> yyyy mm dd hh mm ss.sssssss f nnn`, one line per satellite `A1,I2.2,m(F14.3,I1,I1)`).
//! Event flags 2–5 (special records follow) and 6 (cycle-slip records) carry no
//! observations and are skipped; flag 1 (power failure before the epoch) is kept.
//! Compact RINEX 1.0/3.0 (Hatanaka) files, recognised by their first line
//! (`CRINEX VERS   / TYPE`), are decompressed first ([`crinex`]); line numbers
//! (in errors and [`ObsEpoch::line`]) are then those of the compressed file, and an error's
//! problem also names the line of the decompressed text.

use super::crinex;
use super::fields::{self, Line, ParseError};
use super::system::{SatId, System};
use super::time::{BDT_MINUS_GPS_S, GpsTime};

/// The pseudorange codes read per system, in order of preference.
///
/// GPS: C/A on L1 (`C1C`; RINEX 2 `C1`), then P(Y) (`C1W`/`C1P`; RINEX 2 `P1`) — T_GD is
/// defined for both (IS-GPS-200 §20.3.3.3.3.2). Galileo: E1 (`C1C`, `C1X`, `C1B`).
/// BeiDou B1I: `C2I`/`C2X`/`C2Q` from RINEX 3.02 on, `C1I`/`C1X`/`C1Q` in RINEX 3.00/3.01
/// (RINEX 3.05 §5.12: B1 was "1" before 3.02). RINEX 2.11 names codes by band only
/// (`C1`; `C2` for BeiDou B1 in the 2.12 draft).
pub fn code_preference(system: System, version: f64) -> &'static [&'static str] {
    match system {
        System::Gps if version < 3.0 => &["C1", "P1"],
        System::Galileo if version < 3.0 => &["C1"],
        System::BeiDou if version < 3.0 => &["C2"],
        System::Gps => &["C1C", "C1W", "C1P"],
        System::Galileo => &["C1C", "C1X", "C1B"],
        System::BeiDou if version < 3.02 => &["C1I", "C1X", "C1Q"],
        System::BeiDou => &["C2I", "C2X", "C2Q"],
    }
}

/// The Doppler and signal-strength observation codes of the signal of a pseudorange code:
/// `C1C` → `D1C`, `S1C` (RINEX 3.05 §5.1: same band and attribute); RINEX 2 `C1`/`P1` → `D1`,
/// `S1` (RINEX 2.11 §5.1: by band only).
pub fn companion_codes(code: &str) -> (String, String) {
    let signal = code.get(1..).unwrap_or("");
    (format!("D{signal}"), format!("S{signal}"))
}

/// One pseudorange, with the Doppler and C/N0 of the same signal when they were observed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pseudorange {
    /// Satellite.
    pub sat: SatId,
    /// Pseudorange (m).
    pub range_m: f64,
    /// Doppler of the same signal (Hz; positive for an approaching satellite, as RINEX `D`).
    pub doppler_hz: Option<f64>,
    /// Carrier-to-noise density of the same signal (dB-Hz; RINEX `S`).
    pub cn0_dbhz: Option<f64>,
}

impl Pseudorange {
    /// A pseudorange alone (no Doppler, no C/N0).
    pub fn new(sat: SatId, range_m: f64) -> Self {
        Self { sat, range_m, doppler_hz: None, cn0_dbhz: None }
    }
}

/// One observation epoch (event flag 0 or 1).
#[derive(Clone, Debug, PartialEq)]
pub struct ObsEpoch {
    /// Receive time as tagged by the receiver clock, in GPS time.
    pub time: GpsTime,
    /// The epoch record's line (in a Compact RINEX file, the line of the compressed file).
    pub line: usize,
    /// Event flag (0 OK, 1 power failure between the previous epoch and this one).
    pub flag: u8,
    /// First-frequency pseudoranges of the supported systems, sorted by satellite.
    pub pseudoranges: Vec<Pseudorange>,
}

/// A parsed observation file.
#[derive(Clone, Debug, PartialEq)]
pub struct Observations {
    /// RINEX version.
    pub version: f64,
    /// `MARKER NAME`, if given.
    pub marker: Option<String>,
    /// `APPROX POSITION XYZ` (ECEF m), if given and not all zero.
    pub approx_position_m: Option<[f64; 3]>,
    /// The epochs, in file order.
    pub epochs: Vec<ObsEpoch>,
}

/// The columns (indices into the observation types) of one system's preferred code present,
/// and of the Doppler and signal strength of the same signal.
#[derive(Clone, Copy, Debug, Default)]
struct SignalColumns {
    code: usize,
    doppler: Option<usize>,
    strength: Option<usize>,
}

/// For each supported system, the columns of the preferred code present, if any.
#[derive(Clone, Copy, Debug, Default)]
struct Columns([Option<SignalColumns>; 3]);

impl Columns {
    fn of(system: System) -> usize {
        match system {
            System::Gps => 0,
            System::Galileo => 1,
            System::BeiDou => 2,
        }
    }

    fn set(&mut self, system: System, types: &[String], version: f64) {
        let column = |name: &str| types.iter().position(|t| t == name);
        self.0[Self::of(system)] = code_preference(system, version).iter().find_map(|code| {
            let (doppler, strength) = companion_codes(code);
            Some(SignalColumns { code: column(code)?, doppler: column(&doppler), strength: column(&strength) })
        });
    }

    fn get(&self, system: System) -> Option<SignalColumns> {
        self.0[Self::of(system)]
    }
}

/// The parser's running state: header data that the data section may change (RINEX 2).
struct State {
    version: f64,
    /// RINEX 2: the one list of types; RINEX 3: per system.
    types: [Vec<String>; 3],
    columns: Columns,
    /// RINEX 2 only: number of types (all systems share them).
    v2_count: usize,
    /// Time system of the epochs (RINEX 3 `TIME OF FIRST OBS`): add this to get GPS time.
    to_gps_s: f64,
}

impl Observations {
    /// Parse a RINEX 2.10/2.11, 3.0x or 4.00 observation file, or the Compact RINEX 1.0/3.0
    /// file of one.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        if fields::lines(text).next().is_some_and(|first| first.label() == crinex::CRINEX_LABEL) {
            let rinex = crinex::decompress_mapped(text)?;
            let mut obs = Self::parse_rinex(&rinex.text).map_err(|e| rinex.locate(e))?;
            for epoch in &mut obs.epochs {
                epoch.line = rinex.source_line(epoch.line);
            }
            return Ok(obs);
        }
        Self::parse_rinex(text)
    }

    /// Parse RINEX observation text (not compressed).
    fn parse_rinex(text: &str) -> Result<Self, ParseError> {
        let mut lines = fields::lines(text).peekable();
        let (first, version) = fields::version_line(&mut lines)?;
        let kind = first.columns(20, 21, "file type")?;
        if kind != "O" {
            return Err(first.error("file type", format!("{kind:?} is not an observation file (\"O\")")));
        }
        let mut state =
            State { version, types: Default::default(), columns: Columns::default(), v2_count: 0, to_gps_s: 0.0 };
        let mut obs = Observations { version, marker: None, approx_position_m: None, epochs: Vec::new() };
        loop {
            let line = lines.next().ok_or_else(|| ParseError::new(0, "END OF HEADER", "the header never ends"))?;
            if line.label() == "END OF HEADER" {
                break;
            }
            header_line(&line, &mut lines, &mut state, &mut obs)?;
        }
        if version < 3.0 {
            if state.v2_count == 0 {
                return Err(ParseError::new(0, "# / TYPES OF OBSERV", "the header lists no observation types"));
            }
            parse_v2_data(&mut lines, &mut state, &mut obs)?;
        } else {
            parse_v3_data(&mut lines, &mut state, &mut obs)?;
        }
        Ok(obs)
    }
}

/// Where a header's list of observation types sits: `per_line` fields per line, the first at
/// column `first`, one every `step` columns, each read over `width` columns.
struct TypeColumns {
    per_line: usize,
    first: usize,
    step: usize,
    width: usize,
}

/// Read `count` observation types from `line` and its continuation lines labelled `label`.
fn type_list<'a>(
    line: &Line<'a>,
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    label: &str,
    count: usize,
    at: TypeColumns,
) -> Result<Vec<String>, ParseError> {
    let mut types: Vec<String> = Vec::with_capacity(count);
    let mut current = *line;
    loop {
        for k in 0..at.per_line {
            if types.len() < count {
                let start = at.first + at.step * k;
                types.push(current.columns(start, start + at.width, "observation type")?.trim().to_string());
            }
        }
        if types.len() >= count {
            return Ok(types);
        }
        current = lines
            .next()
            .filter(|l| l.label() == label)
            .ok_or_else(|| line.error(label, format!("{count} types announced, continuation line missing")))?;
    }
}

/// Interpret one header line (also used for header records inside RINEX 2 data).
fn header_line<'a>(
    line: &Line<'a>,
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    state: &mut State,
    obs: &mut Observations,
) -> Result<(), ParseError> {
    match line.label() {
        "MARKER NAME" => {
            let name = line.columns(0, 60, "MARKER NAME")?.trim();
            obs.marker = (!name.is_empty()).then(|| name.to_string());
        }
        "APPROX POSITION XYZ" => {
            let mut p = [0.0; 3];
            for (k, slot) in p.iter_mut().enumerate() {
                *slot = line.float(14 * k, 14 * (k + 1), "APPROX POSITION XYZ")?.unwrap_or(0.0);
            }
            obs.approx_position_m = (p.iter().any(|v| *v != 0.0)).then_some(p);
        }
        "# / TYPES OF OBSERV" => {
            // I6 count, then 9(4X,A2) per line, continued on further lines (RINEX 2.11 table A1).
            let count = line.int_required(0, 6, "# / TYPES OF OBSERV")?;
            if !(1..=99).contains(&count) {
                return Err(line.error("# / TYPES OF OBSERV", format!("{count} observation types")));
            }
            let count = count as usize;
            let types = type_list(
                line,
                lines,
                "# / TYPES OF OBSERV",
                count,
                TypeColumns { per_line: 9, first: 6, step: 6, width: 6 },
            )?;
            state.v2_count = count;
            for system in System::ALL {
                state.columns.set(system, &types, state.version);
                state.types[Columns::of(system)] = types.clone();
            }
        }
        "SYS / # / OBS TYPES" => {
            // A1,2X,I3,13(1X,A3), continued with 6X,13(1X,A3) (RINEX 3.05 table A2).
            let letter = line.columns(0, 1, "SYS / # / OBS TYPES system")?.chars().next().unwrap_or(' ');
            let count = line.int_required(3, 6, "SYS / # / OBS TYPES count")?;
            if !(1..=99).contains(&count) {
                return Err(line.error("SYS / # / OBS TYPES count", format!("{count} observation types")));
            }
            let count = count as usize;
            let types = type_list(
                line,
                lines,
                "SYS / # / OBS TYPES",
                count,
                TypeColumns { per_line: 13, first: 7, step: 4, width: 3 },
            )?;
            if let Some(system) = System::from_letter(letter).filter(|_| letter != ' ') {
                state.columns.set(system, &types, state.version);
                state.types[Columns::of(system)] = types;
            }
        }
        "TIME OF FIRST OBS" => {
            // The time system (A3 at column 49): GPS (default), GAL (= GPS), BDT (= GPS − 14 s).
            match line.columns(48, 51, "TIME OF FIRST OBS time system")?.trim() {
                "" | "GPS" | "GAL" => state.to_gps_s = 0.0,
                "BDT" => state.to_gps_s = -BDT_MINUS_GPS_S,
                other => {
                    return Err(line.error(
                        "TIME OF FIRST OBS time system",
                        format!("{other:?} epochs are not supported (GPS, GAL or BDT)"),
                    ));
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// A 14-column observation value (`F14.3`; the LLI and signal-strength digits follow).
fn value(line: &Line<'_>, start: usize, sat: SatId, code: &str) -> Result<Option<f64>, ParseError> {
    let v = line.float_named(start, start + 14, || format!("{code} of {sat}"))?;
    Ok(v.filter(|r| *r != 0.0))
}

fn epoch_time(
    line: &Line<'_>,
    year: i64,
    parts: [(usize, usize); 4],
    sec: (usize, usize),
    to_gps_s: f64,
) -> Result<GpsTime, ParseError> {
    let [month, day, hour, minute] = parts.map(|(a, b)| line.int_required(a, b, "epoch"));
    let second = line.float_required(sec.0, sec.1, "epoch second")?;
    let (m, d, h, mi) = fields::check_calendar(line, month?, day?, hour?, minute?, second)?;
    Ok(GpsTime::from_calendar(year as i32, m, d, h, mi, second).plus_seconds(to_gps_s))
}

fn parse_v2_data<'a>(
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    state: &mut State,
    obs: &mut Observations,
) -> Result<(), ParseError> {
    while let Some(line) = lines.next() {
        if line.text.trim().is_empty() {
            continue;
        }
        let flag = line.int(26, 29, "epoch flag")?.unwrap_or(0);
        let count = line.int(29, 32, "number of satellites")?.unwrap_or(0);
        if !(0..=6).contains(&flag) || !(0..=999).contains(&count) {
            return Err(line.error("epoch flag", format!("flag {flag} with {count} records is not an epoch record")));
        }
        let count = count as usize;
        if (2..=5).contains(&flag) {
            // Special records follow; header lines among them may change the types.
            for _ in 0..count {
                let record = lines.next().ok_or_else(|| line.error("special records", "the file ends inside them"))?;
                header_line(&record, lines, state, obs)?;
            }
            continue;
        }
        // The satellite list: 12 per line from column 33, continued on lines indented 32.
        let mut sats: Vec<Option<SatId>> = Vec::with_capacity(count);
        let mut current = line;
        loop {
            for k in 0..12 {
                if sats.len() < count {
                    let field = current.columns(32 + 3 * k, 35 + 3 * k, "satellite")?;
                    sats.push(SatId::parse(field).map_err(|e| current.error("satellite", e))?);
                }
            }
            if sats.len() >= count {
                break;
            }
            current = lines
                .next()
                .ok_or_else(|| line.error("satellite list", "the list continues past the end of the file"))?;
        }
        let per_sat_lines = state.v2_count.div_ceil(5);
        if flag == 6 {
            // Cycle-slip records: same layout as observations.
            for _ in 0..count * per_sat_lines {
                lines.next().ok_or_else(|| line.error("cycle-slip records", "the file ends inside them"))?;
            }
            continue;
        }
        let yy = line.int_required(0, 3, "epoch year")?;
        let year = if yy < 80 {
            2000 + yy
        } else if yy < 100 {
            1900 + yy
        } else {
            yy
        };
        let time = epoch_time(&line, year, [(3, 6), (6, 9), (9, 12), (12, 15)], (15, 26), state.to_gps_s)?;
        let mut pseudoranges = Vec::with_capacity(count);
        for sat in sats {
            // Code, Doppler and signal strength of the wanted signal, from whichever of the
            // satellite's lines (5 observations each) holds them.
            let mut found: [Option<f64>; 3] = [None; 3];
            let wanted = sat.and_then(|s| Some((s, state.columns.get(s.system)?)));
            for row in 0..per_sat_lines {
                let data = lines.next().ok_or_else(|| line.error("observations", "the file ends inside an epoch"))?;
                let Some((sat, columns)) = wanted else { continue };
                let types = &state.types[Columns::of(sat.system)];
                for (slot, column) in found.iter_mut().zip([Some(columns.code), columns.doppler, columns.strength]) {
                    if let Some(column) = column.filter(|c| c / 5 == row) {
                        *slot = value(&data, 16 * (column % 5), sat, &types[column])?;
                    }
                }
            }
            if let (Some((sat, _)), [Some(range_m), doppler_hz, cn0_dbhz]) = (wanted, found) {
                pseudoranges.push(Pseudorange { sat, range_m, doppler_hz, cn0_dbhz });
            }
        }
        pseudoranges.sort_by_key(|p| p.sat);
        pseudoranges.dedup_by_key(|p| p.sat);
        obs.epochs.push(ObsEpoch { time, line: line.number, flag: flag as u8, pseudoranges });
    }
    Ok(())
}

fn parse_v3_data<'a>(
    lines: &mut std::iter::Peekable<impl Iterator<Item = Line<'a>>>,
    state: &mut State,
    obs: &mut Observations,
) -> Result<(), ParseError> {
    while let Some(line) = lines.next() {
        if line.text.trim().is_empty() {
            continue;
        }
        if !line.text.starts_with('>') {
            return Err(line.error("epoch record", "expected an epoch record starting with '>'"));
        }
        let flag = line.int(29, 32, "epoch flag")?.unwrap_or(0);
        let count = line.int(32, 35, "number of satellites")?.unwrap_or(0);
        if !(0..=6).contains(&flag) || !(0..=999).contains(&count) {
            return Err(line.error("epoch flag", format!("flag {flag} with {count} records is not an epoch record")));
        }
        let count = count as usize;
        if flag >= 2 {
            // Special records (2-5) or cycle-slip records (6): skip them.
            for _ in 0..count {
                let record = lines.next().ok_or_else(|| line.error("special records", "the file ends inside them"))?;
                if (2..=5).contains(&flag) {
                    header_line(&record, lines, state, obs)?;
                }
            }
            continue;
        }
        let year = line.int_required(2, 6, "epoch year")?;
        let time = epoch_time(&line, year, [(6, 9), (9, 12), (12, 15), (15, 18)], (18, 29), state.to_gps_s)?;
        let mut pseudoranges = Vec::with_capacity(count);
        for _ in 0..count {
            let data = lines.next().ok_or_else(|| line.error("observations", "the file ends inside an epoch"))?;
            let field = data.columns(0, 3, "satellite")?;
            let Some(sat) = SatId::parse(field).map_err(|e| data.error("satellite", e))? else {
                continue;
            };
            if let Some(columns) = state.columns.get(sat.system) {
                let types = &state.types[Columns::of(sat.system)];
                let read = |column: usize| value(&data, 3 + 16 * column, sat, &types[column]);
                if let Some(range_m) = read(columns.code)? {
                    let doppler_hz = columns.doppler.map(read).transpose()?.flatten();
                    let cn0_dbhz = columns.strength.map(read).transpose()?.flatten();
                    pseudoranges.push(Pseudorange { sat, range_m, doppler_hz, cn0_dbhz });
                }
            }
        }
        pseudoranges.sort_by_key(|p| p.sat);
        pseudoranges.dedup_by_key(|p| p.sat);
        obs.epochs.push(ObsEpoch { time, line: line.number, flag: flag as u8, pseudoranges });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sat(prn: u8) -> SatId {
        SatId { system: System::Gps, prn }
    }

    /// RINEX 2.11: 13 satellites (the list continues on a second line), a flag-4 header record
    /// that reorders the types, a flag-6 cycle-slip record, a blank observation.
    #[test]
    fn rinex2_continuation_lines_event_flags_and_type_changes() {
        let mut text = String::from(
            "     2.11           OBSERVATION DATA    M (MIXED)           RINEX VERSION / TYPE
 -3976219.5082  3382372.5671  3652512.9849                  APPROX POSITION XYZ
     2    C1    P2                                          # / TYPES OF OBSERV
                                                            END OF HEADER
 05  4  2  0  0  0.0000000  0 13G01G02G03G04G05G06G07G08G09G10G11R12
                                G13
",
        );
        for k in 1..=13 {
            let value = if k == 2 { "              ".to_string() } else { format!("{:14.3}", 2.0e7 + f64::from(k)) };
            text.push_str(&format!("{value}  {:14.3}  \n", 3.0e7));
        }
        text.push_str(
            "                            4  2
     3    L1    C1    P2                                    # / TYPES OF OBSERV
a comment                                                   COMMENT
 05  4  2  0  0 30.0000000  6  1G01
  11111111.111    11111111.111    11111111.111
 05  4  2  0  1  0.0050000  1  2G01G13
  99999999.999    21000000.001    30000000.000
  99999999.999    21000000.013    30000000.000
",
        );
        let obs = Observations::parse(&text).unwrap();
        assert_eq!(obs.approx_position_m, Some([-3976219.5082, 3382372.5671, 3652512.9849]));
        assert_eq!(obs.epochs.len(), 2);
        let first = &obs.epochs[0];
        // G02 has no C1; R12 is not a supported system; G13 comes from the continuation line.
        assert_eq!(first.pseudoranges.len(), 11);
        assert_eq!(first.pseudoranges.last().unwrap(), &Pseudorange::new(sat(13), 20_000_013.0));
        let second = &obs.epochs[1];
        assert_eq!((second.flag, second.line), (1, 25));
        assert_eq!(second.time, GpsTime::from_calendar(2005, 4, 2, 0, 1, 0.005));
        // After the flag-4 record C1 is the second type.
        assert_eq!(second.pseudoranges[1], Pseudorange::new(sat(13), 21_000_000.013));
    }

    /// RINEX 3: per-system types, BeiDou B1I as C2I (3.02 on), epochs in BDT.
    #[test]
    fn rinex3_per_system_codes_and_bdt_epochs() {
        let text = "     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    2 C1C L1C                                              SYS / # / OBS TYPES
E    2 L1X C1X                                              SYS / # / OBS TYPES
C    2 C2I C7I                                              SYS / # / OBS TYPES
  2024     5     3     0     0    0.0000000     BDT         TIME OF FIRST OBS
                                                            END OF HEADER
> 2024 05 03 00 00  0.0000000  0  4
G05  21834790.641   114742641.63918
E11  99999999.999    23000000.500
C01  38000000.250    38000000.000
R04  21857928.258
";
        let obs = Observations::parse(text).unwrap();
        let e = &obs.epochs[0];
        assert_eq!(e.time, GpsTime::from_calendar(2024, 5, 3, 0, 0, 14.0));
        let got: Vec<(String, f64)> = e.pseudoranges.iter().map(|p| (p.sat.to_string(), p.range_m)).collect();
        assert_eq!(
            got,
            [
                ("G05".to_string(), 21_834_790.641),
                ("E11".to_string(), 23_000_000.5),
                ("C01".to_string(), 38_000_000.25)
            ]
        );
        assert_eq!(code_preference(System::BeiDou, 3.01)[0], "C1I");
    }

    /// The Doppler and signal strength of the signal whose code is read (`D1C`/`S1C` beside
    /// `C1C`; RINEX 2 `D1`/`S1` beside `C1`, `S1` on the satellite's second line), none when the
    /// file has no such column or leaves it blank.
    #[test]
    fn doppler_and_signal_strength_of_the_same_signal() {
        let v3 = "     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    4 C1C L1C D1C S1C                                      SYS / # / OBS TYPES
E    2 C1X S1X                                              SYS / # / OBS TYPES
                                                            END OF HEADER
> 2024 05 03 00 00  0.0000000  0  3
G05  21834790.641   114742641.63918     -1234.567          45.250
G07  21834790.641   114742641.63918
E11  23000000.500          38.000
";
        let e = &Observations::parse(v3).unwrap().epochs[0];
        assert_eq!((e.pseudoranges[0].doppler_hz, e.pseudoranges[0].cn0_dbhz), (Some(-1234.567), Some(45.25)));
        assert_eq!((e.pseudoranges[1].doppler_hz, e.pseudoranges[1].cn0_dbhz), (None, None));
        assert_eq!((e.pseudoranges[2].doppler_hz, e.pseudoranges[2].cn0_dbhz), (None, Some(38.0)));
        let v2 = "     2.11           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE
     6    L1    L2    C1    P2    D1    S1                  # / TYPES OF OBSERV
                                                            END OF HEADER
 05  4  2  0  0  0.0000000  0  1G01
  11111111.111    11111111.111    21000000.001    21000000.500       -2500.250
        41.000
";
        let p = Observations::parse(v2).unwrap().epochs[0].pseudoranges[0];
        assert_eq!(
            p,
            Pseudorange { sat: sat(1), range_m: 21_000_000.001, doppler_hz: Some(-2500.25), cn0_dbhz: Some(41.0) }
        );
        assert_eq!(companion_codes("C2I"), ("D2I".to_string(), "S2I".to_string()));
    }

    const RINEX3: &str = "     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    2 C1C L1C                                              SYS / # / OBS TYPES
E    2 L1X C1X                                              SYS / # / OBS TYPES
C    2 C2I C7I                                              SYS / # / OBS TYPES
R    1 C1C                                                  SYS / # / OBS TYPES
  2024     5     3     0     0    0.0000000     BDT         TIME OF FIRST OBS
                                                            END OF HEADER
> 2024 05 03 00 00  0.0000000  0  4
G05  21834790.641   114742641.63918
E11  99999999.999    23000000.500
C01  38000000.250    38000000.000
R04  21857928.258
> 2024 05 03 00 00 30.0000000  0  3
G05  21834795.312   114742666.18418
C01  38000001.750    38000001.500
E11                  23000003.125
";

    /// `RINEX3` through RNX2CRX 4.1.0 (E11 moves behind C01 and keeps its arc; R04 leaves).
    const COMPACT3: &str = "3.0                 COMPACT RINEX FORMAT                    CRINEX VERS   / TYPE
RNX2CRX ver.4.1.0                       13-Dec-26 13:17     CRINEX PROG / DATE
     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE
G    2 C1C L1C                                              SYS / # / OBS TYPES
E    2 L1X C1X                                              SYS / # / OBS TYPES
C    2 C2I C7I                                              SYS / # / OBS TYPES
R    1 C1C                                                  SYS / # / OBS TYPES
  2024     5     3     0     0    0.0000000     BDT         TIME OF FIRST OBS
                                                            END OF HEADER
> 2024 05 03 00 00  0.0000000  0  4      G05E11C01R04

3&21834790641 3&114742641639 &&18
3&99999999999 3&23000000500 &&&&
3&38000000250 3&38000000000 &&&&
3&21857928258 &&
                   3              3         C0 E1 &&&

4671 24545
1500 1500
 2625
";

    /// Compact RINEX gives the observations of the RINEX it compresses; lines (of epochs and
    /// errors) are those of the compressed file.
    #[test]
    fn compact_rinex_parses_as_the_rinex_it_compresses() {
        let plain = Observations::parse(RINEX3).unwrap();
        let compact = Observations::parse(COMPACT3).unwrap();
        assert_eq!(compact.epochs.iter().map(|e| e.line).collect::<Vec<_>>(), [10, 16]);
        assert_eq!(plain.epochs.iter().map(|e| e.line).collect::<Vec<_>>(), [8, 13]);
        let without_lines = |obs: &Observations| {
            let mut obs = obs.clone();
            obs.epochs.iter_mut().for_each(|e| e.line = 0);
            obs
        };
        assert_eq!(without_lines(&compact), without_lines(&plain));
        let e11 = SatId { system: System::Galileo, prn: 11 };
        assert_eq!(
            compact.epochs[1].pseudoranges[..2],
            [Pseudorange::new(sat(5), 21_834_795.312), Pseudorange::new(e11, 23_000_003.125)]
        );
        // An error in the decompressed text names the compressed line, and the other one.
        let err = Observations::parse(&COMPACT3.replace("> 2024 05 03", "> 2024 13 03")).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (10, "epoch month"), "{err}");
        assert!(err.problem.contains("(line 8 of the decompressed RINEX text)"), "{err}");
        // An error in the compressed text itself.
        let err = Observations::parse(&COMPACT3.replace(" 2625", " 26x5")).unwrap_err();
        assert_eq!((err.line, err.field.as_str()), (20, "observation 2 of E11"), "{err}");
    }
}
