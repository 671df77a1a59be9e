//! The MCAP record layer: walking `opcode | u64 length | body` records over a byte slice,
//! parsing the few record bodies the reader needs, and decompressing chunks.
//!
//! Parsing is done here rather than through `mcap::parse_record` so that every field is read
//! with a bounds check that reports where it failed, nothing is allocated from a declared
//! length, and record kinds the reader ignores (attachments, metadata) are never parsed.

use std::io::Read;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use mcap::records::op;

use crate::chunk_buf::{self, SharedBuf};
use crate::error::{RecordingError, Result};
use crate::limits::{MAX_CHUNK_BYTES, MAX_RECORD_DATA_BYTES};

/// The 8 bytes that start and end every MCAP file.
pub(super) const MAGIC: &[u8] = mcap::MAGIC;
/// Opcode + length prefix of every record.
pub(super) const RECORD_PREFIX: usize = 9;
/// A footer record: the 9-byte prefix, `summary_start`, `summary_offset_start` and a CRC.
pub(super) const FOOTER_RECORD_LEN: usize = RECORD_PREFIX + 20;
/// `channel_id` u16, `sequence` u32, `log_time` u64, `publish_time` u64.
const MESSAGE_HEADER_LEN: usize = 22;

/// One complete record found in a buffer.
#[derive(Debug, Clone, Copy)]
pub(super) struct RawRecord<'a> {
    pub opcode: u8,
    /// Where the record's opcode byte is, in the buffer walked.
    pub offset: usize,
    pub body: &'a [u8],
    /// Where the next record starts.
    pub end: usize,
}

/// The outcome of reading one record.
#[derive(Debug)]
pub(super) enum Step<'a> {
    Record(RawRecord<'a>),
    /// The buffer ends exactly here.
    End,
    /// The buffer ends inside the record starting here.
    Cut {
        needed: u64,
        available: u64,
    },
}

/// Reads the record starting at `pos`.
pub(super) fn record_at(buf: &[u8], pos: usize) -> Step<'_> {
    let Some(rest) = buf.get(pos..) else {
        return Step::End;
    };
    if rest.is_empty() {
        return Step::End;
    }
    let Some(prefix) = rest.get(..RECORD_PREFIX) else {
        return Step::Cut {
            needed: RECORD_PREFIX as u64,
            available: rest.len() as u64,
        };
    };
    let opcode = prefix[0];
    let len = u64::from_le_bytes(prefix[1..9].try_into().unwrap_or([0; 8]));
    let available = (rest.len() - RECORD_PREFIX) as u64;
    if len > available {
        return Step::Cut {
            needed: len.saturating_add(RECORD_PREFIX as u64),
            available: rest.len() as u64,
        };
    }
    // len <= available < usize::MAX, so the conversion is exact.
    let len = len as usize;
    let body = &rest[RECORD_PREFIX..RECORD_PREFIX + len];
    Step::Record(RawRecord {
        opcode,
        offset: pos,
        body,
        end: pos + RECORD_PREFIX + len,
    })
}

/// A little-endian field reader over one record body; `None` when a field runs past the end.
#[derive(Debug)]
pub(super) struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    pub(super) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(super) fn position(&self) -> usize {
        self.pos
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let bytes = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(bytes)
    }

    pub(super) fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }

    pub(super) fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    pub(super) fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    /// A `u32`-length-prefixed byte string (the length is checked against what remains).
    pub(super) fn bytes32(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()?;
        self.take(usize::try_from(n).ok()?)
    }

    /// A `u32`-length-prefixed UTF-8 string.
    pub(super) fn str(&mut self) -> Option<&'a str> {
        std::str::from_utf8(self.bytes32()?).ok()
    }
}

/// A Schema record.
#[derive(Debug, Clone)]
pub(super) struct SchemaRecord {
    pub id: u16,
    pub name: String,
    /// The definition text, when it is UTF-8.
    pub data: Option<String>,
}

pub(super) fn parse_schema(body: &[u8]) -> Option<SchemaRecord> {
    let mut f = Fields::new(body);
    let id = f.u16()?;
    let name = f.str()?.to_owned();
    let _encoding = f.str()?;
    let data = std::str::from_utf8(f.bytes32()?).ok().map(str::to_owned);
    Some(SchemaRecord { id, name, data })
}

