//! Self-description of the fixed layouts: every field of every sample type with its offset,
//! scalar type and count, so a recording carries its own schema and tools decode samples
//! without this crate's types (and a reader can tell a layout it does not know).

use crate::samples::*;

/// Scalar type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// u8
    U8,
    /// u16
    U16,
    /// u32
    U32,
    /// u64
    U64,
    /// f32
    F32,
}

impl Scalar {
    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            Scalar::U8 => 1,
            Scalar::U16 => 2,
            Scalar::U32 | Scalar::F32 => 4,
            Scalar::U64 => 8,
        }
    }

    /// Name in the schema.
    pub fn name(self) -> &'static str {
        match self {
            Scalar::U8 => "u8",
            Scalar::U16 => "u16",
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::F32 => "f32",
        }
    }

    /// Reads one little-endian value at `at` as f64 (exact for every type but u64 > 2^53).
    pub fn read(self, bytes: &[u8], at: usize) -> Option<f64> {
        let b = bytes.get(at..at + self.size())?;
        Some(match self {
            Scalar::U8 => b[0] as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U32 => u32::from_le_bytes(b.try_into().ok()?) as f64,
            Scalar::U64 => u64::from_le_bytes(b.try_into().ok()?) as f64,
            Scalar::F32 => f32::from_le_bytes(b.try_into().ok()?) as f64,
        })
    }
}

/// One field of a fixed layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Dotted path (`features.ball_omni_angle`).
    pub name: &'static str,
    /// Byte offset in the struct.
    pub offset: usize,
    /// Element type.
    pub scalar: Scalar,
    /// Elements (arrays); 0 = a variable-length tail (the camera image: width x height x 3).
    pub count: usize,
}

macro_rules! field {
    ($t:ty, $s:ident * $n:expr, $($f:ident).+) => {
        Field { name: stringify!($($f).+), offset: core::mem::offset_of!($t, $($f).+), scalar: Scalar::$s, count: $n }
    };
}

/// The user header of every sample.
pub const HEADER: &[Field] = &[
    field!(Header, U64 * 1, frame),
    field!(Header, U64 * 1, seq),
    field!(Header, U64 * 1, publish_ns),
    field!(Header, U64 * 1, origin_ns),
    field!(Header, U32 * 1, layout_version),
    field!(Header, U32 * 1, reserved),
];

const CAMERA_FRAME: &[Field] = &[
    field!(CameraFrame, U8 * 1, agent),
    field!(CameraFrame, U8 * 1, camera),
    field!(CameraFrame, U16 * 1, width),
    field!(CameraFrame, U16 * 1, height),
    field!(CameraFrame, U16 * 1, reserved),
    field!(CameraFrame, U32 * 1, trial),
    field!(CameraFrame, U32 * 1, trial_frame),
    field!(CameraFrame, U8 * 0, pixels),
];

const PERCEPT: &[Field] = &[
    field!(Percept, U8 * 1, agent),
    field!(Percept, U8 * 1, reserved),
    field!(Percept, U16 * 1, visible),
    field!(Percept, U32 * 1, trial),
    field!(Percept, U32 * 1, trial_frame),
    field!(Percept, U32 * 1, state_primitive),
    field!(Percept, U32 * 1, state_macro),
    field!(Percept, F32 * 1, features.ball_front_x),
    field!(Percept, F32 * 1, features.ball_front_y),
    field!(Percept, F32 * 1, features.opponent_front_x),
    field!(Percept, F32 * 1, features.opponent_front_y),
    field!(Percept, F32 * 1, features.ball_omni_angle),
    field!(Percept, F32 * 1, features.ball_omni_dist),
    field!(Percept, F32 * 1, features.opponent_omni_angle),
    field!(Percept, F32 * 1, features.receiver_left_omni_angle),
    field!(Percept, F32 * 1, features.receiver_right_omni_angle),
    field!(Percept, F32 * 3, features.reserved),
];

