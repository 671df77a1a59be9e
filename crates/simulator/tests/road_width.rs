//! A road 7.5, 9, 6 and 8 m wide in the loop's four quadrants keeps the truth exact: road
//! points lie on the road plane and reach the curbs where each width puts them, and
//! truth-road points project onto road pixels.

#![allow(clippy::print_stderr, reason = "the measured share is worth seeing")]

use nalgebra::Point3;
use roadtruth_simulator::SimError;
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, Simulator};

#[test]
fn each_quadrant_keeps_its_width_with_road_points_on_the_plane_and_on_road_pixels() {
    let sim = Simulator::new(Params {
        seconds: 60.0,
        width: 480,
        height: 302,
        moving_car: false,
        camera_hz: 10.0,
        ..Params::default()
    })
    .expect("valid params");
    let widths = sim.params.road_widths_m;
    assert_eq!(
        widths.map(f64::to_bits),
        [7.5, 9.0, 6.0, 8.0].map(f64::to_bits)
    );
    let quadrant = |x: f64, y: f64| match (x >= 0.0, y >= 0.0) {
        (true, false) => 0,
        (true, true) => 1,
        (false, true) => 2,
        (false, false) => 3,
    };
    let cam = sim.rig.camera;
    let (mut on_road, mut total) = (0usize, 0usize);
    let mut widest = [0.0_f64; 4];
    let mut worst_z: f64 = 0.0;
    for k in (5..sim.scan_count()).step_by(25) {
        let scan = sim.scan(k);
        let frame = sim.frame(k, None).expect("renders");
        let camera_from_world = sim.world_from_camera(k).inverse();
        let times = scan.cloud.time_offset_s.as_ref().expect("time");
        for (i, p) in scan.cloud.points.iter().enumerate() {
            if scan.classes[i] != Class::Road {
                continue;
            }
            let e = scan.exact_world[i];
            assert!(e.z.abs() < 1e-6, "road hit at z = {}", e.z);
            let q = quadrant(e.x, e.y);
            widest[q] = widest[q].max(sim.scene.lateral_offset(e.x, e.y).abs());
            let pose =
                sim.trajectory.pose(k as f64 * 0.1 + f64::from(times[i])) * sim.rig.base_from_lidar;
            let w = pose * Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
            worst_z = worst_z.max(w.z.abs());
            let c = camera_from_world * w;
            let Some((u, v)) = cam.project(&c.coords) else {
                continue;
            };
            let (u, v) = (u.round(), v.round());
            if u < 0.0 || v < 0.0 || u >= f64::from(cam.width) || v >= f64::from(cam.height) {
                continue;
            }
            total += 1;
            if frame.truth[v as usize * cam.width as usize + u as usize] == Class::Road.id() {
                on_road += 1;
            }
        }
    }
    // In every quadrant the road reaches its curbs at half its width, and no farther.
    for q in 0..4 {
        let half = widths[q] / 2.0;
        assert!(
            widest[q] <= half && widest[q] > half - 0.3,
            "quadrant {q}: widest road point {} m out of {half}",
            widest[q]
        );
    }
    assert!(worst_z < 0.08, "worst height {worst_z}");
    assert!(total > 10_000, "{total} projected road points");
    let share = on_road as f64 / total as f64;
    eprintln!(
        "widths {widths:?}: widest road points {widest:.3?}; {on_road} of {total} on road pixels ({share:.4})"
    );
    assert!(share >= 0.99, "{on_road} of {total} = {share}");
}

#[test]
fn road_widths_outside_6_to_9_m_are_refused() {
    for width in [5.9, 9.1, f64::NAN] {
        let p = Params {
            road_widths_m: [7.5, 7.5, width, 7.5],
            ..Params::default()
        };
        match Simulator::new(p) {
            Err(SimError::BadParams { name, why }) => assert_eq!(
                (name, why.as_str()),
                ("road_widths_m", "each must be in [6, 9]"),
                "{width}"
            ),
            Err(other) => panic!("{width} gave {other}, not a bad road_widths_m"),
            Ok(_) => panic!("{width} accepted"),
        }
    }
}
