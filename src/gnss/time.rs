//! GPS time: a calendar epoch of a RINEX file as seconds since the GPS origin
//! (1980-01-06 00:00:00), kept as whole seconds plus a fraction so that time
//! differences of a few seconds are exact to the picosecond even ~1.4e9 s from the
//! origin (an `f64` of GPS seconds only resolves 2.4e-7 s there: 1 mm of satellite
//! motion). The same representation as RTKLIB's `gtime_t` (whole + fraction).
//!
//! Also: GPS week / time of week (IS-GPS-200 §20.3.3.3.3), the GPS − UTC leap seconds
//! (IERS Bulletin C; for NMEA output), and the offsets of Galileo System Time and
//! BeiDou Time (Galileo OS SIS ICD §5.1.2, BeiDou ICD B1I §5.2).

/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: i64 = 604_800;
/// Seconds in a day.
const SECONDS_PER_DAY: i64 = 86_400;
/// BeiDou Time runs 14 s behind GPS time (BDT origin 2006-01-01 00:00:00 UTC; BeiDou ICD §5.2).
pub const BDT_MINUS_GPS_S: f64 = -14.0;
/// BeiDou week 0 starts at GPS week 1356 (BeiDou ICD §5.2).
pub const BDT_WEEK_OFFSET: i64 = 1356;

/// An instant of GPS time: `whole + fraction` seconds since 1980-01-06 00:00:00 GPS,
/// `fraction` in [0, 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpsTime {
    whole: i64,
    fraction: f64,
}

/// Days from 1970-01-01 to the given proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The calendar date of a day count from 1970-01-01 (inverse of [`days_from_civil`]).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if month <= 2 { yoe + era * 400 + 1 } else { yoe + era * 400 }, month, day)
}

/// Days from 1970-01-01 to the GPS origin 1980-01-06.
const GPS_ORIGIN_DAYS: i64 = 3657;

impl GpsTime {
    /// From whole seconds and a fraction (normalised so the fraction is in [0, 1)).
    pub fn new(whole: i64, fraction: f64) -> Self {
        Self { whole, fraction: 0.0 }.plus_seconds(fraction)
    }

    /// From a calendar date in the GPS time scale (RINEX epochs, IS-GPS-200 §20.3.3.3.3:
    /// GPS time has no leap seconds). `second` may carry a fraction.
    pub fn from_calendar(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: f64) -> Self {
        let days = days_from_civil(i64::from(year), i64::from(month), i64::from(day)) - GPS_ORIGIN_DAYS;
        let whole_second = second.floor();
        Self::new(
            days * SECONDS_PER_DAY + i64::from(hour) * 3600 + i64::from(minute) * 60 + whole_second as i64,
            second - whole_second,
        )
    }

    /// From a GPS week (continuous, no 1024 roll-over) and time of week (s).
    pub fn from_week_tow(week: i64, tow_s: f64) -> Self {
        Self::new(week * SECONDS_PER_WEEK, 0.0).plus_seconds(tow_s)
    }

    /// From seconds since the GPS origin as one `f64` (the wire format's `t`).
    pub fn from_seconds(t_s: f64) -> Self {
        let whole = t_s.floor();
        Self::new(whole as i64, t_s - whole)
    }

    /// Seconds since the GPS origin as one `f64` (the wire format's `t`; resolution
    /// ~2e-7 s near 2024).
    pub fn seconds(self) -> f64 {
        self.whole as f64 + self.fraction
    }

    /// `self + dt_s` (RTKLIB `timeadd`: the fraction absorbs `dt_s`, whole seconds move
    /// into `whole`).
    pub fn plus_seconds(self, dt_s: f64) -> Self {
        let sum = self.fraction + dt_s;
        let carry = sum.floor();
        Self { whole: self.whole + carry as i64, fraction: sum - carry }
    }

    /// `self − other` in seconds (RTKLIB `timediff`: exact whole part, then the fractions).
    pub fn seconds_since(self, other: Self) -> f64 {
        (self.whole - other.whole) as f64 + (self.fraction - other.fraction)
    }

    /// GPS week number (continuous).
    pub fn week(self) -> i64 {
        self.whole.div_euclid(SECONDS_PER_WEEK)
    }

    /// Time of week (s), in [0, 604800).
    pub fn tow(self) -> f64 {
        self.whole.rem_euclid(SECONDS_PER_WEEK) as f64 + self.fraction
    }

    /// The instant of `tow_s` in the week that puts it within half a week of `self`
    /// (RTKLIB `adjweek`; IS-GPS-200 §20.3.3.4.3 "account for beginning or end of week
    /// crossovers").
    pub fn nearest_tow(self, tow_s: f64) -> Self {
        let t = Self::from_week_tow(self.week(), tow_s);
        let dt = t.seconds_since(self);
        let half = (SECONDS_PER_WEEK / 2) as f64;
        if dt < -half {
            t.plus_seconds(SECONDS_PER_WEEK as f64)
        } else if dt > half {
            t.plus_seconds(-(SECONDS_PER_WEEK as f64))
        } else {
            t
        }
    }

