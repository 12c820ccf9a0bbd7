//! Broadcast ephemerides: 1019 GPS (RTCM 10403.3 §3.5.6, Table 3.5-21), 1042 BeiDou
//! (§3.5.15), 1044 QZSS (§3.5.14), 1045 Galileo F/NAV and 1046 Galileo I/NAV (§3.5.13), and
//! their conversion into the crate's [`Ephemeris`], in the units the RINEX reader gives:
//! angles in radians (semicircles × π, π = 3.1415926535898 as IS-GPS-200 §20.3.3.4.3.2
//! defines it), t_oc and t_oe in GPS time, t_oe also as seconds of the system's week,
//! accuracy in metres, health in the RINEX layout.
//!
//! | field | 1019 GPS | 1044 QZSS | 1042 BeiDou | 1045/1046 Galileo |
//! |---|---|---|---|---|
//! | sat | DF009 u6 | DF429 u4 | DF488 u6 | DF252 u6 |
//! | week | DF076 u10 (mod 1024) | DF452 u10 | DF489 u13 BDT | DF289 u12 GST |
//! | accuracy | DF077 URA u4 | DF453 u4 | DF490 URAI u4 | DF291/DF286 SISA u8 |
//! | IODE / IODC | DF071 u8, DF085 u10 | DF434 u8, DF456 u10 | DF492 AODE u5, DF497 AODC u5 | DF290 IODnav u10 |
//! | t_oc, t_oe | DF081, DF093 u16 · 16 s | DF430, DF442 u16 · 16 s | DF493, DF505 u17 · 8 s | DF293, DF304 u14 · 60 s |
//! | a_f2, a_f1, a_f0 | i8·2⁻⁵⁵, i16·2⁻⁴³, i22·2⁻³¹ | same | i11·2⁻⁶⁶, i22·2⁻⁵⁰, i24·2⁻³³ | i6·2⁻⁵⁹, i21·2⁻⁴⁶, i31·2⁻³⁴ |
//! | C_rs, C_rc | i16·2⁻⁵ m | same | i18·2⁻⁶ m | i16·2⁻⁵ m |
//! | C_uc, C_us, C_ic, C_is | i16·2⁻²⁹ rad | same | i18·2⁻³¹ rad | i16·2⁻²⁹ rad |
//! | Δn, IDOT | i16·2⁻⁴³, i14·2⁻⁴³ sc/s | same | same | same |
//! | M₀, Ω₀, i₀, ω | i32·2⁻³¹ sc | same | same | same |
//! | e, √A | u32·2⁻³³, u32·2⁻¹⁹ √m | same | same | same |
//! | Ω̇ | i24·2⁻⁴³ sc/s | same | same | same |
//! | group delay | DF101 T_GD i8·2⁻³¹ s | DF455 i8·2⁻³¹ s | DF513/DF514 T_GD1/2 i10·0.1 ns | DF312 (/DF313) BGD i10·2⁻³² s |
//! | health | DF102 u6 | DF454 u6 | DF515 SatH1 u1 | DF314/DF315 (1045); DF316/DF317, DF287/DF288 (1046) |

use super::super::nav::{Ephemeris, GalileoClock};
use super::super::time::{BDT_MINUS_GPS_S, BDT_WEEK_OFFSET, GpsTime, SECONDS_PER_WEEK};
use super::bits::Bits;
use super::{Constellation, RtcmError, RtcmSat};

/// π as the GPS, Galileo and BeiDou ICDs define it for semicircles (IS-GPS-200 §20.3.3.4.3.2);
/// RINEX writers (RTKLIB's `SC2RAD`) convert with this value, not with `f64::consts::PI`.
#[allow(clippy::approx_constant)]
pub const GPS_PI: f64 = 3.141_592_653_589_8;
/// GST week 0 is GPS week 1024 (Galileo OS SIS ICD §5.1.2; RINEX 3.05 writes GAL weeks so).
pub const GST_WEEK_OFFSET: i64 = 1024;

