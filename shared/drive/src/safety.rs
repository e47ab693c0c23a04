//! The safety gate every command passes before it reaches a board: non-finite values are
//! rejected (and counted; they never reach a motor), an engaged e-stop holds the wheels at zero
//! until an explicit re-arm, and the command watchdog zeroes the wheels when no command came
//! within its time. Pure logic on explicit time stamps, so each rule is tested exactly.

use std::time::{Duration, Instant};

use rivals_contract::DriveState;

use crate::{Kinematics, WheelSpeeds};

/// What the gate decided for a command or a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Send these wheel speeds.
    Drive(WheelSpeeds),
    /// Send zero to every wheel (watchdog, e-stop).
    Zero,
    /// Refused (non-finite): send nothing new.
    Rejected,
}

/// Counters and state of the gate.
#[derive(Debug, Clone)]
pub struct SafetyGate {
    watchdog: Duration,
    last_command: Option<Instant>,
    state: DriveState,
    /// Commands rejected (non-finite values).
    pub rejected: u32,
    /// Commands clamped (not executable as asked).
    pub clamped: u32,
    /// Times the watchdog stopped the wheels.
    pub watchdog_stops: u32,
}

impl SafetyGate {
    /// A gate whose watchdog trips `watchdog` after the last command. It starts stopped (as if
    /// the watchdog had tripped): wheels move only after a command.
    pub fn new(watchdog: Duration) -> SafetyGate {
        SafetyGate { watchdog, last_command: None, state: DriveState::Watchdog, rejected: 0, clamped: 0, watchdog_stops: 0 }
    }

    /// The current state.
    pub fn state(&self) -> DriveState {
        self.state
    }

    /// A command `(vx, vy, w)` arrived at `now`.
    pub fn command(&mut self, v: [f32; 3], now: Instant, kinematics: &Kinematics, max_wheel_speed: f64) -> Decision {
        if v.iter().any(|x| !x.is_finite()) {
            self.rejected += 1;
            return Decision::Rejected;
        }
        match self.state {
            DriveState::EStopped | DriveState::Stopped => return Decision::Zero,
            DriveState::Running | DriveState::Watchdog => {}
        }
        self.last_command = Some(now);
        self.state = DriveState::Running;
        let wheels = kinematics.inverse(v[0] as f64, v[1] as f64, v[2] as f64, max_wheel_speed);
        if wheels.clamped {
            self.clamped += 1;
        }
        Decision::Drive(wheels)
    }

    /// Time passed to `now` with no command: `Some(Zero)` when the watchdog trips now.
    pub fn tick(&mut self, now: Instant) -> Option<Decision> {
        let stale = self.last_command.is_none_or(|t| now.saturating_duration_since(t) >= self.watchdog);
        if self.state == DriveState::Running && stale {
            self.state = DriveState::Watchdog;
            self.watchdog_stops += 1;
            return Some(Decision::Zero);
        }
        None
    }

    /// Engages the e-stop: zero now, and until [`SafetyGate::rearm`].
    pub fn engage(&mut self) -> Decision {
        if self.state != DriveState::Stopped {
            self.state = DriveState::EStopped;
        }
        Decision::Zero
    }

    /// Releases an engaged e-stop; the wheels move again only with the next command. False if
    /// it was not engaged.
    pub fn rearm(&mut self) -> bool {
        if self.state != DriveState::EStopped {
            return false;
        }
        self.state = DriveState::Watchdog;
        self.last_command = None;
        true
    }

    /// Shutting down: zero, and refuse every later command.
    pub fn shut_down(&mut self) -> Decision {
        self.state = DriveState::Stopped;
        Decision::Zero
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DIFF: Kinematics = Kinematics::Differential { wheel_radius: 0.05, track_width: 0.2 };

    #[test]
    fn the_watchdog_stops_within_its_bound_and_a_command_resumes() {
        let t0 = Instant::now();
        let ms = |m: u64| t0 + Duration::from_millis(m);
        let mut g = SafetyGate::new(Duration::from_millis(100));
        assert!(matches!(g.command([0.2, 0.0, 0.0], t0, &DIFF, 100.0), Decision::Drive(_)));
        assert_eq!(g.tick(ms(99)), None, "not before the bound");
        assert_eq!(g.tick(ms(100)), Some(Decision::Zero), "at the bound");
        assert_eq!(g.tick(ms(150)), None, "once per stop");
        assert_eq!((g.state(), g.watchdog_stops), (DriveState::Watchdog, 1));
        assert!(matches!(g.command([0.2, 0.0, 0.0], ms(160), &DIFF, 100.0), Decision::Drive(_)));
        assert_eq!(g.state(), DriveState::Running);
    }

    #[test]
    fn the_e_stop_latches_until_an_explicit_rearm() {
        let t = Instant::now();
        let mut g = SafetyGate::new(Duration::from_millis(100));
        g.command([0.2, 0.0, 0.0], t, &DIFF, 100.0);
        assert_eq!(g.engage(), Decision::Zero);
        for _ in 0..3 {
            assert_eq!(g.command([0.2, 0.0, 0.0], t, &DIFF, 100.0), Decision::Zero, "commands do not release it");
        }
        assert_eq!(g.tick(t + Duration::from_secs(5)), None);
        assert_eq!(g.state(), DriveState::EStopped);
        assert!(g.rearm());
        assert!(!g.rearm(), "re-arming twice is refused");
        assert_eq!(g.state(), DriveState::Watchdog, "re-armed, but still at rest until a new command");
        assert!(matches!(g.command([0.2, 0.0, 0.0], t, &DIFF, 100.0), Decision::Drive(_)));
    }

    #[test]
    fn non_finite_commands_are_rejected_and_counted() {
        let t = Instant::now();
        let mut g = SafetyGate::new(Duration::from_millis(100));
        for v in [[f32::NAN, 0.0, 0.0], [0.0, f32::INFINITY, 0.0], [0.0, 0.0, f32::NEG_INFINITY]] {
            assert_eq!(g.command(v, t, &DIFF, 100.0), Decision::Rejected);
        }
        assert_eq!(g.rejected, 3);
        assert_eq!(g.state(), DriveState::Watchdog, "a rejected command does not feed the watchdog");
    }

    #[test]
    fn after_shut_down_nothing_moves() {
        let t = Instant::now();
        let mut g = SafetyGate::new(Duration::from_millis(100));
        g.command([0.2, 0.0, 0.0], t, &DIFF, 100.0);
        assert_eq!(g.shut_down(), Decision::Zero);
        assert_eq!(g.command([0.2, 0.0, 0.0], t, &DIFF, 100.0), Decision::Zero);
        assert!(!g.rearm());
    }
}
