//! The real pipeline (sim, perception, two agents) through `rivals launch` with the project's
//! own launch files.

use rivals_tests::{Scratch, assert_nothing_left, logged_pids, rivals, unique_run_id};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs a launch file and returns the agents' final summary lines (which carry a digest of
/// every percept they received and every action they chose).
fn digests(s: &Scratch, file: &str, sets: &[&str]) -> Vec<String> {
    let id = unique_run_id("pipe");
    let mut args = vec!["launch", file, "--run-id", &id];
    for set in sets {
        args.extend(["--set", set]);
    }
    let out = rivals(s, &args);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("0 camera frames lost"), "{stdout}");
    let mut lines: Vec<String> = stdout.lines().filter(|l| l.contains("digest")).map(|l| l.to_string()).collect();
    lines.sort();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert!(lines.iter().all(|l| l.contains("0 percepts lost")), "{lines:?}");
    // The summary gathers what each process measured.
    let summary = std::fs::read_to_string(s.path.join("runs").join(&id).join("summary.toml")).unwrap();
    for needle in ["wall_s = ", "[processes.sim.stats]\nended = \"finished\"", "[processes.sim.stats.latency]\np50_us = ", "[processes.passer.stats.inputs.\"percept/passer\"]\nreceived = "] {
        assert!(summary.contains(needle), "{needle:?} not in {summary}");
    }
    let losses: Vec<&str> = summary.lines().filter(|l| l.starts_with("lost = ")).collect();
    assert!(losses.len() >= 8 && losses.iter().all(|l| *l == "lost = 0"), "lockstep loses nothing: {summary}");
    // Clean output: one prefix per line on the terminal, and a normal end logs no error.
    let doubled: Vec<&str> = stdout.lines().filter(|l| l.strip_prefix('[').and_then(|r| r.split_once("] ")).is_some_and(|(name, rest)| rest.starts_with(&format!("{name}: ")))).collect();
    assert!(doubled.is_empty(), "doubled prefixes: {doubled:?}");
    for log in std::fs::read_dir(s.path.join("runs").join(&id).join("logs")).unwrap().flatten() {
        let text = std::fs::read_to_string(log.path()).unwrap();
        assert!(!text.contains("ERROR") && !text.contains('\x1b'), "{}: {text}", log.path().display());
    }
    assert_nothing_left(&id, &logged_pids(&s.path.join("runs").join(&id)));
    lines
}

#[test]
fn a_lockstep_run_is_bit_for_bit_repeatable() {
    let s = Scratch::new("repeat");
    let file = launch_file("scripted.toml");
    let a = digests(&s, &file, &["run.trials=4", "run.seed=5"]);
    let b = digests(&s, &file, &["run.trials=4", "run.seed=5"]);
    assert_eq!(a, b, "same seed, same percept and command streams");
    let c = digests(&s, &file, &["run.trials=4", "run.seed=6"]);
    assert_ne!(a, c, "the seed changes the trials");
}

#[test]
fn the_main_job_runs_end_to_end_and_repeats() {
    let s = Scratch::new("main");
    let file = launch_file("sim.toml");
    let a = digests(&s, &file, &["run.trials=3"]);
    assert!(a.iter().all(|l| l.contains("] 3 trials")), "{a:?}");
    assert!(a.iter().any(|l| l.contains("experiences per module")), "{a:?}");
    assert_eq!(a, digests(&s, &file, &["run.trials=3"]), "learning agents are deterministic too");
}

