//! Multiple Signal Messages (RTCM 10403.3 §3.5.16): MSM4, MSM5, MSM6 and MSM7 of GPS
//! (1074–1077), Galileo (1094–1097), QZSS (1114–1117) and BeiDou (1124–1127), decoded to
//! the field; the headers of every other MSM (MSM1–3 of those systems, and MSM1–7 of
//! GLONASS) so that their multiple-message bit still closes an epoch.
//!
//! Layout (§3.5.16: Table 3.5-78 the header, then the satellite-data and signal-data tables
//! of each MSM): each field is written for every satellite (or every cell) before the next
//! field starts.
//!
//! | block | MSM4 | MSM5 | MSM6 | MSM7 |
//! |---|---|---|---|---|
//! | satellite | DF397 (8), DF398 (10) | DF397, ext. info (4), DF398, DF399 (14) | as MSM4 | as MSM5 |
//! | signal | DF400 (15), DF401 (22), DF402 (4), DF420 (1), DF403 (6) | MSM4 + DF404 (15) | DF405 (20), DF406 (24), DF407 (10), DF420, DF408 (10) | MSM6 + DF404 |
//!
//! Full pseudorange `c·1 ms·(DF397 + DF398/1024 + fine)` with fine = DF400·2⁻²⁴ ms or
//! DF405·2⁻²⁹ ms; phase range likewise with DF401·2⁻²⁹ or DF406·2⁻³¹ ms; phase-range rate
//! DF399 (m/s) + DF404·0.0001 m/s. Invalid markers: DF397 = 255, DF399 = −8192,
//! DF400 = −2¹⁴, DF401 = −2²¹, DF404 = −2¹⁴, DF405 = −2¹⁹, DF406 = −2²³; CNR 0 = not computed.

use super::bits::Bits;
use super::epoch::SignalObservation;
use super::{Constellation, RANGE_MS_M, RtcmError, RtcmSat};

/// Which MSM (RTCM 10403.3 §3.5.16, the MSM type summary).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MsmKind {
    /// Full pseudoranges and phase ranges plus CNR.
    Msm4,
    /// MSM4 plus phase-range rates.
    Msm5,
    /// MSM4 with extended resolution.
    Msm6,
    /// MSM5 with extended resolution.
    Msm7,
}

impl MsmKind {
    /// The system and kind of a fully decoded message number (1074–1077, 1094–1097,
    /// 1114–1117, 1124–1127).
    pub fn of(message_type: u16) -> Option<(Constellation, MsmKind)> {
        let constellation = match message_type / 10 {
            107 => Constellation::Gps,
            109 => Constellation::Galileo,
            111 => Constellation::Qzss,
            112 => Constellation::BeiDou,
            _ => return None,
        };
        let kind = match message_type % 10 {
            4 => MsmKind::Msm4,
            5 => MsmKind::Msm5,
            6 => MsmKind::Msm6,
            7 => MsmKind::Msm7,
            _ => return None,
        };
        Some((constellation, kind))
    }

    /// MSM5 and MSM7 carry phase-range rates and extended satellite information.
    pub fn has_rates(self) -> bool {
        matches!(self, MsmKind::Msm5 | MsmKind::Msm7)
    }

    /// MSM6 and MSM7 carry the extended-resolution fields (DF405–DF408).
    pub fn extended(self) -> bool {
        matches!(self, MsmKind::Msm6 | MsmKind::Msm7)
    }
}

/// The time scale of an MSM header's epoch time: `Some` constellation for GPS (DF004),
/// Galileo (DF248), QZSS (DF428) and BeiDou (DF427); `None` for GLONASS (DF416 + DF034).
/// Messages whose header only is decoded: MSM1–3 of those four systems, MSM1–7 of GLONASS.
pub fn header_only_system(message_type: u16) -> Option<Option<Constellation>> {
    if !(1..=7).contains(&(message_type % 10)) {
        return None;
    }
    match message_type / 10 {
        108 => Some(None),
        107 | 109 | 111 | 112 if message_type % 10 <= 3 => Some(Some(MsmKind::of(message_type + 3).map(|(c, _)| c)?)),
        _ => None,
    }
}

