//! Writer -> reader round trip without IPC: counts, gaps, decoding with the file's own schema,
//! and a file cut short.

use std::collections::BTreeMap;

use rivals_contract::{Command, Header, topics};
use rivals_recording::{GAP_TOPIC, Recording, Sample, Writer};

fn bytes<T>(v: &T) -> Vec<u8> {
    // SAFETY: repr(C) plain data.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }.to_vec()
}

fn sample(channel: u16, seq: u64, vx: f32) -> Sample {
    let h = Header { frame: seq, seq, publish_ns: 1000 + seq, origin_ns: 900 + seq, layout_version: 1, reserved: 0 };
    let c = Command { agent: 0, vx, ..Command::default() };
    let mut data = bytes(&h);
    data.extend(bytes(&c));
    Sample { channel, recv_ns: 2000 + seq, publish_ns: h.publish_ns, seq, data }
}

#[test]
fn what_is_written_is_read_back_and_decoded() {
    let dir = std::env::temp_dir().join(format!("rivals-rec-test-{}", std::process::id()));
    let path = dir.join("a.mcap");
    let info = topics::find("command/passer").unwrap();
    let (w, ids) = Writer::create(&path, &[info], true).unwrap();
    for seq in [0u64, 1, 2, 5] {
        w.write(sample(ids[0], seq, seq as f32 * 0.5)).unwrap();
    }
    w.gap(3000, "command/passer", 3, 2).unwrap();
    w.finish(BTreeMap::from([("run_id".to_string(), "t".to_string())])).unwrap();

    let mut r = Recording::open(&path).unwrap();
    assert!(r.complete());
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
