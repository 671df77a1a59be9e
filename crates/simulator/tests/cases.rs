//! The simulator's cases for real-drive truth (issue 23): stops behind a queue, lidar
//! mountings, lidar models, rigs without odometry / base_link / GNSS, zebra paint. Each
//! option is shown to do what it says, on the simulator's own exact truth.

#![allow(clippy::print_stderr, reason = "the measured figures are worth seeing")]

use nalgebra::{Point3, Vector3};
use roadtruth_recording::Recording;
use roadtruth_recording::stream::Payload;
use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{LidarMount, Params, Publish, Simulator, StopParams, write_drive};
use roadtruth_simulator::lidar::{LidarModel, LidarParams};
use roadtruth_simulator::output::Format;
use roadtruth_simulator::rig::NUSCENES_LIDAR_YAW_DEG;
use roadtruth_simulator::scene::ZEBRA_AT_M;
use roadtruth_simulator::trajectory::{EGO_FRONT_M, STATIONARY_M_S};

fn small(seconds: f64) -> Params {
    Params {
        seconds,
        width: 160,
        height: 100,
        camera_hz: 5.0,
        ..Params::default()
    }
}

/// The longest run of drive time (s) within [from, to] in which the speed stays below
/// [`STATIONARY_M_S`], sampled every 10 ms.
fn stationary_run(sim: &Simulator, from: f64, to: f64) -> (f64, f64) {
    let (mut best, mut start, mut run_from) = (0.0, 0.0, None::<f64>);
    let n = ((to - from) / 0.01).round() as i64;
    for i in 0..=n {
        let t = from + i as f64 * 0.01;
        if sim.trajectory.state(t).speed_m_s < STATIONARY_M_S {
            let f = *run_from.get_or_insert(t);
            if t - f > best {
                best = t - f;
                start = f;
            }
        } else {
            run_from = None;
        }
    }
    (start, best)
}

/// Points of sweep `k` labelled car, in the ego lane (±1.2 m of its centre) and 2–30 m ahead
/// of the front bumper, measured along the vehicle's heading: (count, nearest distance from
/// the bumper).
fn car_points_ahead_in_lane(sim: &Simulator, k: u64) -> (usize, f64) {
    let scan = sim.scan(k);
    let t = k as f64 * 0.1;
    let base = sim.trajectory.pose(t);
    let lane = sim.params.driving.lane_offset_m;
    let (mut n, mut nearest) = (0, f64::INFINITY);
    for (p, c) in scan.exact_world.iter().zip(&scan.classes) {
        let b = base.inverse() * Point3::from(*p);
        let off = sim.scene.lateral_offset(p.x, p.y);
        if *c == Class::Car && (off - lane).abs() < 1.2 && b.x > EGO_FRONT_M + 2.0 && b.x < 30.0 {
            n += 1;
            nearest = nearest.min(b.x - EGO_FRONT_M);
        }
    }
    (n, nearest)
}

