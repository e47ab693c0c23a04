//! One agent (passer or interceptor) as a node. It sees the world only through its percepts and
//! the trial events, and publishes a velocity command for every percept, with the module that
//! chose it, the action and every module's reliability. Its [`Brain`] is built at start from
//! the run's seed; checkpoints and per-trial records go to the run directory.

use std::path::PathBuf;

use rivals_contract::{Agent, Command, Outcome, Percept, TrialEvent, TrialEventKind, topics};
use rivals_learning::{LearningConfig, LearningSystem, checkpoint};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};
use rivals_policy::{ActionSet, Brain, Learner, Policy, Task, agent_seed};

use serde::{Deserialize, Serialize};

use crate::boundary::Boundaries;
use crate::records::{Records, RecordsMark};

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
    /// Learning-configuration settings `key=value` applied over the defaults (or over a
    /// resumed checkpoint's configuration), e.g. `min_acting_experiences=300`, `ties=random`;
    /// see [`rivals_learning::LearningConfig::with_overrides`].
    pub learning: Vec<String>,
    /// Task settings `key=value` (rewards, the approach macro), see [`rivals_policy::Task`].
    pub task: Vec<String>,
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
            learning: Vec::new(),
            task: Vec::new(),
        }
    }
}

/// What an agent keeps at a trial boundary: its whole brain (learner, random state, digest) and
/// its bookkeeping. `B` is `&Brain` when saving, `Brain` when loading.
#[derive(Serialize, Deserialize)]
struct AgentState<B> {
    brain: B,
    frames: u64,
    trials: u32,
    outcomes: [u32; 4],
    records: Option<RecordsMark>,
}

const STATE_MAGIC: &[u8; 8] = b"RIVALSAG";
const STATE_VERSION: u32 = 2;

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
    boundaries: Option<Boundaries>,
    /// The frame of the last percept answered.
    last_frame: Option<u64>,
}

impl AgentNode {
    /// An agent; its brain is built at start.
    pub fn new(options: AgentOptions) -> AgentNode {
        let mut ports = Ports::new();
        let percepts = ports.input(&topics::percept(options.agent));
        let events = ports.input(&topics::TRIAL_EVENTS);
        let commands = ports.output(&topics::command(options.agent));
        AgentNode {
            ports,
            percepts,
            events,
            commands,
            options,
            brain: None,
            records: None,
            checkpoint: None,
            frames: 0,
            trials: 0,
            outcomes: [0; 4],
            run_over: false,
            boundaries: None,
            last_frame: None,
        }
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
            let with_settings = |base: &LearningConfig| base.with_overrides(&o.learning).map_err(|e| NodeError::logic(format!("--learning: {e}")));
            let mut system = match &o.resume {
                Some(path) => {
                    let mut s = checkpoint::load(path).map_err(NodeError::logic)?;
                    if s.n_states() != n_states || s.n_actions() != n_actions {
                        return Err(NodeError::logic(format!("{}: checkpoint is for {} x {}, this agent needs {n_states} x {n_actions}", path.display(), s.n_states(), s.n_actions())));
                    }
                    s.reconfigure(with_settings(s.config())?).map_err(NodeError::logic)?;
                    s
                }
                None => LearningSystem::new(with_settings(&LearningConfig::with_modules(o.modules))?, n_states, n_actions, seed).map_err(NodeError::logic)?,
            };
            system.set_frozen(o.eval);
            if !o.use_modules.is_empty() {
                system.set_usable_modules(&o.use_modules).map_err(NodeError::logic)?;
            }
            Some(Learner::new(system, o.actions == ActionSet::Macro, o.max_macro_frames))
        } else {
            None
        };
        let task = Task::with_settings(&o.task).map_err(|e| NodeError::logic(format!("--task: {e}")))?;
        Ok(Brain::new(o.agent, o.policy, learner, seed).map_err(NodeError::logic)?.with_task(task))
    }

    /// Saves the agent's state at boundary `trial` (after the trial's records are written).
    fn save_boundary(&mut self, trial: u32) -> Result<(), NodeError> {
        let records = self.records.as_mut().map(Records::mark).transpose()?;
        let (Some(b), Some(brain)) = (&mut self.boundaries, &self.brain) else { return Ok(()) };
        b.save(trial, &AgentState { brain, frames: self.frames, trials: self.trials, outcomes: self.outcomes, records })
    }

    /// Restores the state of boundary `trial`; false if there is none (a fresh start).
    fn restore_boundary(&mut self, trial: u32, records_dir: Option<&std::path::Path>, trace: bool) -> Result<bool, NodeError> {
        let Some(b) = &self.boundaries else { return Ok(false) };
        let Some(state) = b.load::<AgentState<Brain>>(trial)? else { return Ok(false) };
        let o = &self.options;
        self.brain = Some(state.brain.restored(o.agent, o.policy).map_err(NodeError::logic)?);
        (self.frames, self.trials, self.outcomes) = (state.frames, state.trials, state.outcomes);
        if let Some(dir) = records_dir {
            self.records = Some(Records::resume(dir, o.agent, trace, state.records.unwrap_or_default())?);
        }
        Ok(true)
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
                    if self.options.checkpoint_every > 0 && self.trials.is_multiple_of(self.options.checkpoint_every) {
                        self.save()?;
                    }
                    if self.boundaries.as_ref().is_some_and(|b| b.due(e.trial)) {
                        self.save_boundary(e.trial)?;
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
        let agent = self.options.agent;
        let trace = self.options.trace && self.options.policy == Policy::Learn;
        let records_dir = settings.run_dir.as_ref().map(|d| d.join("agents"));
        self.boundaries = if self.brain.is_none() { Boundaries::of(settings, agent.name(), STATE_MAGIC, STATE_VERSION) } else { None };
        let resumed = match settings.resume {
            Some(k) => self.restore_boundary(k, records_dir.as_deref(), trace)?,
            None => false,
        };
        if !resumed {
            if self.brain.is_none() {
                self.brain = Some(self.build_brain(agent_seed(settings.seed, agent))?);
            }
            if let Some(dir) = &records_dir {
                self.records = Some(Records::create(dir, agent, trace)?);
            }
            self.save_boundary(0)?;
        }
        if let Some(dir) = &settings.run_dir {
            self.checkpoint = Some(dir.join("checkpoints").join(format!("{}.ckpt", agent.name())));
        }
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        self.handle_events(io)?;
        while let Some(sample) = io.recv(self.percepts)? {
            let (p, header) = (*sample.payload(), *sample.header());
            drop(sample);
            // A percept of a frame already answered, of the other agent, or of a state this
            // brain does not have comes from a broken or hostile publisher: counted, dropped.
            let stale = self.last_frame.is_some_and(|last| header.frame <= last);
            if stale || self.brain_or_err()?.refuses(&p).is_some() {
                io.reject(self.percepts.any());
                continue;
            }
            self.last_frame = Some(header.frame);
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
        if let Some(b) = &self.boundaries {
            eprintln!("recovery: {}", b.report());
        }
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
