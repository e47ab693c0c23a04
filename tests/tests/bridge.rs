//! A run split over two "hosts" on this machine: two launchers, each with its own iceoryx2 run
//! (prefix and root), joined only by two `rivals-bridge` processes over loopback TCP (Zenoh).
//! `launch/split.toml` puts the simulator and perception on the robot and both learners on the
//! workstation.

use std::process::{Child, Command, Output, Stdio};

use rivals_tests::{Scratch, assert_nothing_left, bin, free_port, logged_pids, unique_run_id};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// One host's launcher of `launch/split.toml`, started, not waited for.
fn start_host(s: &Scratch, host: &str, run_id: &str, port: u16, link: &str, sets: &[String]) -> Child {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args: Vec<String> = vec!["launch".into(), launch_file("split.toml"), "--host".into(), host.into(), "--run-id".into(), run_id.into()];
    let own = [format!("args.listen={endpoint:?}"), format!("args.robot={endpoint:?}"), format!("args.link={link:?}")];
    for set in own.iter().chain(sets) {
        args.extend(["--set".to_string(), set.clone()]);
    }
    Command::new(bin("rivals")).args(&args).current_dir(&s.path).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start rivals")
}

struct Split {
    robot: (String, Output),
    workstation: (String, Output),
    /// The test's turn on the machine, held while it checks the run (see [`MACHINE`]).
    _turn: Turn,
}

