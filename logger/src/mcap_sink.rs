//! [`McapSink`]: the MCAP writer of the recorder, with one JSON channel per service and
//! rotation to a new file by size or by time.
//!
//! Files: the first segment is the path given; segment `n` (n >= 1) inserts `.n` before the
//! extension (`run.mcap`, `run.1.mcap`, `run.2.mcap`, ...). Every segment is a complete MCAP file
//! (own schemas, channels, summary and index) that tools open on its own. An existing file is
//! never overwritten: the sink takes the next free index (a restarted logger with the same
//! `--out` writes `run.1.mcap` next to the `run.mcap` of its first run).

use std::cell::Cell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use serde::Serialize;

use crate::schemas;

/// Chunk compression of the MCAP files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ChunkCompression {
    /// zstd (default): best ratio, understood by every MCAP reader.
    Zstd,
    /// lz4: faster, larger.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl ChunkCompression {
    fn to_mcap(self) -> Option<Compression> {
        match self {
            Self::Zstd => Some(Compression::Zstd),
            Self::Lz4 => Some(Compression::Lz4),
            Self::None => None,
        }
    }
}

/// How the sink writes and rotates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinkOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// Uncompressed chunk size before a chunk is compressed and written [bytes].
    pub chunk_size: u64,
    /// Start a new file when the current one reaches this size [bytes] (checked when a chunk
    /// is written, so a file may exceed it by up to one chunk).
    pub rotate_bytes: Option<u64>,
    /// Start a new file after this long.
    pub rotate_after: Option<Duration>,
}

impl Default for SinkOptions {
    fn default() -> Self {
        Self {
            compression: ChunkCompression::Zstd,
            chunk_size: 1 << 20,
            rotate_bytes: None,
            rotate_after: None,
        }
    }
}

/// Errors of the sink.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("MCAP write to {path} failed: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("cannot encode a message as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// The highest file index tried before giving up on finding a free name.
const MAX_SEGMENT_INDEX: u32 = 1_000_000;

/// The path of segment `index` of a recording to `base`.
pub fn segment_path(base: &Path, index: u32) -> PathBuf {
    if index == 0 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(extension) => format!("{stem}.{index}.{}", extension.to_string_lossy()),
        None => format!("{stem}.{index}"),
    };
    base.with_file_name(name)
}

/// A file that counts how far it has been written (the MCAP writer seeks back to patch headers,
/// so the size is the highest position reached).
struct CountingFile {
    inner: BufWriter<File>,
    position: u64,
    size: Rc<Cell<u64>>,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let written = self.inner.write(buf)?;
        self.position += written as u64;
        self.size.set(self.size.get().max(self.position));
        Ok(written)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for CountingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.position = self.inner.seek(pos)?;
        Ok(self.position)
    }
}

/// Which channel a message goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelKind {
    /// `/pneuma/<axis>/state`
    State = 0,
    /// `/pneuma/<axis>/diagnostics`
    Diagnostics = 1,
    /// `/pneuma/<axis>/events`
    Events = 2,
    /// `/pneuma/<axis>/inputs`
    Inputs = 3,
    /// `/pneuma/<axis>/keyframes`
    Keyframes = 4,
}

/// Channels per file.
const CHANNELS: usize = 5;

struct Segment {
    path: PathBuf,
    writer: Writer<CountingFile>,
    size: Rc<Cell<u64>>,
    opened_at: Instant,
    channel_ids: [u16; CHANNELS],
    /// The run's config was written into this file (metadata and attachment).
    config_written: bool,
}

/// One finished file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SegmentSummary {
    /// Its path.
    pub path: PathBuf,
    /// Its size [bytes].
    pub bytes: u64,
    /// Messages in it.
    pub messages: u64,
}

/// The MCAP output of a recording, see the module docs.
pub struct McapSink {
    base: PathBuf,
    axis: String,
    options: SinkOptions,
    segment: Option<Segment>,
    next_index: u32,
    messages_in_segment: u64,
    finished: Vec<SegmentSummary>,
}