/// The MSM header (RTCM 10403.3 Table 3.5-78).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MsmHeader {
    /// DF002.
    pub message_type: u16,
    /// The system; `None` for GLONASS (header-only).
    pub constellation: Option<Constellation>,
    /// DF003 reference station id.
    pub station_id: u16,
    /// Epoch time (ms) in the system's own scale: GPS TOW (DF004), Galileo GST TOW (DF248),
    /// QZSS TOW (DF428), BeiDou BDT TOW (DF427, BDT = GPS − 14 s); GLONASS: time of day in
    /// GLONASS time, UTC(SU) + 3 h (DF034).
    pub epoch_time_ms: u32,
    /// GLONASS only: day of week DF416 (0 = Sunday, 7 = unknown).
    pub glonass_day_of_week: Option<u8>,
    /// DF393: more MSMs of the same epoch follow (from this or other systems).
    pub multiple_message: bool,
    /// DF409 issue of data station.
    pub iods: u8,
    /// DF411 clock steering indicator.
    pub clock_steering: u8,
    /// DF412 external clock indicator.
    pub external_clock: u8,
    /// DF417 divergence-free smoothing indicator.
    pub smoothing: bool,
    /// DF418 smoothing interval (index).
    pub smoothing_interval: u8,
    /// DF394 satellite mask: bit 63 (most significant) is satellite 1.
    pub satellite_mask: u64,
    /// DF395 signal mask: bit 31 is signal 1.
    pub signal_mask: u32,
    /// DF396 cell mask: the `satellites × signals` bits, right-aligned, first cell most
    /// significant (satellite-major).
    pub cell_mask: u64,
}

impl MsmHeader {
    /// Satellite ids of DF394, ascending (1–64).
    pub fn satellites(&self) -> Vec<u8> {
        (1..=64u8).filter(|i| self.satellite_mask >> (64 - u32::from(*i)) & 1 == 1).collect()
    }

    /// Signal ids of DF395, ascending (1–32).
    pub fn signals(&self) -> Vec<u8> {
        (1..=32u8).filter(|i| self.signal_mask >> (32 - u32::from(*i)) & 1 == 1).collect()
    }
}

/// Satellite data of an MSM (§3.5.16, the satellite-data tables of MSM4–7), one per
/// satellite of DF394.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MsmSatellite {
    /// Satellite id (1–64).
    pub id: u8,
    /// DF397 rough range, whole milliseconds; `None` when 255 (invalid).
    pub rough_range_ms: Option<u8>,
    /// MSM5/7: extended satellite information (4 bits; GLONASS frequency channel + 7,
    /// otherwise reserved).
    pub extended_info: Option<u8>,
    /// DF398 rough range modulo 1 ms, in ms (units of 2⁻¹⁰ ms).
    pub rough_range_mod_ms: f64,
    /// MSM5/7: DF399 rough phase-range rate (m/s); `None` when −8192 (invalid) or absent.
    pub rough_rate_m_per_s: Option<i16>,
}

/// Signal data of one cell (§3.5.16, the signal-data tables of MSM4–7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MsmSignal {
    /// Satellite id (1–64).
    pub satellite_id: u8,
    /// Signal id (1–32; mapped to RINEX codes by [`rinex_code`]).
    pub signal_id: u8,
    /// DF400 (2⁻²⁴ ms) or DF405 (2⁻²⁹ ms) fine pseudorange, in ms; `None` when invalid.
    pub fine_pseudorange_ms: Option<f64>,
    /// DF401 (2⁻²⁹ ms) or DF406 (2⁻³¹ ms) fine phase range, in ms; `None` when invalid.
    pub fine_phase_range_ms: Option<f64>,
    /// DF402 (MSM4/5, 4 bits) or DF407 (MSM6/7, 10 bits) lock time indicator.
    pub lock_time_indicator: u16,
    /// DF420 half-cycle ambiguity indicator.
    pub half_cycle_ambiguity: bool,
    /// DF403 (1 dB-Hz) or DF408 (2⁻⁴ dB-Hz) carrier-to-noise ratio; `None` when 0 (not computed).
    pub cnr_dbhz: Option<f64>,
    /// MSM5/7: DF404 fine phase-range rate (m/s, units of 0.0001); `None` when invalid or absent.
    pub fine_rate_m_per_s: Option<f64>,
}

