//! Time-ordered reading of chunked containers (ROS1 bags, MCAP) in bounded memory.
//!
//! Chunks are loaded lazily in order of their start time: a chunk is loaded only once the
//! earliest pending message is not earlier than its start, so at any moment the chunks in
//! memory are those whose time ranges overlap the read position, plus a few being decompressed
//! ahead on the rayon pool while the caller decodes (a compressed chunk's [`Plan`] is work that
//! owns its inputs, so it runs in the background; an uncompressed chunk is ready at once).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};

use roadtruth_types::Stamp;

use crate::chunk_buf::SharedBuf;
use crate::error::Result;
use crate::limits::MAX_CHUNKS_IN_FLIGHT;
use crate::source::SourceMessage;

/// One chunk as the container's index describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ChunkSpan {
    /// Earliest log time in the chunk.
    pub start: Stamp,
    /// Latest log time in the chunk.
    pub end: Stamp,
    /// Opaque to the merger: which chunk to load (an index into the reader's own table).
    pub key: usize,
}

/// How one chunk becomes messages.
pub(crate) enum Plan<'a> {
    /// Messages ready now (uncompressed chunks, borrowed from the map).
    Ready(Result<Vec<SourceMessage<'a>>>),
    /// Decompression that owns everything it reads (a shared map, a copy of the chunk record);
    /// it runs on the rayon pool and its output goes to the merge's `parse`.
    Decompress(Box<dyn FnOnce() -> Result<Arc<SharedBuf>> + Send>),
}

enum Pending<'a> {
    Ready(Result<Vec<SourceMessage<'a>>>),
    Running(Receiver<Result<Arc<SharedBuf>>>),
}

/// Parses a decompressed chunk into the selected messages.
type Parse<'a> =
    Box<dyn Fn(&ChunkSpan, Arc<SharedBuf>) -> Result<Vec<SourceMessage<'a>>> + Send + 'a>;

/// Merges the messages of many chunks into one log-time-ordered stream. `release` is told when
/// every message of a chunk has been handed out (readers give the chunk's mapped pages back).
pub(crate) struct ChunkMerge<'a, L, R = fn(&ChunkSpan)> {
    spans: Vec<ChunkSpan>,
    next_span: usize,
    loader: L,
    parse: Option<Parse<'a>>,
    release: R,
    prefetched: VecDeque<(ChunkSpan, Pending<'a>)>,
    /// Loaded chunks: their span and the messages not yet handed out.
    chunks: Vec<(ChunkSpan, VecDeque<SourceMessage<'a>>)>,
    free_slots: Vec<usize>,
    /// (log time, order in which the chunk was loaded, slot)
    heads: BinaryHeap<Reverse<(Stamp, u64, usize)>>,
    loaded: u64,
    failed: bool,
    /// A chunk whose last message went out with the previous `next()`: released at the start
    /// of the following call, once the caller is (usually) done with that message.
    drained: Option<ChunkSpan>,
}

impl<'a, L> ChunkMerge<'a, L>
where
    L: Fn(&ChunkSpan) -> Plan<'a>,
{
    /// `spans` in any order; `loader` plans one chunk: its messages of the selected channels
    /// now, or a decompression whose output [`Self::parsing`]'s function turns into them.
    pub(crate) fn new(mut spans: Vec<ChunkSpan>, loader: L) -> Self {
        // Stable: chunks that start together stay in file order.
        spans.sort_by_key(|s| s.start);
        Self {
            spans,
            next_span: 0,
            loader,
            parse: None,
            release: |_: &ChunkSpan| {},
            prefetched: VecDeque::new(),
            chunks: Vec::new(),
            free_slots: Vec::new(),
            heads: BinaryHeap::new(),
            loaded: 0,
            failed: false,
            drained: None,
        }
    }
}

impl<'a, L, R> ChunkMerge<'a, L, R>
where
    L: Fn(&ChunkSpan) -> Plan<'a>,
    R: Fn(&ChunkSpan),
{
    /// Turns the output of a [`Plan::Decompress`] into the chunk's selected messages.
    pub(crate) fn parsing(
        mut self,
        parse: impl Fn(&ChunkSpan, Arc<SharedBuf>) -> Result<Vec<SourceMessage<'a>>> + Send + 'a,
    ) -> Self {
        self.parse = Some(Box::new(parse));
        self
    }

    /// Calls `release` for each chunk once all its messages have been handed out.
    pub(crate) fn releasing<R2: Fn(&ChunkSpan)>(self, release: R2) -> ChunkMerge<'a, L, R2> {
        ChunkMerge {
            spans: self.spans,
            next_span: self.next_span,
            loader: self.loader,
            parse: self.parse,
            release,
            prefetched: self.prefetched,
            chunks: self.chunks,
            free_slots: self.free_slots,
            heads: self.heads,
            loaded: self.loaded,
            failed: self.failed,
            drained: self.drained,
        }
    }

    fn next_chunk(&mut self) -> Option<(ChunkSpan, Result<Vec<SourceMessage<'a>>>)> {
        // Keep a few chunks in flight so decompression overlaps the caller's decoding.
        let depth = (rayon::current_num_threads() + 1).clamp(1, MAX_CHUNKS_IN_FLIGHT);
        while self.prefetched.len() < depth {
            let Some(&span) = self.spans.get(self.next_span + self.prefetched.len()) else {
                break;
            };
            let pending = match (self.loader)(&span) {
                Plan::Ready(messages) => Pending::Ready(messages),
                Plan::Decompress(work) => {
                    let (tx, rx) = sync_channel(1);
                    rayon::spawn(move || {
                        // The receiver is gone only if the merge was dropped: nothing to tell.
                        let _ = tx.send(work());
                    });
                    Pending::Running(rx)
                }
            };
            self.prefetched.push_back((span, pending));
        }
        let (span, pending) = self.prefetched.pop_front()?;
        self.next_span += 1;
        let messages = match pending {
            Pending::Ready(messages) => messages,
            Pending::Running(rx) => match (rx.recv(), &self.parse) {
                (Ok(Ok(buf)), Some(parse)) => parse(&span, buf),
                (Ok(Err(e)), _) => Err(e),
                (Ok(Ok(_)), None) | (Err(_), _) => Ok(Vec::new()),
            },
        };
        Some((span, messages))
    }

    fn admit(&mut self, span: ChunkSpan, mut messages: Vec<SourceMessage<'a>>) {
        if messages.is_empty() {
            (self.release)(&span);
            return;
        }
        // Stable: equal log times keep their order inside the chunk.
        messages.sort_by_key(|m| m.log_time);
        let queue: VecDeque<_> = messages.into();
        let head = queue.front().map(|m| m.log_time);
        let slot = if let Some(slot) = self.free_slots.pop() {
            self.chunks[slot] = (span, queue);
            slot
        } else {
            self.chunks.push((span, queue));
            self.chunks.len() - 1
        };
        if let Some(t) = head {
            self.heads.push(Reverse((t, self.loaded, slot)));
        }
        self.loaded += 1;
    }
}

