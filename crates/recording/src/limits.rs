//! Named caps on every length read from a file, checked before anything is allocated.
//!
//! A cap is also never larger than what the file itself can hold: readers check a declared
//! length against both `MAX_*` and the bytes that remain.

/// Largest ROS1 bag record header (field block) accepted.
pub const MAX_RECORD_HEADER_BYTES: u64 = 1 << 20;
/// Largest record data block (an uncompressed chunk or a message) accepted.
pub const MAX_RECORD_DATA_BYTES: u64 = 1 << 31;
/// Largest decompressed chunk accepted (bag or MCAP).
pub const MAX_CHUNK_BYTES: u64 = 1 << 31;
/// Largest single message payload accepted.
pub const MAX_MESSAGE_BYTES: u64 = 1 << 30;
/// Largest element count of one array inside a message (checked against the bytes left too).
pub const MAX_ARRAY_ELEMENTS: u64 = 1 << 28;
/// Largest string inside a message.
pub const MAX_STRING_BYTES: u64 = 1 << 20;
/// Largest side text file (metadata.yaml, calibration, KITTI text) read into memory.
pub const MAX_TEXT_FILE_BYTES: u64 = 64 << 20;
/// Largest number of points accepted in one cloud.
pub const MAX_POINTS_PER_CLOUD: u64 = 1 << 26;
/// Largest image dimension (width or height) accepted.
pub const MAX_IMAGE_DIMENSION: u32 = 1 << 15;
/// Chunks a reader keeps decompressed at once while merging into time order.
pub const MAX_CHUNKS_IN_FLIGHT: usize = 8;
