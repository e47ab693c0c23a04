//! `rivals log export FILE --format foxglove --out OUT.mcap`: the recording re-encoded for
//! Foxglove: telemetry as JSON messages with JSON Schemas (plottable fields), camera frames
//! as `foxglove.RawImage` (rgb8), on the same topics, with log times dated by the recording's
//! clock offset (wall-clock epoch nanoseconds).

use anyhow::Context as _;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use rivals_recording::Recording;
use rivals_recording::foxglove::{channel_schema, message_json};

/// Writes the Foxglove recording; returns the number of messages.
pub fn export(file: &Path, out: &Path) -> anyhow::Result<u64> {
    let mut rec = Recording::open(file)?;
    // Foxglove shows wall-clock dates: log times are monotonic, the recording says how to date them.
    let offset = rec.clock_offset_ns();
    if offset.is_none() {
        eprintln!("note: {} records no clock offset (an older recording): times stay monotonic (dates near 1970)", file.display());
    }
    let wall = |ns: u64| offset.map_or(ns, |o| ns.saturating_add_signed(o));
    let err = |e: mcap::McapError| anyhow::Error::new(e).context(out.display().to_string());
    let f = File::create(out).with_context(|| out.display().to_string())?;
    let mut w = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).create(BufWriter::new(f)).map_err(err)?;
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    let mut failure: Option<anyhow::Error> = None;
    let mut written = 0u64;
    rec.scan(|m| {
        if failure.is_some() {
            return;
        }
        let Some(schema) = &m.channel.schema else { return };
        let r = (|| -> anyhow::Result<()> {
            let body = message_json(schema, &m.channel.topic, m.data, wall)?;
            let id = match channels.get(&m.channel.topic) {
                Some(id) => *id,
                None => {
                    let (name, text) = channel_schema(schema);
                    let sid = w.add_schema(&name, "jsonschema", text.as_bytes()).map_err(err)?;
                    let id = w.add_channel(sid, &m.channel.topic, "json", &BTreeMap::new()).map_err(err)?;
                    channels.insert(m.channel.topic.clone(), id);
                    id
                }
            };
            let header = mcap::records::MessageHeader { channel_id: id, sequence: written as u32, log_time: wall(m.log_time), publish_time: wall(m.publish_time) };
            w.write_to_known_channel(&header, body.to_string().as_bytes()).map_err(err)?;
            written += 1;
            Ok(())
        })();
        if let Err(e) = r {
            failure = Some(e);
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    w.finish().map_err(err)?;
    if !rec.complete() {
        eprintln!("note: {} is incomplete; exported what could be read", file.display());
    }
    Ok(written)
}