/// A decoded MSM4–7.
#[derive(Clone, Debug, PartialEq)]
pub struct MsmMessage {
    /// The header.
    pub header: MsmHeader,
    /// The system (the header's, never `None` here).
    pub constellation: Constellation,
    /// Which MSM.
    pub kind: MsmKind,
    /// Satellite data, in DF394 order.
    pub satellites: Vec<MsmSatellite>,
    /// Signal data, in DF396 cell order (satellite-major, then signal).
    pub signals: Vec<MsmSignal>,
}

/// The RINEX 3 observation code (band and attribute, `"1C"`) of an MSM signal id, from
/// RTCM 10403.3 Table 3.5-91 (GPS), 3.5-99 (Galileo), 3.5-105 (QZSS) and 3.5-108 (BeiDou,
/// with the B1C/B2a/B2b ids of its amendments). `None`: reserved in the table.
pub fn rinex_code(constellation: Constellation, signal_id: u8) -> Option<&'static str> {
    const GPS: [&str; 32] = [
        "", "1C", "1P", "1W", "", "", "", "2C", "2P", "2W", "", "", "", "", "2S", "2L", "2X", "", "", "", "", "5I",
        "5Q", "5X", "", "", "", "", "", "1S", "1L", "1X",
    ];
    const GALILEO: [&str; 32] = [
        "", "1C", "1A", "1B", "1X", "1Z", "", "6C", "6A", "6B", "6X", "6Z", "", "7I", "7Q", "7X", "", "8I", "8Q", "8X",
        "", "5I", "5Q", "5X", "", "", "", "", "", "", "", "",
    ];
    const QZSS: [&str; 32] = [
        "", "1C", "", "", "", "", "", "", "6S", "6L", "6X", "", "", "", "2S", "2L", "2X", "", "", "", "", "5I", "5Q",
        "5X", "", "", "", "", "", "1S", "1L", "1X",
    ];
    const BEIDOU: [&str; 32] = [
        "", "2I", "2Q", "2X", "", "", "", "6I", "6Q", "6X", "", "", "", "7I", "7Q", "7X", "", "", "", "", "", "5D",
        "5P", "5X", "7D", "", "", "", "", "1D", "1P", "1X",
    ];
    let table = match constellation {
        Constellation::Gps => &GPS,
        Constellation::Galileo => &GALILEO,
        Constellation::Qzss => &QZSS,
        Constellation::BeiDou => &BEIDOU,
    };
    let code = table.get(usize::from(signal_id).checked_sub(1)?)?;
    (!code.is_empty()).then_some(*code)
}

/// The `&'static str` of an observation code the decoder writes (an MSM table's, or one of
/// 1002/1004's), found from its text: how a snapshot (`crate::persist`) reads a code back.
pub fn signal_code(text: &str) -> Option<&'static str> {
    const LEGACY: [&str; 6] = ["1C", "1P", "2X", "2P", "2D", "2W"];
    [Constellation::Gps, Constellation::Galileo, Constellation::Qzss, Constellation::BeiDou]
        .into_iter()
        .flat_map(|c| (1..=32).filter_map(move |id| rinex_code(c, id)))
        .chain(LEGACY)
        .find(|code| *code == text)
}

/// The carrier frequency (Hz) of a RINEX band of a system (IS-GPS-200/705/800, Galileo OS
/// SIS ICD, IS-QZSS, BeiDou ICDs), for phase in cycles and Doppler in Hz.
pub fn carrier_frequency_hz(constellation: Constellation, code: &str) -> Option<f64> {
    let band = code.as_bytes().first()?;
    Some(match (constellation, band) {
        (_, b'1') => 1_575.42e6,
        (Constellation::Gps | Constellation::Qzss, b'2') => 1_227.60e6,
        (_, b'5') => 1_176.45e6,
        (Constellation::Qzss | Constellation::Galileo, b'6') => 1_278.75e6,
        (Constellation::Galileo | Constellation::BeiDou, b'7') => 1_207.14e6,
        (Constellation::Galileo, b'8') => 1_191.795e6,
        (Constellation::BeiDou, b'2') => 1_561.098e6,
        (Constellation::BeiDou, b'6') => 1_268.52e6,
        _ => return None,
    })
}

