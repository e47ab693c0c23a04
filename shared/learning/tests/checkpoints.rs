//! Checkpoints: identical behaviour after a round trip; every bad file gives a clear error.

use rivals_learning::checkpoint::{self, CheckpointError, FORMAT_VERSION, MAGIC};
use rivals_learning::{Experience, LearningConfig, LearningSystem};

fn trained(seed: u64) -> LearningSystem {
    let mut sys = LearningSystem::new(LearningConfig { initial_modules: 2, ..Default::default() }, 50, 4, seed).unwrap();
    let mut s = 0;
    for t in 0..2000u32 {
        let d = sys.act(s).unwrap();
        let next = (s * 7 + d.action * 3 + t % 5) % 50;
        let r = if next == 0 { 1.0 } else { 0.0 };
        sys.observe(Experience { state: s, action: d.action, reward: r, next: if t % 97 == 96 { None } else { Some(next) }, tau: 1 + t % 3 }).unwrap();
        if t % 97 == 96 {
            sys.end_trial();
        }
        s = next;
    }
    sys
}

fn continue_run(sys: &mut LearningSystem) -> Vec<(u32, usize)> {
    let mut s = 3;
    let mut out = Vec::new();
    for t in 0..500u32 {
        let d = sys.act(s).unwrap();
        out.push((d.action, d.module));
        let next = (s * 11 + d.action + t) % 50;
        sys.observe(Experience { state: s, action: d.action, reward: 0.5, next: Some(next), tau: 1 }).unwrap();
        s = next;
    }
    out
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rivals-ckpt-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("agent.ckpt")
}

#[test]
fn round_trip_gives_identical_behaviour() {
    let path = scratch("roundtrip");
    let mut original = trained(5);
    checkpoint::save(&original, &path).unwrap();
    let mut restored = checkpoint::load(&path).unwrap();
    assert!(restored == original, "restored state differs");
    assert_eq!(continue_run(&mut restored), continue_run(&mut original));
    assert!(restored == original, "state differs after the same inputs");
    assert_eq!(checkpoint::to_bytes(&restored), checkpoint::to_bytes(&original));
    assert!(!path.with_extension("tmp").exists(), "no temporary file left");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn bad_checkpoints_give_clear_errors() {
    let path = scratch("bad");
    let good = checkpoint::to_bytes(&trained(1));
    let name = path.display().to_string();

    std::fs::write(&path, &good[..good.len() / 2]).unwrap();
    let e = checkpoint::load(&path).unwrap_err();
    assert!(matches!(e, CheckpointError::Truncated { .. }), "{e}");
    assert!(e.to_string().starts_with(&name) && e.to_string().contains("truncated"), "{e}");

    let mut corrupt = good.clone();
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 0x55;
    std::fs::write(&path, &corrupt).unwrap();
    let e = checkpoint::load(&path).unwrap_err();
    assert!(e.to_string().contains("corrupt checkpoint: checksum mismatch"), "{e}");

    let mut wrong = good.clone();
    wrong[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    std::fs::write(&path, &wrong).unwrap();
    let e = checkpoint::load(&path).unwrap_err();
    assert!(e.to_string().contains(&format!("format version {}", FORMAT_VERSION + 1)), "{e}");

    std::fs::write(&path, b"hello world, not a checkpoint").unwrap();
    assert!(checkpoint::load(&path).unwrap_err().to_string().contains("bad magic"));

    // A valid frame around garbage: the checksum matches but the payload does not decode.
    let garbage = vec![0xffu8; 64];
    let mut framed = MAGIC.to_vec();
    framed.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    framed.extend_from_slice(&(garbage.len() as u64).to_le_bytes());
    framed.extend_from_slice(&crc32fast_hash(&garbage).to_le_bytes());
    framed.extend_from_slice(&garbage);
    std::fs::write(&path, &framed).unwrap();
    assert!(checkpoint::load(&path).unwrap_err().to_string().contains("cannot decode"));

    let e = checkpoint::load(&path.with_file_name("missing.ckpt")).unwrap_err();
    assert!(matches!(e, CheckpointError::Io(..)), "{e}");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn a_failed_save_keeps_the_previous_checkpoint() {
    let path = scratch("atomic");
    let first = trained(2);
    checkpoint::save(&first, &path).unwrap();
    // A directory squatting on the temporary name makes the next save fail before the rename.
    std::fs::create_dir_all(path.with_extension("tmp")).unwrap();
    assert!(checkpoint::save(&trained(3), &path).is_err());
    assert!(checkpoint::load(&path).unwrap() == first, "the previous checkpoint is intact");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

fn crc32fast_hash(b: &[u8]) -> u32 {
    // The same CRC-32 (IEEE) the checkpoint uses, computed independently.
    let mut crc = 0xffff_ffffu32;
    for &byte in b {
        crc ^= byte as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
        }
    }
    !crc
}
