//! The truth is consistent with itself: lidar points labelled road lie on the road plane, and
#![allow(clippy::print_stderr, reason = "the measured share is worth seeing")]
#![allow(clippy::naive_bytecount, reason = "a test counts a few frames")]
//! truth-road lidar points projected into the camera land on road pixels of the truth image.

use nalgebra::{Point3, Vector3};
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, Simulator};

fn static_drive() -> Simulator {
    Simulator::new(Params {
        seconds: 20.0,
        width: 480,
        height: 302,
        moving_car: false,
        camera_hz: 10.0,
        ..Params::default()
    })
    .expect("valid params")
}

/// World position of a published point: the pose at the point's own time, then the rig.
fn to_world(sim: &Simulator, scan_start_s: f64, p: [f32; 3], time_s: f32) -> Vector3<f64> {
    let pose = sim.trajectory.pose(scan_start_s + f64::from(time_s)) * sim.rig.base_from_lidar;
    (pose * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))).coords
}

#[test]
fn lidar_points_labelled_road_lie_on_the_road_plane_within_the_range_noise() {
    let sim = static_drive();
    let mut zs = Vec::new();
    let mut curb_err: f64 = 0.0;
    for k in [3_u64, 40, 95] {
        let scan = sim.scan(k);
        let times = scan.cloud.time_offset_s.as_ref().expect("time");
        let rings = scan.cloud.ring.as_ref().expect("ring");
        assert!(times.iter().all(|&t| (0.0..0.1).contains(&t)));
        assert!(rings.iter().all(|&r| r < 16));
        assert!(scan.cloud.len() > 15_000, "{} points", scan.cloud.len());
        for (i, p) in scan.cloud.points.iter().enumerate() {
            assert_eq!(
                scan.truth.points[i].intensity.to_bits(),
                f32::from(scan.classes[i].id()).to_bits()
            );
            let w = to_world(&sim, k as f64 * 0.1, [p.x, p.y, p.z], times[i]);
            match scan.classes[i] {
                Class::Road => zs.push(w.z),
                Class::Sidewalk => {
                    // Curb tops: at the curb height, up to the range noise.
                    let e = scan.exact_world[i];
                    if (e.z - sim.scene.curb_height(e.x, e.y)).abs() < 1e-6 {
                        curb_err = curb_err.max((w.z - e.z).abs());
                    }
                }
                _ => {}
            }
        }
    }
    assert!(zs.len() > 5_000, "{} road points", zs.len());
    let rms = (zs.iter().map(|z| z * z).sum::<f64>() / zs.len() as f64).sqrt();
    let worst = zs.iter().copied().fold(0.0_f64, |a, z| a.max(z.abs()));
    // σ = 1.5 cm along the ray; its vertical part is smaller.
    assert!(rms < 0.012, "rms {rms}");
    assert!(worst < 0.08, "worst {worst}");
    assert!(curb_err < 0.08, "curb {curb_err}");
}

#[test]
fn truth_road_lidar_points_project_onto_road_pixels_of_the_truth_image() {
    let sim = static_drive();
    let cam = sim.rig.camera;
    let (mut on_road, mut total) = (0usize, 0usize);
    for k in [5_u64, 60, 130] {
        let scan = sim.scan(k);
        let frame = sim.frame(k, None).expect("renders");
        let camera_from_world = sim.world_from_camera(k).inverse();
        let times = scan.cloud.time_offset_s.as_ref().expect("time");
        for (i, p) in scan.cloud.points.iter().enumerate() {
            if scan.classes[i] != Class::Road {
                continue;
            }
            let w = to_world(&sim, k as f64 * 0.1, [p.x, p.y, p.z], times[i]);
            let c = camera_from_world * Point3::from(w);
            let Some((u, v)) = cam.project(&c.coords) else {
                continue;
            };
            let (u, v) = (u.round(), v.round());
            if u < 0.0 || v < 0.0 || u >= f64::from(cam.width) || v >= f64::from(cam.height) {
                continue;
            }
            total += 1;
            let px = v as usize * cam.width as usize + u as usize;
            if frame.truth[px] == Class::Road.id() {
                on_road += 1;
            }
        }
    }
    assert!(total > 3_000, "{total} projected road points");
    let share = on_road as f64 / total as f64;
    eprintln!("{on_road} of {total} projected truth-road points on road pixels ({share:.4})");
    assert!(share >= 0.99, "{on_road} of {total} = {share}");
}

