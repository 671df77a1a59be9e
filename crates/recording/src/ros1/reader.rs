//! The mmap adapter around the record parser: at open, the bag header and the index (or, when
//! the index is missing or unusable, a linear scan of every record); while reading, one chunk
//! decompressed at a time per worker and merged into log-time order.

// `RecordingError` is the crate-wide error type and large; boxing belongs in error.rs, for
// every reader at once.
#![allow(clippy::result_large_err)]

use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::io::Read;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use roadtruth_types::Stamp;

use crate::chunk_buf::{self, SharedBuf};
use crate::error::{RecordingError, Result};
use crate::mapped::MappedFile;
use crate::merge::{self, Plan};
use crate::ros1::Compression;
use crate::ros1::record::{
    self, ConnectionHeader, FORMAT, Fault, Framed, MAGIC, Origin, RawRecord, Record, op,
};
use crate::source::{
    self, Body, Bytes, Channel, Encoding, Format, Source, SourceInfo, SourceMessage, Warning,
    WarningSink,
};

/// Top-level messages (outside chunks) are grouped into blocks of at most this many, so the
/// merge holds a bounded number of them at once.
const LOOSE_MESSAGES_PER_BLOCK: u64 = 1024;

/// An open ROS1 bag v2.0, memory-mapped.
#[derive(Debug)]
pub struct Ros1Bag {
    info: SourceInfo,
    map: Arc<MappedFile>,
    /// Bag connection id → channel id. Connections sharing topic and type share a channel.
    channel_of: HashMap<u32, u32>,
    blocks: Vec<Block>,
}

/// A unit the merge loads at once: a chunk, or a run of messages stored outside chunks.
#[derive(Debug, Clone)]
pub(crate) struct Block {
    kind: BlockKind,
    start: Stamp,
    end: Stamp,
    /// Messages per bag connection id.
    counts: Vec<(u32, u64)>,
}

#[derive(Debug, Clone)]
enum BlockKind {
    /// The chunk record at file offset `offset`; `data` is its stored (maybe compressed) data.
    Chunk {
        offset: u64,
        compression: Compression,
        size: u64,
        data: Range<usize>,
    },
    /// Whole top-level records in `range` of the file.
    Loose { range: Range<usize> },
}

impl Ros1Bag {
    /// Opens a bag: reads its index, or scans every record when the index is missing or
    /// unusable (pushing a warning that says why and where).
    pub fn open(path: &Path, warnings: &WarningSink) -> Result<Self> {
        let map = Arc::new(MappedFile::open(path)?);
        let Survey {
            connections,
            blocks,
            ..
        } = survey(&map, path, warnings)?;
        // Whatever the survey touched (the index at the end, or every record) leaves the
        // resident set; reading maps pages back in chunk by chunk.
        map.release(0..map.len());
        let (channels, channel_of) = channels(&connections);
        let info = SourceInfo {
            format: Format::Ros1Bag,
            path: path.to_owned(),
            size_bytes: source::size_on_disk(path),
            channels,
        };
        Ok(Self {
            info,
            map,
            channel_of,
            blocks,
        })
    }

    fn selected_channel(&self, conn: u32, selected: &[bool]) -> Option<u32> {
        let channel = *self.channel_of.get(&conn)?;
        selected
            .get(channel as usize)
            .copied()
            .unwrap_or(false)
            .then_some(channel)
    }

