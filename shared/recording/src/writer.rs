//! The writer: an MCAP file written by its own thread, fed through a channel, so the
//! receive path only copies bytes. Samples are handed over in batches (one contiguous buffer,
//! reused), so the writer thread wakes once per batch rather than once per sample: on two
//! cores a wake-up per sample cost the recorded run more than the copies and the compression.
//! A batch holds its samples as finished MCAP Message records, which the writer thread appends
//! to the current chunk as they are ([`crate::mcap_file`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, bounded, unbounded};
use rivals_contract::TopicInfo;
use rivals_contract::layout::schema_json;

use crate::RecordingError;
use crate::mcap_file::{ChunkCompression, MESSAGE_PREFIX, McapFile, begin_message, end_message};
use crate::{BOUNDARY_NAME, DELTA_ENCODING, GAP_TOPIC, MESSAGE_ENCODING, SCHEMA_ENCODING, SUMMARY_NAME};

/// How a recording's chunks are compressed (both are MCAP's standard compressions, which
/// Foxglove, the `mcap` CLI and its Python reader inflate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// LZ4 frames: files less than half the size for camera frames (65 against 29 MB per 100
    /// trials of the main job), 1.9 times smaller without them. On the recorded main job it cost
    /// the run less than zstd (without camera frames -12 % against -20 %, faster in 7 of 7
    /// rounds) for files 30-40 % larger.
    Lz4,
    /// zstd level 1: the smallest files, the most CPU.
    Zstd,
    /// Uncompressed chunks, the default: the least CPU.
    None,
}

impl Default for Compression {
    /// Uncompressed: the recorder's CPU is the recorded run's loss (on two cores every core is
    /// on the pipeline's path). Measured when the `mcap` crate still wrote the chunks (it
    /// handed LZ4 each message in seven writes; a chunk is now compressed in one call), main
    /// job, every service, 4 alternating rounds of 300 trials: 11.2-11.6k against LZ4's
    /// 9.2-10.0k frames/s, recorder CPU 1.35-1.41 against 1.83-2.09 s; without camera frames
    /// 0.28 against 0.38 s (8 rounds). The recording bench of 2026-12-21: every service -35 %
    /// against LZ4's -49 %. `--compression` trades it for size.
    fn default() -> Compression {
        Compression::None
    }
}

impl Compression {
    /// Every choice, by the name [`Compression::from_str`] reads.
    pub const ALL: [(&'static str, Compression); 3] = [(Compression::Lz4.name(), Compression::Lz4), (Compression::Zstd.name(), Compression::Zstd), (Compression::None.name(), Compression::None)];

    /// The choice's name (`lz4`, `zstd`, `none`).
    pub const fn name(self) -> &'static str {
        match self {
            Compression::Lz4 => "lz4",
            Compression::Zstd => "zstd",
            Compression::None => "none",
        }
    }

    fn chunks(self) -> ChunkCompression {
        match self {
            Compression::Lz4 => ChunkCompression::Lz4,
            Compression::Zstd => ChunkCompression::Zstd,
            Compression::None => ChunkCompression::None,
        }
    }
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.iter().find(|(n, _)| *n == s).map(|(_, c)| *c).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|(n, _)| *n).collect();
            format!("unknown compression `{s}`: expected {}", names.join(", "))
        })
    }
}

impl std::fmt::Display for Compression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a received sample goes and its times: everything of a message but its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    /// Channel id from [`Writer::create`]'s map.
    pub channel: u16,
    /// Receive time (CLOCK_MONOTONIC ns).
    pub recv_ns: u64,
    /// The header's publish time.
    pub publish_ns: u64,
    /// The header's sequence number (low 32 bits go into the MCAP sequence field).
    pub seq: u64,
}

/// A chunk is finished once its records pass this many bytes: a killed recorder loses at most
/// one chunk.
const CHUNK_BYTES: usize = 1 << 20;

/// A batch is handed to the writer thread once it holds this many bytes...
const BATCH_BYTES: usize = 256 * 1024;
/// ...or this many messages...
const BATCH_MESSAGES: usize = 1024;
/// ...or its first message was received this long before the newest (a slow stream's samples
/// reach the file within this bound).
const BATCH_SPAN_NS: u64 = 50_000_000;

