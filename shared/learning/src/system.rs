//! The multi-module learning system of one agent: several modules (forward model + planner),
//! the execution-time gate that picks who acts, and the update-time gate that decides who learns.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::LearningError;
use crate::config::{Exploration, LearningConfig};
use crate::explore::select_action;
use crate::gate::{Assignable, DelayBuffer, ExecutionGate, Pending, argmax_ties};
use crate::model::{Experience, ForwardModel};
use crate::planner::{Planner, SolveStats};

/// One learning module.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Module {
    /// What the module has learnt of the world.
    pub model: ForwardModel,
    /// Its values.
    pub planner: Planner,
}

impl Module {
    fn new(n_states: u32, n_actions: u32, q_init: f64) -> Self {
        Module { model: ForwardModel::new(n_states, n_actions), planner: Planner::new(n_states, n_actions, q_init) }
    }
}

/// The choice made for one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Action to execute.
    pub action: u32,
    /// Module that chose it.
    pub module: usize,
    /// `log g_exec_i` of every module (the argmax among usable ones acts, subject to the hold).
    pub log_reliability: Vec<f64>,
}

/// The learning system of one agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningSystem {
    config: LearningConfig,
    n_states: u32,
    n_actions: u32,
    modules: Vec<Module>,
    gate: ExecutionGate,
    delay: DelayBuffer,
    rng: ChaCha8Rng,
    usable: Vec<bool>,
    frozen: bool,
    steps: u64,
    assignments: Vec<u64>,
}

