//! GPS RTK observables 1002 (extended L1-only) and 1004 (extended L1 & L2), RTCM 10403.3
//! §3.5.2, Table 3.5-2 (header: DF002, DF003, DF004 GPS TOW ms, DF005 synchronous GNSS flag,
//! DF006 number of satellites, DF007, DF008), Table 3.5-3 (1002: DF009–DF015, 74 bits per
//! satellite) and Table 3.5-5 (1004: DF009–DF020, 125 bits per satellite).
//!
//! L1 pseudorange = DF011 · 0.02 m + DF014 · 299 792.458 m; L1 phase range = that + DF012 ·
//! 0.0005 m (invalid 0x80000); L2 pseudorange = L1 + DF017 · 0.02 m (invalid 0x2000); L2
//! phase range = L1 pseudorange + DF018 · 0.0005 m. CNR DF015/DF020 in 0.25 dB-Hz (0 = not
//! computed). Satellite ids 40–58 of DF009 are SBAS and are left out.

use super::bits::Bits;
use super::epoch::SignalObservation;
use super::msm::carrier_frequency_hz;
use super::{Constellation, RANGE_MS_M, RtcmError, RtcmSat};

/// One satellite of a 1002/1004.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegacySatellite {
    /// DF009 satellite id (GPS PRN 1–32; 40–58 SBAS).
    pub id: u8,
    /// DF010 L1 code indicator (0 C/A, 1 P(Y) direct).
    pub l1_code: u8,
    /// DF011 L1 pseudorange modulo one light-millisecond (m, units of 0.02 m).
    pub l1_pseudorange_m: f64,
    /// DF012 L1 phase range − L1 pseudorange (m, units of 0.0005 m); `None` when 0x80000.
    pub l1_phase_minus_pseudorange_m: Option<f64>,
    /// DF013 L1 lock time indicator.
    pub l1_lock_time_indicator: u8,
    /// DF014 integer pseudorange modulus ambiguity (light-milliseconds).
    pub ambiguity_ms: u8,
    /// DF015 L1 CNR (dB-Hz, units of 0.25); `None` when 0.
    pub l1_cnr_dbhz: Option<f64>,
    /// 1004 only: DF016 L2 code indicator, DF017 L2−L1 pseudorange (m), DF018 L2 phase range −
    /// L1 pseudorange (m), DF019 L2 lock time indicator, DF020 L2 CNR (dB-Hz).
    pub l2: Option<LegacyL2>,
}

/// The L2 fields of a 1004 satellite (DF016–DF020).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegacyL2 {
    /// DF016 (0 C/A or L2C, 1 P(Y) direct, 2 P(Y) cross-correlated, 3 correlated P/Y).
    pub code: u8,
    /// DF017 (units of 0.02 m); `None` when 0x2000.
    pub pseudorange_minus_l1_m: Option<f64>,
    /// DF018 (units of 0.0005 m); `None` when 0x80000.
    pub phase_minus_l1_pseudorange_m: Option<f64>,
    /// DF019.
    pub lock_time_indicator: u8,
    /// DF020; `None` when 0.
    pub cnr_dbhz: Option<f64>,
}

/// A decoded 1002 or 1004.
#[derive(Clone, Debug, PartialEq)]
pub struct LegacyObservations {
    /// DF002.
    pub message_type: u16,
    /// DF003.
    pub station_id: u16,
    /// DF004 GPS time of week (ms).
    pub tow_ms: u32,
    /// DF005: more messages of this epoch follow.
    pub synchronous: bool,
    /// DF007 divergence-free smoothing.
    pub smoothing: bool,
    /// DF008 smoothing interval (index).
    pub smoothing_interval: u8,
    /// The satellites (DF006 of them).
    pub satellites: Vec<LegacySatellite>,
}

fn scaled(raw: i64, bits: usize, scale: f64) -> Option<f64> {
    (raw != -(1i64 << (bits - 1))).then_some(raw as f64 * scale)
}

