//! One launch from start to end: load and check the launch file, claim the run, create its
//! directory, watch its trials, supervise its processes, clean its shared memory, write what
//! it leaves behind. `rivals launch` and `rivals replay` are this function with arguments.

use std::path::PathBuf;

use rivals_bus::{RunContext, RunError};
use rivals_contract::topics;

use crate::launch_file::{self, LaunchError, Plan};
use crate::monitor::{Monitor, MonitorError};
use crate::results;
use crate::run_dir::{self, RunDir, RunDirError, RunSummary};
use crate::supervisor::{self, RunOutcome};

/// What to launch and where.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The launch file.
    pub file: PathBuf,
    /// `--set key=value` overrides, in order.
    pub overrides: Vec<String>,
    /// Directory receiving `<run-id>/`.
    pub runs_dir: PathBuf,
    /// The run id; a fresh one if `None`.
    pub run_id: Option<String>,
    /// No echo of process output and no progress on the terminal.
    pub quiet: bool,
}

/// Why a launch did not get to run its processes, or could not finish its bookkeeping.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The launch file or an override is wrong.
    #[error(transparent)]
    LaunchFile(#[from] LaunchError),
    /// The run id is invalid or the run cannot be claimed.
    #[error("run id: {0}")]
    RunId(#[from] RunError),
    /// The run directory cannot be written.
    #[error("run directory: {0}")]
    RunDir(#[from] RunDirError),
    /// The trials cannot be watched.
    #[error(transparent)]
    Monitor(#[from] MonitorError),
    /// The supervisor could not set up signal handling.
    #[error("supervisor: {0}")]
    Supervisor(std::io::Error),
}

impl SessionError {
    /// The launcher's exit code: 2 for bad input (file, id, directory), 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            SessionError::LaunchFile(_) | SessionError::RunId(RunError::InvalidRunId(_)) | SessionError::RunDir(_) => 2,
            _ => 1,
        }
    }
}

/// A run that was started and has ended.
#[derive(Debug)]
pub struct Finished {
    /// Its id.
    pub run_id: String,
    /// Its directory.
    pub dir: RunDir,
    /// How it ended.
    pub outcome: RunOutcome,
    /// What was written to `summary.toml`.
    pub summary: RunSummary,
    /// Results that could not be written (the run itself is not failed by it).
    pub results_error: Option<String>,
}

/// Checks a launch file and its overrides; starts nothing.
pub fn check(file: &std::path::Path, overrides: &[String]) -> Result<Plan, LaunchError> {
    launch_file::load(file, overrides)
}

/// Launches the file and supervises the run to its end.
pub fn launch(opts: &LaunchOptions) -> Result<Finished, SessionError> {
    let plan = launch_file::load(&opts.file, &opts.overrides)?;
    let stale = rivals_bus::clean_stale_runs();
    if !stale.is_empty() {
        tracing::info!("removed leftovers of {} crashed run(s)", stale.len());
    }
    let run_id = opts.run_id.clone().unwrap_or_else(run_dir::new_run_id);
    let ctx = RunContext::new(&run_id)?;
    let dir = RunDir::create(&opts.runs_dir, &run_id)?;
    dir.write_manifest(&run_id, &plan, &opts.overrides)?;
    if !opts.quiet {
        eprintln!("[rivals] run {run_id}: {} processes, {} mode, seed {} -> {}", plan.processes.len(), plan.run.mode, plan.run.seed, dir.path.display());
    }
    // Claim the run before anything of it exists in shared memory, so a concurrent launcher's
    // stale-run clean-up never takes it for the leftovers of a dead one.
    ctx.write_owner(std::process::id())?;
    // Watch the trials if some process announces them.
    let events = topics::TRIAL_EVENTS.name;
    let monitor = if plan.processes.iter().any(|p| p.publishes.iter().any(|t| t == events)) {
        match Monitor::start(&ctx, plan.run.trials, !opts.quiet) {
            Ok(m) => Some(m),
            Err(e) => {
                ctx.remove_resources();
                return Err(e.into());
            }
        }
    } else {
        None
    };
    let observers: Vec<&str> = if monitor.is_some() { vec![events] } else { Vec::new() };
    let mut on_rewind = |trial: u32| match &monitor {
        Some(m) => m.rewind(trial).map_err(std::io::Error::other),
        None => Ok(()),
    };
    let supervised = supervisor::run(&plan, &ctx, &dir, opts.quiet, &observers, &mut on_rewind);
    let trial_log = monitor.map(Monitor::finish);
    let removed = ctx.remove_resources();
    tracing::debug!("removed {removed} shared-memory entries of run {run_id}");
    let (outcome, mut summary) = supervised.map_err(SessionError::Supervisor)?;
    let mut results_error = None;
    match trial_log {
        Some(Ok(log)) if !log.trials.is_empty() => {
            let title = format!("run {run_id}, seed {}", plan.run.seed);
            match results::write(&dir.path, &log, &title) {
                Ok(r) => summary.results = Some(r),
                Err(e) => results_error = Some(format!("cannot write the results: {e}")),
            }
        }
        Some(Err(e)) => results_error = Some(e.to_string()),
        _ => {}
    }
    dir.write_summary(&summary)?;
    Ok(Finished { run_id, dir, outcome, summary, results_error })
}

/// The one-line report of a run's results, for the terminal.
pub fn results_line(finished: &Finished) -> Option<String> {
    let r = finished.summary.results.as_ref()?;
    Some(format!(
        "{} trials: passer {} interceptor {} draw {}; last {}: passer {:.0}% interceptor {:.0}% draw {:.0}%; curve: {}",
        r.trials,
        r.passer_successes,
        r.interceptor_successes,
        r.draws,
        r.last_window,
        100.0 * r.last.passer,
        100.0 * r.last.interceptor,
        100.0 * r.last.draw,
        finished.dir.path.join("learning_curve.png").display()
    ))
}
