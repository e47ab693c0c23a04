//! Two lockstep launch configurations compared in paired runs: each pair runs A and B one after
//! the other (which goes first alternates), and the figure is B's frames per second over A's,
//! per pair, as a median and a mean with its 95 % t-interval. On a shared machine whose speed
//! drifts by +-15 % from one run to the next, a difference of a few percent only shows this
//! way: a recorder's cost, a launch-file setting, a layout.
//!
//! `cargo build --release && PAIRED_B=record-lanes.toml cargo bench -p rivals-benches --bench paired`
//! Environment: `PAIRED_A` / `PAIRED_B` (launch files, in `launch/` unless a path with `/`;
//! A defaults to `lanes.toml`, B is required), `PAIRED_A_SETS` / `PAIRED_B_SETS` (`--set`
//! overrides of each, separated by `;`), `PAIRED_PAIRS` (default 16), `PAIRED_TRIALS` (default 600).
//! For example the recorder of everything but the camera frames over the lanes:
//! `PAIRED_B=record-lanes.toml PAIRED_B_SETS='process.logger.args=["--topics","percept/passer,percept/interceptor,command/passer,command/interceptor,world/ground_truth,world/trial_events"]'`.

use std::path::Path;

use rivals_benches::{Steal, env_or, frames_per_s, launch_command, log_line, mean_interval, median};

/// One side of the comparison: a launch file and its overrides.
struct Side {
    file: String,
    sets: Vec<String>,
}

impl Side {
    fn from_env(name: &str, default: Option<&str>) -> Side {
        let file = std::env::var(name).ok().or(default.map(str::to_string)).unwrap_or_else(|| panic!("{name} is not set: the launch file to compare (e.g. {name}=record-lanes.toml)"));
        let file = if file.contains('/') { file } else { format!("{}/../launch/{file}", env!("CARGO_MANIFEST_DIR")) };
        assert!(Path::new(&file).is_file(), "{name}: {file} is not a file");
        let sets = std::env::var(format!("{name}_SETS")).unwrap_or_default().split(';').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect();
        Side { file, sets }
    }

    /// Runs it once for `trials` trials; the sim's frames per second.
    fn run(&self, runs: &Path, trials: u64) -> f64 {
        let mut sets = self.sets.clone();
        sets.push(format!("run.trials={trials}"));
        let (mut cmd, id) = launch_command(runs, &self.file, &sets);
        let out = cmd.output().expect("run rivals");
        assert!(out.status.success(), "{}: {}", self.file, String::from_utf8_lossy(&out.stderr));
        let dir = runs.join(&id);
        let line = log_line(&dir, "sim", "sim: ");
        let fps = frames_per_s(&line).unwrap_or_else(|| panic!("{}: no frame rate in the sim's summary line {line:?}", self.file));
        let _ = std::fs::remove_dir_all(&dir);
        fps
    }

    fn describe(&self) -> String {
        let name = Path::new(&self.file).file_name().map_or(self.file.clone(), |n| n.to_string_lossy().to_string());
        if self.sets.is_empty() { name } else { format!("{name} --set {}", self.sets.join(" --set ")) }
    }
}

fn main() {
    let a = Side::from_env("PAIRED_A", Some("lanes.toml"));
    let b = Side::from_env("PAIRED_B", None);
    let pairs = env_or("PAIRED_PAIRS", 16).max(2);
    let trials = env_or("PAIRED_TRIALS", 600).max(1);
    let runs = std::env::temp_dir().join(format!("rivals-bench-paired-{}", std::process::id()));
    println!("paired lockstep runs, {trials} trials each, {pairs} pairs");
    println!("  A: {}", a.describe());
    println!("  B: {}", b.describe());
    let mut ratios = Vec::new();
    for pair in 0..pairs {
        let steal = Steal::start();
        let (fa, fb) = if pair % 2 == 0 {
            let fa = a.run(&runs, trials);
            (fa, b.run(&runs, trials))
        } else {
            let fb = b.run(&runs, trials);
            (a.run(&runs, trials), fb)
        };
        ratios.push(fb / fa);
        println!("  pair {:>2}: A {fa:.0}, B {fb:.0} frames/s, B/A {:.3} ({})", pair + 1, fb / fa, steal.label());
    }
    let (mean, half) = mean_interval(&ratios);
    println!("  B/A: median {:.3}, mean {mean:.3} +- {:.3} (95 % t-interval over {pairs} pairs)", median(&ratios), half.unwrap_or(f64::NAN));
    let _ = std::fs::remove_dir_all(&runs);
}
