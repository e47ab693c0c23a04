//! `rivals-referee`: the referee ([`rivals_nodes::RefereeNode`]) as a process: the run's
//! `world/trial_events` from the percepts and from `rivals trial ...`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_nodes::{RefereeNode, RefereeRules};
use rivals_vision::SceneConfig;

#[derive(Parser, Debug)]
#[command(about = "Rivals referee: trials from the percepts and the operator")]
struct Args {
    /// Start trials by itself, this many frames after the last one ended; `off`: the operator
    /// starts every trial (`rivals trial start`).
    #[arg(long, value_parser = parse_gap, default_value = "off")]
    auto_start_gap: Gap,
    /// A trial that runs this many frames ends as a draw.
    #[arg(long, default_value_t = 300)]
    timeout_frames: u32,
    /// The interceptor touched the ball when its omni camera sees it this close, m.
    #[arg(long, default_value_t = 0.2)]
    touch_distance: f64,
    /// The ball reached a receiver when the passer sees it this far (m) ...
    #[arg(long, default_value_t = 1.2)]
    pass_distance: f64,
    /// ... within this bearing of the receiver (rad) ...
    #[arg(long, default_value_t = 0.2)]
    pass_bearing: f64,
    /// ... for this many frames in a row.
    #[arg(long, default_value_t = 3)]
    pass_frames: u32,
    /// Scene file (the omni camera model the percepts' distances are in).
    #[arg(long)]
    scene: Option<PathBuf>,
    #[command(flatten)]
    runner: RunnerArgs,
}

/// `--auto-start-gap`: frames, or off.
#[derive(Debug, Clone, Copy)]
struct Gap(Option<u32>);

fn parse_gap(s: &str) -> Result<Gap, String> {
    match s {
        "off" => Ok(Gap(None)),
        n => n.parse().map(|n| Gap(Some(n))).map_err(|_| format!("{s:?}: a number of frames, or off")),
    }
}

fn build(args: &Args) -> anyhow::Result<RefereeNode> {
    let scene = SceneConfig::load(args.scene.as_deref())?;
    for (name, v) in [("--touch-distance", args.touch_distance), ("--pass-distance", args.pass_distance), ("--pass-bearing", args.pass_bearing)] {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("{name} {v}: must be a number, 0 or more");
        }
    }
    if args.timeout_frames == 0 {
        anyhow::bail!("--timeout-frames 0: a trial needs at least one frame");
    }
    Ok(RefereeNode::new(RefereeRules {
        auto_start_gap: args.auto_start_gap.0,
        timeout_frames: args.timeout_frames,
        touch_distance: args.touch_distance,
        pass_distance: args.pass_distance,
        pass_bearing: args.pass_bearing,
        pass_frames: args.pass_frames.max(1),
        omni_half_radius_distance: scene.cameras.omni.half_radius_distance,
    }))
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    rivals_bus::runner::main(build(&args), &args.runner)
}
