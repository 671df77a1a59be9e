//! Roads 6 to 9 m wide keep the truth exact: road points lie on the road plane and reach the
//! curbs where the width puts them, and truth-road points project onto road pixels.

#![allow(clippy::print_stderr, reason = "the measured share is worth seeing")]

use nalgebra::Point3;
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, Simulator};

fn drive(road_width_m: f64) -> Simulator {
    Simulator::new(Params {
        seconds: 14.0,
        width: 480,
        height: 302,
        moving_car: false,
        camera_hz: 10.0,
        road_width_m,
        ..Params::default()
    })
    .expect("valid params")
}

#[test]
fn roads_6_and_9_m_wide_keep_road_points_on_the_plane_and_on_road_pixels() {
    for width in [6.0, 9.0] {
        let sim = drive(width);
        let cam = sim.rig.camera;
        let (mut on_road, mut total, mut widest) = (0usize, 0usize, 0.0_f64);
        let mut worst_z: f64 = 0.0;
        for k in [5_u64, 60, 130] {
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
                widest = widest.max(sim.scene.lateral_offset(e.x, e.y).abs());
                let pose = sim.trajectory.pose(k as f64 * 0.1 + f64::from(times[i]))
                    * sim.rig.base_from_lidar;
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
        // Road reaches the curbs at half the width, and no farther.
        assert!(
            widest <= width / 2.0 && widest > width / 2.0 - 0.3,
            "{width} m road: widest road point {widest} m out"
        );
        assert!(worst_z < 0.08, "{width} m road: worst height {worst_z}");
        assert!(
            total > 3_000,
            "{width} m road: {total} projected road points"
        );
        let share = on_road as f64 / total as f64;
        eprintln!(
            "{width} m road: {on_road} of {total} on road pixels ({share:.4}), widest {widest:.3} m"
        );
        assert!(
            share >= 0.99,
            "{width} m road: {on_road} of {total} = {share}"
        );
    }
}

#[test]
fn road_widths_outside_6_to_9_m_are_refused() {
    for width in [5.9, 9.1, f64::NAN] {
        let p = Params {
            road_width_m: width,
            ..Params::default()
        };
        assert!(Simulator::new(p).is_err(), "{width} accepted");
    }
}
