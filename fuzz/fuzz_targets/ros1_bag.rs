#![no_main]
//! ROS1 bag reader: the input follows the `#ROSBAG V2.0` magic.
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut file = b"#ROSBAG V2.0\n".to_vec();
    file.extend_from_slice(data);
    common::read_file(&file, "bag");
});
