//! `rivals-motors`: one robot's motor driver ([`rivals_nodes::MotorsNode`]) as a process:
//! `command/<agent>` to Dynamixel servos through the drive file's kinematics and the safety
//! gate; what was sent on `motors/<agent>`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_contract::Agent;
use rivals_drive::dynamixel::DynamixelBoard;
use rivals_drive::{DriveConfig, DriveError, MotorBoard};
use rivals_nodes::MotorsNode;

#[derive(Parser, Debug)]
#[command(about = "Rivals motors: a robot's velocity commands to its wheel servos, safely")]
struct Args {
    /// Whose wheels: passer or interceptor.
    #[arg(long, default_value = "passer")]
    agent: Agent,
    /// Drive file (TOML): kinematics, limits, watchdog, servos (see launch/drives/).
    #[arg(long)]
    drive: PathBuf,
    /// Serial port, overriding the drive file's `dynamixel.port`.
    #[arg(long)]
    port: Option<PathBuf>,
    /// Wait this long for the serial port to appear (a USB adapter, an emulator starting).
    #[arg(long, default_value_t = 5.0)]
    port_wait_s: f64,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn build(args: &Args) -> anyhow::Result<MotorsNode> {
    let mut config = DriveConfig::load(&args.drive)?;
    if let Some(port) = &args.port {
        config.dynamixel.port = port.clone();
    }
    if !(args.port_wait_s.is_finite() && args.port_wait_s >= 0.0) {
        anyhow::bail!("--port-wait-s {}: must be a number of seconds, 0 or more", args.port_wait_s);
    }
    let wait = Duration::from_secs_f64(args.port_wait_s);
    let open = Box::new(move |config: &DriveConfig| -> Result<Box<dyn MotorBoard>, DriveError> {
        let until = Instant::now() + wait;
        // The port may appear a moment after us (hot-plugged adapter, emulator); poll its path.
        while !config.dynamixel.port.exists() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(Box::new(DynamixelBoard::open(config.dynamixel.clone())?))
    });
    Ok(MotorsNode::new(args.agent, config, open))
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    rivals_bus::runner::main(build(&args), &args.runner)
}
