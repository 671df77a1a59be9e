//! A plain MCAP file, read over a memory map.
//!
//! Two layouts are read the same way, as blocks merged into log-time order by
//! the crate's `ChunkMerge`:
//! - **indexed**: the summary section (found through the footer) lists schemas, channels and
//!   one chunk index per chunk; nothing else is read at open.
//! - **linear**: no usable summary, or the file is cut short. `open` walks the records once
//!   from the start, decompressing chunks to learn their channels and time ranges, stops at
//!   the first incomplete record and reports how much it recovered (`mcap_truncated`).
//!   Messages outside chunks are grouped into runs that load like chunks.

mod records;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::op;
use rayon::prelude::*;
use roadtruth_types::Stamp;

use crate::chunk_buf::SharedBuf;
use crate::error::{RecordingError, Result};
use crate::mapped::MappedFile;
use crate::merge::{self, Plan};
use crate::source::{
    Body, Bytes, Channel, Encoding, Format, Source, SourceInfo, SourceMessage, Warning, WarningSink,
};
use records::{
    ChannelRecord, ChunkData, ChunkRecord, Contents, FOOTER_RECORD_LEN, MAGIC, RECORD_PREFIX,
    SchemaRecord, Step, malformed, record_at,
};

/// Messages outside chunks are loaded in runs of at most this many, like small chunks.
const LOOSE_RUN_MESSAGES: usize = 4096;

/// An open MCAP file.
#[derive(Debug)]
pub struct McapSource {
    info: SourceInfo,
    path: PathBuf,
    map: Arc<MappedFile>,
    /// What can be loaded, each with the MCAP channel ids it holds.
    blocks: Vec<Block>,
    /// MCAP channel id → dense channel id (channels with an unknown encoding are absent).
    dense: HashMap<u16, u32>,
}

/// A loadable unit of messages.
#[derive(Debug, Clone)]
pub(crate) struct Block {
    kind: BlockKind,
    start: Stamp,
    end: Stamp,
    /// MCAP channel ids present; `None` when the index does not say.
    channels: Option<Vec<u16>>,
}

#[derive(Debug, Clone, Copy)]
enum BlockKind {
    /// A Chunk record at this file offset.
    Chunk { offset: usize },
    /// Top-level Message records in this byte range.
    Loose { start: usize, end: usize },
}

impl McapSource {
    /// Opens an MCAP file: through its summary when it has one, else by a linear scan that
    /// recovers every complete message of a truncated file.
    pub fn open(path: &Path, warnings: &WarningSink) -> Result<Self> {
        let file = File::open(path).map_err(|e| RecordingError::io(path, e))?;
        let size = file
            .metadata()
            .map_err(|e| RecordingError::io(path, e))?
            .len();
        if size == 0 {
            return Err(truncated(path, "MCAP magic", 0, MAGIC.len() as u64, 0));
        }
        let map = Arc::new(MappedFile::open(path)?);
        let buf = &map[..];
        if !buf.starts_with(MAGIC) {
            if MAGIC.starts_with(buf) {
                return Err(truncated(
                    path,
                    "MCAP magic",
                    0,
                    MAGIC.len() as u64,
                    buf.len() as u64,
                ));
            }
            return Err(malformed(
                path,
                0,
                "the file does not start with the MCAP magic",
            ));
        }
        let header_end = match record_at(buf, MAGIC.len()) {
            Step::Record(r) if r.opcode == op::HEADER => r.end,
            Step::Record(r) => {
                return Err(malformed(
                    path,
                    MAGIC.len() as u64,
                    &format!(
                        "expected the header record (opcode 0x01), found opcode {:#04x}",
                        r.opcode
                    ),
                ));
            }
            Step::End => {
                return Err(truncated(
                    path,
                    "MCAP header record",
                    8,
                    RECORD_PREFIX as u64,
                    0,
                ));
            }
            Step::Cut { needed, available } => {
                return Err(truncated(path, "MCAP header record", 8, needed, available));
            }
        };

        let index = match read_summary(path, buf) {
            Ok(index) => index,
            Err(e) => {
                warnings.push(Warning::new(
                    "mcap_bad_summary",
                    format!("{e}; reading the file linearly instead"),
                ));
                None
            }
        };
        let (schemas, channels, blocks) = if let Some(index) = index {
            (index.schemas, index.channels, index.blocks)
        } else {
            let scan = scan_linear(path, buf, header_end)?;
            if let Some(end) = scan.valid_end {
                warnings.push(Warning::new(
                    "mcap_truncated",
                    format!(
                        "{}: no footer at the end of the file (cut short?); {} complete \
                         messages recovered up to byte offset {end} of {}",
                        path.display(),
                        scan.message_count,
                        buf.len()
                    ),
                ));
            }
            (scan.schemas, scan.channels, scan.blocks)
        };
        let (channels, dense) = dense_channels(path, &schemas, &channels, warnings);
        // Whatever the scan touched leaves the resident set; reading maps pages back in chunk
        // by chunk.
        map.release(0..map.len());
        Ok(Self {
            info: SourceInfo {
                format: Format::Mcap,
                path: path.to_owned(),
                size_bytes: size,
                channels,
            },
            path: path.to_owned(),
            map,
            blocks,
            dense,
        })
    }

