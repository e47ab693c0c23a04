//! `rivals-experiment` (also `rivals experiment`): runs the paper's experiments and writes the
//! report.

use std::process::ExitCode;

use clap::Parser;
use rivals_experiments::{ExperimentArgs, ExperimentError};

fn main() -> ExitCode {
    match rivals_experiments::run(&ExperimentArgs::parse()) {
        Ok(report) => {
            eprintln!("[rivals] report: {}", report.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if matches!(e, ExperimentError::Usage(_)) { 2 } else { 1 })
        }
    }
}
