//! The recorder's cost: the same lockstep run (the main job's pipeline, learning on) with and
//! without `rivals-logger` recording every service, in one benchmark run (each recorded run
//! paired with a run without the recorder just before it), and the throughput it
//! sustained with no loss (MB/s and samples/s), with all topics and without the camera frames;
//! then the recorder's CPU per recorded MB next to this machine's floors for the same bytes
//! (the camera frames of the recording): `memcpy`, the two chunk compressions (lz4 and zstd
//! level 1; recordings are uncompressed by default) and the recorder's delta coder; and the
//! writer's CPU per message for the small services' samples of the recording, against the
//! `mcap` crate's writer on the same messages (alternating rounds).
//!
//! `cargo build --release && cargo bench -p rivals-benches --bench recording`
//! Environment: `RECORDING_TRIALS` (default 100), `RECORDING_ROUNDS` (default 3),
//! `RECORDING_LAYOUTS` (default `sim,lanes`: the six-process main job with `record.toml`, and the
//! lanes layout with `record-lanes.toml`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use rivals_benches::{Steal, env_list, env_or, launch_command, log_line, mean_interval, median};

/// What one launch reported: the sim's and the logger's summary lines, the logger's CPU
/// seconds, the run directory.
struct Launched {
    sim: String,
    logger: String,
    logger_cpu_s: f64,
    dir: PathBuf,
}

fn launch(runs: &Path, file: &str, sets: &[String]) -> Launched {
    let (mut cmd, id) = launch_command(runs, file, sets);
    let out = cmd.output().expect("run rivals");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dir = runs.join(&id);
    let report = std::fs::read_to_string(rivals_node::stats::NodeReport::path(&dir, "logger")).ok().and_then(|t| toml::from_str::<rivals_node::stats::NodeReport>(&t).ok());
    let logger_cpu_s = report.and_then(|r| r.time).map_or(0.0, |t| t.cpu_s);
    Launched { sim: log_line(&dir, "sim", "sim: "), logger: log_line(&dir, "logger", "logger: "), logger_cpu_s, dir }
}

fn field(line: &str, before: &str, after: &str) -> f64 {
    line.split(after).next().and_then(|s| s.rsplit(before).next()).and_then(|v| v.trim().parse().ok()).unwrap_or(0.0)
}

/// Up to `n` camera frames of one channel of a recording, decoded (header + payload).
fn camera_frames(recording: &Path, n: usize) -> Vec<Vec<u8>> {
    let mut r = rivals_recording::Recording::open(recording).expect("open the recording");
    let mut frames = Vec::new();
    r.scan(|m| {
        if m.channel.topic == "camera/passer/omni" && frames.len() < n {
            frames.push(m.data.to_vec());
        }
    });
    frames
}

/// The small services' samples of a recording (not camera frames): topic, log time, publish
/// time, header + payload bytes; up to `n`.
type Small = (String, u64, u64, Vec<u8>);
fn small_samples(recording: &Path, n: usize) -> Vec<Small> {
    let mut r = rivals_recording::Recording::open(recording).expect("open the recording");
    let mut out = Vec::new();
    r.scan(|m| {
        if !m.channel.topic.starts_with("camera/") && rivals_contract::topics::find(&m.channel.topic).is_some() && out.len() < n {
            out.push((m.channel.topic.clone(), m.log_time, m.publish_time, m.data.to_vec()));
        }
    });
    out
}

use rivals_bus::runner::process_cpu_s as cpu_s;