const COMMAND: &[Field] = &[
    field!(Command, U8 * 1, agent),
    field!(Command, U8 * 1, n_modules),
    field!(Command, U16 * 1, module),
    field!(Command, U16 * 1, action),
    field!(Command, U16 * 1, is_macro),
    field!(Command, F32 * 1, vx),
    field!(Command, F32 * 1, vy),
    field!(Command, F32 * 1, w),
    field!(Command, F32 * MAX_MODULES, reliability),
];

const GROUND_TRUTH: &[Field] = &[
    field!(GroundTruth, U32 * 1, trial),
    field!(GroundTruth, U32 * 1, trial_frame),
    field!(GroundTruth, F32 * 4, ball),
    field!(GroundTruth, F32 * 12, robots),
];

const TRIAL_EVENT: &[Field] = &[
    field!(TrialEvent, U8 * 1, kind),
    field!(TrialEvent, U8 * 1, outcome),
    field!(TrialEvent, U8 * 1, receiver),
    field!(TrialEvent, U8 * 1, reserved),
    field!(TrialEvent, U32 * 1, trial),
    field!(TrialEvent, U32 * 1, frames),
    field!(TrialEvent, U32 * 1, total_trials),
];

const ACK: &[Field] = &[field!(Ack, U64 * 1, frame), field!(Ack, U64 * 1, samples)];

const TICK: &[Field] = &[field!(Tick, U64 * 1, value), field!(Tick, U64 * 7, pad)];

/// The fields of a sample type, by its versioned type name.
pub fn fields(type_name: &str) -> Option<&'static [Field]> {
    Some(match type_name {
        "rivals/CameraFrame/v1" => CAMERA_FRAME,
        "rivals/Percept/v1" => PERCEPT,
        "rivals/Command/v1" => COMMAND,
        "rivals/GroundTruth/v1" => GROUND_TRUTH,
        "rivals/TrialEvent/v1" => TRIAL_EVENT,
        "rivals/Tick/v1" => TICK,
        "rivals/Ack/v1" => ACK,
        _ => return None,
    })
}

fn fields_json(fields: &[Field]) -> String {
    let items: Vec<String> = fields
        .iter()
        .map(|f| format!("{{\"name\":\"{}\",\"offset\":{},\"type\":\"{}\",\"count\":{}}}", f.name, f.offset, f.scalar.name(), f.count))
        .collect();
    format!("[{}]", items.join(","))
}

/// The schema of a sample type as JSON: type name, layout version, size, the header's and the
/// payload's fields. A recorded message is the header bytes followed by the payload bytes
/// (for a camera frame, only the used part of the image).
pub fn schema_json(type_name: &str, size: usize) -> Option<String> {
    let f = fields(type_name)?;
    Some(format!(
        "{{\"type\":\"{type_name}\",\"layout_version\":{},\"size\":{size},\"header_size\":{},\"header\":{},\"fields\":{}}}",
        crate::LAYOUT_VERSION,
        core::mem::size_of::<Header>(),
        fields_json(HEADER),
        fields_json(f)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::ALL_TOPICS;

    #[test]
    fn every_topic_type_is_described_and_fields_fit() {
        for t in ALL_TOPICS {
            let f = fields(t.type_name).unwrap_or_else(|| panic!("{} has no layout", t.type_name));
            for field in f {
                let len = field.scalar.size() * field.count.max(1);
                assert!(field.offset + len <= t.size, "{}.{} overflows", t.type_name, field.name);
            }
            assert!(schema_json(t.type_name, t.size).unwrap().contains("\"fields\""));
        }
    }

    #[test]
    fn fields_read_back_what_was_written() {
        let c = Command { agent: 1, module: 3, vx: 0.25, reliability: [-1.5; MAX_MODULES], ..Command::default() };
        // SAFETY: Command is repr(C) plain data; reading its bytes is sound.
        let bytes = unsafe { core::slice::from_raw_parts((&c as *const Command).cast::<u8>(), core::mem::size_of::<Command>()) };
        let get = |name: &str| {
            let f = COMMAND.iter().find(|f| f.name == name).unwrap();
            f.scalar.read(bytes, f.offset).unwrap()
        };
        assert_eq!(get("agent"), 1.0);
        assert_eq!(get("module"), 3.0);
        assert_eq!(get("vx"), 0.25);
        assert_eq!(get("reliability"), -1.5);
    }
}
