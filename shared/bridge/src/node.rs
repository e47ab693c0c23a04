//! [`BridgeNode`]: the node that moves samples between the local bus and the [`Link`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rivals_contract::{TopicInfo, topics};
use rivals_node::{AnyInput, AnyOutput, Ended, Flow, Io, Node, NodeError, Ports, Role, Settings, Waker};

use crate::link::{Endpoints, Event, Link};
use crate::wire;

/// Local samples a lockstep bridge holds while its remote connects (realtime keeps only the
/// newest of each service, dropping and counting the rest).
const PENDING_MAX: usize = 1024;

/// How a bridge is built (the process's arguments).
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// This side's name (`robot`), as the remote expects it.
    pub side: String,
    /// The remote side's name (`workstation`).
    pub remote: String,
    /// Local services sent to the remote.
    pub outgoing: Vec<String>,
    /// Remote services published here.
    pub incoming: Vec<String>,
    /// The link's name: keys are `rivals/<link>/<topic>`. Default: the run id (give both sides
    /// the same `--run-id`, or the same `--link`).
    pub link: Option<String>,
    /// Where the session finds the remote.
    pub endpoints: Endpoints,
    /// How long to wait for the remote side at start before failing.
    pub connect_timeout: Duration,
}

/// Where the bridge is with its remote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Waiting for the remote (first, or again after a loss in realtime), since then.
    Waiting(Instant),
    /// The remote is there and subscribed to everything this side sends.
    Connected,
}

/// Counters for the summary line.
#[derive(Debug, Default)]
struct Tally {
    sent: u64,
    received: u64,
    dropped_while_away: u64,
    losses: u32,
}

/// The bridge node.
pub struct BridgeNode {
    ports: Ports,
    options: BridgeOptions,
    outgoing: Vec<(AnyInput, &'static TopicInfo)>,
    incoming: Vec<(AnyOutput, wire::Checker)>,
    waker: Option<Waker>,
    link: Option<Link>,
    link_name: String,
    lockstep: bool,
    state: State,
    remote_up: bool,
    pending: VecDeque<(usize, Vec<u8>)>,
    run_end_sent: bool,
    run_end_received: bool,
    /// When the remote was last heard from (a sample or its arrival).
    last_heard: Instant,
    tally: Tally,
}

fn topic_info(name: &str, what: &str) -> Result<&'static TopicInfo, NodeError> {
    topics::find(name).ok_or_else(|| {
        let known: Vec<&str> = topics::ALL_TOPICS.iter().map(|t| t.name).collect();
        NodeError::port(name, format!("{what}: no such service in the contract (known: {})", known.join(", ")))
    })
}

impl BridgeNode {
    /// A bridge with these options; its ports are the services they name.
    pub fn new(options: BridgeOptions) -> Result<BridgeNode, NodeError> {
        let valid = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        for (flag, value) in [("--side", &options.side), ("--remote", &options.remote)] {
            if !valid(value) {
                return Err(NodeError::logic(format!("{flag} {value:?}: use letters, digits, '-' and '_'")));
            }
        }
        if options.side == options.remote {
            return Err(NodeError::logic(format!("--side and --remote are both {:?}: a bridge joins two different sides", options.side)));
        }
        if let Some(link) = options.link.as_deref().filter(|l| !valid(l)) {
            return Err(NodeError::logic(format!("--link {link:?}: use letters, digits, '-' and '_'")));
        }
        if options.outgoing.is_empty() && options.incoming.is_empty() {
            return Err(NodeError::logic("a bridge needs services to forward: --out and/or --in"));
        }
        if let Some(t) = options.outgoing.iter().find(|t| options.incoming.contains(t)) {
            return Err(NodeError::port(t, "both --out and --in: a service has one side that publishes it"));
        }
        let mut ports = Ports::new();
        let mut outgoing = Vec::new();
        for name in &options.outgoing {
            let info = topic_info(name, "--out")?;
            outgoing.push((ports.input_named(info.name, Role::Wake)?, info));
        }
        let mut incoming = Vec::new();
        for name in &options.incoming {
            let info = topic_info(name, "--in")?;
            incoming.push((ports.output_named(info.name)?, wire::Checker::new(info.name)?));
        }
        Ok(BridgeNode {
            ports,
            options,
            outgoing,
            incoming,
            waker: None,
            link: None,
            link_name: String::new(),
            lockstep: true,
            state: State::Waiting(Instant::now()),
            remote_up: false,
            pending: VecDeque::new(),
            run_end_sent: false,
            run_end_received: false,
            last_heard: Instant::now(),
            tally: Tally::default(),
        })
    }

