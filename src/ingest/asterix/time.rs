//! ASTERIX time of day (1/128 s since UTC midnight) -> absolute ns since
//! the Unix epoch: the day comes from the capture timestamp where the
//! framing has one, else from a given UTC date, and midnight roll-over is
//! followed. Knows nothing of records or files.

pub const NS_PER_DAY: i64 = 86_400 * 1_000_000_000;
/// One ASTERIX time-of-day LSB (1/128 s) in ns, exactly.
pub const NS_PER_TOD_LSB: i64 = 7_812_500;

/// A UTC calendar date.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct UtcDate {
    pub year: i32,
    pub month: u8,
    pub day: u8,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TimeError {
    #[error("date {0:?} is not YYYY-MM-DD")]
    BadDate(String),
    #[error("no capture timestamp and no --date: the day of an ASTERIX time of day is unknown")]
    NoDay,
}

impl std::str::FromStr for UtcDate {
    type Err = TimeError;
    fn from_str(s: &str) -> Result<Self, TimeError> {
        let bad = || TimeError::BadDate(s.to_string());
        let b = s.as_bytes();
        if b.len() != 10 || b[4] != b'-' || b[7] != b'-' {
            return Err(bad());
        }
        let num = |r: std::ops::Range<usize>| -> Result<u32, TimeError> {
            let t = &s[r];
            if t.bytes().all(|c| c.is_ascii_digit()) {
                t.parse().map_err(|_| bad())
            } else {
                Err(bad())
            }
        };
        let (y, m, d) = (num(0..4)? as i32, num(5..7)?, num(8..10)?);
        if !(1..=12).contains(&m)
            || d == 0
            || d as i64 > crate::util::days_in_month(y as i64, m as i64)
            || y < 1970
        {
            return Err(bad());
        }
        Ok(UtcDate {
            year: y,
            month: m as u8,
            day: d as u8,
        })
    }
}

impl UtcDate {
    /// Days since 1970-01-01 (proleptic Gregorian; H. Hinnant's algorithm).
    pub fn days_since_epoch(&self) -> i64 {
        crate::util::days_from_civil(self.year as i64, self.month as i64, self.day as i64)
    }

    pub fn midnight_ns(&self) -> i64 {
        self.days_since_epoch() * NS_PER_DAY
    }
}

/// Resolves times of day of one file, in file order.
///
/// Each time of day is placed on the day (of the three around the
/// reference) that brings it nearest to a reference time: the payload's
/// capture time where there is one, else the last resolved time, else
/// midnight of the given date. So a roll-over at midnight moves to the
/// next day, and records a little out of order across midnight (sensors
/// interleaved, a clock stepping back) stay on their own day.
#[derive(Debug, Clone)]
pub struct TimeResolver {
    date_midnight_ns: Option<i64>,
    last_ns: Option<i64>,
}

impl TimeResolver {
    /// `date`: the UTC date of the file's first record, used only where
    /// there are no capture times.
    pub fn new(date: Option<UtcDate>) -> Self {
        TimeResolver {
            date_midnight_ns: date.map(|d| d.midnight_ns()),
            last_ns: None,
        }
    }

    /// `tod` in 1/128 s (< 86400 * 128); `capture_ns` the payload's
    /// capture timestamp if the framing has one.
    pub fn resolve(&mut self, tod: u32, capture_ns: Option<i64>) -> Result<i64, TimeError> {
        let tod_ns = tod as i64 * NS_PER_TOD_LSB;
        let reference = match (capture_ns, self.last_ns, self.date_midnight_ns) {
            (Some(c), _, _) => c,
            (None, Some(l), _) => l,
            (None, None, Some(m)) => m + tod_ns,
            (None, None, None) => return Err(TimeError::NoDay),
        };
        let day0 = reference.div_euclid(NS_PER_DAY) * NS_PER_DAY;
        let mut best = day0 + tod_ns;
        for cand in [day0 - NS_PER_DAY + tod_ns, day0 + NS_PER_DAY + tod_ns] {
            if (cand - reference).abs() < (best - reference).abs() {
                best = cand;
            }
        }
        self.last_ns = Some(best);
        Ok(best)
    }
}

/// Time of day (1/128 s, rounded to nearest) of an absolute time.
pub fn time_of_day_of(time_ns: i64) -> u32 {
    let in_day = time_ns.rem_euclid(NS_PER_DAY);
    let lsb = (in_day + NS_PER_TOD_LSB / 2) / NS_PER_TOD_LSB;
    (lsb % (86_400 * 128)) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn date(s: &str) -> UtcDate {
        s.parse().unwrap()
    }

    #[test]
    fn dates() {
        assert_eq!(date("1970-01-01").days_since_epoch(), 0);
        assert_eq!(date("2000-03-01").days_since_epoch(), 11_017);
        assert_eq!(date("2024-02-29").days_since_epoch(), 19_782);
        assert_eq!(
            date("2026-12-13").midnight_ns(),
            1_797_120_000 * 1_000_000_000
        );
        for bad in [
            "2023-02-29",
            "2024-13-01",
            "2024-1-01",
            "24-01-01",
            "2024-01-00",
            "abcd-01-01",
            "1969-12-31",
        ] {
            assert!(bad.parse::<UtcDate>().is_err(), "{bad}");
        }
    }

    #[test]
    fn from_date_with_roll_over() {
        let m = date("2024-05-01").midnight_ns();
        let mut r = TimeResolver::new(Some(date("2024-05-01")));
        let tod = |s: f64| (s * 128.0) as u32;
        assert_eq!(
            r.resolve(tod(86_390.0), None).unwrap(),
            m + 86_390 * 1_000_000_000
        );
        // Past midnight: next day.
        assert_eq!(
            r.resolve(tod(2.0), None).unwrap(),
            m + NS_PER_DAY + 2_000_000_000
        );
        // A late record from before midnight stays on the first day.
        assert_eq!(
            r.resolve(tod(86_399.5), None).unwrap(),
            m + 86_399_500_000_000
        );
        assert_eq!(
            r.resolve(tod(3.0), None).unwrap(),
            m + NS_PER_DAY + 3_000_000_000
        );
        assert_eq!(
            TimeResolver::new(None).resolve(0, None),
            Err(TimeError::NoDay)
        );
    }

    #[test]
    fn from_capture_times() {
        let m = date("2024-05-01").midnight_ns();
        let mut r = TimeResolver::new(None);
        // Captured just after midnight, stamped just before by the sensor.
        let t = r
            .resolve(86_399 * 128 + 64, Some(m + NS_PER_DAY + 300_000_000))
            .unwrap();
        assert_eq!(t, m + 86_399_500_000_000);
        // Captured just before midnight, sensor clock already past it.
        let t = r.resolve(64, Some(m + NS_PER_DAY - 200_000_000)).unwrap();
        assert_eq!(t, m + NS_PER_DAY + 500_000_000);
    }

    #[test]
    fn tod_round_trip() {
        let m = date("2024-05-01").midnight_ns();
        for s in [0i64, 1, 3_906_249, 3_906_250, 86_399_999_999_999] {
            let tod = time_of_day_of(m + s);
            let mut r = TimeResolver::new(None);
            let back = r.resolve(tod, Some(m + s)).unwrap();
            assert!((back - (m + s)).abs() <= NS_PER_TOD_LSB / 2, "{s}");
        }
    }
}
