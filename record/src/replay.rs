//! Reading a recording back for replay: open a radarflow MCAP file, index
//! its channels by topic, check a channel against the schema a graph
//! resolves for the port, and read the messages of some topics one by one,
//! decoded from `radarflow.message.v1`.
//!
//! The file is read with the `mcap` crate's indexed reader from its summary
//! (a recording that was never finished, a run killed hard, has none and is
//! refused: `radarflow record info` still describes it). Reads are bounded
//! whatever the file says: the summary is read in records of at most
//! [`MAX_SUMMARY_RECORD_BYTES`], a chunk is refused when its compressed or
//! decompressed size passes [`MAX_CHUNK_BYTES`] or it lies past the end of
//! the file, and only one chunk is held (decompressed) at a time. So the
//! memory a hostile file can make the reader take is one chunk, at most
//! [`MAX_CHUNK_BYTES`] twice (compressed and decompressed), plus its summary.
//!
//! Messages come in **file order**: the order the recorder wrote them,
//! which is the order their node sent them (one writer thread takes them
//! from one queue in send order). For a source that stamps its frames
//! forward in time this is also log-time order; file order keeps a node's
//! own order where stamps repeat or go back, and is what keeps one chunk in
//! memory (log-time order over chunks that overlap in time holds several).
//!
//! A message's bytes live in the decompressed chunk; a replaying node copies
//! them into the runtime's aligned message buffer (one copy per message,
//! see [`crate::replay_node`]).

use crate::format::{self, DecodeError, Decoded, MESSAGE_ENCODING, SCHEMA_ENCODING};
use mcap::sans_io::indexed_reader::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use radarflow_core::message::PortSchema;
use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Largest chunk (compressed, or decompressed) a replay reads, bytes: 1 GiB.
/// A recording's chunks are about 1 MiB (the `mcap` writer's default) plus
/// at most one message; a larger one is refused rather than allocated.
pub const MAX_CHUNK_BYTES: usize = 1 << 30;

/// Largest record of the summary section (a schema, a channel, an index)
/// a replay reads, bytes: 64 MiB.
pub const MAX_SUMMARY_RECORD_BYTES: usize = 64 << 20;

/// Bytes read from the start of the file to find its header record.
const HEADER_PREFIX_BYTES: u64 = 64 << 10;

