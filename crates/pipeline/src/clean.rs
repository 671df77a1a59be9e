//! Cleaning a sweep (SPEC §4 step 3): statistical outlier removal over neighbours along and
//! across rings, then a median filter of range along each ring.

use crate::params::CleanParams;
use crate::sensor::Rings;

/// Marks outliers invalid: a point whose mean distance to its `m + 1` nearest neighbours
/// (chosen among the `m` next along its ring on each side and the nearest-azimuth points of
/// the rings above and below), divided by its range, exceeds μ + n·σ of the sweep's. Taking
/// the nearest few, as PCL's statistical filter does, keeps an outlier from dragging its
/// neighbours out with it. Dividing by range keeps far points,
/// whose neighbours are naturally farther apart, from being flagged for being far.
/// Returns the number of points removed.
pub fn remove_outliers(
    points: &[[f32; 3]],
    rings: &Rings,
    valid: &mut [bool],
    params: &CleanParams,
) -> usize {
    let m = params.neighbours_along.max(1);
    let mut score = vec![f32::NAN; points.len()];
    // Each ring's azimuths and points, contiguous and in azimuth order: the neighbour search
    // below walks them with cursors instead of searching per point.
    let azimuths: Vec<Vec<f32>> = rings
        .rings
        .iter()
        .map(|r| r.iter().map(|&i| rings.azimuth[i as usize]).collect())
        .collect();
    let positions: Vec<Vec<[f32; 3]>> = rings
        .rings
        .iter()
        .map(|r| r.iter().map(|&i| points[i as usize]).collect())
        .collect();
    // Squared distances, as keys in the order of `f32::total_cmp` (see `order_key`): their
    // order is that of the distances, so only the nearest few are square-rooted.
    let mut candidates: Vec<u32> = vec![0; 2 * m + 2];
    // Per ring, `along[d - 1][j]`: the key of point j and the point d further round the ring.
    // Each pair is measured once, for both its ends.
    let mut along: Vec<Vec<u32>> = vec![Vec::new(); m];
    for (k, ring) in rings.rings.iter().enumerate() {
        let n = ring.len();
        if n < 2 * m + 1 {
            continue;
        }
        let pts = &positions[k];
        for (d, keys) in (1..=m).zip(&mut along) {
            keys.clear();
            keys.extend(
                pts.iter()
                    .zip(pts[d..].iter().chain(&pts[..d]))
                    .map(|(&a, &b)| order_key(dist2(a, b))),
            );
        }
        let neighbours: Vec<usize> = [k.checked_sub(1), Some(k + 1)]
            .into_iter()
            .flatten()
            .filter(|&o| o < rings.rings.len() && !rings.rings[o].is_empty())
            .collect();
        let mut cursors = vec![0usize; neighbours.len()];
        for (j, &i) in ring.iter().enumerate() {
            let p = pts[j];
            let range = norm(p);
            if range <= 1e-3 {
                continue;
            }
            // Written by index into a buffer of the largest count: no length kept per push.
            let mut count = 0;
            for (d, keys) in (1..=m).zip(&along) {
                // j ± d around the ring (d < n, so one wrap at most).
                let behind = if j >= d { j - d } else { j + n - d };
                candidates[count] = keys[j];
                candidates[count + 1] = keys[behind];
                count += 2;
            }
            let a = azimuths[k][j];
            for (slot, &o) in neighbours.iter().enumerate() {
                let az = &azimuths[o];
                let c = &mut cursors[slot];
                while *c < az.len() && az[*c] < a {
                    *c += 1;
                }
                // The nearest in azimuth is just before or at the cursor (the ring is a loop).
                let after = if *c == az.len() { 0 } else { *c };
                let before = if *c == 0 { az.len() - 1 } else { *c - 1 };
                let gap = |q: usize| crate::sensor::wrap_pi(az[q] - a).abs();
                let q = if gap(before) < gap(after) {
                    before
                } else {
                    after
                };
                candidates[count] = order_key(dist2(p, positions[o][q]));
                count += 1;
            }
            let candidates = &mut candidates[..count];
            let take = (m + 1).min(count);
            // Summed nearest first.
            let nearest: f32 = if m == 2 {
                // The default: at most six candidates, through a branch-free network (padded
                // with the largest key, which is never among the `take` nearest).
                let mut six = [u32::MAX; 6];
                six[..count].copy_from_slice(candidates);
                sort_by_network(&mut six, &NETWORK_6);
                six[..take].iter().map(|&k| from_order_key(k).sqrt()).sum()
            } else {
                // A handful of values: insertion sort beats the general sorts here.
                insertion_sort(candidates);
                candidates[..take]
                    .iter()
                    .map(|&k| from_order_key(k).sqrt())
                    .sum()
            };
            score[i as usize] = nearest / take as f32 / range;
        }
    }
    let finite: Vec<f64> = score
        .iter()
        .filter(|s| s.is_finite())
        .map(|&s| f64::from(s))
        .collect();
    if finite.len() < 3 {
        return 0;
    }
    let mean = finite.iter().sum::<f64>() / finite.len() as f64;
    let var = finite.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / finite.len() as f64;
    let limit = mean + params.n_sigma * var.sqrt();
    let mut removed = 0;
    for (i, s) in score.iter().enumerate() {
        if s.is_finite() && f64::from(*s) > limit && valid[i] {
            valid[i] = false;
            removed += 1;
        }
    }
    removed
}

