//! The recorder as a node: every sample of the selected services into one MCAP file
//! (`rivals-recording` conventions): the exact header and payload bytes, receive and publish
//! times, one channel per service, a layout schema per type.
//!
//! A step only copies bytes; the writer thread compresses and writes. Sequence numbers are
//! checked per service: a gap is written into the file and reported at the end. Started by a
//! lockstep launch file it acknowledges on `log/ack` the newest frame every per-frame service
//! delivered (before any delivered one: the newest frame a drain request named), and
//! the source paces itself on that, so nothing is lost. Attached to a running
//! run it records best effort and reports every gap.
//!
//! In a run with recovery states the recorder is stateful too: once every recorded service has
//! delivered the frames of trials `1..=k` at a boundary `k`, it marks the boundary in the file
//! and flushes it ([`Writer::boundary`]), then saves its boundary state. A run rewound to `k`
//! records into a new segment, and the segments read as one recording with nothing lost or
//! repeated ([`rivals_recording::Recording::open`]), even when the recorder itself was killed.

use std::collections::BTreeMap;
use std::path::PathBuf;

use rivals_contract::{Ack, DrainRequest, Sample as _, TopicInfo, TrialEvent, monotonic_ns, topics};
use rivals_node::{AnyInput, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Role, Settings};
pub use rivals_recording::Compression;
use rivals_recording::{Stamp, Writer};
use serde::{Deserialize, Serialize};

use crate::boundary::Boundaries;

/// Frames a recorder's boundary state.
const STATE_MAGIC: &[u8; 8] = b"RIVALSLG";
const STATE_VERSION: u32 = 1;

/// What the recorder keeps at a trial boundary: which boundary its file marks durable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct LoggerState {
    /// The boundary: trials `1..=trial` are in the file.
    trial: u32,
    /// The first frame after it.
    frame: u64,
}

/// How a recorder is built.
#[derive(Debug, Clone, Default)]
pub struct LoggerOptions {
    /// Output file (default: `<run dir>/recording.mcap`).
    pub out: Option<PathBuf>,
    /// Services to record (default: every run service).
    pub topics: Vec<String>,
    /// How the chunks are compressed (default: uncompressed, the least CPU).
    pub compression: Compression,
    /// Attached to a run that did not plan for a recorder: no flow control.
    pub attach: bool,
    /// Receive, check and acknowledge every sample as a recording would, but write none (the
    /// file holds the channels and the summary only): what taking the samples off their queues
    /// costs a run, beside what a recording costs.
    pub discard: bool,
}

/// The services a recorder records by default: every one of the contract but flow control.
pub fn run_topics() -> Vec<&'static TopicInfo> {
    topics::ALL_TOPICS.iter().filter(|t| !topics::FLOW_CONTROL.contains(&t.name)).collect()
}

/// The services `names` selects (all run services when empty); an unknown name is an error.
pub fn select(names: &[String]) -> Result<Vec<&'static TopicInfo>, NodeError> {
    if names.is_empty() {
        return Ok(run_topics());
    }
    names
        .iter()
        .map(|n| topics::find(n).ok_or_else(|| NodeError::logic(format!("--topics: unknown service {n:?} (known: {})", run_topics().iter().map(|t| t.name).collect::<Vec<_>>().join(", ")))))
        .collect()
}

/// One recorded service.
struct Tap {
    input: AnyInput,
    info: &'static TopicInfo,
    channel: u16,
    last_seq: Option<u64>,
    last_frame: Option<u64>,
    missing: u64,
}

/// The recorder node.
pub struct LoggerNode {
    ports: Ports,
    options: LoggerOptions,
    selected: Vec<&'static TopicInfo>,
    taps: Vec<Tap>,
    events: Option<Input<TrialEvent>>,
    /// The sources' drain requests (a recorder the run planned for).
    drains: Option<Input<DrainRequest>>,
    acks: Option<Output<Ack>>,
    writer: Option<Writer>,
    out: PathBuf,
    run_id: String,
    total: u64,
    acked: Option<u64>,
    /// The newest frame a drain request named: everything its source published up to it was
    /// queued before the request, so one drain later it is recorded.
    requested: Option<u64>,
    run_ended: bool,
    /// A recorder the launcher planned for (the run has flow control) records until it is
    /// stopped, which the launcher does once every other process has ended: what they publish
    /// after the run's end (the last frame's commands, a motor driver's zeroing) is recorded.
    /// Any other recorder ends with the run's end event.
    until_stopped: bool,
    boundaries: Option<Boundaries>,
    /// Boundaries seen on the trial events (trial, first frame after it), not yet durable.
    pending: Vec<LoggerState>,
}

