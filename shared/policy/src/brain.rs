//! A [`Brain`]: one agent's policy, from trial events and percepts to commands.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rivals_contract::{Agent, Command, MAX_MODULES, NONE_U16, Percept};
use serde::{Deserialize, Serialize};

use crate::PolicyError;
use crate::control;
use crate::learner::{Learner, Task};

/// What drives an agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Policy {
    /// The multi-module learning system.
    Learn,
    /// Passer: the approach macro alone (it aims only when a receiver already is behind the ball).
    Approach,
    /// Passer: aim at the left receiver, then kick.
    PassLeft,
    /// Passer: aim at the right receiver, then kick.
    PassRight,
    /// Passer: one receiver per trial, at random.
    PassRandom,
    /// Interceptor: always block the pass way to the left receiver.
    BlockLeft,
    /// Interceptor: always block the right one.
    BlockRight,
    /// Interceptor: one side per trial, at random.
    Random,
    /// Interceptor: the paper's schedule: right for trials 1-250, left for 251-500, random after.
    Schedule,
    /// Interceptor: left for `period` trials, then right for `period`, and so on (Fig. 9).
    Alternate {
        /// Trials per side.
        period: u32,
    },
    /// Stand still.
    Still,
}

impl Policy {
    /// The policies' names on the command line (`alternate` takes its period separately).
    pub const NAMES: &'static [&'static str] = &["learn", "approach", "pass-left", "pass-right", "pass-random", "block-left", "block-right", "random", "schedule", "alternate", "still"];

    /// The policy named `name` (one of [`Policy::NAMES`]); `period` is `alternate`'s.
    pub fn from_name(name: &str, period: u32) -> Option<Policy> {
        Some(match name {
            "learn" => Policy::Learn,
            "approach" => Policy::Approach,
            "pass-left" => Policy::PassLeft,
            "pass-right" => Policy::PassRight,
            "pass-random" => Policy::PassRandom,
            "block-left" => Policy::BlockLeft,
            "block-right" => Policy::BlockRight,
            "random" => Policy::Random,
            "schedule" => Policy::Schedule,
            "alternate" => Policy::Alternate { period },
            "still" => Policy::Still,
            _ => return None,
        })
    }

    /// Whether this is a scripted interceptor behaviour.
    pub fn is_blocking(self) -> bool {
        matches!(self, Policy::BlockLeft | Policy::BlockRight | Policy::Random | Policy::Schedule | Policy::Alternate { .. })
    }
}

/// Action set of a learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionSet {
    /// Macro actions with ball-gazing control (passer 3, interceptor 2).
    Macro,
    /// The 27 primitive velocity actions (passer only).
    Primitive,
}

impl ActionSet {
    /// The action sets' names on the command line.
    pub const NAMES: &'static [&'static str] = &["macro", "primitive"];

    /// The action set named `name`.
    pub fn from_name(name: &str) -> Option<ActionSet> {
        match name {
            "macro" => Some(ActionSet::Macro),
            "primitive" => Some(ActionSet::Primitive),
            _ => None,
        }
    }

    /// `(states, actions)` of `agent`'s learner with this action set.
    pub fn space(self, agent: Agent) -> Result<(u32, u32), PolicyError> {
        match (agent, self) {
            (Agent::Passer, ActionSet::Macro) => Ok((3773, 3)),
            (Agent::Passer, ActionSet::Primitive) => Ok((61952, 27)),
            (Agent::Interceptor, ActionSet::Macro) => Ok((2695, 2)),
            (Agent::Interceptor, ActionSet::Primitive) => Err(PolicyError::NoActionSpace { agent, actions: "primitive" }),
        }
    }
}

/// The seed of `agent`'s own random streams, derived from the run's seed.
pub fn agent_seed(run_seed: u64, agent: Agent) -> u64 {
    run_seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ agent as u64
}

/// What happened in one trial, from this agent's side.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Trial number (1-based).
    pub trial: u32,
    /// Wire outcome (`Outcome as u8`).
    pub outcome: u8,
    /// Frames of the trial this agent answered.
    pub frames: u32,
    /// Scripted interceptor's side this trial: `Some(true)` left, `Some(false)` right.
    pub blocked_left: Option<bool>,
    /// Frames each module was the acting one.
    pub module_frames: Vec<u32>,
    /// Decisions (macro or primitive steps) taken.
    pub decisions: u32,
}

