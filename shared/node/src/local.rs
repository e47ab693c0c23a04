//! The in-process runtime: nodes wired over memory queues in one thread, stepped in a fixed
//! order. The same node types as the multi-process run, so a lockstep run here gives the same
//! results byte for byte; it is the benchmarks' floor and the way to test a node without a bus.
//!
//! Pacing follows the multi-process lockstep exactly: the source publishes a frame, every
//! reactive node steps while its waking inputs hold samples (in the order the nodes were
//! added), and the source steps again once every barrier input delivered the frame.

use std::any::Any;
use std::cell::{Cell, RefCell};
use std::collections::{HashMap, VecDeque};
use std::rc::Rc;
use std::time::{Duration, Instant};

use rivals_contract::{Header, LAYOUT_VERSION, Sample, Topic, monotonic_ns};

use crate::io::{Delivered, RawInput, RawOutput, Transport, Wired};
use crate::ports::Role;
use crate::{Ended, Flow, Kind, Node, NodeError, Settings};

/// A sample delivered over memory: shared with the other subscribers, never copied.
pub struct MemSample<T> {
    header: Header,
    payload: Rc<T>,
}

impl<T> Delivered<T> for MemSample<T> {
    fn header(&self) -> &Header {
        &self.header
    }
    fn payload(&self) -> &T {
        &self.payload
    }
}

struct Queue<T> {
    items: VecDeque<(Header, Rc<T>)>,
    capacity: usize,
}

struct MemTopic<T> {
    subscribers: Vec<Rc<RefCell<Queue<T>>>>,
}

/// The memory "bus" of one process: topics by name, each with per-subscriber queues.
#[derive(Default)]
pub struct MemTransport {
    topics: RefCell<HashMap<&'static str, Rc<dyn Any>>>,
}

impl MemTransport {
    fn topic<T: Sample>(&self, topic: &Topic<T>) -> Result<Rc<RefCell<MemTopic<T>>>, NodeError> {
        let mut topics = self.topics.borrow_mut();
        let entry = topics.entry(topic.name).or_insert_with(|| Rc::new(RefCell::new(MemTopic::<T> { subscribers: Vec::new() })));
        Rc::clone(entry).downcast::<RefCell<MemTopic<T>>>().map_err(|_| NodeError::port(topic.name, format!("opened with another type than {}", T::TYPE_NAME)))
    }
}

/// Receive end over memory.
pub struct MemInput<T> {
    queue: Rc<RefCell<Queue<T>>>,
    last_seq: Cell<Option<u64>>,
    gaps: Cell<u64>,
    received: Cell<u64>,
}

impl<T: Sample> RawInput<T> for MemInput<T> {
    type Msg = MemSample<T>;
    fn receive(&self) -> Result<Option<MemSample<T>>, NodeError> {
        let Some((header, payload)) = self.queue.borrow_mut().items.pop_front() else { return Ok(None) };
        if let Some(last) = self.last_seq.get()
            && header.seq > last + 1
        {
            self.gaps.set(self.gaps.get() + header.seq - last - 1);
        }
        self.last_seq.set(Some(header.seq));
        self.received.set(self.received.get() + 1);
        Ok(Some(MemSample { header, payload }))
    }
    fn has_data(&self) -> bool {
        !self.queue.borrow().items.is_empty()
    }
    fn gaps(&self) -> u64 {
        self.gaps.get()
    }
    fn received(&self) -> u64 {
        self.received.get()
    }
}

/// Send end over memory. Slots are recycled once every subscriber dropped them, so a camera
/// frame is allocated a few times per run, not once per frame.
pub struct MemOutput<T> {
    topic: Rc<RefCell<MemTopic<T>>>,
    pool: RefCell<Vec<Rc<T>>>,
    seq: Cell<u64>,
}

impl<T: Sample> MemOutput<T> {
    fn slot(&self) -> Rc<T> {
        let mut pool = self.pool.borrow_mut();
        if let Some(i) = pool.iter().position(|s| Rc::strong_count(s) == 1) {
            return pool.swap_remove(i);
        }
        let fresh: Rc<core::mem::MaybeUninit<T>> = Rc::new_zeroed();
        // SAFETY: `T: Pod`, so the all-zero bit pattern is a valid `T`.
        unsafe { fresh.assume_init() }
    }
}

