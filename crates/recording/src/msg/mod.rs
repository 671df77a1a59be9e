//! Typed decoders of the ROS messages roadtruth reads, for both wire formats.
//!
//! Each message type lives in its own file and is written once, generic over [`wire::Wire`]
//! (ROS1 serialization or CDR), so the two encodings cannot drift apart.

use std::sync::Arc;

use crate::source::Encoding;
use crate::stream::Payload;
use crate::velodyne::Calibration;

/// Why one message payload did not decode. Offsets are inside the payload.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The payload ends before a field.
    #[error(
        "payload truncated: {field} at payload offset {offset} needs {needed} bytes, {available} remain"
    )]
    Truncated {
        field: &'static str,
        offset: usize,
        needed: usize,
        available: usize,
    },
    /// A length or count is over its cap.
    #[error("{field} at payload offset {offset} declares {declared}, over the cap of {limit}")]
    TooLarge {
        field: &'static str,
        offset: usize,
        declared: u64,
        limit: u64,
    },
    /// A field holds a value that makes the message inconsistent.
    #[error("{field}: {what}")]
    Invalid { field: &'static str, what: String },
    /// roadtruth has no decoder for this type.
    #[error("no decoder for message type {0}")]
    UnsupportedType(String),
    /// The channel's encoding cannot carry this type.
    #[error("message type {message_type} cannot be decoded from {encoding:?}")]
    UnsupportedEncoding {
        message_type: String,
        encoding: Encoding,
    },
}

/// Settings decoders need beyond the bytes.
#[derive(Debug, Clone)]
pub struct DecodeOptions {
    /// Laser calibration for velodyne_msgs/VelodyneScan.
    pub velodyne: Arc<Calibration>,
}

/// Decodes one payload of `message_type` in `encoding`. `topic` decides `/tf_static`.
pub fn decode(
    message_type: &str,
    encoding: Encoding,
    topic: &str,
    bytes: &[u8],
    options: &DecodeOptions,
) -> Result<Payload, DecodeError> {
    let _ = (encoding, topic, bytes, options);
    Err(DecodeError::UnsupportedType(message_type.to_owned()))
}

/// Reads only the std_msgs/Header of a payload, if the type has one.
#[must_use]
pub fn header(
    message_type: &str,
    encoding: Encoding,
    bytes: &[u8],
) -> Option<roadtruth_types::Header> {
    let _ = (message_type, encoding, bytes);
    None
}
