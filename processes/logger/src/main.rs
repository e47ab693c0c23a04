//! `rivals-logger`: the recorder ([`rivals_nodes::LoggerNode`]) as a process: every sample of
//! every selected service of a run into one MCAP file. In a lockstep launch file it is
//! flow-controlled (`log/ack`), so nothing is lost; `--attach` records a running run best effort.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_nodes::{Compression, LoggerNode, LoggerOptions};

#[derive(Parser, Debug)]
#[command(about = "Rivals recorder: every sample of a run into one MCAP file")]
struct Args {
    /// Output file (default: $RIVALS_RUN_DIR/recording.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record only these services (comma-separated names; default: every run service).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Chunk compression: lz4, zstd (level 1: the smallest files) or none (the least CPU, the
    /// default).
    #[arg(long)]
    compression: Option<Compression>,
    /// Write uncompressed chunks (the same as `--compression none`).
    #[arg(long, conflicts_with = "compression")]
    no_compression: bool,
    /// Attached to a run that did not plan for a recorder: no flow control, best effort.
    #[arg(long)]
    attach: bool,
    /// Receive, check and acknowledge every sample but write none (the file holds no
    /// messages): measures what receiving alone costs a run.
    #[arg(long)]
    discard: bool,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let options = LoggerOptions {
        out: args.out,
        topics: args.topics,
        compression: if args.no_compression { Compression::None } else { args.compression.unwrap_or_default() },
        attach: args.attach,
        discard: args.discard,
    };
    rivals_bus::runner::main(LoggerNode::new(options), &args.runner)
}
