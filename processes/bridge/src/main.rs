//! `rivals-bridge`: selected services of a run forwarded to and from another host over Zenoh
//! ([`rivals_bridge::BridgeNode`]). One per host of a split run; the launch file says which
//! services go out and which come in.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use rivals_bridge::{BridgeNode, BridgeOptions, Endpoints};
use rivals_bus::RunnerArgs;

#[derive(Parser, Debug)]
#[command(about = "Rivals bridge: services of a run to and from another host, over Zenoh")]
struct Args {
    /// This side's name (the remote's `--remote`).
    #[arg(long)]
    side: String,
    /// The remote side's name (its `--side`).
    #[arg(long)]
    remote: String,
    /// Local services sent to the remote (comma-separated).
    #[arg(long = "out", value_delimiter = ',')]
    outgoing: Vec<String>,
    /// Remote services published here (comma-separated).
    #[arg(long = "in", value_delimiter = ',')]
    incoming: Vec<String>,
    /// Name of the link (keys `rivals/<link>/<topic>`); default: the run id.
    #[arg(long)]
    link: Option<String>,
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint of the remote, e.g. `tcp/robot.local:7447` (repeatable; retried).
    #[arg(long)]
    connect: Vec<String>,
    /// Also find the remote by Zenoh's multicast scouting.
    #[arg(long)]
    scout: bool,
    /// A remote silent this long is gone (Zenoh's lease), ms.
    #[arg(long, default_value_t = 2000)]
    lease_ms: u64,
    /// How long to wait for the remote at start, s (less than a lockstep source's
    /// `--stall-timeout-s`, so a missing remote is named rather than its missing samples).
    #[arg(long, default_value_t = 25.0)]
    connect_timeout_s: f64,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let a = Args::parse();
    let connect_timeout = Duration::try_from_secs_f64(a.connect_timeout_s).map_err(|e| format!("--connect-timeout-s {}: {e}", a.connect_timeout_s));
    let node = connect_timeout.and_then(|connect_timeout| {
        let endpoints = Endpoints { listen: a.listen, connect: a.connect, scout: a.scout, lease: Duration::from_millis(a.lease_ms) };
        let options = BridgeOptions { side: a.side, remote: a.remote, outgoing: a.outgoing, incoming: a.incoming, link: a.link, endpoints, connect_timeout };
        BridgeNode::new(options).map_err(|e| e.to_string())
    });
    rivals_bus::runner::main(node, &a.runner)
}
