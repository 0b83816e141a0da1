//! `radarflow record recover IN OUT`: a well-formed recording from what a
//! damaged one holds.
//!
//! A run killed hard (`kill -9`, a power cut, a full disk) leaves a file
//! without its summary, often ending inside a chunk. [`recover`] reads it
//! from the start as [`crate::info`] does, takes every record up to the last
//! complete chunk (schemas, channels, metadata, messages, with their ids and
//! times as written), and writes them to a new file with its own chunks,
//! summary and index, which any MCAP reader opens and can seek in. The input
//! is memory-mapped, not read into memory.

use crate::RecordError;
use mcap::records::Record;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What [`recover`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recovered {
    /// The file written.
    pub path: PathBuf,
    /// Messages written (all channels).
    pub messages: u64,
    /// Channels written.
    pub channels: u64,
    /// Complete chunks read from the input.
    pub chunks: u64,
    /// Messages left out because their channel is unknown (its record was
    /// lost).
    pub orphans: u64,
    /// Where and why reading stopped short of a whole file; `None`: the
    /// input was complete (the output is then a re-chunked copy).
    pub stopped: Option<String>,
}

impl std::fmt::Display for Recovered {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {} messages on {} channels from {} complete chunks",
            self.path.display(),
            self.messages,
            self.channels,
            self.chunks
        )?;
        if self.orphans > 0 {
            write!(
                f,
                ", {} messages of unknown channels left out",
                self.orphans
            )?;
        }
        match &self.stopped {
            Some(why) => write!(f, " (the input stops: {why})"),
            None => write!(f, " (the input was complete)"),
        }
    }
}

struct Out {
    writer: mcap::Writer<BufWriter<File>>,
    messages: u64,
    channels: u64,
    orphans: u64,
}

/// Writes to `out` what is readable of the recording `input` (see the
/// module's docs). Fails when `input` cannot be read or does not start as an
/// MCAP file, or `out` cannot be written; `out` must not be `input`.
pub fn recover(input: &Path, out: &Path) -> Result<Recovered, RecordError> {
    let read_err = |source| RecordError::Read {
        path: input.to_path_buf(),
        source,
    };
    if let (Ok(a), Ok(b)) = (input.canonicalize(), out.canonicalize())
        && a == b
    {
        return Err(read_err(std::io::Error::other(
            "the output is the input: write the recovered file elsewhere",
        )));
    }
    let file = File::open(input).map_err(read_err)?;
    // SAFETY: the map is read only and lives in this function; a recording
    // is not written while it is recovered (a recorder that still writes it
    // would make the bytes change under us, which the format checks catch
    // as a damaged chunk rather than memory unsafety in practice, but is
    // outside what this reads correctly).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(read_err)?;
    let mcap_in = |source| RecordError::Mcap {
        path: input.to_path_buf(),
        source,
    };
    let mcap_out = |source| RecordError::Mcap {
        path: out.to_path_buf(),
        source,
    };
    let mut w: Option<Out> = None;
    let walked = crate::info::walk(&map, |r| take(&mut w, r, out)).map_err(|e| match e {
        // Before the first record: the input is not MCAP; later, writing failed.
        Taken::Read(source) => mcap_in(source),
        Taken::Write(source) => mcap_out(source),
    })?;
    let (chunks, stopped) = (walked.chunks, walked.stopped);
    let mut o = match w {
        Some(o) => o,
        None => open(out, String::new()).map_err(mcap_out)?,
    };
    o.writer.finish().map_err(mcap_out)?;
    Ok(Recovered {
        path: out.to_path_buf(),
        messages: o.messages,
        channels: o.channels,
        chunks,
        orphans: o.orphans,
        stopped,
    })
}

fn open(path: &Path, profile: String) -> mcap::McapResult<Out> {
    let file = File::create(path)?;
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(profile)
        .compression_threads(1)
        .create(BufWriter::new(file))?;
    Ok(Out {
        writer,
        messages: 0,
        channels: 0,
        orphans: 0,
    })
}

/// A failure of the copy: reading the input (it is not MCAP) or writing
/// the output.
enum Taken {
    Read(mcap::McapError),
    Write(mcap::McapError),
}

impl From<mcap::McapError> for Taken {
    fn from(e: mcap::McapError) -> Taken {
        Taken::Read(e)
    }
}

/// Copies one record into the output (opened at the input's header).
fn take(w: &mut Option<Out>, r: Record<'_>, path: &Path) -> Result<(), Taken> {
    copy(w, r, path).map_err(Taken::Write)
}

fn copy(w: &mut Option<Out>, r: Record<'_>, path: &Path) -> mcap::McapResult<()> {
    if let Record::Header(h) = &r {
        if w.is_none() {
            *w = Some(open(path, h.profile.clone())?);
        }
        return Ok(());
    }
    let o = match w {
        Some(o) => o,
        None => w.insert(open(path, String::new())?),
    };
    match r {
        Record::Schema { header, data } => {
            o.writer
                .add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
        }
        Record::Channel(c) => {
            o.writer.add_channel_with_id(
                c.id,
                c.schema_id,
                &c.topic,
                &c.message_encoding,
                &c.metadata,
            )?;
            o.channels += 1;
        }
        Record::Message { header, data } => match o.writer.write_to_known_channel(&header, &data) {
            Ok(()) => o.messages += 1,
            // A message whose channel record was lost with a damaged chunk
            // cannot be kept (nothing says what it is).
            Err(mcap::McapError::UnknownChannel(..)) => o.orphans += 1,
            Err(e) => return Err(e),
        },
        Record::Metadata(m) => o.writer.write_metadata(&m)?,
        // Indexes, statistics and the like are the new file's own.
        _ => {}
    }
    Ok(())
}
