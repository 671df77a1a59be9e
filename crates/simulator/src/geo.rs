//! Where and when the drive happens: ISO-8601 start times, the local east-north-up frame placed
//! on WGS84, and the sun's position (NREL SPA via `solar-positioning`).

use nalgebra::Vector3;
use serde::Serialize;

use crate::error::SimError;

const NS_PER_S: i64 = 1_000_000_000;

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's algorithm).
const fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// (year, month, day) of a day count since 1970-01-01.
const fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

/// Parses `YYYY-MM-DDTHH:MM[:SS[.fff]](Z|±HH:MM)` into nanoseconds since the Unix epoch (UTC).
pub fn parse_iso8601(text: &str) -> Result<i64, SimError> {
    let bad = |why: &str| SimError::BadStart {
        text: text.to_owned(),
        why: why.to_owned(),
    };
    let (date, rest) = text
        .split_once(['T', ' '])
        .ok_or_else(|| bad("expected a date, `T` and a time"))?;
    let num = |s: &str, what: &str| -> Result<i64, SimError> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad(&format!("{what} `{s}` is not a number")));
        }
        s.parse::<i64>().map_err(|_| bad(what))
    };
    let mut parts = date.split('-');
    let (Some(y), Some(mo), Some(d), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(bad("the date must be YYYY-MM-DD"));
    };
    let (y, mo, d) = (num(y, "year")?, num(mo, "month")?, num(d, "day")?);
    let (clock, offset_s) = if let Some(c) = rest.strip_suffix(['Z', 'z']) {
        (c, 0)
    } else if let Some(at) = rest.rfind(['+', '-']) {
        let (c, off) = rest.split_at(at);
        let sign = if off.starts_with('-') { -1 } else { 1 };
        let (oh, om) = off[1..].split_once(':').unwrap_or((&off[1..], "00"));
        let (oh, om) = (num(oh, "offset hours")?, num(om, "offset minutes")?);
        if oh > 23 || om > 59 {
            return Err(bad("the UTC offset is out of range"));
        }
        (c, sign * (oh * 3600 + om * 60))
    } else {
        return Err(bad("the time needs a zone: `Z` or an offset like `+10:00`"));
    };
    let mut hms = clock.split(':');
    let h = num(hms.next().unwrap_or(""), "hour")?;
    let mi = num(hms.next().unwrap_or(""), "minute")?;
    let (s, frac_ns) = match hms.next() {
        None => (0, 0),
        Some(sec) => {
            let (whole, frac) = sec.split_once('.').unwrap_or((sec, ""));
            let mut ns = 0i64;
            let mut scale = 100_000_000i64;
            for b in frac.bytes().take(9) {
                if !b.is_ascii_digit() {
                    return Err(bad("fractional seconds must be digits"));
                }
                ns += i64::from(b - b'0') * scale;
                scale /= 10;
            }
            (num(whole, "second")?, ns)
        }
    };
    if hms.next().is_some() {
        return Err(bad("the time must be HH:MM[:SS]"));
    }
    if !(1..=12).contains(&mo)
        || !(1..=31).contains(&d)
        || h > 23
        || mi > 59
        || s > 60
        || !(1970..=2105).contains(&y)
    {
        return Err(bad("a field is out of range (years 1970–2105)"));
    }
    let days = days_from_civil(y, mo, d);
    if civil_from_days(days) != (y, mo, d) {
        return Err(bad("no such day"));
    }
    let secs = days * 86_400 + h * 3600 + mi * 60 + s - offset_s;
    Ok(secs * NS_PER_S + frac_ns)
}

/// A UTC calendar time: (year, month, day, hour, minute, second with fraction).
#[must_use]
pub fn civil_utc(unix_ns: i64) -> (i32, u32, u32, u32, u32, f64) {
    let secs = unix_ns.div_euclid(NS_PER_S);
    let frac = unix_ns.rem_euclid(NS_PER_S) as f64 * 1e-9;
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    (
        y as i32,
        m as u32,
        d as u32,
        (sod / 3600) as u32,
        (sod / 60 % 60) as u32,
        (sod % 60) as f64 + frac,
    )
}

/// The place of the local frame's origin on WGS84. The local frame is east-north-up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeoOrigin {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub altitude_m: f64,
}

const WGS84_A: f64 = 6_378_137.0;
const WGS84_E2: f64 = 6.694_379_990_14e-3;

impl GeoOrigin {
    /// WGS84 (lat°, lon°, alt m) of a point of the local ENU frame.
    ///
    /// Uses the meridian and prime-vertical radii of curvature at the origin: within 1 km of it
    /// the error is under 1 cm, far below any GNSS noise.
    #[must_use]
    pub fn to_wgs84(&self, enu: &Vector3<f64>) -> (f64, f64, f64) {
        let phi = self.latitude_deg.to_radians();
        let s2 = phi.sin().powi(2);
        let w = (1.0 - WGS84_E2 * s2).sqrt();
        let meridian = WGS84_A * (1.0 - WGS84_E2) / (w * w * w);
        let prime = WGS84_A / w;
        (
            self.latitude_deg + (enu.y / meridian).to_degrees(),
            self.longitude_deg + (enu.x / (prime * phi.cos())).to_degrees(),
            self.altitude_m + enu.z,
        )
    }
}

