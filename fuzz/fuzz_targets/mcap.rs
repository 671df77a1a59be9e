#![no_main]
//! MCAP reader (indexed and linear paths): the input follows the MCAP magic.
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut file = b"\x89MCAP0\r\n".to_vec();
    file.extend_from_slice(data);
    common::read_file(&file, "mcap");
});
