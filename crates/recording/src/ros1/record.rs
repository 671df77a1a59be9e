//! Sans-IO parsing of ROS bag v2.0 records from byte slices.
//!
//! A record is `u32 header_len`, a header of `u32 len` + `name=value` fields, `u32 data_len` and
//! the data. [`frame`] splits one record off a slice (or says how many bytes it still needs),
//! [`Record::parse`] reads its fields into a typed value. Nothing here knows about files: every
//! problem is a [`Fault`] at a position inside the given slice, which the reader turns into a
//! [`RecordingError`] naming the file and absolute offset.

use std::path::Path;

use roadtruth_types::Stamp;

use crate::error::RecordingError;
use crate::limits::{
    MAX_CHUNK_BYTES, MAX_MESSAGE_BYTES, MAX_RECORD_DATA_BYTES, MAX_RECORD_HEADER_BYTES,
};
use crate::ros1::Compression;

/// The first bytes of every ROS bag v2.0 file.
pub(crate) const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Record op codes (the `op` header field).
pub(crate) mod op {
    pub(crate) const MESSAGE_DATA: u8 = 0x02;
    pub(crate) const BAG_HEADER: u8 = 0x03;
    pub(crate) const INDEX_DATA: u8 = 0x04;
    pub(crate) const CHUNK: u8 = 0x05;
    pub(crate) const CHUNK_INFO: u8 = 0x06;
    pub(crate) const CONNECTION: u8 = 0x07;
}

/// Name used in errors for this container.
pub(crate) const FORMAT: &str = "ros1 bag";

/// Why bytes could not be read as records. `at` is a position inside the parsed slice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Fault {
    /// The slice ends inside a record.
    Incomplete {
        at: usize,
        what: &'static str,
        needed: u64,
        available: u64,
    },
    /// A length is over its cap.
    TooLarge {
        at: usize,
        what: &'static str,
        declared: u64,
        limit: u64,
    },
    /// A field is missing, has the wrong width or an impossible value.
    Malformed { at: usize, what: String },
    /// A chunk names a compression other than none, bz2 or lz4.
    UnknownCompression { at: usize, compression: String },
}

impl Fault {
    fn malformed(at: usize, what: impl Into<String>) -> Self {
        Self::Malformed {
            at,
            what: what.into(),
        }
    }

    /// Position inside the parsed slice where the problem is.
    pub(crate) fn at(&self) -> usize {
        match self {
            Self::Incomplete { at, .. }
            | Self::TooLarge { at, .. }
            | Self::Malformed { at, .. }
            | Self::UnknownCompression { at, .. } => *at,
        }
    }

    /// The error for a slice that came from `origin` in the file at `path`.
    pub(crate) fn into_error(self, path: &Path, origin: Origin) -> RecordingError {
        let path = path.to_owned();
        match origin {
            Origin::File { base } => {
                let offset = base + self.at() as u64;
                match self {
                    Self::Incomplete {
                        what,
                        needed,
                        available,
                        ..
                    } => RecordingError::Truncated {
                        path,
                        format: FORMAT,
                        what,
                        offset,
                        needed,
                        available,
                    },
                    Self::TooLarge {
                        what,
                        declared,
                        limit,
                        ..
                    } => RecordingError::TooLarge {
                        path,
                        what,
                        offset,
                        declared,
                        limit,
                    },
                    Self::Malformed { what, .. } => RecordingError::Malformed {
                        path,
                        format: FORMAT,
                        offset,
                        what,
                    },
                    Self::UnknownCompression { compression, .. } => {
                        RecordingError::UnknownCompression {
                            path,
                            offset,
                            compression,
                        }
                    }
                }
            }
            // Inside decompressed bytes there is no file offset; name the chunk and the
            // position inside its decompressed records.
            Origin::Chunk { offset } => RecordingError::Malformed {
                path,
                format: FORMAT,
                offset,
                what: format!(
                    "inside the decompressed chunk at position {}: {}",
                    self.at(),
                    self.describe()
                ),
            },
        }
    }

