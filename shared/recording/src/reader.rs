//! Reading a recording: every channel, message and the summary, from a complete file or from
//! whatever a truncated or damaged file still holds (with the reason it stopped).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::read::{LinearReader, Options};
use mcap::records::Record;

use crate::RecordingError;
use crate::decode::Schema;
use crate::{GAP_TOPIC, SUMMARY_NAME};

/// What a recording holds of one channel.
#[derive(Debug, Clone, Default)]
pub struct ChannelInfo {
    /// Service name.
    pub topic: String,
    /// Versioned type name (schema name).
    pub type_name: String,
    /// Parsed schema (sample channels).
    pub schema: Option<Schema>,
    /// Messages.
    pub count: u64,
    /// Message bytes.
    pub bytes: u64,
    /// First and last receive time.
    pub first_ns: u64,
    /// Last receive time.
    pub last_ns: u64,
    /// First and last header sequence number.
    pub first_seq: Option<u64>,
    /// Last header sequence number.
    pub last_seq: Option<u64>,
    /// Samples missing between recorded ones (sequence gaps).
    pub missing: u64,
}

impl ChannelInfo {
    /// Messages per second over the channel's span.
    pub fn rate_hz(&self) -> f64 {
        let span = self.last_ns.saturating_sub(self.first_ns) as f64 / 1e9;
        if self.count > 1 && span > 0.0 { (self.count - 1) as f64 / span } else { 0.0 }
    }
}

/// One message handed to a visitor.
pub struct Message<'a> {
    /// Its channel.
    pub channel: &'a ChannelInfo,
    /// Receive time.
    pub log_time: u64,
    /// Publish time.
    pub publish_time: u64,
    /// Header + payload bytes.
    pub data: &'a [u8],
}

/// An opened recording.
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    bytes: Vec<u8>,
    /// The summary the recorder wrote when it finished (`None`: the recording was cut short).
    pub summary: Option<BTreeMap<String, String>>,
    /// Why reading stopped before the end of the file, if it did (truncated or corrupt).
    pub damage: Option<String>,
}

fn seq_of(data: &[u8]) -> Option<u64> {
    data.get(8..16).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

impl Recording {
    /// Opens `path`: checks it is an MCAP file and reads its summary record.
    pub fn open(path: &Path) -> Result<Recording, RecordingError> {
        let bytes = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(RecordingError::NotMcap(path.to_path_buf()));
        }
        let mut summary = None;
        let mut damage = None;
        match LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into()) {
            Ok(reader) => {
                for r in reader {
                    match r {
                        Ok(Record::Metadata(m)) if m.name == SUMMARY_NAME => summary = Some(m.metadata),
                        Ok(_) => {}
                        Err(e) => {
                            damage = Some(format!("{e}"));
                            break;
                        }
                    }
                }
            }
            Err(e) => damage = Some(format!("{e}")),
        }
        Ok(Recording { path: path.to_path_buf(), bytes, summary, damage })
    }

    /// True if the recorder finished the file (summary written, nothing damaged).
    pub fn complete(&self) -> bool {
        self.summary.is_some() && self.damage.is_none()
    }

    /// Visits every readable message in file order; returns the channels with their
    /// statistics. Reading stops at the first damaged record (see [`Recording::damage`]).
    pub fn scan(&mut self, mut visit: impl FnMut(Message<'_>)) -> BTreeMap<u16, ChannelInfo> {
        let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
        let stream = match mcap::MessageStream::new_with_options(&self.bytes, Options::IgnoreEndMagic | Options::ValidateChunkCrcs) {
            Ok(s) => s,
            Err(e) => {
                self.damage.get_or_insert(format!("{e}"));
                return channels;
            }
        };
        for m in stream {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    self.damage.get_or_insert(format!("{e}"));
                    break;
                }
            };
            let info = channels.entry(m.channel.id).or_insert_with(|| ChannelInfo {
                topic: m.channel.topic.clone(),
                type_name: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                schema: m.channel.schema.as_ref().filter(|s| s.encoding == crate::SCHEMA_ENCODING).and_then(|s| Schema::parse(&s.data).ok()),
                first_ns: m.log_time,
                ..ChannelInfo::default()
            });
            info.count += 1;
            info.bytes += m.data.len() as u64;
            info.last_ns = m.log_time;
            if info.topic != GAP_TOPIC {
                if let Some(seq) = seq_of(&m.data) {
                    if let Some(last) = info.last_seq {
                        info.missing += seq.saturating_sub(last + 1);
                    }
                    info.first_seq.get_or_insert(seq);
                    info.last_seq = Some(seq);
                }
            }
            visit(Message { channel: info, log_time: m.log_time, publish_time: m.publish_time, data: &m.data });
        }
        channels
    }
}