/// One agent's policy. It serialises whole (configuration, learner, random state, the trial in
/// progress), so a checkpoint of it restores the agent exactly; see [`Brain::restored`].
#[derive(Serialize, Deserialize)]
pub struct Brain {
    agent: Agent,
    policy: Policy,
    learner: Option<Learner>,
    rng: ChaCha8Rng,
    /// The side of this trial's scripted behaviour (block or pass): left if true.
    block_left: bool,
    trial: u32,
    current: TrialRecord,
    last: Option<TrialRecord>,
    digest: u64,
    task: Task,
}

fn fnv(hash: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *hash = (*hash ^ *b as u64).wrapping_mul(0x100000001b3);
    }
}

fn percept_bytes(p: &Percept) -> Vec<u8> {
    let f = &p.features;
    let mut v = Vec::with_capacity(64);
    for x in [p.trial, p.trial_frame, p.state_primitive, p.state_macro, p.visible as u32] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    for x in
        [f.ball_front_x, f.ball_front_y, f.opponent_front_x, f.opponent_front_y, f.ball_omni_angle, f.ball_omni_dist, f.opponent_omni_angle, f.receiver_left_omni_angle, f.receiver_right_omni_angle]
    {
        v.extend_from_slice(&x.to_bits().to_le_bytes());
    }
    v
}

impl Brain {
    /// A brain for `agent`. `learner` is required for [`Policy::Learn`] and ignored otherwise;
    /// `seed` is the agent's own seed ([`agent_seed`]).
    pub fn new(agent: Agent, policy: Policy, learner: Option<Learner>, seed: u64) -> Result<Self, PolicyError> {
        match (agent, policy) {
            (Agent::Passer, p) if p.is_blocking() => return Err(PolicyError::WrongAgent { policy: format!("{p:?}"), owner: "an interceptor" }),
            (Agent::Interceptor, Policy::Approach | Policy::PassLeft | Policy::PassRight | Policy::PassRandom) => {
                return Err(PolicyError::WrongAgent { policy: format!("{policy:?}"), owner: "a passer" });
            }
            (Agent::Interceptor, Policy::Learn) if learner.as_ref().is_some_and(|l| !l.macro_actions()) => {
                return Err(PolicyError::NoActionSpace { agent, actions: "primitive" });
            }
            (_, Policy::Learn) if learner.is_none() => return Err(PolicyError::NoLearner),
            _ => {}
        }
        let learner = if policy == Policy::Learn { learner } else { None };
        Ok(Brain {
            agent,
            policy,
            learner,
            rng: ChaCha8Rng::seed_from_u64(seed),
            block_left: false,
            trial: 0,
            current: TrialRecord::default(),
            last: None,
            digest: 0xcbf29ce484222325,
            task: Task::default(),
        })
    }

    /// This brain with `task`'s rewards and approach (the default task otherwise).
    pub fn with_task(mut self, task: Task) -> Brain {
        self.task = task;
        self
    }

    /// The task it learns.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Checks a deserialised brain against the agent and policy it must be, and rebuilds its
    /// learner's lookup tables.
    pub fn restored(mut self, agent: Agent, policy: Policy) -> Result<Brain, PolicyError> {
        if self.agent != agent || self.policy != policy {
            return Err(PolicyError::Mismatch(format!("the state is of the {} with {:?}, not the {} with {policy:?}", self.agent.name(), self.policy, agent.name())));
        }
        if let Some(l) = self.learner.take() {
            self.learner = Some(l.restored()?);
        }
        Ok(self)
    }

    /// The agent.
    pub fn agent(&self) -> Agent {
        self.agent
    }

    /// The learner, if this brain learns.
    pub fn learner(&self) -> Option<&Learner> {
        self.learner.as_ref()
    }

    /// The trial in progress (0 before the first start).
    pub fn trial(&self) -> u32 {
        self.trial
    }

    /// FNV-1a digest of every percept seen and every action and module chosen: equal digests
    /// mean equal runs.
    pub fn digest(&self) -> u64 {
        self.digest
    }

