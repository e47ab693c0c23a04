//! The real-robot graph without hardware: `launch/robot-emulated.toml` (cameras playing raw
//! YUYV / MJPEG frames through the same decode path, motor drivers talking Dynamixel Protocol
//! 2.0 to emulated servo buses on pseudo-terminals, the referee, perception and both learners)
//! in realtime at 30 Hz. Alone in its test binary: the realtime run has the cores to itself.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rivals_contract::{Command, DriveState, WheelSpeeds};
use rivals_drive::DriveConfig;
use rivals_drive::dynamixel::to_units;
use rivals_drive::emulator::{EventKind, read_log};
use rivals_tests::{Scratch, assert_nothing_left, logged_pids, rivals, unique_run_id};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// `(frame, payload)` of every message of `topic`.
fn samples<T: bytemuck::Pod>(file: &Path, topic: &str) -> Vec<(u64, T)> {
    let mut rec = rivals_recording::Recording::open(file).unwrap();
    let mut out = Vec::new();
    rec.scan(|m| {
        if m.channel.topic == topic {
            let header: rivals_contract::Header = bytemuck::pod_read_unaligned(&m.data[..40]);
            out.push((header.frame, bytemuck::pod_read_unaligned(&m.data[40..40 + size_of::<T>()])));
        }
    });
    out
}

