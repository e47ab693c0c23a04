//! Two nodes in one process: [`Chain`] runs two reactive nodes as one node, stepped in order on
//! one thread. A lane of a graph (one robot's perception and its learner) then hands each frame
//! on inside the process: what `first` publishes for `then` still crosses the transport as a
//! sample (recordable, checked like any other, byte for byte what the two processes would
//! exchange), and `then` reads it in the same step instead of after a switch to another process.
//!
//! Each node keeps its own ports and its own queues (both may read the same topic, as two
//! processes would): the chain's ports are `first`'s inputs, then `then`'s, then both nodes'
//! outputs, a topic both publish opened once. An input of `then` on a topic `first` publishes is
//! declared [`Role::Passive`]: it is fed within the step that published it, so its arrival must
//! not wake the process a second time.

use rivals_contract::{Header, Sample};

use crate::io::Io;
use crate::ports::{AnyInput, AnyOutput, Input, Output, Ports, Role};
use crate::{Ended, Flow, Kind, Node, NodeError, Settings, Waker};

/// Where one node's port indices sit among the chain's.
#[derive(Debug, Clone, Default)]
struct PortMap {
    inputs: Vec<usize>,
    outputs: Vec<usize>,
}

impl PortMap {
    fn input(&self, index: usize) -> Result<usize, NodeError> {
        self.inputs.get(index).copied().ok_or_else(|| NodeError::logic(format!("input #{index} is not declared")))
    }

    fn output(&self, index: usize) -> Result<usize, NodeError> {
        self.outputs.get(index).copied().ok_or_else(|| NodeError::logic(format!("output #{index} is not declared")))
    }
}

/// Two reactive nodes run as one (see the module docs).
pub struct Chain<A, B> {
    name: String,
    first: A,
    then: B,
    ports: Ports,
    first_map: PortMap,
    then_map: PortMap,
    /// Whether `first` and `then` finished (a finished node is not stepped again).
    finished: [bool; 2],
}

impl<A: Node, B: Node> Chain<A, B> {
    /// `first` then `then`, stepped in that order at every step of the chain, which is named
    /// `name`. Both must be [`Kind::Reactive`].
    pub fn new(name: impl Into<String>, first: A, then: B) -> Result<Chain<A, B>, NodeError> {
        for (name, kind) in [(first.name(), first.kind()), (then.name(), then.kind())] {
            if kind != Kind::Reactive {
                return Err(NodeError::logic(format!("{name} is a source: only reactive nodes can share a process with another node")));
            }
        }
        let mut ports = Ports::new();
        let mut first_map = PortMap::default();
        let mut then_map = PortMap::default();
        let fed_within: Vec<String> = first.ports().decl().outputs.iter().map(|o| o.topic.clone()).collect();
        for (decl, map, inner) in [(first.ports().decl(), &mut first_map, false), (then.ports().decl(), &mut then_map, true)] {
            for input in &decl.inputs {
                let role = match input.role.unwrap_or(Role::Wake) {
                    Role::Wake if inner && fed_within.contains(&input.topic) => Role::Passive,
                    role => role,
                };
                map.inputs.push(ports.push_input(input, role));
            }
        }
        for (decl, map) in [(first.ports().decl(), &mut first_map), (then.ports().decl(), &mut then_map)] {
            for output in &decl.outputs {
                map.outputs.push(ports.push_output(output));
            }
        }
        Ok(Chain { name: name.into(), first, then, ports, first_map, then_map, finished: [false; 2] })
    }
}

