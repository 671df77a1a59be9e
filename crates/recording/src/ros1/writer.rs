//! Writes ROS1 bag v2.0 files, for test fixtures, fuzz seeds and benchmarks.
//!
//! The layout is rosbag's: magic, a bag header record padded to 4096 bytes, chunks each
//! followed by one index data record per connection, then the index (connection records and
//! chunk info records) whose position is patched into the bag header at the end. Memory is
//! bounded by one chunk: records are buffered until the chunk reaches its size threshold.

use std::collections::BTreeMap;
use std::io::{self, Seek, SeekFrom, Write};

use roadtruth_types::Stamp;

use crate::ros1::Compression;
use crate::ros1::record::{MAGIC, op};

/// rosbag pads the bag header record to this many bytes so it can be rewritten in place.
const BAG_HEADER_RECORD_BYTES: usize = 4096;

/// How a [`BagWriter`] lays out chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BagWriterOptions {
    /// Compression of every chunk.
    pub compression: Compression,
    /// A chunk is closed once its uncompressed records reach this many bytes.
    pub chunk_threshold: usize,
}

impl Default for BagWriterOptions {
    /// Uncompressed chunks of 768 KiB, rosbag's default threshold.
    fn default() -> Self {
        Self {
            compression: Compression::None,
            chunk_threshold: 768 * 1024,
        }
    }
}

struct Connection {
    topic: String,
    /// The connection header fields (record data of the connection record).
    header: Vec<u8>,
    /// Its connection record was written into a chunk already.
    announced: bool,
}

struct ChunkInfo {
    pos: u64,
    start: [u8; 8],
    end: [u8; 8],
    counts: Vec<(u32, u32)>,
}

/// Streams a bag to any `Write + Seek`. The bag starts at the writer's position when created;
/// the offsets inside it are relative to that position.
pub struct BagWriter<W: Write + Seek> {
    out: W,
    /// Stream position of the magic.
    origin: u64,
    /// Bytes written since the magic.
    pos: u64,
    options: BagWriterOptions,
    connections: Vec<Connection>,
    chunk: Vec<u8>,
    /// Per connection of the open chunk: (time, offset in the chunk) of each message.
    chunk_index: BTreeMap<u32, Vec<([u8; 8], u32)>>,
    chunk_range: Option<(Stamp, Stamp)>,
    chunk_infos: Vec<ChunkInfo>,
}

impl<W: Write + Seek> std::fmt::Debug for BagWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("pos", &self.pos)
            .field("options", &self.options)
            .field("connections", &self.connections.len())
            .field("chunks", &self.chunk_infos.len())
            .finish_non_exhaustive()
    }
}

fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    let len = (name.len() + 1 + value.len()) as u32;
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn invalid(what: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, what)
}

/// A stamp as ROS time bytes (u32 seconds, u32 nanoseconds).
fn ros_time(t: Stamp) -> io::Result<[u8; 8]> {
    let sec = u32::try_from(t.ns().div_euclid(1_000_000_000)).map_err(|_| {
        invalid(format!(
            "stamp {t} is outside the u32-seconds range of ROS time"
        ))
    })?;
    let nsec = t.ns().rem_euclid(1_000_000_000) as u32;
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&sec.to_le_bytes());
    b[4..].copy_from_slice(&nsec.to_le_bytes());
    Ok(b)
}

fn u32_len(n: usize, what: &str) -> io::Result<u32> {
    u32::try_from(n).map_err(|_| invalid(format!("{what} of {n} bytes does not fit a bag record")))
}

impl<W: Write + Seek> BagWriter<W> {
    /// Starts a bag: writes the magic and a placeholder bag header.
    pub fn new(mut out: W, options: BagWriterOptions) -> io::Result<Self> {
        let origin = out.stream_position()?;
        out.write_all(MAGIC)?;
        out.write_all(&bag_header(0, 0, 0))?;
        Ok(Self {
            out,
            origin,
            pos: (MAGIC.len() + BAG_HEADER_RECORD_BYTES) as u64,
            options,
            connections: Vec::new(),
            chunk: Vec::new(),
            chunk_index: BTreeMap::new(),
            chunk_range: None,
            chunk_infos: Vec::new(),
        })
    }

