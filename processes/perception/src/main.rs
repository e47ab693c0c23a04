//! `rivals-perception`: perception ([`rivals_nodes::PerceptionNode`]) as a process. Each agent's
//! front + omni camera frames of a frame become one percept; learners see the world only
//! through these.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_contract::Agent;
use rivals_nodes::PerceptionNode;
use rivals_vision::SceneConfig;

#[derive(Parser, Debug)]
#[command(about = "Rivals perception")]
struct Args {
    /// Scene file (the camera models must match the simulator's or the real cameras').
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Perceive only this agent's cameras (repeatable; default: both). One perception process
    /// per robot can then run on its robot's core (`cpus` in the launch file).
    #[arg(long = "agent")]
    agents: Vec<Agent>,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let agents = if args.agents.is_empty() { Agent::ALL } else { &args.agents };
    rivals_bus::runner::main(SceneConfig::load(args.scene.as_deref()).map(|cfg| PerceptionNode::for_agents(cfg, agents)), &args.runner)
}
