//! The sqlite3 storage of rosbag2 (`*.db3`): `topics`, `messages` and, from Iron on,
//! `message_definitions`.
//!
//! Messages are read by one `SELECT … ORDER BY timestamp, id` on a worker thread that owns its
//! own read-only connection and sends rows through a bounded channel. A single statement
//! streams rows straight off the `timestamp_idx` index (no re-querying, no `OFFSET` scans),
//! the channel bound keeps at most [`ROWS_IN_FLIGHT`] payloads in memory, and the thread
//! sidesteps the fact that a rusqlite statement borrows its (non-`Sync`) connection, which a
//! `Source` (shared across threads) cannot hold. Dropping the iterator ends the worker at its
//! next send.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::mpsc::{Receiver, sync_channel};

use roadtruth_types::Stamp;
use rusqlite::types::ValueRef;
use rusqlite::{Connection, OpenFlags};

use crate::error::{RecordingError, Result};
use crate::limits::MAX_MESSAGE_BYTES;
use crate::source::{
    Body, Bytes, Channel, Encoding, Format, Source, SourceInfo, SourceMessage, Warning, WarningSink,
};

/// Rows the worker may read ahead of the consumer.
const ROWS_IN_FLIGHT: usize = 16;

/// An open rosbag2 sqlite3 file.
#[derive(Debug)]
pub struct Db3Source {
    info: SourceInfo,
    /// `topics.id` → dense channel id.
    topic_ids: HashMap<i64, u32>,
}

impl Db3Source {
    /// Opens a `.db3` read-only and reads its topics (and message definitions, when stored).
    pub fn open(path: &Path, warnings: &WarningSink) -> Result<Self> {
        let size = std::fs::metadata(path)
            .map_err(|e| RecordingError::io(path, e))?
            .len();
        let conn = open_read_only(path)?;
        let sql = |source| RecordingError::Sqlite {
            path: path.to_owned(),
            source,
        };
        let tables: BTreeSet<String> = conn
            .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")
            .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
            .map_err(sql)?;
        for needed in ["topics", "messages"] {
            if !tables.contains(needed) {
                return Err(RecordingError::Malformed {
                    path: path.to_owned(),
                    format: "rosbag2 sqlite3",
                    offset: 0,
                    what: format!(
                        "no `{needed}` table (tables: {})",
                        tables.iter().cloned().collect::<Vec<_>>().join(", ")
                    ),
                });
            }
        }
        let definitions: HashMap<String, String> =
            if tables.contains("message_definitions") {
                conn.prepare(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions",
            )
            .and_then(|mut s| {
                s.query_map([], |r| {
                    Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?))
                })?
                .collect::<rusqlite::Result<Vec<_>>>()
            })
            .map_err(sql)?
            .into_iter()
            // rosbag2 writes encoding "unknown" with an empty text when it had no definition.
            .filter(|(_, encoding, text)| encoding != "unknown" && !text.is_empty())
            .map(|(ty, _, text)| (ty, text))
            .collect()
            } else {
                HashMap::new()
            };
        let topics: Vec<(i64, String, String, String)> = conn
            .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
            .and_then(|mut s| {
                s.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))?
                    .collect()
            })
            .map_err(sql)?;
        let mut channels = Vec::new();
        let mut topic_ids = HashMap::new();
        for (id, name, message_type, format) in topics {
            let encoding = match format.as_str() {
                "cdr" => Encoding::Cdr,
                "ros1" => Encoding::Ros1,
                other => {
                    warnings.push(Warning::new(
                        "rosbag2_unknown_serialization",
                        format!(
                            "{}: topic {name} uses serialization_format {other:?}, which \
                             roadtruth does not decode; its messages are skipped",
                            path.display()
                        ),
                    ));
                    continue;
                }
            };
            let dense = channels.len() as u32;
            topic_ids.insert(id, dense);
            channels.push(Channel {
                id: dense,
                definition: definitions.get(&message_type).cloned(),
                topic: name,
                message_type,
                encoding,
            });
        }
        Ok(Self {
            info: SourceInfo {
                format: Format::Db3,
                path: path.to_owned(),
                size_bytes: size,
                channels,
            },
            topic_ids,
        })
    }
}

