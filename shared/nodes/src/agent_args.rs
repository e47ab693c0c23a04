//! The agent process's arguments ([`AgentArgs`]): which robot, what drives it, and the learner's
//! settings. `rivals-agent` parses them and hands the node to the runner.

use std::path::PathBuf;

use clap::builder::PossibleValuesParser;
use rivals_contract::Agent;
use rivals_node::NodeError;
use rivals_policy::{ActionSet, Policy};

use crate::agent::{AgentNode, AgentOptions};

/// Everything `rivals-agent` takes besides the runner's arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct AgentArgs {
    /// Which robot this process drives: passer or interceptor.
    #[arg(long)]
    pub role: Agent,
    /// What drives it (`schedule`: right for trials 1-250, left for 251-500, random after;
    /// `alternate`: left for `--period` trials, then right, ...).
    #[arg(long, default_value = "learn", value_parser = PossibleValuesParser::new(Policy::NAMES))]
    pub policy: String,
    /// Action set of the learner (macro: ball-gazing macro actions; primitive: 27 velocities, passer only).
    #[arg(long, default_value = "macro", value_parser = PossibleValuesParser::new(ActionSet::NAMES))]
    pub actions: String,
    /// Largest number of learning modules (1 = monolithic).
    #[arg(long, default_value_t = 2)]
    pub modules: usize,
    /// Evaluation: freeze learning and exploration.
    #[arg(long)]
    pub eval: bool,
    /// Trials per side of `--policy alternate` (left first).
    #[arg(long, default_value_t = 10)]
    pub period: u32,
    /// Modules allowed to act, e.g. `0` or `0,1` (default: all).
    #[arg(long, value_delimiter = ',')]
    pub use_modules: Vec<usize>,
    /// Continue from this checkpoint.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Save a checkpoint every N trials (and always at the end), 0 = only at the end.
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u32,
    /// Longest a macro action lasts before it is re-chosen, frames.
    #[arg(long, default_value_t = 60)]
    pub max_macro_frames: u32,
    /// A learning setting KEY=VALUE over the defaults (repeatable), e.g.
    /// `min_acting_experiences=300`, `initial_modules=2`, `ties=random`, `prior.unseen=0.02`.
    #[arg(long, value_name = "KEY=VALUE")]
    pub learning: Vec<String>,
    /// A task setting KEY=VALUE (repeatable): `passer_draw_reward=-0.5`, `aimed_approach=false`.
    #[arg(long, value_name = "KEY=VALUE")]
    pub task: Vec<String>,
    /// Also write every decision to `$RIVALS_RUN_DIR/agents/<agent>.decisions.csv`.
    #[arg(long)]
    pub trace: bool,
}

impl AgentArgs {
    /// The agent these arguments describe.
    pub fn node(self) -> Result<AgentNode, NodeError> {
        // The parsers above admit only known names; a library caller may pass others.
        let policy = Policy::from_name(&self.policy, self.period).ok_or_else(|| NodeError::logic(format!("--policy {:?}: use one of {:?}", self.policy, Policy::NAMES)))?;
        let actions = ActionSet::from_name(&self.actions).ok_or_else(|| NodeError::logic(format!("--actions {:?}: use one of {:?}", self.actions, ActionSet::NAMES)))?;
        let a = self;
        let options = AgentOptions {
            actions,
            modules: a.modules,
            eval: a.eval,
            use_modules: a.use_modules,
            resume: a.resume,
            checkpoint_every: a.checkpoint_every,
            max_macro_frames: a.max_macro_frames,
            trace: a.trace,
            learning: a.learning,
            task: a.task,
            ..AgentOptions::new(a.role, policy)
        };
        Ok(AgentNode::new(options))
    }
}
