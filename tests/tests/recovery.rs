//! Fault injection: `kill -9` of any one process of a lockstep run, at a seeded random frame,
//! and the run still ends with exactly the results of the uncrashed run (the learners' digests,
//! `trials.csv`, `learning_curve.csv`, the agents' records), and leaves nothing behind.

use std::sync::OnceLock;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use rivals_tests::{Scratch, assert_nothing_left, bin, logged_pids, rivals, unique_run_id, wait_until};

const TRIALS: u32 = 16;

/// The main job's graph (`sim.toml`, six processes).
const MAIN: &str = "sim.toml";
/// The main job with each robot's lane in one process (`lanes.toml`): the same results.
const LANES: &str = "lanes.toml";

/// The main job (two learning agents) in the shipped `layout`, plus a recorder of the small
/// services, in lockstep.
fn graph(layout: &str) -> String {
    let path = format!("{}/../launch/{layout}", env!("CARGO_MANIFEST_DIR"));
    let main = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    format!("{main}\n[[process]]\nname = \"logger\"\nexe = \"rivals-logger\"\nargs = [\"--topics\", \"world/trial_events,percept/passer,percept/interceptor,command/passer,command/interceptor\"]\n")
}

/// What a run must reproduce.
#[derive(Debug, PartialEq, Eq)]
struct Results {
    digests: Vec<String>,
    files: Vec<(String, String)>,
    /// The recording, read as one across its segments: per service, every sample's header
    /// (without its sequence number and times, which a restart changes) and payload.
    recording: std::collections::BTreeMap<String, Vec<Vec<u8>>>,
}

/// The run's recording as [`Results::recording`]; it must be whole.
fn recording(dir: &Path) -> std::collections::BTreeMap<String, Vec<Vec<u8>>> {
    let mut rec = rivals_recording::Recording::open(&dir.join("recording.mcap")).expect("recording.mcap");
    let mut samples: std::collections::BTreeMap<String, Vec<Vec<u8>>> = Default::default();
    rec.scan(|m| {
        if m.channel.topic != rivals_recording::GAP_TOPIC {
            let mut data = m.data.to_vec();
            // Keep the frame (bytes 0..8) and the layout version; blank seq, publish and origin time.
            data[8..32].fill(0);
            samples.entry(m.channel.topic.clone()).or_default().push(data);
        }
    });
    assert!(rec.complete(), "{}: {:?}", dir.display(), rec.damage);
    samples
}

/// The launcher's arguments for run `id` of the graph in `layout`, with the commands
/// `command_delay` frames late.
fn launch_args(s: &Scratch, id: &str, command_delay: u32, layout: &str) -> Vec<String> {
    let file = s.write("run.toml", &graph(layout));
    let trials = format!("run.trials={TRIALS}");
    let delay = format!("run.command_delay={command_delay}");
    vec!["launch".to_string(), file.display().to_string(), "--run-id".into(), id.to_string(), "--set".into(), trials, "--set".into(), "run.recovery_every=4".into(), "--set".into(), delay]
}

/// What the run in `dir` produced, with the agents' final summary lines from `stdout`.
fn results(dir: &Path, stdout: &str) -> Results {
    // The final summary lines of the agents (a stopped incarnation says so and does not count).
    let mut digests: Vec<String> = stdout.lines().filter(|l| l.contains("digest") && !l.contains("(stopped)")).map(|l| l.split("digest ").nth(1).unwrap_or(l).to_string()).collect();
    digests.sort();
    assert_eq!(digests.len(), 2, "{stdout}");
    let files = ["trials.csv", "learning_curve.csv", "agents/passer.trials.csv", "agents/interceptor.trials.csv"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))))
        .collect();
    Results { digests, files, recording: recording(dir) }
}

/// How a fault takes a process out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    /// `kill -9`.
    Kill,
    /// `kill -STOP`: frozen, found by the health check (2 s here).
    Freeze,
}