/// The topics whose arrival wakes the recorder; every wake drains every queue, and fewer
/// wakes leave the cores to the pipeline. The trial events always wake it. A recorder the run
/// planned for is otherwise woken by the sources' drain requests (`log/drain`, once per batch
/// of frames; its other inputs are passive, with queues deep enough for the batch); one
/// attached to a running run by the last samples of a frame (commands, else percepts, else
/// whatever is recorded).
fn wakes(selected: &[&TopicInfo], name: &str, attach: bool) -> bool {
    if name == topics::TRIAL_EVENTS.name {
        return true;
    }
    if !attach {
        return false;
    }
    let first = ["command/", "percept/", "world/ground_truth", "camera/"].into_iter().find(|p| selected.iter().any(|t| t.name.starts_with(p)));
    first.is_none_or(|p| name.starts_with(p))
}

impl LoggerNode {
    /// A recorder of `options.topics`.
    pub fn new(options: LoggerOptions) -> Result<LoggerNode, NodeError> {
        let selected = select(&options.topics)?;
        let every_service = options.topics.is_empty();
        let mut ports = Ports::new();
        // Declared first, so it is open before the first sample a source could ask about.
        let drains = if options.attach {
            None
        } else {
            let d = ports.input(&topics::LOG_DRAIN);
            // A run without a source (a recorder next to a replay of another kind) has no requests.
            ports.optional(d.any());
            Some(d)
        };
        let mut taps = Vec::new();
        for info in &selected {
            let role = if wakes(&selected, info.name, options.attach) { Role::Wake } else { Role::Passive };
            let input = ports.input_named(info.name, role)?;
            if every_service {
                ports.optional(input);
            }
            taps.push(Tap { input, info, channel: 0, last_seq: None, last_frame: None, missing: 0 });
        }
        // The run's end is announced on the trial events: watch them even if they are not recorded.
        let events = if selected.iter().any(|t| t.name == topics::TRIAL_EVENTS.name) { None } else { Some(ports.input(&topics::TRIAL_EVENTS)) };
        let acks = if options.attach { None } else { Some(ports.output(&topics::LOG_ACK)) };
        Ok(LoggerNode {
            ports,
            options,
            selected,
            taps,
            events,
            drains,
            acks,
            writer: None,
            out: PathBuf::new(),
            run_id: String::new(),
            total: 0,
            acked: None,
            requested: None,
            run_ended: false,
            until_stopped: false,
            boundaries: None,
            pending: Vec::new(),
        })
    }

