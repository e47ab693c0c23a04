//! The learning system driven step by step from percepts: a macro action runs until the macro
//! state changes or `max_macro_frames` pass (one semi-MDP step of `tau` frames); a primitive
//! action lasts one frame.
//!
//! Rewards are the semi-MDP's: the reward of frame `k` of a step counts `gamma^k`, so a step of
//! `tau` frames brings `sum_k gamma^k r_k`, and the planner discounts what follows by `gamma^tau`
//! (the learning system's `gamma`). Until 2026-12-15 the frames' rewards were summed
//! undiscounted; `docs/reproduction.md` has the effect.

use rivals_contract::{Agent, Outcome, Percept};
use rivals_learning::{Decision, Experience, LearningConfig, LearningError, LearningSystem};
use serde::{Deserialize, Serialize};

use crate::PolicyError;
use crate::brain::ActionSet;

/// The default learner of `agent`: a fresh learning system over the agent's space for
/// `actions` with `max_modules` modules from the start (1 = monolithic).
/// The agent process and the in-process pipeline both build learners with this.
pub fn fresh_learner(agent: Agent, actions: ActionSet, max_modules: usize, max_macro_frames: u32, seed: u64) -> Result<Learner, PolicyError> {
    fresh_learner_with(agent, actions, LearningConfig::with_modules(max_modules), max_macro_frames, seed)
}

/// As [`fresh_learner`], with a whole learning configuration (e.g. the defaults with
/// `rivals-agent --learning` settings applied).
pub fn fresh_learner_with(agent: Agent, actions: ActionSet, config: LearningConfig, max_macro_frames: u32, seed: u64) -> Result<Learner, PolicyError> {
    let (n_states, n_actions) = actions.space(agent)?;
    let system = LearningSystem::new(config, n_states, n_actions, seed)?;
    Ok(Learner::new(system, actions == ActionSet::Macro, max_macro_frames))
}

/// Per-frame reward, so that shorter successes are preferred.
pub const STEP_REWARD: f64 = -0.001;

/// The passer's default reward for a draw (time-out or ball out of the field): a failed pass,
/// so that waiting out the clock is not a safe haven against a good interceptor.
pub const PASSER_DRAW_REWARD: f64 = -0.5;

/// The task as a learner meets it: the choices the paper leaves open in its rewards and in what
/// the passer's approach macro does. `rivals-agent --task KEY=VALUE` sets them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Task {
    /// The passer's reward for a draw. Default [`PASSER_DRAW_REWARD`] (ours; 0 is the plain
    /// reading of "positive when it kicks to a receiver").
    pub passer_draw_reward: f64,
    /// The approach macro aims (turns to the receiver behind the ball and slides to keep the
    /// ball on its heading) when a receiver is in the centre sector; false: straight at the
    /// ball, the paper's "approaching the ball to kick it". Default true (ours).
    pub aimed_approach: bool,
}

impl Default for Task {
    fn default() -> Self {
        Task { passer_draw_reward: PASSER_DRAW_REWARD, aimed_approach: true }
    }
}

impl Task {
    /// The default task with `key=value` settings applied (see [`rivals_learning::settings::apply`]).
    pub fn with_settings<S: AsRef<str>>(settings: &[S]) -> Result<Task, LearningError> {
        let task: Task = rivals_learning::settings::apply(&Task::default(), settings)?;
        if !task.passer_draw_reward.is_finite() {
            return Err(LearningError::Setting { setting: "passer_draw_reward".into(), message: "must be finite".into() });
        }
        Ok(task)
    }

    /// Reward of a trial outcome for `agent`: +1 own success, -1 opponent success; a draw is
    /// `passer_draw_reward` for the passer and 0 for the interceptor (it kept the pass way shut).
    pub fn terminal_reward(&self, agent: Agent, outcome: u8) -> f64 {
        match (agent, Outcome::try_from(outcome).ok()) {
            (Agent::Passer, Some(Outcome::PasserSuccess)) | (Agent::Interceptor, Some(Outcome::InterceptorSuccess)) => 1.0,
            (Agent::Passer, Some(Outcome::InterceptorSuccess)) | (Agent::Interceptor, Some(Outcome::PasserSuccess)) => -1.0,
            (Agent::Passer, Some(Outcome::Draw)) => self.passer_draw_reward,
            _ => 0.0,
        }
    }
}

/// Reward of a trial outcome for `agent` under the default [`Task`].
pub fn terminal_reward(agent: Agent, outcome: u8) -> f64 {
    Task::default().terminal_reward(agent, outcome)
}

/// A running macro action.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Running {
    state: u32,
    action: u32,
    reward: f64,
    frames: u32,
}

/// The learner side of an agent.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Learner {
    system: LearningSystem,
    macro_actions: bool,
    max_macro_frames: u32,
    running: Option<Running>,
    last: Option<Decision>,
    decisions: u64,
}

