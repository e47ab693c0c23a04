//! `rivals-experiment` (also `rivals experiment`): runs the paper's experiments and writes the
//! report; `plan` writes them as command lines for a scheduler, `report DIR` reads them back.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rivals_experiments::{ExperimentArgs, ExperimentError, plan};

/// `rivals experiment report DIR`.
#[derive(Parser, Debug)]
#[command(name = "rivals experiment report", about = "Build the report of a plan from the run directories in DIR/runs (copied back from any host).")]
struct ReportArgs {
    /// The plan directory (`rivals experiment plan ... --out DIR`).
    dir: PathBuf,
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    let result = match argv.get(1).map(String::as_str) {
        Some("plan") => {
            let given = &argv[2..];
            let args = ExperimentArgs::parse_from(std::iter::once("rivals experiment plan".to_string()).chain(given.iter().cloned()));
            plan::plan(&args, given).map(|dir| {
                eprintln!("[rivals] plan: {}/stage-1.txt, then stage-2.txt (run each line in {}; e.g. `cd {} && parallel -j2 < stage-1.txt && parallel -j2 < stage-2.txt`), then `rivals experiment report {}`", dir.display(), dir.display(), dir.display(), dir.display());
                ("plan", dir.join(plan::PLAN_FILE))
            })
        }
        Some("report") => plan::report(&ReportArgs::parse_from(argv[1..].iter().cloned()).dir).map(|p| ("report", p)),
        _ => rivals_experiments::run(&ExperimentArgs::parse()).map(|p| ("report", p)),
    };
    match result {
        Ok((what, path)) => {
            eprintln!("[rivals] {what}: {}", path.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if matches!(e, ExperimentError::Usage(_)) { 2 } else { 1 })
        }
    }
}