/// CPU ns per message of the recorder's writer (`rivals_recording::Writer`: the batch on the
/// receive path and the writer thread, to the finished file) and of the `mcap` crate's writer
/// (as the recorder used it before, uncompressed 1 MiB chunks) on the same messages, repeated
/// to about 300 000; medians of 5 alternating rounds.
fn writer_floor(samples: &[Small], dir: &Path) {
    if samples.is_empty() {
        println!("  (no small samples in the recording: writer floor not measured)");
        return;
    }
    let topics: Vec<&'static rivals_contract::TopicInfo> = rivals_contract::topics::ALL_TOPICS.iter().filter(|t| samples.iter().any(|s| s.0 == t.name)).collect();
    let header = size_of::<rivals_contract::Header>();
    let repeat = 300_000usize.div_ceil(samples.len());
    let n = (samples.len() * repeat) as f64;
    let path = dir.join("writer-floor.mcap");
    let ours = || {
        let (mut w, ids) = rivals_recording::Writer::create(&path, &topics, rivals_recording::Compression::None).expect("create");
        let chan: Vec<u16> = samples.iter().map(|s| ids[topics.iter().position(|t| t.name == s.0).expect("topic")]).collect();
        let cpu = cpu_s();
        for k in 0..repeat {
            for (i, (_, log, publish, data)) in samples.iter().enumerate() {
                let stamp = rivals_recording::Stamp { channel: chan[i], recv_ns: log + k as u64, publish_ns: *publish, seq: (k * samples.len() + i) as u64 };
                w.write(stamp, &data[..header], &data[header..]).expect("write");
            }
        }
        w.finish(Default::default()).expect("finish");
        (cpu_s() - cpu) * 1e9 / n
    };
    let crate_writer = || {
        let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
        let mut w = mcap::WriteOptions::new().compression(None).chunk_size(Some(1 << 20)).create(file).expect("create");
        let sid = w.add_schema("s", "rivals-layout+json", b"{}").expect("schema");
        let ids: Vec<u16> = topics.iter().map(|t| w.add_channel(sid, t.name, "rivals-raw", &Default::default()).expect("channel")).collect();
        let chan: Vec<u16> = samples.iter().map(|s| ids[topics.iter().position(|t| t.name == s.0).expect("topic")]).collect();
        let cpu = cpu_s();
        for k in 0..repeat {
            for (i, (_, log, publish, data)) in samples.iter().enumerate() {
                let h = mcap::records::MessageHeader { channel_id: chan[i], sequence: (k * samples.len() + i) as u32, log_time: log + k as u64, publish_time: *publish };
                w.write_to_known_channel(&h, data).expect("write");
            }
        }
        w.finish().expect("finish");
        (cpu_s() - cpu) * 1e9 / n
    };
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        a.push(ours());
        b.push(crate_writer());
    }
    let _ = std::fs::remove_file(&path);
    println!(
        "  writer CPU per message, {:.0} small-service samples of the recording ({} bytes on average): ours {:.0} ns (rounds {:.0?}), the mcap crate's writer {:.0} ns (rounds {:.0?})",
        n,
        samples.iter().map(|s| s.3.len()).sum::<usize>() / samples.len(),
        median(&a),
        a,
        median(&b),
        b
    );
}

/// MB/s of `f` over `frames` (repeated for about half a second).
fn throughput(frames: &[Vec<u8>], mut f: impl FnMut(&[u8])) -> f64 {
    let bytes: usize = frames.iter().map(Vec::len).sum();
    let start = Instant::now();
    let mut passes = 0;
    while start.elapsed().as_secs_f64() < 0.5 {
        for fr in frames {
            f(fr);
        }
        passes += 1;
    }
    (bytes * passes) as f64 / 1e6 / start.elapsed().as_secs_f64()
}

fn floors(frames: &[Vec<u8>]) {
    if frames.len() < 2 {
        println!("  (no camera frames in the recording: floors not measured)");
        return;
    }
    let mut dst = vec![0u8; frames[0].len()];
    let memcpy = throughput(frames, |f| {
        dst.resize(f.len(), 0);
        dst.copy_from_slice(f);
        std::hint::black_box(&dst);
    });
    let mut z = zstd::bulk::Compressor::new(1).expect("zstd");
    let zstd1 = throughput(frames, |f| {
        std::hint::black_box(z.compress(f).expect("compress"));
    });
    // The block compressor the chunks' LZ4 frames are made of, into a reused buffer.
    let mut packed = vec![0u8; lz4::block::compress_bound(frames[0].len()).expect("lz4 bound") * 2];
    let lz4 = throughput(frames, |f| {
        std::hint::black_box(lz4::block::compress_to_buffer(f, None, false, &mut packed).expect("compress"));
    });
    let (mut base, mut out) = (Vec::new(), Vec::new());
    let delta = throughput(frames, |f| {
        out.clear();
        rivals_recording::delta::encode(&mut base, f, &mut out);
        std::hint::black_box(&out);
    });
    // What the recorder does with a frame that states where it changed since the one before
    // (the simulated cameras' frames): compare only there. The payload follows the header.
    let header = size_of::<rivals_contract::Header>();
    let (mut base, mut out, mut ranges, mut stated, mut coded) = (Vec::new(), Vec::new(), Vec::new(), 0usize, 0usize);
    let from_changes = throughput(frames, |f| {
        out.clear();
        coded += 1;
        stated += usize::from(rivals_recording::delta::encode_frame(&mut base, &f[header..], &mut ranges, &mut out));
        std::hint::black_box(&out);
    });
    println!(
        "  floors on this machine, one core, over {} recorded 128x128 camera frames: memcpy {memcpy:.0} MB/s, lz4 {lz4:.0} MB/s, zstd level 1 {zstd1:.0} MB/s, the delta coder comparing whole frames {delta:.0} MB/s, and from the frames' stated changes {from_changes:.0} MB/s of frame bytes ({:.0} % of them coded that way)",
        frames.len(),
        100.0 * stated as f64 / coded.max(1) as f64
    );
}