impl Learner {
    /// Drives `system` with macro actions (`macro_actions`) or primitive ones.
    pub fn new(system: LearningSystem, macro_actions: bool, max_macro_frames: u32) -> Self {
        Learner { system, macro_actions, max_macro_frames: max_macro_frames.max(1), running: None, last: None, decisions: 0 }
    }

    /// Rebuilds the lookup tables of a deserialised learner.
    pub fn restored(mut self) -> Result<Learner, LearningError> {
        self.system.rebuild()?;
        Ok(self)
    }

    /// The learning system.
    pub fn system(&self) -> &LearningSystem {
        &self.system
    }

    /// The learning system, to change its mode (frozen, usable modules).
    pub fn system_mut(&mut self) -> &mut LearningSystem {
        &mut self.system
    }

    /// Whether actions are macro actions.
    pub fn macro_actions(&self) -> bool {
        self.macro_actions
    }

    /// The decision behind the action running now.
    pub fn last_decision(&self) -> Option<&Decision> {
        self.last.as_ref()
    }

    /// Decisions taken so far (macro or primitive steps started).
    pub fn decisions(&self) -> u64 {
        self.decisions
    }

    /// Why `p` cannot be learned from, if it cannot: its state is outside the state space.
    pub fn refuses(&self, p: &Percept) -> Option<String> {
        let (s, n) = (self.state_of(p), self.system.n_states());
        (s >= n).then(|| format!("state {s} is outside the {n} states"))
    }

    fn state_of(&self, p: &Percept) -> u32 {
        if self.macro_actions { p.state_macro } else { p.state_primitive }
    }

    /// One frame: closes the running step if it is over (an experience), and returns the
    /// action to run now and whether it was newly chosen.
    pub fn step(&mut self, p: &Percept) -> Result<(u32, bool), LearningError> {
        let s = self.state_of(p);
        let gamma = self.system.config().gamma;
        if let Some(r) = &mut self.running {
            // This frame is frame `r.frames` of the step: its reward counts gamma^frames.
            r.reward += gamma.powi(r.frames as i32) * STEP_REWARD;
            r.frames += 1;
            let done = !self.macro_actions || s != r.state || r.frames >= self.max_macro_frames;
            if !done {
                return Ok((r.action, false));
            }
            let e = Experience { state: r.state, action: r.action, reward: r.reward, next: Some(s), tau: r.frames };
            self.system.observe(e)?;
        }
        let d = self.system.act(s)?;
        let action = d.action;
        self.running = Some(Running { state: s, action, reward: 0.0, frames: 0 });
        self.last = Some(d);
        self.decisions += 1;
        Ok((action, true))
    }

    /// Ends the trial: the running step ends in the terminal state with `reward`.
    pub fn end_trial(&mut self, reward: f64) -> Result<(), LearningError> {
        if let Some(r) = self.running.take() {
            // The outcome arrives on frame `r.frames` of the step.
            let gamma = self.system.config().gamma;
            let e = Experience { state: r.state, action: r.action, reward: r.reward + gamma.powi(r.frames as i32) * reward, next: None, tau: r.frames + 1 };
            self.system.observe(e)?;
        }
        self.system.end_trial();
        Ok(())
    }
}

#[cfg(test)]
mod discount_tests {
    use super::*;
    use rivals_contract::Percept;

    #[test]
    fn a_macro_steps_rewards_are_discounted_frame_by_frame() {
        let config = LearningConfig::monolithic();
        let gamma = config.gamma;
        let system = LearningSystem::new(config, 4, 2, 1).unwrap();
        let mut l = Learner::new(system, true, 60);
        let p = |s: u32| Percept { state_macro: s, ..Percept::default() };
        l.step(&p(0)).unwrap();
        for _ in 0..2 {
            l.step(&p(0)).unwrap();
        }
        // The action started on the first percept; two frames passed in state 0, and the trial
        // ends with +1 on frame 2 of the step.
        l.end_trial(1.0).unwrap();
        let pair = l.system().modules()[0].model.pair(0, l.last_decision().unwrap().action).unwrap();
        let expected = STEP_REWARD * (1.0 + gamma) + gamma.powi(2);
        assert!((pair.outcomes[0].reward_sum - expected).abs() < 1e-12, "{} vs {expected}", pair.outcomes[0].reward_sum);
    }

    #[test]
    fn task_settings_change_the_draw_reward_and_bad_ones_are_named() {
        let draw = Outcome::Draw as u8;
        assert_eq!(terminal_reward(Agent::Passer, draw), PASSER_DRAW_REWARD);
        let t = Task::with_settings(&["passer_draw_reward=0", "aimed_approach=false"]).unwrap();
        assert_eq!((t.terminal_reward(Agent::Passer, draw), t.aimed_approach), (0.0, false));
        assert_eq!(t.terminal_reward(Agent::Passer, Outcome::PasserSuccess as u8), 1.0);
        let e = Task::with_settings(&["draw=0"]).unwrap_err().to_string();
        assert!(e.contains("unknown key `draw`") && e.contains("passer_draw_reward"), "{e}");
        assert!(Task::with_settings(&["aimed_approach=maybe"]).is_err());
    }
}