/// A Channel record (its metadata map is not needed).
#[derive(Debug, Clone)]
pub(super) struct ChannelRecord {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

pub(super) fn parse_channel(body: &[u8]) -> Option<ChannelRecord> {
    let mut f = Fields::new(body);
    Some(ChannelRecord {
        id: f.u16()?,
        schema_id: f.u16()?,
        topic: f.str()?.to_owned(),
        message_encoding: f.str()?.to_owned(),
    })
}

/// The fixed part of a Message record.
#[derive(Debug, Clone, Copy)]
pub(super) struct MessageHeader {
    pub channel_id: u16,
    pub log_time: u64,
}

/// The header of a Message record and where its data starts inside the body.
pub(super) fn parse_message(body: &[u8]) -> Option<(MessageHeader, usize)> {
    let mut f = Fields::new(body);
    let channel_id = f.u16()?;
    let _sequence = f.u32()?;
    let log_time = f.u64()?;
    let _publish_time = f.u64()?;
    debug_assert_eq!(f.position(), MESSAGE_HEADER_LEN);
    Some((
        MessageHeader {
            channel_id,
            log_time,
        },
        MESSAGE_HEADER_LEN,
    ))
}

/// A Chunk record's header and where its compressed records lie in the walked buffer.
#[derive(Debug, Clone)]
pub(super) struct ChunkRecord {
    /// Offset of the chunk record (its opcode byte) in the file.
    pub offset: usize,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: String,
    /// The compressed records, as a range of the file.
    pub data: Range<usize>,
}

/// Parses a Chunk record found at file offset `record.offset`.
pub(super) fn parse_chunk(record: &RawRecord<'_>) -> Option<ChunkRecord> {
    let mut f = Fields::new(record.body);
    let _message_start_time = f.u64()?;
    let _message_end_time = f.u64()?;
    let uncompressed_size = f.u64()?;
    let uncompressed_crc = f.u32()?;
    let compression = f.str()?.to_owned();
    let compressed_size = usize::try_from(f.u64()?).ok()?;
    let start = record.offset + RECORD_PREFIX + f.position();
    let end = start.checked_add(compressed_size)?;
    if end > record.end {
        return None;
    }
    Some(ChunkRecord {
        offset: record.offset,
        uncompressed_size,
        uncompressed_crc,
        compression,
        data: start..end,
    })
}

/// A Chunk Index record of the summary.
#[derive(Debug, Clone)]
pub(super) struct ChunkIndexRecord {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub chunk_start_offset: u64,
    pub chunk_length: u64,
    /// MCAP channel ids with messages in the chunk (empty when the writer wrote no message
    /// indexes, which means "unknown").
    pub channels: Vec<u16>,
}

pub(super) fn parse_chunk_index(body: &[u8]) -> Option<ChunkIndexRecord> {
    let mut f = Fields::new(body);
    let message_start_time = f.u64()?;
    let message_end_time = f.u64()?;
    let chunk_start_offset = f.u64()?;
    let chunk_length = f.u64()?;
    let mut offsets = Fields::new(f.bytes32()?);
    let mut channels = Vec::new();
    while offsets.position() < offsets.buf.len() {
        channels.push(offsets.u16()?);
        let _message_index_offset = offsets.u64()?;
    }
    Some(ChunkIndexRecord {
        message_start_time,
        message_end_time,
        chunk_start_offset,
        chunk_length,
        channels,
    })
}

/// A Footer record.
#[derive(Debug, Clone, Copy)]
pub(super) struct FooterRecord {
    pub summary_start: u64,
    pub summary_crc: u32,
}

pub(super) fn parse_footer(body: &[u8]) -> Option<FooterRecord> {
    let mut f = Fields::new(body);
    let summary_start = f.u64()?;
    let _summary_offset_start = f.u64()?;
    let summary_crc = f.u32()?;
    Some(FooterRecord {
        summary_start,
        summary_crc,
    })
}

/// A chunk's records after decompression: borrowed from the file when stored uncompressed.
#[derive(Debug, Clone)]
pub(super) enum ChunkData<'a> {
    Borrowed(&'a [u8]),
    Shared(Arc<SharedBuf>),
}

impl ChunkData<'_> {
    pub(super) fn bytes(&self) -> &[u8] {
        match self {
            Self::Borrowed(b) => b,
            Self::Shared(b) => b,
        }
    }
}

