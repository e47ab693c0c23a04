//! `rivals-agent`: one agent ([`rivals_nodes::AgentNode`]) as a process: the learner (the
//! multi-module learning system, macro or primitive actions) or a scripted behaviour
//! (`approach`, `pass-left|right|random`, `block-left|right`, `random`, `schedule`,
//! `alternate`, `still`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use clap::builder::PossibleValuesParser;
use rivals_bus::RunnerArgs;
use rivals_contract::Agent;
use rivals_nodes::{AgentNode, AgentOptions};
use rivals_policy::{ActionSet, Policy};

#[derive(Parser, Debug)]
#[command(about = "Rivals agent: learner or scripted opponent")]
struct Args {
    /// Which robot this process drives: passer or interceptor.
    #[arg(long)]
    role: Agent,
    /// What drives it (`schedule`: right for trials 1-250, left for 251-500, random after;
    /// `alternate`: left for `--period` trials, then right, ...).
    #[arg(long, default_value = "learn", value_parser = PossibleValuesParser::new(Policy::NAMES))]
    policy: String,
    /// Action set of the learner (macro: ball-gazing macro actions; primitive: 27 velocities, passer only).
    #[arg(long, default_value = "macro", value_parser = PossibleValuesParser::new(ActionSet::NAMES))]
    actions: String,
    /// Largest number of learning modules (1 = monolithic).
    #[arg(long, default_value_t = 2)]
    modules: usize,
    /// Evaluation: freeze learning and exploration.
    #[arg(long)]
    eval: bool,
    /// Trials per side of `--policy alternate` (left first).
    #[arg(long, default_value_t = 10)]
    period: u32,
    /// Modules allowed to act, e.g. `0` or `0,1` (default: all).
    #[arg(long, value_delimiter = ',')]
    use_modules: Vec<usize>,
    /// Continue from this checkpoint.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Save a checkpoint every N trials (and always at the end), 0 = only at the end.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: u32,
    /// Longest a macro action lasts before it is re-chosen, frames.
    #[arg(long, default_value_t = 60)]
    max_macro_frames: u32,
    /// A learning setting KEY=VALUE over the defaults (repeatable), e.g.
    /// `min_acting_experiences=300`, `initial_modules=2`, `ties=random`, `prior.unseen=0.02`.
    #[arg(long, value_name = "KEY=VALUE")]
    learning: Vec<String>,
    /// A task setting KEY=VALUE (repeatable): `passer_draw_reward=-0.5`, `aimed_approach=false`.
    #[arg(long, value_name = "KEY=VALUE")]
    task: Vec<String>,
    /// Also write every decision to `$RIVALS_RUN_DIR/agents/<agent>.decisions.csv`.
    #[arg(long)]
    trace: bool,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let a = Args::parse();
    // The parsers above admit only known names.
    let (policy, actions) = (Policy::from_name(&a.policy, a.period), ActionSet::from_name(&a.actions));
    let (Some(policy), Some(actions)) = (policy, actions) else { return ExitCode::from(2) };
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
    rivals_bus::run(AgentNode::new(options), &a.runner)
}
