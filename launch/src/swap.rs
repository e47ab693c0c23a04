//! The swap checker: do the processes two graphs share (perception and the learners, when the
//! simulator is swapped for cameras, motors and a referee) see the same topics with the same
//! types in both? `rivals check launch/robot.toml --against launch/sim.toml`.

use std::collections::BTreeSet;
use std::fmt;

use crate::launch_file::{Plan, ResolvedProcess};

/// One way the two graphs differ for a shared process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Difference {
    /// A process named for the check is missing from one graph.
    MissingProcess {
        /// The process.
        process: String,
        /// The graph (file) without it.
        graph: String,
    },
    /// A shared process has a port in one graph only.
    Port {
        /// The process.
        process: String,
        /// "subscribes to" or "publishes".
        what: &'static str,
        /// The topic and its type.
        topic: String,
        /// The graph that has it.
        has: String,
        /// The graph that does not.
        lacks: String,
    },
    /// A shared process's port has another type in the other graph.
    PortType {
        /// The process.
        process: String,
        /// The topic.
        topic: String,
        /// Type in the first graph, and the graph.
        first: (String, String),
        /// Type in the second graph, and the graph.
        second: (String, String),
    },
    /// A topic a shared process reads is published in one graph and not in the other, or with
    /// another type than the reader expects.
    Feed {
        /// The reading process.
        process: String,
        /// The topic.
        topic: String,
        /// The graph where the feed is wrong.
        graph: String,
        /// What is wrong.
        why: String,
    },
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Difference::MissingProcess { process, graph } => write!(f, "process {process:?} is not in {graph}"),
            Difference::Port { process, what, topic, has, lacks } => write!(f, "process {process:?} {what} {topic} in {has}, not in {lacks}"),
            Difference::PortType { process, topic, first, second } => write!(f, "process {process:?}: {topic} is {} in {} and {} in {}", first.0, first.1, second.0, second.1),
            Difference::Feed { process, topic, graph, why } => write!(f, "process {process:?} reads {topic}, but in {graph} {why}"),
        }
    }
}

fn name(plan: &Plan) -> String {
    plan.file.display().to_string()
}

fn find<'a>(plan: &'a Plan, process: &str) -> Option<&'a ResolvedProcess> {
    plan.processes.iter().find(|p| p.spec.name.get_ref() == process)
}

/// `(topic, type)` of a process's inputs or outputs.
fn ports(p: &ResolvedProcess, inputs: bool) -> BTreeSet<(String, String)> {
    let topics = if inputs { &p.subscribes } else { &p.publishes };
    topics.iter().map(|t| (t.clone(), p.topic_type(t).unwrap_or_else(|| "?".into()))).collect()
}

/// Why `topic` (read as `want`) is not fed right in `plan`, if it is not.
fn feed_problem(plan: &Plan, topic: &str, want: &str) -> Option<String> {
    let writers: Vec<&ResolvedProcess> = plan.processes.iter().filter(|q| q.publishes.iter().any(|t| t == topic)).collect();
    if writers.is_empty() {
        return (!plan.run.external.iter().any(|t| t == topic)).then(|| "no process publishes it".to_string());
    }
    writers.iter().find_map(|w| {
        let got = w.topic_type(topic).unwrap_or_else(|| "?".into());
        (got != want).then(|| format!("{:?} publishes it as {got}, not {want}", w.spec.name.get_ref()))
    })
}

