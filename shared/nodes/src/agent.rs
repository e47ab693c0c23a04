//! One agent (passer or interceptor) as a node. It sees the world only through its percepts and
//! the trial events, and publishes a velocity command for every percept, with the module that
//! chose it, the action and every module's reliability. Its [`Brain`] is built at start from
//! the run's seed; checkpoints and per-trial records go to the run directory.

use std::path::PathBuf;

use rivals_contract::{Agent, Command, Outcome, Percept, TrialEvent, TrialEventKind, topics};
use rivals_learning::checkpoint;
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};
use rivals_policy::{ActionSet, Brain, Learner, Policy, agent_seed, fresh_learner};

use crate::records::Records;

/// How an agent is built.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    /// Which robot.
    pub agent: Agent,
    /// What drives it.
    pub policy: Policy,
    /// Action set of the learner.
    pub actions: ActionSet,
    /// Largest number of learning modules.
    pub modules: usize,
    /// Freeze learning and exploration.
    pub eval: bool,
    /// Modules allowed to act (empty: all).
    pub use_modules: Vec<usize>,
    /// Continue from this checkpoint.
    pub resume: Option<PathBuf>,
    /// Save a checkpoint every N trials (and at the end); 0 = only at the end.
    pub checkpoint_every: u32,
    /// Longest a macro action lasts before it is re-chosen, frames.
    pub max_macro_frames: u32,
    /// Also record every decision.
    pub trace: bool,
}

impl AgentOptions {
    /// The defaults of `rivals-agent` for `agent` driven by `policy`.
    pub fn new(agent: Agent, policy: Policy) -> AgentOptions {
        AgentOptions {
            agent,
            policy,
            actions: ActionSet::Macro,
            modules: 2,
            eval: false,
            use_modules: Vec::new(),
            resume: None,
            checkpoint_every: 100,
            max_macro_frames: 60,
            trace: false,
        }
    }
}

/// The agent node.
pub struct AgentNode {
    ports: Ports,
    percepts: Input<Percept>,
    events: Input<TrialEvent>,
    commands: Output<Command>,
    options: AgentOptions,
    brain: Option<Brain>,
    records: Option<Records>,
    checkpoint: Option<PathBuf>,
    frames: u64,
    trials: u32,
    outcomes: [u32; 4],
    run_over: bool,
}

impl AgentNode {
    /// An agent; its brain is built at start.
    pub fn new(options: AgentOptions) -> AgentNode {
        let mut ports = Ports::new();
        let percepts = ports.input(&topics::percept(options.agent));
        let events = ports.input(&topics::TRIAL_EVENTS);
        let commands = ports.output(&topics::command(options.agent));
        AgentNode { ports, percepts, events, commands, options, brain: None, records: None, checkpoint: None, frames: 0, trials: 0, outcomes: [0; 4], run_over: false }
    }

    /// An agent driven by `brain` as it is (the in-process pipeline builds brains itself).
    pub fn with_brain(brain: Brain) -> AgentNode {
        let mut node = AgentNode::new(AgentOptions::new(brain.agent(), Policy::Still));
        node.brain = Some(brain);
        node
    }

    /// The brain (after start, or when built with one).
    pub fn brain(&self) -> Option<&Brain> {
        self.brain.as_ref()
    }

    /// The brain, to change its modes.
    pub fn brain_mut(&mut self) -> Option<&mut Brain> {
        self.brain.as_mut()
    }

    fn build_brain(&self, seed: u64) -> Result<Brain, NodeError> {
        let o = &self.options;
        let learner = if o.policy == Policy::Learn {
            let (n_states, n_actions) = o.actions.space(o.agent).map_err(NodeError::logic)?;
            let mut system = match &o.resume {
                Some(path) => {
                    let s = checkpoint::load(path).map_err(NodeError::logic)?;
                    if s.n_states() != n_states || s.n_actions() != n_actions {
                        return Err(NodeError::logic(format!("{}: checkpoint is for {} x {}, this agent needs {n_states} x {n_actions}", path.display(), s.n_states(), s.n_actions())));
                    }
                    s
                }
                None => fresh_learner(o.agent, o.actions, o.modules, o.max_macro_frames, seed).map_err(NodeError::logic)?.system().clone(),
            };
            system.set_frozen(o.eval);
            if !o.use_modules.is_empty() {
                system.set_usable_modules(&o.use_modules).map_err(NodeError::logic)?;
            }
            Some(Learner::new(system, o.actions == ActionSet::Macro, o.max_macro_frames))
        } else {
            None
        };
        Brain::new(o.agent, o.policy, learner, seed).map_err(NodeError::logic)
    }

