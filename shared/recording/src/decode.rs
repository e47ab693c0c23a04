//! Decoding recorded messages with the schema the recording carries (not this build's types),
//! so old recordings stay readable and a layout this build does not know is still decoded.

use rivals_contract::layout::{Number, Scalar};
use serde_json::Value;

use crate::RecordingError;

/// One field of a schema.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaField {
    /// Dotted name.
    pub name: String,
    /// Offset in its struct.
    pub offset: usize,
    /// Element type.
    pub scalar: Scalar,
    /// Elements; 0 = variable tail.
    pub count: usize,
    /// The value names of an enum field (`1` -> `passer`), if the schema gives them.
    pub names: Option<std::collections::BTreeMap<u64, String>>,
}

/// A sample type's schema, parsed from a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    /// Versioned type name.
    pub type_name: String,
    /// Header size in bytes (the payload starts there).
    pub header_size: usize,
    /// Header fields.
    pub header: Vec<SchemaField>,
    /// Payload fields.
    pub fields: Vec<SchemaField>,
}

/// A decoded message: `(name, values)` for the header and the payload; a variable tail (the
/// image) is reported by its length only.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    /// Header fields.
    pub header: Vec<(String, Vec<Number>)>,
    /// Payload fields.
    pub fields: Vec<(String, Vec<Number>)>,
    /// Bytes of a variable tail, if the type has one.
    pub tail_bytes: Option<usize>,
    /// Value names of the enum fields, by field.
    pub names: std::collections::BTreeMap<String, std::collections::BTreeMap<u64, String>>,
}

fn scalar(name: &str) -> Option<Scalar> {
    Some(match name {
        "u8" => Scalar::U8,
        "u16" => Scalar::U16,
        "u32" => Scalar::U32,
        "u64" => Scalar::U64,
        "f32" => Scalar::F32,
        _ => return None,
    })
}

fn fields_of(v: &Value, what: &str) -> Result<Vec<SchemaField>, RecordingError> {
    fields_in(v, what).map_err(RecordingError::Schema)
}

fn fields_in(v: &Value, what: &str) -> Result<Vec<SchemaField>, String> {
    let list = v.get(what).and_then(Value::as_array).ok_or_else(|| format!("schema has no {what:?} list"))?;
    list.iter()
        .map(|f| {
            let name = f.get("name").and_then(Value::as_str).ok_or("schema field without a name")?;
            let offset = f.get("offset").and_then(Value::as_u64).ok_or_else(|| format!("schema field {name}: no offset"))? as usize;
            let ty = f.get("type").and_then(Value::as_str).ok_or_else(|| format!("schema field {name}: no type"))?;
            let count = f.get("count").and_then(Value::as_u64).ok_or_else(|| format!("schema field {name}: no count"))? as usize;
            let names = f.get("enum").and_then(Value::as_object).map(|m| m.iter().filter_map(|(k, v)| Some((k.parse().ok()?, v.as_str()?.to_string()))).collect());
            Ok(SchemaField { name: name.to_string(), offset, scalar: scalar(ty).ok_or_else(|| format!("schema field {name}: unknown type {ty:?}"))?, count, names })
        })
        .collect()
}

impl Schema {
    /// Parses the JSON schema a recording carries.
    pub fn parse(data: &[u8]) -> Result<Schema, RecordingError> {
        let v: Value = serde_json::from_slice(data).map_err(|e| RecordingError::Schema(format!("not JSON: {e}")))?;
        let missing = |key: &str| RecordingError::Schema(format!("no {key:?}"));
        Ok(Schema {
            type_name: v.get("type").and_then(Value::as_str).ok_or_else(|| missing("type"))?.to_string(),
            header_size: v.get("header_size").and_then(Value::as_u64).ok_or_else(|| missing("header_size"))? as usize,
            header: fields_of(&v, "header")?,
            fields: fields_of(&v, "fields")?,
        })
    }

