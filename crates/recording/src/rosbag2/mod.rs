//! rosbag2 folders (`metadata.yaml` over sqlite3 or MCAP storage) and bare `.db3` files.
//!
//! A folder may split its recording over several storage files; they are opened one reader
//! each and merged by log time into one stream with one channel list.

pub mod metadata;
mod sqlite;

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::io::Read;
use std::path::Path;

use roadtruth_types::Stamp;

use crate::error::{RecordingError, Result};
use crate::limits::MAX_MESSAGE_BYTES;
use crate::mcap_source::McapSource;
use crate::source::{
    Body, Bytes, Channel, Format, Rosbag2Storage, Source, SourceInfo, SourceMessage, Warning,
    WarningSink, size_on_disk,
};
use metadata::{Compression, Metadata};
pub use sqlite::Db3Source;

/// Opens a rosbag2 folder.
pub fn open_folder(path: &Path, warnings: &WarningSink) -> Result<Box<dyn Source>> {
    let meta = Metadata::read(path)?;
    if meta.compression == Compression::FileZstd {
        return Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: "a rosbag2 with compression_mode FILE (each storage file one zstd stream) \
                  cannot be read in place; decompress it first (`ros2 bag decompress`, or \
                  `zstd -d` on each file and edit metadata.yaml)"
                .into(),
        });
    }
    let mut files: Vec<Box<dyn Source>> = Vec::with_capacity(meta.files.len());
    for file in &meta.files {
        files.push(match meta.storage {
            Rosbag2Storage::Sqlite3 => Box::new(Db3Source::open(file, warnings)?),
            Rosbag2Storage::Mcap => Box::new(McapSource::open(file, warnings)?),
        });
    }
    Ok(Box::new(Rosbag2Source::new(path, &meta, files, warnings)))
}

/// Opens a bare `.db3` without `metadata.yaml`.
pub fn open_bare_db3(path: &Path, warnings: &WarningSink) -> Result<Box<dyn Source>> {
    Ok(Box::new(Db3Source::open(path, warnings)?))
}

/// A rosbag2 folder: its storage files' streams merged into one.
#[derive(Debug)]
struct Rosbag2Source {
    info: SourceInfo,
    files: Vec<Box<dyn Source>>,
    /// Per file: its channel id → the folder's channel id.
    channel_maps: Vec<Vec<u32>>,
    message_zstd: bool,
}

impl Rosbag2Source {
    fn new(
        path: &Path,
        meta: &Metadata,
        files: Vec<Box<dyn Source>>,
        warnings: &WarningSink,
    ) -> Self {
        let mut channels: Vec<Channel> = Vec::new();
        let mut by_key: HashMap<(String, String), u32> = HashMap::new();
        let mut channel_maps = Vec::with_capacity(files.len());
        for file in &files {
            let mut map = Vec::new();
            for c in &file.info().channels {
                let key = (c.topic.clone(), c.message_type.clone());
                let id = *by_key.entry(key).or_insert_with(|| {
                    let id = channels.len() as u32;
                    channels.push(Channel { id, ..c.clone() });
                    id
                });
                map.push(id);
            }
            channel_maps.push(map);
        }
        for topic in &meta.topics {
            if topic.message_count > 0 && !channels.iter().any(|c| c.topic == topic.name) {
                warnings.push(Warning::new(
                    "rosbag2_topic_missing",
                    format!(
                        "{}: metadata.yaml lists {} messages on {} ({}), but no storage file \
                         has that topic",
                        path.display(),
                        topic.message_count,
                        topic.name,
                        topic.message_type
                    ),
                ));
            }
        }
        Self {
            info: SourceInfo {
                format: Format::Rosbag2 {
                    storage: meta.storage,
                    metadata_version: meta.version,
                },
                path: path.to_owned(),
                size_bytes: size_on_disk(path),
                channels,
            },
            files,
            channel_maps,
            message_zstd: meta.compression == Compression::MessageZstd,
        }
    }
}

type Stream<'s> = Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's>;

impl Source for Rosbag2Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn messages<'s>(&'s self, selected: &[bool], warnings: &WarningSink) -> Stream<'s> {
        let path = &self.info.path;
        let mut streams: Vec<Stream<'s>> = Vec::new();
        for (file, map) in self.files.iter().zip(&self.channel_maps) {
            let file_selected: Vec<bool> = map
                .iter()
                .map(|&g| selected.get(g as usize).copied().unwrap_or(false))
                .collect();
            if !file_selected.contains(&true) {
                continue;
            }
            let stream = file.messages(&file_selected, warnings).map(move |m| {
                let mut m = m?;
                m.channel =
                    *map.get(m.channel as usize)
                        .ok_or_else(|| RecordingError::Malformed {
                            path: file.info().path.clone(),
                            format: file.info().format.name(),
                            offset: m.offset,
                            what: format!("message refers to unknown channel {}", m.channel),
                        })?;
                Ok(m)
            });
            streams.push(Box::new(stream));
        }
        let merged: Stream<'s> = if streams.len() == 1 {
            streams
                .pop()
                .unwrap_or_else(|| Box::new(std::iter::empty()))
        } else {
            Box::new(TimeMerge::new(streams))
        };
        if self.message_zstd {
            Box::new(merged.map(move |m| decompress_message(path, m?)))
        } else {
            merged
        }
    }
}