#[test]
fn a_stop_at_behind_a_queue_stands_still_for_its_time_with_cars_ahead_then_drives_on() {
    let p = Params {
        stops: StopParams {
            at_s: Some(8.0),
            for_s: 12.0,
            at_end_s: None,
        },
        ..small(30.0)
    };
    let sim = Simulator::new(p).expect("valid");
    let (start, run) = stationary_run(&sim, 1.0, 30.0);
    eprintln!("stationary from {start:.2} s for {run:.2} s");
    assert!((start - 8.0).abs() <= 0.05, "stands still at 8 s: {start}");
    assert!((11.9..12.2).contains(&run), "for 12 s: {run}");
    // Decelerating smoothly: never harder than 1.5 × the braking limit, no jump in speed.
    for i in 1..800 {
        let (a, b) = (
            sim.trajectory.state(f64::from(i - 1) * 0.01),
            sim.trajectory.state(f64::from(i) * 0.01),
        );
        assert!(
            (b.speed_m_s - a.speed_m_s).abs() <= 0.031,
            "at {i}: {a:?} {b:?}"
        );
    }
    assert!(
        sim.trajectory.state(7.0).speed_m_s > 1.0,
        "still driving at 7 s"
    );
    // It drives on afterwards.
    assert!(sim.trajectory.state(29.0).speed_m_s > 3.0);
    assert!(!sim.moving_cars(), "a queue replaces the moving cars");
    // Mid-stop: a Car-class cluster ahead in the lane, its nearest point 4–8 m from the bumper.
    let (n, nearest) = car_points_ahead_in_lane(&sim, 140);
    eprintln!("stopped: {n} car points ahead in the lane, nearest {nearest:.2} m from the bumper");
    assert!(n > 200, "{n}");
    assert!((4.0..=8.0).contains(&nearest), "{nearest}");
    // The road between and beside the queue cars stays visible to the lidar.
    let scan = sim.scan(140);
    let base = sim.trajectory.pose(14.0);
    let road_ahead = scan
        .exact_world
        .iter()
        .zip(&scan.classes)
        .filter(|(p, c)| {
            let b = base.inverse() * Point3::from(**p);
            **c == Class::Road && b.x > 5.0 && b.x < 30.0
        })
        .count();
    assert!(road_ahead > 300, "{road_ahead} road points 5–30 m ahead");
    // The camera sees the queue: car pixels in the lower middle of the image.
    let frame = sim.frame(70, None).expect("renders");
    let (w, h) = (160, 100);
    let cars = (h / 3..h)
        .flat_map(|v| (w / 3..2 * w / 3).map(move |u| v * w + u))
        .filter(|&px| frame.truth[px] == Class::Car.id())
        .count();
    let road = frame
        .truth
        .iter()
        .filter(|&&c| c == Class::Road.id())
        .count();
    eprintln!("camera at 14.1 s: {cars} car pixels in the middle, {road} road pixels");
    assert!(cars > 100, "{cars}");
    assert!(road > 2000, "{road}");
    // After the stop the queue has pulled away: nothing within 8 m of the bumper.
    let (_, nearest_after) = car_points_ahead_in_lane(&sim, 260);
    assert!(nearest_after > 8.0, "{nearest_after}");
}

#[test]
fn a_stop_at_the_end_stands_still_behind_a_queue_to_the_end_of_the_recording() {
    let p = Params {
        stops: StopParams {
            at_s: None,
            at_end_s: Some(12.0),
            ..StopParams::default()
        },
        ..small(30.0)
    };
    let sim = Simulator::new(p).expect("valid");
    let (start, run) = stationary_run(&sim, 17.0, 30.0);
    eprintln!("final stop from {start:.2} s for {run:.2} s");
    assert!((start - 18.0).abs() <= 0.05, "{start}");
    assert!(run >= 11.9, "{run}");
    assert!(sim.trajectory.state(16.0).speed_m_s > 1.0);
    let (n, nearest) = car_points_ahead_in_lane(&sim, 295);
    eprintln!("at 29.5 s: {n} car points ahead, nearest {nearest:.2} m");
    assert!(n > 200 && (4.0..=8.0).contains(&nearest), "{n} {nearest}");
}

#[test]
fn stop_options_that_cannot_be_driven_are_refused_by_name() {
    let bad = |stops: StopParams| {
        let e = Simulator::new(Params {
            stops,
            ..small(20.0)
        })
        .expect_err("refused");
        e.to_string()
    };
    let e = bad(StopParams {
        at_s: Some(15.0),
        for_s: 10.0,
        at_end_s: None,
    });
    assert!(e.contains("stops.for_s"), "{e}");
    let e = bad(StopParams {
        at_s: Some(2.0),
        for_s: 10.0,
        at_end_s: Some(10.0),
    });
    assert!(e.contains("stops.at_end_s"), "{e}");
}