/// Replaces each valid point's range by the median range of the `window` valid points around
/// it on its ring, keeping its direction.
pub fn median_filter(points: &mut [[f32; 3]], rings: &Rings, valid: &[bool], window: usize) {
    let half = window / 2;
    let mut ranges: Vec<f32> = Vec::new();
    let mut members: Vec<u32> = Vec::new();
    let mut scratch: Vec<u32> = Vec::with_capacity(window);
    for ring in &rings.rings {
        members.clear();
        members.extend(ring.iter().copied().filter(|&i| valid[i as usize]));
        let n = members.len();
        if n < window {
            continue;
        }
        // The ranges with the ring's ends copied around it ([last half, ring, first half]), so
        // every window is a plain slice.
        ranges.clear();
        ranges.extend(
            members[n - half..]
                .iter()
                .map(|&i| norm(points[i as usize])),
        );
        ranges.extend(members.iter().map(|&i| norm(points[i as usize])));
        ranges.extend_from_within(half..2 * half);
        for j in 0..n {
            let median = if let Ok(five) = <&[f32; 5]>::try_from(&ranges[j..j + window]) {
                // The default window: a branch-free network.
                let mut keys = five.map(order_key);
                sort_by_network(&mut keys, &NETWORK_5);
                from_order_key(keys[2])
            } else {
                scratch.clear();
                scratch.extend(ranges[j..j + window].iter().map(|&r| order_key(r)));
                insertion_sort(&mut scratch);
                from_order_key(scratch[half])
            };
            let r = ranges[j + half];
            if r > 1e-3 {
                let p = &mut points[members[j] as usize];
                let s = median / r;
                *p = [p[0] * s, p[1] * s, p[2] * s];
            }
        }
    }
}

fn norm(p: [f32; 3]) -> f32 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

