//! The lidar truth on simulated drives that break naive walks (issue "lidar truth that holds on
//! real drives"): stops behind a queue mid-drive and at the end of the recording, a lidar yawed
//! 90° without base_link or odometry, a lidar 2.1 m up, 32- and 64-beam lidars (one numbered
//! top-down), zebra crossings. The simulator labels every lidar point and every pixel, so each
//! case is measured against exact truth: frames scored where the camera sees road, road
//! precision per point, the ego-lane self-check, the zebra paint.

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::HashMap;
use std::path::PathBuf;

use roadtruth_evaluate::Topics;
use roadtruth_evaluate::drive::Source;
use roadtruth_pipeline::engine::{FrameInput, FrameTruth};
use roadtruth_pipeline::frame::PointClass;
use roadtruth_pipeline::{Params, RoadMask};
use roadtruth_recording::Payload;
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{
    LidarMount, Params as SimParams, Publish, Simulator, StopParams, write_drive,
};
use roadtruth_simulator::lidar::{LidarModel, LidarParams, PAINT_REFLECTIVITY};
use roadtruth_simulator::output::Format;
use roadtruth_simulator::rig::NUSCENES_LIDAR_YAW_DEG;
use roadtruth_simulator::trajectory::STATIONARY_M_S;

/// A short drive at a small camera size (truth pixel counts scale with it: the thresholds are
/// the defaults, so the frames are held to what a full-size camera would need, scaled down).
fn base(seconds: f64) -> SimParams {
    SimParams {
        seconds,
        width: 640,
        height: 402,
        camera_hz: 5.0,
        ..SimParams::default()
    }
}

/// Writes the drive once per test process into the target's temp dir.
fn simulate(name: &str, params: &SimParams) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join(format!("truth-{name}-{}.mcap", std::process::id()));
    if !path.is_file() {
        let partial = path.with_extension("partial");
        write_drive(params, &partial, Format::Mcap, &mut |_| {}).expect("simulated");
        std::fs::rename(&partial, &path).expect("in place");
    }
    path
}

/// What one case measured.
#[derive(Debug, Default)]
struct Measured {
    frames: usize,
    /// Frames whose exact label image holds road (≥ 1 % of the image).
    visible: usize,
    visible_scored: usize,
    /// The same, for frames taken while the vehicle stands still.
    stationary_visible: usize,
    stationary_scored: usize,
    /// Reference-scan points labelled road, and of them truly road.
    road_points: usize,
    road_points_true: usize,
    /// Road labels on points of other classes: (class id, range m) → count.
    wrong: std::collections::BTreeMap<(u8, u32), usize>,
    /// Ego-lane coverage of every frame that has one.
    coverage: Vec<f64>,
    /// Zebra paint points (truly road, paint-bright) 4–25 m away: labelled road, labelled
    /// non-road (the magenta band of a walk stopped by paint), all.
    paint_road: usize,
    paint_non_road: usize,
    paint: usize,
    path_sources: HashMap<&'static str, usize>,
    forward_sources: HashMap<&'static str, usize>,
}

impl Measured {
    fn precision(&self) -> f64 {
        self.road_points_true as f64 / self.road_points.max(1) as f64
    }

    fn mean_coverage(&self) -> f64 {
        self.coverage.iter().sum::<f64>() / self.coverage.len().max(1) as f64
    }

    fn print(&self, name: &str) {
        let min = self.coverage.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "{name}: {} frames, visible road in {} ({} scored); stationary {} ({} scored); \
             road precision {:.4} over {} points; ego lane mean {:.3} min {min:.3} over {} frames; \
             paint {} of {} road, {} non-road; path {:?}; forward {:?}; road labels on other classes (class, range m): {:?}",
            self.frames,
            self.visible,
            self.visible_scored,
            self.stationary_visible,
            self.stationary_scored,
            self.precision(),
            self.road_points,
            self.mean_coverage(),
            self.coverage.len(),
            self.paint_road,
            self.paint,
            self.paint_non_road,
            self.path_sources,
            self.forward_sources,
            self.wrong,
        );
    }
}