/// Undoes rosbag2's per-message zstd compression.
fn decompress_message<'s>(path: &Path, m: SourceMessage<'s>) -> Result<SourceMessage<'s>> {
    let Body::Raw(bytes) = &m.body else {
        return Ok(m);
    };
    let failed = |why: String| RecordingError::Decompress {
        path: path.to_owned(),
        offset: m.offset,
        compression: "zstd",
        why,
    };
    let decoder =
        zstd::stream::read::Decoder::with_buffer(&bytes[..]).map_err(|e| failed(e.to_string()))?;
    let mut out = Vec::with_capacity(bytes.len().saturating_mul(2));
    decoder
        .take(MAX_MESSAGE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| failed(e.to_string()))?;
    if out.len() as u64 > MAX_MESSAGE_BYTES {
        return Err(RecordingError::TooLarge {
            path: path.to_owned(),
            what: "zstd-compressed rosbag2 message",
            offset: m.offset,
            declared: out.len() as u64,
            limit: MAX_MESSAGE_BYTES,
        });
    }
    Ok(SourceMessage {
        body: Body::Raw(Bytes::Owned(out)),
        ..m
    })
}

/// K-way merge of time-ordered streams; ties go to the earlier stream (file order). An error
/// from any stream is passed on and ends the merge.
struct TimeMerge<'s> {
    streams: Vec<Stream<'s>>,
    heads: Vec<Option<SourceMessage<'s>>>,
    order: BinaryHeap<Reverse<(Stamp, usize)>>,
    primed: bool,
    deferred: Option<RecordingError>,
    done: bool,
}

impl<'s> TimeMerge<'s> {
    fn new(streams: Vec<Stream<'s>>) -> Self {
        let n = streams.len();
        Self {
            streams,
            heads: (0..n).map(|_| None).collect(),
            order: BinaryHeap::new(),
            primed: false,
            deferred: None,
            done: false,
        }
    }

    /// Pulls the next message of stream `i` into its head slot.
    fn refill(&mut self, i: usize) -> Result<()> {
        match self.streams[i].next() {
            Some(Ok(m)) => {
                self.order.push(Reverse((m.log_time, i)));
                self.heads[i] = Some(m);
                Ok(())
            }
            Some(Err(e)) => Err(e),
            None => Ok(()),
        }
    }
}

impl std::fmt::Debug for TimeMerge<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimeMerge")
            .field("streams", &self.streams.len())
            .finish_non_exhaustive()
    }
}

impl<'s> Iterator for TimeMerge<'s> {
    type Item = Result<SourceMessage<'s>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if let Some(e) = self.deferred.take() {
            self.done = true;
            return Some(Err(e));
        }
        if !self.primed {
            self.primed = true;
            for i in 0..self.streams.len() {
                if let Err(e) = self.refill(i) {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        let Reverse((_, i)) = self.order.pop()?;
        let message = self.heads[i].take()?;
        if let Err(e) = self.refill(i) {
            self.deferred = Some(e);
        }
        Some(Ok(message))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(t: i64, channel: u32) -> Result<SourceMessage<'static>> {
        let m = SourceMessage {
            channel,
            log_time: Stamp(t),
            offset: 0,
            body: Body::Raw(Bytes::Owned(Vec::new())),
        };
        if t < 0 {
            return Err(RecordingError::Mcap {
                path: "x".into(),
                what: "negative".into(),
            });
        }
        Ok(m)
    }

    #[test]
    fn streams_merge_by_time_with_ties_in_file_order() {
        let a: Stream<'static> = Box::new(vec![msg(1, 0), msg(5, 0), msg(9, 0)].into_iter());
        let b: Stream<'static> = Box::new(vec![msg(1, 1), msg(2, 1), msg(9, 1)].into_iter());
        let out: Vec<(i64, u32)> = TimeMerge::new(vec![a, b])
            .map(|m| m.map(|m| (m.log_time.0, m.channel)))
            .collect::<Result<_>>()
            .expect("no errors");
        assert_eq!(out, vec![(1, 0), (1, 1), (2, 1), (5, 0), (9, 0), (9, 1)]);
    }

    #[test]
    fn an_error_from_one_file_is_passed_on_and_ends_the_merge() {
        let a: Stream<'static> = Box::new(vec![msg(1, 0), msg(-1, 0), msg(9, 0)].into_iter());
        let b: Stream<'static> = Box::new(vec![msg(2, 1), msg(3, 1)].into_iter());
        let out: Vec<bool> = TimeMerge::new(vec![a, b]).map(|m| m.is_ok()).collect();
        assert_eq!(out, vec![true, false]);
    }
}
