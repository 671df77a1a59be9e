//! A short simulated drive read back through `roadtruth-recording`: topics, types, rates,
//! counts, and byte-identical output for the same seed.

use roadtruth_recording::Recording;
use roadtruth_recording::summary::{Summary, SummaryParams};
use roadtruth_simulator::drive::{Params, write_drive};
use roadtruth_simulator::output::Format;

fn short(seed: u64) -> Params {
    Params {
        seconds: 3.0,
        seed,
        width: 96,
        height: 60,
        camera_hz: 10.0,
        ..Params::default()
    }
}

#[test]
fn a_three_second_mcap_drive_reads_back_with_the_expected_topics_rates_and_counts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("drive.mcap");
    let summary = write_drive(&short(1), &path, Format::Mcap, &mut |_| {}).expect("written");
    assert_eq!(summary.scans, 30);
    assert_eq!(summary.frames, 30);
    let rec = Recording::open(&path).expect("opens");
    let s = Summary::of(&rec, SummaryParams::default()).expect("summary");
    let topic = |name: &str| {
        s.topics
            .iter()
            .find(|t| t.name == name)
            .unwrap_or_else(|| panic!("topic {name} missing: {:?}", s.topics))
    };
    let expect = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", 1, None),
        ("/tf", "tf2_msgs/msg/TFMessage", 150, Some(50.0)),
        ("/odom", "nav_msgs/msg/Odometry", 150, Some(50.0)),
        ("/truth/odom", "nav_msgs/msg/Odometry", 150, Some(50.0)),
        ("/imu/data", "sensor_msgs/msg/Imu", 300, Some(100.0)),
        ("/gnss/fix", "sensor_msgs/msg/NavSatFix", 3, Some(1.0)),
        (
            "/lidar/points",
            "sensor_msgs/msg/PointCloud2",
            30,
            Some(10.0),
        ),
        (
            "/lidar/truth",
            "sensor_msgs/msg/PointCloud2",
            30,
            Some(10.0),
        ),
        ("/camera/image_raw", "sensor_msgs/msg/Image", 30, Some(10.0)),
        (
            "/camera/camera_info",
            "sensor_msgs/msg/CameraInfo",
            30,
            Some(10.0),
        ),
        (
            "/segmentation/truth",
            "sensor_msgs/msg/Image",
            30,
            Some(10.0),
        ),
        (
            "/segmentation/shadow_blind",
            "sensor_msgs/msg/Image",
            30,
            Some(10.0),
        ),
        (
            "/segmentation/overexposure_blind",
            "sensor_msgs/msg/Image",
            30,
            Some(10.0),
        ),
        (
            "/segmentation/boundary_noise",
            "sensor_msgs/msg/Image",
            30,
            Some(10.0),
        ),
    ];
    assert_eq!(s.topics.len(), expect.len());
    for (name, ty, count, rate) in expect {
        let t = topic(name);
        assert_eq!(t.message_type, ty, "{name}");
        assert_eq!(t.count, count, "{name}");
        assert!(t.decodable, "{name}");
        if let Some(r) = rate {
            let got = t.rate_hz.expect("a rate");
            assert!((got - r).abs() < 1e-6 * r, "{name}: {got} Hz");
        }
    }
    let cloud = topic("/lidar/points").cloud.clone().expect("cloud facts");
    assert!(cloud.has_ring && cloud.has_time);
    assert_eq!(cloud.rings, 16);
    let img = topic("/camera/image_raw")
        .image
        .clone()
        .expect("image facts");
    assert_eq!(
        (img.width, img.height, img.encoding.as_str()),
        (96, 60, "rgb8")
    );
    assert!(s.roles.lidar.is_some() && s.roles.camera.is_some() && s.roles.gnss.is_some());
    assert_eq!(s.gnss_fixes, 3);
}

#[test]
fn a_bag_drive_reads_back_with_ros1_types() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("drive.bag");
    write_drive(&short(1), &path, Format::Bag, &mut |_| {}).expect("written");
    let rec = Recording::open(&path).expect("opens");
    let s = Summary::of(&rec, SummaryParams::default()).expect("summary");
    assert_eq!(s.format, "ros1_bag");
    let points = s
        .topics
        .iter()
        .find(|t| t.name == "/lidar/points")
        .expect("points");
    assert_eq!(points.message_type, "sensor_msgs/PointCloud2");
    assert_eq!(points.count, 30);
    assert!(s.topics.iter().all(|t| t.decodable), "{:?}", s.topics);
    assert_eq!(s.message_count, 1 + 150 * 3 + 300 + 3 + 30 * 8);
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_does_not() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |seed: u64, name: &str, format: Format| {
        let path = dir.path().join(name);
        let p = Params {
            seconds: 1.0,
            ..short(seed)
        };
        write_drive(&p, &path, format, &mut |_| {}).expect("written");
        std::fs::read(&path).expect("read back")
    };
    for format in [Format::Mcap, Format::Bag] {
        let a = run(5, "a", format);
        let b = run(5, "b", format);
        let c = run(6, "c", format);
        assert!(a == b, "{format:?}: same seed, different bytes");
        assert!(a != c, "{format:?}: another seed, same bytes");
    }
}