#[test]
fn a_yawed_lidar_sees_the_same_world_with_its_points_turned_about_z() {
    let at = |yaw_deg: f64| {
        Simulator::new(Params {
            lidar_mount: LidarMount {
                yaw_deg,
                ..LidarMount::default()
            },
            moving_car: false,
            ..small(1.0)
        })
        .expect("valid")
    };
    let (a, b) = (at(0.0), at(NUSCENES_LIDAR_YAW_DEG));
    let (sa, sb) = (a.scan(3), b.scan(3));
    // The same world: each yawed point, turned back by the yaw, lies on the unyawed scan's
    // surfaces. Compare the class mix and the mean of the points turned back.
    let mean = |pts: &[roadtruth_types::PointXyzi], yaw: f64| {
        let r = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, yaw.to_radians());
        let s = pts.iter().fold(Vector3::zeros(), |acc, p| {
            acc + r * Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))
        });
        s / pts.len() as f64
    };
    let raw_a = mean(&sa.cloud.points, 0.0);
    let raw_b = mean(&sb.cloud.points, 0.0);
    let back_b = mean(&sb.cloud.points, NUSCENES_LIDAR_YAW_DEG);
    eprintln!("mean point: unyawed {raw_a:.2?}, yawed {raw_b:.2?}, yawed turned back {back_b:.2?}");
    assert!((back_b - raw_a).norm() < 0.3, "{back_b} vs {raw_a}");
    assert!(
        (raw_b - raw_a).norm() > 1.0,
        "the raw clouds differ: {raw_b} vs {raw_a}"
    );
    // The road ahead of the vehicle is along lidar +y (nuScenes), not +x.
    let ahead = |s: &roadtruth_simulator::lidar::Scan, forward: Vector3<f64>| {
        s.cloud
            .points
            .iter()
            .zip(&s.classes)
            .filter(|(p, c)| {
                **c == Class::Road
                    && Vector3::new(f64::from(p.x), f64::from(p.y), 0.0).dot(&forward) > 8.0
            })
            .count()
    };
    let (ax, by) = (ahead(&sa, Vector3::x()), ahead(&sb, Vector3::y()));
    let bx = ahead(&sb, Vector3::x());
    eprintln!(
        "road points > 8 m ahead: unyawed along x {ax}, yawed along y {by}, yawed along x {bx}"
    );
    assert!(
        (by as f64 - ax as f64).abs() < 0.05 * ax as f64,
        "{ax} vs {by}"
    );
    assert!(bx < ax / 2, "{bx}");
}

#[test]
fn a_higher_lidar_mount_puts_the_road_further_below_the_sensor() {
    let road_z = |height_m: f64| {
        let sim = Simulator::new(Params {
            lidar_mount: LidarMount {
                height_m,
                pitch_deg: 0.0,
                ..LidarMount::default()
            },
            moving_car: false,
            ..small(1.0)
        })
        .expect("valid");
        let scan = sim.scan(2);
        let mut z: Vec<f32> = scan
            .cloud
            .points
            .iter()
            .zip(&scan.classes)
            .filter(|(_, c)| **c == Class::Road)
            .map(|(p, _)| p.z)
            .collect();
        z.sort_by(f32::total_cmp);
        f64::from(z[z.len() / 2])
    };
    let (low, high) = (road_z(1.9), road_z(2.1));
    eprintln!("median road z: {low:.3} m at 1.9 m, {high:.3} m at 2.1 m");
    assert!(
        (low + 1.9).abs() < 0.03 && (high + 2.1).abs() < 0.03,
        "{low} {high}"
    );
    let refused = Simulator::new(Params {
        lidar_mount: LidarMount {
            height_m: 2.6,
            ..LidarMount::default()
        },
        ..small(1.0)
    })
    .expect_err("2.6 m refused");
    assert!(refused.to_string().contains("height_m"), "{refused}");
}

fn scan_of(model: LidarModel) -> roadtruth_simulator::lidar::Scan {
    let sim = Simulator::new(Params {
        lidar: LidarParams {
            model,
            ..LidarParams::default()
        },
        lidar_mount: LidarMount {
            pitch_deg: 0.0,
            ..LidarMount::default()
        },
        ..small(1.0)
    })
    .expect("valid");
    sim.scan(4)
}

/// Median elevation (°) of each ring of a scan, by ring id.
fn ring_elevations(scan: &roadtruth_simulator::lidar::Scan) -> Vec<f64> {
    let rings = scan.cloud.ring.as_ref().expect("ring field");
    let n = usize::from(*rings.iter().max().expect("points")) + 1;
    let mut by_ring: Vec<Vec<f64>> = vec![Vec::new(); n];
    for (p, &r) in scan.cloud.points.iter().zip(rings) {
        let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
        by_ring[usize::from(r)].push(z.atan2(x.hypot(y)).to_degrees());
    }
    by_ring
        .into_iter()
        .map(|mut e| {
            e.sort_by(f64::total_cmp);
            e.get(e.len() / 2).copied().unwrap_or(f64::NAN)
        })
        .collect()
}

