//! The world simulator as a source node: each step takes both agents' commands of the frame it
//! published last, steps the world, announces trial ends and starts, and publishes the next
//! frame: the ground truth, and the front and omni camera frames (rendered straight into the
//! loaned samples) of the agents it draws itself ([`SimOptions::render`]; the others' come from
//! [`crate::RenderNode`]s).
//!
//! With a command delay of `d` frames ([`Settings::command_delay`], lockstep) the commands of
//! frame k move the world from frame k+d to k+d+1: after publishing frame k the sim waits only
//! for the commands of frame k-d, so it steps the world and draws frame k+1 while perception
//! and the agents are still on frame k. The first `d` steps of a trial move with no command.
//! Before a frame that ends a trial or the run, the sim waits for every command of the frames it
//! published (a flush), so the trial events still come after everything of the trial before
//! them, as with no delay, and a consumer never sees a trial end before that trial's last frame.

use std::time::Instant;

use rivals_contract::{Agent, Command, GroundTruth, Outcome, TrialEvent, TrialEventKind, topics};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Kind, Node, NodeError, Output, Ports, Settings};
use rivals_vision::SceneConfig;
use rivals_world::World;
use serde::{Deserialize, Serialize};

use crate::boundary::Boundaries;
use crate::render::{Cameras, ground_truth};

/// What the simulator is told besides the run's settings.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Trials (default: the run's).
    pub trials: Option<u32>,
    /// Seed (default: the run's).
    pub seed: Option<u64>,
    /// Stop after this many frames, cutting the trial in progress (0 = no limit).
    pub frames: u64,
    /// The agents whose cameras the simulator draws itself (default: both). The others'
    /// frames are drawn from the ground truth by [`crate::RenderNode`]s.
    pub render: Vec<Agent>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions { trials: None, seed: None, frames: 0, render: Agent::ALL.to_vec() }
    }
}

/// What the simulator keeps at a trial boundary: with per-trial seeding the world needs only
/// the trial number, the rest is the run's bookkeeping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SimState {
    /// Trials complete.
    trial: u32,
    /// The frame the next trial starts on.
    frame: u64,
    /// Outcomes so far, by wire value.
    tally: [u32; 4],
    /// The last trial's outcome and length.
    last_outcome: Option<(Outcome, u32)>,
}

const STATE_MAGIC: &[u8; 8] = b"RIVALSIM";
const STATE_VERSION: u32 = 1;

/// The simulator node.
pub struct SimNode {
    ports: Ports,
    cameras: Cameras,
    truth: Output<GroundTruth>,
    events: Output<TrialEvent>,
    commands: [Input<Command>; 2],
    cfg: SceneConfig,
    options: SimOptions,
    world: Option<World>,
    trials: u32,
    /// The frame published last.
    published: Option<u64>,
    in_trial: bool,
    run_ended: bool,
    last_cmd: [[f64; 3]; 2],
    tally: [u32; 4],
    last_outcome: Option<(Outcome, u32)>,
    started: Option<Instant>,
    boundaries: Option<Boundaries>,
    /// The frame to publish first (a resumed run starts mid-way).
    first_frame: u64,
    /// Frames the commands come late ([`Settings::command_delay`]).
    delay: u64,
    /// The frame the trial in progress started on.
    trial_start: u64,
    /// The world step that ended a trial or the run, held while the commands of every
    /// published frame come in (the flush; with a delay only).
    flushing: Option<Option<rivals_world::Outcome>>,
}

fn velocity(c: &Command) -> [f64; 3] {
    [c.vx as f64, c.vy as f64, c.w as f64]
}

fn wire_outcome(o: rivals_world::Outcome) -> (Outcome, u8) {
    match o {
        rivals_world::Outcome::PasserSuccess { receiver } => (Outcome::PasserSuccess, receiver),
        rivals_world::Outcome::InterceptorSuccess => (Outcome::InterceptorSuccess, 255),
        rivals_world::Outcome::Draw => (Outcome::Draw, 255),
    }
}

