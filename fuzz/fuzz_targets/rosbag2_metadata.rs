#![no_main]
//! rosbag2 folders: the input is `metadata.yaml`, beside an empty storage file.
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let dir = common::scratch("rosbag2");
    let _ = std::fs::create_dir_all(&dir);
    if std::fs::write(dir.join("metadata.yaml"), data).is_ok() {
        common::read_all(&dir);
    }
});