/// Decompresses one chunk of `file` and checks its CRC when the writer stored one.
pub(super) fn decompress<'a>(
    path: &Path,
    file: &'a [u8],
    chunk: &ChunkRecord,
) -> Result<ChunkData<'a>> {
    let offset = chunk.offset as u64;
    let compressed = file
        .get(chunk.data.clone())
        .ok_or_else(|| RecordingError::Malformed {
            path: path.to_owned(),
            format: "MCAP",
            offset,
            what: "chunk data lies outside the file".into(),
        })?;
    if chunk.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(RecordingError::TooLarge {
            path: path.to_owned(),
            what: "MCAP chunk uncompressed_size",
            offset,
            declared: chunk.uncompressed_size,
            limit: MAX_CHUNK_BYTES,
        });
    }
    let data = match chunk.compression.as_str() {
        "" => {
            if compressed.len() as u64 != chunk.uncompressed_size {
                return Err(RecordingError::Malformed {
                    path: path.to_owned(),
                    format: "MCAP",
                    offset,
                    what: format!(
                        "uncompressed chunk holds {} bytes but declares uncompressed_size {}",
                        compressed.len(),
                        chunk.uncompressed_size
                    ),
                });
            }
            ChunkData::Borrowed(compressed)
        }
        "zstd" if plausible_ratio(chunk.uncompressed_size, compressed.len()) => {
            // Checks the CRC itself, block by block while each is in cache.
            return Ok(ChunkData::Shared(zstd_in_place(
                path,
                offset,
                compressed,
                chunk.uncompressed_size,
                chunk.uncompressed_crc,
            )?));
        }
        "zstd" => {
            let decoder = zstd::stream::read::Decoder::with_buffer(compressed)
                .map_err(|e| decompress_error(path, offset, "zstd", &e))?;
            ChunkData::Shared(read_exactly(path, offset, "zstd", decoder, chunk)?)
        }
        "lz4" => {
            let decoder = lz4_flex::frame::FrameDecoder::new(compressed);
            ChunkData::Shared(read_exactly(path, offset, "lz4", decoder, chunk)?)
        }
        other => {
            return Err(RecordingError::UnknownCompression {
                path: path.to_owned(),
                offset,
                compression: other.to_owned(),
            });
        }
    };
    check_crc(
        path,
        offset,
        chunk.uncompressed_crc,
        crc32fast::hash(data.bytes()),
    )?;
    Ok(data)
}

/// The chunk's CRC against the one it declares (0: none declared).
fn check_crc(path: &Path, offset: u64, expected: u32, actual: u32) -> Result<()> {
    if expected != 0 && actual != expected {
        return Err(RecordingError::CrcMismatch {
            path: path.to_owned(),
            offset,
            expected,
            actual,
        });
    }
    Ok(())
}

/// Sensor data rarely compresses beyond this ratio; a chunk that claims more is decompressed
/// by the growing path, so a lying `uncompressed_size` cannot make us allocate it upfront.
const MAX_TRUSTED_RATIO: u64 = 32;

fn plausible_ratio(declared: u64, compressed: usize) -> bool {
    declared
        <= (compressed as u64)
            .saturating_mul(MAX_TRUSTED_RATIO)
            .max(1 << 16)
}

/// zstd straight into the chunk's final shared buffer: one allocation of the declared size and
/// no copy (the hot path of zstd MCAP reading), with the CRC (when `crc` is not 0) taken of
/// each block just after zstd wrote it, while it is still in cache: taken of the whole buffer
/// afterwards it read every byte back from memory, a tenth of the decompression's time. Output
/// that does not fill the buffer exactly is an error, as with [`read_exactly`].
fn zstd_in_place(
    path: &Path,
    offset: u64,
    compressed: &[u8],
    declared: u64,
    crc: u32,
) -> Result<Arc<SharedBuf>> {
    let size = usize::try_from(declared).map_err(|_| RecordingError::TooLarge {
        path: path.to_owned(),
        what: "MCAP chunk uncompressed_size",
        offset,
        declared,
        limit: MAX_CHUNK_BYTES,
    })?;
    // Written into the spare capacity: no zeroing of a buffer about to be overwritten.
    let mut buf = chunk_buf::take(size);
    let mut hasher = crc32fast::Hasher::new();
    let fail = |e: std::io::Error| decompress_error(path, offset, "zstd", &e);
    let n = if let Some(ends) = zstd_block_ends(compressed) {
        zstd_blockwise(compressed, &ends, &mut buf, size, &mut hasher).map_err(fail)?
    } else {
        // Anything but one plain frame (skippable frames, several frames): zstd alone finds
        // its way, and the CRC is taken afterwards.
        let n = zstd::bulk::Decompressor::new()
            .and_then(|mut d| d.decompress_to_buffer(compressed, &mut buf))
            .map_err(fail)?;
        hasher.update(&buf);
        n
    };
    if n != size {
        return Err(RecordingError::Decompress {
            path: path.to_owned(),
            offset,
            compression: "zstd",
            why: format!("decompressed to {n} bytes, the chunk declares {declared}"),
        });
    }
    check_crc(path, offset, crc, hasher.finalize())?;
    Ok(Arc::new(SharedBuf::from(buf)))
}