#[test]
fn each_lidar_model_has_its_beams_and_numbers_its_rings_as_the_real_sensor() {
    for (model, beams, lowest, highest, top_down) in [
        (LidarModel::Vlp16, 16, -15.0, 15.0, false),
        (LidarModel::Hdl32, 32, -30.67, 10.67, false),
        (LidarModel::Hdl64, 64, -24.8, 2.0, false),
        (LidarModel::Os64, 64, -22.5, 22.5, true),
    ] {
        let b = model.beams();
        assert_eq!(b.len(), beams, "{model:?}");
        let min = b
            .iter()
            .map(|b| b.elevation_deg)
            .fold(f64::INFINITY, f64::min);
        let max = b
            .iter()
            .map(|b| b.elevation_deg)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (min - lowest).abs() < 0.01 && (max - highest).abs() < 0.01,
            "{model:?}"
        );
        let mut rings: Vec<u16> = b.iter().map(|b| b.ring).collect();
        rings.sort_unstable();
        assert_eq!(
            rings,
            (0..beams as u16).collect::<Vec<_>>(),
            "{model:?}: rings 0..n once each"
        );
        let scan = scan_of(model);
        let e = ring_elevations(&scan);
        // Points' measured elevations follow the ring numbering: rising with the ring, or
        // falling for Ouster (ring 0 the highest beam). Compare rings seen with enough points.
        let seen: Vec<(usize, f64)> = e
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .collect();
        let ordered = seen.windows(2).all(|w| {
            if top_down {
                w[1].1 < w[0].1
            } else {
                w[1].1 > w[0].1
            }
        });
        eprintln!(
            "{model:?}: {} points, {} rings seen, ring 0 median elevation {:.2}°, last {:.2}°",
            scan.cloud.points.len(),
            seen.len(),
            e[0],
            e[e.len() - 1]
        );
        assert!(ordered, "{model:?}: {e:?}");
        if model == LidarModel::Hdl32 {
            let d = (b[2].elevation_deg - b[0].elevation_deg).abs();
            assert!((d - 1.333).abs() < 0.002, "HDL-32E beams 1.333° apart: {d}");
        }
    }
    // Ouster: ring 0 has the highest median elevation of all rings.
    let e = ring_elevations(&scan_of(LidarModel::Os64));
    let top = e
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((e[0] - top).abs() < 1e-9, "{e:?}");
}