/// One message of a batch: its channel, log time, and where its Message record ends in the
/// batch's buffer.
#[derive(Debug, Clone, Copy)]
struct Item {
    channel: u16,
    log_ns: u64,
    end: usize,
    /// A recorded sample (not a gap report).
    sample: bool,
}

/// Messages in receive order, as MCAP Message records in one buffer.
#[derive(Debug, Default)]
struct Batch {
    bytes: Vec<u8>,
    items: Vec<Item>,
    first_ns: u64,
}

impl Batch {
    fn clear(&mut self) {
        self.bytes.clear();
        self.items.clear();
    }

    fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    fn note_time(&mut self, ns: u64) {
        if self.items.is_empty() {
            self.first_ns = ns;
        }
    }

    fn full(&self, newest_ns: u64) -> bool {
        self.bytes.len() >= BATCH_BYTES || self.items.len() >= BATCH_MESSAGES || newest_ns.saturating_sub(self.first_ns) >= BATCH_SPAN_NS
    }

    /// Each message with its bytes.
    fn messages(&self) -> impl Iterator<Item = (Item, &[u8])> {
        let mut start = 0;
        self.items.iter().map(move |item| {
            let bytes = &self.bytes[start..item.end];
            start = item.end;
            (*item, bytes)
        })
    }
}

enum Msg {
    Batch(Batch),
    Finish(BTreeMap<String, String>),
    Boundary { trial: u32, frame: u64, done: Sender<Result<(), String>> },
}

/// What the writer thread wrote.
#[derive(Debug, Clone, Default)]
pub struct WriterStats {
    /// Messages written (samples and gap reports).
    pub messages: u64,
    /// Sample bytes recorded (header and payload, as received).
    pub bytes: u64,
    /// Message bytes stored: after delta coding, before compression.
    pub stored: u64,
    /// Camera frames written (delta-coded messages).
    pub frames: u64,
    /// Of those, the frames coded from where they stated they changed: only those bytes were
    /// read ([`crate::delta::frame_changes`]); the others were compared whole.
    pub frames_from_changes: u64,
}

/// A recording being written.
pub struct Writer {
    tx: Sender<Msg>,
    /// Batches the writer thread is done with, for reuse (no allocation per batch).
    recycled: Receiver<Batch>,
    batch: Batch,
    /// Delta-coded channels and the payload each last wrote.
    bases: Vec<(u16, Vec<u8>)>,
    /// Sample bytes handed to [`Writer::write`].
    recorded: u64,
    /// Camera frames handed to [`Writer::write`], and those coded from their stated changes.
    frames: (u64, u64),
    /// The byte ranges a camera frame stated (reused).
    ranges: Vec<std::ops::Range<usize>>,
    /// The gap reports' channel, and the reports queued so far.
    gap_channel: u16,
    gaps: u32,
    thread: Option<JoinHandle<Result<WriterStats, RecordingError>>>,
    path: PathBuf,
}

fn io_err(path: &Path, source: std::io::Error) -> RecordingError {
    RecordingError::Io { path: path.to_path_buf(), source }
}

fn stopped(path: &Path, what: &str) -> RecordingError {
    RecordingError::Writer { path: path.to_path_buf(), what: what.to_string() }
}