    /// Declares a connection (a topic with its type) and returns its id for [`Self::write`].
    pub fn add_connection(
        &mut self,
        topic: &str,
        message_type: &str,
        md5sum: &str,
        definition: &str,
    ) -> u32 {
        let mut header = Vec::new();
        field(&mut header, "topic", topic.as_bytes());
        field(&mut header, "type", message_type.as_bytes());
        field(&mut header, "md5sum", md5sum.as_bytes());
        field(&mut header, "message_definition", definition.as_bytes());
        self.connections.push(Connection {
            topic: topic.to_owned(),
            header,
            announced: false,
        });
        (self.connections.len() - 1) as u32
    }

    /// Appends one serialized message of connection `conn` logged at `time`.
    pub fn write(&mut self, conn: u32, time: Stamp, data: &[u8]) -> io::Result<()> {
        let time_bytes = ros_time(time)?;
        let data_len = u32_len(data.len(), "message")?;
        let Some(connection) = self.connections.get_mut(conn as usize) else {
            return Err(invalid(format!("connection {conn} was never added")));
        };
        // Like rosbag, a connection's record goes into the first chunk that uses it, so a bag
        // cut off before its index still says what its messages are.
        if !connection.announced {
            connection.announced = true;
            let header = connection_record_header(conn, &connection.topic);
            record(&mut self.chunk, &header, &connection.header);
        }
        let offset = u32_len(self.chunk.len(), "chunk")?;
        let mut header = Vec::with_capacity(40);
        field(&mut header, "op", &[op::MESSAGE_DATA]);
        field(&mut header, "conn", &conn.to_le_bytes());
        field(&mut header, "time", &time_bytes);
        self.chunk
            .extend_from_slice(&(header.len() as u32).to_le_bytes());
        self.chunk.extend_from_slice(&header);
        self.chunk.extend_from_slice(&data_len.to_le_bytes());
        self.chunk.extend_from_slice(data);
        self.chunk_index
            .entry(conn)
            .or_default()
            .push((time_bytes, offset));
        self.chunk_range = Some(match self.chunk_range {
            None => (time, time),
            Some((s, e)) => (s.min(time), e.max(time)),
        });
        if self.chunk.len() >= self.options.chunk_threshold {
            self.flush_chunk()?;
        }
        Ok(())
    }

    /// Writes the open chunk and its index data records.
    fn flush_chunk(&mut self) -> io::Result<()> {
        let Some((start, end)) = self.chunk_range.take() else {
            return Ok(());
        };
        let size = u32_len(self.chunk.len(), "chunk")?;
        let compression = self.options.compression;
        let stored = match compression {
            Compression::None => std::mem::take(&mut self.chunk),
            Compression::Bz2 => {
                let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
                enc.write_all(&self.chunk)?;
                enc.finish()?
            }
            Compression::Lz4 => {
                // roslz4's reader wants independent blocks and a content checksum, and refuses
                // a content size.
                let info = lz4_flex::frame::FrameInfo::new()
                    .block_size(lz4_flex::frame::BlockSize::Max64KB)
                    .content_checksum(true);
                let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
                enc.write_all(&self.chunk)?;
                enc.finish().map_err(io::Error::other)?
            }
        };
        self.chunk.clear();
        let chunk_pos = self.pos;
        let mut out = Vec::with_capacity(stored.len() + 64);
        let mut header = Vec::new();
        field(&mut header, "op", &[op::CHUNK]);
        field(&mut header, "compression", compression.name().as_bytes());
        field(&mut header, "size", &size.to_le_bytes());
        record(&mut out, &header, &stored);
        let mut counts = Vec::new();
        for (conn, entries) in std::mem::take(&mut self.chunk_index) {
            let count = u32_len(entries.len(), "index")?;
            let mut header = Vec::new();
            field(&mut header, "op", &[op::INDEX_DATA]);
            field(&mut header, "ver", &1u32.to_le_bytes());
            field(&mut header, "conn", &conn.to_le_bytes());
            field(&mut header, "count", &count.to_le_bytes());
            let mut data = Vec::with_capacity(entries.len() * 12);
            for (time, offset) in &entries {
                data.extend_from_slice(time);
                data.extend_from_slice(&offset.to_le_bytes());
            }
            record(&mut out, &header, &data);
            counts.push((conn, count));
        }
        self.emit(&out)?;
        self.chunk_infos.push(ChunkInfo {
            pos: chunk_pos,
            start: ros_time(start)?,
            end: ros_time(end)?,
            counts,
        });
        Ok(())
    }