/// A launch file without the recorder, the same graph with it, and the recordings measured on it.
struct Layout {
    name: &'static str,
    plain: &'static str,
    recorded: &'static str,
    cases: Vec<(&'static str, Vec<String>)>,
}

fn main() {
    let trials = env_or("RECORDING_TRIALS", 100);
    let runs = std::env::temp_dir().join(format!("rivals-bench-recording-{}", std::process::id()));
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/");
    let trials_set = format!("run.trials={trials}");
    println!("recorder cost, lockstep main-job pipeline, {trials} trials, seed 1");
    let logger_args = |args: &str| format!("process.logger.args=[{args}]");
    let small = "\"--topics\", \"percept/passer,percept/interceptor,command/passer,command/interceptor,world/ground_truth,world/trial_events\"";
    let every = ("every service, uncompressed (default)", vec![trials_set.clone()]);
    let no_frames = ("all but camera frames, uncompressed (default)", vec![trials_set.clone(), logger_args(small)]);
    // The six-process main job with every compression; the lanes layout (`lanes.toml`, the
    // fastest on two cores) with the defaults.
    let layouts = [
        Layout {
            name: "sim",
            plain: "sim.toml",
            recorded: "record.toml",
            cases: vec![
                every.clone(),
                ("every service, lz4", vec![trials_set.clone(), logger_args("\"--compression\", \"lz4\"")]),
                ("every service, zstd", vec![trials_set.clone(), logger_args("\"--compression\", \"zstd\"")]),
                no_frames.clone(),
                ("all but camera frames, lz4", vec![trials_set.clone(), logger_args(&format!("{small}, \"--compression\", \"lz4\""))]),
            ],
        },
        Layout {
            name: "lanes",
            plain: "lanes.toml",
            recorded: "record-lanes.toml",
            cases: vec![
                every,
                no_frames,
                // The receive floor: the same samples taken off their queues and acknowledged, none written.
                ("all but camera frames, received only (--discard)", vec![trials_set.clone(), logger_args(&format!("{small}, \"--discard\""))]),
            ],
        },
    ];
    let wanted = env_list("RECORDING_LAYOUTS", "sim,lanes");
    if let Some(unknown) = wanted.iter().find(|w| !layouts.iter().any(|l| l.name == w.as_str())) {
        panic!("RECORDING_LAYOUTS: unknown layout {unknown:?} (known: sim, lanes)");
    }
    let layouts: Vec<Layout> = layouts.into_iter().filter(|l| wanted.iter().any(|w| w == l.name)).collect();
    assert!(!layouts.is_empty(), "RECORDING_LAYOUTS is empty: expected a comma-separated list of sim, lanes");
    let cases: Vec<(&Layout, &str, &[String])> = layouts.iter().flat_map(|l| l.cases.iter().map(move |(label, sets)| (l, *label, sets.as_slice()))).collect();

    // Each case runs right after a run without the recorder in its layout, and its cost is the
    // pair's ratio: the host's speed drifts between runs by more than the goals (+-10 % and
    // more), and a case far from its plain run in time would carry that drift. The cases' order
    // turns by one each round; a case's figure is the median of its rounds' ratios, next to their
    // mean with its 95 % interval.
    let rounds = env_or("RECORDING_ROUNDS", 3).max(1) as usize;
    let mut base: Vec<Vec<f64>> = vec![Vec::new(); layouts.len()];
    /// Per round of a case: frames/s, MB/s, samples/s, lost, recorder CPU ms per recorded MB,
    /// MB on disk, frames/s against the plain run just before it, host steal % over the pair.
    type Round = (f64, f64, f64, f64, f64, f64, f64, Option<f64>);
    let mut per_case: Vec<Vec<Round>> = vec![Vec::new(); cases.len()];
    let mut frames = Vec::new();
    let mut small_messages = Vec::new();
    for round in 0..rounds {
        for k in 0..cases.len() {
            let i = (k + round) % cases.len();
            let (layout, _, sets) = cases[i];
            let l = layouts.iter().position(|x| std::ptr::eq(x, layout)).expect("a listed layout");
            let steal = Steal::start();
            let plain = launch(&runs, &format!("{dir}{}", layout.plain), std::slice::from_ref(&trials_set));
            let plain_fps = field(&plain.sim, "(", " frames/s)");
            base[l].push(plain_fps);
            let _ = std::fs::remove_dir_all(&plain.dir);
            let run = launch(&runs, &format!("{dir}{}", layout.recorded), sets);
            let secs = field(&run.sim, "frames in", " s (");
            let mb = field(&run.logger, "(", " MB before");
            if frames.is_empty() && sets.len() == 1 {
                frames = camera_frames(&run.dir.join("recording.mcap"), 300);
                small_messages = small_samples(&run.dir.join("recording.mcap"), 50_000);
            }
            let fps = field(&run.sim, "(", " frames/s)");
            // A recorder that wrote nothing has no cost per MB (NaN, printed as such).
            let per_mb = if mb > 0.0 { 1e3 * run.logger_cpu_s / mb } else { f64::NAN };
            let on_disk = std::fs::metadata(run.dir.join("recording.mcap")).map_or(0.0, |m| m.len() as f64 / 1e6);
            let against = fps / plain_fps.max(1e-9);
            per_case[i].push((fps, mb / secs.max(1e-9), field(&run.logger, "logger:", " samples") / secs.max(1e-9), field(&run.logger, ",", " lost"), per_mb, on_disk, against, steal.percent()));
            let _ = std::fs::remove_dir_all(&run.dir);
        }
    }
    for (l, layout) in layouts.iter().enumerate() {
        let base = &base[l];
        println!("  {} ({} against {}):", layout.name, layout.recorded, layout.plain);
        println!("    without the recorder:        {:.0} frames/s (median of {} runs, one before each recorded run: {base:.0?})", median(base), base.len());
        for ((case_layout, label, _), runs) in cases.iter().zip(&per_case) {
            if !std::ptr::eq(*case_layout, layout) {
                continue;
            }
            let fps = median(&runs.iter().map(|r| r.0).collect::<Vec<_>>());
            let mbs = median(&runs.iter().map(|r| r.1).collect::<Vec<_>>());
            let sps = median(&runs.iter().map(|r| r.2).collect::<Vec<_>>());
            let lost: f64 = runs.iter().map(|r| r.3).sum();
            let cpu = median(&runs.iter().map(|r| r.4).collect::<Vec<_>>());
            let disk = median(&runs.iter().map(|r| r.5).collect::<Vec<_>>());
            let ratios: Vec<f64> = runs.iter().map(|r| r.6).collect();
            let cost = 100.0 * (median(&ratios) - 1.0);
            let (mean, half) = mean_interval(&ratios);
            let interval = half.map_or(String::new(), |h| format!(", mean {:+.0} +- {:.0} %", 100.0 * (mean - 1.0), 100.0 * h));
            let per_round: Vec<String> = ratios.iter().map(|r| format!("{:+.0}", 100.0 * (r - 1.0))).collect();
            let steals: Vec<String> = runs.iter().map(|r| r.7.map_or("?".to_string(), |s| format!("{s:.0}"))).collect();
            let cpu = if cpu.is_finite() { format!("recorder CPU {cpu:.2} ms per recorded MB ({:.0} MB per CPU-second)", 1e3 / cpu.max(1e-9)) } else { "nothing written".to_string() };
            println!(
                "    recording {label:<50} {fps:.0} frames/s ({cost:+.0} % against the run just before it{interval}; rounds [{}] %, host steal [{}] %), {mbs:.0} MB/s and {sps:.0} samples/s sustained, {lost:.0} lost in {} runs; {disk:.1} MB on disk; {cpu}",
                per_round.join(", "),
                steals.join(", "),
                runs.len(),
            );
        }
    }
    println!("  goals: without camera frames at most 5 % slower, every service at most 20 % slower, 0 lost");
    floors(&frames);
    writer_floor(&small_messages, &runs);
    let _ = std::fs::remove_dir_all(&runs);
}