    /// How to load one block: compressed chunks decompress in the background, owning a handle
    /// on the map; everything else is read now.
    fn plan(&self, block: &Block, selected: &[bool]) -> Plan<'_> {
        if let BlockKind::Chunk { offset } = block.kind {
            match chunk_at(&self.path, &self.map, offset) {
                Ok(chunk) if !chunk.compression.is_empty() => {
                    let map = Arc::clone(&self.map);
                    let path = self.path.clone();
                    return Plan::Decompress(Box::new(move || {
                        match records::decompress(&path, &map, &chunk)? {
                            ChunkData::Shared(buf) => Ok(buf),
                            ChunkData::Borrowed(b) => Ok(Arc::new(SharedBuf::from(b.to_vec()))),
                        }
                    }));
                }
                Ok(_) => {}
                Err(e) => return Plan::Ready(Err(e)),
            }
        }
        Plan::Ready(self.load(block, selected))
    }

    /// The selected messages of a decompressed chunk, as ranges of its shared buffer.
    fn parse_chunk(
        &self,
        chunk_offset: u64,
        shared: &Arc<SharedBuf>,
        selected: &[bool],
    ) -> Result<Vec<SourceMessage<'static>>> {
        let mut out = Vec::new();
        records::walk_records(
            &self.path,
            shared,
            0..shared.len(),
            |_| chunk_offset,
            None,
            |m| {
                let channel = self
                    .dense
                    .get(&m.channel_id)
                    .filter(|&&id| selected.get(id as usize).copied().unwrap_or(false));
                if let Some(&channel) = channel {
                    out.push(SourceMessage {
                        channel,
                        log_time: stamp(&self.path, chunk_offset, m.log_time)?,
                        offset: chunk_offset,
                        body: Body::Raw(Bytes::Shared {
                            buf: Arc::clone(shared),
                            start: m.data.0,
                            end: m.data.1,
                        }),
                    });
                }
                Ok(())
            },
        )?;
        Ok(out)
    }

    /// The bytes of the file a block occupies.
    fn block_range(&self, block: &Block) -> Option<std::ops::Range<usize>> {
        match block.kind {
            BlockKind::Loose { start, end } => Some(start..end),
            BlockKind::Chunk { offset } => {
                let chunk = chunk_at(&self.path, &self.map, offset).ok()?;
                Some(chunk.offset..chunk.data.end)
            }
        }
    }

    /// The selected messages of one block.
    fn load(&self, block: &Block, selected: &[bool]) -> Result<Vec<SourceMessage<'_>>> {
        let buf = &self.map[..];
        let wanted = |channel_id: u16| {
            self.dense
                .get(&channel_id)
                .filter(|&&id| selected.get(id as usize).copied().unwrap_or(false))
                .copied()
        };
        let mut out = Vec::new();
        match block.kind {
            BlockKind::Loose { start, end } => {
                records::walk_records(
                    &self.path,
                    buf,
                    start..end,
                    |p| p as u64,
                    None,
                    |m| {
                        if let Some(channel) = wanted(m.channel_id) {
                            out.push(SourceMessage {
                                channel,
                                log_time: stamp(&self.path, m.record_offset as u64, m.log_time)?,
                                offset: m.record_offset as u64,
                                body: Body::Raw(Bytes::Borrowed(&buf[m.data.0..m.data.1])),
                            });
                        }
                        Ok(())
                    },
                )?;
            }
            BlockKind::Chunk { offset } => {
                let chunk = chunk_at(&self.path, buf, offset)?;
                let data = records::decompress(&self.path, buf, &chunk)?;
                match &data {
                    ChunkData::Borrowed(_) => {
                        // Zero-copy: the records are the file's own bytes.
                        records::walk_records(
                            &self.path,
                            buf,
                            chunk.data.clone(),
                            |p| p as u64,
                            None,
                            |m| {
                                if let Some(channel) = wanted(m.channel_id) {
                                    let offset = m.record_offset as u64;
                                    out.push(SourceMessage {
                                        channel,
                                        log_time: stamp(&self.path, offset, m.log_time)?,
                                        offset,
                                        body: Body::Raw(Bytes::Borrowed(&buf[m.data.0..m.data.1])),
                                    });
                                }
                                Ok(())
                            },
                        )?;
                    }
                    ChunkData::Shared(shared) => {
                        out = self.parse_chunk(chunk.offset as u64, shared, selected)?;
                    }
                }
            }
        }
        Ok(out)
    }
}

