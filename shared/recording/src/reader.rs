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
    /// Message encoding in the file (`rivals-raw` for the recorder's sample channels,
    /// `rivals-delta` for its camera frames; messages are handed out decoded).
    pub encoding: String,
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
    /// True for a channel of the recorder's own conventions (header + payload samples); other
    /// channels (another tool's, a Foxglove export's) are listed but not checked for gaps.
    pub fn is_rivals(&self) -> bool {
        self.encoding == crate::MESSAGE_ENCODING || self.encoding == crate::DELTA_ENCODING
    }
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

/// An opened recording: one file, or a run's chain of segments read as one.
pub struct Recording {
    /// The file opened (the first segment).
    pub path: PathBuf,
    /// Its files, in order: the first, then each segment a restarted run recorded
    /// (`<stem>.after-trial-<k>.mcap`).
    pub segments: Vec<Segment>,
    /// The summary the recorder wrote when it finished the last segment (`None`: it was cut
    /// short).
    pub summary: Option<BTreeMap<String, String>>,
    /// Why the recording is not whole, if it is not: a damaged or cut-short last segment, or an
    /// earlier segment that does not hold every sample up to where the next one starts.
    pub damage: Option<String>,
}

/// One file of a recording.
pub struct Segment {
    /// The file.
    pub path: PathBuf,
    bytes: Vec<u8>,
    /// The recorder's summary in this file.
    pub summary: Option<BTreeMap<String, String>>,
    /// Why reading this file stopped before its end, if it did.
    pub damage: Option<String>,
    /// True if the file ends with an MCAP footer (its writer finished it); a file that stops
    /// between records was cut short.
    pub ended: bool,
    /// The trial boundaries the recorder marked as durable: trial -> first frame after it.
    pub boundaries: BTreeMap<u32, u64>,
    /// The MCAP profile of the file (`rivals` for the recorder's files).
    pub profile: Option<String>,
    /// Wall clock minus monotonic clock when the recorder started, ns (`rivals.clock`).
    pub clock_offset_ns: Option<i64>,
    /// The trial the run was restarted after when this segment began (`None`: the first).
    pub after_trial: Option<u32>,
    /// What a joined reading keeps of this segment: the samples of trials up to and including
    /// `.0` (frames before `.1`); the next segment repeats the rest. `None`: all of it.
    pub keep_until: Option<(u32, u64)>,
    /// How this segment joins the next one, for reports.
    pub join: Option<String>,
}

/// Bytes of the sample header every recorded message starts with.
const HEADER: usize = core::mem::size_of::<rivals_contract::Header>();

/// Opcode of a chunk record.
const OP_CHUNK: u8 = 0x06;
/// Opcode of the footer record.
const OP_FOOTER: u8 = 0x02;
/// The largest chunk a reader will inflate (the recorder writes 1 MiB chunks).
const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Checks every record before the MCAP library sees the bytes: each record fits in the file,
/// each chunk's sizes fit its record and a sane bound, and each chunk inflates to the bytes its
/// CRC describes (the library trusts the lengths inside a chunk as it inflates it, so corrupt
/// compressed data could otherwise turn into a huge allocation). Returns whether the records
/// end with a footer (a file that stops between records was cut short), or the offset and the
/// reason of the first bad record.
fn check_framing(bytes: &[u8]) -> Result<bool, (usize, String)> {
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
            return Ok(true);
        }
        at = body_start + len as usize;
    }
    Ok(false)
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
        b"lz4" => {
            // One byte more than declared is read, so a chunk that inflates to more is told.
            let mut out = Vec::with_capacity(uncompressed.min(MAX_CHUNK_BYTES as usize));
            let decoder = lz4::Decoder::new(stored).map_err(|e| format!("cannot inflate: {e}"))?;
            std::io::Read::read_to_end(&mut std::io::Read::take(decoder, uncompressed as u64 + 1), &mut out).map_err(|e| format!("cannot inflate: {e}"))?;
            inflated = out;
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

/// The trial a later segment's name says the run restarted after (`<stem>.after-trial-<k>.mcap`).
fn segment_trial(name: &str, stem: &str) -> Option<u32> {
    name.strip_prefix(stem)?.strip_prefix(crate::SEGMENT_INFIX)?.strip_suffix(".mcap")?.parse().ok()
}

/// The later segments next to `path` (`<stem>.after-trial-<k>.mcap`), by trial.
fn later_segments(path: &Path) -> Vec<(u32, PathBuf)> {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name().and_then(|n| n.to_str())) else { return Vec::new() };
    let Some(stem) = name.strip_suffix(".mcap").filter(|s| !s.contains(crate::SEGMENT_INFIX)) else { return Vec::new() };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let mut found: Vec<(u32, PathBuf)> = std::fs::read_dir(dir).map(|d| d.flatten().filter_map(|e| Some((segment_trial(e.file_name().to_str()?, stem)?, e.path()))).collect()).unwrap_or_default();
    found.sort();
    found
}

