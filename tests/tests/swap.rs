//! The swap checker on the real launch files: perception and the learners see the same
//! topics with the same types whether the simulator or the robot's cameras, motors and referee
//! surround them.

use rivals_tests::{Scratch, rivals};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_swap_is_invisible_to_perception_and_the_learners() {
    let s = Scratch::new("swap");
    for robot in ["robot.toml", "robot-emulated.toml"] {
        let out = rivals(&s, &["check", &launch_file(robot), "--against", &launch_file("sim.toml")]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("perception-passer, perception-interceptor, passer, interceptor see the same topics with the same types"), "{stdout}");
    }
    // A process one graph lacks is named, and the check fails.
    let out = rivals(&s, &["check", &launch_file("robot.toml"), "--against", &launch_file("sim.toml"), "--processes", "perception-passer,sim"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("process \"sim\" is not in") && stdout.contains("robot.toml"), "{stdout}");
}