    /// The problem in words, without its position.
    pub(crate) fn describe(&self) -> String {
        match self {
            Self::Incomplete {
                what,
                needed,
                available,
                ..
            } => format!("{what} needs {needed} bytes, only {available} remain"),
            Self::TooLarge {
                what,
                declared,
                limit,
                ..
            } => format!("{what} declares {declared} bytes, over the {limit}-byte cap"),
            Self::Malformed { what, .. } => what.clone(),
            Self::UnknownCompression { compression, .. } => {
                format!("unknown compression {compression:?}")
            }
        }
    }
}

/// Where a parsed slice lives, to turn slice positions into file offsets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Origin {
    /// The slice starts at byte `base` of the file.
    File { base: u64 },
    /// The slice is the decompressed content of the chunk record at file offset `offset`.
    Chunk { offset: u64 },
}

/// One record split off a slice, its header fields not yet interpreted.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawRecord<'a> {
    /// Position of the record's first byte in the slice.
    pub start: usize,
    /// The header's field block.
    pub header: &'a [u8],
    /// Position of the header block in the slice.
    pub header_start: usize,
    pub data: &'a [u8],
    /// Position of the data block in the slice.
    pub data_start: usize,
    /// Position just past the record.
    pub end: usize,
}

/// The result of framing: a whole record, or how far the slice falls short of one.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Framed<'a> {
    Record(RawRecord<'a>),
    /// The slice ends inside the record that starts at the given position.
    Incomplete {
        at: usize,
        what: &'static str,
        needed: u64,
        available: u64,
    },
}

impl<'a> Framed<'a> {
    /// The record, or the shortfall as a fault.
    pub(crate) fn complete(self) -> Result<RawRecord<'a>, Fault> {
        match self {
            Self::Record(raw) => Ok(raw),
            Self::Incomplete {
                at,
                what,
                needed,
                available,
            } => Err(Fault::Incomplete {
                at,
                what,
                needed,
                available,
            }),
        }
    }
}

fn read_u32(buf: &[u8], at: usize) -> Option<u32> {
    let bytes = buf.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(bytes.try_into().ok()?))
}

/// Splits the record starting at `buf[pos..]` off the slice. Lengths are checked against their
/// caps first (an absurd length is a fault even when the slice is short), then against the
/// bytes that remain.
pub(crate) fn frame(buf: &[u8], pos: usize) -> Result<Framed<'_>, Fault> {
    let remaining = buf.len().saturating_sub(pos) as u64;
    let Some(header_len) = read_u32(buf, pos) else {
        return Ok(Framed::Incomplete {
            at: pos,
            what: "record header length",
            needed: 4,
            available: remaining,
        });
    };
    let header_len = u64::from(header_len);
    if header_len > MAX_RECORD_HEADER_BYTES {
        return Err(Fault::TooLarge {
            at: pos,
            what: "record header",
            declared: header_len,
            limit: MAX_RECORD_HEADER_BYTES,
        });
    }
    let header_start = pos + 4;
    let header_end = header_start as u64 + header_len;
    let data_len_end = header_end + 4;
    if data_len_end > buf.len() as u64 {
        return Ok(Framed::Incomplete {
            at: pos,
            what: "record header",
            needed: data_len_end - pos as u64,
            available: remaining,
        });
    }
    // Both fit in the slice now, so they fit in usize.
    let header_end = header_end as usize;
    let Some(data_len) = read_u32(buf, header_end) else {
        return Err(Fault::malformed(
            header_end,
            "record data length unreadable",
        ));
    };
    let data_len = u64::from(data_len);
    if data_len > MAX_RECORD_DATA_BYTES {
        return Err(Fault::TooLarge {
            at: header_end,
            what: "record data",
            declared: data_len,
            limit: MAX_RECORD_DATA_BYTES,
        });
    }
    let data_start = header_end + 4;
    let end = data_start as u64 + data_len;
    if end > buf.len() as u64 {
        return Ok(Framed::Incomplete {
            at: pos,
            what: "record data",
            needed: end - pos as u64,
            available: remaining,
        });
    }
    let end = end as usize;
    Ok(Framed::Record(RawRecord {
        start: pos,
        header: &buf[header_start..header_end],
        header_start,
        data: &buf[data_start..end],
        data_start,
        end,
    }))
}