    fn remote(&self) -> String {
        format!("remote bridge {:?} on link {:?}", self.options.remote, self.link_name)
    }

    /// Publishes what the link delivered; notes the remote's comings and goings.
    fn take_events<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        let Some(link) = &self.link else { return Ok(()) };
        let events: Vec<Event> = link.events().collect();
        for event in events {
            match event {
                Event::Sample { index, schema, bytes } => {
                    let (output, checker) = self.incoming.get_mut(index).ok_or_else(|| NodeError::logic(format!("incoming service #{index} is not declared")))?;
                    let output = *output;
                    let checked = checker.check(schema.as_deref(), &bytes)?;
                    io.send_bytes(output, checked.header.frame, Some(checked.header.origin_ns), checked.payload)?;
                    self.tally.received += 1;
                    self.run_end_received |= checked.ends_run;
                    self.last_heard = Instant::now();
                }
                Event::Up => {
                    if !self.remote_up && self.tally.losses > 0 {
                        tracing::info!("{} is back", self.remote());
                    }
                    self.remote_up = true;
                    self.last_heard = Instant::now();
                }
                Event::Down => {
                    self.remote_up = false;
                    let silent = format!("last heard from {} ms before", self.last_heard.elapsed().as_millis());
                    if self.state == State::Connected {
                        self.state = State::Waiting(Instant::now());
                        if !self.run_over() {
                            self.tally.losses += 1;
                            if self.lockstep {
                                return Err(NodeError::Stalled(format!(
                                    "the {} went away ({silent}; it stopped, died, or its link was silent for the lease of {:?}); this lockstep run waits on it",
                                    self.remote(),
                                    self.options.endpoints.lease
                                )));
                            }
                            tracing::warn!("the {} went away ({silent}); waiting for it to come back", self.remote());
                        }
                    }
                }
                Event::Matching => {}
            }
        }
        Ok(())
    }

    fn run_over(&self) -> bool {
        self.run_end_sent || self.run_end_received
    }

    /// Connected once the remote is up and subscribed to every outgoing service.
    fn update_state(&mut self) -> Result<(), NodeError> {
        let Some(link) = &self.link else { return Ok(()) };
        if let State::Waiting(since) = self.state {
            if self.remote_up && link.matched()? {
                self.state = State::Connected;
                tracing::info!("connected to the {}", self.remote());
            } else if self.tally.losses == 0 && since.elapsed() > self.options.connect_timeout {
                let e = &self.options.endpoints;
                return Err(NodeError::Stalled(format!(
                    "the {} did not appear within {:?} (this side listens on {:?}, connects to {:?}, scouting {})",
                    self.remote(),
                    self.options.connect_timeout,
                    e.listen,
                    e.connect,
                    if e.scout { "on" } else { "off" }
                )));
            }
        }
        Ok(())
    }

    /// Sends the local samples, oldest publish time first across services (so the remote sees
    /// them in the order they were published here), or keeps them while the remote is away.
    fn forward_local<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        loop {
            let mut next: Option<(usize, u64)> = None;
            for (i, (input, _)) in self.outgoing.iter().enumerate() {
                if let Some(h) = io.peek(*input)?
                    && next.is_none_or(|(_, t)| h.publish_ns < t)
                {
                    next = Some((i, h.publish_ns));
                }
            }
            let Some((i, _)) = next else { break };
            let (input, info) = self.outgoing[i];
            // The port that received it checked it already (layout version, contract check).
            let mut message = None;
            io.recv_bytes(input, &mut |header, payload| message = Some((wire::encode(header, payload), wire::ends_run(info.name, payload))))?;
            let Some((bytes, ends_run)) = message else { continue };
            self.run_end_sent |= ends_run;
            if self.state != State::Connected && !self.lockstep {
                // Realtime: the newest sample wins; older ones of the service would arrive stale.
                let before = self.pending.len();
                self.pending.retain(|(j, _)| *j != i);
                self.tally.dropped_while_away += (before - self.pending.len()) as u64;
            }
            self.pending.push_back((i, bytes));
            if self.pending.len() > PENDING_MAX {
                // Lockstep holds back at most a frame's samples while the remote connects:
                // more means the graph publishes without waiting, and dropping would change
                // the run.
                return Err(NodeError::Stalled(format!("{} local samples wait for the {}, which is not connected", self.pending.len(), self.remote())));
            }
        }
        if self.state == State::Connected
            && let Some(link) = &self.link
        {
            while let Some((i, bytes)) = self.pending.pop_front() {
                link.put(i, bytes)?;
                self.tally.sent += 1;
            }
        }
        Ok(())
    }
}