impl LearningSystem {
    /// A system with `config.initial_modules` empty modules over `n_states x n_actions`.
    pub fn new(config: LearningConfig, n_states: u32, n_actions: u32, seed: u64) -> Result<Self, LearningError> {
        config.validate()?;
        if n_states == 0 || n_actions == 0 || (n_states as u64) * (n_actions as u64) >= u32::MAX as u64 {
            return Err(LearningError::Space { n_states, n_actions });
        }
        let modules = (0..config.initial_modules).map(|_| Module::new(n_states, n_actions, config.q_init)).collect();
        Ok(LearningSystem {
            gate: ExecutionGate::new(config.window, config.hold, config.lambda),
            delay: DelayBuffer::new(config.update_window),
            rng: ChaCha8Rng::seed_from_u64(seed),
            usable: vec![true; config.max_modules],
            frozen: false,
            steps: 0,
            assignments: vec![0; config.initial_modules],
            modules,
            config,
            n_states,
            n_actions,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LearningConfig {
        &self.config
    }

    /// The modules.
    pub fn modules(&self) -> &[Module] {
        &self.modules
    }

    /// Number of states.
    pub fn n_states(&self) -> u32 {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> u32 {
        self.n_actions
    }

    /// Experiences assigned to each module so far.
    pub fn assignments(&self) -> &[u64] {
        &self.assignments
    }

    /// Restricts the modules that may act (for the paper's Table I). Module indices beyond the
    /// current count are kept for modules created later. At least one must be usable.
    pub fn set_usable_modules(&mut self, modules: &[usize]) -> Result<(), LearningError> {
        if modules.is_empty() {
            return Err(LearningError::Unavailable("at least one module must be usable".into()));
        }
        if let Some(m) = modules.iter().find(|m| **m >= self.config.max_modules) {
            return Err(LearningError::OutOfRange(format!("module {m} does not exist (max_modules = {})", self.config.max_modules)));
        }
        self.usable = (0..self.config.max_modules).map(|i| modules.contains(&i)).collect();
        Ok(())
    }

    /// Replaces the configuration of a system that has learnt already (e.g. a checkpoint run
    /// with another acting threshold or tie rule). The module bound cannot change: the gate
    /// state and the usable-module mask are sized by it.
    pub fn reconfigure(&mut self, config: LearningConfig) -> Result<(), LearningError> {
        config.validate()?;
        if config.max_modules != self.config.max_modules {
            return Err(LearningError::Config { field: "max_modules", rule: "cannot change once the system exists" });
        }
        self.config = config;
        Ok(())
    }

    /// Freezes learning and exploration (evaluation) or resumes them.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// True while frozen.
    pub fn frozen(&self) -> bool {
        self.frozen
    }

    /// Records the transition that just happened: scores it with every module (`p_i(t)`), feeds
    /// the execution gate, and (unless frozen) queues it in the delay buffer; experiences whose
    /// update window completed are learnt by the module that explains them best.
    pub fn observe(&mut self, e: Experience) -> Result<(), LearningError> {
        self.modules[0].model.check(&e)?;
        let p: Vec<f64> = self.modules.iter().map(|m| m.model.prediction(e.state, e.action, e.next, &self.config.prior)).collect();
        self.gate.record(&p);
        if !self.frozen {
            let step = self.steps;
            if let Some(ready) = self.delay.push(Pending { experience: e, p, step }) {
                self.assign(ready);
            }
        }
        self.steps += 1;
        Ok(())
    }

    fn assign(&mut self, a: Assignable) {
        let n = self.modules.len();
        let mean = |i: usize| a.p_sum.get(i).copied().unwrap_or(self.config.prior.unseen * a.window_len as f64) / a.window_len.max(1) as f64;
        let newest_mature = self.assignments.last().copied().unwrap_or(0) >= self.config.min_module_experiences;
        let nobody_explains = (0..n).all(|i| mean(i) < self.config.new_module_threshold);
        let target = if n < self.config.max_modules && nobody_explains && newest_mature {
            self.modules.push(Module::new(self.n_states, self.n_actions, self.config.q_init));
            self.assignments.push(0);
            // The steps still in a window meet the new module as what it was: empty.
            self.delay.add_module(self.config.prior.unseen);
            self.gate.add_module(self.config.prior.unseen);
            n
        } else {
            let log_g: Vec<f64> = (0..n).map(|i| self.config.lambda * a.p_sum.get(i).copied().unwrap_or(0.0)).collect();
            argmax_ties(&log_g, &vec![true; n], self.config.ties, &mut self.rng)
        };
        self.learn(target, &a.experience);
    }

    fn learn(&mut self, module: usize, e: &Experience) {
        let m = &mut self.modules[module];
        let key = m.model.learn(e, self.config.gamma);
        m.planner.update(&m.model, key, self.config.sweeps_per_step, self.config.sweep_threshold);
        self.assignments[module] += 1;
    }

    /// Chooses the action for `state`: the gate selects a module (held H steps), whose policy
    /// picks the action (exploring unless frozen).
    pub fn act(&mut self, state: u32) -> Result<Decision, LearningError> {
        if state >= self.n_states {
            return Err(LearningError::OutOfRange(format!("state {state} out of range 0..{}", self.n_states)));
        }
        let n = self.modules.len();
        let usable: Vec<bool> = (0..n).map(|i| self.usable[i]).collect();
        if !usable.iter().any(|u| *u) {
            return Err(LearningError::Unavailable("none of the usable modules exists yet".into()));
        }
        // A module acts only once it has learnt `min_acting_experiences` experiences (unless no
        // usable module has): an empty model predicts every novel transition as well as a
        // trained one and would act at random.
        let mature: Vec<bool> = (0..n).map(|i| usable[i] && self.assignments[i] >= self.config.min_acting_experiences).collect();
        let usable = if mature.iter().any(|m| *m) { mature } else { usable };
        let (ties, rng) = (self.config.ties, &mut self.rng);
        let module = self.gate.select_by(&usable, |g, u| argmax_ties(g, u, ties, rng));
        let q = self.modules[module].planner.q_row(state);
        let action = if self.frozen {
            let rule = Exploration::EpsilonGreedy { epsilon: self.config.eval_epsilon };
            select_action(q, &rule, self.config.eval_epsilon > 0.0, &mut self.rng) as u32
        } else {
            select_action(q, &self.config.exploration, true, &mut self.rng) as u32
        };
        Ok(Decision { action, module, log_reliability: self.gate.log_reliabilities(n) })
    }

    /// Ends a trial: the waiting experiences are assigned with shortened windows, the gate's
    /// windows restart.
    pub fn end_trial(&mut self) {
        for a in self.delay.flush() {
            self.assign(a);
        }
        self.gate.reset();
    }

    /// Full value-iteration solve of every module (e.g. between trials).
    pub fn solve_all(&mut self) -> Vec<SolveStats> {
        let (tol, max) = (self.config.solve_tolerance, self.config.solve_max_iterations);
        self.modules.iter_mut().map(|m| m.planner.solve(&m.model, tol, max)).collect()
    }

    /// Checks a deserialised system and rebuilds its lookup tables (serde leaves them out).
    pub fn rebuild(&mut self) -> Result<(), LearningError> {
        self.config.validate()?;
        if self.modules.is_empty() || self.modules.len() > self.config.max_modules || self.assignments.len() != self.modules.len() {
            return Err(LearningError::Inconsistent("module count out of range".into()));
        }
        if self.usable.len() != self.config.max_modules {
            return Err(LearningError::Inconsistent("usable-module mask does not match max_modules".into()));
        }
        for m in &mut self.modules {
            if m.model.n_states() != self.n_states || m.model.n_actions() != self.n_actions || !m.planner.fits(self.n_states, self.n_actions) {
                return Err(LearningError::Inconsistent("module dimensions do not match the system".into()));
            }
            m.model.validate()?;
            m.model.rebuild_indices();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A system whose one module learnt that action 0 of state 0 pays.
    fn taught(eval_epsilon: f64) -> LearningSystem {
        let config = LearningConfig { eval_epsilon, ..LearningConfig::monolithic() };
        let mut s = LearningSystem::new(config, 2, 4, 5).unwrap();
        for _ in 0..20 {
            s.observe(Experience { state: 0, action: 0, reward: 1.0, next: None, tau: 1 }).unwrap();
            s.end_trial();
        }
        s.set_frozen(true);
        s
    }

    #[test]
    fn frozen_evaluation_is_greedy_unless_an_eval_epsilon_is_set() {
        let mut greedy = taught(0.0);
        assert!((0..200).all(|_| greedy.act(0).unwrap().action == 0));
        let mut noisy = taught(0.5);
        let other = (0..200).filter(|_| noisy.act(0).unwrap().action != 0).count();
        // Half the actions are random, three quarters of those differ from the greedy one.
        assert!((50..=100).contains(&other), "{other} of 200 actions were not the greedy one");
        assert_eq!(noisy.assignments(), &[20], "a frozen system does not learn");
    }
}