    /// How to load one block: compressed chunks decompress in the background, owning a handle
    /// on the map; everything else is read now.
    fn plan(&self, block: &Block, selected: &[bool]) -> Plan<'_> {
        if let BlockKind::Chunk {
            offset,
            compression,
            size,
            data,
        } = &block.kind
            && *compression != Compression::None
        {
            let (map, path) = (Arc::clone(&self.map), self.info.path.clone());
            let (offset, compression, size, data) = (*offset, *compression, *size, data.clone());
            return Plan::Decompress(Box::new(move || {
                let stored = map.get(data).ok_or_else(|| out_of_file(&path, offset))?;
                decompress(&path, offset, compression, size, stored)
            }));
        }
        Plan::Ready(self.load(block, selected))
    }

    /// The selected messages of a decompressed chunk, as ranges of its shared buffer.
    fn parse_chunk(
        &self,
        offset: u64,
        buf: &Arc<SharedBuf>,
        selected: &[bool],
    ) -> Result<Vec<SourceMessage<'static>>> {
        let wanted = |conn| self.selected_channel(conn, selected);
        let origin = Origin::Chunk { offset };
        messages_in(buf, origin, &self.info.path, wanted, |r, _| {
            let bytes = Bytes::Shared {
                buf: Arc::clone(buf),
                start: r.start,
                end: r.end,
            };
            (bytes, offset)
        })
    }

    /// The selected messages of one block, in file order.
    fn load(&self, block: &Block, selected: &[bool]) -> Result<Vec<SourceMessage<'_>>> {
        let path = self.info.path.as_path();
        let wanted = |conn| self.selected_channel(conn, selected);
        match &block.kind {
            BlockKind::Chunk {
                offset,
                compression,
                size,
                data,
            } => {
                let Some(stored) = self.map.get(data.clone()) else {
                    return Err(out_of_file(path, *offset));
                };
                if *compression == Compression::None {
                    let base = data.start;
                    return messages_in(
                        stored,
                        Origin::File { base: base as u64 },
                        path,
                        wanted,
                        |r, rec| (Bytes::Borrowed(&stored[r]), (base + rec) as u64),
                    );
                }
                let buf = decompress(path, *offset, *compression, *size, stored)?;
                self.parse_chunk(*offset, &buf, selected)
            }
            BlockKind::Loose { range } => {
                let Some(stored) = self.map.get(range.clone()) else {
                    return Err(out_of_file(path, range.start as u64));
                };
                let base = range.start;
                messages_in(
                    stored,
                    Origin::File { base: base as u64 },
                    path,
                    wanted,
                    |r, rec| (Bytes::Borrowed(&stored[r]), (base + rec) as u64),
                )
            }
        }
    }
}

impl Source for Ros1Bag {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn messages<'s>(
        &'s self,
        selected: &[bool],
        _warnings: &WarningSink,
    ) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's> {
        merge::read_chunked(self, selected)
    }
}

impl merge::Chunked for Ros1Bag {
    type Block = Block;

    fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    fn time_range(&self, block: &Block) -> (Stamp, Stamp) {
        (block.start, block.end)
    }

    fn holds_selected(&self, block: &Block, selected: &[bool]) -> bool {
        block
            .counts
            .iter()
            .any(|&(conn, n)| n > 0 && self.selected_channel(conn, selected).is_some())
    }

    fn plan<'s>(&'s self, block: &Block, selected: &[bool]) -> Plan<'s> {
        Ros1Bag::plan(self, block, selected)
    }

    fn parse_decompressed(
        &self,
        block: &Block,
        buf: &Arc<SharedBuf>,
        selected: &[bool],
    ) -> Result<Vec<SourceMessage<'static>>> {
        let offset = match &block.kind {
            BlockKind::Chunk { offset, .. } => *offset,
            BlockKind::Loose { range } => range.start as u64,
        };
        self.parse_chunk(offset, buf, selected)
    }

    fn release(&self, block: &Block) {
        self.map.release(match &block.kind {
            BlockKind::Chunk { data, .. } => data.clone(),
            BlockKind::Loose { range } => range.clone(),
        });
    }
}

fn out_of_file(path: &Path, offset: u64) -> RecordingError {
    RecordingError::Malformed {
        path: path.to_owned(),
        format: FORMAT,
        offset,
        what: "record lies outside the mapped file".into(),
    }
}

