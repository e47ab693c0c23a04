//! An MCAP file written record by record, as the format's specification lays it out
//! (<https://mcap.dev/spec>): the header, schemas, channels and metadata, chunks of messages
//! each followed by its message indexes, the data end, and a summary (schemas and channels
//! repeated, statistics, chunk and metadata indexes, summary offsets) behind a footer.
//!
//! The recorder's writer thread writes through this rather than the `mcap` crate's writer: the
//! receive path encodes each sample as a whole Message record into its batch
//! ([`begin_message`], [`end_message`]), and a chunk is those records' bytes as they are. The
//! crate's writer encodes a message in seven small writes through two CRC layers, which cost
//! the recorder of a lockstep run about 0.4 us a message, as much as all the rest of its work
//! (the main job makes 5 such samples a frame). The files are read with the crate
//! ([`crate::Recording`]) and with the Python `mcap` package in the tests.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Write};

use mcap::records::op;

/// The bytes of a Message record before its data: opcode, record length, channel id,
/// sequence, log time and publish time.
pub const MESSAGE_PREFIX: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// Appends the start of a Message record to `out` (its length is filled in by
/// [`end_message`] once the data is appended after it); returns where the record starts.
pub fn begin_message(out: &mut Vec<u8>, channel: u16, sequence: u32, log_time: u64, publish_time: u64) -> usize {
    let start = out.len();
    out.push(op::MESSAGE);
    out.extend_from_slice(&0u64.to_le_bytes());
    out.extend_from_slice(&channel.to_le_bytes());
    out.extend_from_slice(&sequence.to_le_bytes());
    out.extend_from_slice(&log_time.to_le_bytes());
    out.extend_from_slice(&publish_time.to_le_bytes());
    start
}

/// Completes the Message record begun at `start`: everything after its prefix is its data.
pub fn end_message(out: &mut [u8], start: usize) {
    let length = (out.len() - start - 9) as u64;
    out[start + 1..start + 9].copy_from_slice(&length.to_le_bytes());
}

/// How a chunk's records are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Stored as they are.
    None,
    /// An LZ4 frame (no block checksums: the chunk's CRC covers the records).
    Lz4,
    /// A zstd frame at level 1.
    Zstd,
}

impl ChunkCompression {
    /// The chunk record's compression field.
    fn name(self) -> &'static str {
        match self {
            ChunkCompression::None => "",
            ChunkCompression::Lz4 => "lz4",
            ChunkCompression::Zstd => "zstd",
        }
    }
}

/// A little-endian record body being built.
#[derive(Default)]
struct Body(Vec<u8>);

impl Body {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    /// A length-prefixed (u32) byte string.
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }
    /// A map of strings, prefixed by its length in bytes.
    fn string_map(&mut self, map: &BTreeMap<String, String>) -> &mut Self {
        let len: usize = map.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
        self.u32(len as u32);
        for (k, v) in map {
            self.str(k).str(v);
        }
        self
    }
    /// The whole record: opcode, length, body.
    fn record(&self, opcode: u8) -> Vec<u8> {
        let mut r = Vec::with_capacity(9 + self.0.len());
        r.push(opcode);
        r.extend_from_slice(&(self.0.len() as u64).to_le_bytes());
        r.extend_from_slice(&self.0);
        r
    }
}

/// The chunk being filled: Message records and, per channel, each message's log time and
/// offset in the records.
#[derive(Default)]
struct Chunk {
    records: Vec<u8>,
    times: Option<(u64, u64)>,
    /// By channel id: (log time, offset) of each of its messages in this chunk.
    index: Vec<Vec<(u64, u64)>>,
}

/// An MCAP file being written.
pub struct McapFile {
    out: BufWriter<File>,
    /// Bytes written so far: the next record's offset.
    at: u64,
    /// CRC of every byte written before the data end record.
    data_crc: crc32fast::Hasher,
    compression: ChunkCompression,
    chunk_size: usize,
    chunk: Chunk,
    /// Compressed chunk records (reused).
    packed: Vec<u8>,
    schemas: Vec<Vec<u8>>,
    channels: Vec<Vec<u8>>,
    chunk_indexes: Vec<Vec<u8>>,
    metadata_indexes: Vec<Vec<u8>>,
    /// Messages per channel id.
    counts: Vec<u64>,
    times: Option<(u64, u64)>,
    chunks: u32,
}