/// The same run in one process with no IPC (the pipeline the benchmarks use as the floor).
fn in_process_digests(trials: u32, seed: u64, command_delay: u32) -> (Vec<u64>, [u32; 4]) {
    use rivals_contract::Agent;
    use rivals_policy::{ActionSet, Brain, Policy, agent_seed, fresh_learner};
    let brain = |agent| {
        let s = agent_seed(seed, agent);
        let learner = fresh_learner(agent, ActionSet::Macro, 2, 60, s).unwrap();
        Brain::new(agent, Policy::Learn, Some(learner), s).unwrap()
    };
    let mut p = rivals_nodes::Pipeline::with_command_delay(rivals_vision::SceneConfig::default(), seed, trials, command_delay, brain(Agent::Passer), brain(Agent::Interceptor)).unwrap();
    let mut tally = [0u32; 4];
    for _ in 0..trials {
        tally[p.run_trial().unwrap().outcome as usize] += 1;
    }
    (p.brains().iter().map(|b| b.digest()).collect(), tally)
}

/// A multi-process run of `file` (the main job's graph, or its lanes) against the in-process
/// pipeline at `command_delay`: the same trials and the same agent digests.
fn multi_process_equals_in_process(name: &str, file: &str, command_delay: u32) {
    let s = Scratch::new(name);
    let delay = format!("run.command_delay={command_delay}");
    let lines = digests(&s, &launch_file(file), &["run.trials=12", "run.seed=3", &delay]);
    let (digests, tally) = in_process_digests(12, 3, command_delay);
    // Lines are sorted: interceptor first, then passer.
    let field = |l: &str| l.split("digest ").nth(1).and_then(|d| d.split(',').next()).map(str::to_string).unwrap();
    assert_eq!(field(&lines[0]), format!("{:016x}", digests[1]), "interceptor: {}", lines[0]);
    assert_eq!(field(&lines[1]), format!("{:016x}", digests[0]), "passer: {}", lines[1]);
    let outcomes = format!("passer {} interceptor {} draw {}", tally[1], tally[2], tally[3]);
    assert!(lines.iter().all(|l| l.contains(&outcomes)), "{outcomes} vs {lines:?}");
}

#[test]
fn the_multi_process_run_equals_the_in_process_pipeline() {
    multi_process_equals_in_process("inproc", "sim.toml", 0);
}

/// `lanes.toml` is the main job with each robot's camera, perception and learner in one process
/// (`rivals-agent --perceive [--render]`): three processes, still the in-process run trial for
/// trial, with and without a command delay.
#[test]
fn the_lanes_run_equals_the_in_process_pipeline() {
    multi_process_equals_in_process("inproc-lanes", "lanes.toml", 0);
    multi_process_equals_in_process("inproc-lanes-delay", "lanes.toml", 1);
}

/// `lanes.toml` runs what `sim.toml` runs: the same `[run]` and `[args]`, so its speed is
/// compared with the main job's on the same trials.
#[test]
fn the_lanes_file_is_the_main_jobs_run() {
    let table = |name: &str, key: &str| toml::from_str::<toml::Value>(&std::fs::read_to_string(launch_file(name)).unwrap()).unwrap()[key].clone();
    for key in ["run", "args"] {
        assert_eq!(table("lanes.toml", key), table("sim.toml", key), "[{key}]");
    }
}

/// With a command delay the sim draws frame k+1 while perception and the agents are on frame k,
/// and waits for every command before a trial's end: still the in-process run, and not the run
/// without a delay.
#[test]
fn with_a_command_delay_the_overlapping_run_still_equals_the_in_process_pipeline() {
    multi_process_equals_in_process("inproc-delay", "sim.toml", 1);
    assert_ne!(in_process_digests(12, 3, 1).0, in_process_digests(12, 3, 0).0, "the delay changes what the agents learn");
}

