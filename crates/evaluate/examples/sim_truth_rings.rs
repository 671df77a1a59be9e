//! Diagnostics of a simulated drive's walk against the simulator's point truth: per scan, the
//! rings with road labels on points the simulator calls something else (wrong/road), and with
//! `RT_DUMP_RING=k` ring k's runs of (label, true class) with azimuth, position and height
//! above the fitted ground.
//!
//! `cargo run -p roadtruth-evaluate --example sim_truth_rings -- DRIVE.mcap FROM TO [params.toml]`

#![allow(clippy::print_stdout, reason = "reports its measurements")]
use roadtruth_pipeline::params::Params;
use roadtruth_pipeline::poses::{PoseTrack, StaticTransforms};
use roadtruth_pipeline::walk::label;
use roadtruth_pipeline::{scan, sensor};
use roadtruth_recording::{Payload, Recording};
use std::collections::HashMap;
use std::fmt::Write as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, path, from, to, ..] = args.as_slice() else {
        return Err("usage: sim_truth_rings DRIVE FROM TO [params.toml]".into());
    };
    let recording = Recording::open(path)?;
    let (from, to): (usize, usize) = (from.parse()?, to.parse()?);
    let mut poses = PoseTrack::new();
    let mut tf = StaticTransforms::new();
    let mut clouds = Vec::new();
    let mut truth: HashMap<i64, Vec<u8>> = HashMap::new();
    for m in recording.messages(&recording.select(&[])) {
        let m = m?;
        match m.payload {
            Payload::PointCloud(c) if &*m.topic == "/lidar/truth" => {
                truth.insert(
                    c.stamp.ns(),
                    c.points.iter().map(|p| p.intensity as u8).collect(),
                );
            }
            Payload::PointCloud(c) => clouds.push(c),
            Payload::Odometry(o) => {
                poses.push(o.stamp, o.pose);
            }
            Payload::Transforms(t) => t.iter().for_each(|t| tf.insert(t)),
            _ => {}
        }
    }
    let params: Params = match args.get(4) {
        Some(p) => toml::from_str(&std::fs::read_to_string(p)?)?,
        None => Params::default(),
    };
    for (k, cloud) in clouds.iter().enumerate().take(to).skip(from) {
        let base_from_lidar = tf.lookup("base_link", &cloud.frame_id).ok_or("no tf")?;
        let s = scan::process(cloud, &base_from_lidar, Some(&poses), &params)?;
        let rings = sensor::organise(cloud, &params.sensor)?;
        let Some(t) = truth.get(&cloud.stamp.ns()) else {
            continue;
        };
        let mut line = format!(
            "scan {k} seeds {} blocked {}:",
            s.walk.side_seeds, s.walk.rings_blocked
        );
        for (r, ring) in rings.rings.iter().enumerate().take(s.profile.ground_rings) {
            let (mut road, mut wrong) = (0, 0);
            for &i in ring {
                if s.labels[i as usize] == label::ROAD {
                    road += 1;
                    if t[i as usize] != 0 {
                        wrong += 1;
                    }
                }
            }
            if wrong > 0 {
                let _ = write!(line, " r{r} {wrong}/{road}");
            }
        }
        println!("{line}");
        if let Ok(r) = std::env::var("RT_DUMP_RING") {
            let r: usize = r.parse()?;
            let g = s.ground.as_ref().ok_or("no ground")?;
            let mut last = (255u8, 255u8);
            for &i in &rings.rings[r] {
                let p = s.points[i as usize];
                let key = (s.labels[i as usize], t[i as usize]);
                let az = rings.azimuth[i as usize].to_degrees();
                if key != last || (az > 5.0 && az < 20.0) {
                    println!(
                        "  az {:7.2} ({:6.2},{:6.2}) h {:6.3} label {} truth {}",
                        az,
                        p[0],
                        p[1],
                        g.height(p),
                        key.0,
                        key.1
                    );
                    last = key;
                }
            }
        }
    }
    Ok(())
}
