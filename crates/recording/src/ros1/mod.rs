//! ROS1 bag v2.0: a sans-IO record parser (`record.rs`), an mmap reader ([`Ros1Bag`]) and a
//! writer for fixtures and benchmarks ([`BagWriter`]).
//!
//! The reader uses the bag's index (connection and chunk info records at `index_pos`) and falls
//! back to a linear scan of every record when the index is missing or unusable, as it is in a
//! bag whose recorder was killed.

mod reader;
mod record;
mod writer;

pub use reader::Ros1Bag;
pub use writer::{BagWriter, BagWriterOptions};

/// How the records of a chunk are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Stored as is (`compression=none`).
    #[default]
    None,
    /// bzip2 (`compression=bz2`).
    Bz2,
    /// The LZ4 frame format that roslz4 writes (`compression=lz4`).
    Lz4,
}

impl Compression {
    /// The value of the chunk record's `compression` field.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Bz2 => "bz2",
            Self::Lz4 => "lz4",
        }
    }
}