    /// The calendar date and time of day in the GPS time scale (no leap seconds).
    pub fn calendar(self) -> (i64, u32, u32, u32, u32, f64) {
        let days = self.whole.div_euclid(SECONDS_PER_DAY);
        let in_day = self.whole.rem_euclid(SECONDS_PER_DAY);
        let (y, m, d) = civil_from_days(days + GPS_ORIGIN_DAYS);
        (y, m, d, (in_day / 3600) as u32, ((in_day % 3600) / 60) as u32, (in_day % 60) as f64 + self.fraction)
    }

    /// UTC as a calendar date and time, applying [`gps_minus_utc_s`].
    pub fn to_utc_calendar(self) -> (i64, u32, u32, u32, u32, f64) {
        self.plus_seconds(-f64::from(gps_minus_utc_s(self))).calendar()
    }
}

/// GPS − UTC leap seconds at a GPS instant (IERS Bulletin C; IS-GPS-200 §20.3.3.5.2.4's
/// Δt_LS). Before 1981-07-01 it is 0; from 2017-01-01 on, 18 s (no leap second has been
/// announced since). The table is in GPS time: each entry starts at the UTC midnight of
/// the leap plus the offset in force just after it.
pub fn gps_minus_utc_s(t: GpsTime) -> i32 {
    // (year, month, day) of the UTC day a new offset starts, and the offset.
    const LEAPS: [(i32, u32, u32, i32); 18] = [
        (2017, 1, 1, 18),
        (2015, 7, 1, 17),
        (2012, 7, 1, 16),
        (2009, 1, 1, 15),
        (2006, 1, 1, 14),
        (1999, 1, 1, 13),
        (1997, 7, 1, 12),
        (1996, 1, 1, 11),
        (1994, 7, 1, 10),
        (1993, 7, 1, 9),
        (1992, 7, 1, 8),
        (1991, 1, 1, 7),
        (1990, 1, 1, 6),
        (1988, 1, 1, 5),
        (1985, 7, 1, 4),
        (1983, 7, 1, 3),
        (1982, 7, 1, 2),
        (1981, 7, 1, 1),
    ];
    for (y, m, d, offset) in LEAPS {
        // The new offset is in force from UTC midnight, i.e. GPS midnight + offset.
        let start = GpsTime::from_calendar(y, m, d, 0, 0, 0.0).plus_seconds(f64::from(offset));
        if t.seconds_since(start) >= 0.0 {
            return offset;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calendar_round_trip_and_known_epochs() {
        // The fixtures' first epochs (fixtures/real/*/epochs.jsonl).
        assert_eq!(GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0).seconds(), 1_398_729_600.0);
        assert_eq!(GpsTime::from_calendar(2005, 4, 2, 0, 0, 0.0).seconds(), 796_435_200.0);
        let t = GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0);
        assert_eq!((t.week(), t.tow()), (2312, 432_000.0));
        assert_eq!(t.calendar(), (2024, 5, 3, 0, 0, 0.0));
        assert_eq!(GpsTime::from_seconds(0.0).calendar(), (1980, 1, 6, 0, 0, 0.0));
    }

    #[test]
    fn differences_are_exact_far_from_the_origin() {
        let t = GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0);
        let tx = t.plus_seconds(-0.072_662_123_456);
        assert!((t.seconds_since(tx) - 0.072_662_123_456).abs() < 1e-15);
        assert!(tx.fraction >= 0.0 && tx.fraction < 1.0);
    }

    #[test]
    fn week_crossover() {
        let t = GpsTime::from_week_tow(2312, 604_790.0);
        assert_eq!(t.nearest_tow(5.0).seconds_since(t), 15.0);
        let t = GpsTime::from_week_tow(2313, 3.0);
        assert_eq!(t.nearest_tow(604_795.0).seconds_since(t), -8.0);
    }

    #[test]
    fn leap_seconds() {
        assert_eq!(gps_minus_utc_s(GpsTime::from_calendar(2005, 4, 2, 0, 0, 0.0)), 13);
        assert_eq!(gps_minus_utc_s(GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0)), 18);
        assert_eq!(gps_minus_utc_s(GpsTime::from_calendar(2016, 12, 31, 23, 59, 59.0)), 17);
        // 2017-01-01 00:00:00 UTC is 00:00:18 GPS.
        assert_eq!(gps_minus_utc_s(GpsTime::from_calendar(2017, 1, 1, 0, 0, 18.0)), 18);
        assert_eq!(GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0).to_utc_calendar(), (2024, 5, 2, 23, 59, 42.0));
    }
}