impl Source for McapSource {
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

impl merge::Chunked for McapSource {
    type Block = Block;

    fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    fn time_range(&self, block: &Block) -> (Stamp, Stamp) {
        (block.start, block.end)
    }

    fn holds_selected(&self, block: &Block, selected: &[bool]) -> bool {
        match &block.channels {
            None => true,
            Some(ids) => ids.iter().any(|id| {
                self.dense
                    .get(id)
                    .is_some_and(|&d| selected.get(d as usize).copied().unwrap_or(false))
            }),
        }
    }

    fn plan<'s>(&'s self, block: &Block, selected: &[bool]) -> Plan<'s> {
        McapSource::plan(self, block, selected)
    }

    fn parse_decompressed(
        &self,
        block: &Block,
        buf: &Arc<SharedBuf>,
        selected: &[bool],
    ) -> Result<Vec<SourceMessage<'static>>> {
        let offset = match block.kind {
            BlockKind::Chunk { offset } => offset as u64,
            BlockKind::Loose { start, .. } => start as u64,
        };
        self.parse_chunk(offset, buf, selected)
    }

    fn release(&self, block: &Block) {
        if let Some(range) = self.block_range(block) {
            self.map.release(range);
        }
    }
}

/// What the summary section says, when it is complete and consistent.
struct Index {
    schemas: Vec<SchemaRecord>,
    channels: Vec<ChannelRecord>,
    blocks: Vec<Block>,
}