fn insertion_sort<T: Copy + Ord>(v: &mut [T]) {
    for i in 1..v.len() {
        let x = v[i];
        let mut j = i;
        while j > 0 && v[j - 1] > x {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = x;
    }
}

/// A 9-comparator sorting network for five keys.
const NETWORK_5: [(usize, usize); 9] = [
    (0, 1),
    (3, 4),
    (2, 4),
    (2, 3),
    (0, 3),
    (0, 2),
    (1, 4),
    (1, 3),
    (1, 2),
];

/// A 12-comparator sorting network for six keys.
const NETWORK_6: [(usize, usize); 12] = [
    (0, 5),
    (1, 3),
    (2, 4),
    (1, 2),
    (3, 4),
    (0, 3),
    (2, 5),
    (0, 1),
    (2, 3),
    (4, 5),
    (1, 2),
    (3, 4),
];

/// Sorts `N` keys through a sorting network: min/max pairs, no data-dependent branch (the
/// insertion sort's compares are coin tosses for the branch predictor).
fn sort_by_network<const N: usize>(v: &mut [u32; N], network: &[(usize, usize)]) {
    for &(a, b) in network {
        let (lo, hi) = (v[a].min(v[b]), v[a].max(v[b]));
        v[a] = lo;
        v[b] = hi;
    }
}

/// A `u32` whose order is `f32::total_cmp`'s: the sign bit set on non-negative values, every
/// bit flipped on negative ones. Integer compares are cheaper than `total_cmp`'s each time.
fn order_key(x: f32) -> u32 {
    let bits = x.to_bits();
    if bits >> 31 == 0 {
        bits | 0x8000_0000
    } else {
        !bits
    }
}

/// The inverse of [`order_key`].
fn from_order_key(k: u32) -> f32 {
    f32::from_bits(if k >> 31 == 1 { k & 0x7FFF_FFFF } else { !k })
}

fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every 0/1 input (the 0-1 principle makes that a proof for a network), then values
    /// with many ties.
    fn check_network<const N: usize>(network: &[(usize, usize)]) {
        for bits in 0u32..1 << N {
            let mut v: [u32; N] = std::array::from_fn(|i| (bits >> i) & 1);
            let mut want = v;
            want.sort_unstable();
            sort_by_network(&mut v, network);
            assert_eq!(v, want, "{N} keys, 0/1 input {bits:b}");
        }
        let mut x = 0x9E37_79B9u32;
        for _ in 0..1000 {
            let mut v: [u32; N] = std::array::from_fn(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x % 7 * 0x1000_0000 + x % 3
            });
            let mut want = v;
            want.sort_unstable();
            sort_by_network(&mut v, network);
            assert_eq!(v, want);
        }
    }

    #[test]
    fn the_five_and_six_key_networks_sort_like_a_sort() {
        check_network::<5>(&NETWORK_5);
        check_network::<6>(&NETWORK_6);
    }

    #[test]
    fn order_keys_sort_as_total_cmp_and_round_trip() {
        let values = [
            f32::NEG_INFINITY,
            -3.5,
            -0.0,
            0.0,
            1e-30,
            2.0,
            f32::INFINITY,
            f32::NAN,
        ];
        for a in values {
            assert_eq!(from_order_key(order_key(a)).to_bits(), a.to_bits());
            for b in values {
                assert_eq!(
                    order_key(a).cmp(&order_key(b)),
                    a.total_cmp(&b),
                    "{a} vs {b}"
                );
            }
        }
    }

    /// Two rings of a flat ground circle, sorted by azimuth.
    fn ground(n: usize) -> (Vec<[f32; 3]>, Rings) {
        let mut points = Vec::new();
        let mut rings = Rings::default();
        for (k, r) in [5.0f32, 6.0].into_iter().enumerate() {
            let mut ring = Vec::new();
            for j in 0..n {
                let a = -std::f32::consts::PI + std::f32::consts::TAU * j as f32 / n as f32;
                ring.push(points.len() as u32);
                // ±1.5 cm of deterministic "noise" so the sweep's σ is not zero.
                let e = 1.0 + 0.003 * ((j * 7919 % 13) as f32 - 6.0) / 6.0;
                points.push([r * e * a.cos(), r * e * a.sin(), -1.8 * e]);
                rings.azimuth.push(a);
            }
            rings.rings.push(ring);
            rings.elevation_deg.push(-20.0 + k as f64);
        }
        (points, rings)
    }

    #[test]
    fn a_point_floating_in_front_of_the_ring_is_removed_and_only_it() {
        let (mut points, rings) = ground(720);
        points[100] = [points[100][0] * 0.5, points[100][1] * 0.5, -0.4];
        let mut valid = vec![true; points.len()];
        let removed = remove_outliers(&points, &rings, &mut valid, &CleanParams::default());
        assert_eq!(removed, 1);
        assert!(!valid[100]);
    }

    #[test]
    fn the_median_filter_pulls_a_range_spike_back_onto_the_ring() {
        let (mut points, rings) = ground(720);
        points[10] = [
            points[10][0] * 0.9,
            points[10][1] * 0.9,
            points[10][2] * 0.9,
        ];
        let valid = vec![true; points.len()];
        let neighbours: Vec<f32> = (8..13)
            .filter(|&i| i != 10)
            .map(|i| norm(points[i]))
            .collect();
        median_filter(&mut points, &rings, &valid, 5);
        let r = norm(points[10]);
        assert!(
            neighbours.iter().any(|&n| (n - r).abs() < 1e-5),
            "{r} not one of {neighbours:?}"
        );
    }
}