/// Runs the engine over a simulated drive and measures it against the simulator's truth.
fn measure(name: &str, sim_params: &SimParams, use_odometry: bool) -> Measured {
    let path = simulate(name, sim_params);
    let sim = Simulator::new(sim_params.clone()).expect("valid");
    let params = Params::default();
    let source = Source::open(&path, &Topics::default(), None, &params, None).expect("opens");
    let mut engine = source.engine(&params, use_odometry, true);
    let recording = &source.recording;
    let mut out: Vec<FrameTruth> = Vec::new();
    let mut truth_clouds: HashMap<i64, (Vec<u8>, Vec<f32>)> = HashMap::new();
    let mut intensities: HashMap<i64, Vec<f32>> = HashMap::new();
    let mut exact: HashMap<i64, usize> = HashMap::new();
    let mut frames: Vec<FrameTruth> = Vec::new();
    let mut index = 0;
    for m in recording.messages(&recording.select(&[])) {
        let m = m.expect("message");
        let topic = &*m.topic;
        match m.payload {
            Payload::PointCloud(c) if topic == "/lidar/truth" => {
                let classes = c.points.iter().map(|p| p.intensity as u8).collect();
                truth_clouds.insert(c.stamp.ns(), (classes, Vec::new()));
            }
            Payload::PointCloud(c) if topic == source.roles.lidar => {
                intensities.insert(c.stamp.ns(), c.points.iter().map(|p| p.intensity).collect());
                engine.push_scan(c, &mut out);
            }
            Payload::Image(i) if topic == "/segmentation/truth" => {
                let mask = roadtruth_segmentation::label_image_to_mask(
                    &i,
                    &roadtruth_segmentation::LabelRule::default(),
                )
                .expect("label image");
                let road = mask.data.iter().filter(|&&v| v == RoadMask::ROAD).count();
                exact.insert(i.stamp.ns(), road);
            }
            Payload::Image(i) if topic == source.roles.camera => {
                engine.push_frame(
                    FrameInput {
                        index,
                        stamp: i.stamp,
                        frame_id: i.frame_id.clone(),
                    },
                    &mut out,
                );
                index += 1;
            }
            Payload::CameraInfo(info) => engine.push_camera_info(&info),
            Payload::Transforms(t) => engine.push_transforms(&t, &mut out),
            Payload::Odometry(o) if source.roles.odometry.as_deref() == Some(topic) => {
                engine.push_odometry(&o, &mut out);
            }
            Payload::Gnss(f) => engine.push_gnss(&f, &mut out),
            _ => engine.push_clock(m.log_time, &mut out),
        }
        frames.append(&mut out);
    }
    engine.finish(&mut out);
    frames.append(&mut out);

    let start_ns = sim_params.start_unix_ns;
    let image_px = (sim_params.width * sim_params.height) as usize;
    let mut measured = Measured::default();
    for f in &frames {
        measured.frames += 1;
        let visible = exact.get(&f.stamp.ns()).copied().unwrap_or(0) * 100 >= image_px;
        let scored = f.unscored.is_none();
        let t = (f.stamp.ns() - start_ns) as f64 * 1e-9;
        let stationary = sim.trajectory.state(t).speed_m_s < STATIONARY_M_S;
        if visible {
            measured.visible += 1;
            measured.visible_scored += usize::from(scored);
            if stationary {
                measured.stationary_visible += 1;
                measured.stationary_scored += usize::from(scored);
            }
        }
        if let Some(c) = f.quality.ego_lane_coverage {
            measured.coverage.push(c);
        }
        if let Some(p) = f.quality.path_source {
            *measured.path_sources.entry(p.as_str()).or_default() += 1;
        }
        if let Some(p) = f.quality.forward_source {
            *measured.forward_sources.entry(p.as_str()).or_default() += 1;
        }
        let Some(points) = &f.points else { continue };
        let stamp = points.reference_stamp.ns();
        let (Some((classes, _)), Some(bright)) =
            (truth_clouds.get(&stamp), intensities.get(&stamp))
        else {
            continue;
        };
        assert_eq!(classes.len(), points.reference.len(), "{name}: point order");
        for (k, class) in points.reference.class.iter().enumerate() {
            let truly_road = classes[k] == Class::Road.id();
            if *class == PointClass::Road {
                measured.road_points += 1;
                measured.road_points_true += usize::from(truly_road);
                if !truly_road {
                    let [x, y, _] = points.reference.xyz[k];
                    *measured
                        .wrong
                        .entry((classes[k], x.hypot(y) as u32))
                        .or_default() += 1;
                }
            }
            // Paint: truly road and far brighter than asphalt can be.
            let [x, y, _] = points.reference.xyz[k];
            let ahead = (4.0..25.0).contains(&x.hypot(y));
            if truly_road && f64::from(bright[k]) > 0.5 * PAINT_REFLECTIVITY && ahead {
                measured.paint += 1;
                measured.paint_road += usize::from(*class == PointClass::Road);
                measured.paint_non_road +=
                    usize::from(matches!(class, PointClass::NotRoad | PointClass::Curb));
            }
        }
    }
    measured.print(name);
    // The drives are 50–150 MB each: gone once measured.
    drop(source);
    let _ = std::fs::remove_file(&path);
    measured
}

/// What every case must show.
fn assert_holds(name: &str, m: &Measured) {
    assert!(m.visible > 0, "{name}: no frame with visible road");
    assert!(
        m.visible_scored as f64 >= 0.98 * m.visible as f64,
        "{name}: {} of {} frames with visible road scored",
        m.visible_scored,
        m.visible
    );
    assert!(
        m.precision() >= 0.99,
        "{name}: road precision {}",
        m.precision()
    );
    assert!(
        m.mean_coverage() >= 0.95,
        "{name}: ego-lane coverage {}",
        m.mean_coverage()
    );
}