impl SimNode {
    /// A simulator of the scene `cfg`.
    pub fn new(cfg: SceneConfig, options: SimOptions) -> SimNode {
        let mut ports = Ports::new();
        let cameras = Cameras::declare(&mut ports, &options.render);
        let truth = ports.output(&topics::GROUND_TRUTH);
        let events = ports.output(&topics::TRIAL_EVENTS);
        let commands = [ports.barrier(&topics::COMMAND_PASSER), ports.barrier(&topics::COMMAND_INTERCEPTOR)];
        SimNode {
            ports,
            cameras,
            truth,
            events,
            commands,
            cfg,
            options,
            world: None,
            trials: 0,
            published: None,
            in_trial: false,
            run_ended: false,
            last_cmd: [[0.0; 3]; 2],
            tally: [0; 4],
            last_outcome: None,
            started: None,
            boundaries: None,
            first_frame: 0,
            delay: 0,
            trial_start: 0,
            flushing: None,
        }
    }

    /// Trials finished so far.
    pub fn trials_done(&self) -> u32 {
        self.tally.iter().sum()
    }

    /// Outcome and length in frames of the last finished trial.
    pub fn last_outcome(&self) -> Option<(Outcome, u32)> {
        self.last_outcome
    }

    /// Frames published so far.
    pub fn frames(&self) -> u64 {
        self.published.map_or(0, |f| f + 1)
    }

    fn state(&self, frame: u64) -> Result<SimState, NodeError> {
        let trial = self.world.as_ref().ok_or_else(|| NodeError::logic("the simulator was not started"))?.trial();
        Ok(SimState { trial, frame, tally: self.tally, last_outcome: self.last_outcome })
    }

    fn world(&mut self) -> Result<&mut World, NodeError> {
        self.world.as_mut().ok_or_else(|| NodeError::logic("the simulator was not started"))
    }

    fn event<I: Io>(&mut self, io: &mut I, frame: u64, kind: TrialEventKind, outcome: Outcome, frames: u32, receiver: u8) -> Result<(), NodeError> {
        let trial = self.world()?.trial();
        let e = TrialEvent { kind: kind.into(), outcome: outcome.into(), receiver, reserved: 0, trial, frames, total_trials: self.trials };
        io.send(self.events, frame, None, e)
    }

    /// Publishes frame `frame`: the ground truth first (the renderers of other processes start
    /// on it), then the camera frames this process draws, from that same ground truth.
    fn publish_frame<I: Io>(&mut self, io: &mut I, frame: u64) -> Result<(), NodeError> {
        let world = self.world.as_ref().ok_or_else(|| NodeError::logic("the simulator was not started"))?;
        let truth = ground_truth(world);
        io.send(self.truth, frame, None, truth)?;
        self.cameras.publish(io, &self.cfg, frame, None, &truth)
    }

    /// The frame whose commands move the world on from frame `published` (`None`: that frame
    /// belongs to the trial before, so the world moves with no command).
    fn commands_of(&self, published: u64) -> Option<u64> {
        published.checked_sub(self.delay).filter(|&f| f >= self.trial_start)
    }

    /// Takes the queued commands of frames before `keep_from` and applies those of frame
    /// `applies`; later ones stay queued for the next step. One naming the other agent, or of a
    /// frame after `published` (not published yet), is garbage: refused and counted.
    fn take_commands<I: Io>(&mut self, io: &mut I, published: u64, keep_from: u64, applies: Option<u64>) -> Result<(), NodeError> {
        for i in 0..2 {
            while let Some(h) = io.peek(self.commands[i].any())? {
                if h.frame >= keep_from && h.frame <= published {
                    break;
                }
                let Some(c) = io.recv(self.commands[i])? else { break };
                if c.payload().agent as usize != i || c.header().frame > published {
                    drop(c);
                    io.reject(self.commands[i].any());
                } else if Some(c.header().frame) == applies {
                    self.last_cmd[i] = velocity(c.payload());
                }
            }
        }
        Ok(())
    }

    fn end_run<I: Io>(&mut self, io: &mut I, frame: u64) -> Result<Flow, NodeError> {
        if !self.run_ended {
            self.event(io, frame, TrialEventKind::RunEnd, Outcome::None, 0, 255)?;
            self.run_ended = true;
        }
        Ok(Flow::Finished)
    }
}