impl<T: Sample> RawOutput<T> for MemOutput<T> {
    fn send_with(&self, frame: u64, origin_ns: Option<u64>, write: &mut dyn FnMut(&mut T) -> Result<(), NodeError>) -> Result<Header, NodeError> {
        let mut slot = self.slot();
        write(Rc::get_mut(&mut slot).expect("a recycled slot has no other owner"))?;
        let now = monotonic_ns();
        let header = Header { frame, seq: self.seq.get(), publish_ns: now, origin_ns: origin_ns.unwrap_or(now), layout_version: LAYOUT_VERSION, reserved: 0 };
        self.seq.set(self.seq.get() + 1);
        for q in &self.topic.borrow().subscribers {
            let mut q = q.borrow_mut();
            if q.items.len() >= q.capacity {
                q.items.pop_front(); // safe overflow, as the shared-memory queues
            }
            q.items.push_back((header, Rc::clone(&slot)));
        }
        self.pool.borrow_mut().push(slot);
        Ok(header)
    }
    fn subscribers(&self) -> usize {
        self.topic.borrow().subscribers.len()
    }
}

impl Transport for MemTransport {
    type In<T: Sample> = MemInput<T>;
    type Out<T: Sample> = MemOutput<T>;

    fn open_input<T: Sample>(&self, topic: &Topic<T>, _role: Role) -> Result<MemInput<T>, NodeError> {
        let queue = Rc::new(RefCell::new(Queue { items: VecDeque::new(), capacity: topic.qos.subscriber_buffer.max(1) }));
        self.topic(topic)?.borrow_mut().subscribers.push(Rc::clone(&queue));
        Ok(MemInput { queue, last_seq: Cell::new(None), gaps: Cell::new(0), received: Cell::new(0) })
    }

    fn open_output<T: Sample>(&self, topic: &Topic<T>) -> Result<MemOutput<T>, NodeError> {
        Ok(MemOutput { topic: self.topic(topic)?, pool: RefCell::new(Vec::new()), seq: Cell::new(0) })
    }
}

/// The object-safe face of a node for the in-process runtime.
trait LocalNode {
    fn kind(&self) -> Kind;
    fn barrier_frame(&self, published: u64) -> Option<u64>;
    fn name(&self) -> &str;
    fn start(&mut self, settings: &Settings) -> Result<(), NodeError>;
    fn step(&mut self, io: &mut Wired<MemTransport>) -> Result<Flow, NodeError>;
    fn stop(&mut self, io: &mut Wired<MemTransport>, ended: Ended) -> Result<String, NodeError>;
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<N: Node + 'static> LocalNode for N {
    fn kind(&self) -> Kind {
        Node::kind(self)
    }
    fn barrier_frame(&self, published: u64) -> Option<u64> {
        Node::barrier_frame(self, published)
    }
    fn name(&self) -> &str {
        Node::name(self)
    }
    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        Node::start(self, settings)
    }
    fn step(&mut self, io: &mut Wired<MemTransport>) -> Result<Flow, NodeError> {
        Node::step(self, io)
    }
    fn stop(&mut self, io: &mut Wired<MemTransport>, ended: Ended) -> Result<String, NodeError> {
        Node::stop(self, io, ended)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

struct Slot {
    node: Box<dyn LocalNode>,
    io: Wired<MemTransport>,
    finished: bool,
    time: StepTime,
}

/// Where one node of a [`Local`] graph spent its time: the steps it took and their total
/// duration (the compute alone: in one thread there are no waits and no wake-ups).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTime {
    /// Steps taken.
    pub steps: u64,
    /// Time inside those steps.
    pub total: Duration,
}

impl StepTime {
    /// Mean time per step (zero before the first).
    pub fn per_step(&self) -> Duration {
        if self.steps == 0 { Duration::ZERO } else { self.total.div_f64(self.steps as f64) }
    }

    fn timed<R>(&mut self, step: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let out = step();
        self.total += start.elapsed();
        self.steps += 1;
        out
    }
}