/// A Keplerian broadcast ephemeris as RTCM sends it (semicircles, the system's own weeks and
/// times of week), for 1019, 1042, 1044, 1045 and 1046.
#[derive(Clone, Debug, PartialEq)]
pub struct BroadcastEphemeris {
    /// DF002.
    pub message_type: u16,
    /// The satellite (QZSS DF429 1–10 → J01–J10).
    pub sat: RtcmSat,
    /// Week as broadcast: GPS DF076 / QZSS DF452 modulo 1024, Galileo DF289 GST week, BeiDou
    /// DF489 BDT week.
    pub week: u16,
    /// URA index (DF077, DF453, DF490) or Galileo SISA index (DF291, DF286).
    pub accuracy_index: u8,
    /// GPS DF078 / QZSS DF451 code on L2 (0 otherwise).
    pub code_on_l2: u8,
    /// IODE (DF071, DF434), Galileo IODnav (DF290), BeiDou AODE (DF492).
    pub iode: u16,
    /// IODC (DF085, DF456), BeiDou AODC (DF497); Galileo: IODnav.
    pub iodc: u16,
    /// t_oc, seconds of the system's week.
    pub toc_s: f64,
    /// t_oe, seconds of the system's week.
    pub toe_s: f64,
    /// a_f0 (s).
    pub af0_s: f64,
    /// a_f1 (s/s).
    pub af1_s_per_s: f64,
    /// a_f2 (s/s²).
    pub af2_s_per_s2: f64,
    /// C_rs (m).
    pub crs_m: f64,
    /// C_rc (m).
    pub crc_m: f64,
    /// C_uc (rad).
    pub cuc_rad: f64,
    /// C_us (rad).
    pub cus_rad: f64,
    /// C_ic (rad).
    pub cic_rad: f64,
    /// C_is (rad).
    pub cis_rad: f64,
    /// Δn (semicircles/s).
    pub delta_n_semicircles_per_s: f64,
    /// M₀ (semicircles).
    pub m0_semicircles: f64,
    /// Eccentricity.
    pub e: f64,
    /// √A (√m).
    pub sqrt_a_sqrt_m: f64,
    /// Ω₀ (semicircles).
    pub omega0_semicircles: f64,
    /// i₀ (semicircles).
    pub i0_semicircles: f64,
    /// ω (semicircles).
    pub omega_semicircles: f64,
    /// Ω̇ (semicircles/s).
    pub omega_dot_semicircles_per_s: f64,
    /// IDOT (semicircles/s).
    pub idot_semicircles_per_s: f64,
    /// GPS/QZSS T_GD (DF101, DF455), BeiDou T_GD1 (DF513), Galileo BGD(E1, E5a) (DF312), s.
    pub group_delay_s: f64,
    /// BeiDou T_GD2 (DF514), Galileo I/NAV BGD(E1, E5b) (DF313), s.
    pub group_delay2_s: Option<f64>,
    /// Health in the RINEX layout: GPS/QZSS 6 bits (DF102, DF454); BeiDou SatH1 (DF515);
    /// Galileo bit 0 E1-B DVS, bits 1–2 E1-B HS, bit 3 E5a DVS, bits 4–5 E5a HS, bit 6 E5b
    /// DVS, bits 7–8 E5b HS (RINEX 3.05 §A8).
    pub health: u16,
    /// GPS DF103 L2 P data flag.
    pub l2_p_data_flag: bool,
    /// GPS DF137 / QZSS DF457 fit interval flag.
    pub fit_interval_flag: bool,
}

