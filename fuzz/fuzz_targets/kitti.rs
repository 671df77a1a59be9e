#![no_main]
//! KITTI raw folders: the input is split at NUL bytes into the text and binary files of one
//! frame (oxts line, timestamps, the three calibration files, a velodyne scan).
#[path = "common.rs"]
mod common;

const FILES: [&str; 6] = [
    "oxts/data/0000000000.txt",
    "oxts/timestamps.txt",
    "calib_cam_to_cam.txt",
    "calib_velo_to_cam.txt",
    "calib_imu_to_velo.txt",
    "velodyne_points/data/0000000000.bin",
];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let dir = common::scratch("kitti");
    let _ = std::fs::remove_dir_all(&dir);
    for sub in ["oxts/data", "velodyne_points/data"] {
        let _ = std::fs::create_dir_all(dir.join(sub));
    }
    for (name, part) in FILES.iter().zip(data.split(|&b| b == 0)) {
        let _ = std::fs::write(dir.join(name), part);
    }
    common::read_all(&dir);
});