/// Reads the summary through the footer. `Ok(None)` when the file has no footer or no summary
/// with chunk indexes (read linearly); `Err` when the summary exists but cannot be trusted.
fn read_summary(path: &Path, buf: &[u8]) -> Result<Option<Index>> {
    let Some(footer_pos) = read_footer_pos(buf) else {
        return Ok(None);
    };
    let Step::Record(footer) = record_at(buf, footer_pos) else {
        return Ok(None);
    };
    let Some(footer) = records::parse_footer(footer.body) else {
        return Ok(None);
    };
    if footer.summary_start == 0 {
        return Ok(None);
    }
    let summary_start = usize::try_from(footer.summary_start)
        .ok()
        .filter(|&s| s >= MAGIC.len() && s <= footer_pos)
        .ok_or_else(|| {
            malformed(
                path,
                footer_pos as u64,
                &format!(
                    "footer's summary_start {} lies outside the file",
                    footer.summary_start
                ),
            )
        })?;
    if footer.summary_crc != 0 {
        // The CRC covers the summary and the footer up to (not including) its crc field.
        let covered = &buf[summary_start..footer_pos + RECORD_PREFIX + 16];
        let actual = crc32fast::hash(covered);
        if actual != footer.summary_crc {
            return Err(malformed(
                path,
                summary_start as u64,
                &format!(
                    "summary CRC failed (expected {:08X}, got {actual:08X})",
                    footer.summary_crc
                ),
            ));
        }
    }
    let mut contents = Contents::default();
    let mut blocks = Vec::new();
    let mut pos = summary_start;
    while pos < footer_pos {
        let record = match record_at(&buf[..footer_pos], pos) {
            Step::Record(r) => r,
            Step::End => break,
            Step::Cut { .. } => {
                return Err(malformed(
                    path,
                    pos as u64,
                    "summary record runs into the footer",
                ));
            }
        };
        let bad = |what: &str| malformed(path, pos as u64, what);
        match record.opcode {
            op::SCHEMA => contents
                .schemas
                .push(records::parse_schema(record.body).ok_or_else(|| bad("bad schema record"))?),
            op::CHANNEL => contents.channels.push(
                records::parse_channel(record.body).ok_or_else(|| bad("bad channel record"))?,
            ),
            op::CHUNK_INDEX => {
                let ci = records::parse_chunk_index(record.body)
                    .ok_or_else(|| bad("bad chunk index record"))?;
                let end = ci.chunk_start_offset.checked_add(ci.chunk_length);
                let offset = usize::try_from(ci.chunk_start_offset)
                    .ok()
                    .filter(|&o| o >= MAGIC.len() && end.is_some_and(|e| e <= summary_start as u64))
                    .ok_or_else(|| {
                        bad(&format!(
                            "chunk index points at bytes {}..+{} outside the data section",
                            ci.chunk_start_offset, ci.chunk_length
                        ))
                    })?;
                blocks.push(Block {
                    kind: BlockKind::Chunk { offset },
                    start: stamp(path, pos as u64, ci.message_start_time)?,
                    end: stamp(path, pos as u64, ci.message_end_time)?,
                    channels: (!ci.channels.is_empty()).then_some(ci.channels),
                });
            }
            _ => {}
        }
        pos = record.end;
    }
    if blocks.is_empty() || contents.channels.is_empty() {
        return Ok(None);
    }
    Ok(Some(Index {
        schemas: contents.schemas,
        channels: contents.channels,
        blocks,
    }))
}

/// What a linear scan found.
struct LinearScan {
    schemas: Vec<SchemaRecord>,
    channels: Vec<ChannelRecord>,
    blocks: Vec<Block>,
    message_count: u64,
    /// Where the complete records end, when the file has no footer.
    valid_end: Option<usize>,
}