/// Several nodes wired over memory in one process. Add the nodes, then [`Local::run`].
pub struct Local {
    transport: MemTransport,
    slots: Vec<Slot>,
    settings: Settings,
    started: bool,
    summaries: Vec<String>,
}

impl Local {
    /// An empty graph; `settings` is what every node's `start` gets.
    pub fn new(settings: Settings) -> Local {
        Local { transport: MemTransport::default(), slots: Vec::new(), settings, started: false, summaries: Vec::new() }
    }

    /// Adds a node: its ports are opened now, so add every node before running. Returns its
    /// index (for [`Local::node`]).
    pub fn add<N: Node + 'static>(&mut self, node: N) -> Result<usize, NodeError> {
        let io = Wired::open(&self.transport, node.ports())?;
        self.slots.push(Slot { node: Box::new(node), io, finished: false, time: StepTime::default() });
        Ok(self.slots.len() - 1)
    }

    /// The node at `index`, if it is an `N`.
    pub fn node<N: Node + 'static>(&self, index: usize) -> Option<&N> {
        self.slots.get(index)?.node.as_any().downcast_ref()
    }

    /// The node at `index`, writable.
    pub fn node_mut<N: Node + 'static>(&mut self, index: usize) -> Option<&mut N> {
        self.slots.get_mut(index)?.node.as_any_mut().downcast_mut()
    }

    /// The summary lines of the last [`Local::run`], one per node.
    pub fn summaries(&self) -> &[String] {
        &self.summaries
    }

    fn source(&self) -> Result<usize, NodeError> {
        let sources: Vec<usize> = (0..self.slots.len()).filter(|&i| self.slots[i].node.kind() == Kind::Source).collect();
        match sources.as_slice() {
            [one] => Ok(*one),
            _ => Err(NodeError::logic(format!("an in-process graph needs exactly one source node, this one has {}", sources.len()))),
        }
    }

    /// True once every barrier input of the source delivered `frame` (older samples are dropped).
    fn barrier_met(io: &mut Wired<MemTransport>, frame: u64) -> Result<Result<(), String>, NodeError> {
        for port in io.inputs_mut().iter_mut().filter(|p| p.role() == Role::Barrier) {
            loop {
                match port.peek()? {
                    Some(h) if h.frame < frame => port.discard(),
                    Some(_) => break,
                    None => return Ok(Err(port.topic().to_string())),
                }
            }
        }
        Ok(Ok(()))
    }

    /// Steps every reactive node while its waking inputs hold samples. True if any stepped.
    fn drain_reactive(&mut self, source: usize) -> Result<bool, NodeError> {
        let mut any = false;
        loop {
            let mut progressed = false;
            for (i, slot) in self.slots.iter_mut().enumerate() {
                if i == source || slot.finished || !slot.io.any_ready(Role::Wake) {
                    continue;
                }
                progressed = true;
                if slot.time.timed(|| slot.node.step(&mut slot.io))? == Flow::Finished {
                    slot.finished = true;
                }
            }
            if !progressed {
                return Ok(any);
            }
            any = true;
        }
    }

    /// Runs the graph until the source finishes and every node has taken what it was sent, or at
    /// most `max_steps` source steps (then it can be resumed with another call). Returns true
    /// once the source finished.
    pub fn run_steps(&mut self, max_steps: u64) -> Result<bool, NodeError> {
        let source = self.source()?;
        if !self.started {
            for slot in &mut self.slots {
                slot.node.start(&self.settings)?;
            }
            self.started = true;
        }
        let mut steps = 0;
        while !self.slots[source].finished && steps < max_steps {
            let slot = &self.slots[source];
            if let Some(frame) = slot.io.last_sent().and_then(|published| slot.node.barrier_frame(published))
                && let Err(topic) = Self::barrier_met(&mut self.slots[source].io, frame)?
            {
                return Err(NodeError::Stalled(format!("no sample of frame {frame} on {topic} (the graph has nothing left to run)")));
            }
            let slot = &mut self.slots[source];
            if slot.time.timed(|| slot.node.step(&mut slot.io))? == Flow::Finished {
                slot.finished = true;
            }
            steps += 1;
            self.drain_reactive(source)?;
        }
        Ok(self.slots[source].finished)
    }

    /// Runs the graph to the end and stops every node; returns their summary lines.
    pub fn run(&mut self) -> Result<&[String], NodeError> {
        while !self.run_steps(u64::MAX)? {}
        self.finish()
    }

    /// Stops every node (in reverse order) and collects their summaries.
    pub fn finish(&mut self) -> Result<&[String], NodeError> {
        let mut summaries = Vec::new();
        for slot in self.slots.iter_mut().rev() {
            let ended = if slot.finished { Ended::Finished } else { Ended::Stopped };
            summaries.push(slot.node.stop(&mut slot.io, ended)?);
        }
        summaries.reverse();
        self.summaries = summaries;
        Ok(&self.summaries)
    }

    /// Each node's name and step time so far, in the order the nodes were added.
    pub fn step_times(&self) -> Vec<(String, StepTime)> {
        self.slots.iter().map(|s| (s.node.name().to_string(), s.time)).collect()
    }

    /// Names of the nodes, in order.
    pub fn names(&self) -> Vec<String> {
        self.slots.iter().map(|s| s.node.name().to_string()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::Io;
    use crate::ports::{Input, Output, Ports};
    use rivals_contract::topics::{COMMAND_PASSER, GROUND_TRUTH};
    use rivals_contract::{Command, GroundTruth};

    /// Publishes `frames` ground-truth samples, each after the echo of the previous one.
    struct Counter {
        ports: Ports,
        out: Output<GroundTruth>,
        back: Input<Command>,
        frame: u64,
        frames: u64,
        echoed: Vec<u64>,
    }

    impl Node for Counter {
        fn name(&self) -> &str {
            "counter"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn kind(&self) -> Kind {
            Kind::Source
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            if let Some(c) = io.recv(self.back)? {
                self.echoed.push(c.payload().action as u64);
            }
            if self.frame == self.frames {
                return Ok(Flow::Finished);
            }
            io.send(self.out, self.frame, None, GroundTruth { trial: self.frame as u32, ..GroundTruth::default() })?;
            self.frame += 1;
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(format!("counter {:?}", self.echoed))
        }
    }

    /// Answers each ground-truth sample with a command carrying its trial number.
    struct Echo {
        ports: Ports,
        inp: Input<GroundTruth>,
        out: Output<Command>,
        answer: bool,
    }

    impl Node for Echo {
        fn name(&self) -> &str {
            "echo"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            while let Some(s) = io.recv(self.inp)? {
                if self.answer {
                    let (frame, trial) = (s.header().frame, s.payload().trial);
                    io.send(self.out, frame, None, Command { action: trial as u16 * 10, ..Command::default() })?;
                }
            }
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok("echo".into())
        }
    }

    fn graph(answer: bool) -> Local {
        let mut cp = Ports::new();
        let out = cp.output(&GROUND_TRUTH);
        let back = cp.barrier(&COMMAND_PASSER);
        let mut ep = Ports::new();
        let inp = ep.input(&GROUND_TRUTH);
        let eout = ep.output(&COMMAND_PASSER);
        let mut g = Local::new(Settings::default());
        g.add(Counter { ports: cp, out, back, frame: 0, frames: 3, echoed: vec![] }).unwrap();
        g.add(Echo { ports: ep, inp, out: eout, answer }).unwrap();
        g
    }

    #[test]
    fn a_source_and_a_consumer_run_in_lockstep() {
        let mut g = graph(true);
        let lines = g.run().unwrap().to_vec();
        assert_eq!(lines, vec!["counter [0, 10, 20]".to_string(), "echo".to_string()]);
        // The source stepped once per frame and once more to finish; the echo once per sample.
        let times = g.step_times();
        let steps: Vec<(&str, u64)> = times.iter().map(|(n, t)| (n.as_str(), t.steps)).collect();
        assert_eq!(steps, vec![("counter", 4), ("echo", 3)]);
        assert!(times.iter().all(|(_, t)| t.per_step() <= t.total));
    }

    #[test]
    fn a_missing_barrier_sample_is_a_stall_naming_the_topic() {
        let mut g = graph(false);
        let e = g.run().unwrap_err().to_string();
        assert!(e.contains("stalled") && e.contains("command/passer") && e.contains("frame 0"), "{e}");
    }
}
