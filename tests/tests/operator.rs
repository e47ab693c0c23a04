//! The operator of the emulated robot: `rivals trial` with its refusals and `rivals estop`,
//! against a live run, confirmed by the referee's state, the drivers' reports and the servos.

use std::process::{Command, Stdio};
use std::time::Duration;

use rivals_drive::emulator::{EventKind, read_log};
use rivals_tests::{Scratch, assert_nothing_left, bin, logged_pids, rivals, unique_run_id, wait_until};

/// The launcher, interrupted if the test fails before the run ends (so nothing is left).
struct Launcher(std::process::Child);

impl Drop for Launcher {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: SIGINT to our own child.
            unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
            let _ = self.0.wait();
        }
    }
}

fn run_cmd(s: &Scratch, args: &[&str]) -> (bool, String) {
    let out = rivals(s, args);
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

#[test]
fn trials_and_the_e_stop_are_the_operators() {
    let s = Scratch::new("operator");
    let file = s.write(
        "robot.toml",
        &format!(
            "include = [\"{}/../launch/robot-emulated.toml\"]\n\n[args]\ntrials = 1\ntrial_frames = 100000\nauto_start_gap = \"off\"\ntouch_distance = 0.0\npass_distance = 1000.0\n",
            env!("CARGO_MANIFEST_DIR")
        ),
    );
    let id = unique_run_id("operator");
    let mut launcher =
        Launcher(Command::new(bin("rivals")).args(["launch", file.to_str().unwrap(), "--run-id", &id, "--quiet"]).current_dir(&s.path).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap());
    let ctx = rivals_bus::RunContext::new(&id).unwrap();
    assert!(wait_until(Duration::from_secs(60), || ctx.is_live()), "the run did not come up");
    // The first command waits for the referee's first state (the run starting up).
    let (ok, out) = run_cmd(&s, &["trial", "draw", "--run", &id, "--timeout-s", "60"]);
    assert!(!ok && out.contains("refused: no trial is running"), "an end with no trial running: {out}");
    let (ok, out) = run_cmd(&s, &["trial", "start", "--run", &id]);
    assert!(ok && out.contains("trial 1 started"), "{out}");
    let (ok, out) = run_cmd(&s, &["trial", "start", "--run", &id]);
    assert!(!ok && out.contains("trial 1 is running"), "a start while one runs: {out}");
    let (ok, out) = run_cmd(&s, &["trial", "resume", "--run", &id]);
    assert!(!ok && out.contains("not paused"), "{out}");
    let (ok, out) = run_cmd(&s, &["estop", "--run", &id]);
    assert!(ok && out.contains("e-stop engaged (latched): passer, interceptor"), "{out}");
    let engaged_at = rivals_contract::monotonic_ns();
    // The robots stay stopped however long the e-stop is engaged (commands keep coming).
    let (ok, out) = run_cmd(&s, &["trial", "resume", "--run", &id]);
    assert!(!ok, "{out}");
    let rearm_sent = rivals_contract::monotonic_ns();
    let (ok, out) = run_cmd(&s, &["estop", "--run", &id, "--rearm"]);
    assert!(ok && out.contains("e-stop re-armed: passer, interceptor"), "{out}");
    let (ok, out) = run_cmd(&s, &["trial", "pause", "--run", &id]);
    assert!(ok && out.contains("paused"), "{out}");
    let (ok, out) = run_cmd(&s, &["trial", "interceptor", "--run", &id]);
    assert!(ok && out.contains("trial 1 ended: interceptor"), "{out}");
    // One trial was asked for: the referee ends the run.
    let status = launcher.0.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(launcher.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "{stderr}");
    let run_dir = s.path.join("runs").join(&id);
    let trials = std::fs::read_to_string(run_dir.join("trials.csv")).unwrap();
    assert_eq!(trials.lines().count(), 2, "one trial: {trials}");
    assert!(trials.lines().nth(1).unwrap().contains("interceptor"), "{trials}");
    // While the e-stop was engaged no servo was given a non-zero goal velocity.
    for agent in ["passer", "interceptor"] {
        let log = read_log(&run_dir.join(format!("servos-{agent}.csv"))).unwrap();
        let during: Vec<_> = log.iter().filter(|e| e.t_ns > engaged_at && e.t_ns < rearm_sent).filter(|e| matches!(e.kind, EventKind::GoalVelocity(v) if v != 0)).collect();
        let moved_after = log.iter().any(|e| e.t_ns > rearm_sent && matches!(e.kind, EventKind::GoalVelocity(v) if v != 0));
        assert!(moved_after, "{agent}: the servos move again after the re-arm");
        assert!(during.is_empty(), "{agent}: servos moved while the e-stop was engaged: {during:?}");
    }
    let referee = std::fs::read_to_string(run_dir.join("logs/referee.log")).unwrap();
    assert!(referee.contains("referee: 1 trials ended, 3 operator requests applied, 0 refused"), "{referee}");
    assert_nothing_left(&id, &logged_pids(&run_dir));
}
