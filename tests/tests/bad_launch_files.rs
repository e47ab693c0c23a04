//! Every bad launch file is rejected before anything starts, with file, line and key.

use rivals_tests::{Scratch, rivals};

fn check(text: &str, expected: &[&str]) {
    let s = Scratch::new("bad");
    let file = s.write("bad.toml", text);
    let out = rivals(&s, &["launch", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    for e in expected {
        assert!(stderr.contains(e), "expected {e:?} in: {stderr}");
    }
    assert!(!s.path.join("runs").exists(), "nothing starts for a bad file");
}

const OK_HEAD: &str = "[run]\nmode = \"lockstep\"\n\n[[process]]\nname = \"clock\"\nexe = \"fixture-clock\"\n";

#[test]
fn unknown_key() {
    check(&format!("{OK_HEAD}colour = \"red\"\n"), &["bad.toml:7:1", "unknown field `colour`"]);
}

#[test]
fn cpus_that_are_not_cpu_numbers() {
    check(&format!("{OK_HEAD}cpus = [0, 5000]\n"), &["bad.toml:5:8", "process \"clock\": cpus: 5000 is not a CPU number (0 to 1023)"]);
    check(&format!("{OK_HEAD}cpus = [-1]\n"), &["bad.toml:7"]);
}

#[test]
fn a_niceness_out_of_the_kernels_range() {
    check(&format!("{OK_HEAD}nice = 20\n"), &["bad.toml:5:8", "process \"clock\": nice = 20: must be -20 to 19"]);
    check(&format!("{OK_HEAD}nice = \"low\"\n"), &["bad.toml:7"]);
}

#[test]
fn unknown_run_key() {
    check("[run]\nmode = \"lockstep\"\nsped = 3\n", &["bad.toml:3:1", "unknown field `sped`"]);
}

#[test]
fn missing_executable() {
    check(&format!("{OK_HEAD}\n[[process]]\nname = \"f\"\nexe = \"no-such-binary\"\n"), &["bad.toml:10:7", "exe \"no-such-binary\" not found"]);
}

#[test]
fn duplicate_name() {
    check(&format!("{OK_HEAD}\n[[process]]\nname = \"clock\"\nexe = \"fixture-follower\"\n"), &["bad.toml:9:8", "duplicate process name \"clock\" (first defined on line 5)"]);
}

#[test]
fn subscription_without_publisher() {
    // The clock subscribes to test/ack, but no follower publishes it.
    check(OK_HEAD, &["bad.toml:5:8", "process \"clock\" subscribes to \"test/ack\", but no process in this launch file publishes it"]);
}

#[test]
fn declared_subscription_without_publisher() {
    check("[[process]]\nname = \"x\"\nexe = \"/bin/true\"\npublishes = []\nsubscribes = [\"camera/passer/front\"]\n", &["bad.toml:5:15", "subscribes to \"camera/passer/front\""]);
}

#[test]
fn bad_mode() {
    check(&format!("{}\n[[process]]\nname = \"f\"\nexe = \"fixture-follower\"\n", OK_HEAD.replace("lockstep", "warp")), &["bad.toml:2:1", "unknown mode \"warp\""]);
}

#[test]
fn a_command_delay_in_realtime_or_beyond_the_camera_queues() {
    let realtime = "[run]\nmode = \"realtime\"\ncommand_delay = 1\n\n[[process]]\nname = \"clock\"\nexe = \"fixture-clock\"\n";
    check(realtime, &["bad.toml:3:1", "run.command_delay: a command delay applies to lockstep runs only"]);
    let deep = "[run]\nmode = \"lockstep\"\ncommand_delay = 4\n\n[[process]]\nname = \"clock\"\nexe = \"fixture-clock\"\n";
    check(deep, &["bad.toml:3:1", "run.command_delay: at most 3 frames"]);
}

#[test]
fn wrong_value_type() {
    check("[run]\nseed = \"seven\"\n", &["bad.toml:2:8", "invalid type"]);
}

#[test]
fn malformed_toml() {
    check("[run\nseed = 1\n", &["bad.toml:1:"]);
}

#[test]
fn bad_override() {
    let s = Scratch::new("badset");
    let file = s.write("ok.toml", &format!("{OK_HEAD}\n[[process]]\nname = \"f\"\nexe = \"fixture-follower\"\n"));
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--set", "process.nobody.args=[]"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--set process.nobody.args=[]: no process named \"nobody\""));
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--set", "run.seed=abc"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("after --set overrides"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn wrong_cli_arguments() {
    let s = Scratch::new("cli");
    let out = rivals(&s, &["launch"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("<FILE>"));
    let out = rivals(&s, &["launch", "nope.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.toml: cannot read launch file"));
}

/// A child that refuses its arguments: its own error, verbatim and named, and no advice that
/// does not apply.
#[test]
fn a_childs_argument_error_is_shown_verbatim() {
    let s = Scratch::new("bad-args");
    let main = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml")).unwrap();
    let file = s.write("sim.toml", &main);
    let out = rivals(&s, &["check", file.to_str().unwrap(), "--set", r#"process.passer.args=["--role","passer","--policy","lern"]"#]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("process \"passer\": `rivals-agent --role passer --policy lern` refused its arguments (exit code 2)"), "{stderr}");
    assert!(stderr.contains("rivals-agent: error: invalid value 'lern' for '--policy <POLICY>'"), "{stderr}");
    assert!(stderr.contains("a similar value exists: 'learn'"), "{stderr}");
    assert!(!stderr.contains("declare `publishes`"), "advice for executables without --ports does not apply: {stderr}");
}

/// Subcommands offer no flags that do nothing: `check` takes no run id.
#[test]
fn check_has_no_run_id_flag() {
    let s = Scratch::new("no-flag");
    let file = s.write("ok.toml", OK_HEAD);
    let out = rivals(&s, &["check", file.to_str().unwrap(), "--run-id", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unexpected argument '--run-id'"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A file split over hosts: two fixtures that feed each other, one per host.
const SPLIT: &str = "[[process]]\nname = \"clock\"\nexe = \"fixture-clock\"\n\n[[process]]\nname = \"follower\"\nexe = \"fixture-follower\"\n";

#[test]
fn split_file_without_a_chosen_host() {
    check(
        &format!("{SPLIT}\n[[host]]\nname = \"a\"\nprocesses = [\"clock\"]\n\n[[host]]\nname = \"b\"\nprocesses = [\"follower\"]\n"),
        &["bad.toml", "splits the run over the hosts [\"a\", \"b\"]", "--host NAME"],
    );
}

#[test]
fn host_names_an_unknown_process() {
    check(&format!("{SPLIT}\n[[host]]\nname = \"a\"\nprocesses = [\"clock\", \"follower\", \"ghost\"]\n"), &["bad.toml:11:35", "host \"a\": no process named \"ghost\""]);
}

#[test]
fn process_on_two_hosts_or_on_none() {
    check(
        &format!("{SPLIT}\n[[host]]\nname = \"a\"\nprocesses = [\"clock\"]\n\n[[host]]\nname = \"b\"\nprocesses = [\"clock\"]\n"),
        &["bad.toml:15:14", "process \"clock\" is on two hosts, \"a\" and \"b\""],
    );
    check(&format!("{SPLIT}\n[[host]]\nname = \"a\"\nprocesses = [\"clock\"]\n"), &["process \"follower\" is on no [[host]]"]);
}

#[test]
fn a_host_part_must_be_a_whole_graph() {
    // Host "a" alone: the clock's input comes from the follower, which runs elsewhere, and no
    // bridge stands in for it.
    let s = Scratch::new("bad");
    let file = s.write("split.toml", &format!("{SPLIT}\n[[host]]\nname = \"a\"\nprocesses = [\"clock\"]\n\n[[host]]\nname = \"b\"\nprocesses = [\"follower\"]\n"));
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--host", "a"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("process \"clock\" subscribes to \"test/ack\", but no process in this launch file publishes it"), "{stderr}");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--host", "c"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(2) && stderr.contains("run.host = \"c\": the file's hosts are [\"a\", \"b\"]"), "{stderr}");
    assert!(!s.path.join("runs").exists(), "nothing starts for a bad file");
}