impl Node for SimNode {
    fn name(&self) -> &str {
        "sim"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn kind(&self) -> Kind {
        Kind::Source
    }

    fn barrier_frame(&self, published: u64) -> Option<u64> {
        if self.flushing.is_some() { Some(published) } else { self.commands_of(published) }
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        self.trials = self.options.trials.unwrap_or(settings.trials);
        self.delay = if settings.mode.is_lockstep() { u64::from(settings.command_delay) } else { 0 };
        let seed = self.options.seed.unwrap_or(settings.seed);
        let mut world = World::new(self.cfg.world.clone(), seed).map_err(NodeError::logic)?;
        self.boundaries = Boundaries::of(settings, self.name(), STATE_MAGIC, STATE_VERSION);
        if let Some(b) = self.boundaries.as_mut() {
            let resumed: Option<SimState> = match settings.resume {
                Some(k) => b.load(k)?,
                None => None,
            };
            match resumed {
                Some(s) => {
                    world.resume_after(s.trial);
                    (self.tally, self.last_outcome, self.first_frame) = (s.tally, s.last_outcome, s.frame);
                }
                None => b.save(0, &SimState { trial: 0, frame: 0, tally: [0; 4], last_outcome: None })?,
            }
        }
        self.world = Some(world);
        self.started = Some(Instant::now());
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        let mut frame = self.first_frame;
        if let Some(last) = self.published {
            let outcome = match self.flushing.take() {
                // The flush is over: every command of the frames published is in, and none of
                // them moves the world any more.
                Some(outcome) => {
                    self.take_commands(io, last, last + 1, None)?;
                    outcome
                }
                None => {
                    let applies = self.commands_of(last);
                    self.take_commands(io, last, applies.map_or(self.trial_start, |f| f + 1), applies)?;
                    let [passer, interceptor] = if applies.is_some() { self.last_cmd } else { [[0.0; 3]; 2] };
                    let outcome = self.world()?.step(passer, interceptor).outcome;
                    let cut = self.options.frames > 0 && last + 1 >= self.options.frames;
                    if self.delay > 0 && (outcome.is_some() || cut) {
                        // Commands of the frames in flight are still coming: wait for them
                        // (`barrier_frame`) before the events that end the trial or the run.
                        self.flushing = Some(outcome);
                        return Ok(Flow::Continue);
                    }
                    outcome
                }
            };
            frame = last + 1;
            if let Some(o) = outcome {
                let (outcome, receiver) = wire_outcome(o);
                self.tally[outcome as usize] += 1;
                let frames = self.world()?.frame();
                self.last_outcome = Some((outcome, frames));
                self.event(io, frame, TrialEventKind::End, outcome, frames, receiver)?;
                self.in_trial = false;
                let trial = self.world()?.trial();
                if self.boundaries.as_ref().is_some_and(|b| b.due(trial)) {
                    let state = self.state(frame)?;
                    if let Some(b) = self.boundaries.as_mut() {
                        b.save(trial, &state)?;
                    }
                }
            } else if self.options.frames > 0 && frame >= self.options.frames {
                return self.end_run(io, frame);
            }
        }
        if !self.in_trial {
            if self.trials_done() >= self.trials || (self.options.frames > 0 && frame >= self.options.frames) {
                return self.end_run(io, frame);
            }
            self.world()?.start_trial();
            self.event(io, frame, TrialEventKind::Start, Outcome::None, 0, 255)?;
            self.in_trial = true;
            self.trial_start = frame;
        }
        self.publish_frame(io, frame)?;
        self.published = Some(frame);
        Ok(Flow::Continue)
    }

    fn stop<I: Io>(&mut self, io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        let frame = self.frames();
        if self.world.is_some() {
            self.end_run(io, frame)?;
        }
        if let Some(b) = &self.boundaries {
            eprintln!("recovery: {}", b.report());
        }
        let secs = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        let t = &self.tally;
        Ok(format!(
            "sim: {} trials, {frame} frames in {secs:.2} s ({:.0} frames/s); passer {} interceptor {} draw {}",
            self.world.as_ref().map_or(0, |w| w.trial()),
            frame as f64 / secs.max(1e-9),
            t[Outcome::PasserSuccess as usize],
            t[Outcome::InterceptorSuccess as usize],
            t[Outcome::Draw as usize]
        ))
    }
}
