//! The writer: an MCAP file written by its own thread, fed through a channel, so the
//! receive path only copies bytes.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use crossbeam_channel::{Sender, unbounded};
use mcap::records::{MessageHeader, Metadata};
use rivals_contract::TopicInfo;
use rivals_contract::layout::schema_json;

use crate::RecordingError;
use crate::{BOUNDARY_NAME, GAP_TOPIC, MESSAGE_ENCODING, SCHEMA_ENCODING, SUMMARY_NAME};

/// One received sample, ready to be written.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Channel id from [`Writer::create`]'s map.
    pub channel: u16,
    /// Receive time (CLOCK_MONOTONIC ns).
    pub recv_ns: u64,
    /// The header's publish time.
    pub publish_ns: u64,
    /// The header's sequence number (low 32 bits go into the MCAP sequence field).
    pub seq: u64,
    /// Header bytes followed by payload bytes.
    pub data: Vec<u8>,
}

enum Msg {
    Sample(Sample),
    Gap { at_ns: u64, json: String },
    Finish(BTreeMap<String, String>),
    Boundary { trial: u32, frame: u64, done: Sender<Result<(), String>> },
}

/// What the writer thread wrote.
#[derive(Debug, Clone, Default)]
pub struct WriterStats {
    /// Messages written (samples and gap reports).
    pub messages: u64,
    /// Payload bytes written (before compression).
    pub bytes: u64,
}

/// A recording being written.
pub struct Writer {
    tx: Sender<Msg>,
    thread: Option<JoinHandle<Result<WriterStats, RecordingError>>>,
    path: PathBuf,
}

fn mcap_err(path: &Path, source: mcap::McapError) -> RecordingError {
    RecordingError::Mcap { path: path.to_path_buf(), source }
}

fn stopped(path: &Path, what: &str) -> RecordingError {
    RecordingError::Writer { path: path.to_path_buf(), what: what.to_string() }
}

