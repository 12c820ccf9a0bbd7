//! Satellite systems and satellite ids (RINEX 3.05 §3.5 "satellite numbers": a system
//! letter and a two-digit PRN, `G05`; in RINEX 2 a blank letter means GPS, §4 table A1).

use crate::persist::{persist_enum, persist_struct};
use std::fmt;

/// The satellite systems whose broadcast ephemerides this crate evaluates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum System {
    /// GPS (`G`), IS-GPS-200.
    Gps,
    /// Galileo (`E`), Galileo OS SIS ICD.
    Galileo,
    /// BeiDou (`C`), BeiDou ICD B1I.
    BeiDou,
}

impl System {
    /// Every supported system, in output order.
    pub const ALL: [System; 3] = [System::Gps, System::Galileo, System::BeiDou];

    /// The RINEX system letter.
    pub fn letter(self) -> char {
        match self {
            System::Gps => 'G',
            System::Galileo => 'E',
            System::BeiDou => 'C',
        }
    }

    /// The system of a RINEX letter (`' '` is GPS, as in RINEX 2); `None` for systems this
    /// crate does not evaluate (GLONASS `R`, SBAS `S`, QZSS `J`, NavIC `I`).
    pub fn from_letter(letter: char) -> Option<System> {
        match letter {
            'G' | ' ' => Some(System::Gps),
            'E' => Some(System::Galileo),
            'C' => Some(System::BeiDou),
            _ => None,
        }
    }
}

/// A satellite: system and PRN (1–99).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SatId {
    /// System.
    pub system: System,
    /// PRN (slot) number.
    pub prn: u8,
}

impl SatId {
    /// Parse a three-character RINEX satellite field (`G05`, `G 5`, ` 5`, `E11`). `Ok(None)`
    /// for a well-formed id of an unsupported system; `Err` for a malformed field.
    pub fn parse(field: &str) -> Result<Option<SatId>, String> {
        let mut chars = field.chars();
        let letter = chars.next().ok_or_else(|| "empty satellite field".to_string())?;
        let prn: u8 = chars
            .as_str()
            .trim()
            .parse()
            .ok()
            .filter(|p| (1..=99).contains(p))
            .ok_or_else(|| format!("{field:?} is not a satellite (system letter and PRN 1-99)"))?;
        if !letter.is_ascii_uppercase() && letter != ' ' {
            return Err(format!("{field:?}: {letter:?} is not a RINEX system letter"));
        }
        Ok(System::from_letter(letter).map(|system| SatId { system, prn }))
    }

    /// BeiDou geostationary satellites (PRN 1–5 and 59–63), whose orbits are computed in an
    /// inclined frame (BeiDou ICD B1I §5.2.4.12, table 5-11).
    pub fn is_beidou_geo(self) -> bool {
        self.system == System::BeiDou && (self.prn <= 5 || (59..=63).contains(&self.prn))
    }
}

impl fmt::Display for SatId {
    /// `G05`, `E12`, `S120`: the letter and the PRN in two digits at least — written from a
    /// stack buffer, not through `{:02}` (every satellite of every reduced epoch is named).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut buf = [0u8; 4];
        let letter = self.system.letter();
        buf[0] = if letter.is_ascii() { letter as u8 } else { b'?' };
        let (hundreds, tens, units) = (self.prn / 100, self.prn / 10 % 10, self.prn % 10);
        let len = if hundreds > 0 {
            buf[1..4].copy_from_slice(&[b'0' + hundreds, b'0' + tens, b'0' + units]);
            4
        } else {
            buf[1..3].copy_from_slice(&[b'0' + tens, b'0' + units]);
            3
        };
        f.write_str(std::str::from_utf8(&buf[..len]).unwrap_or("?"))
    }
}

/// Parse a `--systems` list such as `G,E,C` or `GEC` (letters, commas and spaces).
pub fn parse_systems(text: &str) -> Result<Vec<System>, String> {
    let mut systems = Vec::new();
    for c in text.chars().filter(|c| !matches!(c, ',' | ' ')) {
        let system = System::from_letter(c.to_ascii_uppercase())
            .filter(|_| c != ' ')
            .ok_or_else(|| format!("{c:?} is not a supported system (G = GPS, E = Galileo, C = BeiDou)"))?;
        if !systems.contains(&system) {
            systems.push(system);
        }
    }
    if systems.is_empty() {
        return Err("no satellite system given".into());
    }
    systems.sort();
    Ok(systems)
}

// Snapshots (`crate::persist`).
persist_enum!([] System { 0 => Gps, 1 => Galileo, 2 => BeiDou });
persist_struct!([] SatId { system, prn });

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn satellite_fields() {
        let g5 = SatId { system: System::Gps, prn: 5 };
        assert_eq!(SatId::parse("G05").unwrap(), Some(g5));
        assert_eq!(SatId::parse("G 5").unwrap(), Some(g5));
        assert_eq!(SatId::parse(" 5").unwrap(), Some(g5));
        assert_eq!(SatId::parse("R15").unwrap(), None);
        assert!(SatId::parse("G0x").is_err());
        assert!(SatId::parse("G00").is_err());
        assert_eq!(g5.to_string(), "G05");
        for (prn, text) in [(1, "E01"), (36, "E36"), (100, "E100"), (255, "E255")] {
            assert_eq!(SatId { system: System::Galileo, prn }.to_string(), text);
        }
        assert!(SatId { system: System::BeiDou, prn: 60 }.is_beidou_geo());
        assert!(!SatId { system: System::BeiDou, prn: 19 }.is_beidou_geo());
    }

    #[test]
    fn system_lists() {
        assert_eq!(parse_systems("G,E,C").unwrap(), vec![System::Gps, System::Galileo, System::BeiDou]);
        assert_eq!(parse_systems("cg").unwrap(), vec![System::Gps, System::BeiDou]);
        assert!(parse_systems("G,R").is_err());
        assert!(parse_systems("").is_err());
    }
}