/// The differences between `first` and `second` for `processes` (default: every process
/// whose name is in both graphs). Empty: the swap is invisible to them.
pub fn compare(first: &Plan, second: &Plan, processes: Option<&[String]>) -> Vec<Difference> {
    let shared: Vec<String> = match processes {
        Some(list) => list.to_vec(),
        None => first.processes.iter().map(|p| p.spec.name.get_ref().clone()).filter(|n| find(second, n).is_some()).collect(),
    };
    let mut out = Vec::new();
    for process in shared {
        let (Some(a), Some(b)) = (find(first, &process), find(second, &process)) else {
            for (plan, p) in [(first, find(first, &process)), (second, find(second, &process))] {
                if p.is_none() {
                    out.push(Difference::MissingProcess { process: process.clone(), graph: name(plan) });
                }
            }
            continue;
        };
        for (inputs, what) in [(true, "subscribes to"), (false, "publishes")] {
            let (pa, pb) = (ports(a, inputs), ports(b, inputs));
            let topics: BTreeSet<&String> = pa.iter().chain(&pb).map(|(t, _)| t).collect();
            for topic in topics {
                let ta = pa.iter().find(|(t, _)| t == topic).map(|(_, ty)| ty);
                let tb = pb.iter().find(|(t, _)| t == topic).map(|(_, ty)| ty);
                match (ta, tb) {
                    (Some(x), Some(y)) if x != y => {
                        out.push(Difference::PortType { process: process.clone(), topic: topic.clone(), first: (x.clone(), name(first)), second: (y.clone(), name(second)) })
                    }
                    (Some(x), None) => out.push(Difference::Port { process: process.clone(), what, topic: format!("{topic} ({x})"), has: name(first), lacks: name(second) }),
                    (None, Some(y)) => out.push(Difference::Port { process: process.clone(), what, topic: format!("{topic} ({y})"), has: name(second), lacks: name(first) }),
                    _ => {}
                }
            }
        }
        for (topic, want) in ports(a, true).intersection(&ports(b, true)) {
            for plan in [first, second] {
                if let Some(why) = feed_problem(plan, topic, want) {
                    out.push(Difference::Feed { process: process.clone(), topic: topic.clone(), graph: name(plan), why });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launch_file::test_plans::{plan, process};

    fn sim() -> Plan {
        plan(
            "sim.toml",
            vec![
                process("sim", &["camera/passer/front", "world/trial_events"], &["command/passer"]),
                process("perception", &["percept/passer"], &["camera/passer/front", "world/trial_events"]),
                process("passer", &["command/passer"], &["percept/passer", "world/trial_events"]),
            ],
        )
    }

    #[test]
    fn an_equivalent_swap_has_no_differences() {
        let robot = plan(
            "robot.toml",
            vec![
                process("camera", &["camera/passer/front"], &["percept/passer"]),
                process("referee", &["world/trial_events"], &["percept/passer"]),
                process("perception", &["percept/passer"], &["camera/passer/front", "world/trial_events"]),
                process("passer", &["command/passer"], &["percept/passer", "world/trial_events"]),
                process("motors", &["motors/passer"], &["command/passer"]),
            ],
        );
        assert_eq!(compare(&robot, &sim(), None), vec![]);
    }

    #[test]
    fn a_missing_feed_and_a_missing_port_are_named() {
        let robot = plan("robot.toml", vec![process("perception", &["percept/passer"], &["camera/passer/front"]), process("passer", &["command/passer"], &["percept/passer", "world/trial_events"])]);
        let d: Vec<String> = compare(&robot, &sim(), None).iter().map(|d| d.to_string()).collect();
        assert!(d.contains(&"process \"perception\" subscribes to world/trial_events (rivals/TrialEvent/v1) in sim.toml, not in robot.toml".to_string()), "{d:#?}");
        assert!(d.contains(&"process \"perception\" reads camera/passer/front, but in robot.toml no process publishes it".to_string()), "{d:#?}");
        assert!(d.iter().any(|l| l.contains("passer") && l.contains("world/trial_events") && l.contains("robot.toml")), "{d:#?}");
        let named = compare(&robot, &sim(), Some(&["referee".to_string()]));
        assert_eq!(
            named,
            vec![Difference::MissingProcess { process: "referee".into(), graph: "robot.toml".into() }, Difference::MissingProcess { process: "referee".into(), graph: "sim.toml".into() }]
        );
    }

    #[test]
    fn a_mistyped_topic_is_named() {
        let mut robot = sim();
        robot.file = "robot.toml".into();
        robot.processes[0].declared = Some(rivals_node::PortsDecl {
            inputs: vec![],
            outputs: vec![rivals_node::PortDecl { topic: "camera/passer/front".into(), type_name: "rivals/CameraFrame/v1".into(), role: None, optional: false }],
        });
        let d: Vec<String> = compare(&robot, &sim(), None).iter().map(|d| d.to_string()).collect();
        assert_eq!(
            d,
            [
                "process \"sim\": camera/passer/front is rivals/CameraFrame/v1 in robot.toml and rivals/CameraFrame/v3 in sim.toml",
                "process \"perception\" reads camera/passer/front, but in robot.toml \"sim\" publishes it as rivals/CameraFrame/v1, not rivals/CameraFrame/v3"
            ],
            "{d:#?}"
        );
    }
}
