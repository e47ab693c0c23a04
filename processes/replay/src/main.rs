//! `rivals-replay`: replay ([`rivals_nodes::ReplayNode`]) as a process: recorded samples
//! published into a fresh run in their original order, paced by consumers (`--pace-on`, lockstep)
//! or by the recorded clock (`--speed`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_nodes::{ReplayNode, ReplayOptions};

#[derive(Parser, Debug)]
#[command(about = "Rivals replay: recorded samples into a fresh run")]
struct Args {
    /// The recording.
    #[arg(long)]
    file: PathBuf,
    /// Services to replay (comma-separated; default: every sample service in the file).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Lockstep pacing: services whose delivery of frame k releases frame k+1.
    #[arg(long, value_delimiter = ',')]
    pace_on: Vec<String>,
    /// Follow the recorded clock, this many times faster (1 = as recorded).
    #[arg(long, conflicts_with = "pace_on")]
    speed: Option<f64>,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let options = ReplayOptions { file: args.file, topics: args.topics, pace_on: args.pace_on, speed: args.speed };
    rivals_bus::runner::main(ReplayNode::new(options), &args.runner)
}