/// The first frame of any sample in `segment` (the frame a restarted run resumed on).
fn first_frame(segment: &Segment) -> Option<u64> {
    let stream = mcap::MessageStream::new_with_options(&segment.bytes, Options::IgnoreEndMagic | Options::ValidateChunkCrcs).ok()?;
    stream.flatten().filter(|m| m.channel.topic != GAP_TOPIC).filter_map(|m| m.data.get(..8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))).min()
}

/// True if a message of an earlier segment belongs to the trials it keeps (`keep`): a trial
/// event of those trials (not the run's end, which a stopped simulator announces), or any other
/// sample of a frame before the boundary. Gap reports are kept.
fn kept(topic: &str, data: &[u8], (trial, frame): (u32, u64)) -> bool {
    if topic == GAP_TOPIC {
        return true;
    }
    if topic == rivals_contract::topics::TRIAL_EVENTS.name {
        return match data.get(HEADER..).filter(|p| p.len() == core::mem::size_of::<rivals_contract::TrialEvent>()) {
            Some(p) => {
                let e: rivals_contract::TrialEvent = bytemuck::pod_read_unaligned(p);
                e.trial <= trial && !rivals_contract::Sample::ends_run(&e)
            }
            None => false,
        };
    }
    data.get(..8).is_some_and(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) < frame)
}

