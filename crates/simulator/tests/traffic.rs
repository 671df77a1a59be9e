//! The car cutting in: it drives in the outer lane, moves into the ego lane in front of the
//! ego vehicle at the documented time, and the camera and the lidar see it there.

#![allow(clippy::print_stderr, reason = "the counts are worth seeing")]

use nalgebra::Point3;
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, Simulator};
use roadtruth_simulator::trajectory::{CUT_IN_START_S, cut_in_time_s};

#[test]
fn the_car_cutting_in_is_in_the_ego_lane_ahead_at_the_cut_in_time_and_the_sensors_see_it() {
    let sim = Simulator::new(Params {
        seconds: 12.0,
        width: 240,
        height: 151,
        camera_hz: 10.0,
        ..Params::default()
    })
    .expect("valid params");
    let lane = sim.params.driving.lane_offset_m;
    let offset = |t: f64| {
        let (x, y, _) = sim.trajectory.cut_in_pose(t);
        sim.scene.lateral_offset(x, y)
    };
    // Before the move it is in the outer lane, the ego lane's mirror image.
    assert!(
        (offset(CUT_IN_START_S - 1.0) + lane).abs() < 0.05,
        "{}",
        offset(7.0)
    );
    let t = cut_in_time_s();
    assert!((t - 11.0).abs() < 1e-12);
    assert!(
        (offset(t) - lane).abs() < 0.05,
        "offset {} at {t} s",
        offset(t)
    );
    // Ahead of the ego vehicle; at 11 s the ego is in the first corner (radius 20.1 m), so
    // 8 m along the lane is 1.6 m to the left of straight ahead.
    let (x, y, _) = sim.trajectory.cut_in_pose(t);
    let ahead = sim.trajectory.pose(t).inverse() * Point3::new(x, y, 0.0);
    assert!(ahead.x > 6.0 && ahead.x < 9.0, "{ahead}");
    assert!(ahead.y > 1.0 && ahead.y < 2.0, "{ahead}");

    // The camera frame half-way through sweep 110 (t = 11.05 s) sees it on its centre pixel.
    let k = 110;
    let tf = sim.frame_tick(k) as f64 * 0.01;
    assert!((tf - t - 0.05).abs() < 1e-9);
    let (x, y, _) = sim.trajectory.cut_in_pose(tf);
    let centre = sim.world_from_camera(k).inverse() * Point3::new(x, y, 0.85);
    let cam = sim.rig.camera;
    let (u, v) = cam.project(&centre.coords).expect("in front of the camera");
    assert!(
        u >= 0.0 && v >= 0.0 && u < f64::from(cam.width) && v < f64::from(cam.height),
        "({u}, {v})"
    );
    let frame = sim.frame(k, None).expect("renders");
    let px = v.round() as usize * cam.width as usize + u.round() as usize;
    assert_eq!(frame.truth[px], Class::Car.id(), "pixel ({u}, {v})");

    // The sweep at 11 s has returns labelled car on it.
    let scan = sim.scan(110);
    let on_car = (0..scan.classes.len())
        .filter(|&i| scan.classes[i] == Class::Car)
        .filter(|&i| {
            let e = scan.exact_world[i];
            (e.x - x).hypot(e.y - y) < 2.6
        })
        .count();
    assert!(on_car > 100, "{on_car} car returns on the car cutting in");
    eprintln!(
        "{on_car} lidar returns labelled car on the car cutting in; its centre at pixel ({u:.0}, {v:.0})"
    );
}
