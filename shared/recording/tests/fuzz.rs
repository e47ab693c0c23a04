//! Property-based fuzzing of recordings and of every sample type's decoder: a recording with
//! random truncations, bit flips and garbage chunks, and any bytes handed to a sample schema, give
//! a clear error or the data, never a panic or a hang.
//!
//! The default tests run a fast subset; the full 10 000 recording cases:
//! `cargo test --release -p rivals-recording --test fuzz -- --ignored`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

use proptest::prelude::*;
use rivals_contract::layout::schema_json;
use rivals_contract::{CameraFrame, Header, TrialEvent, topics};
use rivals_recording::{Compression, Recording, Schema, Stamp, Writer};

/// A small recording of every service of the contract (a few samples each, varied bytes), its
/// chunks compressed with the `which`th of [`Compression::ALL`].
fn recording(which: usize) -> &'static [u8] {
    static BYTES: [OnceLock<Vec<u8>>; 3] = [const { OnceLock::new() }; 3];
    BYTES[which].get_or_init(|| {
        let (name, compression) = Compression::ALL[which];
        let path = scratch(&format!("original-{name}"));
        let all: Vec<_> = topics::ALL_TOPICS.iter().collect();
        let (mut w, ids) = Writer::create(&path, &all, compression).unwrap();
        for frame in 0..6u64 {
            for (t, id) in all.iter().zip(&ids) {
                let h = Header { frame, seq: frame, publish_ns: 10 + frame, origin_ns: 9 + frame, layout_version: rivals_contract::LAYOUT_VERSION, reserved: 0 };
                let mut data = bytemuck::bytes_of(&h).to_vec();
                // Camera frames keep their used part only; 300 bytes stand for it.
                let size = if t.type_name == <CameraFrame as rivals_contract::Sample>::TYPE_NAME { 300 } else { t.size };
                data.extend((0..size).map(|i| (i as u64 * 31 + frame * 7) as u8));
                w.write(Stamp { channel: *id, recv_ns: 100 + frame, publish_ns: h.publish_ns, seq: frame }, &data[..40], &data[40..]).unwrap();
            }
            if frame == 3 {
                w.boundary(1, 3).unwrap();
            }
        }
        w.gap(200, "command/passer", 2, 1).unwrap();
        w.finish(BTreeMap::from([("run_id".to_string(), "fuzz".to_string())])).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        bytes
    })
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rivals-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{name}-{:?}.mcap", std::thread::current().id()))
}

/// One kind of damage to a file.
#[derive(Debug, Clone)]
enum Damage {
    /// Cut at this fraction of the length.
    Truncate(f64),
    /// XOR a byte.
    Flip(usize, u8),
    /// Insert a record that claims to be a chunk (opcode 0x06) with this length and body.
    GarbageChunk(usize, u64, Vec<u8>),
    /// Overwrite bytes with random ones.
    Overwrite(usize, Vec<u8>),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (0.0..1.0f64).prop_map(Damage::Truncate),
        (any::<usize>(), 1..=255u8).prop_map(|(at, b)| Damage::Flip(at, b)),
        (any::<usize>(), prop_oneof![Just(u64::MAX), 0..4096u64, any::<u64>()], prop::collection::vec(any::<u8>(), 0..96)).prop_map(|(at, len, body)| Damage::GarbageChunk(at, len, body)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..48)).prop_map(|(at, b)| Damage::Overwrite(at, b)),
    ]
}

fn apply(bytes: &mut Vec<u8>, damage: &[Damage]) {
    for d in damage {
        let len = bytes.len().max(1);
        match d {
            Damage::Truncate(f) => bytes.truncate((bytes.len() as f64 * f) as usize),
            Damage::Flip(at, b) => {
                if !bytes.is_empty() {
                    bytes[at % len] ^= b;
                }
            }
            Damage::GarbageChunk(at, claimed, body) => {
                let at = at % (bytes.len() + 1);
                let mut record = vec![0x06];
                record.extend_from_slice(&claimed.to_le_bytes());
                record.extend_from_slice(body);
                bytes.splice(at..at, record);
            }
            Damage::Overwrite(at, b) => {
                let at = at % len;
                for (i, v) in b.iter().enumerate() {
                    if let Some(x) = bytes.get_mut(at + i) {
                        *x = *v;
                    }
                }
            }
        }
    }
}

