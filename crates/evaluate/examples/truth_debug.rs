//! Diagnostics of one KITTI scan's walk: per ground ring, its range ahead, its height above the
//! fitted ground, and what the walk labelled within ±40° of straight ahead.
//!
//! `cargo run -p roadtruth-evaluate --example truth_debug -- DRIVE [scan] [base frame]`

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use roadtruth_pipeline::params::Params;
use roadtruth_pipeline::poses::{PoseTrack, StaticTransforms};
use roadtruth_pipeline::walk::label;
use roadtruth_pipeline::{scan, sensor};
use roadtruth_recording::{Payload, Recording};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: truth_debug DRIVE [scan] [base frame (imu_link)]")?;
    let which: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let base = args.get(3).map_or("imu_link", String::as_str);
    let recording = Recording::open(path)?;
    let mut poses = PoseTrack::new();
    let mut tf = StaticTransforms::new();
    let mut clouds = Vec::new();
    for m in recording.messages(&recording.select(&[])) {
        match m?.payload {
            Payload::PointCloud(c) => clouds.push(c),
            Payload::Odometry(o) => {
                poses.push(o.stamp, o.pose);
            }
            Payload::Transforms(t) => t.iter().for_each(|t| tf.insert(t)),
            _ => {}
        }
    }
    let params = Params::default();
    let cloud = clouds.get(which).ok_or("no such scan")?;
    let base_from_lidar = tf.lookup(base, &cloud.frame_id).ok_or("no tf")?;
    let s = scan::process(cloud, &base_from_lidar, Some(&poses), &params)?;
    let rings = sensor::organise(cloud, &params.sensor)?;
    let g = s.ground.ok_or("no ground")?;
    println!(
        "walk {:?}; ground {:.3} m up, tilt {:.2}°, support {:.2}; path {:?} forward {:?} lane {:?}",
        s.walk,
        g.sensor_height_m(),
        g.tilt_deg(),
        g.support,
        s.path_source,
        s.forward_source,
        s.ego_lane_coverage
    );
    for (k, ring) in rings.rings.iter().enumerate().take(s.profile.ground_rings) {
        // Straight ahead: the point nearest azimuth 0.
        let ahead = ring.iter().min_by(|&&a, &&b| {
            rings.azimuth[a as usize]
                .abs()
                .total_cmp(&rings.azimuth[b as usize].abs())
        });
        let Some(&a) = ahead else { continue };
        let p = s.points[a as usize];
        let (mut road, mut non, mut unk, mut rem) = (0, 0, 0, 0);
        let mut road_az = (f32::INFINITY, f32::NEG_INFINITY);
        for &i in ring {
            let az = rings.azimuth[i as usize].to_degrees();
            if az.abs() > 40.0 {
                continue;
            }
            match s.labels[i as usize] {
                label::ROAD => {
                    road += 1;
                    road_az = (road_az.0.min(az), road_az.1.max(az));
                }
                label::NOT_ROAD => non += 1,
                label::REMOVED => rem += 1,
                _ => unk += 1,
            }
        }
        println!(
            "ring {k:2} el {:6.2}: ahead r {:5.2} h {:6.3} lab {} | ±40°: road {road:4} ({:.1}…{:.1}°) non {non:4} unknown {unk:4} removed {rem}",
            rings.elevation_deg[k],
            p[0].hypot(p[1]),
            g.height(p),
            s.labels[a as usize],
            road_az.0,
            road_az.1
        );
    }
    Ok(())
}