/// A turn on the machine: with the other lockstep split runs, or alone.
enum Turn {
    Together(#[allow(dead_code)] std::sync::RwLockReadGuard<'static, ()>),
    Alone(#[allow(dead_code)] std::sync::RwLockWriteGuard<'static, ()>),
}

/// The split runs of this file share the machine (each is two launchers and a dozen processes
/// on two cores): the realtime one, whose pass mark is frames on time, runs alone
/// ([`run_split_alone`]); the lockstep ones, whose results do not depend on timing, together.
static MACHINE: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Runs both hosts of the split job with the same overrides and waits for both.
fn run_split(s: &Scratch, tag: &str, sets: &[String], workstation_sets: &[String]) -> Split {
    run_both(s, tag, sets, workstation_sets, Turn::Together(MACHINE.read().unwrap_or_else(|e| e.into_inner())))
}

/// [`run_split`] while no other split run of this file runs.
fn run_split_alone(s: &Scratch, tag: &str, sets: &[String], workstation_sets: &[String]) -> Split {
    run_both(s, tag, sets, workstation_sets, Turn::Alone(MACHINE.write().unwrap_or_else(|e| e.into_inner())))
}

fn run_both(s: &Scratch, tag: &str, sets: &[String], workstation_sets: &[String], turn: Turn) -> Split {
    let port = free_port();
    let link = unique_run_id(tag);
    let (robot_id, ws_id) = (unique_run_id(&format!("{tag}-r")), unique_run_id(&format!("{tag}-w")));
    let robot = start_host(s, "robot", &robot_id, port, &link, sets);
    let mut ws_all = sets.to_vec();
    ws_all.extend_from_slice(workstation_sets);
    let workstation = start_host(s, "workstation", &ws_id, port, &link, &ws_all);
    let split = Split { robot: (robot_id, robot.wait_with_output().unwrap()), workstation: (ws_id, workstation.wait_with_output().unwrap()), _turn: turn };
    for (id, _) in [&split.robot, &split.workstation] {
        assert_nothing_left(id, &logged_pids(&s.path.join("runs").join(id)));
    }
    split
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn read(s: &Scratch, run: &str, file: &str) -> String {
    std::fs::read_to_string(s.path.join("runs").join(run).join(file)).unwrap_or_else(|e| panic!("{run}/{file}: {e}"))
}

/// The learners' summary lines (with their digests of every percept and action), sorted.
fn digests(out: &Output) -> Vec<String> {
    let mut lines: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().filter(|l| l.contains("digest")).map(str::to_string).collect();
    lines.sort();
    lines
}

#[test]
fn the_main_job_split_over_two_hosts_in_lockstep_equals_the_one_host_run_byte_for_byte() {
    split_equals_one_host("split", 0);
}

/// With a command delay the bridges carry frames of consecutive steps at once (the sim a frame
/// ahead of the learners on the other host): still the one-host run with that delay.
#[test]
fn with_a_command_delay_the_split_run_still_equals_the_one_host_run() {
    split_equals_one_host("split-delay", 1);
}

fn split_equals_one_host(tag: &str, command_delay: u32) {
    let s = Scratch::new(tag);
    let sets = ["run.trials=8".to_string(), "run.seed=3".to_string(), format!("run.command_delay={command_delay}")];
    let split = run_split(&s, tag, &sets, &[]);
    let (robot, ws) = (&split.robot, &split.workstation);
    assert!(robot.1.status.success() && ws.1.status.success(), "robot:\n{}\nworkstation:\n{}", text(&robot.1), text(&ws.1));

    let one_id = unique_run_id("one");
    let one =
        Command::new(bin("rivals")).args(["launch", &launch_file("sim.toml"), "--run-id", &one_id, "--set", &sets[0], "--set", &sets[1], "--set", &sets[2]]).current_dir(&s.path).output().unwrap();
    assert!(one.status.success(), "{}", text(&one));

    let learners = digests(&ws.1);
    assert_eq!(learners.len(), 2, "{}", text(&ws.1));
    assert_eq!(learners, digests(&one), "the learners saw the same percepts and chose the same actions");
    for file in ["trials.csv", "learning_curve.csv"] {
        assert_eq!(read(&s, &robot.0, file), read(&s, &one_id, file), "robot {file}");
        assert_eq!(read(&s, &ws.0, file), read(&s, &one_id, file), "workstation {file}");
    }
    for agent in ["passer", "interceptor"] {
        let file = format!("agents/{agent}.trials.csv");
        assert_eq!(read(&s, &ws.0, &file), read(&s, &one_id, &file), "{file}");
    }
    // Nothing was lost on the way, and each bridge sent what the other received.
    let robot_bridge = read(&s, &robot.0, "logs/bridge-robot.log");
    let ws_bridge = read(&s, &ws.0, "logs/bridge-workstation.log");
    let counts = |log: &str| -> (u64, u64) {
        let line = log.lines().find(|l| l.starts_with("bridge ")).unwrap_or_else(|| panic!("no summary in {log}"));
        let n = |word: &str| line.split(&format!("{word} ")).nth(1).and_then(|r| r.split([',', ';']).next()).and_then(|n| n.trim().parse().ok()).unwrap();
        (n("sent"), n("received"))
    };
    let (r_sent, r_received) = counts(&robot_bridge);
    assert_eq!((r_sent, r_received), (counts(&ws_bridge).1, counts(&ws_bridge).0), "{robot_bridge}\n{ws_bridge}");
    assert!(r_sent > 100 && r_received > 100, "{robot_bridge}");
    assert_lossless(&read(&s, &robot.0, "summary.toml"));
    assert_lossless(&read(&s, &ws.0, "summary.toml"));
}

fn assert_lossless(summary: &str) {
    let losses: Vec<&str> = summary.lines().filter(|l| l.starts_with("lost = ")).collect();
    assert!(!losses.is_empty() && losses.iter().all(|l| *l == "lost = 0"), "lockstep loses nothing: {summary}");
}

/// Realtime at 30 Hz, split: commands cross and come back within the frame. Deadline misses
/// are a figure (printed; the bridge benchmark measures them over 3000 frames), not a pass
/// mark: the test fails only when most frames are late.
#[test]
fn the_split_job_runs_in_realtime_and_survives_a_killed_bridge_that_restarts() {
    let s = Scratch::new("split-rt");
    let sets = ["run.mode=\"realtime\"".to_string(), "process.sim.args=[\"--frames\", \"300\"]".to_string()];
    let kill = [
        "process.bridge-workstation.restart=\"on-failure\"".to_string(),
        "process.bridge-workstation.max_restarts=1".to_string(),
        "process.bridge-workstation.env.RIVALS_FAULT_KILL_AT_FRAME=\"120\"".to_string(),
    ];
    let split = run_split_alone(&s, "splitrt", &sets, &kill);
    let (robot, ws) = (&split.robot, &split.workstation);
    assert!(robot.1.status.success() && ws.1.status.success(), "robot:\n{}\nworkstation:\n{}", text(&robot.1), text(&ws.1));
    assert!(text(&ws.1).contains("\"bridge-workstation\" killed by signal 9; restart 1/1"), "{}", text(&ws.1));

    // The robot's side saw the remote go within the lease (2 s) and come back.
    let log = read(&s, &robot.0, "logs/bridge-robot.log");
    let gone = log.lines().find(|l| l.contains("went away")).unwrap_or_else(|| panic!("the loss was not reported: {log}"));
    let silent_ms: u64 = gone.split("last heard from ").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{gone}"));
    assert!(silent_ms <= 3000, "reported {silent_ms} ms after the remote was last heard from (lease 2000 ms): {gone}");
    assert!(log.contains("is back") && log.contains("remote lost 1 times"), "{log}");

    // Commands flowed before and after the restart: the sim heard from both learners in
    // most frames, and most frames were on time.
    let sim = read(&s, &robot.0, "logs/sim.log");
    let line = sim.lines().find(|l| l.contains("deadline misses")).unwrap_or_else(|| panic!("{sim}"));
    println!("split realtime with a killed bridge: {line}");
    let field = |after: &str| -> u64 { line.split(after).nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{after:?} in {line}")) };
    let (misses, commands) = (field("deadline misses "), field("over "));
    assert!(commands >= 2 * 200, "the learners' commands reached the sim in most of 300 frames: {line}");
    assert!(misses < 150, "most frames were late: {line}");
}

#[test]
fn a_lockstep_run_whose_remote_bridge_dies_fails_naming_it() {
    let s = Scratch::new("split-lost");
    let sets = ["run.trials=200".to_string()];
    let kill = ["process.bridge-workstation.env.RIVALS_FAULT_KILL_AT_FRAME=\"300\"".to_string()];
    let split = run_split(&s, "splitlost", &sets, &kill);
    let (robot, ws) = (&split.robot, &split.workstation);
    assert!(!ws.1.status.success() && !robot.1.status.success(), "both sides fail:\n{}\n{}", text(&robot.1), text(&ws.1));
    let said = text(&robot.1);
    assert!(said.contains("bridge-robot") && said.contains("remote bridge \"workstation\"") && said.contains("went away"), "{said}");
}

/// A remote built from another version (here: the test itself, speaking Zenoh with another
/// type name and layout version for `command/passer`) is refused before anything reaches the
/// robot's bus, naming the service and both versions.
#[test]
fn a_remote_with_another_sample_layout_is_refused() {
    use zenoh::Wait;
    let s = Scratch::new("split-mismatch");
    let port = free_port();
    let link = unique_run_id("mismatch");
    let robot_id = unique_run_id("mismatch-r");
    let robot = start_host(&s, "robot", &robot_id, port, &link, &["run.trials=5".to_string()]);

    let mut config = zenoh::Config::default();
    for (key, value) in
        [("mode", "\"peer\"".to_string()), ("listen/endpoints", "[]".to_string()), ("connect/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")), ("scouting/multicast/enabled", "false".to_string())]
    {
        config.insert_json5(key, &value).unwrap();
    }
    let session = zenoh::open(config).wait().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let mut subscribers = Vec::new();
    for topic in ["percept/passer", "percept/interceptor", "world/trial_events"] {
        let tx = tx.clone();
        subscribers.push(
            session
                .declare_subscriber(format!("rivals/{link}/{topic}"))
                .callback(move |_| {
                    let _ = tx.send(());
                })
                .wait()
                .unwrap(),
        );
    }
    let _token = session.liveliness().declare_token(format!("rivals/{link}/bridge/workstation")).wait().unwrap();
    // The robot's bridge forwards once it sees this "workstation"; then answer with a command
    // of another build.
    rx.recv_timeout(std::time::Duration::from_secs(60)).expect("the robot's bridge forwarded frame 0");
    let header = rivals_contract::Header { frame: 0, seq: 0, publish_ns: 1, origin_ns: 1, layout_version: rivals_contract::LAYOUT_VERSION + 1, reserved: 0 };
    let mut bytes = bytemuck::bytes_of(&header).to_vec();
    bytes.extend_from_slice(&[0u8; 32]);
    let encoding = zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema("rivals/Command/v0");
    session.put(format!("rivals/{link}/command/passer"), bytes).encoding(encoding).wait().unwrap();

    let out = robot.wait_with_output().unwrap();
    drop(subscribers);
    let _ = session.close().wait();
    let said = text(&out);
    assert!(!out.status.success(), "{said}");
    assert!(said.contains("command/passer") && said.contains("rivals/Command/v0") && said.contains("rivals/Command/v1"), "{said}");
    assert_nothing_left(&robot_id, &logged_pids(&s.path.join("runs").join(&robot_id)));
}
