//! `run.command_delay`: the command an agent sends for frame k moves the world from frame
//! k + delay to k + delay + 1, and the first `delay` steps of a trial move with no command.

use rivals_contract::{Agent, Command, GroundTruth, topics};
use rivals_node::local::Local;
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};
use rivals_nodes::{SimNode, SimOptions};
use rivals_vision::SceneConfig;

/// Answers every ground-truth frame with both agents' commands: the passer turns at `turn_at`
/// only, every other command is zero. Keeps the passer's heading of every frame.
struct Driver {
    ports: Ports,
    truth: Input<GroundTruth>,
    commands: [Output<Command>; 2],
    turn_at: u64,
    headings: Vec<(u64, f32)>,
}

impl Driver {
    fn new(turn_at: u64) -> Driver {
        let mut ports = Ports::new();
        let truth = ports.input(&topics::GROUND_TRUTH);
        let commands = [ports.output(&topics::COMMAND_PASSER), ports.output(&topics::COMMAND_INTERCEPTOR)];
        Driver { ports, truth, commands, turn_at, headings: Vec::new() }
    }
}

impl Node for Driver {
    fn name(&self) -> &str {
        "driver"
    }
    fn ports(&self) -> &Ports {
        &self.ports
    }
    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        while let Some(t) = io.recv(self.truth)? {
            let (frame, heading) = (t.header().frame, t.payload().robots[0][2]);
            drop(t);
            self.headings.push((frame, heading));
            for (i, agent) in Agent::ALL.iter().enumerate() {
                let w = if i == 0 && frame == self.turn_at { 3.0 } else { 0.0 };
                io.send(self.commands[i], frame, None, Command { agent: *agent as u8, w, ..Command::default() })?;
            }
        }
        Ok(Flow::Continue)
    }
    fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
        Ok("driver".into())
    }
}

/// The passer's headings, frame by frame, over a 12-frame run with the given delay.
fn headings(command_delay: u32, turn_at: u64) -> Vec<(u64, f32)> {
    let mut g = Local::new(Settings { trials: 1, command_delay, ..Settings::default() });
    g.add(SimNode::new(SceneConfig::default(), SimOptions { render: vec![], frames: 12, ..SimOptions::default() })).unwrap();
    let driver = g.add(Driver::new(turn_at)).unwrap();
    g.run().unwrap();
    g.node::<Driver>(driver).unwrap().headings.clone()
}

/// The first frame whose heading differs from the trial's first.
fn first_turned(h: &[(u64, f32)]) -> Option<u64> {
    h.iter().find(|(_, theta)| *theta != h[0].1).map(|&(f, _)| f)
}

#[test]
fn a_command_moves_the_world_delay_frames_later() {
    for delay in 0..=2 {
        let h = headings(delay, 4);
        assert_eq!(h.iter().map(|&(f, _)| f).collect::<Vec<_>>(), (0..12).collect::<Vec<_>>(), "every frame published once, in order (delay {delay})");
        assert_eq!(first_turned(&h), Some(4 + 1 + u64::from(delay)), "the turn of frame 4 with delay {delay}: {h:?}");
    }
}

#[test]
fn with_a_delay_the_first_steps_of_a_trial_move_with_no_command() {
    // The command of frame 0 acts from frame 1 without a delay, from frame 2 with one.
    assert_eq!(first_turned(&headings(0, 0)), Some(1));
    assert_eq!(first_turned(&headings(1, 0)), Some(2));
}

#[test]
fn a_delay_beyond_the_camera_queues_or_in_realtime_is_refused() {
    let vars = |delay: &str, mode: &str| {
        let (delay, mode) = (delay.to_string(), mode.to_string());
        Settings::from_vars(move |v| match v {
            Settings::RUN_ID => Some("t".into()),
            Settings::COMMAND_DELAY => Some(delay.clone()),
            Settings::MODE => Some(mode.clone()),
            _ => None,
        })
    };
    assert_eq!(vars("1", "lockstep").unwrap().command_delay, 1);
    let e = vars("4", "lockstep").unwrap_err().to_string();
    assert!(e.contains("RIVALS_COMMAND_DELAY") && e.contains("at most 3"), "{e}");
    let e = vars("1", "realtime").unwrap_err().to_string();
    assert!(e.contains("RIVALS_COMMAND_DELAY") && e.contains("lockstep runs only"), "{e}");
    assert!(vars("x", "lockstep").is_err());
    let s = Settings { command_delay: 2, ..Settings::default() };
    assert!(s.to_env().contains(&(Settings::COMMAND_DELAY, "2".to_string())));
}