/// Walks the data section from the header on, stopping at the data end / footer record or at
/// the first incomplete record.
fn scan_linear(path: &Path, buf: &[u8], header_end: usize) -> Result<LinearScan> {
    let mut contents = Contents::default();
    let mut chunk_offsets = Vec::new();
    let mut blocks: Vec<(usize, Block)> = Vec::new();
    let mut message_count = 0u64;
    let mut loose: Option<LooseRun> = None;
    let mut pos = header_end;
    let mut ended = false;
    while let Step::Record(record) = record_at(buf, pos) {
        match record.opcode {
            op::MESSAGE => {
                let (header, _) = records::parse_message(record.body).ok_or_else(|| {
                    malformed(path, pos as u64, "message record shorter than its header")
                })?;
                let t = stamp(path, pos as u64, header.log_time)?;
                let run = loose.get_or_insert_with(|| LooseRun::new(pos));
                run.add(record.end, t, header.channel_id);
                message_count += 1;
                if run.count >= LOOSE_RUN_MESSAGES
                    && let Some(run) = loose.take()
                {
                    blocks.push(run.into_block());
                }
            }
            op::CHUNK => {
                if let Some(run) = loose.take() {
                    blocks.push(run.into_block());
                }
                chunk_offsets.push(pos);
            }
            op::SCHEMA => contents.schemas.push(
                records::parse_schema(record.body)
                    .ok_or_else(|| malformed(path, pos as u64, "bad schema record"))?,
            ),
            op::CHANNEL => contents.channels.push(
                records::parse_channel(record.body)
                    .ok_or_else(|| malformed(path, pos as u64, "bad channel record"))?,
            ),
            op::DATA_END | op::FOOTER => {
                ended = true;
                pos = record.end;
                break;
            }
            _ => {}
        }
        pos = record.end;
    }
    if let Some(run) = loose.take() {
        blocks.push(run.into_block());
    }
    let footer_ok = read_footer_pos(buf).is_some();
    let valid_end = (!(ended && footer_ok)).then_some(pos);

    // Chunks carry their own schema and channel records, so each is decompressed once here, in
    // parallel, to learn its channels and real time range.
    let scanned: Vec<Result<(Contents, Option<Block>, u64)>> = chunk_offsets
        .par_iter()
        .map(|&offset| scan_chunk(path, buf, offset))
        .collect();
    for (offset, result) in chunk_offsets.iter().zip(scanned) {
        let (chunk_contents, block, count) = result?;
        contents.schemas.extend(chunk_contents.schemas);
        contents.channels.extend(chunk_contents.channels);
        message_count += count;
        if let Some(block) = block {
            blocks.push((*offset, block));
        }
    }
    // File order, so that ChunkMerge's stable sort keeps equal start times in file order.
    blocks.sort_by_key(|(offset, _)| *offset);
    Ok(LinearScan {
        schemas: contents.schemas,
        channels: contents.channels,
        blocks: blocks.into_iter().map(|(_, b)| b).collect(),
        message_count,
        valid_end,
    })
}

/// The footer's position when the file ends with a footer record and the magic.
fn read_footer_pos(buf: &[u8]) -> Option<usize> {
    let pos = buf.len().checked_sub(MAGIC.len() + FOOTER_RECORD_LEN)?;
    if pos < MAGIC.len() || !buf.ends_with(MAGIC) {
        return None;
    }
    match record_at(buf, pos) {
        Step::Record(r) if r.opcode == op::FOOTER && r.end == buf.len() - MAGIC.len() => Some(pos),
        _ => None,
    }
}