    fn brain_or_err(&mut self) -> Result<&mut Brain, NodeError> {
        self.brain.as_mut().ok_or_else(|| NodeError::logic("the agent was not started"))
    }

    fn save(&self) -> Result<(), NodeError> {
        match (self.brain.as_ref().and_then(|b| b.learning_system()), &self.checkpoint) {
            (Some(s), Some(p)) if !self.options.eval => checkpoint::save(s, p).map_err(NodeError::logic),
            _ => Ok(()),
        }
    }

    /// Handles every queued trial event (before the percepts they precede: the sim sends a
    /// trial's start before its first frame).
    fn handle_events<I: Io>(&mut self, io: &mut I) -> Result<(), NodeError> {
        while let Some(e) = io.recv(self.events)? {
            let e = *e.payload();
            match e.kind().map_err(NodeError::logic)? {
                TrialEventKind::Start => self.brain_or_err()?.start_trial(e.trial),
                TrialEventKind::End => {
                    self.trials += 1;
                    self.outcomes[(e.outcome as usize).min(3)] += 1;
                    let record = self.brain_or_err()?.end_trial(e.outcome).map_err(NodeError::logic)?;
                    if let Some(r) = self.records.as_mut() {
                        r.trial(&record).map_err(NodeError::logic)?;
                    }
                    if self.options.checkpoint_every > 0 && self.trials % self.options.checkpoint_every == 0 {
                        self.save()?;
                    }
                }
                TrialEventKind::RunEnd => self.run_over = true,
            }
        }
        Ok(())
    }
}

impl Node for AgentNode {
    fn name(&self) -> &str {
        self.options.agent.name()
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        if self.brain.is_none() {
            self.brain = Some(self.build_brain(agent_seed(settings.seed, self.options.agent))?);
        }
        if let Some(dir) = &settings.run_dir {
            let agent = self.options.agent;
            self.checkpoint = Some(dir.join("checkpoints").join(format!("{}.ckpt", agent.name())));
            let trace = self.options.trace && self.brain.as_ref().is_some_and(|b| b.learner().is_some());
            self.records = Some(Records::create(&dir.join("agents"), agent, trace).map_err(NodeError::logic)?);
        }
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        self.handle_events(io)?;
        while let Some(sample) = io.recv(self.percepts)? {
            let (p, header) = (*sample.payload(), *sample.header());
            drop(sample);
            if p.trial != self.brain_or_err()?.trial() {
                self.handle_events(io)?;
            }
            self.frames += 1;
            let brain = self.brain.as_mut().ok_or_else(|| NodeError::logic("the agent was not started"))?;
            let cmd = brain.command(&p).map_err(NodeError::logic)?;
            if let (Some(r), Some(l)) = (self.records.as_mut(), brain.learner()) {
                r.decision(header.frame, &p, &cmd, l).map_err(NodeError::logic)?;
            }
            io.send(self.commands, header.frame, Some(header.origin_ns), cmd)?;
        }
        Ok(if self.run_over { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        self.save()?;
        if let Some(r) = self.records.as_mut() {
            r.flush().map_err(NodeError::logic)?;
        }
        let brain = self.brain.as_ref().ok_or_else(|| NodeError::logic("the agent was not started"))?;
        let assigned = brain.learning_system().map(|s| format!(", experiences per module {:?}", s.assignments())).unwrap_or_default();
        let o = &self.outcomes;
        Ok(format!(
            "{}: {} trials, {} frames, passer {} interceptor {} draw {}, {} percepts lost, digest {:016x}{assigned}",
            self.options.agent.name(),
            self.trials,
            self.frames,
            o[Outcome::PasserSuccess as usize],
            o[Outcome::InterceptorSuccess as usize],
            o[Outcome::Draw as usize],
            io.gaps(self.percepts.any()),
            brain.digest(),
        ))
    }
}
