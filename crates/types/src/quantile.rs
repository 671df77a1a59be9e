//! The one definition of a percentile in roadtruth: `summary.json`, region statistics,
//! comparisons and the dashboard all report medians and 10th percentiles this way.

/// The `q`-quantile (0 ≤ q ≤ 1) of ascending `sorted` values, linear between the neighbours of
/// rank q·(n − 1) — PostgreSQL's `percentile_cont`, NumPy's default (`linear`), Hyndman and
/// Fan's type 7. `None` for no values.
#[must_use]
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let at = q.clamp(0.0, 1.0) * last as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    let (a, b) = (sorted[lo.min(last)], sorted[hi.min(last)]);
    Some(a + (at - lo as f64) * (b - a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::float_cmp, reason = "these quantiles are exact in binary")]
    fn quantiles_interpolate_between_neighbouring_ranks_like_percentile_cont() {
        let v = [10.0, 20.0, 30.0, 40.0];
        // PostgreSQL: percentile_cont(0.5) of {10, 20, 30, 40} is 25, percentile_cont(0.1) 13.
        assert_eq!(quantile(&v, 0.5), Some(25.0));
        assert!((quantile(&v, 0.1).expect("some") - 13.0).abs() < 1e-12);
        assert_eq!(quantile(&v, 0.0), Some(10.0));
        assert_eq!(quantile(&v, 1.0), Some(40.0));
        assert_eq!(quantile(&[7.0], 0.1), Some(7.0));
        assert_eq!(quantile(&[], 0.5), None);
    }
}