#[test]
fn the_zebra_crossing_is_bright_road_at_road_height_and_ahead_early_in_the_drive() {
    let sim = Simulator::new(Params {
        zebra: true,
        moving_car: false,
        ..small(10.0)
    })
    .expect("valid");
    // Ahead of the vehicle 20–30 m at some moment of the first 10 s.
    let crossings = sim.scene.zebra_crossings();
    assert_eq!(crossings.len(), 4);
    // Paint only in the four bands, about half of each band painted.
    let c = sim.scene.layout.centerline;
    let steps = (c.length() / 0.1) as u32;
    let (mut painted, mut in_bands) = (0u32, 0u32);
    for i in 0..steps {
        let s = f64::from(i) * 0.1 + 0.05;
        let band = ZEBRA_AT_M.iter().any(|&a| (a..a + 3.0).contains(&s));
        for j in -20..=20 {
            // Out from the centre line (right of the anticlockwise heading is outwards).
            let (x0, y0, yaw, _) = c.point_at(s);
            let d = f64::from(j) * 0.2 + 0.01;
            let (x, y) = (x0 + d * yaw.sin(), y0 - d * yaw.cos());
            if sim.scene.ground(x, y) != roadtruth_simulator::scene::Ground::Road {
                continue;
            }
            if band {
                in_bands += 1;
            }
            if sim.scene.is_zebra(x, y) {
                assert!(
                    band,
                    "paint outside the crossings at s = {s:.2}, offset {j}"
                );
                painted += 1;
            }
        }
    }
    let share = f64::from(painted) / f64::from(in_bands);
    eprintln!("{share:.2} of the crossings' road painted");
    assert!((0.35..0.6).contains(&share), "{share}");
    let (x0, y0, _, _) = crossings[0];
    let ahead_at = (0..100)
        .map(|i| f64::from(i) * 0.1)
        .find(|&t| {
            let b = sim.trajectory.pose(t).inverse() * Point3::new(x0, y0, 0.0);
            (20.0..=30.0).contains(&b.x) && b.y.abs() < 5.0
        })
        .expect("20-30 m ahead at some moment");
    eprintln!("the first crossing is 20–30 m ahead from {ahead_at:.1} s");
    // The band's middle, and the sweep / frame when it is 18 m / 8 m ahead of base_link
    // (18 m: one of the VLP-16's ground rings crosses it).
    let (_, _, yaw0, _) = crossings[0];
    let mid = Point3::new(x0 + 1.5 * yaw0.cos(), y0 + 1.5 * yaw0.sin(), 0.0);
    let ahead = |t: f64| (sim.trajectory.pose(t).inverse() * mid).x;
    let k = (0..100u64)
        .min_by(|&a, &b| {
            (ahead(a as f64 * 0.1) - 18.0)
                .abs()
                .total_cmp(&(ahead(b as f64 * 0.1) - 18.0).abs())
        })
        .expect("sweeps");
    let f = (0..50u64)
        .min_by(|&a, &b| {
            let at = |k: u64| ahead(sim.frame_tick(k) as f64 * 0.01);
            (at(a) - 8.0).abs().total_cmp(&(at(b) - 8.0).abs())
        })
        .expect("frames");
    let scan = sim.scan(k);
    let (mut zebra_i, mut asphalt_i, mut max_dz) = (Vec::new(), Vec::new(), 0.0_f64);
    for (i, p) in scan.exact_world.iter().enumerate() {
        if scan.classes[i] != Class::Road {
            continue;
        }
        let intensity = f64::from(scan.cloud.points[i].intensity);
        if sim.scene.is_zebra(p.x, p.y) {
            zebra_i.push(intensity);
            max_dz = max_dz.max(p.z.abs());
            assert_eq!(
                scan.truth.points[i].intensity.to_bits(),
                f32::from(Class::Road.id()).to_bits()
            );
        } else if (p.x - x0).hypot(p.y - y0) < 8.0 {
            asphalt_i.push(intensity);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(
        zebra_i.len() > 20 && asphalt_i.len() > 20,
        "{} {}",
        zebra_i.len(),
        asphalt_i.len()
    );
    let (zm, am) = (median(&mut zebra_i), median(&mut asphalt_i));
    eprintln!(
        "{} zebra points, median intensity {zm} against {am} on the asphalt around; max |z| {max_dz:e}",
        zebra_i.len()
    );
    assert!(zm > 4.0 * am && zm >= 20.0, "{zm} vs {am}");
    assert!(max_dz < 0.01, "{max_dz}");
    // The camera: zebra pixels are road in the truth and bright in the image.
    let frame = sim.frame(f, None).expect("renders");
    let cam = sim.world_from_camera(f);
    let (w, h) = (160usize, 100usize);
    let (mut bright, mut dark, mut n, mut n_dark) = (0.0, 0.0, 0, 0);
    for v in 0..h {
        for u in 0..w {
            let ray = cam.rotation * sim.rig.camera.ray(u as f64, v as f64);
            if ray.z >= -1e-6 {
                continue;
            }
            let o = cam.translation.vector;
            let tz = -o.z / ray.z;
            let g = o + ray * tz;
            let px = v * w + u;
            if frame.truth[px] != Class::Road.id() || (g.x - x0).hypot(g.y - y0) > 10.0 {
                continue;
            }
            let luma = f64::from(frame.rgb[px * 3]);
            if sim.scene.is_zebra(g.x, g.y) {
                bright += luma;
                n += 1;
            } else {
                dark += luma;
                n_dark += 1;
            }
        }
    }
    assert!(n > 10 && n_dark > 10, "{n} zebra pixels, {n_dark} asphalt");
    let (bright, dark) = (bright / f64::from(n), dark / f64::from(n_dark));
    eprintln!(
        "camera frame {f}: {n} zebra pixels, mean red {bright:.0} against {dark:.0} on the asphalt around"
    );
    assert!(bright > 120.0 && bright > 2.0 * dark, "{bright} vs {dark}");
}

#[test]
fn a_rig_without_odometry_base_link_or_gnss_writes_none_of_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("rig.mcap");
    let p = Params {
        publish: Publish {
            odometry: false,
            base_link_tf: false,
            gnss: false,
        },
        lidar_mount: LidarMount {
            yaw_deg: NUSCENES_LIDAR_YAW_DEG,
            ..LidarMount::default()
        },
        ..small(2.0)
    };
    let summary = write_drive(&p, &path, Format::Mcap, &mut |_| {}).expect("written");
    let rec = Recording::open(&path).expect("opens");
    let s = Summary::of(&rec, SummaryParams::default()).expect("summary");
    let names: Vec<&str> = s.topics.iter().map(|t| t.name.as_str()).collect();
    for gone in ["/odom", "/tf", "/truth/odom", "/gnss/fix"] {
        assert!(!names.contains(&gone), "{gone} in {names:?}");
    }
    assert!(
        s.roles.odometry.is_none() && s.roles.gnss.is_none(),
        "{:?}",
        s.roles
    );
    assert!(!summary.publish.odometry);
    // /tf_static: exactly velodyne → camera, equal to the rig's base_from_lidar⁻¹ · base_from_camera.
    let sim = Simulator::new(p).expect("valid");
    let mut statics = Vec::new();
    let selected = rec.select(&["/tf_static"]);
    for m in rec.messages(&selected) {
        let m = m.expect("decodes");
        if let Payload::Transforms(t) = m.payload {
            statics.extend(t);
        }
    }
    assert_eq!(statics.len(), 1, "{statics:?}");
    let t = &statics[0];
    assert_eq!(
        (t.parent_frame.as_str(), t.child_frame.as_str()),
        ("velodyne", "camera")
    );
    let want = sim.rig.base_from_lidar.inverse() * sim.rig.base_from_camera;
    assert!((t.parent_from_child.translation.vector - want.translation.vector).norm() < 1e-9);
    assert!(t.parent_from_child.rotation.angle_to(&want.rotation) < 1e-9);
    // The camera looks along lidar +y (nuScenes: y forward).
    let axis = t.parent_from_child.rotation * Vector3::z();
    assert!(axis.y > 0.9, "{axis}");
}

#[test]
fn every_case_is_deterministic_and_the_summary_reports_its_settings() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = Params {
        stops: StopParams {
            at_s: Some(1.0),
            for_s: 1.0,
            at_end_s: Some(0.5),
        },
        lidar: LidarParams {
            model: LidarModel::Os64,
            ..LidarParams::default()
        },
        lidar_mount: LidarMount {
            yaw_deg: 90.0,
            pitch_deg: 3.0,
            height_m: 2.1,
        },
        zebra: true,
        ..small(3.0)
    };
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let sa = write_drive(&p, &a, Format::Mcap, &mut |_| {}).expect("a");
    write_drive(&p, &b, Format::Mcap, &mut |_| {}).expect("b");
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    assert_eq!(sa.lidar_model, "os64");
    assert_eq!((sa.lidar_beams, sa.lidar_columns), (64, 1024));
    assert!((sa.lidar_mount.height_m - 2.1).abs() < 1e-12);
    assert!(sa.zebra && !sa.moving_cars);
    assert_eq!(sa.queue_stops_s.len(), 2, "{:?}", sa.queue_stops_s);
    let last = sa.stationary_s.last().expect("stationary at the end");
    assert!(
        (last[1] - 3.0).abs() < 0.02 && last[0] <= 2.55,
        "{:?}",
        sa.stationary_s
    );
    assert!(
        sa.mean_points_per_scan > 10_000.0,
        "{}",
        sa.mean_points_per_scan
    );
}
