//! A robot's motor driver as a node: `command/<agent>` through the safety gate and the drive's
//! kinematics to a [`MotorBoard`], and what was sent on `motors/<agent>`.
//!
//! Safety, each part tested: the command watchdog zeroes the wheels when no command came within
//! its time (the node is also stepped on a timer for it); `robot/estop` latches every driver at
//! zero until a re-arm, and the latch is kept in the run directory so a restarted driver starts
//! stopped; non-finite commands are refused at the port and again by the gate; shutdown (a stop
//! request, the end of the run) zeroes and confirms; a panic zeroes through the board's
//! emergency stop from the panic hook; and the servos' own bus watchdog, armed by the board,
//! stops them if this process or its link dies.

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use rivals_contract::{Agent, Command, DriveState, EStop, EStopAction, MAX_WHEELS, WheelSpeeds, topics};
use rivals_drive::{Decision, DriveConfig, EmergencyStop, MotorBoard, SafetyGate};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};

/// Opens the board when the node starts (a graph can be checked without the hardware).
pub type BoardOpener = Box<dyn FnMut(&DriveConfig) -> Result<Box<dyn MotorBoard>, rivals_drive::DriveError>>;

/// Resend the current wheel speeds at least this often (keeps the servos' bus watchdog fed
/// while the robot stands still).
const REFRESH: Duration = Duration::from_millis(40);
/// How often the node wakes without input to run its watchdog.
const POLL: Duration = Duration::from_millis(10);

/// The stop a panic hook fires (one per process: one driver per process).
static EMERGENCY: OnceLock<EmergencyStop> = OnceLock::new();

/// The motor driver node.
pub struct MotorsNode {
    ports: Ports,
    agent: Agent,
    commands: Input<Command>,
    estop: Input<EStop>,
    out: Output<WheelSpeeds>,
    config: DriveConfig,
    open: BoardOpener,
    board: Option<Box<dyn MotorBoard>>,
    gate: SafetyGate,
    current: [f64; MAX_WHEELS],
    last_sent: Option<Instant>,
    last_frame: u64,
    latch: Option<PathBuf>,
    sent: u64,
    /// Commands received (finite or not).
    received: u32,
}

/// What the stop line adds when most commands were clamped: the learners ask for more than the
/// drive can do (a robot trained in a simulation of a faster base), which a user should see.
fn clamping_note(clamped: u32, commands: u32, top_forward_speed: f64) -> String {
    if commands > 0 && clamped * 2 > commands {
        format!(" (most commands asked for more than this drive's top forward speed, {top_forward_speed:.2} m/s, or a move it cannot make: each was scaled down)")
    } else {
        String::new()
    }
}

impl MotorsNode {
    /// The driver of `agent`'s wheels with `config`; `open` opens its board at start.
    pub fn new(agent: Agent, config: DriveConfig, open: BoardOpener) -> MotorsNode {
        let mut ports = Ports::new();
        let commands = ports.input(&topics::command(agent));
        let estop = ports.input(&topics::ESTOP);
        let out = ports.output(&topics::wheels(agent));
        let gate = SafetyGate::new(Duration::from_millis(config.watchdog_ms));
        MotorsNode { ports, agent, commands, estop, out, config, open, board: None, gate, current: [0.0; MAX_WHEELS], last_sent: None, last_frame: 0, latch: None, sent: 0, received: 0 }
    }

    fn board(&mut self) -> Result<&mut Box<dyn MotorBoard>, NodeError> {
        self.board.as_mut().ok_or_else(|| NodeError::logic("the motor board was not opened"))
    }

    /// Sends `self.current` to the board and publishes it.
    fn send<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        let n = self.config.kinematics.wheels();
        let speeds = self.current;
        self.board()?.set_wheel_speeds(&speeds[..n]).map_err(|e| NodeError::logic(e.to_string()))?;
        self.last_sent = Some(Instant::now());
        self.sent += 1;
        let rejected = self.gate.rejected + io.rejected(self.commands.any()) as u32;
        let sample = WheelSpeeds {
            agent: self.agent.into(),
            state: self.gate.state().into(),
            n_wheels: n as u8,
            reserved: 0,
            speeds: speeds.map(|s| s as f32),
            clamped: self.gate.clamped,
            rejected,
            watchdog_stops: self.gate.watchdog_stops,
        };
        io.send(self.out, self.last_frame, None, sample)
    }

    fn apply<I: Io>(&mut self, io: &mut I, decision: Decision) -> Result<(), NodeError> {
        match decision {
            Decision::Drive(w) => self.current = w.speeds,
            Decision::Zero => self.current = [0.0; MAX_WHEELS],
            Decision::Rejected => return Ok(()),
        }
        self.send(io)
    }

    fn set_latch(&self, engaged: bool) -> Result<(), NodeError> {
        let Some(path) = &self.latch else { return Ok(()) };
        let done = if engaged { std::fs::write(path, b"engaged\n") } else { std::fs::remove_file(path).or_else(|e| if e.kind() == std::io::ErrorKind::NotFound { Ok(()) } else { Err(e) }) };
        done.map_err(|e| NodeError::logic(format!("e-stop latch {}: {e}", path.display())))
    }
}

