//! The vehicle's trajectory from odometry, interpolated in SE(3) (slerp + lerp), and the static
//! transforms between the sensors (SPEC §4 steps 2 and 5).

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use roadtruth_types::{Stamp, StampedTransform};

/// Where the poses came from (a frame's quality field `pose_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// nav_msgs/Odometry messages.
    Odometry,
    /// Dynamic `/tf` transforms of the odometry frame to the vehicle.
    Tf,
    /// No motion information: every frame is scored from its own scan.
    None,
}

impl PoseSource {
    /// The name written into results.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Odometry => "odometry",
            Self::Tf => "tf",
            Self::None => "none",
        }
    }
}

/// Interpolates between two poses: lerp of the translation, slerp of the rotation.
#[must_use]
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    // `slerp` is undefined for antipodal quaternions; those never occur between two odometry
    // samples a few milliseconds apart, but `try_slerp` keeps it total.
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, 1e-9)
        .unwrap_or(if s < 0.5 { a.rotation } else { b.rotation });
    Isometry3::from_parts(Translation3::from(t), r)
}

/// Time-ordered poses of the vehicle (`odom_from_base`), bounded by [`PoseTrack::prune_before`].
#[derive(Debug, Clone, Default)]
pub struct PoseTrack {
    samples: VecDeque<(Stamp, Isometry3<f64>)>,
}

impl PoseTrack {
    /// An empty track.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a sample. Samples out of order (older than the last) are dropped: the stream is
    /// time-ordered, so they are duplicates or clock glitches.
    pub fn push(&mut self, stamp: Stamp, odom_from_base: Isometry3<f64>) -> bool {
        if self.samples.back().is_some_and(|(s, _)| *s >= stamp) {
            return false;
        }
        self.samples.push_back((stamp, odom_from_base));
        true
    }

    /// Number of samples held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when no sample is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Stamp of the newest sample.
    #[must_use]
    pub fn last_stamp(&self) -> Option<Stamp> {
        self.samples.back().map(|(s, _)| *s)
    }

    /// Stamp of the oldest sample.
    #[must_use]
    pub fn first_stamp(&self) -> Option<Stamp> {
        self.samples.front().map(|(s, _)| *s)
    }

    /// The pose at `t`, interpolated between the samples around it when they are at most
    /// `max_gap_s` apart; `None` outside the track or across a larger gap.
    #[must_use]
    pub fn at(&self, t: Stamp, max_gap_s: f64) -> Option<Isometry3<f64>> {
        let i = self.samples.partition_point(|(s, _)| *s <= t);
        if i == 0 {
            return None;
        }
        let (sa, a) = &self.samples[i - 1];
        if *sa == t {
            return Some(*a);
        }
        let (sb, b) = self.samples.get(i)?;
        let span = sb.seconds_since(*sa);
        if span > max_gap_s {
            return None;
        }
        Some(interpolate(a, b, t.seconds_since(*sa) / span))
    }

    /// The largest time between consecutive samples within `[from, to]` (and the samples just
    /// outside it), in seconds; `None` when fewer than two samples cover the span.
    #[must_use]
    pub fn largest_gap_s(&self, from: Stamp, to: Stamp) -> Option<f64> {
        let start = self
            .samples
            .partition_point(|(s, _)| *s <= from)
            .saturating_sub(1);
        let end = (self.samples.partition_point(|(s, _)| *s < to) + 1).min(self.samples.len());
        let window = self.samples.range(start..end);
        let mut prev: Option<Stamp> = None;
        let mut largest: Option<f64> = None;
        for (s, _) in window {
            if let Some(p) = prev {
                let gap = s.seconds_since(p);
                largest = Some(largest.map_or(gap, |l: f64| l.max(gap)));
            }
            prev = Some(*s);
        }
        largest
    }

    /// Samples with stamps in `[from, to]`, in order.
    pub fn between(
        &self,
        from: Stamp,
        to: Stamp,
    ) -> impl Iterator<Item = &(Stamp, Isometry3<f64>)> {
        let start = self.samples.partition_point(|(s, _)| *s < from);
        let end = self.samples.partition_point(|(s, _)| *s <= to);
        self.samples.range(start..end.max(start))
    }

    /// Forgets samples older than `t`, keeping the one just before it for interpolation.
    pub fn prune_before(&mut self, t: Stamp) {
        let keep_from = self
            .samples
            .partition_point(|(s, _)| *s < t)
            .saturating_sub(1);
        self.samples.drain(..keep_from);
    }
}

/// Static transforms (`/tf_static`, and `/tf` edges that never change) as a small tree, so
/// `lidar → base` and `lidar → camera` can be looked up whatever the chain in between.
#[derive(Debug, Clone, Default)]
pub struct StaticTransforms {
    /// (parent, child, parent_from_child)
    edges: Vec<(String, String, Isometry3<f64>)>,
}

