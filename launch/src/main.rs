//! `rivals`: launch runs and work with them. A thin shell: the command line is parsed in
//! [`commands`], the launcher itself is the `rivals` library.

mod commands;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    rivals_bus::init_logging();
    commands::run(commands::Cli::parse())
}