impl<'a, L, R> Iterator for ChunkMerge<'a, L, R>
where
    L: Fn(&ChunkSpan) -> Plan<'a>,
    R: Fn(&ChunkSpan),
{
    type Item = Result<SourceMessage<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(span) = self.drained.take() {
            (self.release)(&span);
        }
        if self.failed {
            return None;
        }
        // Load every chunk that could hold a message earlier than the current head.
        while let Some(span) = self.spans.get(self.next_span) {
            let needed = match self.heads.peek() {
                None => true,
                Some(Reverse((t, _, _))) => span.start <= *t,
            };
            if !needed {
                break;
            }
            match self.next_chunk()? {
                (span, Ok(messages)) => self.admit(span, messages),
                (_, Err(e)) => {
                    self.failed = true;
                    return Some(Err(e));
                }
            }
        }
        let Reverse((_, order, slot)) = self.heads.pop()?;
        let (span, queue) = &mut self.chunks[slot];
        let message = queue.pop_front()?;
        if let Some(next) = queue.front() {
            self.heads.push(Reverse((next.log_time, order, slot)));
        } else {
            // Not released yet: the message going out now still points into it.
            self.drained = Some(*span);
            self.chunks[slot].1 = VecDeque::new();
            self.free_slots.push(slot);
        }
        Some(Ok(message))
    }
}

/// A container whose messages live in blocks (chunks, or runs of records outside chunks) that
/// [`read_chunked`] loads in log-time order. ROS1 bags and MCAP files implement it.
pub(crate) trait Chunked: Sync {
    /// The container's own description of one block.
    type Block: Sync;