/// Decompresses one chunk to list its schemas, channels, message count and time range.
fn scan_chunk(path: &Path, buf: &[u8], offset: usize) -> Result<(Contents, Option<Block>, u64)> {
    let chunk = chunk_at(path, buf, offset)?;
    let data = records::decompress(path, buf, &chunk)?;
    let mut contents = Contents::default();
    let mut ids = BTreeSet::new();
    let mut range: Option<(Stamp, Stamp)> = None;
    let mut count = 0u64;
    let (walked, span, error_offset): (&[u8], _, Box<dyn Fn(usize) -> u64>) = match &data {
        ChunkData::Borrowed(_) => (buf, chunk.data.clone(), Box::new(|p| p as u64)),
        ChunkData::Shared(s) => (s, 0..s.len(), Box::new(move |_| offset as u64)),
    };
    records::walk_records(path, walked, span, error_offset, Some(&mut contents), |m| {
        let t = stamp(path, offset as u64, m.log_time)?;
        ids.insert(m.channel_id);
        range = Some(range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        count += 1;
        Ok(())
    })?;
    let block = range.map(|(start, end)| Block {
        kind: BlockKind::Chunk { offset },
        start,
        end,
        channels: Some(ids.into_iter().collect()),
    });
    Ok((contents, block, count))
}

/// The Chunk record at `offset`, checked to be one.
fn chunk_at(path: &Path, buf: &[u8], offset: usize) -> Result<ChunkRecord> {
    match record_at(buf, offset) {
        Step::Record(r) if r.opcode == op::CHUNK => records::parse_chunk(&r)
            .ok_or_else(|| malformed(path, offset as u64, "bad chunk record header")),
        Step::Record(r) => Err(malformed(
            path,
            offset as u64,
            &format!(
                "expected a chunk record (opcode 0x06), found opcode {:#04x}",
                r.opcode
            ),
        )),
        Step::End => Err(truncated(
            path,
            "MCAP chunk record",
            offset as u64,
            RECORD_PREFIX as u64,
            0,
        )),
        Step::Cut { needed, available } => Err(truncated(
            path,
            "MCAP chunk record",
            offset as u64,
            needed,
            available,
        )),
    }
}

/// A run of consecutive top-level Message records.
struct LooseRun {
    start: usize,
    end: usize,
    range: (Stamp, Stamp),
    ids: BTreeSet<u16>,
    count: usize,
}

impl LooseRun {
    fn new(start: usize) -> Self {
        Self {
            start,
            end: start,
            range: (Stamp(i64::MAX), Stamp(i64::MIN)),
            ids: BTreeSet::new(),
            count: 0,
        }
    }

    fn add(&mut self, end: usize, t: Stamp, channel_id: u16) {
        self.end = end;
        self.range = (self.range.0.min(t), self.range.1.max(t));
        self.ids.insert(channel_id);
        self.count += 1;
    }

    fn into_block(self) -> (usize, Block) {
        (
            self.start,
            Block {
                kind: BlockKind::Loose {
                    start: self.start,
                    end: self.end,
                },
                start: self.range.0,
                end: self.range.1,
                channels: Some(self.ids.into_iter().collect()),
            },
        )
    }
}

/// Dense channels in MCAP id order, resolving schemas; channels whose message encoding
/// roadtruth cannot decode are left out with a warning.
fn dense_channels(
    path: &Path,
    schemas: &[SchemaRecord],
    channels: &[ChannelRecord],
    warnings: &WarningSink,
) -> (Vec<Channel>, HashMap<u16, u32>) {
    let schemas: HashMap<u16, &SchemaRecord> = schemas.iter().map(|s| (s.id, s)).collect();
    // First definition wins; repeats in the summary or later chunks are the same channel.
    let mut by_id: BTreeMap<u16, &ChannelRecord> = BTreeMap::new();
    for c in channels {
        by_id.entry(c.id).or_insert(c);
    }
    let mut out = Vec::new();
    let mut dense = HashMap::new();
    for (id, c) in by_id {
        let encoding = match c.message_encoding.as_str() {
            "cdr" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            other => {
                warnings.push(Warning::new(
                    "mcap_unknown_encoding",
                    format!(
                        "{}: channel {} ({}) uses message encoding {other:?}, which roadtruth \
                         does not decode; its messages are skipped",
                        path.display(),
                        id,
                        c.topic
                    ),
                ));
                continue;
            }
        };
        let schema = schemas.get(&c.schema_id);
        if schema.is_none() && c.schema_id != 0 {
            warnings.push(Warning::new(
                "mcap_missing_schema",
                format!(
                    "{}: channel {} ({}) refers to schema {}, which the file does not contain",
                    path.display(),
                    id,
                    c.topic,
                    c.schema_id
                ),
            ));
        }
        let dense_id = out.len() as u32;
        dense.insert(id, dense_id);
        out.push(Channel {
            id: dense_id,
            topic: c.topic.clone(),
            message_type: schema.map(|s| s.name.clone()).unwrap_or_default(),
            encoding,
            definition: schema.and_then(|s| s.data.clone()),
        });
    }
    (out, dense)
}

fn stamp(path: &Path, offset: u64, log_time: u64) -> Result<Stamp> {
    i64::try_from(log_time).map(Stamp).map_err(|_| {
        malformed(
            path,
            offset,
            &format!("log time {log_time} ns is past the year 2262 (over i64::MAX)"),
        )
    })
}

fn truncated(
    path: &Path,
    what: &'static str,
    offset: u64,
    needed: u64,
    available: u64,
) -> RecordingError {
    RecordingError::Truncated {
        path: path.to_owned(),
        format: "MCAP",
        what,
        offset,
        needed,
        available,
    }
}