/// The nominal URA (m) of a GPS/QZSS/BeiDou URA index, as RINEX 3.05 writes it
/// (IS-GPS-200 §20.3.3.3.1.3: 2^(1+N/2) rounded for N ≤ 6, 2^(N−2) above; 15 → 8192).
pub fn ura_m(index: u8) -> f64 {
    const NOMINAL: [f64; 16] =
        [2.0, 2.8, 4.0, 5.7, 8.0, 11.3, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0, 2048.0, 4096.0, 8192.0];
    NOMINAL[usize::from(index.min(15))]
}

/// The SISA (m) of a Galileo SISA index (OS SIS ICD §5.1.11 table 89): 0–49 → n cm, 50–74
/// → 50 + 2(n − 50) cm, 75–99 → 1 m + 4(n − 75) cm, 100–125 → 2 m + 16(n − 100) cm;
/// otherwise (255 = "no accuracy prediction available") −1, as RINEX writes it.
pub fn sisa_m(index: u8) -> f64 {
    let n = f64::from(index);
    match index {
        0..=49 => n * 0.01,
        50..=74 => 0.5 + (n - 50.0) * 0.02,
        75..=99 => 1.0 + (n - 75.0) * 0.04,
        100..=125 => 2.0 + (n - 100.0) * 0.16,
        _ => -1.0,
    }
}

/// Unsigned `n` bits times 2^`exp`.
fn u(b: &mut Bits<'_>, n: usize, exp: i32) -> Result<f64, RtcmError> {
    Ok(b.u(n)? as f64 * 2f64.powi(exp))
}

/// Signed `n` bits times 2^`exp`.
fn s(b: &mut Bits<'_>, n: usize, exp: i32) -> Result<f64, RtcmError> {
    Ok(b.s(n)? as f64 * 2f64.powi(exp))
}

/// The orbit block common to all five messages, C_rs … Ω̇, in the same order in each.
struct Orbit {
    crs_m: f64,
    delta_n: f64,
    m0: f64,
    cuc: f64,
    e: f64,
    cus: f64,
    sqrt_a: f64,
    toe_s: f64,
    cic: f64,
    omega0: f64,
    cis: f64,
    i0: f64,
    crc_m: f64,
    omega: f64,
    omega_dot: f64,
}

/// C_rs, Δn, M₀, C_uc, e, C_us, √A, t_oe, C_ic, Ω₀, C_is, i₀, C_rc, ω, Ω̇ with the widths of
/// GPS/QZSS/Galileo (`beidou = false`) or BeiDou, and t_oe's `toe_bits` and `toe_scale`.
fn orbit(b: &mut Bits<'_>, beidou: bool, toe_bits: usize, toe_scale: f64) -> Result<Orbit, RtcmError> {
    let (rc_bits, rc_exp, c_bits, c_exp) = if beidou { (18, -6, 18, -31) } else { (16, -5, 16, -29) };
    Ok(Orbit {
        crs_m: s(b, rc_bits, rc_exp)?,
        delta_n: s(b, 16, -43)?,
        m0: s(b, 32, -31)?,
        cuc: s(b, c_bits, c_exp)?,
        e: u(b, 32, -33)?,
        cus: s(b, c_bits, c_exp)?,
        sqrt_a: u(b, 32, -19)?,
        toe_s: b.u(toe_bits)? as f64 * toe_scale,
        cic: s(b, c_bits, c_exp)?,
        omega0: s(b, 32, -31)?,
        cis: s(b, c_bits, c_exp)?,
        i0: s(b, 32, -31)?,
        crc_m: s(b, rc_bits, rc_exp)?,
        omega: s(b, 32, -31)?,
        omega_dot: s(b, 24, -43)?,
    })
}

/// The bits each message needs (after DF002): 1019 488, 1042 511, 1044 485, 1045 496, 1046 504.
fn message_bits(message_type: u16) -> usize {
    match message_type {
        1019 => 488,
        1042 => 511,
        1044 => 485,
        1045 => 496,
        _ => 504,
    }
}