/// Opens, scans and decodes every message of a damaged copy; returns whether it read as whole.
fn read_damaged(damage: &[Damage], which: usize) -> Result<bool, TestCaseError> {
    let mut bytes = recording(which).to_vec();
    apply(&mut bytes, damage);
    let path = scratch("damaged");
    std::fs::write(&path, &bytes).unwrap();
    let opened = Recording::open(&path);
    let _ = std::fs::remove_file(&path);
    let mut r = match opened {
        Ok(r) => r,
        Err(e) => {
            prop_assert!(!e.to_string().is_empty());
            return Ok(false);
        }
    };
    let mut decoded = 0u64;
    r.scan(|m| {
        if let Some(schema) = &m.channel.schema
            && schema.decode(m.data).is_ok()
        {
            decoded += 1;
        }
    });
    Ok(r.complete())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// The fast subset of the recording fuzz (the default tests).
    #[test]
    fn a_damaged_recording_is_read_or_refused_never_a_panic(damage in prop::collection::vec(damage(), 1..4), which in 0..Compression::ALL.len()) {
        read_damaged(&damage, which)?;
    }

    /// Any bytes given to any sample type's schema decoder: decoded if long enough, else an
    /// error that says what is short; the typed accessors of the wire enums refuse bad values.
    #[test]
    fn every_sample_decoder_takes_any_bytes(which in 0..topics::ALL_TOPICS.len(), bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let t = &topics::ALL_TOPICS[which];
        let schema = Schema::parse(schema_json(t.type_name, t.size).unwrap().as_bytes()).unwrap();
        let header = core::mem::size_of::<Header>();
        match schema.decode(&bytes) {
            Ok(_) => prop_assert!(bytes.len() >= header),
            Err(e) => prop_assert!(e.to_string().contains("short") || e.to_string().contains("bytes"), "{}", e),
        }
        if bytes.len() >= core::mem::size_of::<TrialEvent>() {
            let e: TrialEvent = bytemuck::pod_read_unaligned(&bytes[..core::mem::size_of::<TrialEvent>()]);
            let (_, _) = (e.kind(), e.outcome());
        }
        // A camera frame is large: on the heap.
        let mut frame: Box<CameraFrame> = bytemuck::zeroed_box();
        let n = bytes.len().min(core::mem::size_of::<CameraFrame>());
        bytemuck::bytes_of_mut(frame.as_mut())[..n].copy_from_slice(&bytes[..n]);
        let _ = frame.meta();
    }

    /// Random bytes behind the MCAP magic.
    #[test]
    fn random_bytes_after_the_magic_are_refused_or_read(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        let mut file = mcap::MAGIC.to_vec();
        file.extend(bytes);
        let path = scratch("random");
        std::fs::write(&path, &file).unwrap();
        if let Ok(mut r) = Recording::open(&path) {
            r.scan(|_| {});
            prop_assert!(!r.complete());
        }
        let _ = std::fs::remove_file(&path);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    /// The full recording fuzz: 10 000 damaged recordings.
    #[test]
    #[ignore]
    fn ten_thousand_damaged_recordings(damage in prop::collection::vec(damage(), 1..5), which in 0..Compression::ALL.len()) {
        read_damaged(&damage, which)?;
    }
}

#[test]
fn the_undamaged_recording_reads_whole() {
    for which in 0..Compression::ALL.len() {
        assert!(read_damaged(&[], which).unwrap(), "{}", Compression::ALL[which].0);
    }
}