impl Node for BridgeNode {
    fn name(&self) -> &str {
        "bridge"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn attach_waker(&mut self, waker: &Waker) -> bool {
        self.waker = Some(waker.clone());
        true
    }

    /// Also stepped now and then without input: the start-up timeout is judged then.
    fn poll_interval(&self) -> Option<Duration> {
        Some(Duration::from_millis(200))
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        let waker = self.waker.clone().ok_or_else(|| NodeError::logic("the bridge needs a runtime that wakes it on network input (the process runner)"))?;
        self.link_name = self.options.link.clone().unwrap_or_else(|| settings.run_id.clone());
        self.lockstep = settings.mode.is_lockstep();
        let outgoing: Vec<(&str, &str)> = self.outgoing.iter().map(|(_, i)| (i.name, i.type_name)).collect();
        let incoming: Vec<&str> = self.options.incoming.iter().map(String::as_str).collect();
        let link = Link::open(&self.options.endpoints, &self.link_name, &self.options.side, &self.options.remote, &outgoing, &incoming, waker).map_err(NodeError::from)?;
        self.link = Some(link);
        self.state = State::Waiting(Instant::now());
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        self.take_events(io)?;
        self.update_state()?;
        self.forward_local(io)?;
        // The run is over for this side once the run's end passed through here and (when it
        // went out) the remote, having taken it, went away.
        let done = self.run_end_received || (self.run_end_sent && !self.remote_up && self.pending.is_empty());
        Ok(if done { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, _io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        if let Some(link) = self.link.take() {
            link.close();
        }
        let t = &self.tally;
        let mut s = format!("bridge {} <-> {} on link {:?}: sent {}, received {}", self.options.side, self.options.remote, self.link_name, t.sent, t.received);
        if t.losses > 0 {
            s.push_str(&format!("; remote lost {} times", t.losses));
        }
        if t.dropped_while_away > 0 {
            s.push_str(&format!("; {} samples dropped while it was away", t.dropped_while_away));
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(outgoing: &[&str], incoming: &[&str]) -> BridgeOptions {
        BridgeOptions {
            side: "robot".into(),
            remote: "workstation".into(),
            outgoing: outgoing.iter().map(|s| s.to_string()).collect(),
            incoming: incoming.iter().map(|s| s.to_string()).collect(),
            link: None,
            endpoints: Endpoints::default(),
            connect_timeout: Duration::from_secs(1),
        }
    }

    #[test]
    fn the_ports_are_the_services_the_options_name() {
        let node = BridgeNode::new(options(&["percept/passer", "world/trial_events"], &["command/passer"])).unwrap();
        let decl = node.ports().decl();
        let inputs: Vec<&str> = decl.inputs.iter().map(|p| p.topic.as_str()).collect();
        let outputs: Vec<&str> = decl.outputs.iter().map(|p| p.topic.as_str()).collect();
        assert_eq!((inputs, outputs), (vec!["percept/passer", "world/trial_events"], vec!["command/passer"]));
        assert_eq!(decl.outputs[0].type_name, "rivals/Command/v1");
    }

    #[test]
    fn bad_options_are_refused_naming_what_is_wrong() {
        let e = |o: BridgeOptions| BridgeNode::new(o).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e(options(&["percept/nobody"], &[])).contains("--out: no such service"));
        assert!(e(options(&[], &["command/nobody"])).contains("--in: no such service"));
        assert!(e(options(&["command/passer"], &["command/passer"])).contains("both --out and --in"));
        assert!(e(options(&[], &[])).contains("needs services"));
        let mut same = options(&["command/passer"], &[]);
        same.remote = "robot".into();
        assert!(e(same).contains("two different sides"));
        let mut bad = options(&["command/passer"], &[]);
        bad.link = Some("a/b".into());
        assert!(e(bad).contains("--link"));
    }

    #[test]
    fn it_needs_a_runtime_that_wakes_it() {
        let mut node = BridgeNode::new(options(&["command/passer"], &[])).unwrap();
        let settings = Settings::from_vars(|name| (name == Settings::RUN_ID).then(|| "r1".to_string())).unwrap();
        assert!(node.start(&settings).unwrap_err().to_string().contains("wakes it"));
    }
}