/// Why a recording cannot be replayed, or stopped being readable.
#[derive(Debug)]
pub enum ReplayError {
    /// The file cannot be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not MCAP at all, or its MCAP structure is broken.
    Mcap {
        /// The file.
        path: PathBuf,
        /// What was being read.
        what: &'static str,
        /// The `mcap` crate's error.
        source: mcap::McapError,
    },
    /// The file is MCAP, but not a radarflow recording.
    NotRadarflow {
        /// The file.
        path: PathBuf,
        /// What gave it away.
        why: String,
    },
    /// The file has no summary and index (its writer never finished).
    NoSummary {
        /// The file.
        path: PathBuf,
    },
    /// No channel of the file has this topic.
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The topic asked for, `node/port`.
        topic: String,
        /// The topics the file has.
        present: Vec<String>,
    },
    /// A channel's schema record is not a `radarflow.schema.v1` schema.
    BadSchema {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// Why it does not parse.
        source: serde_json::Error,
    },
    /// The recorded schema of a port differs from the one the graph
    /// resolves for it.
    SchemaMismatch {
        /// The file.
        path: PathBuf,
        /// The node.
        node: String,
        /// Its output port.
        port: String,
        /// The schema in the file.
        recorded: Box<PortSchema>,
        /// The schema the graph resolves.
        graph: Box<PortSchema>,
    },
    /// A recorded message is not a `radarflow.message.v1` record.
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// Which message of that channel (0-based, in file order).
        index: u64,
        /// Why.
        source: DecodeError,
    },
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReplayError::Io { path, .. } => {
                write!(f, "cannot read the recording {}", path.display())
            }
            ReplayError::Mcap { path, what, .. } => write!(
                f,
                "{} is not a readable MCAP file (reading its {what})",
                path.display()
            ),
            ReplayError::NotRadarflow { path, why } => {
                write!(f, "{} is not a radarflow recording: {why}", path.display())
            }
            ReplayError::NoSummary { path } => write!(
                f,
                "{} has no summary and index: its writer did not finish (a run killed hard?); replay needs a finished recording (`radarflow record info` describes what it holds)",
                path.display()
            ),
            ReplayError::MissingChannel {
                path,
                topic,
                present,
            } => write!(
                f,
                "{} has no channel `{topic}`; its channels are: {}",
                path.display(),
                if present.is_empty() {
                    "(none)".to_string()
                } else {
                    present.join(", ")
                }
            ),
            ReplayError::BadSchema { path, topic, .. } => write!(
                f,
                "{}: channel `{topic}` has a schema that is not {SCHEMA_ENCODING}",
                path.display()
            ),
            ReplayError::SchemaMismatch {
                path,
                node,
                port,
                recorded,
                graph,
            } => write!(
                f,
                "cannot replay `{node}/{port}` from {}: the recorded schema is {recorded} but the graph resolves {graph}",
                path.display()
            ),
            ReplayError::Decode {
                path, topic, index, ..
            } => write!(
                f,
                "{}: message {index} of channel `{topic}` cannot be decoded",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ReplayError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReplayError::Io { source, .. } => Some(source),
            ReplayError::Mcap { source, .. } => Some(source),
            ReplayError::BadSchema { source, .. } => Some(source),
            ReplayError::Decode { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// One channel of a recording.
#[derive(Clone, Debug)]
pub struct RecordedChannel {
    /// MCAP channel id.
    pub id: u16,
    /// Topic, `node/port`.
    pub topic: String,
    /// Messages on it (from the file's statistics; 0 without them).
    pub messages: u64,
    message_encoding: String,
    schema: Option<Arc<mcap::Schema<'static>>>,
}

impl RecordedChannel {
    /// Whether this is a radarflow channel (message encoding
    /// `radarflow.message.v1`).
    pub fn is_radarflow(&self) -> bool {
        self.message_encoding == MESSAGE_ENCODING
    }
}

/// A finished radarflow recording, opened for replay: its summary (channels,
/// schemas, chunk index), not its messages.
pub struct Recording {
    path: PathBuf,
    file_bytes: u64,
    summary: mcap::Summary,
    /// Per topic, its channels in id order (a file may hold other channels
    /// on the same topic, a Foxglove one beside the raw one).
    by_topic: BTreeMap<String, Vec<RecordedChannel>>,
}

impl fmt::Debug for Recording {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .field("topics", &self.topics())
            .finish()
    }
}

impl Recording {
    /// Opens the recording at `path`: checks that it is MCAP with the
    /// `radarflow` profile and reads its summary (see the module's docs).
    pub fn open(path: &Path) -> Result<Recording, ReplayError> {
        let io = |source| ReplayError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mcap = |what, source| ReplayError::Mcap {
            path: path.to_path_buf(),
            what,
            source,
        };
        let mut file = File::open(path).map_err(io)?;
        let file_bytes = file.metadata().map_err(io)?.len();
        // The header record: the file's profile says whether radarflow
        // wrote it (and a bad magic that it is not MCAP at all).
        let mut prefix = Vec::new();
        (&mut file)
            .take(HEADER_PREFIX_BYTES)
            .read_to_end(&mut prefix)
            .map_err(io)?;
        let mut records = mcap::read::LinearReader::new_with_options(
            &prefix,
            mcap::read::Options::IgnoreEndMagic.into(),
        )
        .map_err(|e| mcap("magic", e))?;
        match records.next() {
            Some(Ok(mcap::records::Record::Header(h))) => {
                if h.profile != "radarflow" {
                    return Err(ReplayError::NotRadarflow {
                        path: path.to_path_buf(),
                        why: format!(
                            "its profile is {:?}, not \"radarflow\" (written by {:?})",
                            h.profile, h.library
                        ),
                    });
                }
            }
            Some(Err(e)) => return Err(mcap("header", e)),
            _ => {
                return Err(ReplayError::NotRadarflow {
                    path: path.to_path_buf(),
                    why: "it does not start with an MCAP header record".into(),
                });
            }
        }
        let summary = match read_summary(&mut file, file_bytes) {
            Ok(s) => s,
            Err(SummaryFailure::Io(e)) => return Err(io(e)),
            // No footer at the end: the writer never finished the file.
            Err(SummaryFailure::Mcap(_)) if !ends_with_magic(&mut file, file_bytes) => None,
            Err(SummaryFailure::Mcap(e)) => return Err(mcap("summary", e)),
        };
        let Some(summary) = summary else {
            return Err(ReplayError::NoSummary {
                path: path.to_path_buf(),
            });
        };
        let counts = summary
            .stats
            .as_ref()
            .map(|s| s.channel_message_counts.clone())
            .unwrap_or_default();
        let messages = summary.stats.as_ref().map_or(0, |s| s.message_count);
        if messages > 0 && summary.chunk_indexes.is_empty() {
            return Err(ReplayError::NotRadarflow {
                path: path.to_path_buf(),
                why: "its messages are not in indexed chunks (radarflow writes chunked, indexed files)".into(),
            });
        }
        let mut by_topic: BTreeMap<String, Vec<RecordedChannel>> = BTreeMap::new();
        let mut ids: Vec<&u16> = summary.channels.keys().collect();
        ids.sort();
        for id in ids {
            let c = &summary.channels[id];
            by_topic
                .entry(c.topic.clone())
                .or_default()
                .push(RecordedChannel {
                    id: c.id,
                    topic: c.topic.clone(),
                    messages: counts.get(&c.id).copied().unwrap_or(0),
                    message_encoding: c.message_encoding.clone(),
                    schema: c.schema.clone(),
                });
        }
        if !by_topic
            .values()
            .flatten()
            .any(RecordedChannel::is_radarflow)
        {
            return Err(ReplayError::NotRadarflow {
                path: path.to_path_buf(),
                why: format!("none of its channels has message encoding {MESSAGE_ENCODING}"),
            });
        }
        Ok(Recording {
            path: path.to_path_buf(),
            file_bytes,
            summary,
            by_topic,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The topics of the file's radarflow channels, sorted.
    pub fn topics(&self) -> Vec<String> {
        self.by_topic
            .iter()
            .filter(|(_, cs)| cs.iter().any(RecordedChannel::is_radarflow))
            .map(|(t, _)| t.clone())
            .collect()
    }

    /// The radarflow channel of `topic`; an error naming the topics present
    /// when there is none.
    pub fn channel(&self, topic: &str) -> Result<&RecordedChannel, ReplayError> {
        self.by_topic
            .get(topic)
            .and_then(|cs| cs.iter().find(|c| c.is_radarflow()))
            .ok_or_else(|| ReplayError::MissingChannel {
                path: self.path.clone(),
                topic: topic.to_string(),
                present: self.topics(),
            })
    }

    /// The schema recorded for `topic`.
    pub fn schema(&self, topic: &str) -> Result<PortSchema, ReplayError> {
        let c = self.channel(topic)?;
        let not_ours = |why: String| ReplayError::NotRadarflow {
            path: self.path.clone(),
            why,
        };
        let s = c
            .schema
            .as_ref()
            .ok_or_else(|| not_ours(format!("channel `{topic}` has no schema")))?;
        if s.encoding != SCHEMA_ENCODING {
            return Err(not_ours(format!(
                "channel `{topic}` has schema encoding {:?}, not {SCHEMA_ENCODING}",
                s.encoding
            )));
        }
        format::decode_schema(&s.data).map_err(|source| ReplayError::BadSchema {
            path: self.path.clone(),
            topic: topic.to_string(),
            source,
        })
    }

    /// Checks that output `port` of `node` was recorded with the schema the
    /// graph resolves for it (`schema`): the channel `node/port` must be
    /// there and its schema equal.
    pub fn check_port(
        &self,
        node: &str,
        port: &str,
        schema: &PortSchema,
    ) -> Result<&RecordedChannel, ReplayError> {
        let topic = format!("{node}/{port}");
        let recorded = self.schema(&topic)?;
        if recorded != *schema {
            return Err(ReplayError::SchemaMismatch {
                path: self.path.clone(),
                node: node.to_string(),
                port: port.to_string(),
                recorded: Box::new(recorded),
                graph: Box::new(schema.clone()),
            });
        }
        self.channel(&topic)
    }

    /// A reader of the messages of `topics` (each a radarflow channel of
    /// the file), in file order; [`Messages::next_with`] says which of
    /// `topics` each one is on.
    pub fn messages(&self, topics: &[String]) -> Result<Messages, ReplayError> {
        let mut channels = BTreeMap::new();
        for (i, t) in topics.iter().enumerate() {
            channels.insert(self.channel(t)?.id, i);
        }
        let options = IndexedReaderOptions::new()
            .with_order(ReadOrder::File)
            .include_topics(topics.iter().cloned());
        let options = IndexedReaderOptions {
            record_length_limit: Some(MAX_CHUNK_BYTES),
            ..options
        };
        let mcap = |source| ReplayError::Mcap {
            path: self.path.clone(),
            what: "chunk index",
            source,
        };
        let reader = IndexedReader::new_with_options(&self.summary, options).map_err(mcap)?;
        let file = File::open(&self.path).map_err(|source| ReplayError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(Messages {
            path: self.path.clone(),
            file,
            file_bytes: self.file_bytes,
            reader,
            chunk: Vec::new(),
            channels,
            topics: topics.to_vec(),
            counts: vec![0; topics.len()],
        })
    }
}

/// Whether the file ends with MCAP's magic (a writer that finished).
fn ends_with_magic(file: &mut File, bytes: u64) -> bool {
    let n = mcap::MAGIC.len() as u64;
    let mut tail = vec![0u8; mcap::MAGIC.len()];
    bytes >= n
        && file.seek(SeekFrom::Start(bytes - n)).is_ok()
        && file.read_exact(&mut tail).is_ok()
        && tail == mcap::MAGIC
}

enum SummaryFailure {
    Io(std::io::Error),
    Mcap(mcap::McapError),
}

/// The summary of the file, `None` without one; each read bounded by the
/// file's size and [`MAX_SUMMARY_RECORD_BYTES`].
fn read_summary(file: &mut File, bytes: u64) -> Result<Option<mcap::Summary>, SummaryFailure> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(bytes)
            .with_record_length_limit(MAX_SUMMARY_RECORD_BYTES),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(SummaryFailure::Mcap)? {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n)).map_err(SummaryFailure::Io)?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(SummaryFailure::Io)?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish())
}

/// The messages of some topics of a recording, one at a time, in file
/// order (see [`Recording::messages`]).
pub struct Messages {
    path: PathBuf,
    file: File,
    file_bytes: u64,
    reader: IndexedReader,
    /// The compressed chunk being read (reused).
    chunk: Vec<u8>,
    /// Channel id -> position in `topics`.
    channels: BTreeMap<u16, usize>,
    topics: Vec<String>,
    /// Messages read per topic.
    counts: Vec<u64>,
}

impl Messages {
    /// Reads the next message and hands it to `f` with the position of its
    /// topic (in the `topics` the reader was made for), decoded (its buffer
    /// borrowed from the decompressed chunk); `None` after the last one.
    pub fn next_with<R>(
        &mut self,
        f: impl FnOnce(usize, Decoded<'_>) -> R,
    ) -> Result<Option<R>, ReplayError> {
        loop {
            let (offset, length) = match self.reader.next_event() {
                None => return Ok(None),
                Some(Err(source)) => {
                    return Err(ReplayError::Mcap {
                        path: self.path.clone(),
                        what: "messages",
                        source,
                    });
                }
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, length })) => (offset, length),
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    // Another channel on a wanted topic (a Foxglove one).
                    let Some(&i) = self.channels.get(&header.channel_id) else {
                        continue;
                    };
                    let index = self.counts[i];
                    self.counts[i] += 1;
                    return match format::decode_message(data) {
                        Ok(d) => Ok(Some(f(i, d))),
                        Err(source) => Err(ReplayError::Decode {
                            path: self.path.clone(),
                            topic: self.topics[i].clone(),
                            index,
                            source,
                        }),
                    };
                }
            };
            // The index says where the chunk is: it must lie in the file
            // before a buffer is sized for it.
            if offset
                .checked_add(length as u64)
                .is_none_or(|end| end > self.file_bytes)
            {
                return Err(ReplayError::Mcap {
                    path: self.path.clone(),
                    what: "chunk index",
                    source: mcap::McapError::UnexpectedEof,
                });
            }
            let io = |source| ReplayError::Io {
                path: self.path.clone(),
                source,
            };
            self.file.seek(SeekFrom::Start(offset)).map_err(io)?;
            self.chunk.resize(length, 0);
            self.file.read_exact(&mut self.chunk).map_err(io)?;
            self.reader
                .insert_chunk_record_data(offset, &self.chunk)
                .map_err(|source| ReplayError::Mcap {
                    path: self.path.clone(),
                    what: "chunk",
                    source,
                })?;
        }
    }

    /// Messages read so far on each topic, in the order of `topics`.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }
}

#[cfg(test)]
mod tests;