#[test]
fn the_camera_sees_road_sky_and_sunlit_and_shadowed_ground() {
    let sim = static_drive();
    let f = sim.frame(10, None).expect("renders");
    let count = |c: Class| f.truth.iter().filter(|&&x| x == c.id()).count();
    let n = f.truth.len() as f64;
    assert!(
        count(Class::Road) as f64 / n > 0.2,
        "road {}",
        count(Class::Road)
    );
    assert!(count(Class::Sky) > 0 || count(Class::Building) > 0);
    assert!(
        f.stats.mean_luma > 40.0 && f.stats.mean_luma < 220.0,
        "{:?}",
        f.stats
    );
    // The shadow-blind model differs from the truth exactly on the strongly shadowed road.
    let changed = f
        .truth
        .iter()
        .zip(&f.shadow_blind)
        .filter(|(a, b)| a != b)
        .count();
    let expected = (f.stats.shadowed_road * count(Class::Road) as f64).round() as usize;
    assert_eq!(changed, expected);
}

#[test]
fn the_boundary_noise_model_errs_only_near_road_edges_with_the_documented_recall() {
    use roadtruth_simulator::camera::{BOUNDARY_FLIP, BOUNDARY_PX};
    let sim = static_drive();
    let f = sim.frame(10, None).expect("renders");
    let (w, h) = (
        sim.rig.camera.width as usize,
        sim.rig.camera.height as usize,
    );
    let road = Class::Road.id();
    let k = BOUNDARY_PX as i64;
    // Brute force, independent of the model's own dilation.
    let near_edge = |p: usize| {
        let (u, v) = ((p % w) as i64, (p / w) as i64);
        (-k..=k).any(|dv| {
            (-k..=k).any(|du| {
                let (x, y) = (u + du, v + dv);
                x >= 0
                    && y >= 0
                    && x < w as i64
                    && y < h as i64
                    && f.truth[y as usize * w + x as usize] != road
            })
        })
    };
    let (mut band, mut flipped, mut road_px) = (0usize, 0usize, 0usize);
    for p in 0..w * h {
        let (t, m) = (f.truth[p], f.boundary_noise[p]);
        if t == road {
            road_px += 1;
            if near_edge(p) {
                band += 1;
            }
        }
        if t != m {
            assert!(
                t == road && m == Class::Sidewalk.id(),
                "pixel {p}: {t} → {m}"
            );
            assert!(near_edge(p), "pixel {p} changed {k}+ px from any edge");
            flipped += 1;
        }
    }
    assert!(band > 1_000, "{band} road pixels near an edge");
    // Flips are Bernoulli(BOUNDARY_FLIP) over the band: within 5σ of the mean.
    let mean = BOUNDARY_FLIP * band as f64;
    let sigma = (band as f64 * BOUNDARY_FLIP * (1.0 - BOUNDARY_FLIP)).sqrt();
    assert!(
        (flipped as f64 - mean).abs() < 5.0 * sigma,
        "{flipped} flipped of {band}"
    );
    let recall = 1.0 - flipped as f64 / road_px as f64;
    let expected = 1.0 - mean / road_px as f64;
    eprintln!(
        "boundary_noise: band {band} of {road_px} road px, recall {recall:.4} (expected {expected:.4})"
    );
    assert!((recall - expected).abs() < 5.0 * sigma / road_px as f64);
    assert!((0.5..0.99).contains(&recall), "recall {recall}");
    // A pure function of (seed, frame, pixel): the same frame again gives the same labels.
    let again = sim.frame(10, None).expect("renders");
    assert_eq!(again.boundary_noise, f.boundary_noise);
}
