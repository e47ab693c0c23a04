//! One launch from start to end: load and check the launch file, claim the run, create its
//! directory, watch its trials, supervise its processes, clean its shared memory, write what
//! it leaves behind. `rivals launch` and `rivals replay` are this function with arguments.

use std::path::{Path, PathBuf};

use rivals_bus::{RunContext, RunError};
use rivals_contract::{Outcome, topics};
use rivals_node::recovery;

use crate::launch_file::{self, LaunchError, Plan};
use crate::monitor::{Monitor, MonitorError, TrialLog, TrialResult};
use crate::results::{self, read_trials};
use crate::run_dir::{self, Manifest, RunDir, RunDirError, RunSummary};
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
    /// Continue this run directory (its launcher died) instead of starting a new run: the file,
    /// the overrides and the run id come from its manifest.
    pub resume: Option<PathBuf>,
    /// Clear an existing run directory of the same id first (otherwise it is refused).
    pub overwrite: bool,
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
    /// The run directory cannot be resumed.
    #[error("--resume {}: {message}", dir.display())]
    Resume {
        /// The run directory.
        dir: PathBuf,
        /// Why not.
        message: String,
    },
    /// A run directory with this id exists already.
    #[error("{}: a run with this id exists; pick another --run-id, pass --overwrite to replace it, or --resume it", .0.display())]
    Exists(PathBuf),
    /// The results of the run cannot be read.
    #[error(transparent)]
    Results(#[from] results::ResultsError),
}

impl SessionError {
    /// The launcher's exit code: 2 for bad input (file, id, directory), 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            SessionError::LaunchFile(_)
            | SessionError::RunId(RunError::InvalidRunId(_))
            | SessionError::RunDir(_)
            | SessionError::Resume { .. }
            | SessionError::Exists(_)
            | SessionError::RunId(RunError::Live { .. }) => 2,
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

/// A run about to start: new, or resumed from its directory.
struct Start {
    plan: Plan,
    run_id: String,
    dir: RunDir,
    resume: Option<u32>,
    log: TrialLog,
}

fn new_run(opts: &LaunchOptions) -> Result<Start, SessionError> {
    let plan = launch_file::load(&opts.file, &opts.overrides)?;
    let run_id = opts.run_id.clone().unwrap_or_else(run_dir::new_run_id);
    // Claim the run before anything of it exists, so a second launcher of the same id is
    // refused and a concurrent launcher's stale-run clean-up never takes it for a dead one.
    let ctx = RunContext::new(&run_id)?;
    ctx.claim(std::process::id())?;
    let path = opts.runs_dir.join(&run_id);
    let used = std::fs::read_dir(&path).is_ok_and(|mut d| d.next().is_some());
    if used && !opts.overwrite {
        ctx.remove_resources();
        return Err(SessionError::Exists(path));
    }
    if used {
        std::fs::remove_dir_all(&path).map_err(|source| RunDirError::Io { path: path.clone(), source })?;
    }
    let dir = RunDir::create(&opts.runs_dir, &run_id)?;
    ctx.note_run_dir(&dir.path)?;
    dir.write_manifest(&run_id, &plan, &opts.overrides)?;
    Ok(Start { plan, run_id, dir, resume: None, log: TrialLog::default() })
}

/// A run whose launcher died, continued from the last trial boundary its processes saved.
fn resumed_run(path: &Path) -> Result<Start, SessionError> {
    let refuse = |message: String| SessionError::Resume { dir: path.to_path_buf(), message };
    let manifest = Manifest::read(path)?;
    let ctx = RunContext::new(&manifest.run_id)?;
    ctx.claim(std::process::id())?;
    ctx.note_run_dir(path)?;
    if RunSummary::read(path).is_ok_and(|s| s.succeeded()) {
        return Err(refuse("the run already finished".into()));
    }
    let plan = launch_file::load(Path::new(&manifest.launch_file), &manifest.overrides)?;
    if plan.resolved.to_toml() != manifest.launch.to_toml() {
        return Err(refuse(format!("{} changed since the run started; resuming needs the same launch file", manifest.launch_file)));
    }
    let trial = recovery::resume_point(path).ok_or_else(|| refuse("no recovery state (recovery_every = 0, or no process saved one)".into()))?;
    let mut log = TrialLog::default();
    for row in read_trials(path)?.into_iter().filter(|r| r.trial <= trial) {
        let outcome = Outcome::from_name(&row.outcome).ok_or_else(|| refuse(format!("trials.csv: trial {} has the outcome {:?}", row.trial, row.outcome)))?;
        let receiver = match row.receiver.as_str() {
            "left" => Some(0),
            "right" => Some(1),
            _ => None,
        };
        log.trials.push(TrialResult { trial: row.trial, outcome, frames: row.frames, receiver });
    }
    if log.trials.len() != trial as usize {
        return Err(refuse(format!("trials.csv holds {} of the {trial} trials before the last boundary", log.trials.len())));
    }
    recovery::forget_after(path, trial);
    Ok(Start { plan, run_id: manifest.run_id, dir: RunDir { path: path.to_path_buf() }, resume: Some(trial), log })
}

/// Launches the file (or resumes the run directory) and supervises the run to its end.
pub fn launch(opts: &LaunchOptions) -> Result<Finished, SessionError> {
    // Everything the run creates (shared memory, sockets, its directory) is private to the
    // user; children inherit the mask. iceoryx2 itself creates one segment world-writable.
    // SAFETY: umask(2) only sets this process's file-creation mask.
    unsafe { libc::umask(0o077) };
    let stale = rivals_bus::clean_stale_runs();
    if !stale.is_empty() {
        tracing::info!("removed leftovers of {} crashed run(s)", stale.len());
    }
    let Start { plan, run_id, dir, resume, log } = match &opts.resume {
        None => new_run(opts)?,
        Some(path) => resumed_run(path)?,
    };
    let ctx = RunContext::new(&run_id)?;
    if !opts.quiet {
        let from = resume.map_or(String::new(), |k| format!(", resumed after trial {k}"));
        eprintln!("[rivals] run {run_id}: {} processes, {} mode, seed {}{from} -> {}", plan.processes.len(), plan.run.mode, plan.run.seed, dir.path.display());
    }
    // Watch the trials if some process announces them.
    let events = topics::TRIAL_EVENTS.name;
    let monitor = if plan.processes.iter().any(|p| p.publishes.iter().any(|t| t == events)) {
        match Monitor::start(&ctx, plan.run.trials, !opts.quiet, Some(dir.path.join("trials.csv")), log) {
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
    let supervised = supervisor::run(&plan, &ctx, &dir, opts.quiet, &observers, resume, &mut on_rewind);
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
