//! The recording being written: MCAP (ROS2 CDR, zstd chunks) or a ROS1 bag (lz4 chunks),
//! streamed message by message. Nothing from the wall clock or the machine goes into the file,
//! so the same inputs give the same bytes.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use roadtruth_recording::Encoding;
use roadtruth_recording::fixtures::encode_payload;
use roadtruth_recording::ros1::{BagWriter, BagWriterOptions, Compression};
use roadtruth_recording::stream::Payload;
use roadtruth_types::Stamp;

use crate::definitions::MsgKind;
use crate::error::{Result, SimError};

/// The container to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// MCAP with ROS2 CDR payloads.
    Mcap,
    /// ROS1 bag v2.0.
    Bag,
}

enum Inner {
    Mcap(Box<mcap::Writer<BufWriter<File>>>),
    Bag(Box<BagWriter<BufWriter<File>>>),
}

/// A topic added to the output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

/// Streams messages into a recording file.
pub struct Output {
    inner: Inner,
    path: PathBuf,
    /// Per topic: (name, channel or connection id, sequence).
    topics: Vec<(String, u32, u32)>,
    counts: BTreeMap<String, u64>,
}

impl std::fmt::Debug for Output {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Output")
            .field("path", &self.path)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

/// MCAP chunk size: a few camera frames per chunk.
const MCAP_CHUNK_BYTES: u64 = 8 * 1024 * 1024;

impl Output {
    /// Creates `path` (replacing it).
    pub fn create(path: &Path, format: Format) -> Result<Self> {
        let io = |source| SimError::Io {
            path: path.to_owned(),
            source,
        };
        let file = BufWriter::with_capacity(1 << 20, File::create(path).map_err(io)?);
        let inner = match format {
            Format::Mcap => Inner::Mcap(Box::new(
                mcap::WriteOptions::new()
                    .profile("ros2")
                    .library("roadtruth-simulator")
                    .compression(Some(mcap::Compression::Zstd))
                    // A fixed worker count: the output must not depend on the machine.
                    .compression_threads(2)
                    .chunk_size(Some(MCAP_CHUNK_BYTES))
                    .create(file)
                    .map_err(|e| mcap_err(path, &e))?,
            )),
            Format::Bag => Inner::Bag(Box::new(
                BagWriter::new(
                    file,
                    BagWriterOptions {
                        compression: Compression::Lz4,
                        chunk_threshold: 4 * 1024 * 1024,
                    },
                )
                .map_err(io)?,
            )),
        };
        Ok(Self {
            inner,
            path: path.to_owned(),
            topics: Vec::new(),
            counts: BTreeMap::new(),
        })
    }

    /// Declares a topic of `kind`.
    pub fn add_topic(&mut self, name: &str, kind: MsgKind) -> Result<TopicId> {
        let id = match &mut self.inner {
            Inner::Mcap(w) => {
                let schema = w
                    .add_schema(
                        &kind.ros2_name(),
                        "ros2msg",
                        kind.definition(true).as_bytes(),
                    )
                    .map_err(|e| mcap_err(&self.path, &e))?;
                u32::from(
                    w.add_channel(schema, name, "cdr", &BTreeMap::new())
                        .map_err(|e| mcap_err(&self.path, &e))?,
                )
            }
            Inner::Bag(b) => b.add_connection(
                name,
                kind.ros1_name(),
                kind.ros1_md5(),
                &kind.definition(false),
            ),
        };
        self.topics.push((name.to_owned(), id, 0));
        self.counts.insert(name.to_owned(), 0);
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one message logged at `time`.
    pub fn write(&mut self, topic: TopicId, time: Stamp, payload: &Payload) -> Result<()> {
        let Some((name, id, seq)) = self.topics.get_mut(topic.0) else {
            return Err(SimError::BadParams {
                name: "topic",
                why: format!("topic id {} was never added", topic.0),
            });
        };
        match &mut self.inner {
            Inner::Mcap(w) => {
                let data = encode_payload(Encoding::Cdr, payload);
                let t = u64::try_from(time.ns()).map_err(|_| SimError::BadParams {
                    name: "start",
                    why: "MCAP times cannot be before 1970".into(),
                })?;
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: *id as u16,
                        sequence: *seq,
                        log_time: t,
                        publish_time: t,
                    },
                    &data,
                )
                .map_err(|e| mcap_err(&self.path, &e))?;
            }
            Inner::Bag(b) => {
                let data = encode_payload(Encoding::Ros1, payload);
                b.write(*id, time, &data).map_err(|source| SimError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            }
        }
        *seq += 1;
        if let Some(c) = self.counts.get_mut(name.as_str()) {
            *c += 1;
        }
        Ok(())
    }

    /// Messages written per topic.
    #[must_use]
    pub fn counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// Writes the summary/index and closes the file.
    pub fn finish(self) -> Result<()> {
        let io = |source| SimError::Io {
            path: self.path.clone(),
            source,
        };
        match self.inner {
            Inner::Mcap(mut w) => {
                w.finish().map_err(|e| mcap_err(&self.path, &e))?;
                let file = w.into_inner();
                file.into_inner()
                    .map_err(|e| io(e.into_error()))?
                    .sync_all()
                    .map_err(io)?;
            }
            Inner::Bag(b) => {
                let file = b.finish().map_err(io)?;
                file.into_inner()
                    .map_err(|e| io(e.into_error()))?
                    .sync_all()
                    .map_err(io)?;
            }
        }
        Ok(())
    }
}

fn mcap_err(path: &Path, e: &mcap::McapError) -> SimError {
    SimError::Mcap {
        path: path.to_owned(),
        message: e.to_string(),
    }
}
