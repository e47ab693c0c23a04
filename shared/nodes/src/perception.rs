//! Perception as a node: each agent's front and omni camera frames of one frame become one
//! percept (continuous features, visibility flags, state indices of the paper's spaces).
//! Camera frames know nothing of trials: the trial and the frame in it come from the trial
//! events, applied up to the frame being perceived.

use std::collections::VecDeque;

use rivals_contract::{Agent, CameraFrame, CameraKind, Percept, TrialEvent, TrialEventKind, topics};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports};
use rivals_vision::{Perceiver, SceneConfig, robot, to_percept};

/// One agent's camera inputs and percept output.
#[derive(Clone, Copy)]
struct Pipe {
    agent: Agent,
    front: Input<CameraFrame>,
    omni: Input<CameraFrame>,
    out: Output<Percept>,
}

/// The trial a frame belongs to, from the trial events: the latest start at or before it.
/// Frames of different cameras may arrive out of order (realtime cameras in separate
/// processes), so the recent starts are kept, not only the last one.
#[derive(Debug, Default, Clone)]
struct TrialClock {
    /// `(start frame, trial)`, in frame order, the newest [`TrialClock::KEEP`].
    starts: VecDeque<(u64, u32)>,
}

impl TrialClock {
    const KEEP: usize = 16;

    fn started(&mut self, frame: u64, trial: u32) {
        self.starts.push_back((frame, trial));
        if self.starts.len() > Self::KEEP {
            self.starts.pop_front();
        }
    }

    /// `(trial, frame in trial)` of `frame`; `(0, 0)` before the first start.
    fn at(&self, frame: u64) -> (u32, u32) {
        match self.starts.iter().rev().find(|(start, _)| *start <= frame) {
            Some((start, trial)) => (*trial, (frame - start) as u32),
            None => (0, 0),
        }
    }
}

/// The perception node.
pub struct PerceptionNode {
    ports: Ports,
    cfg: SceneConfig,
    pipes: Vec<Pipe>,
    /// Each pipe's segmenters (a frame that states where it changed is scanned only there).
    perceivers: Vec<Perceiver>,
    events: Input<TrialEvent>,
    pending_events: VecDeque<(u64, TrialEvent)>,
    clock: TrialClock,
    published: u64,
    run_over: bool,
}

impl PerceptionNode {
    /// Perception of both agents with the camera models of `cfg` (they must match the sim's or
    /// the real cameras').
    pub fn new(cfg: SceneConfig) -> PerceptionNode {
        PerceptionNode::for_agents(cfg, Agent::ALL)
    }

    /// Perception of `agents` only: its ports are those agents' cameras and percepts, so one
    /// perception process per robot can run beside its robot's camera source on one core.
    pub fn for_agents(cfg: SceneConfig, agents: &[Agent]) -> PerceptionNode {
        let mut ports = Ports::new();
        let mut pipes = Vec::new();
        for agent in Agent::ALL.iter().filter(|a| agents.contains(a)) {
            let front = ports.input(&topics::camera(*agent, CameraKind::Front));
            let omni = ports.input(&topics::camera(*agent, CameraKind::Omni));
            let out = ports.output(&topics::percept(*agent));
            pipes.push(Pipe { agent: *agent, front, omni, out });
        }
        let events = ports.input(&topics::TRIAL_EVENTS);
        let perceivers = vec![Perceiver::default(); pipes.len()];
        PerceptionNode { ports, cfg, pipes, perceivers, events, pending_events: VecDeque::new(), clock: TrialClock::default(), published: 0, run_over: false }
    }
}

fn check_size(frame: &CameraFrame, w: u16, h: u16, topic: &str) -> Result<(), NodeError> {
    if frame.width != w || frame.height != h {
        return Err(NodeError::port(topic, format!("frame is {}x{}, the scene's camera model says {w}x{h}", frame.width, frame.height)));
    }
    Ok(())
}

