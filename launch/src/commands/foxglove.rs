//! `rivals log export FILE --format foxglove --out OUT.mcap`: the recording re-encoded for
//! Foxglove: telemetry as JSON messages with JSON Schemas (plottable fields), camera frames
//! as `foxglove.RawImage` (rgb8), on the same topics, with log times dated by the recording's
//! clock offset (wall-clock epoch nanoseconds).

use anyhow::Context as _;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use base64::Engine as _;
use rivals_recording::{Decoded, Recording, Schema};
use serde_json::{Value, json};

/// JSON Schema of `foxglove.RawImage` (the fields Foxglove reads).
const RAW_IMAGE_SCHEMA: &str = r#"{"title":"foxglove.RawImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"width":{"type":"integer","minimum":0},"height":{"type":"integer","minimum":0},"encoding":{"type":"string"},"step":{"type":"integer","minimum":0},"data":{"type":"string","contentEncoding":"base64"}}}"#;

fn key(name: &str) -> String {
    name.replace('.', "_")
}

/// A JSON Schema for a decoded sample type: every field a number or an array of numbers.
fn json_schema(schema: &Schema) -> String {
    let mut props = serde_json::Map::new();
    for f in schema.header.iter().chain(&schema.fields).filter(|f| f.count > 0) {
        let number = json!({"type": "number"});
        props.insert(key(&f.name), if f.count == 1 { number } else { json!({"type": "array", "items": number}) });
    }
    json!({"title": schema.type_name, "type": "object", "properties": props}).to_string()
}

fn flat(d: &Decoded) -> Value {
    let mut m = serde_json::Map::new();
    for (n, v) in d.header.iter().chain(&d.fields) {
        m.insert(key(n), if v.len() == 1 { json!(v[0]) } else { json!(v) });
    }
    Value::Object(m)
}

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
            let d = schema.decode(m.data)?;
            let image = schema.type_name == <rivals_contract::CameraFrame as rivals_contract::Sample>::TYPE_NAME;
            let id = match channels.get(&m.channel.topic) {
                Some(id) => *id,
                None => {
                    let (name, text) = if image { ("foxglove.RawImage".to_string(), RAW_IMAGE_SCHEMA.to_string()) } else { (schema.type_name.clone(), json_schema(schema)) };
                    let sid = w.add_schema(&name, "jsonschema", text.as_bytes()).map_err(err)?;
                    let id = w.add_channel(sid, &m.channel.topic, "json", &BTreeMap::new()).map_err(err)?;
                    channels.insert(m.channel.topic.clone(), id);
                    id
                }
            };
            let body = if image {
                let width = d.get_u64("width").unwrap_or(0);
                let height = d.get_u64("height").unwrap_or(0);
                let pixels_at = schema.header_size + schema.fields.iter().find(|f| f.count == 0).map_or(0, |f| f.offset);
                let pixels = m.data.get(pixels_at..).unwrap_or(&[]);
                let ns = wall(d.get_u64("publish_ns").unwrap_or(0));
                json!({
                    "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
                    "frame_id": m.channel.topic,
                    "width": width, "height": height, "encoding": "rgb8", "step": width * 3,
                    "data": base64::engine::general_purpose::STANDARD.encode(pixels),
                })
            } else {
                flat(&d)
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