/// The sun seen from a place at a time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SunPosition {
    /// Degrees clockwise from north.
    pub azimuth_deg: f64,
    /// Degrees above the horizon (refraction included).
    pub elevation_deg: f64,
}

impl SunPosition {
    /// Unit vector towards the sun in the local east-north-up frame.
    #[must_use]
    pub fn direction_enu(&self) -> Vector3<f64> {
        let (a, e) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        Vector3::new(a.sin() * e.cos(), a.cos() * e.cos(), e.sin())
    }
}

/// ΔT = TT − UT1 for the 2020s (about 69 s); its error moves the sun by well under 0.01°.
const DELTA_T_S: f64 = 69.2;

/// Topocentric sun position by NREL's SPA, with standard refraction (1013 hPa, 15 °C).
pub fn sun_position(
    unix_ns: i64,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
) -> Result<SunPosition, SimError> {
    sun_position_with(
        unix_ns,
        latitude_deg,
        longitude_deg,
        altitude_m,
        DELTA_T_S,
        (1013.25, 15.0),
    )
}

fn sun_position_with(
    unix_ns: i64,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
    delta_t_s: f64,
    (pressure_hpa, temperature_c): (f64, f64),
) -> Result<SunPosition, SimError> {
    use solar_positioning::{Location, RefractionCorrection, SolarPositions, time::JulianDate};
    let spa_err = |e: solar_positioning::Error| SimError::Sun(e.to_string());
    let (y, mo, d, h, mi, s) = civil_utc(unix_ns);
    let jd =
        JulianDate::from_utc(y, mo, d, h, mi, s.min(59.999_999), delta_t_s).map_err(spa_err)?;
    let refraction = RefractionCorrection::new(pressure_hpa, temperature_c).map_err(spa_err)?;
    let location = Location {
        latitude: latitude_deg,
        longitude: longitude_deg,
    };
    let p = SolarPositions::new()
        .at_from_julian(jd, location, altitude_m, Some(refraction))
        .map_err(spa_err)?;
    Ok(SunPosition {
        azimuth_deg: p.azimuth(),
        elevation_deg: p.elevation_angle(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso8601_with_an_offset_is_converted_to_utc() {
        let t = parse_iso8601("2026-06-15T14:00:00+10:00").expect("valid");
        assert_eq!(t, parse_iso8601("2026-06-15T04:00:00Z").expect("valid"));
        assert_eq!(t / NS_PER_S, 1_781_496_000);
        assert_eq!(civil_utc(t), (2026, 6, 15, 4, 0, 0.0));
        assert_eq!(
            parse_iso8601("2003-10-17T12:30:30.5-07:00").expect("valid") % NS_PER_S,
            500_000_000
        );
        for (bad, why) in [
            ("2026-02-30T10:00:00Z", "no such day"),
            (
                "2026-06-15T10:00:00",
                "the time needs a zone: `Z` or an offset like `+10:00`",
            ),
            ("tomorrow", "expected a date, `T` and a time"),
        ] {
            let message = parse_iso8601(bad).expect_err(bad).to_string();
            assert!(message.contains(why), "{bad}: {message}");
        }
    }

    /// The worked example of the SPA paper (Reda & Andreas 2004, table A5.1).
    #[test]
    fn sun_position_matches_the_nrel_spa_example() {
        let t = parse_iso8601("2003-10-17T12:30:30-07:00").expect("valid");
        let p = sun_position_with(t, 39.742_476, -105.1786, 1830.14, 67.0, (820.0, 11.0))
            .expect("in range");
        assert!((90.0 - p.elevation_deg - 50.111_62).abs() < 1e-4, "{p:?}");
        assert!((p.azimuth_deg - 194.340_24).abs() < 1e-4, "{p:?}");
    }

    #[test]
    fn the_sydney_winter_sun_stands_low_in_the_north_at_noon() {
        // Local solar noon at 151.187° E is about 11:54 AEST in mid-June.
        let t = parse_iso8601("2026-06-21T11:54:00+10:00").expect("valid");
        let p = sun_position(t, -33.888, 151.187, 40.0).expect("in range");
        // 90° − 33.888° − 23.44° ≈ 32.7°, plus refraction.
        assert!((p.elevation_deg - 32.7).abs() < 0.2, "{p:?}");
        assert!(p.azimuth_deg < 3.0 || p.azimuth_deg > 357.0, "{p:?}");
        assert!(p.direction_enu().y > 0.8);
    }

    #[test]
    fn a_point_100_m_north_east_moves_the_fix_by_the_expected_degrees() {
        let o = GeoOrigin {
            latitude_deg: -33.888,
            longitude_deg: 151.187,
            altitude_m: 40.0,
        };
        let (lat, lon, alt) = o.to_wgs84(&Vector3::new(100.0, 100.0, 2.0));
        // One degree is 110.92 km of latitude and 92.51 km of longitude there.
        assert!(((lat + 33.888) * 110_920.0 - 100.0).abs() < 0.05, "{lat}");
        assert!(((lon - 151.187) * 92_506.0 - 100.0).abs() < 0.05, "{lon}");
        assert!((alt - 42.0).abs() < 1e-12);
    }
}