/// Where each block of `src` ends, when `src` is exactly one zstd frame (RFC 8878 §3.1.1): the
/// input offsets just past each block (the last one also past the frame's checksum). `None`
/// for anything else; only the pace at which input is fed depends on this, zstd checks the
/// frame itself.
fn zstd_block_ends(src: &[u8]) -> Option<Vec<usize>> {
    const MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];
    if src.get(..4)? != MAGIC {
        return None;
    }
    let descriptor = *src.get(4)?;
    if descriptor & 0x08 != 0 {
        return None; // reserved bit
    }
    let single_segment = descriptor & 0x20 != 0;
    let checksum = descriptor & 0x04 != 0;
    let dictionary_id = [0, 1, 2, 4][usize::from(descriptor & 0x03)];
    let content_size = match descriptor >> 6 {
        0 => usize::from(single_segment),
        1 => 2,
        2 => 4,
        _ => 8,
    };
    let mut pos = 5 + usize::from(!single_segment) + dictionary_id + content_size;
    let mut ends = Vec::with_capacity(src.len() / (64 << 10) + 2);
    loop {
        let h = src.get(pos..pos + 3)?;
        let header = u32::from(h[0]) | u32::from(h[1]) << 8 | u32::from(h[2]) << 16;
        let size = (header >> 3) as usize;
        let body = match (header >> 1) & 3 {
            0 | 2 => size, // raw, compressed
            1 => 1,        // RLE: one byte repeated
            _ => return None,
        };
        pos = pos.checked_add(3 + body).filter(|&p| p <= src.len())?;
        ends.push(pos);
        if header & 1 != 0 {
            break;
        }
    }
    if checksum {
        pos += 4;
        *ends.last_mut()? = pos;
    }
    (pos == src.len()).then_some(ends)
}

/// Decodes `src` block by block (`ends` from [`zstd_block_ends`]) straight into `buf` (zstd's
/// stable output buffer: no window copy), hashing each block's output as it comes. Returns the
/// bytes written; refuses output beyond `size`.
fn zstd_blockwise(
    src: &[u8],
    ends: &[usize],
    buf: &mut Vec<u8>,
    size: usize,
    hasher: &mut crc32fast::Hasher,
) -> std::io::Result<usize> {
    use zstd::zstd_safe::{DCtx, DParameter, InBuffer, OutBuffer};
    let zstd_err =
        |code: usize| std::io::Error::other(zstd::zstd_safe::get_error_name(code).to_owned());
    let mut dctx = DCtx::create();
    dctx.set_parameter(DParameter::StableOutBuffer(true))
        .map_err(zstd_err)?;
    buf.clear();
    let limit = buf.capacity().min(size);
    let mut out = OutBuffer::around(buf);
    let (mut consumed, mut hashed) = (0, 0);
    for &end in ends {
        let mut input = InBuffer {
            src: &src[..end],
            pos: consumed,
        };
        while input.pos < end {
            let before = (input.pos, out.pos());
            dctx.decompress_stream(&mut out, &mut input)
                .map_err(zstd_err)?;
            if (input.pos, out.pos()) == before {
                return Err(std::io::Error::other("zstd made no progress"));
            }
            if out.pos() > limit {
                return Err(std::io::Error::other(format!(
                    "produced more than the {size} bytes the chunk declares"
                )));
            }
        }
        consumed = input.pos;
        let written = out.as_slice();
        hasher.update(&written[hashed..]);
        hashed = written.len();
    }
    Ok(hashed)
}

