//! `rivals-agent`: one agent ([`rivals_nodes::AgentNode`]) as a process: the learner (the
//! multi-module learning system, macro or primitive actions) or a scripted behaviour
//! (`approach`, `pass-left|right|random`, `block-left|right`, `random`, `schedule`,
//! `alternate`, `still`). With `--perceive` it also runs the robot's perception, in one thread
//! before the agent (a lane), and with `--render` also draws the robot's simulated cameras.

use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_nodes::AgentArgs;

#[derive(Parser, Debug)]
#[command(about = "Rivals agent: learner or scripted opponent")]
struct Args {
    #[command(flatten)]
    agent: AgentArgs,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.agent.render {
        rivals_bus::runner::main(args.agent.drawn_lane(), &args.runner)
    } else if args.agent.perceive {
        rivals_bus::runner::main(args.agent.lane(), &args.runner)
    } else {
        rivals_bus::runner::main(args.agent.node(), &args.runner)
    }
}
