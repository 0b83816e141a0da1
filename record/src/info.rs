//! `radarflow record info`: what an MCAP file holds.
//!
//! A complete file is described from its summary (statistics, channels,
//! chunk index). A file without a summary, or cut short (a run killed
//! hard, a full disk), is scanned from the start instead, up to its last
//! complete chunk, and says so: what it reports then is what can be read.
//! The file is memory-mapped, not read into memory; a chunk is
//! decompressed only up to [`crate::replay::MAX_CHUNK_BYTES`].

use crate::RecordError;
use mcap::read::{ChunkReader, LinearReader, Options};
use mcap::records::Record;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// One channel of a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic (`node/port` for radarflow's recordings).
    pub topic: String,
    /// Its schema's name (`""` without one).
    pub schema: String,
    /// Its message encoding.
    pub message_encoding: String,
    /// Messages on it (readable ones, for a file cut short).
    pub messages: u64,
    /// Its metadata (graph, node, plugin, port).
    pub metadata: BTreeMap<String, String>,
}

/// What [`info`] found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// `None`: a complete file, described from its summary. Otherwise why
    /// not (no summary, or where it was cut short): the rest is then what
    /// was readable up to the last complete chunk.
    pub cut_short: Option<String>,
    /// The header's profile and library (`radarflow`, `mcap-rust/...`).
    pub profile: String,
    /// See [`FileInfo::profile`].
    pub library: String,
    /// Channels, by id.
    pub channels: Vec<ChannelInfo>,
    /// Earliest and latest log time (ns; radarflow: the header stamps), if
    /// any message.
    pub span_ns: Option<(u64, u64)>,
    /// Chunks (complete ones, for a file cut short).
    pub chunks: u64,
    /// Compression of the chunks, each kind once (`"zstd"`; `""` is none).
    pub compression: Vec<String>,
}

impl FileInfo {
    /// Messages, all channels.
    pub fn messages(&self) -> u64 {
        self.channels.iter().map(|c| c.messages).sum()
    }
}

/// Describes the MCAP file at `path` (see the module's docs). Fails only
/// when the file cannot be read or is not MCAP at all.
pub fn info(path: &Path) -> Result<FileInfo, RecordError> {
    let read_err = |source| RecordError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    // SAFETY: the map is read only and lives in this function. A file that
    // another process truncates meanwhile can fault the read (as with any
    // mapped file); one still being written only shows fewer complete
    // chunks, which the walk handles.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(read_err)?;
    let buf: &[u8] = &map;
    let mcap_err = |source| RecordError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let mut out = FileInfo {
        path: path.to_path_buf(),
        bytes: buf.len() as u64,
        cut_short: None,
        profile: String::new(),
        library: String::new(),
        channels: Vec::new(),
        span_ns: None,
        chunks: 0,
        compression: Vec::new(),
    };
    // The header: the first record (this also refuses a file that is not
    // MCAP at all).
    let mut records =
        LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into()).map_err(mcap_err)?;
    match records.next() {
        Some(Ok(Record::Header(h))) => {
            out.profile = h.profile;
            out.library = h.library;
        }
        Some(Err(e)) => return Err(mcap_err(e)),
        _ => {}
    }
    match mcap::read::Summary::read(buf) {
        Ok(Some(summary)) if summary.stats.is_some() => {
            from_summary(&summary, &mut out);
            Ok(out)
        }
        Ok(_) => {
            scan(
                buf,
                &mut out,
                "the file has no summary (its writer did not finish)",
            )?;
            Ok(out)
        }
        Err(_) if !buf.ends_with(mcap::MAGIC) => {
            let why = "it has no summary (the file does not end with MCAP's footer: its writer did not finish)";
            scan(buf, &mut out, why)?;
            Ok(out)
        }
        Err(e) => {
            scan(buf, &mut out, &format!("its summary cannot be read ({e})"))?;
            Ok(out)
        }
    }
}

fn from_summary(s: &mcap::read::Summary, out: &mut FileInfo) {
    let counts = s
        .stats
        .as_ref()
        .map(|st| st.channel_message_counts.clone())
        .unwrap_or_default();
    let mut channels: Vec<ChannelInfo> = s
        .channels
        .values()
        .map(|c| ChannelInfo {
            id: c.id,
            topic: c.topic.clone(),
            schema: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            messages: counts.get(&c.id).copied().unwrap_or(0),
            metadata: c.metadata.clone(),
        })
        .collect();
    channels.sort_by_key(|c| c.id);
    out.channels = channels;
    if let Some(st) = &s.stats {
        out.chunks = u64::from(st.chunk_count);
        if st.message_count > 0 {
            out.span_ns = Some((st.message_start_time, st.message_end_time));
        }
    }
    for c in &s.chunk_indexes {
        if !out.compression.contains(&c.compression) {
            out.compression.push(c.compression.clone());
        }
    }
}

/// What [`walk`] read of a file.
pub(crate) struct Walk {
    /// Complete chunks.
    pub chunks: u64,
    /// Their compressions, each once.
    pub compression: Vec<String>,
    /// Where and why the walk stopped before the data end; `None` when it
    /// reached it.
    pub stopped: Option<String>,
}

