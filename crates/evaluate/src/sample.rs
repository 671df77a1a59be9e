//! Frame sampling: which frames of a drive an evaluation looks at (`Params::sample`). A fleet
//! records hours a day; scoring every 10 Hz frame of a vehicle waiting at a light says nothing
//! new. By distance, frames are uniform points on the map and a stop gives one frame.
//!
//! The decision is taken on each frame's truth as it comes out of the engine, in stream
//! order, before anything is decoded or sent to the model; a frame sampled out is not a row.

use nalgebra::Vector3;
use roadtruth_pipeline::FrameTruth;
use roadtruth_pipeline::params::SampleParams;
use serde::Serialize;

/// Mean Earth radius (m), for distances between nearby geolocated points.
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// What the sampling did, for the summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SamplingSummary {
    /// The rule: `every`, `every_m`, `every_s`, or `all` when every frame was kept.
    pub rule: &'static str,
    /// The rule's value (frames, metres or seconds; 1 for `all`).
    pub value: f64,
    /// Frames that came out of the pipeline.
    pub frames_seen: u64,
    /// Frames evaluated (the rows).
    pub frames_kept: u64,
    /// Of the kept frames, those kept because the vehicle came to a stop (`every_m`).
    pub frames_kept_at_stops: u64,
    /// Frames sampled out by `every_m` because neither odometry nor a position placed them.
    pub frames_without_place: u64,
    /// Distance travelled over the frames seen (m; `every_m` only), from the odometry when the
    /// recording has it, else from the geolocated track.
    pub distance_m: Option<f64>,
}

/// Decides, frame by frame in stream order, which frames are evaluated.
#[derive(Debug, Clone)]
pub struct Sampler {
    params: SampleParams,
    summary: SamplingSummary,
    /// First frame's time (s), for `every_s`.
    first_s: Option<f64>,
    /// The last grid cell (of `every_m` or `every_s`) a kept frame fell in.
    cell: i64,
    /// The previous placed frame: point (m, in its own frame: odometry or local tangent
    /// plane), time (s), and whether the point came from odometry.
    last: Option<(Vector3<f64>, f64, bool)>,
    /// Origin (lat, lon in degrees) of the tangent plane for geolocated points.
    origin: Option<(f64, f64)>,
    travelled_m: f64,
    stopped: bool,
}

impl Sampler {
    /// A sampler for `params` (validated: at most one rule on).
    #[must_use]
    pub fn new(params: &SampleParams) -> Self {
        let (rule, value) = if params.every_m > 0.0 {
            ("every_m", params.every_m)
        } else if params.every_s > 0.0 {
            ("every_s", params.every_s)
        } else if params.every > 1 {
            ("every", params.every as f64)
        } else {
            ("all", 1.0)
        };
        Self {
            params: params.clone(),
            summary: SamplingSummary {
                rule,
                value,
                distance_m: (rule == "every_m").then_some(0.0),
                ..SamplingSummary::default()
            },
            first_s: None,
            cell: -1,
            last: None,
            origin: None,
            travelled_m: 0.0,
            stopped: false,
        }
    }

    /// Whether the frame is evaluated; frames must come in stream order.
    pub fn keep(&mut self, truth: &FrameTruth) -> bool {
        self.summary.frames_seen += 1;
        let t_s = truth.stamp.ns() as f64 * 1e-9;
        let kept = match self.summary.rule {
            "every_m" => {
                let point = self.point(truth);
                self.by_distance(t_s, point)
            }
            "every_s" => {
                let first = *self.first_s.get_or_insert(t_s);
                self.next_cell((t_s - first) / self.params.every_s)
            }
            "every" => truth.index.is_multiple_of(self.params.every),
            _ => true,
        };
        if kept {
            self.summary.frames_kept += 1;
        }
        kept
    }

    /// What the sampling did so far.
    #[must_use]
    pub fn summary(&self) -> SamplingSummary {
        let mut s = self.summary.clone();
        if s.distance_m.is_some() {
            s.distance_m = Some(self.travelled_m);
        }
        s
    }

    /// True (once per cell) when `position` (in cells) reached a cell no kept frame is in.
    fn next_cell(&mut self, position: f64) -> bool {
        let cell = position.floor() as i64;
        if cell > self.cell {
            self.cell = cell;
            true
        } else {
            false
        }
    }

