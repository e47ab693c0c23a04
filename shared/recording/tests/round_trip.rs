//! Writer -> reader round trip without IPC: counts, gaps, decoding with the file's own schema,
//! and a file cut short.

use std::collections::BTreeMap;

use rivals_contract::{Command, Header, topics};
use rivals_recording::{Compression, GAP_TOPIC, Recording, Stamp, Writer};

fn bytes<T>(v: &T) -> Vec<u8> {
    // SAFETY: repr(C) plain data.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }.to_vec()
}

fn sample(channel: u16, seq: u64, vx: f32) -> (Stamp, Vec<u8>) {
    let h = Header { frame: seq, seq, publish_ns: 1000 + seq, origin_ns: 900 + seq, layout_version: 1, reserved: 0 };
    let c = Command { agent: 0, vx, ..Command::default() };
    let mut data = bytes(&h);
    data.extend(bytes(&c));
    (Stamp { channel, recv_ns: 2000 + seq, publish_ns: h.publish_ns, seq }, data)
}

#[test]
fn what_is_written_is_read_back_and_decoded() {
    for (name, compression) in Compression::ALL {
        read_back(name, compression);
    }
}

fn read_back(name: &str, compression: Compression) {
    let dir = std::env::temp_dir().join(format!("rivals-rec-test-{name}-{}", std::process::id()));
    let path = dir.join("a.mcap");
    let info = topics::find("command/passer").unwrap();
    let (mut w, ids) = Writer::create(&path, &[info], compression).unwrap();
    for seq in [0u64, 1, 2, 5] {
        let (stamp, data) = sample(ids[0], seq, seq as f32 * 0.5);
        w.write(stamp, &data[..40], &data[40..]).unwrap();
    }
    w.gap(3000, "command/passer", 3, 2).unwrap();
    w.finish(BTreeMap::from([("run_id".to_string(), "t".to_string())])).unwrap();

    // The chunks are compressed as asked (MCAP names the compression in each chunk record).
    let all = std::fs::read(&path).unwrap();
    let named = |c: &[u8]| all.windows(c.len() + 4).any(|w| w[..4] == (c.len() as u32).to_le_bytes() && &w[4..] == c);
    match compression {
        Compression::None => assert!(!named(b"lz4") && !named(b"zstd"), "{name}"),
        c => assert!(named(c.name().as_bytes()), "{name}: no chunk says {}", c.name()),
    }
    let mut r = Recording::open(&path).unwrap();
    assert!(r.complete(), "{name}");
    assert_eq!(r.summary.as_ref().unwrap()["run_id"], "t");
    let mut vx = Vec::new();
    let channels = r.scan(|m| {
        if m.channel.topic == "command/passer" {
            vx.push(m.channel.schema.as_ref().unwrap().decode(m.data).unwrap().get("vx").unwrap());
        }
    });
    assert_eq!(vx, vec![0.0, 0.5, 1.0, 2.5]);
    let c = channels.values().find(|c| c.topic == "command/passer").unwrap();
    assert_eq!((c.count, c.missing, c.first_seq, c.last_seq), (4, 2, Some(0), Some(5)));
    assert_eq!(channels.values().find(|c| c.topic == GAP_TOPIC).unwrap().count, 1);

    // Cut short: fewer messages, no summary, and the reason.
    let all = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &all[..all.len() - 60]).unwrap();
    let mut r = Recording::open(&cut).unwrap();
    r.scan(|_| {});
    assert!(!r.complete());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The frames `r` holds of `command/passer`, in reading order.
fn frames(r: &mut Recording) -> Vec<u64> {
    let mut frames = Vec::new();
    r.scan(|m| {
        if m.channel.topic == "command/passer" {
            frames.push(u64::from_le_bytes(m.data[..8].try_into().unwrap()));
        }
    });
    frames
}