/// The restart cause a fault leaves in the summary.
fn cause(fault: Fault) -> &'static str {
    match fault {
        Fault::Kill => "killed by signal 9",
        Fault::Freeze => "hung: no progress (heartbeat) for 2 s, killed",
    }
}

/// Runs the graph in `layout`, with `kill` = (process, frame) made to SIGKILL (or SIGSTOP)
/// itself once; returns the results and the launcher's stderr.
fn run_in(layout: &str, s: &Scratch, kill: Option<(&str, u64)>, fault: Fault, command_delay: u32) -> (Results, String) {
    let id = unique_run_id("ft");
    let mut args = launch_args(s, &id, command_delay, layout);
    if let Some((p, frame)) = kill {
        let var = match fault {
            Fault::Kill => "RIVALS_FAULT_KILL_AT_FRAME",
            Fault::Freeze => "RIVALS_FAULT_STOP_AT_FRAME",
        };
        for set in [format!("process.{p}.restart=\"on-failure\""), format!("process.{p}.max_restarts=1"), format!("process.{p}.env={{{var}=\"{frame}\"}}"), format!("process.{p}.health_timeout_s=2.0")]
        {
            args.extend(["--set".into(), set]);
        }
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = rivals(s, &refs);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout).to_string(), String::from_utf8_lossy(&out.stderr).to_string());
    assert!(out.status.success(), "{kill:?}\n{stdout}\n{stderr}");
    let dir = s.path.join("runs").join(&id);
    let results = results(&dir, &stdout);
    if let Some((p, _)) = kill {
        let summary = std::fs::read_to_string(dir.join("summary.toml")).unwrap();
        assert!(summary.contains(&format!("[processes.{p}]\nrestarts = 1")), "{summary}");
        assert!(summary.contains(&format!("restart_causes = [\"{}\"]", cause(fault))) && summary.contains("[[rewinds]]"), "{summary}");
        let segments = std::fs::read_dir(&dir).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("recording.after-trial-")).count();
        assert_eq!(segments, 1, "the restarted run records a second segment");
        // `rivals log info` reads the two segments as one whole recording.
        let info = rivals(s, &["log", "info", dir.join("recording.mcap").to_str().unwrap()]);
        let text = String::from_utf8_lossy(&info.stdout);
        assert!(info.status.success() && text.contains("2 segments"), "{text}{}", String::from_utf8_lossy(&info.stderr));
    }
    assert_nothing_left(&id, &logged_pids(&dir));
    (results, stderr)
}

/// [`run_in`] the main job's graph.
fn run_with(s: &Scratch, kill: Option<(&str, u64)>, fault: Fault, command_delay: u32) -> (Results, String) {
    run_in(MAIN, s, kill, fault, command_delay)
}

/// [`run_with`] a `kill -9`.
fn run(s: &Scratch, kill: Option<(&str, u64)>) -> (Results, String) {
    run_with(s, kill, Fault::Kill, 0)
}

fn reference() -> &'static Results {
    static REFERENCE: OnceLock<Results> = OnceLock::new();
    REFERENCE.get_or_init(|| run(&Scratch::new("ft-ref"), None).0)
}

/// The uncrashed run with the commands a frame late.
fn delayed_reference() -> &'static Results {
    static REFERENCE: OnceLock<Results> = OnceLock::new();
    REFERENCE.get_or_init(|| run_with(&Scratch::new("ft-ref-delay"), None, Fault::Kill, 1).0)
}