    /// Decodes one message (header bytes + payload bytes).
    pub fn decode(&self, data: &[u8]) -> Result<Decoded, RecordingError> {
        let read = |fields: &[SchemaField], bytes: &[u8], tail: &mut Option<usize>| -> Result<Vec<(String, Vec<Number>)>, RecordingError> {
            let mut out = Vec::new();
            for f in fields {
                if f.count == 0 {
                    *tail = Some(bytes.len().saturating_sub(f.offset));
                    continue;
                }
                let values = (0..f.count)
                    .map(|i| f.scalar.read(bytes, f.offset + i * f.scalar.size()).ok_or_else(|| RecordingError::Message(format!("{} bytes are too short for field {}", bytes.len(), f.name))))
                    .collect::<Result<Vec<_>, _>>()?;
                out.push((f.name.clone(), values));
            }
            Ok(out)
        };
        if data.len() < self.header_size {
            return Err(RecordingError::Message(format!("{} bytes are shorter than the {}-byte header", data.len(), self.header_size)));
        }
        let mut tail = None;
        let header = read(&self.header, &data[..self.header_size], &mut tail)?;
        let fields = read(&self.fields, &data[self.header_size..], &mut tail)?;
        let names = self.header.iter().chain(&self.fields).filter_map(|f| Some((f.name.clone(), f.names.clone()?))).collect();
        Ok(Decoded { header, fields, tail_bytes: tail, names })
    }
}

impl Decoded {
    /// A header or payload value by name (first element).
    pub fn value(&self, name: &str) -> Option<Number> {
        self.header.iter().chain(&self.fields).find(|(n, _)| n == name).and_then(|(_, v)| v.first().copied())
    }

    /// A value by name as a float.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.value(name).map(Number::as_f64)
    }

    /// An integer value by name, exactly.
    pub fn get_u64(&self, name: &str) -> Option<u64> {
        self.value(name).and_then(Number::as_u64)
    }

    /// One line: `name=value ...` (arrays as `[a, b]`, an enum value by its name).
    pub fn to_line(&self) -> String {
        let mut parts = Vec::new();
        for (n, v) in self.header.iter().chain(&self.fields) {
            let named = self.names.get(n).zip(v.first().and_then(|x| x.as_u64())).and_then(|(names, x)| names.get(&x));
            let text = match named {
                Some(name) if v.len() == 1 => name.clone(),
                _ if v.len() == 1 => v[0].to_string(),
                _ => format!("[{}]", v.iter().map(Number::to_string).collect::<Vec<_>>().join(", ")),
            };
            parts.push(format!("{n}={text}"));
        }
        if let Some(t) = self.tail_bytes {
            parts.push(format!("image_bytes={t}"));
        }
        parts.join(" ")
    }

    /// Column names of [`Decoded::csv_row`] (arrays get `name[i]`).
    pub fn csv_header(&self) -> String {
        let mut cols = Vec::new();
        for (n, v) in self.header.iter().chain(&self.fields) {
            if v.len() == 1 {
                cols.push(n.clone());
            } else {
                cols.extend((0..v.len()).map(|i| format!("{n}[{i}]")));
            }
        }
        cols.join(",")
    }

    /// The values as one CSV row.
    pub fn csv_row(&self) -> String {
        self.header.iter().chain(&self.fields).flat_map(|(_, v)| v.iter().map(Number::to_string)).collect::<Vec<_>>().join(",")
    }

    /// The values as a JSON object (`{"header": {...}, "payload": {...}}`).
    pub fn to_json(&self) -> Value {
        let obj = |fields: &[(String, Vec<Number>)]| {
            let mut m = serde_json::Map::new();
            for (n, v) in fields {
                m.insert(n.clone(), if v.len() == 1 { serde_json::json!(v[0]) } else { serde_json::json!(v) });
            }
            Value::Object(m)
        };
        let mut payload = obj(&self.fields);
        if let (Some(t), Value::Object(m)) = (self.tail_bytes, &mut payload) {
            m.insert("image_bytes".into(), serde_json::json!(t));
        }
        serde_json::json!({ "header": obj(&self.header), "payload": payload })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rivals_contract::{Header, Outcome, Sample, TrialEvent, TrialEventKind};

    #[test]
    fn an_enum_field_is_printed_by_name_and_an_unknown_value_as_a_number() {
        let schema = Schema::parse(rivals_contract::layout::schema_json(TrialEvent::TYPE_NAME, core::mem::size_of::<TrialEvent>()).unwrap().as_bytes()).unwrap();
        let event = TrialEvent { kind: TrialEventKind::End.into(), outcome: Outcome::PasserSuccess.into(), receiver: 0, reserved: 0, trial: 4, frames: 90, total_trials: 10 };
        let mut data = bytemuck::bytes_of(&Header::default()).to_vec();
        data.extend_from_slice(bytemuck::bytes_of(&event));
        let line = schema.decode(&data).unwrap().to_line();
        assert!(line.contains("kind=end") && line.contains("outcome=passer") && line.contains("trial=4"), "{line}");
        data[core::mem::size_of::<Header>() + 1] = 77;
        assert!(schema.decode(&data).unwrap().to_line().contains("outcome=77"));
    }
}