impl StaticTransforms {
    /// An empty tree.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds or replaces the edge of one transform.
    pub fn insert(&mut self, t: &StampedTransform) {
        let parent = strip_slash(&t.parent_frame);
        let child = strip_slash(&t.child_frame);
        if let Some(e) = self
            .edges
            .iter_mut()
            .find(|(p, c, _)| p == parent && c == child)
        {
            e.2 = t.parent_from_child;
        } else {
            self.edges
                .push((parent.to_owned(), child.to_owned(), t.parent_from_child));
        }
    }

    /// Every edge as text, sorted (`parent child x y z qx qy qz qw`), for fingerprints.
    #[must_use]
    pub fn describe(&self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .edges
            .iter()
            .map(|(p, c, t)| {
                let (v, q) = (t.translation.vector, t.rotation.coords);
                format!(
                    "{p} {c} {} {} {} {} {} {} {}",
                    v.x, v.y, v.z, q.x, q.y, q.z, q.w
                )
            })
            .collect();
        lines.sort();
        lines
    }

    /// Number of edges.
    #[must_use]
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// True without any edge.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// `target_from_source`: maps points in `source` into `target`; `None` when the frames are
    /// not connected. Identity when the names are equal.
    #[must_use]
    pub fn lookup(&self, target: &str, source: &str) -> Option<Isometry3<f64>> {
        let target = strip_slash(target);
        let source = strip_slash(source);
        // Breadth-first search over the undirected tree; the trees are a handful of edges.
        let mut frontier: Vec<(String, Isometry3<f64>)> =
            vec![(source.to_owned(), Isometry3::identity())];
        let mut seen: Vec<String> = vec![source.to_owned()];
        while let Some((frame, frame_from_source)) = frontier.pop() {
            if frame == target {
                return Some(frame_from_source);
            }
            for (p, c, p_from_c) in &self.edges {
                let (next, next_from_frame) = if *c == frame {
                    (p, *p_from_c)
                } else if *p == frame {
                    (c, p_from_c.inverse())
                } else {
                    continue;
                };
                if seen.iter().any(|s| s == next) {
                    continue;
                }
                seen.push(next.clone());
                frontier.insert(0, (next.clone(), next_from_frame * frame_from_source));
            }
        }
        None
    }
}

fn strip_slash(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

/// Yaw (rotation about z) of a rotation, radians.
#[must_use]
pub fn yaw(r: &UnitQuaternion<f64>) -> f64 {
    r.euler_angles().2
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn pose(x: f64, yaw_rad: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(x, 0.0, 0.0), Vector3::new(0.0, 0.0, yaw_rad))
    }

    #[test]
    fn a_pose_between_two_samples_is_lerped_and_slerped() {
        let mut track = PoseTrack::new();
        track.push(Stamp(0), pose(0.0, 0.0));
        track.push(Stamp(100_000_000), pose(1.0, 0.2));
        let p = track.at(Stamp(25_000_000), 1.0).expect("inside the track");
        assert!((p.translation.x - 0.25).abs() < 1e-12);
        assert!((yaw(&p.rotation) - 0.05).abs() < 1e-12);
        assert!(track.at(Stamp(100_000_001), 1.0).is_none());
        assert!(track.at(Stamp(50_000_000), 0.05).is_none(), "gap too large");
    }

    #[test]
    fn pruning_keeps_the_sample_needed_to_interpolate() {
        let mut track = PoseTrack::new();
        for i in 0..10 {
            track.push(Stamp(i * 10), pose(i as f64, 0.0));
        }
        track.prune_before(Stamp(55));
        assert_eq!(track.first_stamp(), Some(Stamp(50)));
        assert!(track.at(Stamp(55), 1.0).is_some());
        assert_eq!(track.largest_gap_s(Stamp(50), Stamp(90)), Some(10e-9));
    }

    #[test]
    fn a_chain_of_static_transforms_is_looked_up_both_ways() {
        let edge = |p: &str, c: &str, x: f64| StampedTransform {
            stamp: Stamp(0),
            parent_frame: p.into(),
            child_frame: c.into(),
            parent_from_child: Isometry3::translation(x, 0.0, 0.0),
            is_static: true,
        };
        let mut tf = StaticTransforms::new();
        tf.insert(&edge("base_link", "imu_link", 1.0));
        tf.insert(&edge("/imu_link", "velo_link", 2.0));
        tf.insert(&edge("velo_link", "camera", 4.0));
        let base_from_cam = tf.lookup("base_link", "camera").expect("connected");
        assert!((base_from_cam.translation.x - 7.0).abs() < 1e-12);
        let cam_from_base = tf.lookup("camera", "base_link").expect("connected");
        assert!((cam_from_base.translation.x + 7.0).abs() < 1e-12);
        assert!(tf.lookup("camera", "elsewhere").is_none());
        assert_eq!(tf.lookup("x", "x"), Some(Isometry3::identity()));
    }
}