    /// A trial starts.
    pub fn start_trial(&mut self, trial: u32) {
        self.trial = trial;
        self.block_left = match self.policy {
            Policy::BlockLeft | Policy::PassLeft => true,
            Policy::PassRandom => self.rng.random_bool(0.5),
            Policy::BlockRight | Policy::PassRight => false,
            Policy::Random => self.rng.random_bool(0.5),
            Policy::Alternate { period } => (trial.saturating_sub(1) / period.max(1)).is_multiple_of(2),
            Policy::Schedule => match trial {
                1..=250 => false,
                251..=500 => true,
                _ => self.rng.random_bool(0.5),
            },
            _ => false,
        };
        let modules = self.learner.as_ref().map_or(0, |l| l.system().config().max_modules);
        self.current = TrialRecord { trial, blocked_left: self.policy.is_blocking().then_some(self.block_left), module_frames: vec![0; modules], ..TrialRecord::default() };
    }

    /// The trial ends with `outcome` (wire value): the learner gets its terminal reward.
    /// Returns the trial's record.
    pub fn end_trial(&mut self, outcome: u8) -> Result<TrialRecord, PolicyError> {
        if let Some(l) = self.learner.as_mut() {
            l.end_trial(self.task.terminal_reward(self.agent, outcome))?;
        }
        let mut record = std::mem::take(&mut self.current);
        record.outcome = outcome;
        self.last = Some(record.clone());
        Ok(record)
    }

    /// The record of the last finished trial.
    pub fn last_record(&self) -> Option<&TrialRecord> {
        self.last.as_ref()
    }

    /// Why this brain cannot act on `p`, if it cannot: another agent's percept, or a state its
    /// learner does not have. A node drops such a percept instead of failing on it.
    pub fn refuses(&self, p: &Percept) -> Option<String> {
        if p.agent != self.agent as u8 {
            return Some(format!("a percept of agent {} sent to the {}", p.agent, self.agent.name()));
        }
        self.learner.as_ref().and_then(|l| l.refuses(p))
    }

    /// Answers one percept with this frame's command.
    pub fn command(&mut self, p: &Percept) -> Result<Command, PolicyError> {
        fnv(&mut self.digest, &percept_bytes(p));
        self.current.frames += 1;
        let mut cmd = Command { agent: self.agent as u8, module: NONE_U16, action: NONE_U16, ..Command::default() };
        let f = &p.features;
        let v = match (&mut self.learner, self.policy) {
            (Some(l), _) => {
                let (a, new) = l.step(p)?;
                let d = l.last_decision().ok_or(PolicyError::NoDecision)?;
                if new {
                    self.current.decisions += 1;
                }
                if let Some(n) = self.current.module_frames.get_mut(d.module) {
                    *n += 1;
                }
                cmd.module = d.module as u16;
                cmd.action = a as u16;
                cmd.is_macro = l.macro_actions() as u16;
                cmd.n_modules = d.log_reliability.len().min(MAX_MODULES) as u8;
                for (slot, g) in cmd.reliability.iter_mut().zip(&d.log_reliability) {
                    *slot = *g as f32;
                }
                match (self.agent, l.macro_actions(), a) {
                    (Agent::Passer, true, 0) => control::circle_ball(f, p.visible, 1.0),
                    (Agent::Passer, true, 1) => control::circle_ball(f, p.visible, -1.0),
                    (Agent::Passer, true, _) => control::approach_ball(f, p.visible, self.task.aimed_approach),
                    (Agent::Passer, false, a) => control::primitive(a),
                    (Agent::Interceptor, _, a) => control::block(f, p.visible, a == 0),
                }
            }
            (None, Policy::Approach) => control::approach_ball(f, p.visible, self.task.aimed_approach),
            (None, Policy::PassLeft | Policy::PassRight | Policy::PassRandom) => control::pass_to(f, p.visible, self.block_left),
            (None, Policy::Still) | (None, Policy::Learn) => [0.0; 3],
            (None, _) => control::block(f, p.visible, self.block_left),
        };
        cmd.vx = v[0];
        cmd.vy = v[1];
        cmd.w = v[2];
        fnv(&mut self.digest, &[cmd.action as u8, cmd.module as u8]);
        Ok(cmd)
    }

    /// The learner, to change its mode.
    pub fn learner_mut(&mut self) -> Option<&mut Learner> {
        self.learner.as_mut()
    }

    /// Gives the learning system back (for checkpoints).
    pub fn learning_system(&self) -> Option<&rivals_learning::LearningSystem> {
        self.learner.as_ref().map(|l| l.system())
    }
}
