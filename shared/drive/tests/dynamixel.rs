//! The Dynamixel board (the `dynamixel2` host side) against the emulator on a pseudo-terminal:
//! the bytes on the line, both protocol implementations, every fault path.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rivals_drive::dynamixel::{DynamixelBoard, DynamixelOptions, to_units};
use rivals_drive::emulator::{Emulator, EmulatorOptions, EventKind};
use rivals_drive::{DriveError, MotorBoard};

struct Running {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Emulator>,
    port: std::path::PathBuf,
}

fn start(options: EmulatorOptions) -> Running {
    serve(Emulator::open(options).unwrap())
}

/// Serves `emulator` on a thread until [`Running::finish`].
fn serve(mut emulator: Emulator) -> Running {
    let port = emulator.port_path().to_path_buf();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            emulator.serve_once(Duration::from_millis(2)).unwrap();
        }
        emulator
    });
    Running { stop, thread, port }
}

impl Running {
    fn finish(self) -> Emulator {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

fn options(port: &std::path::Path, ids: &[u8]) -> DynamixelOptions {
    DynamixelOptions { port: port.to_path_buf(), baud: 1_000_000, ids: ids.to_vec(), reversed: vec![false, true], bus_watchdog_ms: 100 }
}

#[test]
fn wheel_speeds_reach_the_servos_as_goal_velocities() {
    let bus = start(EmulatorOptions { ids: vec![1, 2], ..EmulatorOptions::default() });
    let mut board = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap();
    board.set_wheel_speeds(&[3.0, 3.0]).unwrap();
    board.stop().unwrap();
    let emulator = bus.finish();
    let goals: Vec<(u8, i32)> = emulator
        .events()
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::GoalVelocity(v) => Some((e.id, v)),
            _ => None,
        })
        .collect();
    assert_eq!(goals, [(1, to_units(3.0)), (2, -to_units(3.0)), (1, 0), (2, 0)], "the mirrored wheel turns the other way");
    for id in [1, 2] {
        let kinds: Vec<EventKind> = emulator.events().iter().filter(|e| e.id == id).map(|e| e.kind).collect();
        assert!(kinds.starts_with(&[EventKind::BusWatchdog(0), EventKind::Torque(true), EventKind::BusWatchdog(5)]), "servo {id}: {kinds:?}");
    }
}

#[test]
fn a_servo_that_does_not_answer_is_named() {
    let bus = start(EmulatorOptions { ids: vec![1, 2], mute: vec![2], ..EmulatorOptions::default() });
    let e = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap_err();
    assert!(matches!(e, DriveError::Servo { id: 2, .. }), "{e}");
    assert!(e.to_string().contains("did not answer a ping"), "{e}");
    bus.finish();
}

#[test]
fn a_missing_servo_id_is_named() {
    let bus = start(EmulatorOptions { ids: vec![1], ..EmulatorOptions::default() });
    let e = DynamixelBoard::open(options(&bus.port, &[1, 7])).unwrap_err().to_string();
    assert!(e.contains("servo 7") && e.contains(&bus.port.display().to_string()), "{e}");
    bus.finish();
}

#[test]
fn a_status_packet_with_a_bad_crc_is_refused() {
    let bus = start(EmulatorOptions { ids: vec![1, 2], corrupt_crc: true, ..EmulatorOptions::default() });
    let e = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap_err().to_string();
    assert!(e.contains("servo 1") && e.to_lowercase().contains("checksum"), "{e}");
    bus.finish();
}

#[test]
fn a_missing_port_is_a_clear_error() {
    let e = DynamixelBoard::open(options(std::path::Path::new("/dev/ttyUSB-rivals-missing"), &[1, 2])).unwrap_err().to_string();
    assert!(e.contains("/dev/ttyUSB-rivals-missing"), "{e}");
}

#[test]
fn the_servos_bus_watchdog_stops_them_when_the_host_goes_silent() {
    let bus = start(EmulatorOptions { ids: vec![1, 2], ..EmulatorOptions::default() });
    let mut board = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap();
    board.set_wheel_speeds(&[2.0, 2.0]).unwrap();
    let silent_from = Instant::now();
    // The host dies: nothing more is sent. Wait (on the emulator's own events) for the stop.
    drop(board);
    let mut emulator = bus.finish();
    let deadline = Instant::now() + Duration::from_secs(2);
    while emulator.events().iter().filter(|e| matches!(e.kind, EventKind::WatchdogStop(_))).count() < 2 && Instant::now() < deadline {
        emulator.serve_once(Duration::from_millis(2)).unwrap();
    }
    let stops: Vec<u32> = emulator
        .events()
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::WatchdogStop(ms) => Some(ms),
            _ => None,
        })
        .collect();
    assert_eq!(stops.len(), 2, "both servos stop: {:?}", emulator.events());
    for ms in &stops {
        // Not before the watchdog time; the upper slack is the emulator thread being scheduled late.
        assert!((100..=400).contains(ms), "stopped after {ms} ms of silence, the watchdog is 100 ms");
    }
    assert_eq!([emulator.goal_velocity(1), emulator.goal_velocity(2)], [Some(0), Some(0)]);
    assert!(silent_from.elapsed() >= Duration::from_millis(100));
    // A tripped servo refuses motion until the watchdog is cleared: a new host clears it on open.
    let bus = serve(emulator);
    let mut board = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap();
    board.set_wheel_speeds(&[1.0, 1.0]).unwrap();
    board.stop().unwrap();
    let emulator = bus.finish();
    assert!(emulator.events().iter().any(|e| e.id == 1 && e.kind == EventKind::GoalVelocity(to_units(1.0))), "moves again after re-arming");
}

#[test]
fn a_host_that_was_silent_past_the_watchdog_re_arms_its_servos_and_drives_again() {
    let bus = start(EmulatorOptions { ids: vec![1, 2], ..EmulatorOptions::default() });
    let mut board = DynamixelBoard::open(options(&bus.port, &[1, 2])).unwrap();
    board.set_wheel_speeds(&[2.0, 2.0]).unwrap();
    // The host stalls (it lives, but sends nothing): serve until both servos have tripped.
    let mut emulator = bus.finish();
    let tripped = |e: &Emulator| e.events().iter().filter(|e| matches!(e.kind, EventKind::WatchdogStop(_))).count();
    let deadline = Instant::now() + Duration::from_secs(2);
    while tripped(&emulator) < 2 && Instant::now() < deadline {
        emulator.serve_once(Duration::from_millis(2)).unwrap();
    }
    assert_eq!(tripped(&emulator), 2, "both servos tripped: {:?}", emulator.events());
    assert_eq!(board.rearms(), 0);
    // The host resumes: its next command re-arms them first, so it moves them, and the stop is
    // confirmed by servos that accept goals again.
    let bus = serve(emulator);
    board.set_wheel_speeds(&[1.0, 1.0]).unwrap();
    board.stop().unwrap();
    assert_eq!(board.rearms(), 1);
    assert!(board.describe().contains("re-armed 1 times"), "{}", board.describe());
    let emulator = bus.finish();
    assert!(emulator.events().iter().any(|e| e.id == 1 && e.kind == EventKind::GoalVelocity(to_units(1.0))), "moves again: {:?}", emulator.events());
    assert_eq!([emulator.goal_velocity(1), emulator.goal_velocity(2)], [Some(0), Some(0)]);
}
