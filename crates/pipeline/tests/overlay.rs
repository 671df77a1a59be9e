//! The overlay triptych (SPEC §4 step 11): geometry, truth dots, prediction tint, text, JPEG.

#[path = "../../../tests/support/skip.rs"]
mod skip;

use std::path::PathBuf;

use image::{Rgb, RgbImage};
use roadtruth_pipeline::TruthImage;
use roadtruth_pipeline::overlay::{OverlayParams, encode_jpeg, panel_size, triptych};
use roadtruth_types::RoadMask;

fn grey(width: u32, height: u32) -> RgbImage {
    RgbImage::from_pixel(width, height, Rgb([128, 128, 128]))
}

fn set(truth: &mut TruthImage, u: u32, v: u32, value: u8) {
    truth.data[(v * truth.width + u) as usize] = value;
}

/// The mean absolute difference per channel of `a` (at `x` + offset) and `b` over a region;
/// `b` may be a panel-sized image (its columns are `x` modulo its width).
fn mean_abs_difference(
    a: &RgbImage,
    b: &RgbImage,
    xs: std::ops::Range<u32>,
    ys: std::ops::Range<u32>,
) -> f64 {
    let (mut sum, mut n) = (0u64, 0u64);
    for y in ys {
        for x in xs.clone() {
            let (pa, pb) = (a.get_pixel(x, y), b.get_pixel(x % b.width(), y));
            sum +=
                pa.0.iter()
                    .zip(pb.0)
                    .map(|(&u, v)| u64::from(u.abs_diff(v)))
                    .sum::<u64>();
            n += 3;
        }
    }
    sum as f64 / n.max(1) as f64
}

/// Pixels that differ between the same region of two images.
fn differing(a: &RgbImage, b: &RgbImage, x0: u32, x1: u32) -> usize {
    (0..a.height())
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
        .count()
}

#[test]
fn three_panels_of_the_scaled_image_sit_side_by_side_over_a_caption() {
    let p = OverlayParams::default();
    let rgb = grey(1242, 375);
    let out = triptych(&rgb, &TruthImage::new(1242, 375), None, "", "", &p);
    let (pw, ph) = panel_size(1242, 375, &p);
    assert_eq!((pw, ph), (640, 193));
    assert_eq!(out.width(), 3 * pw);
    assert!(out.width() <= p.max_width);
    assert!(
        out.height() > ph && out.height() < ph + 40,
        "{}",
        out.height()
    );
    // A small image is not scaled up.
    let small = triptych(
        &grey(320, 240),
        &TruthImage::new(320, 240),
        None,
        "",
        "",
        &p,
    );
    assert_eq!(small.width(), 960);
    // An empty image still gives a (tiny) triptych instead of a panic.
    let empty = triptych(
        &RgbImage::new(0, 0),
        &TruthImage::new(0, 0),
        None,
        "x",
        "y",
        &p,
    );
    assert_eq!(empty.width(), 3);
}

#[test]
fn lidar_truth_pixels_are_drawn_as_coloured_dots_in_the_second_panel() {
    let p = OverlayParams::default();
    let (w, h) = (320, 240);
    let mut truth = TruthImage::new(w, h);
    set(&mut truth, 100, 200, TruthImage::ROAD);
    set(&mut truth, 50, 150, TruthImage::NOT_ROAD);
    let out = triptych(&grey(w, h), &truth, None, "", "", &p);
    let panel2 = |x: u32, y: u32| *out.get_pixel(w + x, y);
    assert_eq!(panel2(100, 200), Rgb(p.road_color));
    assert_eq!(
        panel2(101, 201),
        Rgb(p.road_color),
        "a dot, not a lone pixel"
    );
    assert_eq!(panel2(50, 150), Rgb(p.non_road_color));
    let dimmed = (128.0 * p.dim).round() as u8;
    assert_eq!(
        panel2(200, 200),
        Rgb([dimmed; 3]),
        "unknown is the dimmed image"
    );
    // The camera panel is untouched there.
    assert_eq!(*out.get_pixel(100, 200), Rgb([128, 128, 128]));
}

#[test]
fn a_truth_image_of_another_size_is_mapped_onto_the_panel() {
    let p = OverlayParams::default();
    let mut truth = TruthImage::new(640, 480);
    set(&mut truth, 200, 400, TruthImage::ROAD);
    let out = triptych(&grey(320, 240), &truth, None, "", "", &p);
    assert_eq!(*out.get_pixel(320 + 100, 200), Rgb(p.road_color));
}