impl Node for MotorsNode {
    fn name(&self) -> &str {
        "motors"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn poll_interval(&self) -> Option<Duration> {
        Some(POLL)
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        let board = (self.open)(&self.config).map_err(|e| NodeError::logic(e.to_string()))?;
        if let Some(stop) = board.emergency_stop()
            && EMERGENCY.set(stop).is_ok()
        {
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                if let Some(stop) = EMERGENCY.get() {
                    stop.fire();
                }
                previous(info);
            }));
        }
        self.board = Some(board);
        tracing::info!(
            "drive: top forward speed {:.2} m/s (wheels at most {} rad/s); a faster command is scaled down to it, its direction kept",
            self.config.kinematics.top_forward_speed(self.config.max_wheel_speed),
            self.config.max_wheel_speed
        );
        if let Some(dir) = &settings.run_dir {
            let dir = dir.join("estop");
            std::fs::create_dir_all(&dir).map_err(|e| NodeError::logic(format!("{}: {e}", dir.display())))?;
            let path = dir.join(if settings.process.is_empty() { "motors" } else { &settings.process });
            if path.exists() {
                tracing::warn!("the e-stop is engaged (latched before a restart): the wheels stay at zero until `rivals estop --rearm`");
                self.gate.engage();
            }
            self.latch = Some(path);
        }
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        while let Some(e) = io.recv(self.estop)? {
            match e.payload().action() {
                Ok(EStopAction::Engage) => {
                    drop(e);
                    self.set_latch(true)?;
                    let d = self.gate.engage();
                    self.apply(io, d)?;
                    tracing::warn!("e-stop engaged: wheels at zero until re-armed");
                }
                Ok(EStopAction::Rearm) => {
                    drop(e);
                    if self.gate.rearm() {
                        self.set_latch(false)?;
                        tracing::info!("e-stop re-armed: the next command moves the wheels");
                    }
                }
                Err(_) => {}
            }
        }
        let now = Instant::now();
        while let Some(c) = io.recv(self.commands)? {
            let (frame, cmd) = (c.header().frame, *c.payload());
            drop(c);
            self.last_frame = frame;
            self.received += 1;
            let d = self.gate.command([cmd.vx, cmd.vy, cmd.w], now, &self.config.kinematics, self.config.max_wheel_speed);
            self.apply(io, d)?;
        }
        if let Some(d) = self.gate.tick(Instant::now()) {
            self.apply(io, d)?;
        }
        if self.last_sent.is_none_or(|t| t.elapsed() >= REFRESH) {
            if self.gate.state() != DriveState::Running {
                self.current = [0.0; MAX_WHEELS];
            }
            self.send(io)?;
        }
        Ok(Flow::Continue)
    }

    fn stop<I: Io>(&mut self, io: &mut I, ended: Ended) -> Result<String, NodeError> {
        self.gate.shut_down();
        self.current = [0.0; MAX_WHEELS];
        let stopped = match self.board.as_mut() {
            Some(board) => board.stop().map_err(|e| NodeError::logic(format!("stopping the wheels: {e}"))),
            None => Ok(()),
        };
        if self.board.is_some() {
            let _ = self.send(io);
        }
        stopped?;
        let board = self.board.as_ref().map_or("no board".to_string(), |b| b.describe());
        let rejected = self.gate.rejected + io.rejected(self.commands.any()) as u32;
        Ok(format!(
            "motors {}: {} wheel-speed sets sent to {board}, {} of {} commands clamped{}, {rejected} rejected, {} watchdog stops, wheels zeroed ({ended:?})",
            self.agent.name(),
            self.sent,
            self.gate.clamped,
            self.received + io.rejected(self.commands.any()) as u32,
            clamping_note(self.gate.clamped, self.received, self.config.kinematics.top_forward_speed(self.config.max_wheel_speed)),
            self.gate.watchdog_stops
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::clamping_note;

    #[test]
    fn the_stop_line_names_the_top_speed_only_when_most_commands_were_clamped() {
        assert!(clamping_note(1561, 1655, 0.24).contains("top forward speed, 0.24 m/s"));
        assert_eq!(clamping_note(800, 1655, 0.24), "");
        assert_eq!(clamping_note(0, 0, 0.24), "");
    }
}