/// Decode a 1002 or 1004.
pub fn decode(payload: &[u8]) -> Result<LegacyObservations, RtcmError> {
    let message_type = super::framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    if message_type != 1002 && message_type != 1004 {
        return Err(RtcmError::Unsupported { message_type });
    }
    let mut b = Bits::new(payload, message_type);
    b.skip(12)?;
    let station_id = b.u16(12)?;
    let tow_ms = b.u(30)? as u32;
    let synchronous = b.flag()?;
    let count = usize::from(b.u8(5)?);
    let smoothing = b.flag()?;
    let smoothing_interval = b.u8(3)?;
    b.require(count * if message_type == 1004 { 125 } else { 74 })?;
    let mut satellites = Vec::with_capacity(count);
    for _ in 0..count {
        let id = b.u8(6)?;
        let l1_code = b.u8(1)?;
        let l1_pseudorange_m = b.u(24)? as f64 * 0.02;
        let l1_phase_minus_pseudorange_m = scaled(b.s(20)?, 20, 0.0005);
        let l1_lock_time_indicator = b.u8(7)?;
        let ambiguity_ms = b.u8(8)?;
        let cnr = b.u8(8)?;
        let l2 = if message_type == 1004 {
            let code = b.u8(2)?;
            let pseudorange_minus_l1_m = scaled(b.s(14)?, 14, 0.02);
            let phase_minus_l1_pseudorange_m = scaled(b.s(20)?, 20, 0.0005);
            let lock_time_indicator = b.u8(7)?;
            let cnr2 = b.u8(8)?;
            Some(LegacyL2 {
                code,
                pseudorange_minus_l1_m,
                phase_minus_l1_pseudorange_m,
                lock_time_indicator,
                cnr_dbhz: (cnr2 != 0).then_some(f64::from(cnr2) * 0.25),
            })
        } else {
            None
        };
        satellites.push(LegacySatellite {
            id,
            l1_code,
            l1_pseudorange_m,
            l1_phase_minus_pseudorange_m,
            l1_lock_time_indicator,
            ambiguity_ms,
            l1_cnr_dbhz: (cnr != 0).then_some(f64::from(cnr) * 0.25),
            l2,
        });
    }
    Ok(LegacyObservations { message_type, station_id, tow_ms, synchronous, smoothing, smoothing_interval, satellites })
}

/// The minimum lock time (ms) of DF013/DF019 (Table 3.4-2: i < 24 → i s; then 24 values
/// per doubling of the step; 127 → 937 s or more).
pub fn legacy_lock_time_ms(indicator: u8) -> u32 {
    let i = u32::from(indicator);
    1000 * match i {
        0..=23 => i,
        24..=47 => 2 * i - 24,
        48..=71 => 4 * i - 120,
        72..=95 => 8 * i - 408,
        96..=119 => 16 * i - 1176,
        120..=126 => 32 * i - 3096,
        _ => 937,
    }
}

impl LegacyObservations {
    /// The GPS satellites' signals (L1 as `1C`/`1P`, L2 as `2X`/`2P`/`2D`/`2W` per DF016),
    /// with the MSM signal ids of the same codes (Table 3.5-91).
    pub fn observations(&self) -> Vec<SignalObservation> {
        let mut out = Vec::new();
        for s in self.satellites.iter().filter(|s| (1..=32).contains(&s.id)) {
            let sat = RtcmSat { constellation: Constellation::Gps, prn: s.id };
            let l1 = s.l1_pseudorange_m + f64::from(s.ambiguity_ms) * RANGE_MS_M;
            let (l1_code, l1_id) = if s.l1_code == 0 { ("1C", 2) } else { ("1P", 3) };
            out.push(SignalObservation {
                sat,
                signal_id: l1_id,
                code: Some(l1_code),
                pseudorange_m: Some(l1),
                phase_range_m: s.l1_phase_minus_pseudorange_m.map(|d| l1 + d),
                doppler_m_per_s: None,
                cnr_dbhz: s.l1_cnr_dbhz,
                lock_time_indicator: u16::from(s.l1_lock_time_indicator),
                min_lock_time_ms: Some(legacy_lock_time_ms(s.l1_lock_time_indicator)),
                half_cycle_ambiguity: false,
                carrier_frequency_hz: carrier_frequency_hz(Constellation::Gps, l1_code),
            });
            if let Some(l2) = s.l2 {
                let (code, id) = match l2.code {
                    0 => ("2X", 17),
                    1 => ("2P", 9),
                    2 => ("2D", 0),
                    _ => ("2W", 10),
                };
                out.push(SignalObservation {
                    sat,
                    signal_id: id,
                    code: Some(code),
                    pseudorange_m: l2.pseudorange_minus_l1_m.map(|d| l1 + d),
                    phase_range_m: l2.phase_minus_l1_pseudorange_m.map(|d| l1 + d),
                    doppler_m_per_s: None,
                    cnr_dbhz: l2.cnr_dbhz,
                    lock_time_indicator: u16::from(l2.lock_time_indicator),
                    min_lock_time_ms: Some(legacy_lock_time_ms(l2.lock_time_indicator)),
                    half_cycle_ambiguity: false,
                    carrier_frequency_hz: carrier_frequency_hz(Constellation::Gps, code),
                });
            }
        }
        out
    }
}
