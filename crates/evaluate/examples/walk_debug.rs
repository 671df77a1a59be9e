//! Diagnostics of the road walk on a simulated drive: per scan, how many rings were walked, why
//! the walks stopped, and how the point labels compare with `/lidar/truth`.
//!
//! `cargo run -p roadtruth-evaluate --example walk_debug -- drive.mcap [every]`

#![allow(clippy::print_stdout, reason = "reports its measurements")]

use std::collections::BTreeMap;

use roadtruth_pipeline::params::Params;
use roadtruth_pipeline::poses::{PoseTrack, StaticTransforms};
use roadtruth_pipeline::scan;
use roadtruth_pipeline::walk::label;
use roadtruth_recording::{Payload, Recording};
use roadtruth_types::PointCloud;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).ok_or("usage: walk_debug DRIVE [every]")?;
    let every: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let recording = Recording::open(path)?;
    let lidar = std::env::var("LIDAR").unwrap_or_else(|_| "/lidar/points".into());
    let base = std::env::var("BASE").unwrap_or_else(|_| "base_link".into());
    let selected = recording.select(&[lidar.as_str(), "/lidar/truth", "/odom", "/tf_static"]);
    let mut poses = PoseTrack::new();
    let mut tf = StaticTransforms::new();
    let mut clouds: Vec<PointCloud> = Vec::new();
    let mut truth: BTreeMap<i64, PointCloud> = BTreeMap::new();
    for m in recording.messages(&selected) {
        let m = m?;
        match (&*m.topic, m.payload) {
            (t, Payload::PointCloud(c)) if t == lidar => clouds.push(c),
            ("/lidar/truth", Payload::PointCloud(c)) => {
                truth.insert(c.stamp.ns(), c);
            }
            (_, Payload::Odometry(o)) => {
                poses.push(o.stamp, o.pose);
            }
            (_, Payload::Transforms(t)) => t.iter().for_each(|t| tf.insert(t)),
            _ => {}
        }
    }
    let params = Params::default();
    let (mut road_ok, mut road_n, mut non_ok, mut non_n) = (0usize, 0usize, 0usize, 0usize);
    for (k, cloud) in clouds.iter().enumerate() {
        let base_from_lidar = tf.lookup(&base, &cloud.frame_id).ok_or("no tf")?;
        let s = scan::process(cloud, &base_from_lidar, Some(&poses), &params)?;
        let Some(t) = truth.get(&cloud.stamp.ns()) else {
            continue;
        };
        let (mut ro, mut rn, mut no, mut nn) = (0, 0, 0, 0);
        let mut wrong: BTreeMap<u32, (usize, f32, f32)> = BTreeMap::new();
        let mut wrong_non: BTreeMap<i32, usize> = BTreeMap::new();
        for (l, p) in s.labels.iter().zip(&t.points) {
            let road = p.intensity == 0.0;
            match *l {
                label::ROAD => {
                    rn += 1;
                    ro += usize::from(road);
                    if !road {
                        let e = wrong.entry(p.intensity as u32).or_insert((0, 0.0, 0.0));
                        e.0 += 1;
                        e.1 = p.x.hypot(p.y);
                        e.2 = p.y.atan2(p.x).to_degrees();
                    }
                }
                label::NOT_ROAD => {
                    nn += 1;
                    no += usize::from(!road);
                    if road {
                        *wrong_non
                            .entry((p.y.atan2(p.x).to_degrees() / 20.0).round() as i32 * 20)
                            .or_default() += 1;
                    }
                }
                _ => {}
            }
        }
        road_ok += ro;
        road_n += rn;
        non_ok += no;
        non_n += nn;
        if k % every == 0 || (ro as f64) < 0.99 * rn as f64 {
            println!(
                "scan {k:4} t {:.1}: rings {} blocked {} stops [angle curb gap len met] {:?} removed {} | road {rn} ({:.3} true) non-road {nn} ({:.3} true)",
                cloud.stamp.seconds_since(clouds[0].stamp),
                s.walk.rings_walked,
                s.walk.rings_blocked,
                s.walk.stops,
                s.outliers_removed,
                ro as f64 / rn.max(1) as f64,
                no as f64 / nn.max(1) as f64,
            );
            println!("    road labels on (class: count, range, azimuth) {wrong:?}");
            println!("    non-road labels on road by azimuth {wrong_non:?}");
        }
    }
    println!(
        "all: road {road_n} ({:.4} true), non-road {non_n} ({:.4} true)",
        road_ok as f64 / road_n.max(1) as f64,
        non_ok as f64 / non_n.max(1) as f64
    );
    Ok(())
}