#[test]
fn predicted_road_is_tinted_and_ignored_pixels_darkened_in_the_third_panel() {
    let p = OverlayParams::default();
    let (w, h) = (320, 240);
    let mut mask = RoadMask::new(w, h);
    mask.data[(200 * w + 160) as usize] = RoadMask::ROAD;
    mask.data[(200 * w + 10) as usize] = RoadMask::IGNORED;
    let out = triptych(&grey(w, h), &TruthImage::new(w, h), Some(&mask), "", "", &p);
    let tinted = *out.get_pixel(2 * w + 160, 200);
    assert_ne!(tinted, Rgb([128, 128, 128]));
    // Blue tint: more blue than red.
    assert!(tinted.0[2] > tinted.0[0] + 50, "{tinted:?}");
    assert_eq!(*out.get_pixel(2 * w + 161, 200), Rgb([128, 128, 128]));
    assert!(out.get_pixel(2 * w + 10, 200).0[0] < 100);
}

#[test]
fn the_headline_is_written_on_the_prediction_panel_and_the_caption_below() {
    let p = OverlayParams::default();
    let (w, h) = (320, 240);
    let (rgb, truth, mask) = (grey(w, h), TruthImage::new(w, h), RoadMask::new(w, h));
    let blank = triptych(&rgb, &truth, Some(&mask), "", "", &p);
    let scored = triptych(&rgb, &truth, Some(&mask), "93.4 %", "", &p);
    let captioned = triptych(&rgb, &truth, Some(&mask), "", "frame 17  t 12.300 s", &p);
    let in_panel3 = differing(&blank, &scored, 2 * w, 3 * w);
    assert!(
        in_panel3 > 200,
        "{in_panel3} pixels changed by the headline"
    );
    assert_eq!(differing(&blank, &scored, 0, 2 * w), 0);
    // The caption changes only the strip under the panels.
    let strip_changed = (h..captioned.height())
        .flat_map(|y| (0..3 * w).map(move |x| (x, y)))
        .filter(|&(x, y)| captioned.get_pixel(x, y) != blank.get_pixel(x, y))
        .count();
    assert!(strip_changed > 100, "{strip_changed}");
    assert_eq!(
        differing(&blank, &captioned, 0, 3 * w) - strip_changed,
        0,
        "nothing above the strip"
    );
    // A long unscored reason is shrunk to fit its panel, and still drawn.
    let unscored = triptych(
        &rgb,
        &truth,
        None,
        "unscored: too few lidar road pixels",
        "",
        &p,
    );
    let none = triptych(&rgb, &truth, None, "", "", &p);
    assert!(differing(&none, &unscored, 2 * w, 3 * w) > 200);
}

#[test]
fn the_jpeg_decodes_back_to_the_triptych_size() {
    let p = OverlayParams::default();
    let out = triptych(
        &grey(400, 300),
        &TruthImage::new(400, 300),
        None,
        "88.0 %",
        "",
        &p,
    );
    let bytes = encode_jpeg(&out, p.jpeg_quality).expect("encodes");
    assert_eq!(&bytes[..2], &[0xFF, 0xD8], "JPEG SOI marker");
    let back = image::load_from_memory(&bytes).expect("decodes");
    assert_eq!((back.width(), back.height()), out.dimensions());
    // Quality 0 is clamped rather than rejected.
    assert!(encode_jpeg(&out, 0).is_ok());
}

fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    );
    dir.join("README.md").is_file().then_some(dir)
}