    /// Every block.
    fn blocks(&self) -> &[Self::Block];
    /// Earliest and latest log time in the block, as the index says.
    fn time_range(&self, block: &Self::Block) -> (Stamp, Stamp);
    /// Whether the block holds a message of a selected channel; blocks without one are never
    /// loaded.
    fn holds_selected(&self, block: &Self::Block, selected: &[bool]) -> bool;
    /// How to load the block.
    fn plan<'s>(&'s self, block: &Self::Block, selected: &[bool]) -> Plan<'s>;
    /// The selected messages of a block its [`Plan::Decompress`] turned into `buf`.
    fn parse_decompressed(
        &self,
        block: &Self::Block,
        buf: &Arc<SharedBuf>,
        selected: &[bool],
    ) -> Result<Vec<SourceMessage<'static>>>;
    /// Hands the block's mapped pages back once its messages are out.
    fn release(&self, block: &Self::Block);
}

/// The selected messages of a chunked container, in log-time order (the [`Source::messages`]
/// of ROS1 bags and MCAP files).
///
/// [`Source::messages`]: crate::source::Source::messages
pub(crate) fn read_chunked<'s, C: Chunked>(
    source: &'s C,
    selected: &[bool],
) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's> {
    let blocks = source.blocks();
    let spans = blocks
        .iter()
        .enumerate()
        .filter(|(_, b)| source.holds_selected(b, selected))
        .map(|(key, b)| {
            let (start, end) = source.time_range(b);
            ChunkSpan { start, end, key }
        })
        .collect();
    let selected: Arc<[bool]> = selected.into();
    let parse_selected = Arc::clone(&selected);
    let merge = ChunkMerge::new(spans, move |span: &ChunkSpan| match blocks.get(span.key) {
        Some(block) => source.plan(block, &selected),
        None => Plan::Ready(Ok(Vec::new())),
    })
    .parsing(move |span: &ChunkSpan, buf| match blocks.get(span.key) {
        Some(block) => source.parse_decompressed(block, &buf, &parse_selected),
        None => Ok(Vec::new()),
    })
    .releasing(move |span: &ChunkSpan| {
        if let Some(block) = blocks.get(span.key) {
            source.release(block);
        }
    });
    Box::new(merge)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{Body, Bytes};

    fn msg(t: i64, tag: u8) -> SourceMessage<'static> {
        SourceMessage {
            channel: 0,
            log_time: Stamp(t),
            offset: 0,
            body: Body::Raw(Bytes::Owned(vec![tag])),
        }
    }

    #[test]
    fn overlapping_chunks_come_out_in_time_order_with_ties_in_file_order() {
        let chunks: Vec<Vec<(i64, u8)>> = vec![
            vec![(10, 0), (30, 1), (50, 2)],
            vec![(20, 3), (30, 4), (60, 5)],
            vec![(70, 6), (65, 7)],
        ];
        let spans = chunks
            .iter()
            .enumerate()
            .map(|(key, c)| ChunkSpan {
                start: Stamp(c.iter().map(|m| m.0).min().unwrap_or(0)),
                end: Stamp(c.iter().map(|m| m.0).max().unwrap_or(0)),
                key,
            })
            .collect();
        let merged: Vec<(i64, u8)> = ChunkMerge::new(spans, |s: &ChunkSpan| {
            Plan::Ready(Ok(chunks[s.key].iter().map(|&(t, g)| msg(t, g)).collect()))
        })
        .map(|m| {
            let m = m.expect("no loader error");
            let Body::Raw(b) = m.body else { panic!("raw") };
            (m.log_time.0, b[0])
        })
        .collect();
        assert_eq!(
            merged,
            vec![
                (10, 0),
                (20, 3),
                (30, 1),
                (30, 4),
                (50, 2),
                (60, 5),
                (65, 7),
                (70, 6)
            ]
        );
    }

    #[test]
    fn a_loader_error_ends_the_stream_after_reporting_it() {
        let spans = vec![
            ChunkSpan {
                start: Stamp(0),
                end: Stamp(1),
                key: 0,
            },
            ChunkSpan {
                start: Stamp(5),
                end: Stamp(6),
                key: 1,
            },
        ];
        let items: Vec<_> = ChunkMerge::new(spans, |s: &ChunkSpan| {
            Plan::Ready(if s.key == 1 {
                Err(crate::error::RecordingError::Mcap {
                    path: "x".into(),
                    what: "boom".into(),
                })
            } else {
                Ok(vec![msg(0, 0)])
            })
        })
        .collect();
        assert_eq!(items.len(), 2);
        assert!(items[0].is_ok());
        assert!(
            matches!(
                &items[1],
                Err(crate::error::RecordingError::Mcap { what, .. }) if what == "boom"
            ),
            "the loader's own error is reported: {:?}",
            items[1].as_ref().err()
        );
    }
}