/// The minimum lock time (ms) of an MSM lock time indicator: DF402 (4 bits, Table 3.5-74:
/// 0 → 0, i → 2^(i+4) ms) or DF407 (10 bits, Table 3.5-76: i < 64 → i ms, then 32 values
/// per doubling of the step up to 704 → 67 108 864 ms; 705–1023 reserved → `None`).
pub fn min_lock_time_ms(indicator: u16, extended: bool) -> Option<u32> {
    if !extended {
        return match indicator {
            0 => Some(0),
            1..=15 => Some(1 << (indicator + 4)),
            _ => None,
        };
    }
    match indicator {
        0..=63 => Some(u32::from(indicator)),
        64..=704 => {
            let segment = u32::from(indicator) / 32;
            Some((1u32 << (segment + 4)) + (1u32 << (segment - 1)) * (u32::from(indicator) - 32 * segment))
        }
        _ => None,
    }
}

/// Read the common header; `None` constellation for GLONASS.
fn read_header(
    b: &mut Bits<'_>,
    message_type: u16,
    constellation: Option<Constellation>,
) -> Result<MsmHeader, RtcmError> {
    b.skip(12)?;
    let station_id = b.u16(12)?;
    let (glonass_day_of_week, epoch_time_ms) =
        if constellation.is_none() { (Some(b.u8(3)?), b.u(27)? as u32) } else { (None, b.u(30)? as u32) };
    let multiple_message = b.flag()?;
    let iods = b.u8(3)?;
    b.skip(7)?; // DF001 reserved
    let clock_steering = b.u8(2)?;
    let external_clock = b.u8(2)?;
    let smoothing = b.flag()?;
    let smoothing_interval = b.u8(3)?;
    let satellite_mask = b.u(64)?;
    let signal_mask = b.u(32)? as u32;
    let (satellites, signals) = (satellite_mask.count_ones() as usize, signal_mask.count_ones() as usize);
    if satellites * signals > 64 {
        return Err(RtcmError::TooManyCells { message_type, satellites, signals });
    }
    let cell_mask = b.u(satellites * signals)?;
    Ok(MsmHeader {
        message_type,
        constellation,
        station_id,
        epoch_time_ms,
        glonass_day_of_week,
        multiple_message,
        iods,
        clock_steering,
        external_clock,
        smoothing,
        smoothing_interval,
        satellite_mask,
        signal_mask,
        cell_mask,
    })
}

/// Decode the header of an MSM whose signals are not decoded ([`header_only_system`]).
pub fn decode_header_only(payload: &[u8]) -> Result<MsmHeader, RtcmError> {
    let message_type = super::framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    let constellation = header_only_system(message_type).ok_or(RtcmError::Unsupported { message_type })?;
    read_header(&mut Bits::new(payload, message_type), message_type, constellation)
}

/// A signed field with its invalid marker (the most negative value) as `None`, scaled.
fn scaled(raw: i64, bits: usize, scale: f64) -> Option<f64> {
    (raw != -(1i64 << (bits - 1))).then_some(raw as f64 * scale)
}