/// `rivals check launch/*.toml` checks every launch file and skips the Cargo manifest there.
#[test]
fn check_takes_the_whole_launch_directory() {
    let s = Scratch::new("check-all");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch");
    let mut files: Vec<String> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).map(|p| p.display().to_string()).collect();
    files.sort();
    let mut args = vec!["check"];
    args.extend(files.iter().map(String::as_str));
    let out = rivals(&s, &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("Cargo.toml: a Cargo manifest, not a launch file: skipped"), "{stdout}");
    for f in files.iter().filter(|f| !f.ends_with("Cargo.toml")) {
        assert!(stdout.lines().any(|l| l.starts_with(f.as_str()) && l.ends_with(": ok")), "{f} not checked: {stdout}");
    }
    // A lane reads the trial events once per chained node: listed once, with the count.
    assert!(stdout.contains("  sub world/trial_events (3 subscribers: its chained nodes each read it)"), "{stdout}");
    // A file split over hosts is checked host by host.
    let split = files.iter().find(|f| f.ends_with("split.toml")).expect("launch/split.toml");
    for host in ["robot", "workstation"] {
        assert!(stdout.contains(&format!("{split} (host {host}): ok")), "{stdout}");
    }
    // A bad file among good ones fails the check, and the good ones are still checked.
    let bad = s.write("bad.toml", "[run]\nsped = 1\n");
    let out = rivals(&s, &["check", &files[files.len() - 1], bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stdout).contains(": ok") && String::from_utf8_lossy(&out.stderr).contains("unknown field `sped`"));
}

/// `record.toml` is the main job plus the recorder: it includes `sim.toml` and adds only the
/// logger (a process named as one of `sim.toml`'s would be merged into it key by key), so the
/// recorder's measured cost is against the same graph. `record-lanes.toml` is the same over
/// `lanes.toml`: the same `[run]` and the same logger.
#[test]
fn the_recording_launch_files_are_a_main_job_plus_a_logger() {
    let read = |name: &str| -> toml::Value { toml::from_str(&std::fs::read_to_string(launch_file(name)).unwrap()).unwrap() };
    let (record, lanes) = (read("record.toml"), read("record-lanes.toml"));
    for (value, base) in [(&record, "sim.toml"), (&lanes, "lanes.toml")] {
        let include: Vec<&str> = value["include"].as_array().expect("a recording file includes a main job").iter().filter_map(|v| v.as_str()).collect();
        assert_eq!(include, [base]);
        let processes = value["process"].as_array().expect("a recording file adds a process");
        let names: Vec<&str> = processes.iter().filter_map(|p| p["name"].as_str()).collect();
        assert_eq!(names, ["logger"], "over {base}: the logger and nothing else");
        assert_eq!(processes[0]["exe"].as_str(), Some("rivals-logger"));
    }
    assert_eq!(record["process"], lanes["process"], "the same logger");
    assert_eq!(record.get("run"), lanes.get("run"), "the same [run]");
}

#[test]
fn every_shipped_launch_file_validates() {
    let s = Scratch::new("check");
    for name in ["sim.toml", "lanes.toml", "scripted.toml", "schedule.toml", "record.toml", "record-lanes.toml"] {
        let out = rivals(&s, &["check", &launch_file(name)]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("sub command/passer") && stdout.contains("pub percept/interceptor"), "{stdout}");
    }
}

/// A run whose processes all end cleanly, but where a learner never received a percept (its
/// publisher is a stand-in that publishes nothing), fails and names the starved input.
#[test]
fn a_run_whose_learner_never_received_a_percept_fails() {
    let s = Scratch::new("starved");
    let main = std::fs::read_to_string(launch_file("sim.toml")).unwrap();
    let stand_in = "name = \"perception\"\nexe = \"fixture-follower\"\npublishes = [\"percept/passer\", \"percept/interceptor\"]\nsubscribes = []\n";
    let graph = rivals_tests::one_perception(&main, stand_in);
    assert!(graph.contains("fixture-follower"), "{graph}");
    let file = s.write("starved.toml", &graph);
    let id = unique_run_id("starved");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--quiet", "--set", "run.mode=\"realtime\"", "--set", "run.rate_hz=200.0", "--set", "args.frames=40"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("process \"interceptor\" never received a sample on its input \"percept/interceptor\""), "{stderr}");
    assert_nothing_left(&id, &logged_pids(&s.path.join("runs").join(&id)));
}
