//! Replay as a source node: recorded samples published into a run, so perception or a learner
//! can be re-run on recorded data. Messages go out in their original publish order, with their
//! recorded frame numbers and payload bytes, one frame per step: in lockstep the runtime waits
//! after each frame until every `--pace-on` service (barrier inputs) delivered it; `speed`
//! follows the recorded clock instead.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use rivals_contract::{Header, topics};
use rivals_node::{AnyOutput, Ended, Flow, Io, Kind, Node, NodeError, Ports, Role};
use rivals_recording::Recording;

/// How a replay is built.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// The recording.
    pub file: PathBuf,
    /// Services to replay (default: every sample service in the file).
    pub topics: Vec<String>,
    /// Services whose delivery of frame k releases frame k+1.
    pub pace_on: Vec<String>,
    /// Follow the recorded clock, this many times faster.
    pub speed: Option<f64>,
}

/// One recorded message to publish.
struct Item {
    output: AnyOutput,
    frame: u64,
    publish_ns: u64,
    payload: Vec<u8>,
}

/// The replay node.
pub struct ReplayNode {
    ports: Ports,
    items: Vec<Item>,
    next: usize,
    speed: Option<f64>,
    services: usize,
    started: Option<Instant>,
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

impl ReplayNode {
    /// Reads the recording: the selected services and their messages in publish order.
    pub fn new(options: ReplayOptions) -> Result<ReplayNode, NodeError> {
        if let Some(s) = options.speed.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(NodeError::logic(format!("--speed {s}: must be a positive number")));
        }
        let file = &options.file;
        let mut rec = Recording::open(file).map_err(NodeError::logic)?;
        let mut ports = Ports::new();
        let mut outputs: HashMap<String, AnyOutput> = HashMap::new();
        let mut items = Vec::new();
        let mut failure = None;
        let wanted = |t: &str| if options.topics.is_empty() { topics::find(t).is_some() && !topics::FLOW_CONTROL.contains(&t) } else { options.topics.iter().any(|w| w == t) };
        rec.scan(|m| {
            let header = core::mem::size_of::<Header>();
            if !wanted(&m.channel.topic) || m.data.len() < header {
                return;
            }
            if topics::find(&m.channel.topic).map(|t| t.type_name) != Some(m.channel.type_name.as_str()) {
                return;
            }
            let output = match outputs.get(&m.channel.topic) {
                Some(o) => *o,
                None => match ports.output_named(&m.channel.topic) {
                    Ok(o) => *outputs.entry(m.channel.topic.clone()).or_insert(o),
                    Err(e) => {
                        failure.get_or_insert(e);
                        return;
                    }
                },
            };
            items.push(Item { output, frame: le_u64(m.data, 0), publish_ns: le_u64(m.data, 16), payload: m.data[header..].to_vec() });
        });
        if let Some(e) = failure {
            return Err(e);
        }
        if let Some(d) = &rec.damage {
            tracing::warn!("replay: {}: reading stopped early ({d}); replaying what was read", file.display());
        }
        for t in &options.topics {
            if !outputs.contains_key(t) {
                return Err(NodeError::logic(format!("{}: no messages on {t:?} to replay", file.display())));
            }
        }
        for p in &options.pace_on {
            ports.input_named(p, Role::Barrier).map_err(|e| NodeError::logic(format!("--pace-on: {e}")))?;
        }
        items.sort_by_key(|m| m.publish_ns);
        Ok(ReplayNode { ports, items, next: 0, speed: options.speed, services: outputs.len(), started: None })
    }
}

impl Node for ReplayNode {
    fn name(&self) -> &str {
        "replay"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn kind(&self) -> Kind {
        Kind::Source
    }

    /// Publishes the messages of the next frame: up to the first message of a newer frame.
    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        let started = *self.started.get_or_insert_with(Instant::now);
        let Some(first) = self.items.get(self.next) else { return Ok(Flow::Finished) };
        let (frame, t0) = (first.frame, self.items[0].publish_ns);
        while let Some(m) = self.items.get(self.next).filter(|m| m.frame == frame) {
            if let Some(speed) = self.speed {
                let due = Duration::from_nanos(((m.publish_ns - t0) as f64 / speed) as u64);
                let now = started.elapsed();
                if due > now {
                    // Following the recorded clock is the point of --speed: this wait is the pacing.
                    std::thread::sleep(due - now);
                }
            }
            io.send_bytes(m.output, m.frame, None, &m.payload)?;
            self.next += 1;
        }
        Ok(if self.next == self.items.len() { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, _io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        let secs = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        Ok(format!("replay: {} samples of {} services in {secs:.2} s", self.next, self.services))
    }
}
