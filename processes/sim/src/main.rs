//! `rivals-sim`: the world simulator ([`rivals_nodes::SimNode`]) as a process. Publishes the
//! ground truth, trial events and the front and omni camera frames of the agents it draws
//! (`--render`; `rivals-render` draws the others'); steps the world on both agents' commands,
//! in lockstep or at the run's realtime rate.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use clap::builder::PossibleValuesParser;
use rivals_bus::RunnerArgs;
use rivals_contract::Agent;
use rivals_nodes::{SimNode, SimOptions};
use rivals_vision::SceneConfig;
use rivals_world::PassSuccess;

#[derive(Parser, Debug)]
#[command(about = "Rivals world simulator")]
struct Args {
    /// Scene file (`[world]`, `[cameras.*]`); defaults if absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Trials to run (default: the run's).
    #[arg(long)]
    trials: Option<u32>,
    /// Seed (default: the run's).
    #[arg(long)]
    seed: Option<u64>,
    /// When the passer succeeds (overrides the scene's `world.pass_success`): `receiver` (the
    /// ball reaches a receiver) or `kick` (kicked without interception, the paper's Fig. 8).
    #[arg(long, value_parser = PossibleValuesParser::new(PassSuccess::NAMES))]
    pass_success: Option<String>,
    /// Stop the run after this many frames (the trial in progress is cut; 0 = no limit).
    #[arg(long, default_value_t = 0)]
    frames: u64,
    /// Draw only this agent's cameras (repeatable; default: both). The others' camera frames
    /// must come from `rivals-render` processes, which draw them from the ground truth.
    #[arg(long = "render", conflicts_with = "no_render")]
    render: Vec<Agent>,
    /// Draw no cameras at all: every camera frame comes from `rivals-render` processes.
    #[arg(long)]
    no_render: bool,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let node = SceneConfig::load(args.scene.as_deref()).map(|mut cfg| {
        // The parser admits only known names.
        if let Some(rule) = args.pass_success.as_deref().and_then(PassSuccess::from_name) {
            cfg.world.pass_success = rule;
        }
        let render = match (args.no_render, args.render.is_empty()) {
            (true, _) => Vec::new(),
            (false, true) => Agent::ALL.to_vec(),
            (false, false) => args.render.clone(),
        };
        SimNode::new(cfg, SimOptions { trials: args.trials, seed: args.seed, frames: args.frames, render })
    });
    rivals_bus::runner::main(node, &args.runner)
}