impl Writer {
    /// Creates `path` with a schema and a channel per topic (plus the gap channel); returns the
    /// writer and the channel id of each topic, in `topics` order.
    pub fn create(path: &Path, topics: &[&TopicInfo], compression: Compression) -> Result<(Writer, Vec<u16>), RecordingError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| RecordingError::Io { path: dir.to_path_buf(), source })?;
        }
        let file = File::create(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
        let library = concat!("rivals-recording ", env!("CARGO_PKG_VERSION"));
        let mut w = McapFile::create(file, "rivals", library, compression.chunks(), CHUNK_BYTES).map_err(|e| io_err(path, e))?;
        let mut ids = Vec::new();
        for t in topics {
            let schema = schema_json(t.type_name, t.size).ok_or_else(|| RecordingError::NoLayout { topic: t.name.to_string(), type_name: t.type_name.to_string() })?;
            let sid = w.add_schema(t.type_name, SCHEMA_ENCODING, schema.as_bytes()).map_err(|e| io_err(path, e))?;
            let mut meta = BTreeMap::new();
            meta.insert("type_name".to_string(), t.type_name.to_string());
            meta.insert("payload_size".to_string(), t.size.to_string());
            meta.insert("layout_version".to_string(), rivals_contract::LAYOUT_VERSION.to_string());
            let encoding = if crate::delta_coded(t.type_name) { DELTA_ENCODING } else { MESSAGE_ENCODING };
            ids.push(w.add_channel(sid, t.name, encoding, &meta).map_err(|e| io_err(path, e))?);
        }
        // The channel ids that are delta-coded, each with its previous payload.
        let bases = topics.iter().zip(&ids).filter(|(t, _)| crate::delta_coded(t.type_name)).map(|(_, &id)| (id, Vec::new())).collect();
        let gap_schema = w
            .add_schema("rivals/Gap", "jsonschema", br#"{"type":"object","properties":{"topic":{"type":"string"},"first_missing_seq":{"type":"integer"},"missing":{"type":"integer"}}}"#)
            .map_err(|e| io_err(path, e))?;
        let gap_channel = w.add_channel(gap_schema, GAP_TOPIC, "json", &BTreeMap::new()).map_err(|e| io_err(path, e))?;
        // The two clocks together: log times are monotonic, this dates them.
        let realtime_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        let monotonic_ns = rivals_contract::monotonic_ns();
        let clock = BTreeMap::from([("realtime_ns".to_string(), realtime_ns.to_string()), ("monotonic_ns".to_string(), monotonic_ns.to_string())]);
        w.metadata(crate::CLOCK_NAME, &clock).map_err(|e| io_err(path, e))?;
        let (tx, rx) = unbounded::<Msg>();
        let (recycle, recycled) = bounded::<Batch>(2);
        let out = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                let mut stats = WriterStats::default();
                for msg in rx {
                    match msg {
                        Msg::Batch(mut batch) => {
                            for (item, record) in batch.messages() {
                                if item.sample {
                                    stats.stored += (record.len() - MESSAGE_PREFIX) as u64;
                                }
                                w.message(item.channel, item.log_ns, record).map_err(|e| io_err(&out, e))?;
                                stats.messages += 1;
                            }
                            batch.clear();
                            let _ = recycle.try_send(batch);
                        }
                        Msg::Boundary { trial, frame, done } => {
                            let mut metadata = BTreeMap::new();
                            metadata.insert("trial".to_string(), trial.to_string());
                            metadata.insert("frame".to_string(), frame.to_string());
                            let written = w.metadata(BOUNDARY_NAME, &metadata).and_then(|_| w.flush());
                            let _ = done.send(written.map_err(|e| e.to_string()));
                        }
                        Msg::Finish(summary) => {
                            w.metadata(SUMMARY_NAME, &summary).map_err(|e| io_err(&out, e))?;
                            w.finish().map_err(|e| io_err(&out, e))?;
                            return Ok(stats);
                        }
                    }
                }
                // The sender went away without finishing (the recorder is dying): keep what
                // the completed chunks hold, flush the current one.
                w.flush().map_err(|e| io_err(&out, e))?;
                Ok(stats)
            })
            .map_err(|e| stopped(path, &format!("could not start: {e}")))?;
        Ok((Writer { tx, recycled, batch: Batch::default(), bases, recorded: 0, frames: (0, 0), ranges: Vec::new(), gap_channel, gaps: 0, thread: Some(thread), path: path.to_path_buf() }, ids))
    }

    /// Queues a sample (its header's bytes, then its payload's); never blocks. A delta-coded
    /// channel's payload is coded here, against the channel's previous one: a camera frame that
    /// states where it changed since that one is read only there. It reaches the writer thread
    /// with its batch (see [`Writer::flush`]).
    pub fn write(&mut self, stamp: Stamp, header: &[u8], payload: &[u8]) -> Result<(), RecordingError> {
        self.batch.note_time(stamp.recv_ns);
        self.recorded += (header.len() + payload.len()) as u64;
        let start = begin_message(&mut self.batch.bytes, stamp.channel, stamp.seq as u32, stamp.recv_ns, stamp.publish_ns);
        self.batch.bytes.extend_from_slice(header);
        match self.bases.iter_mut().find(|(id, _)| *id == stamp.channel) {
            Some((_, base)) => {
                self.frames.0 += 1;
                if crate::delta::encode_frame(base, payload, &mut self.ranges, &mut self.batch.bytes) {
                    self.frames.1 += 1;
                }
            }
            None => self.batch.bytes.extend_from_slice(payload),
        }
        end_message(&mut self.batch.bytes, start);
        self.queued(Item { channel: stamp.channel, log_ns: stamp.recv_ns, end: self.batch.bytes.len(), sample: true }, stamp.recv_ns)
    }

    /// Records a sequence gap on `topic`, in order with the samples.
    pub fn gap(&mut self, at_ns: u64, topic: &str, first_missing_seq: u64, missing: u64) -> Result<(), RecordingError> {
        use std::io::Write as _;
        self.batch.note_time(at_ns);
        let start = begin_message(&mut self.batch.bytes, self.gap_channel, self.gaps, at_ns, at_ns);
        self.gaps += 1;
        let _ = write!(self.batch.bytes, "{{\"topic\":\"{topic}\",\"first_missing_seq\":{first_missing_seq},\"missing\":{missing}}}");
        end_message(&mut self.batch.bytes, start);
        self.queued(Item { channel: self.gap_channel, log_ns: at_ns, end: self.batch.bytes.len(), sample: false }, at_ns)
    }

    /// Adds `item` (its bytes are in the batch already) and hands the batch over if it is full.
    fn queued(&mut self, item: Item, ns: u64) -> Result<(), RecordingError> {
        self.batch.items.push(item);
        if self.batch.full(ns) { self.flush() } else { Ok(()) }
    }

    /// Hands what is queued to the writer thread now (a batch also goes when it is full or
    /// spans 50 ms; [`Writer::boundary`] and [`Writer::finish`] flush first).
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let next = self.recycled.try_recv().unwrap_or_default();
        let full = std::mem::replace(&mut self.batch, next);
        self.tx.send(Msg::Batch(full)).map_err(|_| stopped(&self.path, "stopped"))
    }

    /// Marks trial boundary `trial`: every sample of its trials (frames before `frame`, and the
    /// trial events up to the end of trial `trial`) was written before this call. Writes the
    /// marker ([`BOUNDARY_NAME`]), finishes the current chunk and flushes the file; returns once
    /// that is in the file, so a recorder killed after it loses nothing of those trials.
    pub fn boundary(&mut self, trial: u32, frame: u64) -> Result<(), RecordingError> {
        self.flush()?;
        let (done, written) = bounded(1);
        self.tx.send(Msg::Boundary { trial, frame, done }).map_err(|_| stopped(&self.path, "stopped"))?;
        match written.recv() {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(stopped(&self.path, &format!("cannot write boundary {trial}: {e}"))),
            Err(_) => Err(stopped(&self.path, "stopped")),
        }
    }

    /// Writes the summary record and the MCAP footer; waits for the thread.
    pub fn finish(mut self, summary: BTreeMap<String, String>) -> Result<WriterStats, RecordingError> {
        let flushed = self.flush();
        let _ = self.tx.send(Msg::Finish(summary));
        flushed?;
        let (recorded, (frames, frames_from_changes)) = (self.recorded, self.frames);
        self.join().map(|stats| WriterStats { bytes: recorded, frames, frames_from_changes, ..stats })
    }

    fn join(&mut self) -> Result<WriterStats, RecordingError> {
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| stopped(&self.path, "panicked"))?,
            None => Ok(WriterStats::default()),
        }
    }
}

impl Drop for Writer {
    /// A writer dropped without [`Writer::finish`] (its recorder is failing) still hands over
    /// what it queued: the thread then writes it and flushes the file.
    fn drop(&mut self) {
        let _ = self.flush();
    }
}