/// One `name=value` header field and the position of its length prefix.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Field<'a> {
    pub name: &'a [u8],
    pub value: &'a [u8],
    pub at: usize,
}

/// Iterates the fields of a header block that starts at slice position `base`.
#[derive(Debug, Clone)]
pub(crate) struct Fields<'a> {
    block: &'a [u8],
    pos: usize,
    base: usize,
}

/// The fields of a header (or connection header) block found at position `base` of its slice.
pub(crate) fn fields(block: &[u8], base: usize) -> Fields<'_> {
    Fields {
        block,
        pos: 0,
        base,
    }
}

impl<'a> Iterator for Fields<'a> {
    type Item = Result<Field<'a>, Fault>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.block.len() {
            return None;
        }
        let at = self.base + self.pos;
        let Some(len) = read_u32(self.block, self.pos) else {
            self.pos = self.block.len();
            return Some(Err(Fault::malformed(
                at,
                "header field length cut off by the end of the header",
            )));
        };
        let start = self.pos + 4;
        let available = self.block.len() - start;
        if u64::from(len) > available as u64 {
            self.pos = self.block.len();
            return Some(Err(Fault::malformed(
                at,
                format!("header field declares {len} bytes, only {available} remain in the header"),
            )));
        }
        let field = &self.block[start..start + len as usize];
        self.pos = start + len as usize;
        let Some(eq) = field.iter().position(|&b| b == b'=') else {
            return Some(Err(Fault::malformed(at, "header field without `=`")));
        };
        Some(Ok(Field {
            name: &field[..eq],
            value: &field[eq + 1..],
            at,
        }))
    }
}

impl Field<'_> {
    fn fixed<const N: usize>(&self) -> Result<[u8; N], Fault> {
        self.value.try_into().map_err(|_| {
            Fault::malformed(
                self.at,
                format!(
                    "field `{}` is {} bytes, expected {N}",
                    String::from_utf8_lossy(self.name),
                    self.value.len()
                ),
            )
        })
    }

    fn u8(&self) -> Result<u8, Fault> {
        Ok(self.fixed::<1>()?[0])
    }

    fn u32(&self) -> Result<u32, Fault> {
        Ok(u32::from_le_bytes(self.fixed()?))
    }

    fn u64(&self) -> Result<u64, Fault> {
        Ok(u64::from_le_bytes(self.fixed()?))
    }

    /// A ROS time: u32 seconds then u32 nanoseconds.
    fn time(&self) -> Result<Stamp, Fault> {
        let b: [u8; 8] = self.fixed()?;
        Ok(ros_time(b))
    }

    fn str(&self) -> Result<&str, Fault> {
        std::str::from_utf8(self.value).map_err(|_| {
            Fault::malformed(
                self.at,
                format!(
                    "field `{}` is not UTF-8",
                    String::from_utf8_lossy(self.name)
                ),
            )
        })
    }
}

/// A ROS time from its 8 little-endian bytes (u32 seconds, u32 nanoseconds).
pub(crate) fn ros_time(b: [u8; 8]) -> Stamp {
    let sec = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let nsec = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    Stamp::from_sec_nsec(i64::from(sec), nsec)
}

/// The `op` field of a record, without interpreting the others.
pub(crate) fn op_of(raw: &RawRecord<'_>) -> Result<u8, Fault> {
    for field in fields(raw.header, raw.header_start) {
        let field = field?;
        if field.name == b"op" {
            return field.u8();
        }
    }
    Err(Fault::malformed(
        raw.start,
        "record header has no `op` field",
    ))
}

/// The connection header carried in a connection record's data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ConnectionHeader {
    pub topic: String,
    pub message_type: String,
    pub md5sum: String,
    pub definition: String,
}