    fn drain<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        // A request only says "drain now": this is the drain.
        if let Some(drains) = self.drains {
            while let Some(r) = io.recv(drains)? {
                let frame = rivals_node::Delivered::payload(&r).frame;
                self.requested = self.requested.max(Some(frame));
            }
        }
        let writer = self.writer.as_mut().ok_or_else(|| NodeError::logic("the recorder was not started"))?;
        let mut failure = None;
        let boundaries = self.boundaries.as_ref();
        let pending = &mut self.pending;
        let planned = !self.options.attach;
        let discard = self.options.discard;
        for tap in &mut self.taps {
            let is_events = tap.info.name == topics::TRIAL_EVENTS.name;
            loop {
                let mut ended = false;
                let got = io.recv_bytes(tap.input, &mut |h, payload| {
                    let recv_ns = monotonic_ns();
                    if is_events && payload.len() == core::mem::size_of::<TrialEvent>() {
                        let e = bytemuck::pod_read_unaligned::<TrialEvent>(payload);
                        ended = e.ends_run();
                        if let Some(b) = boundary_of(&e, h.frame, boundaries) {
                            pending.push(b);
                        }
                    }
                    if let Some((first, count)) = missing_before(tap.last_seq, h.seq, planned) {
                        tap.missing += count;
                        if let Err(e) = writer.gap(recv_ns, tap.info.name, first, count) {
                            failure.get_or_insert(e);
                        }
                    }
                    tap.last_seq = Some(h.seq);
                    tap.last_frame = Some(h.frame);
                    let stamp = Stamp { channel: tap.channel, recv_ns, publish_ns: h.publish_ns, seq: h.seq };
                    if !discard && let Err(e) = writer.write(stamp, bytemuck::bytes_of(h), payload) {
                        failure.get_or_insert(e);
                    }
                })?;
                if !got {
                    break;
                }
                self.total += 1;
                self.run_ended |= ended;
            }
        }
        if let Some(events) = self.events {
            while let Some(e) = io.recv(events)? {
                let (h, e) = (rivals_node::Delivered::header(&e), rivals_node::Delivered::payload(&e));
                self.run_ended |= e.ends_run();
                if let Some(b) = boundary_of(e, h.frame, self.boundaries.as_ref()) {
                    self.pending.push(b);
                }
            }
        }
        failure.map_or(Ok(()), |e| Err(NodeError::logic(e)))
    }

    /// The newest frame every per-frame service has delivered (events are stamped with the next
    /// frame, and on-demand samples such as an e-stop come once, so neither counts).
    fn newest_frame(&self) -> Option<u64> {
        self.taps.iter().filter(|t| t.info.name != topics::TRIAL_EVENTS.name && !t.info.qos.on_demand).filter_map(|t| t.last_frame).min()
    }

    /// The frame to acknowledge: the newest every per-frame service delivered; before any
    /// delivered one, the newest a drain request named, since all its source sent before the
    /// request is drained with it. That covers a recorder of no per-frame service (the trial
    /// events alone) and one restarted in a run without recovery states, which subscribed while
    /// its source was waiting for it: nothing reaches it until it acknowledges, and what went
    /// before it subscribed is lost (and reported as such).
    fn acknowledgeable(&self) -> Option<u64> {
        self.newest_frame().or(self.requested)
    }

    /// Marks and saves every pending boundary whose trials every recorded service has delivered:
    /// each per-frame service's newest frame is at least the boundary's last frame.
    fn settle_boundaries(&mut self, newest: Option<u64>) -> Result<(), NodeError> {
        let per_frame = self.taps.iter().any(|t| t.info.name != topics::TRIAL_EVENTS.name);
        while let Some(&b) = self.pending.first() {
            let delivered = !per_frame || newest.is_some_and(|n| n + 1 >= b.frame);
            if !delivered {
                break;
            }
            self.pending.remove(0);
            self.save_boundary(b)?;
        }
        Ok(())
    }

    fn save_boundary(&mut self, b: LoggerState) -> Result<(), NodeError> {
        let writer = self.writer.as_mut().ok_or_else(|| NodeError::logic("the recorder was not started"))?;
        writer.boundary(b.trial, b.frame).map_err(NodeError::logic)?;
        match self.boundaries.as_mut() {
            Some(bs) => bs.save(b.trial, &b),
            None => Ok(()),
        }
    }
}

/// The samples missing before one with sequence number `seq` (first missing, count), given the
/// last one recorded of its service. A recorder the run planned for subscribes before any
/// publisher sends (publishers wait for their subscribers), so its first sample of a service
/// must be that publisher's first (0): a later one means the start was lost. One attached to a
/// running run starts wherever the publishers are.
fn missing_before(last_seq: Option<u64>, seq: u64, planned: bool) -> Option<(u64, u64)> {
    let expected = match last_seq {
        Some(last) => last + 1,
        None if planned => 0,
        None => return None,
    };
    (seq > expected).then(|| (expected, seq - expected))
}

/// The boundary an event announces: the end of a trial the recorder saves at (the event is
/// stamped with the first frame after it).
fn boundary_of(e: &TrialEvent, frame: u64, boundaries: Option<&Boundaries>) -> Option<LoggerState> {
    let is_end = e.kind().is_ok_and(|k| k == rivals_contract::TrialEventKind::End);
    (is_end && boundaries.is_some_and(|b| b.due(e.trial))).then_some(LoggerState { trial: e.trial, frame })
}