/// Reads exactly the declared number of bytes from a decoder. The buffer grows with what the
/// decoder really produces, so a lying `uncompressed_size` cannot make us allocate it upfront.
fn read_exactly(
    path: &Path,
    offset: u64,
    compression: &'static str,
    decoder: impl Read,
    chunk: &ChunkRecord,
) -> Result<Arc<SharedBuf>> {
    let declared = chunk.uncompressed_size;
    // Typical sensor chunks compress 2–4×; start there and let the Vec grow beyond.
    let hint = declared.min((chunk.data.len() as u64).saturating_mul(4));
    let mut out = chunk_buf::take(usize::try_from(hint).unwrap_or(0));
    decoder
        .take(declared.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| decompress_error(path, offset, compression, &e))?;
    if out.len() as u64 != declared {
        return Err(RecordingError::Decompress {
            path: path.to_owned(),
            offset,
            compression,
            why: format!(
                "decompressed to {}{} bytes, the chunk declares {declared}",
                out.len()
                    .min(usize::try_from(declared).unwrap_or(usize::MAX)),
                if out.len() as u64 > declared {
                    " or more"
                } else {
                    ""
                }
            ),
        });
    }
    Ok(Arc::new(SharedBuf::from(out)))
}

fn decompress_error(
    path: &Path,
    offset: u64,
    compression: &'static str,
    e: &std::io::Error,
) -> RecordingError {
    RecordingError::Decompress {
        path: path.to_owned(),
        offset,
        compression,
        why: e.to_string(),
    }
}

/// One message found inside a chunk or a run of loose records.
#[derive(Debug, Clone, Copy)]
pub(super) struct FoundMessage {
    pub channel_id: u16,
    pub log_time: u64,
    /// The message data as a range of the walked buffer.
    pub data: (usize, usize),
    /// Where the Message record starts in the walked buffer.
    pub record_offset: usize,
}

/// What the records of a chunk (or a byte range of top-level records) contain.
#[derive(Debug, Default)]
pub(super) struct Contents {
    pub schemas: Vec<SchemaRecord>,
    pub channels: Vec<ChannelRecord>,
}

/// Walks every record of `buf[range]`, calling `on_message` for each Message record and
/// collecting Schema and Channel records when `contents` is given. `base` is added to offsets
/// in errors (the chunk's file offset, or 0 for top-level records).
pub(super) fn walk_records(
    path: &Path,
    buf: &[u8],
    range: Range<usize>,
    error_offset: impl Fn(usize) -> u64,
    mut contents: Option<&mut Contents>,
    mut on_message: impl FnMut(FoundMessage) -> Result<()>,
) -> Result<()> {
    let mut pos = range.start;
    let Some(walked) = buf.get(..range.end) else {
        return Err(malformed(
            path,
            error_offset(pos),
            "record range outside the buffer",
        ));
    };
    loop {
        let record = match record_at(walked, pos) {
            Step::End => return Ok(()),
            Step::Cut { needed, available } => {
                return Err(malformed(
                    path,
                    error_offset(pos),
                    &format!(
                        "record needs {needed} bytes but only {available} remain in the chunk"
                    ),
                ));
            }
            Step::Record(r) => r,
        };
        match record.opcode {
            op::MESSAGE => {
                let (header, data_start) = parse_message(record.body).ok_or_else(|| {
                    malformed(
                        path,
                        error_offset(pos),
                        "message record shorter than its header",
                    )
                })?;
                let start = record.offset + RECORD_PREFIX + data_start;
                if (record.end - start) as u64 > MAX_RECORD_DATA_BYTES {
                    return Err(RecordingError::TooLarge {
                        path: path.to_owned(),
                        what: "MCAP message",
                        offset: error_offset(pos),
                        declared: (record.end - start) as u64,
                        limit: MAX_RECORD_DATA_BYTES,
                    });
                }
                on_message(FoundMessage {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data: (start, record.end),
                    record_offset: record.offset,
                })?;
            }
            op::SCHEMA => {
                if let Some(c) = contents.as_deref_mut() {
                    let schema = parse_schema(record.body)
                        .ok_or_else(|| malformed(path, error_offset(pos), "bad schema record"))?;
                    c.schemas.push(schema);
                }
            }
            op::CHANNEL => {
                if let Some(c) = contents.as_deref_mut() {
                    let channel = parse_channel(record.body)
                        .ok_or_else(|| malformed(path, error_offset(pos), "bad channel record"))?;
                    c.channels.push(channel);
                }
            }
            _ => {}
        }
        pos = record.end;
    }
}