fn stationary_holds(name: &str, m: &Measured) {
    assert!(
        m.stationary_visible >= 40,
        "{name}: {} stationary frames",
        m.stationary_visible
    );
    assert!(
        m.stationary_scored as f64 >= 0.98 * m.stationary_visible as f64,
        "{name}: {} of {} stationary frames with visible road scored",
        m.stationary_scored,
        m.stationary_visible
    );
}

#[test]
fn a_stop_behind_a_queue_mid_drive_keeps_every_frame_scored() {
    let params = SimParams {
        stops: StopParams {
            at_s: Some(6.0),
            for_s: 10.0,
            at_end_s: None,
        },
        ..base(22.0)
    };
    let m = measure("stop-mid", &params, true);
    assert_holds("stop mid-drive", &m);
    stationary_holds("stop mid-drive", &m);
    // The stop's frames whose 4 s look-ahead holds no motion (its first ~6 s, 30 frames at
    // 5 Hz) are seeded from the heading; later ones see the drive-off coming (extended).
    assert!(
        m.path_sources.get("heading").copied().unwrap_or(0) >= 25,
        "{:?}",
        m.path_sources
    );
}

#[test]
fn a_stop_at_the_end_of_the_recording_keeps_every_frame_scored() {
    let params = SimParams {
        stops: StopParams {
            at_s: None,
            for_s: 10.0,
            at_end_s: Some(11.0),
        },
        ..base(18.0)
    };
    let m = measure("stop-end", &params, true);
    assert_holds("stop at the end", &m);
    stationary_holds("stop at the end", &m);
}

#[test]
fn a_lidar_yawed_90_degrees_without_base_link_or_odometry_looks_forward_through_the_camera() {
    let params = SimParams {
        lidar_mount: LidarMount {
            yaw_deg: NUSCENES_LIDAR_YAW_DEG,
            ..LidarMount::default()
        },
        publish: Publish {
            odometry: false,
            base_link_tf: false,
            gnss: false,
        },
        ..base(8.0)
    };
    let m = measure("yawed", &params, true);
    assert_holds("lidar yawed, no base_link, no odometry", &m);
    assert_eq!(
        m.forward_sources.get("camera"),
        Some(&m.frames),
        "{:?}",
        m.forward_sources
    );
    assert_eq!(m.path_sources.get("heading"), Some(&m.frames));
}

#[test]
fn a_lidar_mounted_2_1_m_high_holds() {
    let params = SimParams {
        lidar_mount: LidarMount {
            height_m: 2.1,
            ..LidarMount::default()
        },
        ..base(8.0)
    };
    assert_holds("lidar 2.1 m up", &measure("high", &params, true));
}

#[test]
fn thirty_two_and_sixty_four_beam_lidars_hold_including_top_down_ring_numbers() {
    for (name, model) in [
        ("hdl32", LidarModel::Hdl32),
        ("hdl64", LidarModel::Hdl64),
        ("os64", LidarModel::Os64),
    ] {
        let params = SimParams {
            lidar: LidarParams {
                model,
                ..LidarParams::default()
            },
            ..base(6.0)
        };
        assert_holds(name, &measure(name, &params, true));
    }
}

#[test]
fn a_zebra_crossing_is_labelled_road() {
    for (name, model, height) in [
        ("zebra-vlp16", LidarModel::Vlp16, 1.9),
        ("zebra-hdl64-2.1m", LidarModel::Hdl64, 2.1),
    ] {
        let params = SimParams {
            zebra: true,
            lidar: LidarParams {
                model,
                ..LidarParams::default()
            },
            lidar_mount: LidarMount {
                height_m: height,
                ..LidarMount::default()
            },
            ..base(10.0)
        };
        let m = measure(name, &params, true);
        assert_holds(name, &m);
        assert!(m.paint >= 200, "{name}: {} paint points ahead", m.paint);
        // Paint never stops a walk: of the paint the walk reached, none is non-road. (Paint
        // beyond the farthest walked ring stays unknown: the HDL-64E profile walks 44 rings,
        // which reach about 18 m from 2.1 m up.)
        let labelled = m.paint_road + m.paint_non_road;
        assert!(
            m.paint_non_road as f64 <= 0.01 * labelled as f64,
            "{name}: {} of {labelled} paint points non-road",
            m.paint_non_road
        );
        assert!(m.paint_road as f64 >= 0.8 * m.paint as f64, "{name}");
        // Without odometry, from a single sweep: the same.
        let single = measure(&format!("{name}-single"), &params, false);
        assert!(
            single.paint_non_road as f64
                <= 0.01 * (single.paint_road + single.paint_non_road) as f64,
            "{name} single"
        );
    }
}
