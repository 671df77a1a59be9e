use serde::{Deserialize, Serialize};

/// A point in time: nanoseconds since the Unix epoch (UTC), as ROS and MCAP store it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Stamp(pub i64);

impl Stamp {
    /// From nanoseconds since the epoch.
    #[must_use]
    pub const fn from_ns(ns: i64) -> Self {
        Self(ns)
    }

    /// From a ROS `(sec, nsec)` pair; saturates instead of overflowing on absurd values.
    #[must_use]
    pub fn from_sec_nsec(sec: i64, nsec: u32) -> Self {
        Self(
            sec.saturating_mul(1_000_000_000)
                .saturating_add(i64::from(nsec)),
        )
    }

    /// Nanoseconds since the epoch.
    #[must_use]
    pub const fn ns(self) -> i64 {
        self.0
    }

    /// Seconds since the epoch, as a float (loses sub-microsecond precision on modern dates).
    #[must_use]
    pub fn seconds_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Signed difference `self − earlier` in seconds.
    #[must_use]
    pub fn seconds_since(self, earlier: Stamp) -> f64 {
        (self.0 - earlier.0) as f64 * 1e-9
    }
}

impl std::fmt::Display for Stamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sec = self.0.div_euclid(1_000_000_000);
        let nsec = self.0.rem_euclid(1_000_000_000);
        write!(f, "{sec}.{nsec:09}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sec_nsec_round_trips_through_display() {
        let s = Stamp::from_sec_nsec(1_317_046_775, 668_269_525);
        assert_eq!(s.ns(), 1_317_046_775_668_269_525);
        assert_eq!(s.to_string(), "1317046775.668269525");
    }

    #[test]
    fn absurd_seconds_saturate() {
        assert_eq!(Stamp::from_sec_nsec(i64::MAX, 5).ns(), i64::MAX);
    }
}
