//! Samples as Foxglove reads them, shared by the Foxglove export of a recording and the live
//! view: telemetry as JSON with a JSON Schema (every field a number or an array of numbers),
//! camera frames as JSON `foxglove.RawImage` (rgb8, base64 pixels).

use base64::Engine as _;
use serde_json::{Value, json};

use crate::RecordingError;
use crate::decode::{Decoded, Schema};

/// JSON Schema of `foxglove.RawImage` (the fields Foxglove reads).
pub const RAW_IMAGE_SCHEMA: &str = r#"{"title":"foxglove.RawImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"width":{"type":"integer","minimum":0},"height":{"type":"integer","minimum":0},"encoding":{"type":"string"},"step":{"type":"integer","minimum":0},"data":{"type":"string","contentEncoding":"base64"}}}"#;

/// Schema name of camera frames in Foxglove.
pub const RAW_IMAGE: &str = "foxglove.RawImage";

fn key(name: &str) -> String {
    name.replace('.', "_")
}

/// True if `schema` is the camera frame's.
pub fn is_image(schema: &Schema) -> bool {
    schema.type_name == <rivals_contract::CameraFrame as rivals_contract::Sample>::TYPE_NAME
}

/// The Foxglove schema of a sample type: `(name, JSON Schema)`.
pub fn channel_schema(schema: &Schema) -> (String, String) {
    if is_image(schema) {
        return (RAW_IMAGE.to_string(), RAW_IMAGE_SCHEMA.to_string());
    }
    let mut props = serde_json::Map::new();
    for f in schema.header.iter().chain(&schema.fields).filter(|f| f.count > 0) {
        let number = json!({"type": "number"});
        props.insert(key(&f.name), if f.count == 1 { number } else { json!({"type": "array", "items": number}) });
    }
    (schema.type_name.clone(), json!({"title": schema.type_name, "type": "object", "properties": props}).to_string())
}

fn flat(d: &Decoded) -> Value {
    let mut m = serde_json::Map::new();
    for (n, v) in d.header.iter().chain(&d.fields) {
        m.insert(key(n), if v.len() == 1 { json!(v[0]) } else { json!(v) });
    }
    Value::Object(m)
}

/// One recorded message (header + payload bytes) as the JSON body Foxglove reads; `wall`
/// turns a monotonic time into wall-clock epoch nanoseconds (the image's timestamp).
pub fn message_json(schema: &Schema, topic: &str, data: &[u8], wall: impl Fn(u64) -> u64) -> Result<Value, RecordingError> {
    let d = schema.decode(data)?;
    if !is_image(schema) {
        return Ok(flat(&d));
    }
    let width = d.get_u64("width").unwrap_or(0);
    let height = d.get_u64("height").unwrap_or(0);
    let pixels_at = schema.header_size + schema.fields.iter().find(|f| f.count == 0).map_or(0, |f| f.offset);
    let pixels = data.get(pixels_at..).unwrap_or(&[]);
    let ns = wall(d.get_u64("publish_ns").unwrap_or(0));
    Ok(json!({
        "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
        "frame_id": topic,
        "width": width, "height": height, "encoding": "rgb8", "step": width * 3,
        "data": base64::engine::general_purpose::STANDARD.encode(pixels),
    }))
}