/// One record with its fields interpreted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Record<'a> {
    /// 0x03: where the index starts and how many connections and chunks it lists.
    BagHeader {
        index_pos: u64,
        conn_count: u32,
        chunk_count: u32,
    },
    /// 0x05: a block of records, compressed as a whole; `size` is the uncompressed length.
    Chunk {
        compression: Compression,
        size: u64,
        data: &'a [u8],
    },
    /// 0x07: a topic and its type.
    Connection { conn: u32, header: ConnectionHeader },
    /// 0x02: one serialized message.
    Message {
        conn: u32,
        time: Stamp,
        data: &'a [u8],
    },
    /// 0x04: times and in-chunk offsets of one connection's messages in the preceding chunk.
    IndexData {
        conn: u32,
        /// `(time, offset inside the uncompressed chunk)` entries, 12 bytes each.
        entries: IndexEntries<'a>,
    },
    /// 0x06: where a chunk is, its time range and per-connection message counts.
    ChunkInfo {
        chunk_pos: u64,
        start: Stamp,
        end: Stamp,
        /// `(conn, count)` pairs, 8 bytes each.
        counts: ConnCounts<'a>,
    },
    /// A record of an op this reader ignores.
    Other { op: u8 },
}

/// The `(time, offset)` entries of an index data record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct IndexEntries<'a>(&'a [u8]);

impl IndexEntries<'_> {
    /// Each entry's message log time.
    pub(crate) fn times(&self) -> impl Iterator<Item = Stamp> + '_ {
        self.0.chunks_exact(12).map(|e| {
            let mut t = [0u8; 8];
            t.copy_from_slice(&e[..8]);
            ros_time(t)
        })
    }

    /// How many entries there are.
    pub(crate) fn len(&self) -> usize {
        self.0.len() / 12
    }
}

/// The `(conn, count)` pairs of a chunk info record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ConnCounts<'a>(&'a [u8]);

impl ConnCounts<'_> {
    /// Each connection id with its message count in the chunk.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.0.chunks_exact(8).map(|e| {
            (
                u32::from_le_bytes([e[0], e[1], e[2], e[3]]),
                u32::from_le_bytes([e[4], e[5], e[6], e[7]]),
            )
        })
    }
}

/// Header fields of one record, each remembered with its position.
#[derive(Default)]
struct Header<'a> {
    op: Option<Field<'a>>,
    named: [Option<Field<'a>>; 6],
}

impl<'a> Header<'a> {
    /// Reads `op` plus the fields listed in `names` (at most six).
    fn read(raw: &RawRecord<'a>, names: &[&[u8]]) -> Result<Self, Fault> {
        let mut header = Self::default();
        for field in fields(raw.header, raw.header_start) {
            let field = field?;
            if field.name == b"op" {
                header.op = Some(field);
            } else if let Some(i) = names.iter().position(|n| *n == field.name)
                && let Some(slot) = header.named.get_mut(i)
            {
                *slot = Some(field);
            }
        }
        Ok(header)
    }

