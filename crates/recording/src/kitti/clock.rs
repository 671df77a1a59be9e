//! Frame clocks of KITTI folders: `timestamps.txt` files of raw drives (UTC date-times, converted
//! to integer nanoseconds without going through floats) and `times.txt` of odometry sequences
//! (seconds from the sequence start).

use std::path::{Path, PathBuf};

use roadtruth_types::Stamp;

use super::calib::clip;
use super::{bad_line, read_text};
use crate::error::Result;

/// The 10 Hz frame period KITTI records at, used when a folder has no timestamps at all.
const FALLBACK_PERIOD_NS: i64 = 100_000_000;
/// Years accepted in a timestamp: KITTI's, with room, and well inside the `i64` nanosecond range.
const YEARS: std::ops::RangeInclusive<i64> = 1900..=2200;

/// Where the stamp of frame *i* comes from.
#[derive(Debug, Clone)]
pub(crate) enum Clock {
    /// Line *i* of a timestamp file.
    File { path: PathBuf, stamps: Vec<Stamp> },
    /// `i × 100 ms` from the epoch: nothing better is known.
    TenHz,
}

impl Clock {
    /// The stamp of the frame with file index `index` (`frame` names it in errors).
    pub(crate) fn stamp(&self, index: u64, frame: &Path) -> Result<Stamp> {
        match self {
            Self::File { path, stamps } => usize::try_from(index)
                .ok()
                .and_then(|i| stamps.get(i))
                .copied()
                .ok_or_else(|| {
                    bad_line(
                        path,
                        stamps.len(),
                        format!(
                            "the file ends after {} timestamps, but {} needs line {}",
                            stamps.len(),
                            frame.display(),
                            index.saturating_add(1)
                        ),
                    )
                }),
            Self::TenHz => Ok(Stamp(
                i64::try_from(index)
                    .unwrap_or(i64::MAX)
                    .saturating_mul(FALLBACK_PERIOD_NS),
            )),
        }
    }

    /// The timestamp file, if the clock has one.
    pub(crate) fn path(&self) -> Option<&Path> {
        match self {
            Self::File { path, .. } => Some(path),
            Self::TenHz => None,
        }
    }
}

/// Reads a raw drive's `timestamps.txt` (one `YYYY-MM-DD HH:MM:SS.fffffffff` UTC line a frame).
pub(crate) fn read_utc_timestamps(path: &Path) -> Result<Clock> {
    read_lines(
        path,
        parse_utc_ns,
        "a `YYYY-MM-DD HH:MM:SS.fffffffff` timestamp",
    )
}

/// Reads an odometry `times.txt` (seconds since the sequence start, decimal or `1.036896e-01`).
pub(crate) fn read_relative_times(path: &Path) -> Result<Clock> {
    read_lines(path, parse_seconds_ns, "a time in seconds")
}

/// The clock halfway between two clocks of the same frames (velodyne scan start and end).
pub(crate) fn midpoint(start: &Clock, end: &Clock) -> Option<Clock> {
    let (
        Clock::File {
            path,
            stamps: starts,
        },
        Clock::File { stamps: ends, .. },
    ) = (start, end)
    else {
        return None;
    };
    let stamps = starts
        .iter()
        .zip(ends)
        .map(|(s, e)| Stamp(s.0 + (e.0 - s.0) / 2))
        .collect();
    Some(Clock::File {
        path: path.clone(),
        stamps,
    })
}

fn read_lines(path: &Path, parse: fn(&str) -> Option<i64>, expected: &str) -> Result<Clock> {
    let text = read_text(path)?;
    let lines: Vec<&str> = text.lines().collect();
    let used = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    let mut stamps = Vec::with_capacity(used);
    for (i, line) in lines.iter().take(used).enumerate() {
        let Some(ns) = parse(line.trim()) else {
            return Err(bad_line(
                path,
                i + 1,
                format!("expected {expected}, found {:?}", clip(line)),
            ));
        };
        stamps.push(Stamp(ns));
    }
    Ok(Clock::File {
        path: path.to_owned(),
        stamps,
    })
}

/// `2011-09-26 14:19:35.668269525` (UTC, 0–9 fraction digits, `T` also accepted between date
/// and time) → nanoseconds since the epoch, in integers only.
pub(crate) fn parse_utc_ns(s: &str) -> Option<i64> {
    let (date, time) = s.split_once([' ', 'T'])?;
    let mut d = date.split('-');
    let year = fixed_digits(d.next()?, 4)?;
    let month = fixed_digits(d.next()?, 2)?;
    let day = fixed_digits(d.next()?, 2)?;
    if d.next().is_some() || !YEARS.contains(&year) || !(1..=12).contains(&month) {
        return None;
    }
    if day < 1 || day > days_in_month(year, month) {
        return None;
    }
    let (hms, fraction) = match time.split_once('.') {
        Some((hms, f)) => (hms, f),
        None => (time, ""),
    };
    let mut t = hms.split(':');
    let hour = fixed_digits(t.next()?, 2)?;
    let minute = fixed_digits(t.next()?, 2)?;
    let second = fixed_digits(t.next()?, 2)?;
    if t.next().is_some() || hour > 23 || minute > 59 || second > 59 {
        return None;
    }
    if fraction.len() > 9 || !fraction.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let nanos = fraction
        .bytes()
        .chain(std::iter::repeat(b'0'))
        .take(9)
        .fold(0_i64, |n, b| n * 10 + i64::from(b - b'0'));
    let seconds = days_from_civil(year, month, day) * 86_400 + hour * 3_600 + minute * 60 + second;
    seconds.checked_mul(1_000_000_000)?.checked_add(nanos)
}