#[test]
fn a_restarted_runs_segments_read_as_one_and_a_gap_between_them_is_reported() {
    let dir = std::env::temp_dir().join(format!("rivals-rec-segments-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let info = topics::find("command/passer").unwrap();
    // The first segment: frames 0..8, boundary 1 made durable at frame 5, then its recorder
    // dies (no summary) after frames 5..8 that the restarted run repeats.
    let first = dir.join("recording.mcap");
    let (mut w, ids) = Writer::create(&first, &[info], Compression::Zstd).unwrap();
    for f in 0..5 {
        let (stamp, data) = sample(ids[0], f, 0.0);
        w.write(stamp, &data[..40], &data[40..]).unwrap();
    }
    w.boundary(1, 5).unwrap();
    for f in 5..8 {
        let (stamp, data) = sample(ids[0], f, 0.0);
        w.write(stamp, &data[..40], &data[40..]).unwrap();
    }
    // In the file before the recorder "dies" (a flush; this boundary is of no later segment).
    w.boundary(9, 8).unwrap();
    drop(w);
    let mut alone = Recording::open(&first).unwrap();
    assert_eq!(frames(&mut alone), (0..8).collect::<Vec<_>>());
    assert!(!alone.complete(), "a recorder that died leaves no summary");
    // The restarted run records frames 5..12 after trial 1, and finishes.
    let (mut w, ids) = Writer::create(&dir.join("recording.after-trial-000001.mcap"), &[info], Compression::Lz4).unwrap();
    for f in 5..12 {
        let (stamp, data) = sample(ids[0], f, 0.0);
        w.write(stamp, &data[..40], &data[40..]).unwrap();
    }
    w.finish(BTreeMap::new()).unwrap();
    let mut joined = Recording::open(&first).unwrap();
    assert_eq!(joined.segments.len(), 2);
    assert_eq!(frames(&mut joined), (0..12).collect::<Vec<_>>(), "nothing lost, nothing repeated");
    assert!(joined.complete(), "{:?}", joined.damage);

    // A later segment after a boundary the first never made durable, with the first cut short:
    // whatever lay between may be lost, and the reader says so.
    std::fs::rename(dir.join("recording.after-trial-000001.mcap"), dir.join("recording.after-trial-000002.mcap")).unwrap();
    let bytes = std::fs::read(&first).unwrap();
    std::fs::write(&first, &bytes[..bytes.len() - 10]).unwrap();
    let r = Recording::open(&first).unwrap();
    let damage = r.damage.clone().unwrap_or_default();
    assert!(damage.contains("no durable trial-2 boundary"), "{damage}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A camera frame sample: header + meta + a `w`x`h` RGB image of one colour with a square at `x`.
fn camera_frame(seq: u64, x: usize) -> Vec<u8> {
    let (w, h) = (64usize, 48usize);
    let head = Header { frame: seq, seq, publish_ns: 1000 + seq, origin_ns: 1000 + seq, layout_version: rivals_contract::LAYOUT_VERSION, reserved: 0 };
    let mut data = bytes(&head);
    let mut meta = vec![0u8; 16];
    meta[0] = 0; // passer
    meta[2..4].copy_from_slice(&(w as u16).to_le_bytes());
    meta[4..6].copy_from_slice(&(h as u16).to_le_bytes());
    data.extend(meta);
    let mut img = vec![40u8; w * h * 3];
    for row in 10..18 {
        for col in x..x + 8 {
            img[(row * w + col) * 3..(row * w + col) * 3 + 3].copy_from_slice(&[250, 120, 0]);
        }
    }
    data.extend(img);
    data
}

#[test]
fn camera_frames_are_stored_delta_coded_and_read_back_byte_for_byte() {
    let dir = std::env::temp_dir().join(format!("rivals-rec-delta-{}", std::process::id()));
    let path = dir.join("frames.mcap");
    let info = topics::find("camera/passer/front").unwrap();
    let (mut w, ids) = Writer::create(&path, &[info], Compression::None).unwrap();
    let written: Vec<Vec<u8>> = (0..20u64).map(|i| camera_frame(i, 2 + 2 * i as usize)).collect();
    for (i, data) in written.iter().enumerate() {
        w.write(Stamp { channel: ids[0], recv_ns: 5000 + i as u64, publish_ns: 1000 + i as u64, seq: i as u64 }, &data[..40], &data[40..]).unwrap();
    }
    let stats = w.finish(BTreeMap::new()).unwrap();
    let recorded: u64 = written.iter().map(|d| d.len() as u64).sum();
    assert_eq!(stats.bytes, recorded);
    // Uncompressed chunks: the file is small because only the moving square is stored.
    assert!(stats.stored * 5 < recorded, "stored {} of {recorded}", stats.stored);
    assert!(std::fs::metadata(&path).unwrap().len() * 4 < recorded);

    let mut r = Recording::open(&path).unwrap();
    let mut read = Vec::new();
    let channels = r.scan(|m| read.push(m.data.to_vec()));
    assert!(r.complete(), "{:?}", r.damage);
    assert_eq!(read, written);
    let c = channels.values().next().unwrap();
    assert_eq!((c.encoding.as_str(), c.count, c.bytes, c.missing), (rivals_recording::DELTA_ENCODING, 20, recorded, 0));
    assert!(c.is_rivals());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A file cut short between records (here right after the leading magic, as a recorder killed
/// before its first write leaves it) is not complete: it has no footer.
#[test]
fn a_file_that_ends_without_a_footer_is_not_complete() {
    let dir = std::env::temp_dir().join(format!("rivals-cut-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("magic-only.mcap");
    std::fs::write(&path, mcap::MAGIC).unwrap();
    let r = Recording::open(&path).unwrap();
    assert!(!r.complete());
    assert!(!r.ended() && r.damage.is_none(), "cut between records: nothing damaged, only short ({:?})", r.damage);
    let _ = std::fs::remove_dir_all(&dir);
}
