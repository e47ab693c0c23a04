//! A hostile publisher joins a lockstep run of the main job and publishes garbage on both
//! agents' command and percept topics (`fixture-hostile`). The simulator and the learners count
//! and refuse every piece, never fail on one, and the run ends with exactly the results of the
//! same run without the intruder.

use std::path::Path;

use rivals_node::stats::NodeReport;
use rivals_tests::{Scratch, assert_nothing_left, logged_pids, rivals, unique_run_id};

const TRIALS: &str = "run.trials=8";

/// Runs the main job (with the hostile fixture if `hostile`); returns the run directory and the
/// agents' final lines.
fn run(s: &Scratch, hostile: bool) -> (std::path::PathBuf, Vec<String>) {
    let mut graph = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml")).unwrap();
    if hostile {
        graph.push_str("\n[[process]]\nname = \"hostile\"\nexe = \"fixture-hostile\"\n");
    }
    let file = s.write(if hostile { "hostile.toml" } else { "plain.toml" }, &graph);
    let id = unique_run_id(if hostile { "hostile" } else { "plain" });
    let out = rivals(s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", TRIALS]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout).to_string(), String::from_utf8_lossy(&out.stderr).to_string());
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    let mut digests: Vec<String> = stdout.lines().filter_map(|l| l.split("digest ").nth(1)).map(str::to_string).collect();
    digests.sort();
    (dir, digests)
}

fn report(dir: &Path, process: &str) -> NodeReport {
    toml::from_str(&std::fs::read_to_string(NodeReport::path(dir, process)).unwrap()).unwrap()
}

#[test]
fn garbage_from_a_hostile_publisher_is_refused_and_changes_no_result() {
    let s = Scratch::new("hostile");
    let (plain, plain_digests) = run(&s, false);
    let (attacked, attacked_digests) = run(&s, true);
    assert_eq!(attacked_digests.len(), 2);
    assert_eq!(attacked_digests, plain_digests, "the learners learned the same");
    for f in ["trials.csv", "learning_curve.csv"] {
        assert_eq!(std::fs::read_to_string(attacked.join(f)).unwrap(), std::fs::read_to_string(plain.join(f)).unwrap(), "{f}");
    }
    // Every receiver counted what it refused.
    let sim = report(&attacked, "sim");
    for topic in ["command/passer", "command/interceptor"] {
        assert!(sim.inputs[topic].rejected > 0, "sim refused nothing on {topic}: {:?}", sim.inputs);
        assert_eq!(report(&plain, "sim").inputs[topic].rejected, 0);
    }
    for agent in ["passer", "interceptor"] {
        let topic = format!("percept/{agent}");
        assert!(report(&attacked, agent).inputs[&topic].rejected > 0, "{agent} refused nothing: {:?}", report(&attacked, agent).inputs);
    }
    let log = std::fs::read_to_string(attacked.join("logs/hostile.log")).unwrap();
    assert!(log.contains("garbage samples sent"), "{log}");
}
