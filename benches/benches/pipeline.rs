//! The whole system's speed: the lockstep multi-process run (sim, perception, two learning
//! agents over iceoryx2, through `rivals launch`) against the same pipeline called in one
//! process with no IPC (the floor), on the same trials; then a realtime run at 30 Hz with
//! learning on: deadline misses and frame-to-command latency.
//!
//! `cargo build --release && cargo bench -p rivals-benches --bench pipeline`
//! Environment: `PIPELINE_TRIALS` (default 1500, the main job), `PIPELINE_ROUNDS` (default 3:
//! floor and multi-process alternate, medians are compared; this machine's run-to-run noise is
//! about +-10 %), `REALTIME_FRAMES` (default 10000; 0 skips the realtime run, which takes
//! frames / 30 seconds).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use rivals_benches::helper;
use rivals_contract::Agent;
use rivals_nodes::Pipeline;
use rivals_policy::{ActionSet, Brain, Policy, agent_seed, fresh_learner};
use rivals_vision::SceneConfig;

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// In-process: (frames, seconds).
fn floor(trials: u32, seed: u64) -> (u64, f64) {
    let brain = |agent| {
        let s = agent_seed(seed, agent);
        Brain::new(agent, Policy::Learn, Some(fresh_learner(agent, ActionSet::Macro, 2, 60, s).expect("learner")), s).expect("brain")
    };
    let mut p = Pipeline::with_trials(SceneConfig::default(), seed, trials, brain(Agent::Passer), brain(Agent::Interceptor)).expect("pipeline");
    let start = Instant::now();
    for _ in 0..trials {
        p.run_trial().expect("trial");
    }
    (p.frames(), start.elapsed().as_secs_f64())
}

/// Runs the main job through the launcher; returns the sim's final line and the wall time.
fn launch(runs: &Path, sets: &[&str]) -> (String, f64) {
    let rivals = helper("rivals");
    assert!(rivals.exists(), "{} is missing: run `cargo build --release` first", rivals.display());
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml");
    let id = rivals_bus::RunContext::unique("bench").run_id().to_string();
    let mut cmd = Command::new(&rivals);
    cmd.args(["launch", file, "--quiet", "--run-id", &id, "--runs-dir"]).arg(runs);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let start = Instant::now();
    let out = cmd.output().expect("run rivals");
    let wall = start.elapsed().as_secs_f64();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let log = std::fs::read_to_string(runs.join(&id).join("logs").join("sim.log")).expect("sim log");
    let line = log.lines().rev().find(|l| l.contains("sim: ")).expect("sim summary line").to_string();
    (line, wall)
}

/// `frames` and `frames/s` of a sim line.
fn sim_fps(line: &str) -> (u64, f64) {
    let frames = line.split(" frames in").next().and_then(|s| s.rsplit(' ').next()).and_then(|v| v.parse().ok()).unwrap_or(0);
    let fps = line.split('(').nth(1).and_then(|s| s.split(' ').next()).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    (frames, fps)
}

fn main() {
    let trials = env_or("PIPELINE_TRIALS", 1500) as u32;
    let realtime_frames = env_or("REALTIME_FRAMES", 10_000);
    let runs = std::env::temp_dir().join(format!("rivals-bench-pipeline-{}", std::process::id()));
    println!("pipeline: sim + render + perception + two learning agents (macro, 2 modules), seed 1, {trials} trials");
    let rounds = env_or("PIPELINE_ROUNDS", 3).max(1) as usize;
    let (mut floors, mut multis) = (Vec::new(), Vec::new());
    let mut last_line = String::new();
    for round in 1..=rounds {
        let (floor_frames, floor_s) = floor(trials, 1);
        let floor_fps = floor_frames as f64 / floor_s;
        let (line, wall) = launch(&runs, &[&format!("run.trials={trials}")]);
        let (mp_frames, mp_fps) = sim_fps(&line);
        assert_eq!(mp_frames, floor_frames, "both ran the same trials (the runs are identical)");
        println!("  round {round}: one process, no IPC (floor) {floor_fps:.0} frames/s ({floor_s:.1} s); multi-process sim loop {mp_fps:.0} frames/s, launcher wall {wall:.1} s; {mp_frames} frames");
        floors.push(floor_fps);
        multis.push(mp_fps);
        last_line = line;
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (f, m) = (median(&mut floors), median(&mut multis));
    println!("  medians: floor {f:.0} frames/s, multi-process {m:.0} frames/s; ratio {:.2}   goal >= 0.8", m / f);
    println!("  [sim] {last_line}");
    if realtime_frames > 0 {
        println!("realtime at 30 Hz, learning on, {realtime_frames} frames ({:.0} s)", realtime_frames as f64 / 30.0);
        let frames_arg = format!("process.sim.args=[\"--frames\", \"{realtime_frames}\"]");
        let (line, _) = launch(&runs, &["run.mode=\"realtime\"", "run.rate_hz=30", "run.trials=100000", &frames_arg]);
        println!("  [sim] {line}");
        println!("  goals: 0 deadline misses over 10,000 frames, frame-to-command p99 < 2 ms");
    }
    let _ = std::fs::remove_dir_all(&runs);
}
