//! `rivals-render`: simulated cameras ([`rivals_nodes::RenderNode`]) as a process. Draws the
//! front and omni camera frames of the agents it is given from each ground truth sample of
//! `rivals-sim --render ...`, so a robot's frames are drawn on its own core, beside its
//! perception, and both robots' frames in parallel.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_contract::Agent;
use rivals_nodes::RenderNode;
use rivals_vision::SceneConfig;

#[derive(Parser, Debug)]
#[command(about = "Rivals simulated cameras")]
struct Args {
    /// Scene file (its camera models must match the simulator's).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Draw this agent's cameras (repeatable, at least one).
    #[arg(long = "agent", required = true)]
    agents: Vec<Agent>,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let node = SceneConfig::load(args.scene.as_deref()).map_err(|e| e.to_string()).and_then(|cfg| RenderNode::new(cfg, &args.agents).map_err(|e| e.to_string()));
    rivals_bus::runner::main(node, &args.runner)
}
