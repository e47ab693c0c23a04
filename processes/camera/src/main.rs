//! `rivals-camera`: one camera ([`rivals_nodes::CameraNode`]) as a process. Reads a V4L2 device
//! (`--device`) or a directory of raw frames (`--dir`, the same decode path), and publishes
//! `camera/<agent>/<camera>`. Outside a run it records raw frames (`--record-raw DIR
//! --frames N`) or synthesizes an emulated robot's four cameras (`--synthesize DIR`).

use std::process::ExitCode;

use clap::Parser;
use rivals_bus::{RunnerArgs, Settings};
use rivals_nodes::CameraArgs;

#[derive(Parser, Debug)]
#[command(about = "Rivals camera: a V4L2 camera or a directory of raw frames as a robot's camera")]
struct Args {
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let in_run = std::env::var_os(Settings::RUN_ID).is_some() || args.runner.ports;
    match args.camera.offline(in_run) {
        Some(Ok(line)) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Some(Err(e)) => {
            eprintln!("rivals-camera: {e}");
            ExitCode::FAILURE
        }
        None => rivals_bus::runner::main(args.camera.node(), &args.runner),
    }
}