/// The message records of `buf` that `wanted` maps to a channel. `make` turns a payload range
/// and the record's position (both inside `buf`) into the payload bytes and the offset to report.
fn messages_in<'s>(
    buf: &[u8],
    origin: Origin,
    path: &Path,
    wanted: impl Fn(u32) -> Option<u32>,
    mut make: impl FnMut(Range<usize>, usize) -> (Bytes<'s>, u64),
) -> Result<Vec<SourceMessage<'s>>> {
    let mut out = Vec::new();
    for raw in record::records(buf) {
        let raw = raw.map_err(|f| f.into_error(path, origin))?;
        if record::op_of(&raw).map_err(|f| f.into_error(path, origin))? != op::MESSAGE_DATA {
            continue;
        }
        let Record::Message { conn, time, data } =
            Record::parse(&raw).map_err(|f| f.into_error(path, origin))?
        else {
            continue;
        };
        let Some(channel) = wanted(conn) else {
            continue;
        };
        let payload = raw.data_start..raw.data_start + data.len();
        let (bytes, offset) = make(payload, raw.start);
        out.push(SourceMessage {
            channel,
            log_time: time,
            offset,
            body: Body::Raw(bytes),
        });
    }
    Ok(out)
}

/// Decompresses a chunk's data into exactly its declared `size` bytes.
fn decompress(
    path: &Path,
    offset: u64,
    compression: Compression,
    size: u64,
    stored: &[u8],
) -> Result<Arc<SharedBuf>> {
    let fail = |why: String| RecordingError::Decompress {
        path: path.to_owned(),
        offset,
        compression: compression.name(),
        why,
    };
    // `size` was checked against MAX_CHUNK_BYTES when parsed, but it is still only a claim:
    // start from what the stored bytes plausibly expand to and let real output grow the buffer,
    // reading at most one byte past the claim to detect a lie.
    let claimed = usize::try_from(size).map_err(|_| fail(format!("size {size} exceeds memory")))?;
    let mut out = chunk_buf::take(claimed.min(stored.len().saturating_mul(8)));
    let read = match compression {
        Compression::None => {
            out.extend_from_slice(stored);
            Ok(stored.len())
        }
        Compression::Bz2 => bzip2::read::BzDecoder::new(stored)
            .take(size + 1)
            .read_to_end(&mut out),
        Compression::Lz4 => lz4_flex::frame::FrameDecoder::new(stored)
            .take(size + 1)
            .read_to_end(&mut out),
    };
    read.map_err(|e| fail(e.to_string()))?;
    if out.len() as u64 > size {
        return Err(fail(format!(
            "produced more than the {size} bytes the chunk declares"
        )));
    }
    if (out.len() as u64) < size {
        return Err(fail(format!(
            "produced {} bytes, the chunk declares {size}",
            out.len()
        )));
    }
    Ok(Arc::new(SharedBuf::from(out)))
}

/// Channels from connection records: one per distinct (topic, type), ids dense in order of the
/// lowest bag connection id; and the map from every bag connection id to its channel.
fn channels(connections: &[(u32, ConnectionHeader)]) -> (Vec<Channel>, HashMap<u32, u32>) {
    let mut sorted: Vec<&(u32, ConnectionHeader)> = connections.iter().collect();
    sorted.sort_by_key(|(conn, _)| *conn);
    let mut channels: Vec<Channel> = Vec::new();
    let mut by_name: HashMap<(&str, &str), u32> = HashMap::new();
    let mut channel_of = HashMap::new();
    for (conn, header) in sorted {
        let key = (header.topic.as_str(), header.message_type.as_str());
        let id = *by_name.entry(key).or_insert_with(|| {
            let id = channels.len() as u32;
            channels.push(Channel {
                id,
                topic: header.topic.clone(),
                message_type: header.message_type.clone(),
                encoding: Encoding::Ros1,
                definition: (!header.definition.is_empty()).then(|| header.definition.clone()),
            });
            id
        });
        channel_of.insert(*conn, id);
    }
    (channels, channel_of)
}