/// Exactly `n` ASCII digits as a number.
fn fixed_digits(s: &str, n: usize) -> Option<i64> {
    if s.len() != n || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

fn is_leap(year: i64) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

fn days_in_month(year: i64, month: i64) -> i64 {
    match month {
        2 if is_leap(year) => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12; // March = 0
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Decimal seconds (`12.5`, `1.036896e-01`, `-0.1`) → nanoseconds, exactly, rounding half away
/// from zero below a nanosecond.
pub(crate) fn parse_seconds_ns(s: &str) -> Option<i64> {
    let (negative, s) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s.strip_prefix('+').unwrap_or(s)),
    };
    let (mantissa, exponent) = match s.find(['e', 'E']) {
        Some(i) => (&s[..i], s[i + 1..].parse::<i32>().ok()?),
        None => (s, 0),
    };
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    if int.is_empty() && frac.is_empty() {
        return None;
    }
    let mut digits: u128 = 0;
    let mut significant = 0;
    for b in int.bytes().chain(frac.bytes()) {
        if !b.is_ascii_digit() {
            return None;
        }
        if digits > 0 || b != b'0' {
            significant += 1;
        }
        if significant > 30 {
            return None;
        }
        digits = digits * 10 + u128::from(b - b'0');
    }
    // value = digits × 10^(exponent − frac digits) s = digits × 10^(that + 9) ns
    let scale = i64::from(exponent) - i64::try_from(frac.len()).ok()? + 9;
    let ns: u128 = if scale >= 0 {
        let factor = 10u128.checked_pow(u32::try_from(scale).ok()?)?;
        digits.checked_mul(factor)?
    } else {
        let divisor = 10u128.checked_pow(u32::try_from(-scale).ok()?);
        match divisor {
            Some(d) => (digits + d / 2) / d,
            None => 0,
        }
    };
    let ns = i64::try_from(ns).ok()?;
    Some(if negative { -ns } else { ns })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drive_0052_first_timestamp_is_exact() {
        assert_eq!(
            parse_utc_ns("2011-09-26 14:19:35.668269525"),
            Some(1_317_046_775_668_269_525)
        );
    }

    #[test]
    fn dates_convert_like_the_calendar() {
        assert_eq!(parse_utc_ns("1970-01-01 00:00:00"), Some(0));
        assert_eq!(
            parse_utc_ns("2000-02-29 00:00:00.5"),
            Some(951_782_400_500_000_000)
        );
        assert_eq!(parse_utc_ns("1969-12-31T23:59:59.9"), Some(-100_000_000));
        assert_eq!(
            parse_utc_ns("2100-03-01 00:00:00"),
            Some(4_107_542_400_000_000_000)
        );
    }

    #[test]
    fn malformed_timestamps_are_rejected() {
        for bad in [
            "",
            "2011-09-26",
            "2011-02-29 00:00:00",
            "2011-13-01 00:00:00",
            "2011-09-26 24:00:00",
            "2011-09-26 14:19:35.1234567890",
            "2011-09-26 14:19:35.66a",
            "11-09-26 14:19:35",
            "2011-09-26 14:19:35 extra",
            "3000-01-01 00:00:00",
        ] {
            assert_eq!(parse_utc_ns(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn seconds_parse_exactly() {
        assert_eq!(parse_seconds_ns("0.000000e+00"), Some(0));
        assert_eq!(parse_seconds_ns("1.036896e-01"), Some(103_689_600));
        assert_eq!(parse_seconds_ns("12.5"), Some(12_500_000_000));
        assert_eq!(parse_seconds_ns("4.5402e+02"), Some(454_020_000_000));
        assert_eq!(parse_seconds_ns("0.0000000015"), Some(2));
        assert_eq!(parse_seconds_ns("-0.1"), Some(-100_000_000));
        assert_eq!(parse_seconds_ns("1e-30"), Some(0));
        for bad in ["", ".", "abc", "1.2.3", "1e", "1e99", "--1"] {
            assert_eq!(parse_seconds_ns(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_garbage_line_names_its_number() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("timestamps.txt");
        std::fs::write(&path, "2011-09-26 14:19:35.668269525\nnot a time\n\n").expect("write");
        let err = read_utc_timestamps(&path).expect_err("garbage");
        let msg = err.to_string();
        assert!(
            msg.contains("line 2") && msg.contains("not a time"),
            "{msg}"
        );
    }

    proptest::proptest! {
        #[test]
        fn any_valid_date_time_converts_like_counting_days(
            year in 1970i64..=2200, month in 1i64..=12, day in 1i64..=31,
            hour in 0i64..24, minute in 0i64..60, second in 0i64..60, nanos in 0i64..1_000_000_000,
        ) {
            let day = day.min(days_in_month(year, month));
            let mut days = (1970..year).map(|y| if is_leap(y) { 366 } else { 365 }).sum::<i64>();
            days += (1..month).map(|m| days_in_month(year, m)).sum::<i64>() + day - 1;
            let expected = ((days * 24 + hour) * 60 + minute) * 60 + second;
            let text = format!("{year:04}-{month:02}-{day:02} {hour:02}:{minute:02}:{second:02}.{nanos:09}");
            proptest::prop_assert_eq!(parse_utc_ns(&text), Some(expected * 1_000_000_000 + nanos));
        }

        #[test]
        fn arbitrary_text_never_panics(s in "\\PC{0,40}") {
            let _ = parse_utc_ns(&s);
            let _ = parse_seconds_ns(&s);
        }
    }

    #[test]
    fn trailing_blank_lines_are_not_frames() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("times.txt");
        std::fs::write(&path, "0.0\n0.1\n\n\n").expect("write");
        let Clock::File { stamps, .. } = read_relative_times(&path).expect("reads") else {
            panic!("a file clock");
        };
        assert_eq!(stamps, vec![Stamp(0), Stamp(100_000_000)]);
    }
}