impl Writer {
    /// Creates `path` with a schema and a channel per topic (plus the gap channel); returns the
    /// writer and the channel id of each topic, in `topics` order.
    pub fn create(path: &Path, topics: &[&TopicInfo], compress: bool) -> Result<(Writer, Vec<u16>), RecordingError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| RecordingError::Io { path: dir.to_path_buf(), source })?;
        }
        let file = File::create(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
        let compression = if compress { Some(mcap::Compression::Zstd) } else { None };
        // Small chunks: a killed recorder loses at most one chunk.
        let options = mcap::WriteOptions::new().compression(compression).chunk_size(Some(1 << 20)).compression_level(1).profile("rivals").library(concat!("rivals-recording ", env!("CARGO_PKG_VERSION")));
        let mut w = options.create(BufWriter::new(file)).map_err(|e| mcap_err(path, e))?;
        let mut ids = Vec::new();
        for t in topics {
            let schema = schema_json(t.type_name, t.size).ok_or_else(|| RecordingError::NoLayout { topic: t.name.to_string(), type_name: t.type_name.to_string() })?;
            let sid = w.add_schema(t.type_name, SCHEMA_ENCODING, schema.as_bytes()).map_err(|e| mcap_err(path, e))?;
            let mut meta = BTreeMap::new();
            meta.insert("type_name".to_string(), t.type_name.to_string());
            meta.insert("payload_size".to_string(), t.size.to_string());
            meta.insert("layout_version".to_string(), rivals_contract::LAYOUT_VERSION.to_string());
            ids.push(w.add_channel(sid, t.name, MESSAGE_ENCODING, &meta).map_err(|e| mcap_err(path, e))?);
        }
        let gap_schema = w.add_schema("rivals/Gap", "jsonschema", br#"{"type":"object","properties":{"topic":{"type":"string"},"first_missing_seq":{"type":"integer"},"missing":{"type":"integer"}}}"#).map_err(|e| mcap_err(path, e))?;
        let gap_channel = w.add_channel(gap_schema, GAP_TOPIC, "json", &BTreeMap::new()).map_err(|e| mcap_err(path, e))?;
        // The two clocks together: log times are monotonic, this dates them.
        let realtime_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        let monotonic_ns = rivals_contract::monotonic_ns();
        let clock = BTreeMap::from([("realtime_ns".to_string(), realtime_ns.to_string()), ("monotonic_ns".to_string(), monotonic_ns.to_string())]);
        w.write_metadata(&Metadata { name: crate::CLOCK_NAME.into(), metadata: clock }).map_err(|e| mcap_err(path, e))?;
        let (tx, rx) = unbounded::<Msg>();
        let out = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                let mut stats = WriterStats::default();
                let mut gaps = 0u32;
                for msg in rx {
                    match msg {
                        Msg::Sample(s) => {
                            let header = MessageHeader { channel_id: s.channel, sequence: s.seq as u32, log_time: s.recv_ns, publish_time: s.publish_ns };
                            w.write_to_known_channel(&header, &s.data).map_err(|e| mcap_err(&out, e))?;
                            stats.messages += 1;
                            stats.bytes += s.data.len() as u64;
                        }
                        Msg::Gap { at_ns, json } => {
                            let header = MessageHeader { channel_id: gap_channel, sequence: gaps, log_time: at_ns, publish_time: at_ns };
                            gaps += 1;
                            w.write_to_known_channel(&header, json.as_bytes()).map_err(|e| mcap_err(&out, e))?;
                            stats.messages += 1;
                        }
                        Msg::Boundary { trial, frame, done } => {
                            let mut metadata = BTreeMap::new();
                            metadata.insert("trial".to_string(), trial.to_string());
                            metadata.insert("frame".to_string(), frame.to_string());
                            let written = w.write_metadata(&Metadata { name: BOUNDARY_NAME.into(), metadata }).and_then(|_| w.flush());
                            let _ = done.send(written.map_err(|e| e.to_string()));
                        }
                        Msg::Finish(summary) => {
                            w.write_metadata(&Metadata { name: SUMMARY_NAME.into(), metadata: summary }).map_err(|e| mcap_err(&out, e))?;
                            w.finish().map_err(|e| mcap_err(&out, e))?;
                            return Ok(stats);
                        }
                    }
                }
                // The sender went away without finishing (the recorder is dying): keep what
                // the completed chunks hold, flush the current one.
                w.flush().map_err(|e| mcap_err(&out, e))?;
                Ok(stats)
            })
            .map_err(|e| stopped(path, &format!("could not start: {e}")))?;
        Ok((Writer { tx, thread: Some(thread), path: path.to_path_buf() }, ids))
    }

    /// Queues a sample (never blocks).
    pub fn write(&self, s: Sample) -> Result<(), RecordingError> {
        self.tx.send(Msg::Sample(s)).map_err(|_| stopped(&self.path, "stopped"))
    }

    /// Records a sequence gap on `topic`.
    pub fn gap(&self, at_ns: u64, topic: &str, first_missing_seq: u64, missing: u64) -> Result<(), RecordingError> {
        let json = format!("{{\"topic\":\"{topic}\",\"first_missing_seq\":{first_missing_seq},\"missing\":{missing}}}");
        self.tx.send(Msg::Gap { at_ns, json }).map_err(|_| stopped(&self.path, "stopped"))
    }

    /// Marks trial boundary `trial`: every sample of its trials (frames before `frame`, and the
    /// trial events up to the end of trial `trial`) was written before this call. Writes the
    /// marker ([`BOUNDARY_NAME`]), finishes the current chunk and flushes the file; returns once
    /// that is in the file, so a recorder killed after it loses nothing of those trials.
    pub fn boundary(&self, trial: u32, frame: u64) -> Result<(), RecordingError> {
        let (done, written) = crossbeam_channel::bounded(1);
        self.tx.send(Msg::Boundary { trial, frame, done }).map_err(|_| stopped(&self.path, "stopped"))?;
        match written.recv() {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(stopped(&self.path, &format!("cannot write boundary {trial}: {e}"))),
            Err(_) => Err(stopped(&self.path, "stopped")),
        }
    }

    /// Writes the summary record and the MCAP footer; waits for the thread.
    pub fn finish(mut self, summary: BTreeMap<String, String>) -> Result<WriterStats, RecordingError> {
        let _ = self.tx.send(Msg::Finish(summary));
        self.join()
    }

    fn join(&mut self) -> Result<WriterStats, RecordingError> {
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| stopped(&self.path, "panicked"))?,
            None => Ok(WriterStats::default()),
        }
    }
}
