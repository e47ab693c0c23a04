//! Every tunable of the learning system, with documented defaults and validation.

use serde::{Deserialize, Serialize};

use crate::LearningError;

/// How a module's forward model scores transitions it has not seen (the paper leaves this open;
/// it decides which module wins early).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    /// Probability given to any successor of a state-action pair the module never tried. Also the
    /// prior mass of "a successor not seen yet" for pairs it did try. Default 0.05.
    pub unseen: f64,
    /// Pseudo-count of that prior mass: the prediction of a tried pair is
    /// `(N(s,a,s') + c * unseen * [s' unseen]) / (N(s,a) + c)`. Default 1.
    pub pseudo_count: f64,
}

impl Default for Prior {
    fn default() -> Self {
        Prior { unseen: 0.05, pseudo_count: 1.0 }
    }
}

/// Action-selection rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Exploration {
    /// With probability `epsilon` a uniformly random action, else the greedy one.
    EpsilonGreedy {
        /// Exploration probability in [0, 1].
        epsilon: f64,
    },
    /// Boltzmann selection over Q with this temperature (> 0).
    Softmax {
        /// Temperature.
        temperature: f64,
    },
}

impl Default for Exploration {
    fn default() -> Self {
        Exploration::EpsilonGreedy { epsilon: 0.1 }
    }
}

/// How a gate chooses among modules whose reliabilities are equal (e.g. every module still
/// empty, which scores every transition with the same prior).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ties {
    /// The lowest module index wins (deterministic; favours module 0 while modules are empty).
    Lowest,
    /// A uniformly random one among the tied modules (the learning system's random stream).
    #[default]
    Random,
}

impl Ties {
    /// The names accepted in configuration files and on command lines.
    pub const NAMES: [&'static str; 2] = ["lowest", "random"];
}

/// Configuration of a [`crate::LearningSystem`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningConfig {
    /// Discount per frame (semi-MDP: a macro action lasting tau frames discounts `gamma^tau`).
    /// Default 0.99 (a success 60 frames = 2 s away is worth 0.55 now).
    pub gamma: f64,
    /// Scaling factor of the reliabilities `exp(lambda * p)`. Default 10.
    pub lambda: f64,
    /// Window T of the execution-time reliability, in steps. Default 5 (the paper).
    pub window: usize,
    /// T of the update-time reliability: experience t is assigned over t-T..t+T (cut at trial
    /// boundaries), so it waits T steps in the delay buffer. The paper gives T only for the
    /// execution gate; a longer window makes a whole stretch of one opponent behaviour go to
    /// one module. Default 5 (as T).
    pub update_window: usize,
    /// Steps H a selected module is held before another may take over. Default 5 (the paper).
    pub hold: usize,
    /// Prior of unseen transitions.
    pub prior: Prior,
    /// Modules that exist from the start (>= 1). Default 2, all of `max_modules`: the paper's
    /// modules exist and compete from the start (faithful); 1 with a larger `max_modules` is
    /// the creation rule (ours; issue 15, finding 2).
    pub initial_modules: usize,
    /// Upper bound of the number of modules; 1 = the monolithic baseline. Default 2.
    pub max_modules: usize,
    /// With fewer than `max_modules` modules, a new module is created when every module's mean prediction probability over the update
    /// window is below this, and the newest module has learnt at least `min_module_experiences`.
    /// Default 0.05 (the unseen prior: the newest module is as bad as an empty one).
    pub new_module_threshold: f64,
    /// Experiences the newest module needs before another module may be created. Default 8000
    /// (about 150 trials of macro steps), so modules are not split while everything is new.
    pub min_module_experiences: u64,
    /// Experiences a module needs before the gate lets it act (until then it only learns).
    /// If no usable module has that many, all usable ones may act. Default 0: every module may
    /// act, as in the paper. The creation rule used 2000 (ours): a module created late is empty,
    /// predicts novel transitions as well as a trained one and would act at random.
    pub min_acting_experiences: u64,
    /// Tie-breaking of both gates. Default random: modules that are all still empty share the
    /// first experiences instead of module 0 taking them all.
    pub ties: Ties,
    /// Action selection.
    pub exploration: Exploration,
    /// Evaluation (frozen system): probability of a uniformly random action instead of the
    /// greedy one. Default 0: greedy evaluation. A frozen greedy policy in a nearly
    /// deterministic world can repeat one trial forever; a small value samples around it.
    pub eval_epsilon: f64,
    /// Initial Q of pairs never tried (optimism drives exploration). Default 0.
    pub q_init: f64,
    /// Prioritised-sweeping backups (state updates) after each experience. Default 32.
    pub sweeps_per_step: usize,
    /// Smallest value change that is propagated to predecessors. Default 1e-4.
    pub sweep_threshold: f64,
    /// Convergence tolerance (max |dV|) of a full value-iteration solve. Default 1e-6.
    pub solve_tolerance: f64,
    /// Iteration limit of a full solve. Default 1000.
    pub solve_max_iterations: usize,
}