/// What open learns about a bag's structure.
struct Survey<'a> {
    bytes: &'a [u8],
    /// The map behind `bytes`, so pages touched while checking the index can be handed back.
    map: Option<&'a MappedFile>,
    path: &'a Path,
    connections: Vec<(u32, ConnectionHeader)>,
    known: HashSet<u32>,
    blocks: Vec<Block>,
}

/// Why the index could not be used.
struct IndexProblem {
    /// The file ends before the index does.
    truncated: bool,
    why: String,
}

/// A chunk found by the scan, waiting for the index data records that follow it.
struct PendingChunk {
    offset: u64,
    compression: Compression,
    size: u64,
    data: Range<usize>,
    /// Per connection: message count and time range, from the index data records.
    hints: Vec<(u32, u64, Stamp, Stamp)>,
    hints_usable: bool,
}

/// Consecutive top-level messages being grouped into one block.
struct LooseRun {
    range: Range<usize>,
    start: Stamp,
    end: Stamp,
    counts: Vec<(u32, u64)>,
    messages: u64,
}

fn bump(counts: &mut Vec<(u32, u64)>, conn: u32, by: u64) {
    match counts.iter_mut().find(|(c, _)| *c == conn) {
        Some((_, n)) => *n += by,
        None => counts.push((conn, by)),
    }
}

/// Reads the magic and bag header, then the index or a linear scan.
fn survey<'a>(map: &'a MappedFile, path: &'a Path, warnings: &WarningSink) -> Result<Survey<'a>> {
    let bytes: &'a [u8] = map;
    let file = Origin::File { base: 0 };
    if !bytes.starts_with(MAGIC) {
        if MAGIC.starts_with(bytes) {
            return Err(RecordingError::Truncated {
                path: path.to_owned(),
                format: FORMAT,
                what: "magic `#ROSBAG V2.0`",
                offset: 0,
                needed: MAGIC.len() as u64,
                available: bytes.len() as u64,
            });
        }
        let head = &bytes[..bytes.len().min(MAGIC.len())];
        return Err(RecordingError::Malformed {
            path: path.to_owned(),
            format: FORMAT,
            offset: 0,
            what: format!(
                "expected the magic `#ROSBAG V2.0\\n`, found {:?}",
                String::from_utf8_lossy(head)
            ),
        });
    }
    let raw = record::frame(bytes, MAGIC.len())
        .and_then(Framed::complete)
        .map_err(|f| f.into_error(path, file))?;
    let (index_pos, conn_count, chunk_count) = match Record::parse(&raw) {
        Ok(Record::BagHeader {
            index_pos,
            conn_count,
            chunk_count,
        }) => (index_pos, conn_count, chunk_count),
        Ok(_) => {
            return Err(RecordingError::Malformed {
                path: path.to_owned(),
                format: FORMAT,
                offset: raw.start as u64,
                what: "expected the bag header record (op 0x03) after the magic".into(),
            });
        }
        Err(f) => return Err(f.into_error(path, file)),
    };
    let data_start = raw.end;
    let len = bytes.len() as u64;
    let mut survey = Survey {
        bytes,
        map: Some(map),
        path,
        connections: Vec::new(),
        known: HashSet::new(),
        blocks: Vec::new(),
    };
    let problem = if index_pos == 0 {
        Some(Warning::new(
            "ros1_index_missing",
            format!(
                "the bag header at byte offset {} has index_pos 0 (the recorder did not close \
                 the bag); reading every record from byte offset {data_start} instead",
                MAGIC.len()
            ),
        ))
    } else if index_pos > len {
        Some(Warning::new(
            "ros1_truncated",
            format!(
                "the bag header says the index starts at byte offset {index_pos}, past the end \
                 of the {len}-byte file; reading every record from byte offset {data_start} instead"
            ),
        ))
    } else if index_pos < data_start as u64 {
        Some(Warning::new(
            "ros1_index_missing",
            format!(
                "the bag header's index_pos {index_pos} points inside the bag header; reading \
                 every record from byte offset {data_start} instead"
            ),
        ))
    } else {
        let index_pos = index_pos as usize;
        match survey.read_index(data_start, index_pos, conn_count, chunk_count) {
            Ok(()) => {
                if survey.blocks.is_empty() {
                    // An unchunked bag: its messages sit between the header and the index.
                    survey.scan(data_start, index_pos, warnings)?;
                }
                None
            }
            Err(problem) => {
                survey.connections.clear();
                survey.known.clear();
                survey.blocks.clear();
                let code = if problem.truncated {
                    "ros1_truncated"
                } else {
                    "ros1_index_missing"
                };
                Some(Warning::new(
                    code,
                    format!(
                        "the index at byte offset {index_pos} is unusable ({}); reading every \
                         record from byte offset {data_start} instead",
                        problem.why
                    ),
                ))
            }
        }
    };
    if let Some(warning) = problem {
        warnings.push(warning);
        survey.scan(data_start, bytes.len(), warnings)?;
    }
    Ok(survey)
}

