//! Stationary reference station antenna reference point: 1005, and 1006 with the antenna
//! height (RTCM 10403.3 §3.5.3, Tables 3.5-6 and 3.5-7).
//!
//! 1005: DF002 (12), DF003 station id (12), DF021 ITRF realization year (6), DF022 GPS,
//! DF023 GLONASS, DF024 Galileo indicators (1 each), DF141 reference-station indicator (1),
//! DF025 ARP ECEF-X (int38, 0.0001 m), DF142 single-receiver oscillator (1), DF001 reserved
//! (1), DF026 ECEF-Y (int38), DF364 quarter-cycle indicator (2), DF027 ECEF-Z (int38):
//! 152 bits. 1006 adds DF028 antenna height (uint16, 0.0001 m): 168 bits.

use super::RtcmError;
use super::bits::Bits;
use crate::persist::persist_struct;

/// A decoded 1005/1006.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StationArp {
    /// DF002.
    pub message_type: u16,
    /// DF003.
    pub station_id: u16,
    /// DF021 ITRF realization year (0 = not given).
    pub itrf_year: u8,
    /// DF022, DF023, DF024: GPS, GLONASS, Galileo service.
    pub systems: [bool; 3],
    /// DF141: a physical (false) or non-physical/virtual (true) reference station.
    pub virtual_station: bool,
    /// DF142 single receiver oscillator.
    pub single_oscillator: bool,
    /// DF364 quarter-cycle indicator.
    pub quarter_cycle: u8,
    /// DF025–DF027 antenna reference point, ECEF (m).
    pub arp_ecef_m: [f64; 3],
    /// DF028 (1006 only): antenna height above the marker (m).
    pub antenna_height_m: Option<f64>,
}

/// Decode a 1005 or 1006.
pub fn decode(payload: &[u8]) -> Result<StationArp, RtcmError> {
    let message_type = super::framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    if message_type != 1005 && message_type != 1006 {
        return Err(RtcmError::Unsupported { message_type });
    }
    let mut b = Bits::new(payload, message_type);
    b.require(if message_type == 1006 { 168 } else { 152 })?;
    b.skip(12)?;
    let station_id = b.u16(12)?;
    let itrf_year = b.u8(6)?;
    let systems = [b.flag()?, b.flag()?, b.flag()?];
    let virtual_station = b.flag()?;
    let x = b.s(38)?;
    let single_oscillator = b.flag()?;
    b.skip(1)?;
    let y = b.s(38)?;
    let quarter_cycle = b.u8(2)?;
    let z = b.s(38)?;
    let antenna_height_m = if message_type == 1006 { Some(b.u(16)? as f64 * 1e-4) } else { None };
    Ok(StationArp {
        message_type,
        station_id,
        itrf_year,
        systems,
        virtual_station,
        single_oscillator,
        quarter_cycle,
        arp_ecef_m: [x as f64 * 1e-4, y as f64 * 1e-4, z as f64 * 1e-4],
        antenna_height_m,
    })
}

// Snapshots (`crate::persist`).
persist_struct!([] StationArp {
    message_type, station_id, itrf_year, systems, virtual_station, single_oscillator, quarter_cycle, arp_ecef_m,
    antenna_height_m,
});
