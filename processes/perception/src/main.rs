//! `rivals-perception`: perception ([`rivals_nodes::PerceptionNode`]) as a process. Each agent's
//! front + omni camera frames of a frame become one percept; learners see the world only
//! through these.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_nodes::PerceptionNode;
use rivals_vision::SceneConfig;

#[derive(Parser, Debug)]
#[command(about = "Rivals perception")]
struct Args {
    /// Scene file (the camera models must match the simulator's or the real cameras').
    #[arg(long)]
    scene: Option<PathBuf>,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    rivals_bus::runner::main(SceneConfig::load(args.scene.as_deref()).map(PerceptionNode::new), &args.runner)
}