/// Decode a 1019, 1042, 1044, 1045 or 1046.
pub fn decode(payload: &[u8]) -> Result<BroadcastEphemeris, RtcmError> {
    let message_type = super::framer::message_type(payload).ok_or(RtcmError::NoMessageNumber { len: payload.len() })?;
    if !matches!(message_type, 1019 | 1042 | 1044 | 1045 | 1046) {
        return Err(RtcmError::Unsupported { message_type });
    }
    let mut b = Bits::new(payload, message_type);
    b.require(message_bits(message_type))?;
    b.skip(12)?;
    let sat = |constellation, id: u8| RtcmSat { constellation, prn: id };
    let mut eph = BroadcastEphemeris {
        message_type,
        sat: sat(Constellation::Gps, 0),
        week: 0,
        accuracy_index: 0,
        code_on_l2: 0,
        iode: 0,
        iodc: 0,
        toc_s: 0.0,
        toe_s: 0.0,
        af0_s: 0.0,
        af1_s_per_s: 0.0,
        af2_s_per_s2: 0.0,
        crs_m: 0.0,
        crc_m: 0.0,
        cuc_rad: 0.0,
        cus_rad: 0.0,
        cic_rad: 0.0,
        cis_rad: 0.0,
        delta_n_semicircles_per_s: 0.0,
        m0_semicircles: 0.0,
        e: 0.0,
        sqrt_a_sqrt_m: 0.0,
        omega0_semicircles: 0.0,
        i0_semicircles: 0.0,
        omega_semicircles: 0.0,
        omega_dot_semicircles_per_s: 0.0,
        idot_semicircles_per_s: 0.0,
        group_delay_s: 0.0,
        group_delay2_s: None,
        health: 0,
        l2_p_data_flag: false,
        fit_interval_flag: false,
    };
    let o = match message_type {
        1019 => {
            eph.sat = sat(Constellation::Gps, b.u8(6)?);
            eph.week = b.u16(10)?;
            eph.accuracy_index = b.u8(4)?;
            eph.code_on_l2 = b.u8(2)?;
            eph.idot_semicircles_per_s = s(&mut b, 14, -43)?;
            eph.iode = b.u16(8)?;
            eph.toc_s = b.u(16)? as f64 * 16.0;
            eph.af2_s_per_s2 = s(&mut b, 8, -55)?;
            eph.af1_s_per_s = s(&mut b, 16, -43)?;
            eph.af0_s = s(&mut b, 22, -31)?;
            eph.iodc = b.u16(10)?;
            let o = orbit(&mut b, false, 16, 16.0)?;
            eph.group_delay_s = s(&mut b, 8, -31)?;
            eph.health = b.u16(6)?;
            eph.l2_p_data_flag = b.flag()?;
            eph.fit_interval_flag = b.flag()?;
            o
        }
        1044 => {
            let id = b.u8(4)?;
            if id == 0 {
                return Err(RtcmError::BadSatellite { message_type, id });
            }
            eph.sat = sat(Constellation::Qzss, id);
            eph.toc_s = b.u(16)? as f64 * 16.0;
            eph.af2_s_per_s2 = s(&mut b, 8, -55)?;
            eph.af1_s_per_s = s(&mut b, 16, -43)?;
            eph.af0_s = s(&mut b, 22, -31)?;
            eph.iode = b.u16(8)?;
            let o = orbit(&mut b, false, 16, 16.0)?;
            eph.idot_semicircles_per_s = s(&mut b, 14, -43)?;
            eph.code_on_l2 = b.u8(2)?;
            eph.week = b.u16(10)?;
            eph.accuracy_index = b.u8(4)?;
            eph.health = b.u16(6)?;
            eph.group_delay_s = s(&mut b, 8, -31)?;
            eph.iodc = b.u16(10)?;
            eph.fit_interval_flag = b.flag()?;
            o
        }
        1042 => {
            eph.sat = sat(Constellation::BeiDou, b.u8(6)?);
            eph.week = b.u16(13)?;
            eph.accuracy_index = b.u8(4)?;
            eph.idot_semicircles_per_s = s(&mut b, 14, -43)?;
            eph.iode = b.u16(5)?;
            eph.toc_s = b.u(17)? as f64 * 8.0;
            eph.af2_s_per_s2 = s(&mut b, 11, -66)?;
            eph.af1_s_per_s = s(&mut b, 22, -50)?;
            eph.af0_s = s(&mut b, 24, -33)?;
            eph.iodc = b.u16(5)?;
            let o = orbit(&mut b, true, 17, 8.0)?;
            eph.group_delay_s = b.s(10)? as f64 * 1e-10;
            eph.group_delay2_s = Some(b.s(10)? as f64 * 1e-10);
            eph.health = b.u16(1)?;
            o
        }
        _ => {
            // 1045 F/NAV, 1046 I/NAV.
            eph.sat = sat(Constellation::Galileo, b.u8(6)?);
            eph.week = b.u16(12)?;
            eph.iode = b.u16(10)?;
            eph.iodc = eph.iode;
            eph.accuracy_index = b.u8(8)?;
            eph.idot_semicircles_per_s = s(&mut b, 14, -43)?;
            eph.toc_s = b.u(14)? as f64 * 60.0;
            eph.af2_s_per_s2 = s(&mut b, 6, -59)?;
            eph.af1_s_per_s = s(&mut b, 21, -46)?;
            eph.af0_s = s(&mut b, 31, -34)?;
            let o = orbit(&mut b, false, 14, 60.0)?;
            eph.group_delay_s = s(&mut b, 10, -32)?;
            if message_type == 1045 {
                let hs = b.u16(2)?;
                let dvs = b.u16(1)?;
                eph.health = (hs << 4) | (dvs << 3);
            } else {
                eph.group_delay2_s = Some(s(&mut b, 10, -32)?);
                let e5b_hs = b.u16(2)?;
                let e5b_dvs = b.u16(1)?;
                let e1_hs = b.u16(2)?;
                let e1_dvs = b.u16(1)?;
                eph.health = (e5b_hs << 7) | (e5b_dvs << 6) | (e1_hs << 1) | e1_dvs;
            }
            o
        }
    };
    eph.crs_m = o.crs_m;
    eph.delta_n_semicircles_per_s = o.delta_n;
    eph.m0_semicircles = o.m0;
    eph.cuc_rad = o.cuc;
    eph.e = o.e;
    eph.cus_rad = o.cus;
    eph.sqrt_a_sqrt_m = o.sqrt_a;
    eph.toe_s = o.toe_s;
    eph.cic_rad = o.cic;
    eph.omega0_semicircles = o.omega0;
    eph.cis_rad = o.cis;
    eph.i0_semicircles = o.i0;
    eph.crc_m = o.crc_m;
    eph.omega_semicircles = o.omega;
    eph.omega_dot_semicircles_per_s = o.omega_dot;
    Ok(eph)
}

