//! A motor driver that panics stops its wheels: the node's panic hook fires the board's
//! prepared emergency stop. Alone in its test binary (a panic hook is process-wide).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rivals_contract::Agent;
use rivals_drive::dynamixel::{DynamixelBoard, DynamixelOptions, to_units};
use rivals_drive::emulator::{Emulator, EmulatorOptions, EventKind};
use rivals_drive::{DriveConfig, Kinematics, MotorBoard};
use rivals_node::{Node, Settings};
use rivals_nodes::MotorsNode;

#[test]
fn a_panicking_driver_zeroes_the_wheels_from_its_panic_hook() {
    let mut emulator = Emulator::open(EmulatorOptions { ids: vec![1, 2], ..EmulatorOptions::default() }).unwrap();
    let port = emulator.port_path().to_path_buf();
    let panicked_flag = Arc::new(AtomicBool::new(false));
    let flag = panicked_flag.clone();
    // Serves until, after the panic, both servos were set to zero again (or 5 s passed).
    let bus = std::thread::spawn(move || {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let zeroed = |e: &Emulator| {
            [1u8, 2].iter().all(|id| e.events().iter().rev().find(|ev| ev.id == *id && matches!(ev.kind, EventKind::GoalVelocity(_))).is_some_and(|ev| ev.kind == EventKind::GoalVelocity(0)))
        };
        while std::time::Instant::now() < deadline && !(flag.load(Ordering::Relaxed) && zeroed(&emulator)) {
            emulator.serve_once(Duration::from_millis(2)).unwrap();
        }
        emulator
    });
    let dynamixel = DynamixelOptions { port, baud: 1_000_000, ids: vec![1, 2], reversed: vec![false, false], bus_watchdog_ms: 0 };
    let config = DriveConfig { max_wheel_speed: 6.0, watchdog_ms: 100, kinematics: Kinematics::Differential { wheel_radius: 0.033, track_width: 0.16 }, dynamixel };
    // The board starts with the wheels turning (as if a command had just been executed).
    let open = Box::new(|c: &DriveConfig| -> Result<Box<dyn MotorBoard>, rivals_drive::DriveError> {
        let mut board = DynamixelBoard::open(c.dynamixel.clone())?;
        board.set_wheel_speeds(&[2.0, 2.0])?;
        Ok(Box::new(board))
    });
    let mut node = MotorsNode::new(Agent::Passer, config, open);
    node.start(&Settings::default()).unwrap();
    let panicked = std::panic::catch_unwind(|| panic!("a bug in the driver"));
    assert!(panicked.is_err());
    panicked_flag.store(true, Ordering::Relaxed);
    let emulator = bus.join().unwrap();
    let goals: Vec<(u8, i32)> = emulator.events().iter().filter_map(|e| if let EventKind::GoalVelocity(v) = e.kind { Some((e.id, v)) } else { None }).collect();
    assert_eq!(goals, [(1, to_units(2.0)), (2, to_units(2.0)), (1, 0), (2, 0)], "turning, then zeroed by the panic hook");
}