    /// `every_m`: a frame each time the distance travelled enters a new cell of `every_m`
    /// metres, and the first frame of each stop.
    fn by_distance(&mut self, t_s: f64, point: Option<(Vector3<f64>, bool)>) -> bool {
        let Some((p, from_odometry)) = point else {
            self.summary.frames_without_place += 1;
            return false;
        };
        let previous = self.last.replace((p, t_s, from_odometry));
        let Some((last_p, last_t, last_from_odometry)) = previous else {
            // The first placed frame stands for where the drive starts, moving or not.
            self.stopped = true;
            self.cell = 0;
            return true;
        };
        if last_from_odometry != from_odometry {
            // The two points are in different frames: no step measured across the switch.
            return self.next_cell(self.travelled_m / self.params.every_m);
        }
        let step = (p - last_p).norm();
        let dt = t_s - last_t;
        self.travelled_m += step;
        let stopped = dt > 0.0 && step / dt < self.params.stopped_below_m_s;
        let was_stopped = std::mem::replace(&mut self.stopped, stopped);
        if self.next_cell(self.travelled_m / self.params.every_m) {
            return true;
        }
        if stopped && !was_stopped {
            self.summary.frames_kept_at_stops += 1;
            return true;
        }
        false
    }

    /// Where the vehicle was: the odometry pose, else the geolocated position on a tangent
    /// plane at the first one; with whether it came from odometry.
    fn point(&mut self, truth: &FrameTruth) -> Option<(Vector3<f64>, bool)> {
        if let Some(pose) = truth.odom_from_base {
            return Some((pose.translation.vector, true));
        }
        let (lat, lon, _) = truth.location.position()?;
        let (lat0, lon0) = *self.origin.get_or_insert((lat, lon));
        let north = (lat - lat0).to_radians() * EARTH_RADIUS_M;
        let east = (lon - lon0).to_radians() * EARTH_RADIUS_M * lat0.to_radians().cos();
        Some((Vector3::new(east, north, 0.0), false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use roadtruth_pipeline::geolocate::{GeolocateParams, Geolocator};
    use roadtruth_types::Stamp;

    fn frame(index: u64, t_s: f64, x_m: Option<f64>) -> FrameTruth {
        let stamp = Stamp((t_s * 1e9).round() as i64);
        FrameTruth {
            index,
            stamp,
            truth: None,
            quality: roadtruth_pipeline::frame::Quality::default(),
            unscored: None,
            camera: None,
            odom_from_base: x_m.map(|x| {
                Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity())
            }),
            location: Geolocator::new(GeolocateParams::default()).locate(stamp),
            points: None,
            road_shade: None,
        }
    }

    fn kept(params: &SampleParams, frames: &[FrameTruth]) -> (Vec<u64>, SamplingSummary) {
        let mut s = Sampler::new(params);
        let kept = frames
            .iter()
            .filter(|f| s.keep(f))
            .map(|f| f.index)
            .collect();
        (kept, s.summary())
    }

    #[test]
    fn every_n_keeps_the_frames_whose_index_is_a_multiple() {
        let frames: Vec<_> = (0..10).map(|i| frame(i, i as f64 * 0.1, None)).collect();
        let params = SampleParams {
            every: 3,
            ..SampleParams::default()
        };
        let (kept, summary) = kept(&params, &frames);
        assert_eq!(kept, vec![0, 3, 6, 9]);
        assert_eq!((summary.frames_seen, summary.frames_kept), (10, 4));
    }

    #[test]
    fn every_s_keeps_one_frame_per_period_whatever_the_rate() {
        // 10 Hz for 2 s, then 2 Hz for 2 s: one frame per 0.5 s throughout.
        let mut frames: Vec<_> = (0..20).map(|i| frame(i, i as f64 * 0.1, None)).collect();
        frames.extend((0..4).map(|i| frame(20 + i, 2.0 + i as f64 * 0.5, None)));
        let params = SampleParams {
            every_s: 0.5,
            ..SampleParams::default()
        };
        let (kept, _) = kept(&params, &frames);
        assert_eq!(kept, vec![0, 5, 10, 15, 20, 21, 22, 23]);
    }

    #[test]
    fn every_m_keeps_one_frame_per_cell_of_distance_and_one_per_stop() {
        // 1 m per frame for 10 frames, 10 frames standing still, 1 m per frame again.
        let mut x = 0.0;
        let mut frames = Vec::new();
        for i in 0..30u64 {
            if !(10..20).contains(&i) {
                x += 1.0;
            }
            frames.push(frame(i, i as f64 * 0.1, Some(x)));
        }
        let params = SampleParams {
            every_m: 2.0,
            ..SampleParams::default()
        };
        let (kept, summary) = kept(&params, &frames);
        // Frame 0 starts the count; cells are entered 2, 4, … m later; frame 10 is the first
        // standing still, and the 9 after it add nothing.
        assert_eq!(kept, vec![0, 2, 4, 6, 8, 10, 20, 22, 24, 26, 28]);
        assert_eq!(summary.frames_kept_at_stops, 1);
        assert!((summary.distance_m.expect("distance") - 19.0).abs() < 1e-9);
    }

    #[test]
    fn every_m_skips_frames_that_nothing_places() {
        let frames = [frame(0, 0.0, None), frame(1, 0.1, None)];
        let params = SampleParams {
            every_m: 2.0,
            ..SampleParams::default()
        };
        let (kept, summary) = kept(&params, &frames);
        assert!(kept.is_empty());
        assert_eq!(summary.frames_without_place, 2);
    }
}