impl Node for LoggerNode {
    fn name(&self) -> &str {
        "logger"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    /// A recorder the run planned for is woken by the sources' drain requests, a batch of
    /// frames before they would wait for it: it blocks between drains. One attached to a
    /// running run is woken by every frame and polls as the pipeline does.
    fn blocks_at_once(&self) -> bool {
        !self.options.attach
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        self.out = match (&self.options.out, &settings.run_dir) {
            (Some(p), _) => p.clone(),
            (None, Some(d)) => d.join("recording.mcap"),
            (None, None) => PathBuf::from("recording.mcap"),
        };
        // A run restarted from a trial boundary records into a new segment next to the first:
        // what the first holds stays as it was. A recorder restarted alone (a run without
        // recovery states) records into a file of its own too, from where the run is: the
        // samples between the two are missing from both, and the second reports them lost.
        let stem = self.out.file_stem().map_or("recording".into(), |s| s.to_string_lossy().to_string());
        if let Some(k) = settings.resume {
            self.out = self.out.with_file_name(format!("{stem}.after-trial-{k:06}.mcap"));
        } else if settings.restarts > 0 {
            self.out = self.out.with_file_name(format!("{stem}.restart-{}.mcap", settings.restarts));
        }
        let (writer, channels) = Writer::create(&self.out, &self.selected, self.options.compression).map_err(NodeError::logic)?;
        for (tap, ch) in self.taps.iter_mut().zip(channels) {
            tap.channel = ch;
        }
        self.writer = Some(writer);
        self.run_id = settings.run_id.clone();
        self.until_stopped = !self.options.attach && settings.flow_control.is_some();
        // A recorder the run planned for (not one attached to a running run) keeps boundaries.
        if !self.options.attach {
            self.boundaries = Boundaries::of(settings, self.name(), STATE_MAGIC, STATE_VERSION);
        }
        if let Some(b) = self.boundaries.as_ref() {
            match settings.resume {
                // The earlier segment marks this boundary; the state only has to be readable.
                Some(k) => {
                    b.load::<LoggerState>(k)?;
                }
                None => self.save_boundary(LoggerState { trial: 0, frame: 0 })?,
            }
        }
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        self.drain(io)?;
        if let Some(acks) = self.acks {
            let newest = self.acknowledgeable();
            if let Some(frame) = newest.filter(|f| self.acked != Some(*f)) {
                io.send(acks, frame, None, Ack { frame, samples: self.total })?;
                self.acked = Some(frame);
            }
        }
        if !self.pending.is_empty() {
            self.settle_boundaries(self.newest_frame())?;
        }
        Ok(if self.run_ended && !self.until_stopped { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        // Whatever is still queued was published before the end: take it too.
        self.drain(io)?;
        self.settle_boundaries(self.newest_frame())?;
        let mut summary = BTreeMap::new();
        summary.insert("run_id".to_string(), self.run_id.clone());
        summary.insert("ended".to_string(), if self.run_ended { "run end" } else { "stopped" }.to_string());
        summary.insert("flow_control".to_string(), self.acks.is_some().to_string());
        summary.insert("discarded".to_string(), self.options.discard.to_string());
        let mut missing = 0;
        for t in &self.taps {
            summary.insert(format!("received.{}", t.info.name), io.received(t.input).to_string());
            summary.insert(format!("missing.{}", t.info.name), t.missing.to_string());
            missing += t.missing;
        }
        let writer = self.writer.take().ok_or_else(|| NodeError::logic("the recorder was not started"))?;
        let stats = writer.finish(summary).map_err(NodeError::logic)?;
        if let Some(b) = &self.boundaries {
            eprintln!("recovery: {}", b.report());
        }
        if self.options.discard {
            return Ok(format!("logger: {} samples received and discarded (--discard: {} holds none), {missing} lost", self.total, self.out.display()));
        }
        Ok(format!(
            "logger: {} samples ({:.1} MB before compression, {:.1} MB stored after delta coding{}) in {}, {missing} lost{}",
            self.total,
            stats.bytes as f64 / 1e6,
            stats.stored as f64 / 1e6,
            if stats.frames > 0 { format!("; {} of {} camera frames read only where they changed", stats.frames_from_changes, stats.frames) } else { String::new() },
            self.out.display(),
            if missing > 0 { " (gaps are recorded in the file)" } else { "" }
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::missing_before;

    #[test]
    fn a_gap_in_the_sequence_is_missing_samples() {
        assert_eq!(missing_before(Some(4), 5, true), None);
        assert_eq!(missing_before(Some(4), 8, true), Some((5, 3)));
        assert_eq!(missing_before(Some(4), 8, false), Some((5, 3)));
        // A restarted publisher counts from 0 again: nothing is missing.
        assert_eq!(missing_before(Some(4), 0, true), None);
    }

    #[test]
    fn a_planned_recorder_misses_nothing_only_if_it_sees_the_first_sample() {
        assert_eq!(missing_before(None, 0, true), None);
        assert_eq!(missing_before(None, 1, true), Some((0, 1)));
        // Attached to a running run: the first sample seen is where the recording starts.
        assert_eq!(missing_before(None, 1000, false), None);
    }

    #[test]
    fn a_planned_recorder_blocks_between_drains_and_an_attached_one_polls() {
        use rivals_node::Node as _;
        let planned = super::LoggerNode::new(super::LoggerOptions::default()).unwrap();
        assert!(planned.blocks_at_once());
        let attached = super::LoggerNode::new(super::LoggerOptions { attach: true, ..Default::default() }).unwrap();
        assert!(!attached.blocks_at_once());
    }
}