impl PerceptionNode {
    /// Queues every trial event that arrived.
    fn drain_events<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        while let Some(e) = io.recv(self.events)? {
            let (frame, event) = (e.header().frame, *e.payload());
            self.run_over |= event.kind().map_err(|e| NodeError::Logic(format!("{}: {e}", topics::TRIAL_EVENTS.name)))? == TrialEventKind::RunEnd;
            self.pending_events.push_back((frame, event));
        }
        Ok(())
    }

    /// Applies the trial events stamped up to `frame`.
    fn advance_clock(&mut self, frame: u64) {
        while let Some((f, e)) = self.pending_events.front().copied() {
            if f > frame {
                break;
            }
            self.pending_events.pop_front();
            if e.kind() == Ok(TrialEventKind::Start) {
                self.clock.started(f, e.trial);
            }
        }
    }

    /// Takes what arrived for pipe `i`; publishes a percept for every front + omni pair of one
    /// frame (a frame whose twin never came is skipped).
    fn pump<I: Io>(&mut self, io: &mut I, i: usize) -> Result<(), NodeError> {
        let Pipe { agent, front, omni, out } = self.pipes[i];
        loop {
            let (Some(hf), Some(ho)) = (io.peek(front.any())?, io.peek(omni.any())?) else { return Ok(()) };
            if hf.frame < ho.frame {
                io.discard(front.any())?;
                continue;
            }
            if ho.frame < hf.frame {
                io.discard(omni.any())?;
                continue;
            }
            let (Some(f), Some(o)) = (io.recv(front)?, io.recv(omni)?) else { return Ok(()) };
            let cams = &self.cfg.cameras;
            check_size(f.payload(), cams.front.width, cams.front.height, "front camera")?;
            check_size(o.payload(), cams.omni.size, cams.omni.size, "omni camera")?;
            let features = self.perceivers[i].features(robot(agent), cams, f.payload(), o.payload());
            let frame = hf.frame;
            drop((f, o));
            // The frame's trial events were published before its camera frames, so they are
            // queued by now (perhaps not at the start of this step): take them first.
            self.drain_events(io)?;
            self.advance_clock(frame);
            let (trial, trial_frame) = self.clock.at(frame);
            let percept = to_percept(agent, trial, trial_frame, &features);
            io.send(out, frame, Some(hf.origin_ns), percept)?;
            self.published += 1;
        }
    }
}

impl Node for PerceptionNode {
    fn name(&self) -> &str {
        "perception"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        self.drain_events(io)?;
        for i in 0..self.pipes.len() {
            self.pump(io, i)?;
        }
        Ok(if self.run_over { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        let lost: u64 = self.pipes.iter().map(|p| io.gaps(p.front.any()) + io.gaps(p.omni.any())).sum();
        let (whole, changed) = self.perceivers.iter().map(Perceiver::counts).fold((0, 0), |a, c| (a.0 + c.0, a.1 + c.1));
        Ok(format!("perception: {} percepts published, {lost} camera frames lost; {changed} of {} images scanned only where they changed", self.published, whole + changed))
    }
}

#[cfg(test)]
mod tests {
    use super::{PerceptionNode, TrialClock};
    use rivals_contract::{Agent, CameraKind, topics};
    use rivals_node::Node;
    use rivals_vision::SceneConfig;

    #[test]
    fn perception_of_one_agent_has_only_that_agents_ports() {
        let node = PerceptionNode::for_agents(SceneConfig::default(), &[Agent::Interceptor]);
        let decl = node.ports().decl();
        let names = |v: &[rivals_node::PortDecl]| v.iter().map(|p| p.topic.clone()).collect::<Vec<_>>();
        let mut inputs = names(&decl.inputs);
        inputs.sort();
        let mut want: Vec<String> = CameraKind::ALL.iter().map(|k| topics::camera(Agent::Interceptor, *k).name.to_string()).collect();
        want.push(topics::TRIAL_EVENTS.name.to_string());
        want.sort();
        assert_eq!(inputs, want);
        assert_eq!(names(&decl.outputs), vec![topics::percept(Agent::Interceptor).name.to_string()]);
        let both = PerceptionNode::new(SceneConfig::default());
        assert_eq!(both.ports().decl().outputs.len(), 2);
    }

    #[test]
    fn a_frame_older_than_the_newest_start_belongs_to_the_trial_before() {
        let mut c = TrialClock::default();
        assert_eq!(c.at(5), (0, 0));
        c.started(10, 1);
        c.started(50, 2);
        assert_eq!(c.at(60), (2, 10));
        assert_eq!(c.at(45), (1, 35), "a late frame of another camera process");
        assert_eq!(c.at(3), (0, 0));
    }
}