/// Reads `buf`, an MCAP file that may be cut short, from its start: every
/// record outside chunks and every record of each complete chunk goes to
/// `each`, in file order. Stops at the data end, at a damaged or cut record
/// or chunk (a chunk counts only if all of it reads), and at a chunk that
/// says it decompresses to more than [`crate::replay::MAX_CHUNK_BYTES`].
/// Fails only when `buf` does not start as MCAP, or when `each` fails.
pub(crate) fn walk<E: From<mcap::McapError>>(
    buf: &[u8],
    mut each: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Walk, E> {
    let mut w = Walk {
        chunks: 0,
        compression: Vec::new(),
        stopped: None,
    };
    let records = LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into())?;
    for r in records {
        match r {
            Ok(Record::Chunk { header, data }) => {
                if header.uncompressed_size > crate::replay::MAX_CHUNK_BYTES as u64 {
                    w.stopped = Some(format!(
                        "chunk {} would decompress to {} bytes, more than {} are read",
                        w.chunks + 1,
                        header.uncompressed_size,
                        crate::replay::MAX_CHUNK_BYTES
                    ));
                    return Ok(w);
                }
                let compression = header.compression.clone();
                let inner: Result<Vec<Record<'_>>, _> =
                    ChunkReader::new(header, data.as_ref()).and_then(|c| c.collect());
                match inner {
                    Ok(inner) => {
                        for r in inner {
                            each(r.into_owned())?;
                        }
                        w.chunks += 1;
                        if !w.compression.contains(&compression) {
                            w.compression.push(compression);
                        }
                    }
                    Err(e) => {
                        w.stopped = Some(format!("chunk {} is damaged ({e})", w.chunks + 1));
                        return Ok(w);
                    }
                }
            }
            Ok(Record::DataEnd(_)) => return Ok(w),
            Ok(r) => each(r)?,
            Err(e) => {
                w.stopped = Some(format!(
                    "it is cut short after {} complete chunks ({e})",
                    w.chunks
                ));
                return Ok(w);
            }
        }
    }
    w.stopped = Some(format!("it has no data end after {} chunks", w.chunks));
    Ok(w)
}

/// Reads the file from its start ([`walk`]); only complete chunks count.
fn scan(buf: &[u8], out: &mut FileInfo, why: &str) -> Result<(), RecordError> {
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut span: Option<(u64, u64)> = None;
    let see = |r: Record<'_>| -> Result<(), mcap::McapError> {
        match r {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                channels.entry(c.id).or_insert_with(|| ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    schema: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                    message_encoding: c.message_encoding,
                    messages: 0,
                    metadata: c.metadata,
                });
            }
            Record::Message { header, .. } => {
                if let Some(c) = channels.get_mut(&header.channel_id) {
                    c.messages += 1;
                }
                let t = header.log_time;
                span = Some(span.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
            }
            _ => {}
        }
        Ok(())
    };
    let w = match walk(buf, see) {
        Ok(w) => w,
        Err(e) => {
            out.cut_short = Some(format!("{why}; {e}"));
            return Ok(());
        }
    };
    out.chunks = w.chunks;
    out.compression = w.compression;
    out.channels = channels.into_values().collect();
    out.span_ns = span;
    // A file without a summary that still reached its data end is not cut
    // inside, only unfinished.
    out.cut_short = Some(match w.stopped {
        Some(b) if !b.starts_with("it has no data end") => format!("{why}; {b}"),
        _ => why.to_string(),
    });
    Ok(())
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

impl fmt::Display for FileInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file: {} ({} bytes)", self.path.display(), self.bytes)?;
        match &self.cut_short {
            None => writeln!(f, "status: complete (summary and index)")?,
            Some(why) => writeln!(
                f,
                "status: CUT SHORT: {why}; below is what is readable up to the last complete chunk"
            )?,
        }
        writeln!(f, "profile: {} (written by {})", self.profile, self.library)?;
        let compression: Vec<&str> = self
            .compression
            .iter()
            .map(|c| if c.is_empty() { "none" } else { c.as_str() })
            .collect();
        writeln!(
            f,
            "compression: {} ({} chunks)",
            if compression.is_empty() {
                "-".to_string()
            } else {
                compression.join(", ")
            },
            self.chunks
        )?;
        match self.span_ns {
            Some((a, b)) => writeln!(
                f,
                "time span: {} .. {} s ({:.3} s; log time = message stamps)",
                seconds(a),
                seconds(b),
                (b - a) as f64 / 1e9
            )?,
            None => writeln!(f, "time span: - (no messages)")?,
        }
        writeln!(
            f,
            "messages: {} on {} channels",
            self.messages(),
            self.channels.len()
        )?;
        writeln!(f, "  {:<32} {:<28} {:>10}", "topic", "schema", "messages")?;
        for c in &self.channels {
            writeln!(f, "  {:<32} {:<28} {:>10}", c.topic, c.schema, c.messages)?;
        }
        Ok(())
    }
}