/// A real KITTI frame with a made-up truth and prediction (a trapezoid ahead of the car), so
/// the figure can be looked at: set ROADTRUTH_OVERLAY_DIR to keep the JPEG.
#[test]
fn a_kitti_frame_makes_a_readable_triptych() {
    let Some(data) = shared_data() else {
        skip::skip_or_fail("../shared/data not found (set ROADTRUTH_SHARED_DATA)");
        return;
    };
    let png = data.join("kitti/raw/2011_09_26_drive_0052_sync/image_02/data/0000000000.png");
    let rgb = image::open(&png).expect("the KITTI PNG decodes").to_rgb8();
    let (w, h) = rgb.dimensions();
    let mut truth = TruthImage::new(w, h);
    let mut mask = RoadMask::new(w, h);
    let half_width = |v: u32| f64::from(v.saturating_sub(200)) * 3.2;
    for v in 200..h {
        let hw = half_width(v);
        for u in 0..w {
            let off = (f64::from(u) - f64::from(w) / 2.0).abs();
            if off < hw * 0.95 {
                mask.data[(v * w + u) as usize] = RoadMask::ROAD;
            }
            // Lidar rings: every 12th row, every 4th column.
            if v % 12 == 0 && u % 4 == 0 {
                let value = if off < hw {
                    TruthImage::ROAD
                } else {
                    TruthImage::NOT_ROAD
                };
                set(&mut truth, u, v, value);
            }
        }
    }
    let p = OverlayParams::default();
    let caption = "frame 0  t 1317046775.668 s  kitti 2011_09_26_drive_0052";
    let out = triptych(&rgb, &truth, Some(&mask), "93.4 %", caption, &p);
    let (pw, ph) = panel_size(w, h, &p);
    assert_eq!((out.width(), pw), (1920, 640));
    let bytes = encode_jpeg(&out, p.jpeg_quality).expect("encodes");
    let back = image::load_from_memory(&bytes)
        .expect("the JPEG decodes")
        .to_rgb8();
    assert_eq!(back.dimensions(), out.dimensions());
    // Readable: the JPEG is the triptych up to a few grey levels.
    let jpeg_error = mean_abs_difference(&back, &out, 0..out.width(), 0..out.height());
    assert!(jpeg_error < 4.0, "JPEG error {jpeg_error:.2} grey levels");
    // Panel 1 is the camera frame, scaled (below its "camera" title).
    let camera = image::imageops::resize(&rgb, pw, ph, image::imageops::FilterType::Triangle);
    let camera_error = mean_abs_difference(&back, &camera, 0..pw, 30..ph);
    assert!(
        camera_error < 4.0,
        "camera panel vs the frame: {camera_error:.2} grey levels"
    );
    // Panel 2 shows the truth dots in their colours, road under the road rows only.
    let near = |c: &Rgb<u8>, want: [u8; 3]| {
        c.0.iter()
            .zip(want)
            .map(|(&a, b)| u32::from(a.abs_diff(b)))
            .sum::<u32>()
            < 60
    };
    let count = |want: [u8; 3], rows: std::ops::Range<u32>| {
        rows.flat_map(|y| (pw..2 * pw).map(move |x| (x, y)))
            .filter(|&(x, y)| near(back.get_pixel(x, y), want))
            .count()
    };
    let top_of_road = 200 * ph / h;
    let road_dots = count(p.road_color, top_of_road..ph);
    let non_road_dots = count(p.non_road_color, top_of_road..ph);
    assert!(road_dots > 2000, "{road_dots} road-dot pixels");
    assert!(non_road_dots > 500, "{non_road_dots} non-road-dot pixels");
    let above = count(p.road_color, 30..top_of_road.saturating_sub(3));
    assert!(above < 50, "{above} road-dot pixels above the lidar rows");
    // Panel 3 tints the predicted road (bottom centre) and leaves the sky as it is.
    let tint = back.get_pixel(2 * pw + pw / 2, ph - 10);
    assert!(
        i32::from(tint.0[2]) > i32::from(tint.0[0]) + 30,
        "the road ahead is tinted: {tint:?}"
    );
    let above_road = mean_abs_difference(
        &back,
        &camera,
        2 * pw + pw / 2..3 * pw,
        ph / 4..top_of_road - 5,
    );
    assert!(
        above_road < 4.0,
        "above the road the prediction panel is the frame: {above_road:.2} grey levels"
    );
    // The headline is written on panel 3 and the caption under the panels.
    let plain = triptych(&rgb, &truth, Some(&mask), "", "", &p);
    assert!(differing(&plain, &out, 2 * pw, 3 * pw) > 200, "no headline");
    let caption_pixels = (ph..out.height())
        .flat_map(|y| (0..3 * pw).map(move |x| (x, y)))
        .filter(|&(x, y)| out.get_pixel(x, y) != plain.get_pixel(x, y))
        .count();
    assert!(caption_pixels > 300, "{caption_pixels} caption pixels");
    if let Some(dir) = std::env::var_os("ROADTRUTH_OVERLAY_DIR") {
        std::fs::write(PathBuf::from(dir).join("kitti_triptych.jpg"), &bytes).expect("writable");
    }
}