impl McapSink {
    /// Creates the first file at `base`.
    pub fn create(base: &Path, axis: &str, options: SinkOptions) -> Result<Self, SinkError> {
        let mut sink = Self {
            base: base.to_path_buf(),
            axis: axis.to_owned(),
            options,
            segment: None,
            next_index: 0,
            messages_in_segment: 0,
            finished: Vec::new(),
        };
        sink.open_segment()?;
        Ok(sink)
    }

    /// Opens the next file that does not exist yet: a recording never overwrites one (a
    /// logger restarted by systemd with the same `--out` continues at `.1`, `.2`, ...; a
    /// restart used to truncate the previous recording).
    fn open_segment(&mut self) -> Result<(), SinkError> {
        let (path, file) = loop {
            let path = segment_path(&self.base, self.next_index);
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(file) => break (path, file),
                Err(error)
                    if error.kind() == std::io::ErrorKind::AlreadyExists
                        && self.next_index < MAX_SEGMENT_INDEX =>
                {
                    self.next_index += 1;
                }
                Err(source) => return Err(SinkError::Create { path, source }),
            }
        };
        let size = Rc::new(Cell::new(0));
        let counting = CountingFile {
            inner: BufWriter::with_capacity(1 << 16, file),
            position: 0,
            size: size.clone(),
        };
        let mcap_error = |source| SinkError::Mcap {
            path: path.clone(),
            source,
        };
        let mut writer = WriteOptions::new()
            .compression(self.options.compression.to_mcap())
            .chunk_size(Some(self.options.chunk_size))
            .library(concat!("pneuma-logger ", env!("CARGO_PKG_VERSION")))
            .create(counting)
            .map_err(mcap_error)?;
        let mut channel_ids = [0u16; CHANNELS];
        let channels = [
            (
                crate::state_topic(&self.axis),
                schemas::STATE_SCHEMA_NAME,
                schemas::state_schema(),
            ),
            (
                crate::diagnostics_topic(&self.axis),
                schemas::DIAGNOSTICS_SCHEMA_NAME,
                schemas::diagnostics_schema(),
            ),
            (
                crate::events_topic(&self.axis),
                schemas::EVENTS_SCHEMA_NAME,
                schemas::events_schema(),
            ),
            (
                crate::inputs_topic(&self.axis),
                schemas::INPUTS_SCHEMA_NAME,
                schemas::inputs_schema(),
            ),
            (
                crate::keyframes_topic(&self.axis),
                schemas::KEYFRAME_SCHEMA_NAME,
                schemas::keyframe_schema(),
            ),
        ];
        for (slot, (topic, name, schema)) in channel_ids.iter_mut().zip(channels) {
            let schema_bytes = serde_json::to_vec(&schema)?;
            let schema_id = writer
                .add_schema(name, "jsonschema", &schema_bytes)
                .map_err(mcap_error)?;
            *slot = writer
                .add_channel(schema_id, &topic, "json", &BTreeMap::new())
                .map_err(mcap_error)?;
        }
        let metadata = BTreeMap::from([
            ("axis".to_owned(), self.axis.clone()),
            (
                "schema_version".to_owned(),
                shm_schema::SCHEMA_VERSION.to_string(),
            ),
            ("segment".to_owned(), self.next_index.to_string()),
        ]);
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "pneuma".to_owned(),
                metadata,
            })
            .map_err(mcap_error)?;
        self.segment = Some(Segment {
            path,
            writer,
            size,
            opened_at: Instant::now(),
            channel_ids,
            config_written: false,
        });
        self.next_index += 1;
        self.messages_in_segment = 0;
        Ok(())
    }

    fn close_segment(&mut self) -> Result<(), SinkError> {
        if let Some(mut segment) = self.segment.take() {
            segment.writer.finish().map_err(|source| SinkError::Mcap {
                path: segment.path.clone(),
                source,
            })?;
            let mut file = segment.writer.into_inner();
            file.flush().map_err(|source| SinkError::Create {
                path: segment.path.clone(),
                source,
            })?;
            self.finished.push(SegmentSummary {
                path: segment.path,
                bytes: segment.size.get(),
                messages: self.messages_in_segment,
            });
        }
        Ok(())
    }

    /// Writes one message, JSON-encoded, to `channel`. `log_time_ns` is the receive time (wall
    /// clock, ns since the Unix epoch), `publish_time_ns` the daemon's monotonic time stamp.
    pub fn write<T: Serialize>(
        &mut self,
        channel: ChannelKind,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<(), SinkError> {
        let data = serde_json::to_vec(message)?;
        self.rotate_if_due(Instant::now())?;
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        let header = MessageHeader {
            channel_id: segment.channel_ids[channel as usize],
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        segment
            .writer
            .write_to_known_channel(&header, &data)
            .map_err(|source| SinkError::Mcap {
                path: segment.path.clone(),
                source,
            })?;
        self.messages_in_segment += 1;
        Ok(())
    }

    /// Writes the run's config into the current file once: a metadata record `pneuma.config`
    /// (key `toml`) and an attachment `pneumad.toml`. Later calls for the same file do nothing
    /// (every keyframe carries the config; each file gets it once).
    pub fn write_config_once(
        &mut self,
        config_toml: &str,
        log_time_ns: u64,
    ) -> Result<(), SinkError> {
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        if segment.config_written {
            return Ok(());
        }
        let mcap_error = |source| SinkError::Mcap {
            path: segment.path.clone(),
            source,
        };
        segment
            .writer
            .write_metadata(&mcap::records::Metadata {
                name: "pneuma.config".to_owned(),
                metadata: BTreeMap::from([("toml".to_owned(), config_toml.to_owned())]),
            })
            .map_err(mcap_error)?;
        segment
            .writer
            .attach(&mcap::Attachment {
                log_time: log_time_ns,
                create_time: log_time_ns,
                name: "pneumad.toml".to_owned(),
                media_type: "application/toml".to_owned(),
                data: std::borrow::Cow::Borrowed(config_toml.as_bytes()),
            })
            .map_err(mcap_error)?;
        segment.config_written = true;
        Ok(())
    }

    /// Starts the next file when the current one is over its size or age limit.
    pub fn rotate_if_due(&mut self, now: Instant) -> Result<bool, SinkError> {
        let Some(segment) = self.segment.as_ref() else {
            return Ok(false);
        };
        let too_big = self
            .options
            .rotate_bytes
            .is_some_and(|limit| segment.size.get() >= limit);
        let too_old = self
            .options
            .rotate_after
            .is_some_and(|limit| now.duration_since(segment.opened_at) >= limit);
        if too_big || too_old {
            self.close_segment()?;
            self.open_segment()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Bytes written so far over all files.
    pub fn bytes_written(&self) -> u64 {
        self.finished.iter().map(|s| s.bytes).sum::<u64>()
            + self.segment.as_ref().map_or(0, |s| s.size.get())
    }

    /// Closes the current file (summary and index written) and returns every file written.
    pub fn finish(mut self) -> Result<Vec<SegmentSummary>, SinkError> {
        self.close_segment()?;
        Ok(std::mem::take(&mut self.finished))
    }
}

/// Reads every message of `topic` from the MCAP file in `bytes`, decoded from JSON as `T`.
pub fn read_topic<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    topic: &str,
) -> Result<Vec<T>, ReadError> {
    let mut out = Vec::new();
    for message in mcap::MessageStream::new(bytes).map_err(ReadError::Mcap)? {
        let message = message.map_err(ReadError::Mcap)?;
        if message.channel.topic == topic {
            out.push(serde_json::from_slice(&message.data).map_err(ReadError::Json)?);
        }
    }
    Ok(out)
}

/// The topics in an MCAP file, in channel-id order.
pub fn topics(bytes: &[u8]) -> Result<Vec<String>, ReadError> {
    let summary = mcap::Summary::read(bytes).map_err(ReadError::Mcap)?;
    let mut channels: Vec<(u16, Arc<mcap::Channel<'_>>)> = summary
        .map(|s| s.channels.into_iter().collect())
        .unwrap_or_default();
    channels.sort_by_key(|(id, _)| *id);
    Ok(channels
        .into_iter()
        .map(|(_, channel)| channel.topic.clone())
        .collect())
}

/// Errors reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("not a readable MCAP file: {0}")]
    Mcap(mcap::McapError),
    #[error("a message is not the expected JSON: {0}")]
    Json(serde_json::Error),
}

/// Maps a file for reading.
pub fn map_file(path: &Path) -> std::io::Result<memmap2::Mmap> {
    let file = File::open(path)?;
    // SAFETY: the file is opened read-only and not modified while mapped by this process; a
    // recording being written concurrently by another process is a documented misuse.
    unsafe { memmap2::Mmap::map(&file) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::StateSample;

    #[test]
    fn segment_names() {
        assert_eq!(
            segment_path(Path::new("/d/run.mcap"), 0),
            PathBuf::from("/d/run.mcap")
        );
        assert_eq!(
            segment_path(Path::new("/d/run.mcap"), 3),
            PathBuf::from("/d/run.3.mcap")
        );
        assert_eq!(segment_path(Path::new("run"), 1), PathBuf::from("run.1"));
    }

    #[test]
    fn an_existing_recording_is_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("run.mcap");
        std::fs::write(&base, b"the first run").unwrap();
        std::fs::write(segment_path(&base, 1), b"its rotated file").unwrap();
        let sink = McapSink::create(&base, "ax", SinkOptions::default()).unwrap();
        let files = sink.finish().unwrap();
        assert_eq!(files.len(), 1);
        assert_eq!(files[0].path, segment_path(&base, 2));
        assert_eq!(std::fs::read(&base).unwrap(), b"the first run");
        assert_eq!(
            std::fs::read(segment_path(&base, 1)).unwrap(),
            b"its rotated file"
        );
    }

    #[test]
    fn writes_readable_mcap_and_rotates_by_size() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("rec.mcap");
        let options = SinkOptions {
            chunk_size: 16 * 1024,
            rotate_bytes: Some(20 * 1024),
            ..SinkOptions::default()
        };
        let mut sink = McapSink::create(&base, "ax", options).unwrap();
        for cycle in 0..3000u64 {
            let sample = StateSample {
                cycle,
                y: cycle as f64 * 1e-4,
                ..StateSample::default()
            };
            sink.write(ChannelKind::State, cycle as u32, cycle, cycle, &sample)
                .unwrap();
        }
        let segments = sink.finish().unwrap();
        assert!(segments.len() >= 2, "{segments:?}");
        let mut cycles = Vec::new();
        for segment in &segments {
            let bytes = std::fs::read(&segment.path).unwrap();
            assert_eq!(bytes.len() as u64, segment.bytes);
            assert_eq!(
                topics(&bytes).unwrap(),
                vec![
                    "/pneuma/ax/state",
                    "/pneuma/ax/diagnostics",
                    "/pneuma/ax/events",
                    "/pneuma/ax/inputs",
                    "/pneuma/ax/keyframes"
                ]
            );
            let samples: Vec<StateSample> = read_topic(&bytes, "/pneuma/ax/state").unwrap();
            assert_eq!(samples.len() as u64, segment.messages);
            cycles.extend(samples.iter().map(|s| s.cycle));
        }
        assert_eq!(cycles, (0..3000).collect::<Vec<u64>>());
    }
}