/// Decode an MSM4–7 of GPS, Galileo, QZSS or BeiDou.
pub fn decode(payload: &[u8]) -> Result<MsmMessage, RtcmError> {
    let message_type = super::framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    let (constellation, kind) = MsmKind::of(message_type).ok_or(RtcmError::Unsupported { message_type })?;
    let mut b = Bits::new(payload, message_type);
    let header = read_header(&mut b, message_type, Some(constellation))?;
    let sat_ids = header.satellites();
    let sig_ids = header.signals();
    let cells = header.cell_mask.count_ones() as usize;
    let (sat_bits, cell_bits) = match kind {
        MsmKind::Msm4 => (18, 48),
        MsmKind::Msm5 => (36, 63),
        MsmKind::Msm6 => (18, 65),
        MsmKind::Msm7 => (36, 80),
    };
    b.require(sat_bits * sat_ids.len() + cell_bits * cells)?;

    let mut satellites: Vec<MsmSatellite> = Vec::with_capacity(sat_ids.len());
    for &id in &sat_ids {
        let rough = b.u8(8)?;
        satellites.push(MsmSatellite {
            id,
            rough_range_ms: (rough != 255).then_some(rough),
            extended_info: None,
            rough_range_mod_ms: 0.0,
            rough_rate_m_per_s: None,
        });
    }
    if kind.has_rates() {
        for s in &mut satellites {
            s.extended_info = Some(b.u8(4)?);
        }
    }
    for s in &mut satellites {
        s.rough_range_mod_ms = b.u(10)? as f64 / 1024.0;
    }
    if kind.has_rates() {
        for s in &mut satellites {
            let rate = b.s(14)?;
            s.rough_rate_m_per_s = (rate != -8192).then_some(rate as i16);
        }
    }

    let n_cells = sat_ids.len() * sig_ids.len();
    let mut signals: Vec<MsmSignal> = Vec::with_capacity(cells);
    for k in 0..n_cells {
        if header.cell_mask >> (n_cells - 1 - k) & 1 == 1 {
            signals.push(MsmSignal {
                satellite_id: sat_ids[k / sig_ids.len()],
                signal_id: sig_ids[k % sig_ids.len()],
                fine_pseudorange_ms: None,
                fine_phase_range_ms: None,
                lock_time_indicator: 0,
                half_cycle_ambiguity: false,
                cnr_dbhz: None,
                fine_rate_m_per_s: None,
            });
        }
    }
    let (pr_bits, pr_scale, cp_bits, cp_scale, lock_bits, cnr_bits, cnr_scale) = if kind.extended() {
        (20, 2f64.powi(-29), 24, 2f64.powi(-31), 10, 10, 2f64.powi(-4))
    } else {
        (15, 2f64.powi(-24), 22, 2f64.powi(-29), 4, 6, 1.0)
    };
    for s in &mut signals {
        s.fine_pseudorange_ms = scaled(b.s(pr_bits)?, pr_bits, pr_scale);
    }
    for s in &mut signals {
        s.fine_phase_range_ms = scaled(b.s(cp_bits)?, cp_bits, cp_scale);
    }
    for s in &mut signals {
        s.lock_time_indicator = b.u16(lock_bits)?;
    }
    for s in &mut signals {
        s.half_cycle_ambiguity = b.flag()?;
    }
    for s in &mut signals {
        let cnr = b.u(cnr_bits)?;
        s.cnr_dbhz = (cnr != 0).then_some(cnr as f64 * cnr_scale);
    }
    if kind.has_rates() {
        for s in &mut signals {
            s.fine_rate_m_per_s = scaled(b.s(15)?, 15, 1e-4);
        }
    }
    Ok(MsmMessage { header, constellation, kind, satellites, signals })
}

impl MsmMessage {
    /// Every cell as a signal observation in metres and m/s (the sums of §3.5.16).
    pub fn observations(&self) -> Vec<SignalObservation> {
        let extended = self.kind.extended();
        self.signals
            .iter()
            .filter_map(|s| {
                let sat = self.satellites.iter().find(|x| x.id == s.satellite_id)?;
                let rough_ms = sat.rough_range_ms.map(|ms| f64::from(ms) + sat.rough_range_mod_ms);
                let code = rinex_code(self.constellation, s.signal_id);
                Some(SignalObservation {
                    sat: RtcmSat { constellation: self.constellation, prn: s.satellite_id },
                    signal_id: s.signal_id,
                    code,
                    pseudorange_m: rough_ms.zip(s.fine_pseudorange_ms).map(|(r, f)| RANGE_MS_M * (r + f)),
                    phase_range_m: rough_ms.zip(s.fine_phase_range_ms).map(|(r, f)| RANGE_MS_M * (r + f)),
                    doppler_m_per_s: sat.rough_rate_m_per_s.zip(s.fine_rate_m_per_s).map(|(r, f)| f64::from(r) + f),
                    cnr_dbhz: s.cnr_dbhz,
                    lock_time_indicator: s.lock_time_indicator,
                    min_lock_time_ms: min_lock_time_ms(s.lock_time_indicator, extended),
                    half_cycle_ambiguity: s.half_cycle_ambiguity,
                    carrier_frequency_hz: code.and_then(|c| carrier_frequency_hz(self.constellation, c)),
                })
            })
            .collect()
    }
}