#[test]
fn the_emulated_robot_learns_in_realtime_drives_its_servos_and_stops_when_its_driver_dies() {
    let s = Scratch::new("robot");
    // 930 frames (31 s at 30 Hz) in one trial: the automatic decisions are switched off, so
    // the trial lasts until its time-out. The passer's driver kills itself at frame 600.
    let file = s.write(
        "robot.toml",
        &format!(
            r#"include = ["{}"]

[args]
trials = 1
trial_frames = 930
auto_start_gap = 0
touch_distance = 0.0
pass_distance = 1000.0

[[process]]
name = "motors-passer"
env = {{ RIVALS_FAULT_KILL_AT_FRAME = "600" }}

[[process]]
name = "recorder"
exe = "rivals-logger"
args = ["--topics", "command/passer,command/interceptor,motors/passer,motors/interceptor"]
"#,
            launch_file("robot-emulated.toml")
        ),
    );
    let id = unique_run_id("robot");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let run_dir = s.path.join("runs").join(&id);
    assert!(out.status.success(), "stdout: {stdout}\nstderr: {}", String::from_utf8_lossy(&out.stderr));

    // Realtime, in phase: every camera captured its 30 Hz frames and perception answered them.
    // How many percepts missed their period is a figure, printed here (README: 0 on an idle
    // machine in most runs; a stall of the machine shows as a burst), not a pass/fail timing:
    // the test fails only when perception cannot keep up at all (most frames late).
    let summary: toml::Value = toml::from_str(&std::fs::read_to_string(run_dir.join("summary.toml")).unwrap()).unwrap();
    for camera in ["camera-passer-front", "camera-passer-omni", "camera-interceptor-front", "camera-interceptor-omni"] {
        let stats = &summary["processes"][camera]["stats"];
        let deadlines = &stats["deadline_misses"];
        let (frames, misses) = (deadlines["frames"].as_integer().unwrap(), deadlines["misses"].as_integer().unwrap());
        eprintln!("{camera}: {misses} deadline misses in {frames} frames");
        assert!(frames >= 900, "{camera}: {stats}");
        assert!(misses < frames / 2, "{camera}: most percepts were late: {stats}");
    }
    // The learners acted on every frame of the trial.
    let record = run_dir.join("recording.mcap");
    let drive = DriveConfig::load(Path::new(&launch_file("drives/mecanum.toml"))).unwrap();
    let wheels_n = drive.kinematics.wheels();
    let sign = |i: usize| if drive.dynamixel.reversed.get(i).copied().unwrap_or(false) { -1 } else { 1 };
    for agent in ["passer", "interceptor"] {
        let commands: BTreeMap<u64, Command> = samples::<Command>(&record, &format!("command/{agent}")).into_iter().collect();
        assert!(commands.len() >= 900, "{agent}: {} commands", commands.len());
        assert!(commands.values().any(|c| c.vx != 0.0 || c.w != 0.0), "{agent} never moved");
        // Every wheel-speed set sent while running is the drive's kinematics of that frame's command.
        let wheels = samples::<WheelSpeeds>(&record, &format!("motors/{agent}"));
        let running: Vec<&(u64, WheelSpeeds)> = wheels.iter().filter(|(_, w)| w.state == u8::from(DriveState::Running)).collect();
        assert!(running.len() >= 800, "{agent}: {} wheel-speed sets while running", running.len());
        let mut sent: Vec<BTreeSet<i32>> = vec![BTreeSet::from([0]); wheels_n];
        for (frame, w) in &running {
            let c = commands.get(frame).unwrap_or_else(|| panic!("{agent}: wheel speeds for frame {frame} without its command"));
            let expected = drive.kinematics.inverse(c.vx as f64, c.vy as f64, c.w as f64, drive.max_wheel_speed);
            for (i, sent) in sent.iter_mut().enumerate() {
                assert!((w.speeds[i] as f64 - expected.speeds[i]).abs() < 1e-4, "{agent} frame {frame}: wheel {i} {} vs {}", w.speeds[i], expected.speeds[i]);
                sent.insert(sign(i) * to_units(w.speeds[i] as f64));
            }
        }
        // The recorder records until the drivers have stopped (the launcher stops it after
        // them): the last wheel speeds on record are the driver's zeroing at its stop.
        let (_, last) = wheels.last().unwrap_or_else(|| panic!("{agent}: no wheel speeds"));
        assert_eq!(last.state, u8::from(DriveState::Stopped), "{agent}: the last wheel speeds recorded are the shutdown's");
        assert!(last.speeds.iter().all(|&v| v == 0.0), "{agent}: the shutdown zeroed the wheels: {:?}", last.speeds);
        // What the servos received is what the driver sent (mirrored wheels turn the other way).
        let servo_log = read_log(&run_dir.join(format!("servos-{agent}.csv"))).unwrap();
        for (i, &id) in drive.dynamixel.ids.iter().enumerate() {
            let goals: BTreeSet<i32> = servo_log.iter().filter(|e| e.id == id).filter_map(|e| if let EventKind::GoalVelocity(v) = e.kind { Some(v) } else { None }).collect();
            assert!(goals.iter().any(|v| *v != 0), "{agent}: servo {id} never moved");
            assert!(goals.is_subset(&sent[i]), "{agent}: servo {id} got {:?}, never sent", goals.difference(&sent[i]).collect::<Vec<_>>());
            // The run's end stopped the driver (SIGTERM), which zeroed the wheels before the bus went.
            let last = servo_log.iter().rev().find(|e| e.id == id && matches!(e.kind, EventKind::GoalVelocity(_)));
            assert_eq!(last.map(|e| e.kind), Some(EventKind::GoalVelocity(0)), "{agent}: servo {id} ends at rest");
        }
    }
    // The passer's driver was killed: its servos' own bus watchdog stopped them within its
    // 100 ms, and the restarted driver drove them again.
    let servo_log = read_log(&run_dir.join("servos-passer.csv")).unwrap();
    let stops: Vec<(u8, u32, u64)> = servo_log.iter().filter_map(|e| if let EventKind::WatchdogStop(ms) = e.kind { Some((e.id, ms, e.t_ns)) } else { None }).collect();
    assert_eq!(stops.iter().map(|s| s.0).collect::<BTreeSet<_>>(), drive.dynamixel.ids.iter().copied().collect::<BTreeSet<_>>(), "every servo stopped: {stops:?}");
    for (id, ms, _) in &stops {
        eprintln!("servo {id} of the passer stopped {ms} ms after the killed driver's last packet (bus watchdog 100 ms)");
        assert!((100..=400).contains(ms), "servo {id}: {ms} ms");
    }
    let stopped_at = stops.iter().map(|s| s.2).min().unwrap();
    assert!(servo_log.iter().any(|e| e.t_ns > stopped_at && matches!(e.kind, EventKind::GoalVelocity(v) if v != 0)), "the restarted driver moves the servos again");
    assert_eq!(summary["processes"]["motors-passer"]["restarts"].as_integer(), Some(1), "the driver was restarted once: {summary}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}
