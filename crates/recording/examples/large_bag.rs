//! Writes an uncompressed ROS1 bag of about `GB` gigabytes of KITTI-sized clouds (114k points,
//! 1.8 MB each, 10 Hz) with the project's `BagWriter`, streaming, for checking that reading a
//! recording far larger than memory keeps a small resident set:
//!
//! ```text
//! cargo run --release -p roadtruth-recording --example large_bag -- target/large.bag 10
//! /usr/bin/time -v target/release/examples/bench_read target/large.bag --typed
//! ```
#![allow(
    clippy::print_stdout,
    reason = "a command-line example reports what it wrote"
)]

use std::io::BufWriter;

use roadtruth_recording::Encoding;
use roadtruth_recording::encode::{self, WireWriter};
use roadtruth_recording::ros1::{BagWriter, BagWriterOptions};
use roadtruth_types::{PointCloud, PointXyzi, Stamp};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: large_bag OUT.bag [GB]")?;
    let gb: f64 = args.next().map_or(Ok(10.0), |s| s.parse())?;
    let points = 114_000usize;
    let clouds = (gb * 1e9 / (points as f64 * 16.0)).ceil() as usize;
    let file = std::fs::File::create(&out)?;
    let mut bag = BagWriter::new(
        BufWriter::with_capacity(1 << 22, file),
        BagWriterOptions::default(),
    )?;
    let conn = bag.add_connection("/velodyne_points", "sensor_msgs/PointCloud2", "*", "");
    let mut cloud = PointCloud {
        frame_id: "velodyne".into(),
        points: vec![PointXyzi::default(); points],
        ..PointCloud::default()
    };
    for i in 0..clouds {
        // A sweep that changes a little every frame, so no two clouds share bytes.
        for (k, p) in cloud.points.iter_mut().enumerate() {
            let a = (k as f32) * 0.000_055 + i as f32 * 1e-4;
            *p = PointXyzi {
                x: 20.0 * a.cos(),
                y: 20.0 * a.sin(),
                z: -1.7 + (k % 64) as f32 * 0.05,
                intensity: (k % 256) as f32,
            };
        }
        cloud.stamp = Stamp(1_600_000_000_000_000_000 + i as i64 * 100_000_000);
        let bytes = encode::to_bytes(Encoding::Ros1, |w: &mut dyn WireWriter| {
            encode::point_cloud2(w, &cloud);
        });
        bag.write(conn, cloud.stamp, &bytes)?;
    }
    bag.finish()?;
    println!("{out}: {clouds} clouds of {points} points");
    Ok(())
}