impl Default for LearningConfig {
    fn default() -> Self {
        LearningConfig {
            gamma: 0.99,
            lambda: 10.0,
            window: 5,
            update_window: 5,
            hold: 5,
            prior: Prior::default(),
            initial_modules: 2,
            max_modules: 2,
            new_module_threshold: 0.05,
            min_module_experiences: 8000,
            min_acting_experiences: 0,
            ties: Ties::Random,
            eval_epsilon: 0.0,
            exploration: Exploration::default(),
            q_init: 0.0,
            sweeps_per_step: 32,
            sweep_threshold: 1e-4,
            solve_tolerance: 1e-6,
            solve_max_iterations: 1000,
        }
    }
}

impl LearningConfig {
    /// The defaults with `modules` modules, all present from the start (1 = the monolithic
    /// baseline).
    pub fn with_modules(modules: usize) -> Self {
        LearningConfig { initial_modules: modules, max_modules: modules, ..Self::default() }
    }

    /// The monolithic baseline: one module.
    pub fn monolithic() -> Self {
        Self::with_modules(1)
    }

    /// The creation rule this project used until 2026-12-15 (ours; the reported baseline of
    /// issue 15's finding 2): one module at the start, another created when no module explains
    /// the recent steps, ties to the lowest index, and a module acts only from 2000 experiences.
    pub const CREATION_RULE: [&'static str; 3] = ["initial_modules=1", "ties=lowest", "min_acting_experiences=2000"];

    /// This configuration with `key=value` settings applied in order, e.g. `initial_modules=2`,
    /// `ties=random`, `prior.unseen=0.02` (see [`crate::settings::apply`]), then validated.
    pub fn with_overrides<S: AsRef<str>>(&self, settings: &[S]) -> Result<LearningConfig, LearningError> {
        let config = crate::settings::apply(self, settings)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), LearningError> {
        let check = |ok: bool, field: &'static str, rule: &'static str| if ok { Ok(()) } else { Err(LearningError::Config { field, rule }) };
        check(self.gamma > 0.0 && self.gamma < 1.0, "gamma", "must be in (0, 1)")?;
        check(self.lambda.is_finite() && self.lambda > 0.0, "lambda", "must be > 0")?;
        check(self.window >= 1 && self.window <= 1000, "window", "must be in 1..=1000")?;
        check(self.update_window >= 1 && self.update_window <= 1000, "update_window", "must be in 1..=1000")?;
        check(self.hold <= 100_000, "hold", "must be <= 100000")?;
        check(self.prior.unseen > 0.0 && self.prior.unseen < 1.0, "prior.unseen", "must be in (0, 1)")?;
        check(self.prior.pseudo_count > 0.0 && self.prior.pseudo_count.is_finite(), "prior.pseudo_count", "must be > 0")?;
        check(self.max_modules >= 1 && self.max_modules <= 8, "max_modules", "must be in 1..=8")?;
        check(self.initial_modules >= 1 && self.initial_modules <= self.max_modules, "initial_modules", "must be in 1..=max_modules")?;
        check((0.0..=1.0).contains(&self.new_module_threshold), "new_module_threshold", "must be in [0, 1]")?;
        match self.exploration {
            Exploration::EpsilonGreedy { epsilon } => check((0.0..=1.0).contains(&epsilon), "exploration.epsilon", "must be in [0, 1]")?,
            Exploration::Softmax { temperature } => check(temperature > 0.0 && temperature.is_finite(), "exploration.temperature", "must be > 0")?,
        }
        check((0.0..=1.0).contains(&self.eval_epsilon), "eval_epsilon", "must be in [0, 1]")?;
        check(self.q_init.is_finite(), "q_init", "must be finite")?;
        check(self.sweep_threshold >= 0.0, "sweep_threshold", "must be >= 0")?;
        check(self.solve_tolerance > 0.0, "solve_tolerance", "must be > 0")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_the_field() {
        assert!(LearningConfig::default().validate().is_ok());
        assert!(LearningConfig::monolithic().validate().is_ok());
        let bad = LearningConfig { gamma: 1.5, ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().starts_with("learning.gamma"));
        let bad = LearningConfig { initial_modules: 3, max_modules: 2, ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("initial_modules"));
        let bad = LearningConfig { exploration: Exploration::Softmax { temperature: 0.0 }, ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("temperature"));
    }

    #[test]
    fn settings_override_fields_and_bad_ones_are_named() {
        let c = LearningConfig::default().with_overrides(&["initial_modules=2", "ties=random", "prior.unseen = 0.02", "min_acting_experiences=0"]).unwrap();
        assert_eq!((c.initial_modules, c.ties, c.prior.unseen, c.min_acting_experiences), (2, Ties::Random, 0.02, 0));
        assert_eq!(c.gamma, LearningConfig::default().gamma, "other fields keep their values");
        let err = |s: &str| LearningConfig::default().with_overrides(&[s]).unwrap_err().to_string();
        assert!(err("windows=3").contains("unknown key `windows`"), "{}", err("windows=3"));
        assert!(err("ties=sometimes").contains("ties=sometimes"), "{}", err("ties=sometimes"));
        assert!(err("hold=-1").contains("hold=-1"));
        assert!(err("gamma").contains("KEY=VALUE"));
        assert!(err("gamma.x=1").contains("not a table"));
        assert!(err("initial_modules=5").contains("initial_modules"), "validated after applying");
    }
}