/// The week ≡ `week` (mod 2^`bits`) nearest `reference_week`.
fn nearest_week(week: u16, bits: u32, reference_week: i64) -> i64 {
    let period = 1i64 << bits;
    let w = i64::from(week);
    w + ((reference_week - w) as f64 / period as f64).round() as i64 * period
}

impl BroadcastEphemeris {
    /// The crate's [`Ephemeris`] (as `Navigation::parse` would give it for the same record):
    /// t_oe in the week of the message, resolved against `reference` for the 10-bit GPS week
    /// (the 1024-week era nearest it) and moved by a week when it lands more than half a week
    /// from `reference` (RTKLIB's check); t_oc in the week nearest t_oe. Errors: QZSS
    /// (the crate has no QZSS system: [`RtcmError::Unsupported`]), a GPS ephemeris without
    /// `reference` ([`RtcmError::NoWeekReference`]), an implausible orbit.
    pub fn to_ephemeris(&self, reference: Option<GpsTime>) -> Result<Ephemeris, RtcmError> {
        let message_type = self.message_type;
        let sat = self.sat.sat_id().ok_or(RtcmError::Unsupported { message_type })?;
        let bad =
            |field, value, why| RtcmError::ImplausibleEphemeris { message_type, sat: self.sat, field, value, why };
        if !(self.sqrt_a_sqrt_m > 1000.0 && self.sqrt_a_sqrt_m < 10_000.0) {
            return Err(bad("sqrt(A)", self.sqrt_a_sqrt_m, "1e3..1e4 √m"));
        }
        if !(0.0..0.5).contains(&self.e) {
            return Err(bad("e", self.e, "0 <= e < 0.5"));
        }
        if !(0.0..604_800.0).contains(&self.toe_s) {
            return Err(bad("toe", self.toe_s, "0..604800 s"));
        }
        if !(0.0..604_800.0).contains(&self.toc_s) {
            return Err(bad("toc", self.toc_s, "0..604800 s"));
        }
        let (gps_week, to_gps_s) = match self.sat.constellation {
            Constellation::Gps | Constellation::Qzss => {
                let reference = reference.ok_or(RtcmError::NoWeekReference { message_type })?;
                (nearest_week(self.week, 10, reference.week()), 0.0)
            }
            Constellation::Galileo => (i64::from(self.week) + GST_WEEK_OFFSET, 0.0),
            Constellation::BeiDou => (i64::from(self.week) + BDT_WEEK_OFFSET, -BDT_MINUS_GPS_S),
        };
        let mut toe = GpsTime::from_week_tow(gps_week, self.toe_s).plus_seconds(to_gps_s);
        if let Some(r) = reference {
            let half = (SECONDS_PER_WEEK / 2) as f64;
            let dt = toe.seconds_since(r);
            if dt < -half {
                toe = toe.plus_seconds(SECONDS_PER_WEEK as f64);
            } else if dt >= half {
                toe = toe.plus_seconds(-(SECONDS_PER_WEEK as f64));
            }
        }
        let toc = toe.nearest_tow((self.toc_s + to_gps_s).rem_euclid(SECONDS_PER_WEEK as f64));
        let (galileo_clock, group_delay_s, accuracy_m) = match (self.sat.constellation, self.message_type) {
            (Constellation::Galileo, 1046) => {
                (Some(GalileoClock::E1E5b), self.group_delay2_s.unwrap_or(0.0), sisa_m(self.accuracy_index))
            }
            (Constellation::Galileo, _) => (Some(GalileoClock::E1E5a), self.group_delay_s, sisa_m(self.accuracy_index)),
            _ => (None, self.group_delay_s, ura_m(self.accuracy_index)),
        };
        Ok(Ephemeris {
            sat,
            toc,
            toe,
            toe_s: self.toe_s,
            af0: self.af0_s,
            af1: self.af1_s_per_s,
            af2: self.af2_s_per_s2,
            iode: f64::from(self.iode),
            crs: self.crs_m,
            delta_n: self.delta_n_semicircles_per_s * GPS_PI,
            m0: self.m0_semicircles * GPS_PI,
            cuc: self.cuc_rad,
            e: self.e,
            cus: self.cus_rad,
            sqrt_a: self.sqrt_a_sqrt_m,
            cic: self.cic_rad,
            omega0: self.omega0_semicircles * GPS_PI,
            cis: self.cis_rad,
            i0: self.i0_semicircles * GPS_PI,
            crc: self.crc_m,
            omega: self.omega_semicircles * GPS_PI,
            omega_dot: self.omega_dot_semicircles_per_s * GPS_PI,
            idot: self.idot_semicircles_per_s * GPS_PI,
            accuracy_m,
            health: u32::from(self.health),
            group_delay_s,
            galileo_clock,
            line: 0,
        })
    }
}
