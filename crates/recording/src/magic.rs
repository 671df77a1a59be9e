//! The magic bytes that name a recording's container, and how a file's first bytes are shown
//! when they name none (the CLI's `inspect`/`eval` and the server's upload refusal use the same
//! text).

use std::fmt::Write as _;

/// A ROS1 bag, format 2.0.
pub const ROS1: &[u8] = b"#ROSBAG V2.0\n";
/// An MCAP file.
pub const MCAP: &[u8] = b"\x89MCAP0\r\n";
/// An SQLite database (a rosbag2 `.db3`).
pub const SQLITE: &[u8] = b"SQLite format 3\0";

/// The formats the readers open by content, by name.
pub const MAGICS: [(&str, &[u8]); 3] = [
    ("ROS1 bag", ROS1),
    ("MCAP", MCAP),
    ("SQLite (rosbag2 .db3)", SQLITE),
];

/// How many first bytes [`show_bytes`] shows.
pub const SHOWN_BYTES: usize = 8;

/// A file's first bytes (at most [`SHOWN_BYTES`]) as hex and as ASCII, e.g.
/// `0x50 0x4b 0x03 0x04 0x68 0x65 0x6c 0x6c ("PK..hell")`; bytes that are not printable ASCII
/// are `.` in the quoted part.
#[must_use]
pub fn show_bytes(head: &[u8]) -> String {
    let shown = &head[..head.len().min(SHOWN_BYTES)];
    let mut text = String::new();
    for b in shown {
        let _ = write!(text, "0x{b:02x} ");
    }
    text.push_str("(\"");
    text.extend(shown.iter().map(|&b| {
        if b.is_ascii_graphic() || b == b' ' {
            char::from(b)
        } else {
            '.'
        }
    }));
    text.push_str("\")");
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zip_head_is_shown_as_hex_with_0x_and_as_ascii() {
        assert_eq!(
            show_bytes(b"PK\x03\x04hello world"),
            "0x50 0x4b 0x03 0x04 0x68 0x65 0x6c 0x6c (\"PK..hell\")"
        );
        assert_eq!(show_bytes(b"\x00"), "0x00 (\".\")");
    }
}
