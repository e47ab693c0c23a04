//! `rivals-view`: the live view ([`rivals_view::ViewNode`]) as a process: a running run served
//! to the Foxglove app over the Foxglove WebSocket protocol. In a launch file it is one more
//! subscriber; `rivals view --run ID` attaches it to a running run.

use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_view::{ViewNode, ViewOptions};

#[derive(Parser, Debug)]
#[command(about = "Rivals live view for Foxglove")]
struct Args {
    /// Services to serve (comma-separated; default: cameras, percepts, commands, trial events).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port (0: any free one, printed at start).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Camera frames per second and camera at most.
    #[arg(long, default_value_t = 30.0)]
    max_image_hz: f64,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let a = Args::parse();
    let options = ViewOptions { topics: a.topics, host: a.host, port: a.port, max_image_hz: a.max_image_hz };
    rivals_bus::runner::main(ViewNode::new(options), &a.runner)
}
