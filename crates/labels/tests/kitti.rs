//! Real data: the labels exported from the KITTI raw excerpt (drive 0052, HDL-64E) against
//! Patchwork++, a published ground segmenter roadtruth did not write: what is labelled road
//! (40) in the reference scans must be ground for it.

#![allow(
    clippy::print_stdout,
    clippy::print_stderr,
    reason = "reports its measurements and skips"
)]

#[path = "../../pipeline/tests/support/patchwork.rs"]
mod patchwork;
#[path = "../../../tests/support/skip.rs"]
mod skip;
use skip::skip_or_fail;

use std::path::{Path, PathBuf};

use roadtruth_labels::{LabelOptions, export};

const DRIVE: &str = "kitti/raw/2011_09_26_drive_0052_sync";

/// Where the overlays go for a person to look at (the target folder, never the repository).
fn overlay_dir() -> PathBuf {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    tmp.parent().unwrap_or(&tmp).join("labels-overlays")
}

/// The image with its label drawn over it: road magenta, non-road red, each labelled pixel
/// grown to a 5 px square so the sparse lidar pixels can be seen.
fn overlay(image: &Path, label: &Path, out: &Path) {
    let mut rgb = image::open(image).expect("image").into_rgb8();
    let label = image::open(label).expect("label").into_luma8();
    assert_eq!(
        rgb.dimensions(),
        label.dimensions(),
        "label and image sizes"
    );
    let (w, h) = label.dimensions();
    for (x, y, l) in label.enumerate_pixels() {
        let colour = match l.0[0] {
            0 => [255u8, 0, 255],
            1 => [255, 0, 0],
            _ => continue,
        };
        for v in y.saturating_sub(2)..(y + 3).min(h) {
            for u in x.saturating_sub(2)..(x + 3).min(w) {
                let p = rgb.get_pixel_mut(u, v);
                for (channel, &tint) in p.0.iter_mut().zip(&colour) {
                    *channel = ((u16::from(*channel) + 2 * u16::from(tint)) / 3) as u8;
                }
            }
        }
    }
    rgb.save(out).expect("overlay saved");
}

fn read_u32(path: &Path) -> Vec<u32> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

#[test]
fn kitti_points_labelled_road_are_ground_for_patchwork() {
    let Some(drive) = skip::shared_data(DRIVE) else {
        return;
    };
    let Some(py) = patchwork::python() else {
        skip_or_fail("no Python (set ROADTRUTH_PYTHON or run scripts/setup.sh)");
        return;
    };
    if !patchwork::has_patchwork(&py) {
        skip_or_fail(format_args!(
            "{} cannot import pypatchworkpp (pip install -r scripts/requirements.txt)",
            py.display()
        ));
        return;
    }
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("dataset");
    let options = LabelOptions {
        points: true,
        ..LabelOptions::new(out.clone())
    };
    let mut written = Vec::new();
    let card = export(&drive, &options, &mut |f| {
        if f.skipped.is_none() {
            written.push(f.index);
        }
    })
    .expect("exported");
    println!(
        "{} frames, {} written, skipped {:?}",
        card.frames_total, card.frames_written, card.frames_skipped
    );
    assert!(written.len() >= 5, "{card:?}");

    let scans: Vec<PathBuf> = written
        .iter()
        .map(|i| out.join(format!("points/lidar/{i:010}.bin")))
        .collect();
    let ground = patchwork::ground_labels(&scans, tmp.path())
        .unwrap_or_else(|e| panic!("Patchwork++ reference failed: {e}"));
    let (mut road_all, mut ground_all) = (0usize, 0usize);
    for ((index, scan), ground) in written.iter().zip(&scans).zip(&ground) {
        let labels = read_u32(&scan.with_extension("label"));
        assert_eq!(labels.len(), ground.len(), "frame {index}");
        let road: Vec<usize> = (0..labels.len())
            .filter(|&i| labels[i] & 0xFFFF == 40)
            .collect();
        let on_ground = road.iter().filter(|&&i| ground[i] == 1).count();
        let curb = labels.iter().filter(|&&l| l & 0xFFFF == 48).count();
        println!(
            "frame {index}: {} points, {} labelled road, {:.2} % of them ground for Patchwork++; {curb} labelled curb/sidewalk",
            labels.len(),
            road.len(),
            on_ground as f64 / road.len().max(1) as f64 * 100.0
        );
        road_all += road.len();
        ground_all += on_ground;
    }
    let share = ground_all as f64 / road_all as f64 * 100.0;
    println!("all frames: {road_all} road points, {share:.2} % ground for Patchwork++");
    assert!(road_all > 10_000, "{road_all}");
    assert!(share >= 97.0, "{share:.2} % of the road points are ground");

    let dir = overlay_dir();
    std::fs::create_dir_all(&dir).expect("overlay dir");
    for i in written.iter().step_by(3) {
        let name = format!("{i:010}.png");
        overlay(
            &out.join("images").join(&name),
            &out.join("labels").join(&name),
            &dir.join(format!("kitti-{name}")),
        );
    }
    println!("overlays in {}", dir.display());
}
