//! The recorder's cost: the same lockstep run (the main job's pipeline, learning on) with and
//! without `rivals-logger` recording every service, in one benchmark run, and the throughput it
//! sustained with no loss (MB/s and samples/s), with all topics and without the camera frames.
//!
//! `cargo build --release && cargo bench -p rivals-benches --bench recording`
//! Environment: `RECORDING_TRIALS` (default 100).

use std::path::Path;
use std::process::Command;

use rivals_benches::helper;

fn launch(runs: &Path, file: &str, sets: &[String]) -> (String, String) {
    let rivals = helper("rivals");
    assert!(rivals.exists(), "{} is missing: run `cargo build --release` first", rivals.display());
    let id = rivals_bus::RunContext::unique("benchrec").run_id().to_string();
    let mut cmd = Command::new(&rivals);
    cmd.args(["launch", file, "--quiet", "--run-id", &id, "--runs-dir"]).arg(runs);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.output().expect("run rivals");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let logs = runs.join(&id).join("logs");
    let line = |name: &str, has: &str| std::fs::read_to_string(logs.join(name)).ok().and_then(|t| t.lines().rev().find(|l| l.contains(has)).map(str::to_string)).unwrap_or_default();
    (line("sim.log", "sim: "), line("logger.log", "logger: "))
}

fn field(line: &str, before: &str, after: &str) -> f64 {
    line.split(after).next().and_then(|s| s.rsplit(before).next()).and_then(|v| v.trim().parse().ok()).unwrap_or(0.0)
}

fn main() {
    let trials: u32 = std::env::var("RECORDING_TRIALS").ok().and_then(|v| v.parse().ok()).unwrap_or(100);
    let runs = std::env::temp_dir().join(format!("rivals-bench-recording-{}", std::process::id()));
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/");
    let trials_set = format!("run.trials={trials}");
    println!("recorder cost, lockstep main-job pipeline, {trials} trials, seed 1");
    let cases = [
        ("every service, zstd chunks", vec![trials_set.clone()]),
        ("every service, uncompressed", vec![trials_set.clone(), "process.logger.args=[\"--no-compression\"]".into()]),
        ("all but camera frames, zstd", vec![trials_set.clone(), "process.logger.args=[\"--topics\", \"percept/passer,percept/interceptor,command/passer,command/interceptor,world/ground_truth,world/trial_events\"]".into()]),
    ];
    // Rounds alternate the plain run and every case; medians are compared (the machine's
    // run-to-run noise is about +-10 %).
    let rounds: usize = std::env::var("RECORDING_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(3).max(1);
    let mut base = Vec::new();
    let mut per_case: Vec<Vec<(f64, f64, f64, f64)>> = vec![Vec::new(); cases.len()];
    for _ in 0..rounds {
        let (plain, _) = launch(&runs, &format!("{dir}sim.toml"), std::slice::from_ref(&trials_set));
        base.push(field(&plain, "(", " frames/s)"));
        for (i, (_, sets)) in cases.iter().enumerate() {
            let (sim, logger) = launch(&runs, &format!("{dir}record.toml"), sets);
            let secs = field(&sim, "frames in", " s (");
            let mb = field(&logger, "(", " MB before");
            per_case[i].push((field(&sim, "(", " frames/s)"), mb / secs.max(1e-9), field(&logger, "logger:", " samples") / secs.max(1e-9), field(&logger, ",", " lost")));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let base_fps = median(base.clone());
    println!("  without the recorder:        {base_fps:.0} frames/s (median of {rounds}: {base:.0?})");
    for ((label, _), runs) in cases.iter().zip(per_case) {
        let fps = median(runs.iter().map(|r| r.0).collect());
        let mbs = median(runs.iter().map(|r| r.1).collect());
        let sps = median(runs.iter().map(|r| r.2).collect());
        let lost: f64 = runs.iter().map(|r| r.3).sum();
        println!("  recording {label:<28} {fps:.0} frames/s ({:+.0} %), {mbs:.0} MB/s and {sps:.0} samples/s sustained, {lost:.0} lost in {rounds} runs", 100.0 * (fps / base_fps - 1.0));
    }
    println!("  goal: under 10 % slower");
    let _ = std::fs::remove_dir_all(&runs);
}