impl<A: Node, B: Node> Node for Chain<A, B> {
    fn name(&self) -> &str {
        &self.name
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn poll_interval(&self) -> Option<std::time::Duration> {
        match (self.first.poll_interval(), self.then.poll_interval()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn blocks_at_once(&self) -> bool {
        self.first.blocks_at_once() && self.then.blocks_at_once()
    }

    fn attach_waker(&mut self, waker: &Waker) -> bool {
        let first = self.first.attach_waker(waker);
        self.then.attach_waker(waker) || first
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        self.first.start(settings)?;
        self.then.start(settings)
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        if !self.finished[0] {
            self.finished[0] = self.first.step(&mut Mapped { io: &mut *io, map: &self.first_map })? == Flow::Finished;
        }
        if !self.finished[1] {
            self.finished[1] = self.then.step(&mut Mapped { io: &mut *io, map: &self.then_map })? == Flow::Finished;
        }
        Ok(if self.finished == [true; 2] { Flow::Finished } else { Flow::Continue })
    }

    /// Stops both (also when the first fails to stop); their summary lines, one per line.
    fn stop<I: Io>(&mut self, io: &mut I, ended: Ended) -> Result<String, NodeError> {
        let first = self.first.stop(&mut Mapped { io: &mut *io, map: &self.first_map }, ended);
        let then = self.then.stop(&mut Mapped { io: &mut *io, map: &self.then_map }, ended);
        Ok(format!("{}\n{}", first?, then?))
    }
}

/// One node's view of the chain's [`Io`]: its port indices translated to the chain's.
struct Mapped<'a, I> {
    io: &'a mut I,
    map: &'a PortMap,
}

impl<I: Io> Mapped<'_, I> {
    fn any_input(&self, input: AnyInput) -> Result<AnyInput, NodeError> {
        Ok(AnyInput(self.map.input(input.0)?))
    }

    fn any_output(&self, output: AnyOutput) -> Result<AnyOutput, NodeError> {
        Ok(AnyOutput(self.map.output(output.0)?))
    }
}

impl<I: Io> Io for Mapped<'_, I> {
    type Msg<T: Sample> = I::Msg<T>;

    fn recv<T: Sample>(&mut self, input: Input<T>) -> Result<Option<Self::Msg<T>>, NodeError> {
        let at = Input::at(self.map.input(input.index())?);
        self.io.recv(at)
    }

    fn send_with<T: Sample>(&mut self, output: Output<T>, frame: u64, origin_ns: Option<u64>, write: impl FnOnce(&mut T) -> Result<(), NodeError>) -> Result<(), NodeError> {
        let at = Output::at(self.map.output(output.index())?);
        self.io.send_with(at, frame, origin_ns, write)
    }

    fn peek(&mut self, input: AnyInput) -> Result<Option<Header>, NodeError> {
        let at = self.any_input(input)?;
        self.io.peek(at)
    }

    fn discard(&mut self, input: AnyInput) -> Result<(), NodeError> {
        let at = self.any_input(input)?;
        self.io.discard(at)
    }

    fn recv_bytes(&mut self, input: AnyInput, f: &mut dyn FnMut(&Header, &[u8])) -> Result<bool, NodeError> {
        let at = self.any_input(input)?;
        self.io.recv_bytes(at, f)
    }

    fn send_bytes(&mut self, output: AnyOutput, frame: u64, origin_ns: Option<u64>, payload: &[u8]) -> Result<(), NodeError> {
        let at = self.any_output(output)?;
        self.io.send_bytes(at, frame, origin_ns, payload)
    }

    fn gaps(&self, input: AnyInput) -> u64 {
        self.any_input(input).map_or(0, |at| self.io.gaps(at))
    }

    fn received(&self, input: AnyInput) -> u64 {
        self.any_input(input).map_or(0, |at| self.io.received(at))
    }

    fn reject(&mut self, input: AnyInput) {
        if let Ok(at) = self.any_input(input) {
            self.io.reject(at);
        }
    }