/// A frame in the middle part of the run for `process`, from a fixed seed (SplitMix64).
fn kill_frame(process: &str) -> u64 {
    let mut z = process.bytes().fold(0x9e37_79b9_7f4a_7c15u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    150 + (z ^ (z >> 31)) % 1000
}

fn assert_same(results: &Results, what: &str) {
    assert_same_as(results, reference(), what);
}

fn assert_same_as(results: &Results, reference: &Results, what: &str) {
    assert_eq!(results.digests, reference.digests, "{what}");
    for ((name, got), (_, want)) in results.files.iter().zip(&reference.files) {
        assert!(got == want, "{what}: {name} differs\n--- got\n{got}\n--- want\n{want}");
    }
    assert_eq!(results.recording.keys().collect::<Vec<_>>(), reference.recording.keys().collect::<Vec<_>>(), "{what}: recorded services");
    for (topic, want) in &reference.recording {
        let got = &results.recording[topic];
        let first_difference = got.iter().zip(want).position(|(a, b)| a != b);
        let frame = |s: Option<&Vec<u8>>| s.and_then(|d| d.get(..8)).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
        let at = first_difference.unwrap_or(got.len().min(want.len()));
        assert!(
            got.len() == want.len() && first_difference.is_none(),
            "{what}: the recording of {topic} differs: {} samples against {}, first difference at sample {at} (frame {:?} against {:?})",
            got.len(),
            want.len(),
            frame(got.get(at)),
            frame(want.get(at))
        );
    }
}

fn killed_run_equals_the_reference(process: &str) {
    let frame = kill_frame(process);
    let (results, stderr) = run(&Scratch::new(&format!("ft-{process}")), Some((process, frame)));
    assert!(stderr.contains(&format!("process \"{process}\" killed by signal 9")), "{stderr}");
    assert!(stderr.contains("rewinding the run to the end of trial"), "{stderr}");
    assert_same(&results, &format!("killed {process} at frame {frame}"));
}

/// Health check: a process frozen with SIGSTOP keeps the whole lockstep run waiting; the
/// launcher finds it by its still heartbeat, kills it, and the run recovers as from a kill.
#[test]
fn freezing_the_passer_is_found_by_the_health_check_and_changes_no_result() {
    let frame = kill_frame("frozen passer");
    let (results, stderr) = run_with(&Scratch::new("ft-frozen"), Some(("passer", frame)), Fault::Freeze, 0);
    assert!(stderr.contains("process \"passer\" hung: no progress (heartbeat) for 2 s, killed"), "{stderr}");
    assert!(stderr.contains("rewinding the run to the end of trial"), "{stderr}");
    assert_same(&results, &format!("froze the passer at frame {frame}"));
}

#[test]
fn killing_the_sim_changes_no_result() {
    killed_run_equals_the_reference("sim");
}

#[test]
fn killing_perception_changes_no_result() {
    killed_run_equals_the_reference("perception-passer");
}

#[test]
fn killing_the_passer_changes_no_result() {
    killed_run_equals_the_reference("passer");
}

#[test]
fn killing_the_interceptor_changes_no_result() {
    killed_run_equals_the_reference("interceptor");
}

#[test]
fn killing_the_recorder_changes_no_result() {
    killed_run_equals_the_reference("logger");
}

/// A lane (`lanes.toml`: the passer's renderer, perception and learner in one process) killed
/// mid-run restarts and rewinds like any process: the run ends with the results of the
/// uncrashed six-process run.
#[test]
fn killing_a_lane_changes_no_result() {
    let frame = kill_frame("passer lane");
    let (results, stderr) = run_in(LANES, &Scratch::new("ft-lane"), Some(("passer", frame)), Fault::Kill, 0);
    assert!(stderr.contains("process \"passer\" killed by signal 9"), "{stderr}");
    assert!(stderr.contains("rewinding the run to the end of trial"), "{stderr}");
    assert_same(&results, &format!("killed the passer's lane at frame {frame}"));
}

/// With the commands a frame late (`run.command_delay = 1`) the sim runs a frame ahead of the
/// agents, and a restart rewinds it to a trial boundary, where no command is in flight: a
/// killed sim or passer still changes no result.
#[test]
fn with_a_command_delay_killing_the_sim_or_the_passer_changes_no_result() {
    let reference = delayed_reference();
    assert_ne!(reference.digests, self::reference().digests, "the delay is in effect");
    for process in ["sim", "passer"] {
        let frame = kill_frame(process);
        let (results, stderr) = run_with(&Scratch::new(&format!("ft-delay-{process}")), Some((process, frame)), Fault::Kill, 1);
        assert!(stderr.contains(&format!("process \"{process}\" killed by signal 9")), "{stderr}");
        assert_same_as(&results, reference, &format!("command delay 1, killed {process} at frame {frame}"));
    }
}

/// `kill -9` of the launcher itself: its children die with it (nothing is left), and
/// `rivals launch --resume RUN_DIR` continues the run to the same results.
#[test]
fn a_run_whose_launcher_was_killed_resumes_to_the_same_results() {
    let s = Scratch::new("ft-launcher");
    let id = unique_run_id("ftl");
    let mut args = launch_args(&s, &id, 0, MAIN);
    args.push("--quiet".into());
    let mut launcher = Command::new(bin("rivals")).args(&args).current_dir(&s.path).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("start rivals");
    let dir = s.path.join("runs").join(&id);
    let halfway = wait_until(Duration::from_secs(120), || rivals_node::recovery::resume_point(&dir).is_some_and(|k| k >= TRIALS / 2));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(launcher.id() as libc::pid_t, libc::SIGKILL) };
    let _ = launcher.wait();
    assert!(halfway, "the run never reached trial {}", TRIALS / 2);
    let pids = logged_pids(&dir);
    let gone = |pid: &u32| unsafe { libc::kill(*pid as libc::pid_t, 0) } != 0;
    assert!(wait_until(Duration::from_secs(10), || pids.iter().all(gone)), "the launcher's children outlived it: {pids:?}");

    let out = rivals(&s, &["launch", "--resume", dir.to_str().unwrap()]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout).to_string(), String::from_utf8_lossy(&out.stderr).to_string());
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("resumed after trial"), "{stderr}");
    assert_same(&results(&dir, &stdout), "resumed after the launcher was killed");
    assert_nothing_left(&id, &logged_pids(&dir));
    let again = rivals(&s, &["launch", "--resume", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2), "a finished run is not resumed: {}", String::from_utf8_lossy(&again.stderr));
}