    fn get(&self, i: usize, name: &str, raw: &RawRecord<'_>) -> Result<Field<'a>, Fault> {
        self.named.get(i).copied().flatten().ok_or_else(|| {
            Fault::malformed(
                raw.start,
                format!(
                    "record (op {:#04x}) lacks the `{name}` field",
                    self.op_code()
                ),
            )
        })
    }

    fn op_code(&self) -> u8 {
        self.op.and_then(|f| f.u8().ok()).unwrap_or(0)
    }
}

impl<'a> Record<'a> {
    /// Interprets a framed record's fields.
    pub(crate) fn parse(raw: &RawRecord<'a>) -> Result<Self, Fault> {
        let op = op_of(raw)?;
        match op {
            op::BAG_HEADER => {
                let names: &[&[u8]] = &[b"index_pos", b"conn_count", b"chunk_count"];
                let h = Header::read(raw, names)?;
                Ok(Self::BagHeader {
                    index_pos: h.get(0, "index_pos", raw)?.u64()?,
                    conn_count: h.get(1, "conn_count", raw)?.u32()?,
                    chunk_count: h.get(2, "chunk_count", raw)?.u32()?,
                })
            }
            op::CHUNK => {
                let h = Header::read(raw, &[b"compression", b"size"])?;
                let compression_field = h.get(0, "compression", raw)?;
                let compression = match compression_field.value {
                    b"none" => Compression::None,
                    b"bz2" => Compression::Bz2,
                    b"lz4" => Compression::Lz4,
                    other => {
                        return Err(Fault::UnknownCompression {
                            at: raw.start,
                            compression: String::from_utf8_lossy(other).into_owned(),
                        });
                    }
                };
                let size_field = h.get(1, "size", raw)?;
                let size = u64::from(size_field.u32()?);
                if size > MAX_CHUNK_BYTES {
                    return Err(Fault::TooLarge {
                        at: raw.start,
                        what: "chunk (uncompressed size)",
                        declared: size,
                        limit: MAX_CHUNK_BYTES,
                    });
                }
                if compression == Compression::None && size != raw.data.len() as u64 {
                    return Err(Fault::malformed(
                        raw.start,
                        format!(
                            "uncompressed chunk declares size {size} but holds {} bytes",
                            raw.data.len()
                        ),
                    ));
                }
                Ok(Self::Chunk {
                    compression,
                    size,
                    data: raw.data,
                })
            }
            op::CONNECTION => {
                let h = Header::read(raw, &[b"conn", b"topic"])?;
                let conn = h.get(0, "conn", raw)?.u32()?;
                let header = connection_header(raw)?;
                Ok(Self::Connection { conn, header })
            }
            op::MESSAGE_DATA => {
                let h = Header::read(raw, &[b"conn", b"time"])?;
                let conn = h.get(0, "conn", raw)?.u32()?;
                let time = h.get(1, "time", raw)?.time()?;
                if raw.data.len() as u64 > MAX_MESSAGE_BYTES {
                    return Err(Fault::TooLarge {
                        at: raw.start,
                        what: "message",
                        declared: raw.data.len() as u64,
                        limit: MAX_MESSAGE_BYTES,
                    });
                }
                Ok(Self::Message {
                    conn,
                    time,
                    data: raw.data,
                })
            }
            op::INDEX_DATA => {
                let h = Header::read(raw, &[b"ver", b"conn", b"count"])?;
                check_version(&h.get(0, "ver", raw)?)?;
                let conn = h.get(1, "conn", raw)?.u32()?;
                let count = h.get(2, "count", raw)?.u32()?;
                check_entries(raw, count, 12, "index data")?;
                Ok(Self::IndexData {
                    conn,
                    entries: IndexEntries(raw.data),
                })
            }
            op::CHUNK_INFO => {
                let names: &[&[u8]] = &[b"ver", b"chunk_pos", b"start_time", b"end_time", b"count"];
                let h = Header::read(raw, names)?;
                check_version(&h.get(0, "ver", raw)?)?;
                let count = h.get(4, "count", raw)?.u32()?;
                check_entries(raw, count, 8, "chunk info")?;
                Ok(Self::ChunkInfo {
                    chunk_pos: h.get(1, "chunk_pos", raw)?.u64()?,
                    start: h.get(2, "start_time", raw)?.time()?,
                    end: h.get(3, "end_time", raw)?.time()?,
                    counts: ConnCounts(raw.data),
                })
            }
            op => Ok(Self::Other { op }),
        }
    }
}

fn check_version(field: &Field<'_>) -> Result<(), Fault> {
    match field.u32()? {
        1 => Ok(()),
        v => Err(Fault::malformed(
            field.at,
            format!("index version {v}, expected 1"),
        )),
    }
}

/// The data of an index record must hold exactly `count` entries of `width` bytes.
fn check_entries(raw: &RawRecord<'_>, count: u32, width: u64, what: &str) -> Result<(), Fault> {
    let expected = u64::from(count) * width;
    if expected == raw.data.len() as u64 {
        Ok(())
    } else {
        Err(Fault::malformed(
            raw.data_start,
            format!(
                "{what} record declares {count} entries ({expected} bytes) but holds {} bytes",
                raw.data.len()
            ),
        ))
    }
}

fn connection_header(raw: &RawRecord<'_>) -> Result<ConnectionHeader, Fault> {
    let mut topic = None;
    let mut message_type = None;
    let mut md5sum = String::new();
    let mut definition = String::new();
    for field in fields(raw.data, raw.data_start) {
        let field = field?;
        match field.name {
            b"topic" => topic = Some(field.str()?.to_owned()),
            b"type" => message_type = Some(field.str()?.to_owned()),
            b"md5sum" => md5sum = String::from_utf8_lossy(field.value).into_owned(),
            b"message_definition" => {
                definition = String::from_utf8_lossy(field.value).into_owned();
            }
            _ => {}
        }
    }
    let missing = |name: &str| {
        Fault::malformed(
            raw.data_start,
            format!("connection header lacks the `{name}` field"),
        )
    };
    Ok(ConnectionHeader {
        topic: topic.ok_or_else(|| missing("topic"))?,
        message_type: message_type.ok_or_else(|| missing("type"))?,
        md5sum,
        definition,
    })
}

/// Iterates the records of a slice that must hold whole records only (a decompressed chunk, a
/// run of top-level records): a record cut off by the end of the slice is a fault.
#[derive(Debug, Clone)]
pub(crate) struct Records<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Every record of `buf`, which holds whole records.
pub(crate) fn records(buf: &[u8]) -> Records<'_> {
    Records { buf, pos: 0 }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<RawRecord<'a>, Fault>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.buf.len() {
            return None;
        }
        match frame(self.buf, self.pos).and_then(Framed::complete) {
            Ok(raw) => {
                self.pos = raw.end;
                Some(Ok(raw))
            }
            Err(fault) => {
                self.pos = self.buf.len();
                Some(Err(fault))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &str, value: &[u8]) -> Vec<u8> {
        let mut out = ((name.len() + 1 + value.len()) as u32)
            .to_le_bytes()
            .to_vec();
        out.extend_from_slice(name.as_bytes());
        out.push(b'=');
        out.extend_from_slice(value);
        out
    }

    fn record(header_fields: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
        let header: Vec<u8> = header_fields.concat();
        let mut out = (header.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(&header);
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(data);
        out
    }

    fn framed(buf: &[u8]) -> RawRecord<'_> {
        match frame(buf, 0) {
            Ok(Framed::Record(r)) => r,
            other => panic!("expected a record, got {other:?}"),
        }
    }

    #[test]
    fn a_message_record_parses_its_connection_time_and_payload() {
        let mut time = 7u32.to_le_bytes().to_vec();
        time.extend_from_slice(&500u32.to_le_bytes());
        let buf = record(
            &[
                field("op", &[op::MESSAGE_DATA]),
                field("conn", &3u32.to_le_bytes()),
                field("time", &time),
            ],
            b"abc",
        );
        let raw = framed(&buf);
        assert_eq!(raw.end, buf.len());
        assert_eq!(
            Record::parse(&raw),
            Ok(Record::Message {
                conn: 3,
                time: Stamp(7_000_000_500),
                data: b"abc"
            })
        );
    }

    #[test]
    fn a_short_slice_reports_how_many_bytes_the_record_needs() {
        let buf = record(&[field("op", &[op::MESSAGE_DATA])], b"0123456789");
        let cut = &buf[..buf.len() - 4];
        match frame(cut, 0) {
            Ok(Framed::Incomplete {
                at,
                what,
                needed,
                available,
            }) => {
                assert_eq!((at, what), (0, "record data"));
                assert_eq!(needed, buf.len() as u64);
                assert_eq!(available, cut.len() as u64);
            }
            other => panic!("expected incomplete, got {other:?}"),
        }
        assert!(matches!(
            frame(&buf[..2], 0),
            Ok(Framed::Incomplete {
                needed: 4,
                available: 2,
                ..
            })
        ));
    }

    #[test]
    fn a_header_length_over_the_cap_is_a_fault_before_any_read() {
        let buf = u32::MAX.to_le_bytes();
        assert_eq!(
            frame(&buf, 0).err(),
            Some(Fault::TooLarge {
                at: 0,
                what: "record header",
                declared: u64::from(u32::MAX),
                limit: MAX_RECORD_HEADER_BYTES
            })
        );
    }

    #[test]
    fn a_field_longer_than_its_header_is_malformed_at_its_position() {
        let mut header = field("op", &[op::CHUNK]);
        header.extend_from_slice(&100u32.to_le_bytes());
        header.extend_from_slice(b"size");
        let mut buf = (header.len() as u32).to_le_bytes().to_vec();
        buf.extend_from_slice(&header);
        buf.extend_from_slice(&0u32.to_le_bytes());
        let raw = framed(&buf);
        let fault = Record::parse(&raw).err();
        assert!(
            matches!(&fault, Some(Fault::Malformed { at: 12, what }) if what.contains("100 bytes")),
            "{fault:?}"
        );
    }

    #[test]
    fn a_chunk_names_its_compression_and_unknown_ones_are_refused() {
        let chunk = |c: &str, size: u32| {
            record(
                &[
                    field("op", &[op::CHUNK]),
                    field("compression", c.as_bytes()),
                    field("size", &size.to_le_bytes()),
                ],
                b"xy",
            )
        };
        let lz4 = chunk("lz4", 99);
        assert_eq!(
            Record::parse(&framed(&lz4)),
            Ok(Record::Chunk {
                compression: Compression::Lz4,
                size: 99,
                data: b"xy"
            })
        );
        let zip = chunk("zip", 2);
        assert_eq!(
            Record::parse(&framed(&zip)),
            Err(Fault::UnknownCompression {
                at: 0,
                compression: "zip".into()
            })
        );
        let absurd = chunk("bz2", u32::MAX);
        assert!(matches!(
            Record::parse(&framed(&absurd)),
            Err(Fault::TooLarge { declared, .. }) if declared == u64::from(u32::MAX)
        ));
        let lying = chunk("none", 3);
        assert!(matches!(
            Record::parse(&framed(&lying)),
            Err(Fault::Malformed { .. })
        ));
    }

    #[test]
    fn a_chunk_info_must_hold_exactly_its_declared_pairs() {
        let info = |count: u32, data: &[u8]| {
            record(
                &[
                    field("op", &[op::CHUNK_INFO]),
                    field("ver", &1u32.to_le_bytes()),
                    field("chunk_pos", &4117u64.to_le_bytes()),
                    field("start_time", &[1, 0, 0, 0, 0, 0, 0, 0]),
                    field("end_time", &[2, 0, 0, 0, 0, 0, 0, 0]),
                    field("count", &count.to_le_bytes()),
                ],
                data,
            )
        };
        let good = info(1, &[5, 0, 0, 0, 9, 0, 0, 0]);
        let Ok(Record::ChunkInfo {
            chunk_pos,
            start,
            end,
            counts,
        }) = Record::parse(&framed(&good))
        else {
            panic!("chunk info expected")
        };
        assert_eq!(
            (chunk_pos, start, end),
            (4117, Stamp(1_000_000_000), Stamp(2_000_000_000))
        );
        assert_eq!(counts.iter().collect::<Vec<_>>(), vec![(5, 9)]);
        let bad = info(2, &[5, 0, 0, 0, 9, 0, 0, 0]);
        assert!(matches!(
            Record::parse(&framed(&bad)),
            Err(Fault::Malformed { .. })
        ));
    }

    #[test]
    fn a_connection_record_reads_topic_type_and_definition_from_its_data() {
        let data = [
            field("topic", b"/imu"),
            field("type", b"sensor_msgs/Imu"),
            field("md5sum", b"6a62c6daae103f4ff57a132d6f95cec2"),
            field("message_definition", b"float64 x\n"),
            field("callerid", b"/rec"),
        ]
        .concat();
        let buf = record(
            &[
                field("op", &[op::CONNECTION]),
                field("conn", &0u32.to_le_bytes()),
                field("topic", b"/imu"),
            ],
            &data,
        );
        assert_eq!(
            Record::parse(&framed(&buf)),
            Ok(Record::Connection {
                conn: 0,
                header: ConnectionHeader {
                    topic: "/imu".into(),
                    message_type: "sensor_msgs/Imu".into(),
                    md5sum: "6a62c6daae103f4ff57a132d6f95cec2".into(),
                    definition: "float64 x\n".into(),
                }
            })
        );
    }

    #[test]
    fn records_of_a_whole_slice_end_with_a_fault_when_the_last_is_cut() {
        let one = record(&[field("op", &[0x09])], b"");
        let mut buf = [one.clone(), one].concat();
        buf.truncate(buf.len() - 1);
        let items: Vec<_> = records(&buf).collect();
        assert_eq!(items.len(), 2);
        assert!(items[0].is_ok());
        assert!(matches!(items[1], Err(Fault::Incomplete { at: 16, .. })));
    }
}