    fn rejected(&self, input: AnyInput) -> u64 {
        self.any_input(input).map_or(0, |at| self.io.rejected(at))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::Delivered;
    use crate::local::Local;
    use crate::ports::PortsDecl;
    use rivals_contract::topics::{COMMAND_PASSER, GROUND_TRUTH, PERCEPT_PASSER};
    use rivals_contract::{Command, GroundTruth, Percept};

    /// Publishes `frames` ground-truth samples, each after the command of the previous one.
    struct Source {
        ports: Ports,
        out: Output<GroundTruth>,
        back: Input<Command>,
        frame: u64,
        answers: Vec<u16>,
    }

    impl Node for Source {
        fn name(&self) -> &str {
            "source"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn kind(&self) -> Kind {
            Kind::Source
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            while let Some(c) = io.recv(self.back)? {
                self.answers.push(c.payload().action);
            }
            if self.frame == 4 {
                return Ok(Flow::Finished);
            }
            io.send(self.out, self.frame, None, GroundTruth { trial: self.frame as u32 + 1, ..GroundTruth::default() })?;
            self.frame += 1;
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(format!("source {:?}", self.answers))
        }
    }

    fn source() -> Source {
        let mut ports = Ports::new();
        let out = ports.output(&GROUND_TRUTH);
        let back = ports.barrier(&COMMAND_PASSER);
        Source { ports, out, back, frame: 0, answers: Vec::new() }
    }

    /// Turns each ground-truth sample into a percept of its trial times 3 (a perception).
    struct Perceive {
        ports: Ports,
        inp: Input<GroundTruth>,
        out: Output<Percept>,
        seen: u32,
    }

    impl Node for Perceive {
        fn name(&self) -> &str {
            "perceive"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            while let Some(s) = io.recv(self.inp)? {
                let (frame, trial) = (s.header().frame, s.payload().trial);
                io.send(self.out, frame, None, Percept { trial: trial * 3, ..Percept::default() })?;
                self.seen += 1;
            }
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(format!("perceive {}", self.seen))
        }
    }

    fn perceive() -> Perceive {
        let mut ports = Ports::new();
        let inp = ports.input(&GROUND_TRUTH);
        let out = ports.output(&PERCEPT_PASSER);
        Perceive { ports, inp, out, seen: 0 }
    }

    /// Answers each percept with a command of its trial plus the ground truth's (an agent that
    /// also reads the ground truth: both nodes of a chain read one topic).
    struct Act {
        ports: Ports,
        percepts: Input<Percept>,
        truth: Input<GroundTruth>,
        out: Output<Command>,
        truth_seen: u32,
        answered: u32,
    }

    impl Node for Act {
        fn name(&self) -> &str {
            "act"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            let mut truth = 0;
            while let Some(t) = io.recv(self.truth)? {
                truth = t.payload().trial;
                self.truth_seen += 1;
            }
            while let Some(p) = io.recv(self.percepts)? {
                let frame = p.header().frame;
                io.send(self.out, frame, None, Command { action: (p.payload().trial + truth) as u16, ..Command::default() })?;
                self.answered += 1;
            }
            Ok(if self.answered == 4 { Flow::Finished } else { Flow::Continue })
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(format!("act {} of {}", self.answered, self.truth_seen))
        }
    }

    fn act() -> Act {
        let mut ports = Ports::new();
        let percepts = ports.input(&PERCEPT_PASSER);
        let truth = ports.input(&GROUND_TRUTH);
        let out = ports.output(&COMMAND_PASSER);
        Act { ports, percepts, truth, out, truth_seen: 0, answered: 0 }
    }

    fn topics(decl: &PortsDecl) -> (Vec<(String, Option<Role>)>, Vec<String>) {
        (decl.inputs.iter().map(|p| (p.topic.clone(), p.role)).collect(), decl.outputs.iter().map(|p| p.topic.clone()).collect())
    }

    #[test]
    fn a_chain_declares_both_nodes_ports_and_what_the_first_feeds_the_second_does_not_wake_it() {
        let chain = Chain::new("perceive+act", perceive(), act()).unwrap();
        let (inputs, outputs) = topics(chain.ports().decl());
        let wake = Some(Role::Wake);
        assert_eq!(
            inputs,
            vec![("world/ground_truth".into(), wake), ("percept/passer".into(), Some(Role::Passive)), ("world/ground_truth".into(), wake)],
            "each node keeps its own queue of the topic both read"
        );
        assert_eq!(outputs, vec!["percept/passer".to_string(), "command/passer".to_string()]);
        assert_eq!(chain.name(), "perceive+act");
    }

    #[test]
    fn a_chained_lane_answers_every_frame_as_the_two_nodes_do_apart() {
        let run = |chained: bool| {
            let mut g = Local::new(Settings::default());
            g.add(source()).unwrap();
            if chained {
                g.add(Chain::new("lane", perceive(), act()).unwrap()).unwrap();
            } else {
                g.add(perceive()).unwrap();
                g.add(act()).unwrap();
            }
            g.run().unwrap().to_vec()
        };
        let apart = run(false);
        assert_eq!(apart, vec!["source [4, 8, 12, 16]".to_string(), "perceive 4".into(), "act 4 of 4".into()]);
        let chained = run(true);
        assert_eq!(chained, vec!["source [4, 8, 12, 16]".to_string(), "perceive 4\nact 4 of 4".into()]);
    }

    #[test]
    fn a_source_cannot_share_a_process() {
        let e = Chain::new("bad", source(), act()).err().expect("a source is refused").to_string();
        assert!(e.contains("source is a source"), "{e}");
    }
}
