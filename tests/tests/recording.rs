//! The recorder on real runs: lossless lockstep recording checked against the publishers' own
//! counters, an independent reader (the Python `mcap` package), a recorder killed mid-run,
//! and truncated or corrupt files.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use rivals_tests::{Scratch, assert_nothing_left, logged_pids, rivals, unique_run_id, wait_until};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs `record.toml`; returns the run directory and the launcher's output.
fn record(s: &Scratch, trials: u32) -> (PathBuf, String) {
    let id = unique_run_id("rec");
    let file = launch_file("record.toml");
    let out = rivals(s, &["launch", &file, "--run-id", &id, "--set", &format!("run.trials={trials}")]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    (dir, text)
}

/// The pid of process `name` of the run in `dir`, from the launcher's start line in its log.
fn pid_of(dir: &Path, name: &str) -> i32 {
    let log = std::fs::read_to_string(dir.join("logs").join(format!("{name}.log"))).unwrap_or_else(|e| panic!("{name}.log: {e}"));
    log.split("(pid ").nth(1).and_then(|r| r.split(',').next()).and_then(|p| p.trim().parse().ok()).unwrap_or_else(|| panic!("no pid in {name}.log: {log}"))
}

fn info_json(s: &Scratch, file: &Path) -> (Option<i32>, serde_json::Value) {
    let out = rivals(s, &["log", "info", file.to_str().unwrap(), "--json"]);
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    (out.status.code(), v)
}

fn count(info: &serde_json::Value, topic: &str) -> u64 {
    info["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic).map_or(0, |c| c["messages"].as_u64().unwrap())
}

/// A number that follows `key` in the line of `output` that contains `line_has`.
fn number_after(output: &str, line_has: &str, key: &str) -> u64 {
    let line = output.lines().find(|l| l.contains(line_has)).unwrap_or_else(|| panic!("no line with {line_has:?} in {output}"));
    let rest = line.split(key).nth(1).unwrap_or_else(|| panic!("no {key:?} in {line}"));
    rest.trim().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

/// The percepts a perception process (its output prefix) says it published.
fn percepts_of(output: &str, prefix: &str) -> u64 {
    let line = output.lines().find(|l| l.contains(prefix) && l.contains("percepts published")).unwrap_or_else(|| panic!("no percept count of {prefix:?} in {output}"));
    let rest = line.split("perception: ").nth(1).unwrap_or_else(|| panic!("no count in {line}"));
    rest.split(' ').next().and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("no count in {line}"))
}

#[test]
fn a_lockstep_recording_holds_every_published_sample_without_gaps() {
    let s = Scratch::new("record");
    let (dir, out) = record(&s, 3);
    let file = dir.join("recording.mcap");
    let (code, info) = info_json(&s, &file);
    assert_eq!(code, Some(0), "complete file: {info}");
    assert_eq!(info["complete"], true);
    // The publishers' own counters, from their final lines.
    let frames = number_after(&out, "frames in", "trials, ");
    let percepts: u64 = ["[perception-passer] ", "[perception-interceptor] "].iter().map(|p| percepts_of(&out, p)).sum();
    let trials = number_after(&out, "frames in", "[sim] ");
    for cam in ["camera/passer/front", "camera/passer/omni", "camera/interceptor/front", "camera/interceptor/omni"] {
        assert_eq!(count(&info, cam), frames, "{cam}");
    }
    assert_eq!(count(&info, "world/ground_truth"), frames);
    // The simulated cameras state where each frame changed since the one before, so the
    // recorder read every frame but each camera's first only there.
    let from_changes = number_after(&out, "camera frames read only where they changed", "delta coding; ");
    assert_eq!(from_changes, 4 * frames - 4, "{out}");
    assert_eq!(count(&info, "percept/passer") + count(&info, "percept/interceptor"), percepts);
    for agent in ["passer", "interceptor"] {
        let line = out.lines().find(|l| l.starts_with(&format!("[{agent}] ")) && l.contains("percepts lost")).unwrap_or_else(|| panic!("no final line of {agent} in {out}"));
        let answered = number_after(line, "percepts lost", "trials, ");
        assert_eq!(count(&info, &format!("command/{agent}")), answered, "command/{agent}");
    }
    assert_eq!(count(&info, "world/trial_events"), 2 * trials + 1, "start + end per trial, and the run end");
    for c in info["channels"].as_array().unwrap() {
        assert_eq!(c["missing"], 0, "no sequence gap: {c}");
        if c["topic"] != "rivals/gaps" {
            assert_eq!(c["first_seq"], 0, "from the first sample: {c}");
            assert_eq!(c["last_seq"].as_u64().unwrap() + 1, c["messages"].as_u64().unwrap(), "{c}");
        }
    }
    assert_eq!(count(&info, "rivals/gaps"), 0);

    // Decoding with the schema in the file.
    let echo = rivals(&s, &["log", "echo", file.to_str().unwrap(), "--topic", "world/trial_events", "--limit", "1"]);
    let line = String::from_utf8_lossy(&echo.stdout);
    assert!(line.contains("kind=start") && line.contains("outcome=none") && line.contains("trial=1") && line.contains("seq=0"), "{line}");
    let export = rivals(&s, &["log", "export", file.to_str().unwrap(), "--format", "csv", "--out", s.path.join("csv").to_str().unwrap()]);
    assert!(export.status.success());
    let csv = std::fs::read_to_string(s.path.join("csv").join("command_passer.csv")).unwrap();
    assert!(csv.starts_with("log_time_ns,frame,seq,publish_ns,origin_ns"), "{}", &csv[..100]);
    assert_eq!(csv.lines().count() as u64, count(&info, "command/passer") + 1);
    // JSON keeps integers integers, and nanosecond timestamps exact (all 64 bits).
    let json_out = s.path.join("commands.jsonl");
    let export = rivals(&s, &["log", "export", file.to_str().unwrap(), "--format", "json", "--topic", "command/passer", "--out", json_out.to_str().unwrap()]);
    assert!(export.status.success(), "{}", String::from_utf8_lossy(&export.stderr));
    let first_json: serde_json::Value = serde_json::from_str(std::fs::read_to_string(&json_out).unwrap().lines().next().unwrap()).unwrap();
    assert!(first_json["header"]["seq"].is_u64() && first_json["payload"]["agent"].is_u64(), "{first_json}");
    assert!(first_json["payload"]["vx"].is_f64(), "{first_json}");
    let first_csv: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(first_json["header"]["publish_ns"].as_u64().unwrap().to_string(), first_csv[3], "publish_ns is exact in both exports");
    let plot = rivals(&s, &["log", "plot", file.to_str().unwrap(), "--out", s.path.join("plots").to_str().unwrap()]);
    assert!(plot.status.success(), "{}", String::from_utf8_lossy(&plot.stderr));
    assert!(s.path.join("plots").join("latency.png").exists() && s.path.join("plots").join("success_rates.png").exists());

    // An independent reader agrees on every count.
    let py = python_with_mcap();
    let out = Command::new(&py.0).env("PYTHONPATH", &py.1).arg(concat!(env!("CARGO_MANIFEST_DIR"), "/python/count_mcap.py")).arg(&file).output().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["has_summary"], true);
    for c in info["channels"].as_array().unwrap() {
        let topic = c["topic"].as_str().unwrap();
        assert_eq!(v["counts"][topic].as_u64().unwrap_or(0), c["messages"].as_u64().unwrap(), "python mcap vs rivals on {topic}");
    }
    assert_eq!(v["schemas"]["command/passer"][0], "rivals/Command/v1");
    assert_eq!(v["schemas"]["command/passer"][1], "rivals-layout+json");

    // The Foxglove export: JSON telemetry with JSON Schemas, camera frames as RawImage.
    let fox = s.path.join("foxglove.mcap");
    let r = rivals(&s, &["log", "export", file.to_str().unwrap(), "--format", "foxglove", "--out", fox.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let out = Command::new(&py.0).env("PYTHONPATH", &py.1).arg(concat!(env!("CARGO_MANIFEST_DIR"), "/python/check_foxglove.py")).arg(&fox).output().expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let counts: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(counts["camera/passer/omni"].as_u64().unwrap(), frames);
    assert_eq!(counts["command/interceptor"].as_u64(), Some(count(&info, "command/interceptor")));
    // The log tools read any valid MCAP file, the export too: channels listed, rivals-only checks
    // skipped with a note, nothing absurd, and a plot that has nothing to draw says so.
    let info = rivals(&s, &["log", "info", fox.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert_eq!(info.status.code(), Some(0), "{text}{}", String::from_utf8_lossy(&info.stderr));
    assert!(text.contains("another tool") && text.contains("camera/passer/omni") && text.contains("gaps: none"), "{text}");
    let plot = rivals(&s, &["log", "plot", fox.to_str().unwrap(), "--out", s.path.join("fox-plots").to_str().unwrap()]);
    assert_eq!(plot.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&plot.stderr).contains("nothing to plot"), "{}", String::from_utf8_lossy(&plot.stderr));
}

/// A recorder of no per-frame service (the trial events alone) still acknowledges: the source
/// runs more frames than its lag ahead of the recorder and ends, with every event recorded.
#[test]
fn a_recorder_of_the_trial_events_alone_keeps_a_lockstep_run_going() {
    let s = Scratch::new("record-events");
    let id = unique_run_id("recev");
    let file = launch_file("record.toml");
    let logger = "process.logger.args=[\"--topics\", \"world/trial_events\"]";
    let out = rivals(&s, &["launch", &file, "--run-id", &id, "--set", "run.trials=20", "--set", logger]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    let frames = number_after(&text, "frames in", "trials, ");
    let lag = rivals_contract::topics::recorder_lag([rivals_contract::topics::TRIAL_EVENTS.name]);
    assert!(frames > 2 * lag, "more frames than twice the recorder's lag ({lag}): {frames}");
    let (code, info) = info_json(&s, &dir.join("recording.mcap"));
    assert_eq!(code, Some(0), "complete file: {info}");
    assert_eq!(count(&info, "world/trial_events"), 2 * 20 + 1, "start + end per trial, and the run end");
    assert_eq!(info["channels"].as_array().unwrap().iter().filter(|c| c["topic"] != "rivals/gaps").count(), 1, "{info}");
}

/// `--discard` receives and acknowledges what a recording would, and writes none of it: the
/// same samples counted, 0 lost, a complete file without messages.
#[test]
fn a_discarding_recorder_receives_what_a_recording_would_and_writes_none() {
    let s = Scratch::new("record-discard");
    let topics = "percept/passer,percept/interceptor,command/passer,command/interceptor,world/ground_truth,world/trial_events";
    let run = |discard: bool| {
        let id = unique_run_id(if discard { "discard" } else { "kept" });
        let logger = format!("process.logger.args=[\"--topics\", \"{topics}\"{}]", if discard { ", \"--discard\"" } else { "" });
        let out = rivals(&s, &["launch", &launch_file("record.toml"), "--run-id", &id, "--set", "run.trials=20", "--set", &logger]);
        let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{text}");
        let dir = s.path.join("runs").join(&id);
        assert_nothing_left(&id, &logged_pids(&dir));
        let log = std::fs::read_to_string(dir.join("logs").join("logger.log")).unwrap();
        let line = log.lines().rev().find(|l| l.starts_with("logger: ")).unwrap_or_else(|| panic!("no summary line: {log}")).to_string();
        (dir, line)
    };
    let (kept_dir, kept) = run(false);
    let (dir, discarded) = run(true);
    let samples = |line: &str| number_after(line, " samples", "logger: ");
    assert!(discarded.contains("received and discarded") && discarded.contains(", 0 lost"), "{discarded}");
    assert_eq!(samples(&discarded), samples(&kept), "the same samples taken: {discarded} / {kept}");
    let (code, info) = info_json(&s, &dir.join("recording.mcap"));
    assert_eq!(code, Some(0), "a complete file: {info}");
    for t in topics.split(',') {
        assert_eq!(count(&info, t), 0, "{t}: {info}");
    }
    let (_, kept_info) = info_json(&s, &kept_dir.join("recording.mcap"));
    assert!(count(&kept_info, "percept/passer") > 0, "{kept_info}");
}

/// `python3` with the independent MCAP reader, a test prerequisite the README names and
/// `.ci/run` installs (`python3 -m pip install mcap`). The tests install nothing themselves.
fn python_with_mcap() -> (String, String) {
    let ok = Command::new("python3").args(["-c", "import mcap"]).status().is_ok_and(|s| s.success());
    assert!(ok, "the Python package `mcap` is missing: `python3 -m pip install mcap` (README, test prerequisites)");
    ("python3".into(), std::env::var("PYTHONPATH").unwrap_or_default())
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_readable_file() {
    let s = Scratch::new("kill");
    let id = unique_run_id("kill");
    let file = launch_file("record.toml");
    let mut child = Command::new(rivals_tests::bin("rivals")).args(["launch", &file, "--quiet", "--run-id", &id, "--set", "run.trials=2000"]).current_dir(&s.path).spawn().unwrap();
    let dir = s.path.join("runs").join(&id);
    let mcap = dir.join("recording.mcap");
    // A few chunks are on disk: then kill the recorder, as a crash would.
    assert!(wait_until(Duration::from_secs(60), || mcap.metadata().is_ok_and(|m| m.len() > 3_000_000)), "the recording grew");
    let pid = pid_of(&dir, "logger");
    // SAFETY: plain kill(2) on the recorder's pid.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run fails when its recorder dies");
    assert_nothing_left(&id, &logged_pids(&dir));
    let (code, info) = info_json(&s, &mcap);
    assert_eq!(code, Some(3), "incomplete: {info}");
    assert_eq!(info["complete"], false);
    assert!(info["status"].as_str().unwrap().contains("cut short"), "{info}");
    assert!(count(&info, "command/passer") > 10, "what was written is read: {info}");
}

/// Two recorders (the camera frames in one file, the rest in the run's recording): the source
/// paces itself on the one furthest behind. The camera recorder is held stopped (SIGSTOP) for a
/// second mid-run, time in which a source paced on the other recorder would run thousands of
/// frames past the camera recorder's queue; both recordings still hold every sample.
#[test]
fn with_two_recorders_the_source_waits_for_the_one_behind() {
    let s = Scratch::new("record-two");
    let id = unique_run_id("rec2");
    let cameras = s.path.join("cameras.mcap");
    let graph = format!(
        "include = [{:?}]\n\n[run]\ntrials = 60\n\n[[process]]\nname = \"logger\"\nexe = \"rivals-logger\"\n\
         args = [\"--topics\", \"percept/passer,percept/interceptor,command/passer,command/interceptor,world/ground_truth,world/trial_events\"]\n\n\
         [[process]]\nname = \"frames\"\nexe = \"rivals-logger\"\n\
         args = [\"--topics\", \"camera/passer/front,camera/passer/omni,camera/interceptor/front,camera/interceptor/omni\", \"--out\", {:?}]\n",
        launch_file("sim.toml"),
        cameras.display().to_string()
    );
    let file = s.write("two.toml", &graph);
    let child = Command::new(rivals_tests::bin("rivals"))
        .args(["launch", file.to_str().unwrap(), "--run-id", &id])
        .current_dir(&s.path)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let dir = s.path.join("runs").join(&id);
    assert!(wait_until(Duration::from_secs(60), || cameras.metadata().is_ok_and(|m| m.len() > 500_000)), "the camera recording grew");
    let pid = pid_of(&dir, "frames");
    // SAFETY: plain kill(2) on the camera recorder's pid.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    // The stimulus, not a synchronisation: the recorder stays stopped for this long.
    std::thread::sleep(Duration::from_secs(1));
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let out = child.wait_with_output().unwrap();
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert_nothing_left(&id, &logged_pids(&dir));
    let frames = number_after(&text, "frames in", "trials, ");
    for (file, topics) in
        [(cameras.clone(), &["camera/passer/front", "camera/passer/omni", "camera/interceptor/front", "camera/interceptor/omni"][..]), (dir.join("recording.mcap"), &["world/ground_truth"][..])]
    {
        let (code, info) = info_json(&s, &file);
        assert_eq!(code, Some(0), "complete: {info}");
        for topic in topics {
            assert_eq!(count(&info, topic), frames, "{topic}: {info}");
        }
        for c in info["channels"].as_array().unwrap() {
            assert_eq!(c["missing"], 0, "no sequence gap: {c}");
        }
    }
}

/// A recorder restarted alone, in a run without recovery states: the source was waiting for it,
/// so the new one acknowledges the frame of its first drain request and the run goes on. It
/// records into a file of its own (`cameras.restart-1.mcap`), reporting the samples before it
/// subscribed as lost; what the first one wrote stays readable.
#[test]
fn a_recorder_restarted_alone_lets_the_run_go_on_and_keeps_the_first_file() {
    let s = Scratch::new("record-restart");
    let id = unique_run_id("recrs");
    let graph = format!(
        "include = [{:?}]\n\n[run]\ntrials = 30\nrecovery_every = 0\n\n[[process]]\nname = \"frames\"\nexe = \"rivals-logger\"\n\
         args = [\"--topics\", \"camera/passer/omni,world/ground_truth\", \"--out\", \"${{run_dir}}/cameras.mcap\"]\n\
         restart = \"on-failure\"\nmax_restarts = 1\nenv = {{ RIVALS_FAULT_KILL_AT_FRAME = \"1500\" }}\n",
        launch_file("sim.toml")
    );
    let file = s.write("restart.toml", &graph);
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(text.contains("process \"frames\" killed by signal 9"), "{text}");
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    let frames = number_after(&text, "frames in", "trials, ");
    let (code, first) = info_json(&s, &dir.join("cameras.mcap"));
    assert_eq!(code, Some(3), "the killed recorder's file is cut short, and read: {first}");
    let before = count(&first, "camera/passer/omni");
    assert!(before > 0, "{first}");
    let (code, second) = info_json(&s, &dir.join("cameras.restart-1.mcap"));
    assert_eq!(code, Some(0), "complete: {second}");
    let after = count(&second, "camera/passer/omni");
    let channel = second["channels"].as_array().unwrap().iter().find(|c| c["topic"] == "camera/passer/omni").unwrap().clone();
    assert!(after > 0 && after < frames, "{second}");
    // It starts where the run was when it subscribed and misses nothing after that.
    let (first_seq, last_seq) = (channel["first_seq"].as_u64().unwrap(), channel["last_seq"].as_u64().unwrap());
    assert!(first_seq > 0 && last_seq - first_seq + 1 == after, "{channel}");
    let line = text.lines().find(|l| l.contains("cameras.restart-1.mcap")).unwrap_or_else(|| panic!("no final line of the second recorder: {text}"));
    assert!(line.contains(&format!("{} lost (gaps are recorded in the file)", 2 * first_seq)), "the samples before it subscribed are reported lost: {line}");
}

#[test]
fn truncated_and_corrupt_recordings_give_clear_errors_and_what_could_be_read() {
    let s = Scratch::new("corrupt");
    let (dir, _) = record(&s, 2);
    let bytes = std::fs::read(dir.join("recording.mcap")).unwrap();
    // Truncated in the middle.
    let cut = s.write("cut.mcap", "");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (code, info) = info_json(&s, &cut);
    assert_eq!(code, Some(3));
    assert!(info["status"].as_str().unwrap().contains("cut short") || info["status"].as_str().unwrap().contains("damaged"), "{info}");
    // Corrupt bytes in the middle of the data are found.
    let corrupt_at = |at: usize| {
        let mut bad = bytes.clone();
        for b in &mut bad[at..(at + 64).min(bytes.len())] {
            *b ^= 0xa5;
        }
        let path = s.write("corrupt.mcap", "");
        std::fs::write(&path, &bad).unwrap();
        rivals(&s, &["log", "info", path.to_str().unwrap()])
    };
    let out = corrupt_at(bytes.len() / 2);
    let (text, err) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(3), "{text}{err}");
    assert!(text.contains("damaged") || text.contains("cut short"), "{:?}: {text}{err}", out.status);
    // Wherever the damage is, the reader reports it: no panic, no abort on a corrupt length.
    for k in 1..60 {
        let out = corrupt_at(bytes.len() * k / 60);
        let text = String::from_utf8_lossy(&out.stdout);
        match out.status.code() {
            Some(3) => assert!(text.contains("damaged") || text.contains("cut short"), "{text}"),
            Some(0 | 2) => {}
            other => panic!("corrupt at {}/60 of the file: exit {other:?}: {text}{}", k, String::from_utf8_lossy(&out.stderr)),
        }
    }
    // Not a recording at all.
    let junk = s.write("junk.mcap", "this is not an mcap file");
    let out = rivals(&s, &["log", "info", junk.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("junk.mcap: not an MCAP file"));
    // A topic that is not in the file.
    let out = rivals(&s, &["log", "echo", dir.join("recording.mcap").to_str().unwrap(), "--topic", "nope"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no messages on \"nope\""));
}

/// Payload bytes (after the 40-byte header) of every message of `topic`, in order.
fn payloads(file: &Path, topic: &str) -> Vec<Vec<u8>> {
    let mut rec = rivals_recording::Recording::open(file).unwrap();
    let mut out = Vec::new();
    rec.scan(|m| {
        if m.channel.topic == topic {
            out.push(m.data[40..].to_vec());
        }
    });
    assert!(rec.complete(), "{}", file.display());
    out
}

/// A launch file that replays `topics` of `file` into `consumer`, recording `record`.
fn replay_launch(s: &Scratch, name: &str, file: &Path, topics: &str, pace: &str, consumer: (&str, &[&str]), record: &str) -> PathBuf {
    let args = consumer.1.iter().map(|a| format!("{a:?}")).collect::<Vec<_>>().join(", ");
    s.write(
        name,
        &format!(
            "[run]\nmode = \"lockstep\"\nseed = 1\n\n[[process]]\nname = \"replay\"\nexe = \"rivals-replay\"\nargs = [\"--file\", {:?}, \"--topics\", \"{topics}\", \"--pace-on\", \"{pace}\"]\n\n\
             [[process]]\nname = \"consumer\"\nexe = \"{}\"\nargs = [{args}]\n\n[[process]]\nname = \"logger\"\nexe = \"rivals-logger\"\nargs = [\"--topics\", \"{record},world/trial_events\"]\n",
            file.display().to_string(),
            consumer.0
        ),
    )
}

fn launch_ok(s: &Scratch, file: &Path) -> PathBuf {
    let id = unique_run_id("replay");
    let out = rivals(s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    dir.join("recording.mcap")
}

#[test]
fn replaying_a_recording_reproduces_perception_and_the_learner_byte_for_byte() {
    let s = Scratch::new("replay");
    let (dir, _) = record(&s, 3);
    let original = dir.join("recording.mcap");
    // Camera frames into perception: the same percepts.
    let cams = "camera/passer/front,camera/passer/omni,camera/interceptor/front,camera/interceptor/omni,world/trial_events";
    let lf = replay_launch(&s, "perception.toml", &original, cams, "percept/passer,percept/interceptor", ("rivals-perception", &[]), "percept/passer,percept/interceptor");
    let replayed = launch_ok(&s, &lf);
    for topic in ["percept/passer", "percept/interceptor"] {
        let (a, b) = (payloads(&original, topic), payloads(&replayed, topic));
        assert!(!a.is_empty());
        assert!(a == b, "{topic}: {} recorded, {} replayed, first difference at {:?}", a.len(), b.len(), a.iter().zip(&b).position(|(x, y)| x != y));
    }
    // Percepts and trial events into a learner started from the run's seed: the same commands.
    let agent = ["--role", "passer", "--policy", "learn", "--actions", "macro", "--modules", "2"];
    let lf = replay_launch(&s, "agent.toml", &original, "percept/passer,world/trial_events", "command/passer", ("rivals-agent", &agent), "command/passer");
    let replayed = launch_ok(&s, &lf);
    let (a, b) = (payloads(&original, "command/passer"), payloads(&replayed, "command/passer"));
    assert!(!a.is_empty());
    assert!(a == b, "{} recorded, {} replayed, first difference at {:?}", a.len(), b.len(), a.iter().zip(&b).position(|(x, y)| x != y));
}

#[test]
fn a_running_run_can_be_inspected_without_disturbing_it() {
    let s = Scratch::new("inspect");
    let id = unique_run_id("live");
    let file = launch_file("sim.toml");
    // A base of its own: `latest` and `ps` see this test's run only (short: iceoryx2's socket
    // paths under it are limited).
    let ipc = std::env::temp_dir().join(format!("rvi{}", std::process::id()));
    let tool = |args: &[&str]| Command::new(rivals_tests::bin("rivals")).args(args).env(rivals_bus::ENV_IPC_BASE, &ipc).current_dir(&s.path).output().unwrap();
    let mut child = Command::new(rivals_tests::bin("rivals"))
        .args(["launch", &file, "--quiet", "--run-id", &id, "--set", "run.mode=\"realtime\"", "--set", "run.trials=100000"])
        .env(rivals_bus::ENV_IPC_BASE, &ipc)
        .current_dir(&s.path)
        .spawn()
        .unwrap();
    // The run is up once its commands flow.
    let up = wait_until(Duration::from_secs(30), || {
        let out = tool(&["hz", "--run", &id, "command/passer", "--seconds", "1"]);
        String::from_utf8_lossy(&out.stdout).lines().any(|l| l.contains("command/passer:") && !l.contains(": 0 Hz"))
    });
    assert!(up, "the realtime run publishes commands");
    let topics = String::from_utf8_lossy(&tool(&["topics", "--run", "latest"]).stdout).to_string();
    let row = topics.lines().find(|l| l.starts_with("command/passer")).unwrap_or_else(|| panic!("{topics}"));
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cols[1], "rivals/Command/v1", "{row}");
    assert_eq!(cols[2], "1", "one publisher: {row}");
    let rate: f64 = cols[4].parse().unwrap();
    assert!((20.0..=40.0).contains(&rate), "about 30 samples/s: {row}");
    assert!(!topics.contains("rivals-test"), "no internal services: {topics}");
    let echo = String::from_utf8_lossy(&tool(&["echo", "--run", &id, "percept/interceptor", "--count", "2"]).stdout).to_string();
    assert_eq!(echo.lines().filter(|l| l.contains("frame=") && l.contains("state_macro=") && l.contains("agent=interceptor")).count(), 2, "{echo}");
    let lat = String::from_utf8_lossy(&tool(&["latency", "--run", &id, "--seconds", "1"]).stdout).to_string();
    assert!(lat.contains("camera frame published -> command published: p50"), "{lat}");
    let ps = String::from_utf8_lossy(&tool(&["ps"]).stdout).to_string();
    let line = ps.lines().find(|l| l.starts_with(&id)).unwrap_or_else(|| panic!("{ps}"));
    assert!(line.contains("realtime") && line.contains(&format!("{}", child.id())), "{line}");
    let bad = tool(&["topics", "--run", "no-such-run"]);
    assert_eq!(bad.status.code(), Some(2));
    // Publishing by hand: a single-writer topic of the graph is refused, even forced while its
    // writer holds it; another topic goes out and is received.
    let refused = tool(&["pub", "--run", "latest", "command/passer", "vx=0.1", "agent=passer"]);
    assert!(refused.status.code() == Some(2) && String::from_utf8_lossy(&refused.stderr).contains("process \"passer\" of run"), "{}", String::from_utf8_lossy(&refused.stderr));
    let forced = tool(&["pub", "--run", "latest", "command/passer", "vx=0.1", "agent=passer", "--force"]);
    assert!(forced.status.code() == Some(2) && String::from_utf8_lossy(&forced.stderr).contains("another process of this run already publishes it"), "{}", String::from_utf8_lossy(&forced.stderr));
    let unknown = tool(&["pub", "--run", "latest", "log/ack", "nope=1"]);
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("rivals/Ack/v1 has no field \"nope\" (fields: frame, samples)"), "{}", String::from_utf8_lossy(&unknown.stderr));
    let mut listener = Command::new(rivals_tests::bin("rivals"))
        .args(["echo", "--run", &id, "log/ack", "--count", "1"])
        .env(rivals_bus::ENV_IPC_BASE, &ipc)
        .current_dir(&s.path)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let listening = wait_until(Duration::from_secs(20), || {
        let t = String::from_utf8_lossy(&tool(&["topics", "--run", &id]).stdout).to_string();
        t.lines().any(|l| l.starts_with("log/ack") && l.split_whitespace().nth(3).is_some_and(|n| n != "0"))
    });
    assert!(listening, "the echo subscribed to log/ack");
    let sent = tool(&["pub", "--run", "latest", "log/ack", "samples=3", "--frame", "9"]);
    assert!(sent.status.success(), "{}", String::from_utf8_lossy(&sent.stderr));
    // Bounded: a sample that never arrives fails the test instead of hanging it.
    let done = wait_until(Duration::from_secs(30), || listener.try_wait().is_ok_and(|s| s.is_some()));
    if !done {
        let _ = listener.kill();
    }
    let heard = String::from_utf8_lossy(&listener.wait_with_output().unwrap().stdout).to_string();
    assert!(done, "the echo never received the published sample: {heard}");
    assert!(heard.contains("frame=9") && heard.contains("samples=3"), "{heard}");
    // Live tools that wait for more than the run gives end with it.
    let waiting: Vec<std::process::Child> = [vec!["echo", "--run", &id, "world/trial_events", "--count", "1000000"], vec!["hz", "--run", &id, "command/passer", "--seconds", "100000"]]
        .iter()
        .map(|a| {
            Command::new(rivals_tests::bin("rivals"))
                .args(a)
                .env(rivals_bus::ENV_IPC_BASE, &ipc)
                .current_dir(&s.path)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let stop = tool(&["stop", "latest"]);
    assert!(stop.status.success() && String::from_utf8_lossy(&stop.stdout).contains(&format!("run {id} stopped")), "{}", String::from_utf8_lossy(&stop.stderr));
    assert_eq!(child.wait().unwrap().code(), Some(143), "stopped as by SIGTERM");
    for w in waiting {
        let out = w.wait_with_output().unwrap();
        let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success() && stdout.trim_end().ends_with("run ended"), "{stdout}{stderr}");
        assert!(!stderr.contains("iceoryx2") && !stdout.contains(": 0 Hz"), "{stdout}{stderr}");
    }
    assert!(String::from_utf8_lossy(&tool(&["ps"]).stdout).contains("no live runs"));
    assert_nothing_left(&id, &logged_pids(&s.path.join("runs").join(&id)));
    assert!(!ipc.join(&id).exists(), "the run's root under its base is gone");
    let _ = std::fs::remove_dir(&ipc);
}
