//! Property-based fuzzing of checkpoints: any damage to a checkpoint file, and any payload
//! behind a valid frame (so the postcard decoder and the rebuild see it, not only the CRC), is a
//! clear error or a working learning system, never a panic.

use proptest::prelude::*;
use rivals_learning::checkpoint::{self, FORMAT_VERSION, MAGIC};
use rivals_learning::{Experience, LearningConfig, LearningSystem};

fn trained() -> Vec<u8> {
    let mut sys = LearningSystem::new(LearningConfig { initial_modules: 2, ..Default::default() }, 12, 3, 5).unwrap();
    let mut s = 0;
    for t in 0..300u32 {
        let d = sys.act(s).unwrap();
        let next = (s * 7 + d.action * 3 + t % 5) % 12;
        sys.observe(Experience { state: s, action: d.action, reward: if next == 0 { 1.0 } else { 0.0 }, next: Some(next), tau: 1 + t % 3 }).unwrap();
        s = next;
    }
    checkpoint::to_bytes(&sys)
}

/// A checkpoint frame (magic, version, length, CRC) around `payload`.
fn framed(payload: &[u8]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// One edit of a byte string.
#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Truncate(usize),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1..=255u8).prop_map(|(at, bit)| Edit::Flip(at, bit)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..32)).prop_map(|(at, b)| Edit::Insert(at, b)),
        (any::<usize>(), 1..64usize).prop_map(|(at, n)| Edit::Remove(at, n)),
    ]
}

fn apply(bytes: &mut Vec<u8>, edits: &[Edit]) {
    for e in edits {
        let len = bytes.len().max(1);
        match e {
            Edit::Flip(at, bit) => {
                if !bytes.is_empty() {
                    bytes[at % len] ^= bit;
                }
            }
            Edit::Truncate(at) => bytes.truncate(at % len),
            Edit::Insert(at, b) => {
                let at = at % (bytes.len() + 1);
                bytes.splice(at..at, b.iter().copied());
            }
            Edit::Remove(at, n) => {
                let at = at % len;
                let end = (at + n).min(bytes.len());
                if at < end {
                    bytes.drain(at..end);
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn a_damaged_checkpoint_file_is_an_error_naming_the_file(edits in prop::collection::vec(edit(), 1..4)) {
        let original = trained();
        let mut bytes = original.clone();
        apply(&mut bytes, &edits);
        match checkpoint::from_bytes(&bytes, "agent.ckpt") {
            Ok(_) => prop_assert_eq!(&bytes, &original, "only the undamaged file loads"),
            Err(e) => prop_assert!(e.to_string().contains("agent.ckpt"), "{}", e),
        }
    }

    #[test]
    fn any_payload_behind_a_valid_frame_is_decoded_or_refused(edits in prop::collection::vec(edit(), 1..6)) {
        let original = trained();
        let mut payload = original[24..].to_vec();
        apply(&mut payload, &edits);
        // Either a consistent system comes back (an edit that kept the data valid), or an error.
        if let Ok(mut sys) = checkpoint::from_bytes(&framed(&payload), "agent.ckpt") {
            // A system that loads must also act.
            let _ = sys.act(0);
        }
    }

    #[test]
    fn random_bytes_are_never_a_checkpoint(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        prop_assert!(checkpoint::from_bytes(&bytes, "x.ckpt").is_err());
        let _ = checkpoint::from_bytes(&framed(&bytes), "x.ckpt");
    }
}
