#![no_main]
//! Bare rosbag2 `.db3` files: whatever SQLite accepts must not break the reader.
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::read_file(data, "db3");
});
