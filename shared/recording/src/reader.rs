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

/// Opcode of a chunk record.
const OP_CHUNK: u8 = 0x06;
/// Opcode of the footer record.
const OP_FOOTER: u8 = 0x02;
/// The largest chunk a reader will inflate (the recorder writes 1 MiB chunks).
const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Checks every record before the MCAP library sees the bytes: each record fits in the file,
/// each chunk's sizes fit its record and a sane bound, and each chunk inflates to the bytes its
/// CRC describes (the library trusts the lengths inside a chunk as it inflates it, so corrupt
/// compressed data could otherwise turn into a huge allocation). Returns the offset and the
/// reason of the first bad record.
fn check_framing(bytes: &[u8]) -> Result<(), (usize, String)> {
    let u64_at = |b: &[u8], at: usize| b.get(at..at + 8).map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")));
    let mut at = mcap::MAGIC.len();
    while at < bytes.len() {
        let (Some(&op), Some(len)) = (bytes.get(at), u64_at(bytes, at + 1)) else {
            return Err((at, "a record header is cut short".into()));
        };
        let body_start = at + 9;
        let left = (bytes.len() - body_start.min(bytes.len())) as u64;
        if len > left {
            return Err((at, format!("record 0x{op:02x} at byte {at} claims {len} bytes, {left} remain")));
        }
        let body = &bytes[body_start..body_start + len as usize];
        if op == OP_CHUNK {
            // start time, end time, uncompressed size, uncompressed CRC, compression, records.
            let uncompressed = u64_at(body, 16).unwrap_or(u64::MAX);
            let name_len = body.get(28..32).map_or(u64::MAX, |s| u32::from_le_bytes(s.try_into().expect("4 bytes")) as u64);
            let records_len = 32usize.checked_add(name_len as usize).and_then(|o| u64_at(body, o)).unwrap_or(u64::MAX);
            if uncompressed > MAX_CHUNK_BYTES || records_len > len || (name_len == 0 && records_len != uncompressed) {
                return Err((at, format!("chunk at byte {at} has impossible sizes (uncompressed {uncompressed}, stored {records_len}, record {len})")));
            }
            let crc = body.get(24..28).map_or(0, |s| u32::from_le_bytes(s.try_into().expect("4 bytes")));
            let name_end = 32 + name_len as usize;
            let (Some(name), Some(stored)) = (body.get(32..name_end), body.get(name_end + 8..).and_then(|r| r.get(..records_len as usize))) else {
                return Err((at, format!("chunk at byte {at}: its records do not fit the record")));
            };
            check_chunk(name, stored, uncompressed as usize, crc).map_err(|why| (at, format!("chunk at byte {at}: {why}")))?;
        }
        if op == OP_FOOTER {
            return Ok(());
        }
        at = body_start + len as usize;
    }
    Ok(())
}

/// Inflates one chunk's records (bounded by its declared size) and checks its CRC. A CRC of 0
/// means "not computed" (MCAP); compressions this build cannot inflate are left to the library.
fn check_chunk(compression: &[u8], stored: &[u8], uncompressed: usize, crc: u32) -> Result<(), String> {
    if crc == 0 {
        return Ok(());
    }
    let inflated;
    let data = match compression {
        b"" => stored,
        b"zstd" => {
            inflated = zstd::bulk::decompress(stored, uncompressed).map_err(|e| format!("cannot inflate: {e}"))?;
            &inflated[..]
        }
        _ => return Ok(()),
    };
    if data.len() != uncompressed {
        return Err(format!("inflates to {} bytes, not {uncompressed}", data.len()));
    }
    let got = crc32fast::hash(data);
    if got != crc { Err(format!("CRC {got:08x}, the chunk says {crc:08x}")) } else { Ok(()) }
}

fn seq_of(data: &[u8]) -> Option<u64> {
    data.get(8..16).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

impl Recording {
    /// Opens `path`: checks it is an MCAP file and reads its summary record.
    pub fn open(path: &Path) -> Result<Recording, RecordingError> {
        let mut bytes = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(RecordingError::NotMcap(path.to_path_buf()));
        }
        let mut summary = None;
        let mut damage = None;
        // Only the well-framed records before the first damaged one are handed on.
        if let Err((at, why)) = check_framing(&bytes) {
            bytes.truncate(at);
            damage = Some(why);
        }
        match LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic | Options::ValidateChunkCrcs) {
            Ok(reader) => {
                for r in reader {
                    match r {
                        Ok(Record::Metadata(m)) if m.name == SUMMARY_NAME => summary = Some(m.metadata),
                        Ok(_) => {}
                        Err(e) => {
                            damage.get_or_insert(format!("{e}"));
                            break;
                        }
                    }
                }
            }
            Err(e) => {
                damage.get_or_insert(format!("{e}"));
            }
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
