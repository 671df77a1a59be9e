//! The camera's exposure model meets the paper's conditions: the car park is dark even after
//! the auto-exposure has adapted, the first frames inside are darker still, and leaving it
//! washes the image out until the exposure comes back down.

use roadtruth_simulator::camera::FrameStats;
use roadtruth_simulator::drive::{Params, Simulator};

#[test]
fn the_car_park_is_dark_and_leaving_it_overexposes_until_the_camera_adapts() {
    let sim = Simulator::new(Params {
        seconds: 60.0,
        width: 96,
        height: 60,
        moving_car: false,
        camera_hz: 10.0,
        ..Params::default()
    })
    .expect("valid params");
    let inside = |k: u64| {
        sim.scene
            .in_car_park(&sim.world_from_camera(k).translation.vector)
    };
    let enter = (0..sim.frame_count())
        .find(|&k| inside(k))
        .expect("the drive enters the car park");
    let leave = (enter..sim.frame_count())
        .find(|&k| !inside(k))
        .expect("the drive leaves the car park");
    assert!(leave - enter > 20, "{} frames inside", leave - enter);
    let first = enter - 20;
    let mut exposure = None;
    let mut stats: Vec<FrameStats> = Vec::new();
    for k in first..leave + 30 {
        let f = sim.frame(k, exposure).expect("renders");
        exposure = Some(f.stats.next_exposure);
        stats.push(f.stats);
    }
    let at = |k: u64| stats[(k - first) as usize];
    let mean = |ks: std::ops::Range<u64>, f: &dyn Fn(&FrameStats) -> f64| {
        let n = (ks.end - ks.start) as f64;
        ks.map(|k| f(&at(k))).sum::<f64>() / n
    };
    // Inside, the exposure sits at the sensor's limit and the image stays dark.
    let before = mean(enter - 20..enter - 10, &|s| s.mean_luma);
    let middle = u64::midpoint(enter, leave);
    let settled = at(middle);
    let max_e = sim.params.camera.max_exposure;
    assert!((settled.exposure - max_e).abs() < 1e-9, "{settled:?}");
    assert!(
        settled.mean_luma < 0.75 * before,
        "{before} then {settled:?}"
    );
    // At the entrance, before the exposure has caught up, it is darker still.
    assert!(
        at(enter - 1).mean_luma < settled.mean_luma,
        "{:?}",
        at(enter - 1)
    );
    // Leaving, the image washes out until the exposure comes back down.
    let peak = (leave - 3..leave + 3)
        .map(|k| at(k).overexposed)
        .fold(0.0, f64::max);
    let steady = mean(leave + 10..leave + 20, &|s| s.overexposed);
    assert!(peak > 1.5 * steady, "peak {peak}, then {steady}");
    assert!(at(leave + 20).exposure < 0.7 * at(leave).exposure);
}
