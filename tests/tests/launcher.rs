//! The launcher, driven through `rivals launch` with real processes.

use std::process::{Command, Stdio};
use std::time::Duration;

use rivals_tests::{Scratch, assert_nothing_left, bin, logged_pids, rivals, unique_run_id, wait_until};

fn graph(clock_args: &str, follower_extra: &str) -> String {
    format!(
        r#"
[run]
mode = "lockstep"
seed = 7

[[process]]
name = "clock"
exe = "fixture-clock"
args = [{clock_args}]
ends_run = true

[[process]]
name = "f1"
exe = "fixture-follower"
{follower_extra}

[[process]]
name = "f2"
exe = "fixture-follower"
"#
    )
}

#[test]
fn clean_run_succeeds_and_leaves_nothing() {
    let s = Scratch::new("clean");
    let file = s.write("run.toml", &graph(r#""--frames", "300""#, ""));
    let id = unique_run_id("clean");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout: {stdout}\nstderr: {}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("[clock] done: 300 frames"), "{stdout}");
    assert!(stdout.contains("[f1] end of run after 300 ticks, 0 lost"), "{stdout}");
    let run_dir = s.path.join("runs").join(&id);
    let manifest = std::fs::read_to_string(run_dir.join("manifest.toml")).unwrap();
    assert!(manifest.contains("seed = 7") && manifest.contains("iceoryx2 = \"0.10.0\""), "{manifest}");
    assert!(manifest.contains("git_revision"), "{manifest}");
    let log = std::fs::read_to_string(run_dir.join("logs/f2.log")).unwrap();
    assert!(log.contains("end of run after 300 ticks"), "{log}");
    let summary = std::fs::read_to_string(run_dir.join("summary.toml")).unwrap();
    assert!(summary.contains("outcome = \"succeeded\""), "{summary}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

#[test]
fn same_seed_gives_the_same_lockstep_digest() {
    let s = Scratch::new("digest");
    let file = s.write("run.toml", &graph(r#""--frames", "200""#, ""));
    let digest = |seed: &str| {
        let id = unique_run_id("digest");
        let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", &format!("run.seed={seed}")]);
        assert!(out.status.success());
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        stdout.lines().find(|l| l.contains("digest")).map(str::to_string).expect("digest line")
    };
    let a = digest("11");
    assert_eq!(a, digest("11"));
    assert_ne!(a, digest("12"), "the seed reaches the processes");
}

fn start_launcher(s: &Scratch, file: &std::path::Path, id: &str) -> std::process::Child {
    Command::new(bin("rivals"))
        .args(["launch", file.to_str().unwrap(), "--run-id", id, "--quiet", "--set", "run.stop_timeout_ms=500"])
        .current_dir(&s.path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rivals")
}

fn wait_ready(run_dir: &std::path::Path, names: &[&str]) {
    let ok = wait_until(Duration::from_secs(20), || names.iter().all(|n| std::fs::read_to_string(run_dir.join("logs").join(format!("{n}.log"))).map(|t| t.contains("ready")).unwrap_or(false)));
    assert!(ok, "processes did not become ready");
}

#[test]
fn ctrl_c_tears_down_in_order() {
    let s = Scratch::new("sigint");
    // Realtime, endless: only a signal ends it.
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, "").replace("lockstep", "realtime"));
    let id = unique_run_id("sigint");
    let child = start_launcher(&s, &file, &id);
    let run_dir = s.path.join("runs").join(&id);
    wait_ready(&run_dir, &["clock", "f1", "f2"]);
    let pids = logged_pids(&run_dir);
    assert_eq!(pids.len(), 3);
    unsafe { libc_kill(child.id() as i32, 2) };
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", String::from_utf8_lossy(&out.stderr));
    let f1 = std::fs::read_to_string(run_dir.join("logs/f1.log")).unwrap();
    assert!(f1.contains("stopped after"), "follower shut down cleanly on SIGTERM: {f1}");
    assert!(f1.contains("(stopped by the launcher)"), "{f1}");
    assert_nothing_left(&id, &pids);
}

#[test]
fn a_child_that_ignores_sigterm_is_killed() {
    let s = Scratch::new("hang");
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, r#"args = ["--hang"]"#).replace("lockstep", "realtime"));
    let id = unique_run_id("hang");
    let child = start_launcher(&s, &file, &id);
    let run_dir = s.path.join("runs").join(&id);
    let hanging = wait_until(Duration::from_secs(20), || std::fs::read_to_string(run_dir.join("logs/f1.log")).map(|t| t.contains("hanging")).unwrap_or(false));
    assert!(hanging);
    let pids = logged_pids(&run_dir);
    unsafe { libc_kill(child.id() as i32, 15) };
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(128 + 15));
    let f1 = std::fs::read_to_string(run_dir.join("logs/f1.log")).unwrap();
    assert!(f1.contains("killed by signal 9 (stopped by the launcher)"), "{f1}");
    assert_nothing_left(&id, &pids);
}

#[test]
fn sigkill_of_the_launcher_takes_the_children_along() {
    let s = Scratch::new("sigkill");
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, "").replace("lockstep", "realtime"));
    let id = unique_run_id("sigkill");
    let mut child = start_launcher(&s, &file, &id);
    let run_dir = s.path.join("runs").join(&id);
    wait_ready(&run_dir, &["clock", "f1", "f2"]);
    let pids = logged_pids(&run_dir);
    child.kill().unwrap();
    child.wait().unwrap();
    let gone = wait_until(Duration::from_secs(1), || pids.iter().all(|p| !rivals_bus::process_alive(*p)));
    assert!(gone, "children outlived the launcher by more than 1 s");
    // The launcher could not clean up after itself: `rivals clean` (and every later launch) does.
    // A launch of a test running in parallel may have cleaned it first; then nothing is left.
    let out = rivals(&s, &["clean"]);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let cleaned_by_us = stdout.contains(&id);
    assert!(cleaned_by_us || rivals_bus::RunContext::new(&id).unwrap().shm_entries().is_empty(), "{stdout}");
    assert_nothing_left(&id, &pids);
}

#[test]
fn a_crashing_child_is_restarted_then_fails_the_run() {
    let s = Scratch::new("crash");
    let extra = "args = [\"--fail-immediately\", \"3\"]\nrestart = \"on-failure\"\nmax_restarts = 2\nbackoff_ms = 10";
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, extra));
    let id = unique_run_id("crash");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", "run.stop_timeout_ms=500"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("restart 1/2") && stderr.contains("restart 2/2"), "{stderr}");
    assert!(stderr.contains("process \"f1\" exited with code 3 after 2 restarts (max_restarts = 2); its last lines:"), "{stderr}");
    assert!(stderr.contains("failing on purpose with code 3"), "the failure shows what the process said: {stderr}");
    let run_dir = s.path.join("runs").join(&id);
    let log = std::fs::read_to_string(run_dir.join("logs/f1.log")).unwrap();
    assert_eq!(log.matches("--- [rivals] start f1").count(), 3, "{log}");
    let summary = std::fs::read_to_string(run_dir.join("summary.toml")).unwrap();
    assert!(summary.contains(r#"failed: process "f1" exited with code 3"#), "{summary}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

#[test]
fn a_crash_mid_run_fails_the_run_with_a_report() {
    let s = Scratch::new("abort");
    let file = s.write("run.toml", &graph(r#""--frames", "1000""#, r#"args = ["--crash-at", "50"]"#));
    let id = unique_run_id("abort");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", "run.stop_timeout_ms=500"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("process \"f1\" killed by signal 6 (restart = \"never\")"), "{stderr}");
    assert_nothing_left(&id, &logged_pids(&s.path.join("runs").join(&id)));
}

unsafe fn libc_kill(pid: i32, sig: i32) {
    unsafe extern "C" {
        fn kill(pid: i32, sig: i32) -> i32;
    }
    unsafe { kill(pid, sig) };
}

#[test]
fn a_live_run_id_is_refused_and_a_used_one_needs_overwrite() {
    let s = Scratch::new("takeover");
    let endless = s.write("run.toml", &graph(r#""--frames", "0""#, "").replace("lockstep", "realtime"));
    let id = unique_run_id("take");
    let mut first = start_launcher(&s, &endless, &id);
    let run_dir = s.path.join("runs").join(&id);
    wait_ready(&run_dir, &["clock", "f1", "f2"]);
    let manifest = std::fs::read_to_string(run_dir.join("manifest.toml")).unwrap();
    // A second launcher of the same id is refused at once, naming the live launcher.
    let out = rivals(&s, &["launch", endless.to_str().unwrap(), "--run-id", &id, "--set", "run.seed=99"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("pid {}", first.id())) && stderr.contains("is live"), "{stderr}");
    assert_eq!(std::fs::read_to_string(run_dir.join("manifest.toml")).unwrap(), manifest, "the live run's directory is untouched");
    // The first run is not disturbed: it stops cleanly on SIGINT.
    unsafe { libc::kill(first.id() as libc::pid_t, libc::SIGINT) };
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(130), "interrupted, not failed");
    assert_nothing_left(&id, &logged_pids(&run_dir));

    // Reusing the finished run's id is refused; --overwrite replaces it.
    let short = s.write("short.toml", &graph(r#""--frames", "50""#, ""));
    let out = rivals(&s, &["launch", short.to_str().unwrap(), "--run-id", &id]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--overwrite"));
    assert!(run_dir.join("logs/clock.log").exists(), "the old run is kept");
    let out = rivals(&s, &["launch", short.to_str().unwrap(), "--run-id", &id, "--overwrite"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let log = std::fs::read_to_string(run_dir.join("logs/clock.log")).unwrap();
    assert_eq!(log.matches("--- [rivals] start clock").count(), 1, "the old logs were cleared, not appended to: {log}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

#[test]
fn a_runs_shared_memory_and_files_are_private_to_the_user() {
    use std::os::unix::fs::PermissionsExt;
    let s = Scratch::new("private");
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, "").replace("lockstep", "realtime"));
    let id = unique_run_id("private");
    let mut child = start_launcher(&s, &file, &id);
    let run_dir = s.path.join("runs").join(&id);
    wait_ready(&run_dir, &["clock", "f1", "f2"]);
    let ctx = rivals_bus::RunContext::new(&id).unwrap();
    // Shared memory, the iceoryx2 root directory (what is inside is iceoryx2's and cannot be
    // reached through it) and everything in the run directory.
    let mut paths = ctx.shm_entries();
    paths.push(ctx.root_path());
    let mut dirs = vec![run_dir.clone()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p.clone());
            }
            paths.push(p);
        }
    }
    assert!(paths.len() > 10 && paths.iter().any(|p| p.ends_with("manifest.toml")), "{paths:?}");
    let open: Vec<String> = paths
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).ok().map(|m| (p, m.permissions().mode() & 0o777)))
        .filter(|(_, mode)| mode & 0o077 != 0)
        .map(|(p, mode)| format!("{:o} {}", mode, p.display()))
        .collect();
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let _ = child.wait();
    assert!(open.is_empty(), "readable or writable by others:\n{}", open.join("\n"));
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

#[test]
fn restart_intensity_counts_the_restarts_within_the_window() {
    let s = Scratch::new("intensity");
    let extra = "args = [\"--fail-immediately\", \"4\"]\nrestart = \"on-failure\"\nmax_restarts = 1\nrestart_window_s = 60.0\nbackoff_ms = 10";
    let file = s.write("run.toml", &graph(r#""--frames", "0""#, extra));
    let id = unique_run_id("intensity");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", "run.stop_timeout_ms=500"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("after 1 restarts, 1 of them in the last 60 s (max_restarts = 1 per restart_window_s = 60)"), "{stderr}");
    assert_nothing_left(&id, &logged_pids(&s.path.join("runs").join(&id)));
    let bad = s.write("bad.toml", &graph(r#""--frames", "0""#, "restart = \"on-failure\"\nmax_restarts = 1\nrestart_window_s = -1.0"));
    let out = rivals(&s, &["check", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("restart_window_s = -1: must be a positive number of seconds"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A realtime run of the clock (100 Hz, 300 frames) and two followers with these extra keys.
fn realtime_graph(f1_extra: &str, f2_extra: &str) -> String {
    format!(
        r#"
[run]
mode = "realtime"
rate_hz = 100.0
seed = 7

[[process]]
name = "clock"
exe = "fixture-clock"
args = ["--frames", "300"]
ends_run = true

[[process]]
name = "f1"
exe = "fixture-follower"
{f1_extra}

[[process]]
name = "f2"
exe = "fixture-follower"
{f2_extra}
"#
    )
}

#[test]
fn a_frozen_process_is_killed_by_the_health_check_and_restarted() {
    let s = Scratch::new("frozen");
    let extra = "args = [\"--freeze-at\", \"20\"]\nrestart = \"on-failure\"\nmax_restarts = 1\nbackoff_ms = 10\nhealth_timeout_s = 1.0";
    let file = s.write("run.toml", &realtime_graph(extra, ""));
    let id = unique_run_id("frozen");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("process \"f1\" hung: no progress (heartbeat) for 1 s, killed"), "{stderr}");
    let run_dir = s.path.join("runs").join(&id);
    let summary = std::fs::read_to_string(run_dir.join("summary.toml")).unwrap();
    assert!(summary.contains("[processes.f1]\nrestarts = 1") && summary.contains("restart_causes = [\"hung: no progress (heartbeat) for 1 s, killed\"]"), "{summary}");
    // The other follower waited the whole time and was never taken for hung.
    assert!(summary.contains("[processes.f2]\nrestarts = 0"), "{summary}");
    let log = std::fs::read_to_string(run_dir.join("logs/f1.log")).unwrap();
    assert_eq!(log.matches("--- [rivals] start f1").count(), 2, "{log}");
    assert!(log.contains("end of run after"), "the restarted follower ran to the end: {log}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

#[test]
fn a_restart_group_restarts_its_members_together_and_no_one_else() {
    let s = Scratch::new("group");
    let f1 = "args = [\"--crash-at\", \"20\"]\nrestart = \"on-failure\"\nmax_restarts = 1\nbackoff_ms = 10\nrestart_group = \"followers\"";
    let f2 = "restart_group = \"followers\"";
    let id = unique_run_id("group");
    let out = rivals(&s, &["launch", s.write("run.toml", &realtime_graph(f1, f2)).to_str().unwrap(), "--run-id", &id]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let run_dir = s.path.join("runs").join(&id);
    let summary = std::fs::read_to_string(run_dir.join("summary.toml")).unwrap();
    assert!(summary.contains("[processes.f2]\nrestarts = 1") && summary.contains(r#"restart_causes = ['restarted with its group "followers": "f1" killed by signal 6']"#), "{summary}");
    assert!(summary.contains("[processes.clock]\nrestarts = 0"), "{summary}");
    let log = std::fs::read_to_string(run_dir.join("logs/f2.log")).unwrap();
    assert_eq!(log.matches("--- [rivals] start f2").count(), 2, "{log}");
    assert_nothing_left(&id, &logged_pids(&run_dir));

    // Without the group, the same crash restarts f1 alone.
    let id = unique_run_id("alone");
    let out = rivals(&s, &["launch", s.write("alone.toml", &realtime_graph(&f1.replace("restart_group = \"followers\"", ""), "")).to_str().unwrap(), "--run-id", &id]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let run_dir = s.path.join("runs").join(&id);
    let summary = std::fs::read_to_string(run_dir.join("summary.toml")).unwrap();
    assert!(summary.contains("[processes.f1]\nrestarts = 1") && summary.contains("[processes.f2]\nrestarts = 0"), "{summary}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

/// A process's last output reaches its log before its exit line, also when the run ends with
/// it (the launcher once wrote the exit line, and could end, before copying the last lines).
#[test]
fn a_process_output_is_in_its_log_before_its_exit_line() {
    let s = Scratch::new("output");
    let text = "[run]\nmode = \"realtime\"\n\n[[process]]\nname = \"talker\"\nexe = \"/bin/sh\"\nargs = [\"-c\", \"seq 1 20000; echo done >&2\"]\nends_run = true\npublishes = []\nsubscribes = []\n";
    let file = s.write("talker.toml", text);
    let id = unique_run_id("talker");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let run_dir = s.path.join("runs").join(&id);
    let log = std::fs::read_to_string(run_dir.join("logs/talker.log")).unwrap();
    let lines: Vec<&str> = log.lines().collect();
    let exit = lines.iter().position(|l| l.starts_with("--- [rivals] talker exited")).unwrap_or_else(|| panic!("no exit line in the log's {} lines", lines.len()));
    let numbers: Vec<&str> = lines[..exit].iter().copied().filter(|l| l.chars().all(|c| c.is_ascii_digit())).collect();
    assert_eq!(numbers.len(), 20000, "every line before the exit line");
    assert_eq!(numbers.last(), Some(&"20000"));
    assert!(lines[..exit].contains(&"done"), "stderr's last line too");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}

/// A process starts with what its launch-file entry and the `[run]` table ask for: its
/// niceness (`nice`, set between fork and exec) and the realtime poll lead (`[run] lead_us`,
/// passed as `RIVALS_LEAD_US`); without them it gets neither.
#[test]
fn a_process_starts_with_its_niceness_and_the_runs_poll_lead() {
    let s = Scratch::new("probe");
    let probe = |run_extra: &str, process_extra: &str| -> String {
        let text = format!(
            "[run]\nmode = \"realtime\"\n{run_extra}\n\n[[process]]\nname = \"probe\"\nexe = \"/bin/sh\"\nargs = [\"-c\", \"echo lead=$RIVALS_LEAD_US nice=$(cut -d' ' -f19 /proc/self/stat)\"]\nends_run = true\npublishes = []\nsubscribes = []\n{process_extra}\n"
        );
        let file = s.write("probe.toml", &text);
        let id = unique_run_id("probe");
        let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--quiet"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let run_dir = s.path.join("runs").join(&id);
        let log = std::fs::read_to_string(run_dir.join("logs/probe.log")).unwrap();
        assert_nothing_left(&id, &logged_pids(&run_dir));
        log.lines().find(|l| l.starts_with("lead=")).unwrap_or_else(|| panic!("no probe line in {log}")).to_string()
    };
    let own = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
    assert_eq!(probe("lead_us = 150", "nice = 19"), "lead=150 nice=19");
    assert_eq!(probe("", ""), format!("lead= nice={own}"));
}
