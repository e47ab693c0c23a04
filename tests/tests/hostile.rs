//! Hostile and broken publishers in a lockstep run of the main job (`fixture-hostile`):
//! perception and both learners run wrapped so that they publish garbage next to every real
//! sample (NaN, infinities, bad enums and indices, the other agent's samples, frames from the far
//! future and the past); a rogue process tries to become a second writer of single-writer
//! topics. The receivers count and refuse every piece of garbage, the bus refuses the rogue, and
//! the run ends with exactly the results of the same run without them.

use std::path::Path;

use rivals_node::stats::NodeReport;
use rivals_tests::{Scratch, assert_nothing_left, logged_pids, rivals, unique_run_id};

const TRIALS: &str = "run.trials=8";

/// Runs the main job (with the hostile fixture if `hostile`); returns the run directory and the
/// agents' final lines.
fn run(s: &Scratch, hostile: bool) -> (std::path::PathBuf, Vec<String>) {
    let mut graph = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml")).unwrap();
    if hostile {
        // The same graph with garbling stand-ins, and a rogue second writer.
        graph = rivals_tests::one_perception(&graph, "name = \"perception\"\nexe = \"fixture-hostile\"\nargs = [\"--wrap\", \"perception\"]\n");
        for agent in ["passer", "interceptor"] {
            graph = graph.replace(&format!("args = [\"--role\", \"{agent}\", \"--policy\", \"learn\", \"--actions\", \"macro\", \"--modules\", \"2\"]"), &format!("args = [\"--wrap\", \"{agent}\"]"));
        }
        graph = graph.replace("exe = \"rivals-agent\"", "exe = \"fixture-hostile\"");
        graph.push_str("\n[[process]]\nname = \"rogue\"\nexe = \"fixture-hostile\"\nargs = [\"--rogue\"]\n");
    }
    let file = s.write(if hostile { "hostile.toml" } else { "plain.toml" }, &graph);
    let id = unique_run_id(if hostile { "hostile" } else { "plain" });
    let out = rivals(s, &["launch", file.to_str().unwrap(), "--run-id", &id, "--set", TRIALS]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout).to_string(), String::from_utf8_lossy(&out.stderr).to_string());
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    // The wrapped nodes add what they sent after a "; hostile:" of their own.
    let mut digests: Vec<String> = stdout.lines().filter_map(|l| l.split("digest ").nth(1)).map(|d| d.split("; hostile").next().unwrap_or(d).to_string()).collect();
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
    for p in ["perception", "passer", "interceptor"] {
        let log = std::fs::read_to_string(attacked.join(format!("logs/{p}.log"))).unwrap();
        assert!(log.contains("rounds of garbage sent"), "{p} ran wrapped: {log}");
    }
    // The rogue second writer was refused on every single-writer topic it tried.
    let rogue = std::fs::read_to_string(attacked.join("logs/rogue.log")).unwrap();
    assert_eq!(rogue.matches("refused: ").count(), 3, "{rogue}");
    assert!(rogue.contains("command/passer: has one writer per run and another process of this run already publishes it"), "{rogue}");
    assert!(!rogue.contains("accepted"), "{rogue}");
}

/// `rivals check` refuses a graph with two writers of a single-writer topic, naming both.
#[test]
fn a_graph_with_two_writers_of_a_topic_is_refused() {
    let s = Scratch::new("two-writers");
    let mut graph = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml")).unwrap();
    graph.push_str("\n[[process]]\nname = \"passer2\"\nexe = \"rivals-agent\"\nargs = [\"--role\", \"passer\"]\n");
    let file = s.write("two.toml", &graph);
    let out = rivals(&s, &["check", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("topic \"command/passer\" has one writer per run, but processes \"passer\" and \"passer2\" both publish it"), "{stderr}");
}