impl Survey<'_> {
    fn add_connection(&mut self, conn: u32, header: ConnectionHeader) {
        if self.known.insert(conn) {
            self.connections.push((conn, header));
        }
    }

    /// Reads the connection and chunk info records at `index_pos` and checks that every chunk
    /// they point at is a chunk record.
    fn read_index(
        &mut self,
        data_start: usize,
        index_pos: usize,
        conn_count: u32,
        chunk_count: u32,
    ) -> Result<(), IndexProblem> {
        let bytes = self.bytes;
        let bad = |truncated, why: String| IndexProblem { truncated, why };
        let mut infos = Vec::new();
        let mut pos = index_pos;
        while pos < bytes.len() {
            let raw = match record::frame(bytes, pos) {
                Ok(Framed::Record(raw)) => raw,
                Ok(Framed::Incomplete { .. }) => {
                    return Err(bad(
                        true,
                        format!("the file ends inside the index record at byte offset {pos}"),
                    ));
                }
                Err(f) => return Err(bad(false, describe_at(&f, 0))),
            };
            match Record::parse(&raw) {
                Ok(Record::Connection { conn, header }) => self.add_connection(conn, header),
                Ok(Record::ChunkInfo {
                    chunk_pos,
                    start,
                    end,
                    counts,
                }) => {
                    let counts: Vec<(u32, u64)> =
                        counts.iter().map(|(c, n)| (c, u64::from(n))).collect();
                    infos.push((chunk_pos, start, end, counts));
                }
                Ok(_) => {}
                Err(f) => return Err(bad(false, describe_at(&f, 0))),
            }
            pos = raw.end;
        }
        let conns = self.connections.len() as u64;
        if infos.len() as u64 != u64::from(chunk_count) || conns != u64::from(conn_count) {
            return Err(bad(
                infos.is_empty() && conns == 0,
                format!(
                    "the bag header declares {conn_count} connections and {chunk_count} chunks, \
                     the index lists {conns} and {}",
                    infos.len()
                ),
            ));
        }
        let data = &bytes[..index_pos];
        for (chunk_pos, start, end, counts) in infos {
            let at = usize::try_from(chunk_pos)
                .ok()
                .filter(|&p| p >= data_start && p < index_pos)
                .ok_or_else(|| {
                    bad(
                        false,
                        format!("a chunk info points at byte offset {chunk_pos}, outside the data"),
                    )
                })?;
            let raw = record::frame(data, at)
                .and_then(Framed::complete)
                .map_err(|f| bad(false, describe_at(&f, 0)))?;
            // Reading the chunk's header mapped the page-cache folio around it; give it back
            // now, or checking a 10 GB index would map gigabytes at once.
            if let Some(map) = self.map {
                map.release_around(at);
            }
            let Ok(Record::Chunk {
                compression, size, ..
            }) = Record::parse(&raw)
            else {
                return Err(bad(
                    false,
                    format!("byte offset {chunk_pos} holds no readable chunk record"),
                ));
            };
            self.blocks.push(Block {
                kind: BlockKind::Chunk {
                    offset: chunk_pos,
                    compression,
                    size,
                    data: raw.data_start..raw.end,
                },
                start,
                end,
                counts,
            });
        }
        Ok(())
    }

    /// Reads every record in `from..to`, recovering each complete chunk and top-level message,
    /// and stops with a warning at the first record that is cut off or cannot be framed.
    fn scan(&mut self, from: usize, to: usize, warnings: &WarningSink) -> Result<()> {
        let bytes = self.bytes.get(..to).unwrap_or(self.bytes);
        let path = self.path;
        let file = Origin::File { base: 0 };
        let mut pending: Option<PendingChunk> = None;
        let mut run: Option<LooseRun> = None;
        let mut pos = from;
        let stop = loop {
            if pos >= bytes.len() {
                break None;
            }
            let raw = match record::frame(bytes, pos) {
                Ok(Framed::Record(raw)) => raw,
                Ok(Framed::Incomplete {
                    what,
                    needed,
                    available,
                    ..
                }) => {
                    break Some(Warning::new(
                        "ros1_truncated",
                        format!(
                            "the file ends inside the record at byte offset {pos} ({what} needs \
                             {needed} bytes, only {available} remain)"
                        ),
                    ));
                }
                Err(f) => {
                    break Some(Warning::new(
                        "ros1_corrupt_record",
                        format!(
                            "the record at byte offset {pos} cannot be read ({})",
                            describe_at(&f, 0)
                        ),
                    ));
                }
            };
            let op = record::op_of(&raw).map_err(|f| f.into_error(path, file))?;
            if op == op::INDEX_DATA {
                if let Some(chunk) = pending.as_mut() {
                    add_hint(chunk, &raw);
                }
                pos = raw.end;
                continue;
            }
            if let Some(chunk) = pending.take() {
                self.finish_chunk(chunk, true)?;
            }
            // The index (chunk info records), a second bag header, unknown ops: nothing the
            // scan needs.
            if ![op::CHUNK, op::CONNECTION, op::MESSAGE_DATA].contains(&op) {
                pos = raw.end;
                continue;
            }
            match Record::parse(&raw).map_err(|f| f.into_error(path, file))? {
                Record::Chunk {
                    compression, size, ..
                } => {
                    if let Some(r) = run.take() {
                        self.finish_run(r);
                    }
                    pending = Some(PendingChunk {
                        offset: raw.start as u64,
                        compression,
                        size,
                        data: raw.data_start..raw.end,
                        hints: Vec::new(),
                        hints_usable: true,
                    });
                }
                Record::Connection { conn, header } => self.add_connection(conn, header),
                Record::Message { conn, time, .. } => {
                    let r = run.get_or_insert_with(|| LooseRun {
                        range: raw.start..raw.end,
                        start: time,
                        end: time,
                        counts: Vec::new(),
                        messages: 0,
                    });
                    r.range.end = raw.end;
                    r.start = r.start.min(time);
                    r.end = r.end.max(time);
                    r.messages += 1;
                    bump(&mut r.counts, conn, 1);
                    if r.messages >= LOOSE_MESSAGES_PER_BLOCK
                        && let Some(r) = run.take()
                    {
                        self.finish_run(r);
                    }
                }
                _ => {}
            }
            pos = raw.end;
        };
        if let Some(chunk) = pending.take() {
            // The file may end between two of its index data records.
            self.finish_chunk(chunk, false)?;
        }
        if let Some(r) = run.take() {
            self.finish_run(r);
        }
        if let Some(mut warning) = stop {
            let messages: u64 = self
                .blocks
                .iter()
                .flat_map(|b| b.counts.iter().map(|(_, n)| n))
                .sum();
            let _ = write!(
                warning.message,
                "; recovered the {messages} messages before it"
            );
            warnings.push(warning);
        }
        Ok(())
    }

    fn finish_run(&mut self, run: LooseRun) {
        self.blocks.push(Block {
            kind: BlockKind::Loose { range: run.range },
            start: run.start,
            end: run.end,
            counts: run.counts,
        });
    }

    /// Turns a scanned chunk into a block. Its index data records give its time range when they
    /// are `complete` (another record follows them) and name only connections already seen;
    /// otherwise (none or some cut off, or a connection first defined inside this chunk) the
    /// chunk is decompressed once to find them.
    fn finish_chunk(&mut self, chunk: PendingChunk, complete: bool) -> Result<()> {
        let from_hints = complete
            && chunk.hints_usable
            && !chunk.hints.is_empty()
            && chunk.hints.iter().all(|(c, ..)| self.known.contains(c));
        let (start, end, counts) = if from_hints {
            let start = chunk.hints.iter().map(|h| h.2).min().unwrap_or_default();
            let end = chunk.hints.iter().map(|h| h.3).max().unwrap_or_default();
            let counts = chunk.hints.iter().map(|h| (h.0, h.1)).collect();
            (start, end, counts)
        } else {
            match self.walk_chunk(&chunk)? {
                Some(found) => found,
                None => return Ok(()),
            }
        };
        self.blocks.push(Block {
            kind: BlockKind::Chunk {
                offset: chunk.offset,
                compression: chunk.compression,
                size: chunk.size,
                data: chunk.data,
            },
            start,
            end,
            counts,
        });
        Ok(())
    }

    /// Reads a chunk's records: registers its connections and returns its time range and
    /// counts (`None` when it holds no messages).
    #[allow(clippy::type_complexity)] // a one-off tuple of the three things a block needs
    fn walk_chunk(
        &mut self,
        chunk: &PendingChunk,
    ) -> Result<Option<(Stamp, Stamp, Vec<(u32, u64)>)>> {
        let path = self.path;
        let stored = self.bytes.get(chunk.data.clone()).unwrap_or_default();
        let decompressed;
        let (buf, origin): (&[u8], Origin) = if chunk.compression == Compression::None {
            let base = chunk.data.start as u64;
            (stored, Origin::File { base })
        } else {
            decompressed = decompress(path, chunk.offset, chunk.compression, chunk.size, stored)?;
            let offset = chunk.offset;
            (&decompressed, Origin::Chunk { offset })
        };
        let mut range: Option<(Stamp, Stamp)> = None;
        let mut counts = Vec::new();
        for raw in record::records(buf) {
            let raw = raw.map_err(|f| f.into_error(path, origin))?;
            let op = record::op_of(&raw).map_err(|f| f.into_error(path, origin))?;
            if op != op::CONNECTION && op != op::MESSAGE_DATA {
                continue;
            }
            match Record::parse(&raw).map_err(|f| f.into_error(path, origin))? {
                Record::Connection { conn, header } => self.add_connection(conn, header),
                Record::Message { conn, time, .. } => {
                    range = Some(range.map_or((time, time), |(s, e)| (s.min(time), e.max(time))));
                    bump(&mut counts, conn, 1);
                }
                _ => {}
            }
        }
        Ok(range.map(|(s, e)| (s, e, counts)))
    }
}

/// Adds one index data record's connection, count and time range to a scanned chunk; a record
/// that does not parse makes the chunk's hints unusable.
fn add_hint(chunk: &mut PendingChunk, raw: &RawRecord<'_>) {
    match Record::parse(raw) {
        Ok(Record::IndexData { conn, entries }) if entries.len() > 0 => {
            let start = entries.times().min().unwrap_or_default();
            let end = entries.times().max().unwrap_or_default();
            chunk.hints.push((conn, entries.len() as u64, start, end));
        }
        Ok(_) => {}
        Err(_) => chunk.hints_usable = false,
    }
}

/// A fault in words with its absolute offset, for warnings.
fn describe_at(fault: &Fault, base: u64) -> String {
    format!(
        "{} at byte offset {}",
        fault.describe(),
        base + fault.at() as u64
    )
}
