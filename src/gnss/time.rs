//! GPS time: a calendar epoch of a RINEX file as seconds since the GPS origin
//! (1980-01-06 00:00:00), kept as whole seconds plus a fraction so that time
//! differences of a few seconds are exact to the picosecond even ~1.4e9 s from the
//! origin (an `f64` of GPS seconds only resolves 2.4e-7 s there: 1 mm of satellite
//! motion). The same representation as RTKLIB's `gtime_t` (whole + fraction).
//!
//! Also: GPS week / time of week (IS-GPS-200 §20.3.3.3.3), the GPS − UTC leap seconds
//! (IERS Bulletin C; for NMEA output), and the offsets of Galileo System Time and
//! BeiDou Time (Galileo OS SIS ICD §5.1.2, BeiDou ICD B1I §5.2).

use crate::persist::persist_struct;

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

    /// The GPS time of a UTC instant given as seconds since 1970-01-01 00:00:00 UTC (what a
    /// system clock reads), with the leap seconds of [`gps_minus_utc_s`].
    pub fn from_unix_utc(unix_s: f64) -> Self {
        let utc = Self::from_seconds(unix_s - (GPS_ORIGIN_DAYS * SECONDS_PER_DAY) as f64);
        utc.plus_seconds(f64::from(gps_minus_utc_s(utc)))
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

    /// UTC rounded to `decimals` (0 to 6) decimal places of a second, for labelling output:
    /// rounded first, so 59.9996 s carries into the next minute instead of printing 60, and
    /// a leap second (IERS Bulletin C) printed as second 60 of its UTC day — the instant is
    /// the GPS second just before a new [`gps_minus_utc_s`] offset starts. `None` for times
    /// more than ~3000 years from the GPS origin (no calendar worth printing; and the sums
    /// here stay far from `i64` overflow).
    pub fn to_utc(self, decimals: u32) -> Option<UtcStamp> {
        const MAX_ABS_S: i64 = 100_000_000_000;
        if !(-MAX_ABS_S..=MAX_ABS_S).contains(&self.whole) || !self.fraction.is_finite() {
            return None;
        }
        let units = 10i64.pow(decimals.min(6));
        let total = self.whole * units + (self.fraction * units as f64).round() as i64;
        let rounded = Self { whole: total.div_euclid(units), fraction: 0.0 };
        let offset = gps_minus_utc_s(rounded);
        let next = gps_minus_utc_s(rounded.plus_seconds(1.0));
        // In the inserted second the UTC clock reads 23:59:60: the date and minute of the
        // second before it (`rounded − next` is 23:59:59), the second itself 60.
        let leap = next > offset;
        let (year, month, day, hour, minute, second) =
            rounded.plus_seconds(-f64::from(if leap { next } else { offset })).calendar();
        Some(UtcStamp {
            year,
            month,
            day,
            hour,
            minute,
            second: if leap { 60 } else { second as u32 },
            subsecond: total.rem_euclid(units) as u32,
            decimals: decimals.min(6),
        })
    }
}

/// A UTC calendar instant for output ([`GpsTime::to_utc`]): whole seconds (60 in a leap
/// second) and `subsecond` in units of 10^−`decimals` s.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UtcStamp {
    /// Year.
    pub year: i64,
    /// Month, 1–12.
    pub month: u32,
    /// Day of the month, 1–31.
    pub day: u32,
    /// Hour, 0–23.
    pub hour: u32,
    /// Minute, 0–59.
    pub minute: u32,
    /// Second, 0–60.
    pub second: u32,
    /// The fraction of the second in units of 10^−`decimals` s.
    pub subsecond: u32,
    /// Decimal places of `subsecond`.
    pub decimals: u32,
}

impl UtcStamp {
    /// `ss.sss…` with `decimals` places (`ss` without a point for 0).
    pub fn seconds_text(&self) -> String {
        if self.decimals == 0 {
            format!("{:02}", self.second)
        } else {
            format!("{:02}.{:0w$}", self.second, self.subsecond, w = self.decimals as usize)
        }
    }

    /// ISO 8601 / RFC 3339, `2024-05-02T23:59:42.000Z`.
    pub fn iso8601(&self) -> String {
        format!(
            "{:04}-{:02}-{:02}T{:02}:{:02}:{}Z",
            self.year,
            self.month,
            self.day,
            self.hour,
            self.minute,
            self.seconds_text()
        )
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

// Snapshots (`crate::persist`).
persist_struct!([] GpsTime { whole, fraction });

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
    fn utc_rounds_before_splitting_and_shows_leap_seconds_as_60() {
        let utc = |y, mo, d, h, mi, s: f64, decimals| {
            GpsTime::from_calendar(y, mo, d, h, mi, s).to_utc(decimals).unwrap().iso8601()
        };
        // 2024: GPS − UTC = 18 s.
        assert_eq!(utc(2024, 5, 3, 0, 0, 0.0, 3), "2024-05-02T23:59:42.000Z");
        // 59.9996 s UTC rounds into the next minute, day and year, never to "60".
        assert_eq!(utc(2024, 5, 3, 0, 0, 17.9996, 3), "2024-05-03T00:00:00.000Z");
        assert_eq!(utc(2025, 1, 1, 0, 0, 17.996, 2), "2025-01-01T00:00:00.00Z");
        assert_eq!(utc(2024, 5, 3, 0, 0, 17.9994, 3), "2024-05-02T23:59:59.999Z");
        // The leap second at the end of 2016 (GPS − UTC 17 → 18 s): GPS 2017-01-01
        // 00:00:16, :17 and :18 are UTC 23:59:59, 23:59:60 and 00:00:00.
        assert_eq!(utc(2017, 1, 1, 0, 0, 16.0, 0), "2016-12-31T23:59:59Z");
        assert_eq!(utc(2017, 1, 1, 0, 0, 17.0, 0), "2016-12-31T23:59:60Z");
        assert_eq!(utc(2017, 1, 1, 0, 0, 17.5, 1), "2016-12-31T23:59:60.5Z");
        assert_eq!(utc(2017, 1, 1, 0, 0, 18.0, 0), "2017-01-01T00:00:00Z");
        // And mid-2015 (16 → 17 s).
        assert_eq!(utc(2015, 7, 1, 0, 0, 16.0, 0), "2015-06-30T23:59:60Z");
        assert_eq!(utc(2015, 7, 1, 0, 0, 17.0, 0), "2015-07-01T00:00:00Z");
        // Absurd times have no calendar.
        assert!(GpsTime::from_seconds(-1e300).to_utc(2).is_none());
        assert!(GpsTime::from_seconds(1e20).to_utc(2).is_none());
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
        let utc = GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0).to_utc(0).unwrap();
        assert_eq!((utc.year, utc.month, utc.day, utc.hour, utc.minute, utc.second), (2024, 5, 2, 23, 59, 42));
        // A system clock's 2024-05-02T23:59:42Z (Unix 1714694382) is GPS 2024-05-03 00:00:00.
        assert_eq!(GpsTime::from_unix_utc(1_714_694_382.0), GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0));
    }
}