impl Segment {
    /// Reads one file: checks it is an MCAP file, reads its summary and boundary markers.
    fn open(path: &Path, after_trial: Option<u32>) -> Result<Segment, RecordingError> {
        let mut bytes = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(RecordingError::NotMcap(path.to_path_buf()));
        }
        let mut summary = None;
        let mut damage = None;
        let mut boundaries = BTreeMap::new();
        let mut profile = None;
        let mut clock_offset_ns = None;
        // Only the well-framed records before the first damaged one are handed on.
        let ended = match check_framing(&bytes) {
            Ok(ended) => ended,
            Err((at, why)) => {
                bytes.truncate(at);
                damage = Some(why);
                false
            }
        };
        match LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic | Options::ValidateChunkCrcs) {
            Ok(reader) => {
                for r in reader {
                    match r {
                        Ok(Record::Header(h)) => profile = Some(h.profile),
                        Ok(Record::Metadata(m)) if m.name == SUMMARY_NAME => summary = Some(m.metadata),
                        Ok(Record::Metadata(m)) if m.name == crate::CLOCK_NAME => {
                            let get = |k: &str| m.metadata.get(k).and_then(|v| v.parse::<i128>().ok());
                            clock_offset_ns = get("realtime_ns").zip(get("monotonic_ns")).and_then(|(r, m)| i64::try_from(r - m).ok());
                        }
                        Ok(Record::Metadata(m)) if m.name == crate::BOUNDARY_NAME => {
                            if let (Some(Ok(t)), Some(Ok(f))) = (m.metadata.get("trial").map(|v| v.parse::<u32>()), m.metadata.get("frame").map(|v| v.parse::<u64>())) {
                                boundaries.insert(t, f);
                            }
                        }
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
        Ok(Segment { path: path.to_path_buf(), bytes, summary, damage, ended, boundaries, profile, clock_offset_ns, after_trial, keep_until: None, join: None })
    }
}

impl Recording {
    /// Opens `path`: checks it is an MCAP file and reads its summary record. If later segments
    /// of it lie next to it (`<stem>.after-trial-<k>.mcap`, written when a run restarted from
    /// trial boundary `k`), the chain reads as one recording: of each earlier segment only the
    /// trials before the next segment's restart are kept. An earlier segment cut short (its
    /// recorder was killed) is whole if it marked that boundary as durable; if it did not, the
    /// recording is reported as damaged.
    pub fn open(path: &Path) -> Result<Recording, RecordingError> {
        let mut segments = vec![Segment::open(path, None)?];
        for (k, p) in later_segments(path) {
            segments.push(Segment::open(&p, Some(k))?);
        }
        let mut damage = None;
        for i in 0..segments.len() - 1 {
            let k = segments[i + 1].after_trial.expect("a later segment has its trial");
            let next_name = segments[i + 1].path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
            let seg = &segments[i];
            let (keep, join) = match seg.boundaries.get(&k) {
                Some(&frame) => (Some((k, frame)), format!("holds every sample up to its trial-{k} boundary (frame {frame}); {next_name} goes on from there")),
                None => {
                    let frame = first_frame(&segments[i + 1]);
                    let why = format!("{}: no durable trial-{k} boundary, where {next_name} starts", seg.path.display());
                    if seg.damage.is_some() || frame.is_none() {
                        damage.get_or_insert(format!("{why}; {}", seg.damage.clone().unwrap_or_else(|| "the next segment is empty".into())));
                    }
                    (frame.map(|f| (k, f)), format!("has no trial-{k} boundary marker: joined at the first frame of {next_name}"))
                }
            };
            segments[i].keep_until = keep;
            segments[i].join = Some(join);
        }
        let last = segments.last().expect("at least one segment");
        if let Some(d) = &last.damage {
            damage = Some(if segments.len() > 1 { format!("{}: {d}", last.path.display()) } else { d.clone() });
        }
        let summary = last.summary.clone();
        Ok(Recording { path: path.to_path_buf(), segments, summary, damage })
    }

    /// True if the recorder finished the file (summary written, nothing damaged, the footer
    /// written). A file of another tool (no `rivals` profile) has no recorder summary: whole if
    /// undamaged and ended with its footer.
    pub fn complete(&self) -> bool {
        self.damage.is_none() && self.ended() && (self.summary.is_some() || !self.is_rivals())
    }

    /// True if the last segment ends with an MCAP footer (its writer finished it).
    pub fn ended(&self) -> bool {
        self.segments.last().is_some_and(|s| s.ended)
    }

    /// True if the recorder of this project wrote it (MCAP profile `rivals`).
    pub fn is_rivals(&self) -> bool {
        self.segments.first().and_then(|s| s.profile.as_deref()) == Some("rivals")
    }

    /// Wall clock minus monotonic clock of the recording, ns: add it to a log time for the
    /// wall-clock time (`None` for recordings made before the offset was recorded).
    pub fn clock_offset_ns(&self) -> Option<i64> {
        self.segments.first().and_then(|s| s.clock_offset_ns)
    }

    /// Visits every readable message in order (segment by segment; in each, in file order, and
    /// of an earlier segment only what it keeps); returns the channels with their statistics.
    /// Reading a segment stops at its first damaged record (see [`Recording::damage`]).
    pub fn scan(&mut self, mut visit: impl FnMut(Message<'_>)) -> BTreeMap<u16, ChannelInfo> {
        let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
        let last = self.segments.len() - 1;
        for (i, seg) in self.segments.iter().enumerate() {
            // Channels are merged by topic: a segment's own ids map onto the first segment's.
            let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
            for c in channels.values_mut() {
                c.last_seq = None;
            }
            // Delta-coded channels of this file: the previous payload of each, decoded.
            let mut bases: BTreeMap<u16, Vec<u8>> = BTreeMap::new();
            let mut decoded = Vec::new();
            let stream = match mcap::MessageStream::new_with_options(&seg.bytes, Options::IgnoreEndMagic | Options::ValidateChunkCrcs) {
                Ok(s) => s,
                Err(e) => {
                    if i == last {
                        self.damage.get_or_insert(format!("{e}"));
                    }
                    continue;
                }
            };
            for m in stream {
                let m = match m {
                    Ok(m) => m,
                    Err(e) => {
                        if i == last || seg.keep_until.is_none() {
                            self.damage.get_or_insert(format!("{e}"));
                        }
                        break;
                    }
                };
                // Decoded before the segment's cut: a later message is coded against this one.
                let data: &[u8] = if m.channel.message_encoding == crate::DELTA_ENCODING {
                    let base = bases.entry(m.channel.id).or_default();
                    let Some(coded) = m.data.get(HEADER..) else {
                        self.damage.get_or_insert(format!("{}: a message shorter than its header", m.channel.topic));
                        break;
                    };
                    if let Err(e) = crate::delta::decode(base, coded) {
                        self.damage.get_or_insert(format!("{}: {e}", m.channel.topic));
                        break;
                    }
                    decoded.clear();
                    decoded.extend_from_slice(&m.data[..HEADER]);
                    decoded.extend_from_slice(base);
                    &decoded
                } else {
                    &m.data
                };
                if seg.keep_until.is_some_and(|keep| !kept(&m.channel.topic, data, keep)) {
                    continue;
                }
                let id = *ids.entry(m.channel.id).or_insert_with(|| match channels.iter().find(|(_, c)| c.topic == m.channel.topic) {
                    Some((id, _)) => *id,
                    None if !channels.contains_key(&m.channel.id) => m.channel.id,
                    None => channels.keys().max().map_or(0, |k| k.saturating_add(1)),
                });
                let info = channels.entry(id).or_insert_with(|| ChannelInfo {
                    topic: m.channel.topic.clone(),
                    type_name: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    schema: m.channel.schema.as_ref().filter(|s| s.encoding == crate::SCHEMA_ENCODING).and_then(|s| Schema::parse(&s.data).ok()),
                    encoding: m.channel.message_encoding.clone(),
                    first_ns: m.log_time,
                    ..ChannelInfo::default()
                });
                info.count += 1;
                info.bytes += data.len() as u64;
                info.last_ns = m.log_time;
                if info.is_rivals()
                    && let Some(seq) = seq_of(data)
                {
                    if let Some(last) = info.last_seq {
                        info.missing += seq.saturating_sub(last + 1);
                    }
                    info.first_seq.get_or_insert(seq);
                    info.last_seq = Some(seq);
                }
                visit(Message { channel: info, log_time: m.log_time, publish_time: m.publish_time, data });
            }
        }
        channels
    }
}

#[cfg(test)]
mod tests {
    use super::check_chunk;

    fn lz4(data: &[u8]) -> Vec<u8> {
        let mut e = lz4::EncoderBuilder::new().level(1).build(Vec::new()).unwrap();
        std::io::Write::write_all(&mut e, data).unwrap();
        let (out, done) = e.finish();
        done.unwrap();
        out
    }

    #[test]
    fn an_lz4_chunk_is_inflated_and_its_crc_checked() {
        let data: Vec<u8> = (0..5000u32).map(|i| (i % 251) as u8).collect();
        let (stored, crc) = (lz4(&data), crc32fast::hash(&data));
        assert_eq!(check_chunk(b"lz4", &stored, data.len(), crc), Ok(()));
        assert!(check_chunk(b"lz4", &stored, data.len(), crc ^ 1).unwrap_err().contains("CRC"));
        // Declared smaller or larger than it inflates to.
        assert!(check_chunk(b"lz4", &stored, data.len() - 1, crc).unwrap_err().contains("inflates to"));
        assert!(check_chunk(b"lz4", &stored, data.len() + 1, crc).unwrap_err().contains("inflates to"));
        // Damaged compressed bytes: refused, never a panic.
        let mut bad = stored.clone();
        let mid = bad.len() / 2;
        bad[mid] ^= 0xff;
        bad.truncate(bad.len() - 3);
        assert!(check_chunk(b"lz4", &bad, data.len(), crc).is_err());
    }
}