/// The soak: `SOAK_CYCLES` (default 200) runs, each killing a random process at a random
/// frame; every run must equal the reference and leave nothing behind. Prints the restart
/// time per process kind. Not in the default tests (about 8 s a cycle in debug):
/// `SOAK_CYCLES=200 cargo test --release -p rivals-tests --test recovery -- --ignored soak --nocapture`.
#[test]
#[ignore]
fn soak() {
    let cycles: u64 = std::env::var("SOAK_CYCLES").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    let processes = ["sim", "perception-passer", "perception-interceptor", "passer", "interceptor", "logger"];
    let mut restart_ms: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    let mut state = 0x5eed_u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for cycle in 0..cycles {
        let process = processes[(next() % processes.len() as u64) as usize];
        let frame = 100 + next() % 1400;
        let s = Scratch::new("soak");
        let (results, _) = run(&s, Some((process, frame)));
        assert_same(&results, &format!("cycle {cycle}: killed {process} at frame {frame}"));
        let runs = std::fs::read_dir(s.path.join("runs")).unwrap().flatten().next().unwrap().path();
        let summary = std::fs::read_to_string(runs.join("summary.toml")).unwrap();
        let ms = summary.lines().find_map(|l| l.strip_prefix("restart_ms = ")).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
        restart_ms.entry(process).or_default().push(ms);
    }
    let leftovers = std::fs::read_dir("/dev/shm").map(|d| d.flatten().filter(|e| e.file_name().to_string_lossy().starts_with("rv_")).count()).unwrap_or(0);
    println!("soak: {cycles} cycles, every run equal to the reference, {leftovers} entries of runs left in /dev/shm");
    for (process, mut v) in restart_ms {
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        println!("  {process}: {} kills, restart p50 {:.0} ms, p99 {:.0} ms", v.len(), at(0.5), at(0.99));
    }
}