    fn emit(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Closes the last chunk, writes the index and patches the bag header; returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.flush_chunk()?;
        let index_pos = self.pos;
        let mut out = Vec::new();
        for (conn, c) in self.connections.iter().enumerate() {
            let header = connection_record_header(conn as u32, &c.topic);
            record(&mut out, &header, &c.header);
        }
        for info in &self.chunk_infos {
            let mut header = Vec::new();
            field(&mut header, "op", &[op::CHUNK_INFO]);
            field(&mut header, "ver", &1u32.to_le_bytes());
            field(&mut header, "chunk_pos", &info.pos.to_le_bytes());
            field(&mut header, "start_time", &info.start);
            field(&mut header, "end_time", &info.end);
            field(
                &mut header,
                "count",
                &(info.counts.len() as u32).to_le_bytes(),
            );
            let mut data = Vec::with_capacity(info.counts.len() * 8);
            for (conn, count) in &info.counts {
                data.extend_from_slice(&conn.to_le_bytes());
                data.extend_from_slice(&count.to_le_bytes());
            }
            record(&mut out, &header, &data);
        }
        self.emit(&out)?;
        let conn_count = u32_len(self.connections.len(), "connection count")?;
        let chunk_count = u32_len(self.chunk_infos.len(), "chunk count")?;
        self.out
            .seek(SeekFrom::Start(self.origin + MAGIC.len() as u64))?;
        self.out
            .write_all(&bag_header(index_pos, conn_count, chunk_count))?;
        self.out.seek(SeekFrom::Start(self.origin + self.pos))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

fn connection_record_header(conn: u32, topic: &str) -> Vec<u8> {
    let mut header = Vec::new();
    field(&mut header, "op", &[op::CONNECTION]);
    field(&mut header, "conn", &conn.to_le_bytes());
    field(&mut header, "topic", topic.as_bytes());
    header
}

/// The bag header record, padded with spaces to [`BAG_HEADER_RECORD_BYTES`].
fn bag_header(index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
    let mut header = Vec::new();
    field(&mut header, "index_pos", &index_pos.to_le_bytes());
    field(&mut header, "conn_count", &conn_count.to_le_bytes());
    field(&mut header, "chunk_count", &chunk_count.to_le_bytes());
    field(&mut header, "op", &[op::BAG_HEADER]);
    let padding = vec![b' '; BAG_HEADER_RECORD_BYTES - 8 - header.len()];
    let mut out = Vec::with_capacity(BAG_HEADER_RECORD_BYTES);
    record(&mut out, &header, &padding);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros1::record::{Framed, Record, frame, records};

    #[test]
    fn the_bag_header_record_is_4096_bytes_and_points_at_the_index() {
        let mut w = BagWriter::new(io::Cursor::new(Vec::new()), BagWriterOptions::default())
            .expect("in-memory writer");
        let c = w.add_connection(
            "/a",
            "std_msgs/String",
            "992ce8a1687cec8c8bd883ec73ca41d1",
            "string data\n",
        );
        w.write(c, Stamp(1_500_000_000), b"\x02\0\0\0hi")
            .expect("write");
        let bytes = w.finish().expect("finish").into_inner();
        let Ok(Framed::Record(raw)) = frame(&bytes, MAGIC.len()) else {
            panic!("bag header frames")
        };
        assert_eq!(raw.end - MAGIC.len(), BAG_HEADER_RECORD_BYTES);
        let Ok(Record::BagHeader {
            index_pos,
            conn_count,
            chunk_count,
        }) = Record::parse(&raw)
        else {
            panic!("bag header parses")
        };
        assert_eq!((conn_count, chunk_count), (1, 1));
        let index: Vec<u8> = records(&bytes[index_pos as usize..])
            .map(|r| crate::ros1::record::op_of(&r.expect("whole records")).expect("op"))
            .collect();
        assert_eq!(index, vec![op::CONNECTION, op::CHUNK_INFO]);
    }

    #[test]
    fn stamps_before_1970_or_past_2106_are_refused() {
        for ns in [-1, (1 << 32) * 1_000_000_000] {
            let e = ros_time(Stamp(ns)).expect_err("out of range");
            assert_eq!(e.kind(), io::ErrorKind::InvalidInput, "{e}");
            assert!(
                e.to_string().contains("u32-seconds range of ROS time"),
                "{e}"
            );
        }
        assert_eq!(
            ros_time(Stamp(4_000_000_007)).expect("in range"),
            [4, 0, 0, 0, 7, 0, 0, 0]
        );
    }
}
