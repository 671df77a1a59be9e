//! Label folders: frames find their PNG by stamp or KITTI index; 8- and 16-bit grey are class
//! ids; a colour label PNG is refused with a message saying so.

use roadtruth_segmentation::{LabelDir, LabelRule, RoadMask};
use roadtruth_types::Stamp;

#[test]
fn a_frame_finds_its_png_by_stamp_then_by_10_or_6_digit_index() {
    let dir = tempfile::tempdir().expect("tempdir");
    let grey = image::GrayImage::from_raw(2, 1, vec![0, 7]).expect("image");
    grey.save(dir.path().join("1700000000123456789.png"))
        .expect("save");
    grey.save(dir.path().join("0000000004.png")).expect("save");
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(2, 1, vec![0u16, 300])
        .expect("image")
        .save(dir.path().join("000009.png"))
        .expect("save");
    std::fs::write(dir.path().join("notes.txt"), "not a label").expect("write");
    let labels = LabelDir::open(dir.path()).expect("open");
    assert_eq!(labels.len(), 3);
    let rule = LabelRule::default();
    let by_stamp = labels
        .mask_for(99, Stamp::from_ns(1_700_000_000_123_456_789), &rule)
        .expect("reads")
        .expect("found by stamp");
    assert_eq!(by_stamp.data, vec![RoadMask::ROAD, RoadMask::NOT_ROAD]);
    assert!(
        labels
            .mask_for(4, Stamp::from_ns(1), &rule)
            .expect("reads")
            .is_some()
    );
    let sixteen = LabelRule {
        road_ids: vec![300],
        ignore_ids: vec![0],
    };
    let m = labels
        .mask_for(9, Stamp::from_ns(1), &sixteen)
        .expect("reads")
        .expect("found");
    assert_eq!(m.data, vec![RoadMask::IGNORED, RoadMask::ROAD]);
    assert!(
        labels
            .mask_for(5, Stamp::from_ns(1), &rule)
            .expect("reads")
            .is_none()
    );
}

#[test]
fn a_colour_label_png_is_an_error_that_says_it_is_not_class_ids() {
    let dir = tempfile::tempdir().expect("tempdir");
    image::RgbImage::from_pixel(2, 2, image::Rgb([128, 64, 128]))
        .save(dir.path().join("0000000000.png"))
        .expect("save");
    let labels = LabelDir::open(dir.path()).expect("open");
    let msg = labels
        .mask_for(0, Stamp::from_ns(0), &LabelRule::default())
        .expect_err("colour")
        .to_string();
    assert!(
        msg.contains("0000000000.png") && msg.contains("not a grey image of class ids"),
        "{msg}"
    );
}