impl McapFile {
    /// Starts a file on `out`: the magic and the header record. Chunks are finished once their
    /// records pass `chunk_size` bytes.
    pub fn create(out: File, profile: &str, library: &str, compression: ChunkCompression, chunk_size: usize) -> io::Result<McapFile> {
        let mut f = McapFile {
            out: BufWriter::with_capacity(1 << 16, out),
            at: 0,
            data_crc: crc32fast::Hasher::new(),
            compression,
            chunk_size,
            chunk: Chunk::default(),
            packed: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            counts: Vec::new(),
            times: None,
            chunks: 0,
        };
        f.put(mcap::MAGIC)?;
        f.put(&Body::default().str(profile).str(library).record(op::HEADER))?;
        Ok(f)
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.at += bytes.len() as u64;
        Ok(())
    }

    /// Adds a schema, or finds the same one added before; returns its id (from 1: 0 means "no
    /// schema").
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let body = |id: u16| Body::default().u16(id).str(name).str(encoding).bytes(data).record(op::SCHEMA);
        // A schema record is its id (2 bytes after the opcode and length), then the rest.
        if let Some(i) = self.schemas.iter().position(|r| r[11..] == body(0)[11..]) {
            return Ok(i as u16 + 1);
        }
        let id = self.schemas.len() as u16 + 1;
        let record = body(id);
        self.put(&record)?;
        self.schemas.push(record);
        Ok(id)
    }

    /// Adds a channel on schema `schema_id`; returns its id (from 0).
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, message_encoding: &str, metadata: &BTreeMap<String, String>) -> io::Result<u16> {
        let id = self.channels.len() as u16;
        let record = Body::default().u16(id).u16(schema_id).str(topic).str(message_encoding).string_map(metadata).record(op::CHANNEL);
        self.put(&record)?;
        self.channels.push(record);
        self.counts.push(0);
        self.chunk.index.push(Vec::new());
        Ok(id)
    }

    /// Adds a whole Message record (as [`begin_message`] and [`end_message`] make it) on
    /// `channel` at `log_time` to the current chunk.
    pub fn message(&mut self, channel: u16, log_time: u64, record: &[u8]) -> io::Result<()> {
        let ch = usize::from(channel);
        if ch >= self.channels.len() {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("message on unknown channel {channel}")));
        }
        if self.chunk.records.len() > self.chunk_size {
            self.finish_chunk()?;
        }
        self.chunk.index[ch].push((log_time, self.chunk.records.len() as u64));
        self.chunk.records.extend_from_slice(record);
        self.chunk.times = Some(self.chunk.times.map_or((log_time, log_time), |(a, b)| (a.min(log_time), b.max(log_time))));
        self.counts[ch] += 1;
        Ok(())
    }

    /// Writes the current chunk (if it holds anything) and its message indexes.
    fn finish_chunk(&mut self) -> io::Result<()> {
        let Some((start, end)) = self.chunk.times else { return Ok(()) };
        let records = std::mem::take(&mut self.chunk.records);
        let crc = crc32fast::hash(&records);
        match self.compression {
            ChunkCompression::None => {}
            ChunkCompression::Lz4 => {
                self.packed.clear();
                let mut enc = lz4::EncoderBuilder::new().level(1).block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum).build(std::mem::take(&mut self.packed))?;
                enc.write_all(&records)?;
                let (packed, done) = enc.finish();
                done?;
                self.packed = packed;
            }
            ChunkCompression::Zstd => self.packed = zstd::bulk::compress(&records, 1)?,
        }
        let stored: &[u8] = if self.compression == ChunkCompression::None { &records } else { &self.packed };
        let stored_len = stored.len() as u64;
        let name = self.compression.name();
        let chunk_start = self.at;
        let mut head = Body::default();
        head.u64(start).u64(end).u64(records.len() as u64).u32(crc).str(name).u64(stored_len);
        let chunk_length = 9 + head.0.len() as u64 + stored_len;
        let mut prefix = Body::default().record(op::CHUNK);
        prefix[1..9].copy_from_slice(&(chunk_length - 9).to_le_bytes());
        prefix.extend_from_slice(&head.0);
        // Written in two parts, so the records are not copied again.
        self.out.write_all(&prefix)?;
        self.data_crc.update(&prefix);
        self.out.write_all(stored)?;
        self.data_crc.update(stored);
        self.at += chunk_length;
        // Message indexes, one per channel with messages in the chunk, in channel order.
        let index_start = self.at;
        let mut offsets = Vec::new();
        for (ch, entries) in self.chunk.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let mut b = Body::default();
            b.u16(ch as u16).u32((entries.len() * 16) as u32);
            for &(t, o) in entries.iter() {
                b.u64(t).u64(o);
            }
            entries.clear();
            offsets.push((ch as u16, self.at));
            let record = b.record(op::MESSAGE_INDEX);
            self.out.write_all(&record)?;
            self.data_crc.update(&record);
            self.at += record.len() as u64;
        }
        let mut ci = Body::default();
        ci.u64(start).u64(end).u64(chunk_start).u64(chunk_length).u32((offsets.len() * 10) as u32);
        for (ch, o) in offsets {
            ci.u16(ch).u64(o);
        }
        ci.u64(self.at - index_start).str(name).u64(stored_len).u64(records.len() as u64);
        self.chunk_indexes.push(ci.record(op::CHUNK_INDEX));
        self.times = Some(self.times.map_or((start, end), |(a, b)| (a.min(start), b.max(end))));
        self.chunks += 1;
        self.chunk.times = None;
        // The buffer is reused for the next chunk.
        self.chunk.records = records;
        self.chunk.records.clear();
        Ok(())
    }

    /// Writes a metadata record (after finishing the current chunk: metadata is not chunked).
    pub fn metadata(&mut self, name: &str, metadata: &BTreeMap<String, String>) -> io::Result<()> {
        self.finish_chunk()?;
        let record = Body::default().str(name).string_map(metadata).record(op::METADATA);
        let offset = self.at;
        self.put(&record)?;
        self.metadata_indexes.push(Body::default().u64(offset).u64(record.len() as u64).str(name).record(op::METADATA_INDEX));
        Ok(())
    }

    /// Finishes the current chunk and flushes what was written to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.finish_chunk()?;
        self.out.flush()
    }

    /// Finishes the file: the last chunk, the data end, the summary and the footer.
    pub fn finish(mut self) -> io::Result<()> {
        self.finish_chunk()?;
        let data_crc = std::mem::take(&mut self.data_crc).finalize();
        self.put(&Body::default().u32(data_crc).record(op::DATA_END))?;
        let summary_start = self.at;
        let mut summary = crc32fast::Hasher::new();
        let (start, end) = self.times.unwrap_or((0, 0));
        let mut counts = Body::default();
        let used: Vec<(u16, u64)> = self.counts.iter().enumerate().filter(|(_, n)| **n > 0).map(|(ch, n)| (ch as u16, *n)).collect();
        counts.u32((used.len() * 10) as u32);
        for (ch, n) in &used {
            counts.u16(*ch).u64(*n);
        }
        let mut stats = Body::default();
        stats.u64(self.counts.iter().sum()).u16(self.schemas.len() as u16).u32(self.channels.len() as u32).u32(0).u32(self.metadata_indexes.len() as u32).u32(self.chunks).u64(start).u64(end);
        stats.0.extend_from_slice(&counts.0);
        let statistics = vec![stats.record(op::STATISTICS)];
        let groups: [(u8, &[Vec<u8>]); 5] =
            [(op::SCHEMA, &self.schemas), (op::CHANNEL, &self.channels), (op::STATISTICS, &statistics), (op::CHUNK_INDEX, &self.chunk_indexes), (op::METADATA_INDEX, &self.metadata_indexes)];
        let mut offsets = Vec::new();
        let mut at = self.at;
        for (opcode, records) in groups {
            if records.is_empty() {
                continue;
            }
            let group_start = at;
            for r in records {
                self.out.write_all(r)?;
                summary.update(r);
                at += r.len() as u64;
            }
            offsets.push(Body::default().u8(opcode).u64(group_start).u64(at - group_start).record(op::SUMMARY_OFFSET));
        }
        let summary_offset_start = at;
        for r in &offsets {
            self.out.write_all(r)?;
            summary.update(r);
        }
        let mut footer = Body::default().u64(summary_start).u64(summary_offset_start).record(op::FOOTER);
        // The record's length counts the CRC that follows (which covers the footer up to it).
        footer[1..9].copy_from_slice(&20u64.to_le_bytes());
        summary.update(&footer);
        footer.extend_from_slice(&summary.finalize().to_le_bytes());
        self.out.write_all(&footer)?;
        self.out.write_all(mcap::MAGIC)?;
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(channel: u16, seq: u32, time: u64, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let start = begin_message(&mut out, channel, seq, time, time + 1);
        out.extend_from_slice(data);
        end_message(&mut out, start);
        out
    }

    /// A file of `n` messages on two channels around a metadata record, in small chunks.
    fn write(path: &std::path::Path, compression: ChunkCompression, n: u32, finish: bool) -> Vec<(u16, u32, u64, Vec<u8>)> {
        let mut f = McapFile::create(File::create(path).unwrap(), "rivals", "test", compression, 4096).unwrap();
        let s = f.add_schema("rivals/A", "jsonschema", b"{}").unwrap();
        assert_eq!(f.add_schema("rivals/A", "jsonschema", b"{}").unwrap(), s, "the same schema twice is one");
        assert_ne!(f.add_schema("rivals/A", "jsonschema", b"{ }").unwrap(), s);
        let meta = BTreeMap::from([("k".to_string(), "v".to_string())]);
        let a = f.add_channel(s, "a", "raw", &meta).unwrap();
        let b = f.add_channel(s, "b", "raw", &BTreeMap::new()).unwrap();
        let mut sent = Vec::new();
        for i in 0..n {
            let ch = if i % 3 == 0 { b } else { a };
            let data: Vec<u8> = (0..(i % 200)).map(|k| (k * 7 + i) as u8).collect();
            f.message(ch, u64::from(i) * 10, &message(ch, i, u64::from(i) * 10, &data)).unwrap();
            sent.push((ch, i, u64::from(i) * 10, data));
            if i == n / 2 {
                f.metadata("mark", &meta).unwrap();
            }
        }
        if finish {
            f.finish().unwrap()
        } else {
            f.flush().unwrap()
        }
        sent
    }

    #[test]
    fn the_crate_reads_every_message_and_the_summary_of_a_file_written_here() {
        for compression in [ChunkCompression::None, ChunkCompression::Lz4, ChunkCompression::Zstd] {
            let dir = std::env::temp_dir().join(format!("rivals-mcap-file-{}-{compression:?}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("t.mcap");
            let sent = write(&path, compression, 1000, true);
            let bytes = std::fs::read(&path).unwrap();
            let got: Vec<_> = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::ValidateChunkCrcs.into())
                .unwrap()
                .map(|m| {
                    let m = m.unwrap();
                    (m.channel.id, m.sequence, m.log_time, m.data.to_vec())
                })
                .collect();
            assert_eq!(got, sent, "{compression:?}");
            let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
            let stats = summary.stats.clone().unwrap();
            assert_eq!(stats.message_count, 1000);
            assert_eq!(stats.channel_message_counts, BTreeMap::from([(0, 666), (1, 334)]));
            assert_eq!((stats.message_start_time, stats.message_end_time), (0, 9990));
            assert!(summary.chunk_indexes.len() > 2, "{compression:?}: {} chunks", summary.chunk_indexes.len());
            assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
            assert_eq!(summary.channels[&0].metadata["k"], "v");
            assert_eq!(summary.metadata_indexes.len(), 1);
            assert_eq!((summary.schemas.len(), stats.schema_count), (2, 2));
            // The indexes point at the chunks and their messages.
            let mut indexed = 0;
            for ci in &summary.chunk_indexes {
                for entries in summary.read_message_indexes(&bytes, ci).unwrap().values() {
                    for e in entries {
                        let m = summary.seek_message(&bytes, ci, e).unwrap();
                        assert_eq!(m.log_time, e.log_time);
                        indexed += 1;
                    }
                }
                let messages = summary.stream_chunk(&bytes, ci).unwrap().count();
                assert!(messages > 0);
            }
            assert_eq!(indexed, 1000);
            // The summary's CRC and the data section's CRC are right.
            let footer_at = bytes.len() - 8 - 29;
            let summary_start = u64::from_le_bytes(bytes[footer_at + 9..footer_at + 17].try_into().unwrap()) as usize;
            let crc = u32::from_le_bytes(bytes[footer_at + 25..footer_at + 29].try_into().unwrap());
            assert_eq!(crc32fast::hash(&bytes[summary_start..footer_at + 25]), crc);
            let data_end = summary_start - 13;
            assert_eq!(bytes[data_end], op::DATA_END);
            assert_eq!(crc32fast::hash(&bytes[..data_end]), u32::from_le_bytes(bytes[data_end + 9..data_end + 13].try_into().unwrap()));
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    #[test]
    fn a_file_flushed_but_not_finished_reads_up_to_its_last_chunk() {
        let dir = std::env::temp_dir().join(format!("rivals-mcap-file-open-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let sent = write(&path, ChunkCompression::None, 300, false);
        let bytes = std::fs::read(&path).unwrap();
        let got = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into()).unwrap().filter_map(Result::ok).count();
        assert_eq!(got, sent.len());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_message_on_an_unknown_channel_is_refused() {
        let dir = std::env::temp_dir().join(format!("rivals-mcap-file-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut f = McapFile::create(File::create(dir.join("t.mcap")).unwrap(), "rivals", "test", ChunkCompression::None, 4096).unwrap();
        let err = f.message(3, 0, &message(3, 0, 0, b"x")).unwrap_err();
        assert!(err.to_string().contains("unknown channel 3"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