pub(super) fn malformed(path: &Path, offset: u64, what: &str) -> RecordingError {
    RecordingError::Malformed {
        path: path.to_owned(),
        format: "MCAP",
        offset,
        what: what.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_longer_than_the_buffer_is_a_cut_not_a_panic() {
        let mut buf = vec![op::MESSAGE];
        buf.extend_from_slice(&u64::MAX.to_le_bytes());
        buf.extend_from_slice(&[0; 4]);
        assert!(matches!(
            record_at(&buf, 0),
            Step::Cut { available: 13, .. }
        ));
        assert!(matches!(
            record_at(&buf[..5], 0),
            Step::Cut { needed: 9, .. }
        ));
        assert!(matches!(record_at(&buf, 13), Step::End));
    }

    #[test]
    fn a_string_length_past_the_body_fails_the_field() {
        let mut body = vec![1, 0];
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_schema(&body).is_none());
        assert!(parse_channel(&body).is_none());
    }

    /// 1.5 MB that zstd cuts into many blocks of every kind: noise (raw blocks), runs (RLE)
    /// and text (compressed).
    fn sample() -> Vec<u8> {
        let mut x = 0x2545_F491_u32;
        let mut v = Vec::new();
        for part in 0..12 {
            match part % 3 {
                0 => v.extend((0..131_072).map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })),
                1 => v.extend(std::iter::repeat_n(part as u8, 131_072)),
                _ => v.extend(b"lidar road truth ".iter().cycle().take(131_072).copied()),
            }
        }
        v
    }

    fn zstd_frame(data: &[u8], checksum: bool) -> Vec<u8> {
        let mut enc = zstd::stream::write::Encoder::new(Vec::new(), 3).expect("encoder");
        enc.include_checksum(checksum).expect("checksum flag");
        std::io::Write::write_all(&mut enc, data).expect("compress");
        enc.finish().expect("finish")
    }

    #[test]
    fn a_zstd_chunk_decoded_block_by_block_equals_the_data_and_its_crc() {
        let data = sample();
        for checksum in [false, true] {
            let frame = zstd_frame(&data, checksum);
            let ends = zstd_block_ends(&frame).expect("one plain frame");
            assert!(ends.len() >= 12, "{} blocks", ends.len());
            assert_eq!(ends.last(), Some(&frame.len()));
            assert!(ends.windows(2).all(|w| w[0] < w[1]));
            let crc = crc32fast::hash(&data);
            let out = zstd_in_place(Path::new("t.mcap"), 7, &frame, data.len() as u64, crc)
                .expect("decodes");
            assert!(out[..] == data[..], "checksum {checksum}");
            let err = zstd_in_place(Path::new("t.mcap"), 7, &frame, data.len() as u64, crc ^ 1)
                .expect_err("a wrong CRC");
            assert!(
                matches!(err, RecordingError::CrcMismatch { offset: 7, .. }),
                "{err}"
            );
        }
    }

    #[test]
    fn a_zstd_chunk_that_is_not_one_plain_frame_still_decodes_and_is_checked() {
        let data = sample();
        let (a, b) = data.split_at(500_000);
        let mut two = zstd_frame(a, false);
        two.extend(zstd_frame(b, true));
        assert!(zstd_block_ends(&two).is_none(), "two frames");
        let crc = crc32fast::hash(&data);
        let out =
            zstd_in_place(Path::new("t.mcap"), 0, &two, data.len() as u64, crc).expect("decodes");
        assert!(out[..] == data[..]);
        assert!(zstd_block_ends(b"not zstd at all").is_none());
        let one = zstd_frame(&data, false);
        assert!(
            zstd_block_ends(&one[..one.len() - 1]).is_none(),
            "cut short"
        );
    }

    #[test]
    fn a_zstd_chunk_that_lies_about_its_size_is_an_error_not_a_panic() {
        let data = sample();
        let frame = zstd_frame(&data, false);
        for declared in [data.len() as u64 - 1, data.len() as u64 + 1, 0] {
            let err = zstd_in_place(Path::new("t.mcap"), 3, &frame, declared, 0)
                .expect_err("the size is a lie");
            assert!(
                matches!(err, RecordingError::Decompress { offset: 3, .. }),
                "{err}"
            );
        }
        // A frame cut inside a block: zstd runs out of input.
        let cut = &frame[..frame.len() / 2];
        let err = zstd_in_place(Path::new("t.mcap"), 3, cut, data.len() as u64, 0)
            .expect_err("a cut frame");
        assert!(
            matches!(
                err,
                RecordingError::Decompress {
                    offset: 3,
                    compression: "zstd",
                    ..
                }
            ),
            "a cut frame is a zstd decompression error at the chunk's offset: {err}"
        );
    }
}