impl Source for Db3Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn messages<'s>(
        &'s self,
        selected: &[bool],
        warnings: &WarningSink,
    ) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's> {
        let wanted: HashMap<i64, u32> = self
            .topic_ids
            .iter()
            .filter(|&(_, &dense)| selected.get(dense as usize).copied().unwrap_or(false))
            .map(|(&id, &dense)| (id, dense))
            .collect();
        if wanted.is_empty() {
            return Box::new(std::iter::empty());
        }
        let known: BTreeSet<i64> = self.topic_ids.keys().copied().collect();
        match spawn_reader(&self.info.path, wanted, known, warnings.clone()) {
            // Owned payloads live as long as any borrow the caller could ask for.
            Ok(rows) => Box::new(
                rows.map(|m: Result<SourceMessage<'static>>| -> Result<SourceMessage<'s>> { m }),
            ),
            Err(e) => Box::new(std::iter::once(Err(e))),
        }
    }
}

fn open_read_only(path: &Path) -> Result<Connection> {
    Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|source| RecordingError::Sqlite {
        path: path.to_owned(),
        source,
    })
}

/// The rows the worker streams. Dropping it stops the worker and waits for it, so no thread
/// (and no open sqlite3 connection) outlives the iterator.
struct Rows {
    rx: Option<Receiver<Result<SourceMessage<'static>>>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Iterator for Rows {
    type Item = Result<SourceMessage<'static>>;
    fn next(&mut self) -> Option<Self::Item> {
        self.rx.as_ref()?.recv().ok()
    }
}

impl Drop for Rows {
    fn drop(&mut self) {
        // Closing the channel first makes the worker's next send fail, so it returns.
        drop(self.rx.take());
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

/// Starts the worker that streams the selected rows in `(timestamp, id)` order.
fn spawn_reader(
    path: &Path,
    wanted: HashMap<i64, u32>,
    known: BTreeSet<i64>,
    warnings: WarningSink,
) -> Result<Rows> {
    let (tx, rx) = sync_channel(ROWS_IN_FLIGHT);
    let thread_path = path.to_owned();
    let worker = std::thread::Builder::new()
        .name("db3-reader".into())
        .spawn(move || {
            let path = thread_path;
            let mut warned_unknown = false;
            let mut run = || -> Result<()> {
                let sql = |source| RecordingError::Sqlite {
                    path: path.clone(),
                    source,
                };
                let conn = open_read_only(&path)?;
                let mut stmt = conn
                    .prepare(
                        "SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id",
                    )
                    .map_err(sql)?;
                let mut rows = stmt.query([]).map_err(sql)?;
                while let Some(row) = rows.next().map_err(sql)? {
                    let topic_id: i64 = row.get(1).map_err(sql)?;
                    let Some(&channel) = wanted.get(&topic_id) else {
                        if !known.contains(&topic_id) && !warned_unknown {
                            warned_unknown = true;
                            warnings.push(Warning::new(
                                "db3_unknown_topic",
                                format!(
                                    "{}: messages refer to topic id {topic_id}, which the topics \
                                     table does not list; they are skipped",
                                    path.display()
                                ),
                            ));
                        }
                        continue;
                    };
                    let id: i64 = row.get(0).map_err(sql)?;
                    let timestamp: i64 = row.get(2).map_err(sql)?;
                    let data = match row.get_ref(3).map_err(sql)? {
                        ValueRef::Blob(b) | ValueRef::Text(b) => b,
                        ValueRef::Null => &[],
                        other => {
                            return Err(RecordingError::Malformed {
                                path: path.clone(),
                                format: "rosbag2 sqlite3",
                                offset: id as u64,
                                what: format!(
                                    "message row {id} holds a {:?} instead of a blob",
                                    other.data_type()
                                ),
                            });
                        }
                    };
                    if data.len() as u64 > MAX_MESSAGE_BYTES {
                        return Err(RecordingError::TooLarge {
                            path: path.clone(),
                            what: "db3 message blob",
                            offset: id as u64,
                            declared: data.len() as u64,
                            limit: MAX_MESSAGE_BYTES,
                        });
                    }
                    let message = SourceMessage {
                        channel,
                        log_time: Stamp(timestamp),
                        offset: id as u64,
                        body: Body::Raw(Bytes::Owned(data.to_vec())),
                    };
                    if tx.send(Ok(message)).is_err() {
                        return Ok(()); // the consumer stopped reading
                    }
                }
                Ok(())
            };
            if let Err(e) = run() {
                let _ = tx.send(Err(e));
            }
        })
        .map_err(|e| RecordingError::io(path, e))?;
    Ok(Rows {
        rx: Some(rx),
        worker: Some(worker),
    })
}
