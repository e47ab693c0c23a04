//! `rivals`: launch runs and work with them.

mod experiment;
mod foxglove;
mod inspect;
mod launch_file;
mod log_tools;
mod monitor;
mod plot;
mod results;
mod run_dir;
mod supervisor;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Rivals: simultaneous multi-agent learning on a zero-copy shared-memory runtime.
#[derive(Parser, Debug)]
#[command(name = "rivals", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Validate a launch file, then start its processes and supervise the run.
    Launch(LaunchArgs),
    /// Validate a launch file and print the process graph; start nothing.
    Check(LaunchArgs),
    /// Remove shared memory and files left by runs whose launcher is gone.
    Clean,
    /// Inspect a recording (MCAP): info, echo, export, plot.
    #[command(subcommand)]
    Log(log_tools::LogCmd),
    /// Replay a recording into a fresh run of the consumers of a launch file.
    Replay(ReplayArgs),
    /// Live introspection of a running run: topics, echo, hz, latency.
    #[command(flatten)]
    Inspect(inspect::InspectCmd),
    /// Record a running run: attach the recorder to its services until the run ends.
    Record(RecordArgs),
    /// Run the paper's experiments on the multi-process system: CSV, PNG and a markdown report.
    Experiment(experiment::ExperimentArgs),
}

#[derive(clap::Args, Debug)]
struct LaunchArgs {
    /// The launch file (TOML).
    file: PathBuf,
    /// Override a setting: `run.seed=3`, `process.sim.args=["--x"]` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Directory that receives `<run-id>/` (manifest, logs, results).
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Run id (default: UTC time + random suffix). `[a-z0-9-]{1,32}`.
    #[arg(long)]
    run_id: Option<String>,
    /// Do not echo process output to the terminal (it is still in the run's logs).
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args, Debug)]
struct RecordArgs {
    /// The run id (see `runs/`).
    #[arg(long)]
    run: String,
    /// Output file (default: runs/<run-id>/recording.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Directory holding the run directories.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Only these services (comma-separated).
    #[arg(long)]
    topics: Option<String>,
}

#[derive(clap::Args, Debug)]
struct ReplayArgs {
    /// The recording.
    file: PathBuf,
    /// Launch file with the consumers (e.g. `launch/replay-perception.toml`); the replayer is
    /// added to it as the process `replay`.
    #[arg(long)]
    into: PathBuf,
    /// Services to replay (comma-separated; default: all in the file).
    #[arg(long)]
    topics: Option<String>,
    /// Follow the recorded clock, X times faster.
    #[arg(long, conflicts_with_all = ["as_fast_as_possible", "pace_on"])]
    speed: Option<f64>,
    /// Publish without pacing (consumers may drop samples).
    #[arg(long)]
    as_fast_as_possible: bool,
    /// Lockstep pacing: frame k+1 goes out once these consumer outputs delivered frame k
    /// (e.g. `percept/passer,percept/interceptor`). One of --pace-on, --speed and
    /// --as-fast-as-possible is required.
    #[arg(long)]
    pace_on: Option<String>,
    /// Directory that receives `<run-id>/`.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Run id.
    #[arg(long)]
    run_id: Option<String>,
}

/// `rivals replay FILE --into LAUNCH`: the launch file plus a replayer process, launched.
fn replay(args: ReplayArgs) -> ExitCode {
    let text = match std::fs::read_to_string(&args.into) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: --into {}: {e}", args.into.display());
            return ExitCode::from(2);
        }
    };
    let file = std::fs::canonicalize(&args.file).unwrap_or(args.file.clone());
    let mut replay_args = vec!["--file".to_string(), file.display().to_string()];
    if let Some(t) = &args.topics {
        replay_args.extend(["--topics".into(), t.clone()]);
    }
    match (args.speed, args.as_fast_as_possible, &args.pace_on) {
        (Some(x), _, _) => replay_args.extend(["--speed".into(), x.to_string()]),
        (None, true, _) => {}
        (None, false, Some(p)) => replay_args.extend(["--pace-on".into(), p.clone()]),
        (None, false, None) => {
            eprintln!("error: give --pace-on TOPICS (lockstep), --speed X or --as-fast-as-possible");
            return ExitCode::from(2);
        }
    }
    let quoted: Vec<String> = replay_args.iter().map(|a| format!("{a:?}")).collect();
    let combined = format!("{text}
[[process]]
name = \"replay\"
exe = \"rivals-replay\"
args = [{}]
", quoted.join(", "));
    let dir = args.into.parent().unwrap_or(std::path::Path::new("."));
    let tmp = dir.join(format!(".replay-{}.toml", std::process::id()));
    if let Err(e) = std::fs::write(&tmp, combined) {
        eprintln!("error: {}: {e}", tmp.display());
        return ExitCode::FAILURE;
    }
    let code = launch(LaunchArgs { file: tmp.clone(), set: Vec::new(), runs_dir: args.runs_dir, run_id: args.run_id, quiet: false }, true);
    let _ = std::fs::remove_file(&tmp);
    code
}

/// `rivals record --run ID`: starts `rivals-logger --attach` on that run's services.
fn record(args: RecordArgs) -> ExitCode {
    let ctx = match rivals_bus::RunContext::new(&args.run) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: --run: {e}");
            return ExitCode::from(2);
        }
    };
    if ctx.shm_entries().is_empty() {
        eprintln!("error: --run {}: no running run with that id (no shared memory of it)", args.run);
        return ExitCode::from(2);
    }
    let exe = std::env::current_exe().ok().and_then(|e| e.parent().map(|d| d.join("rivals-logger"))).filter(|p| p.exists());
    let Some(exe) = exe else {
        eprintln!("error: rivals-logger not found next to rivals; build it with `cargo build --release`");
        return ExitCode::FAILURE;
    };
    let out = args.out.unwrap_or_else(|| args.runs_dir.join(&args.run).join("recording.mcap"));
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("--attach").arg("--out").arg(&out).env(rivals_bus::Settings::RUN_ID, &args.run);
    if let Some(t) = &args.topics {
        cmd.arg("--topics").arg(t);
    }
    match cmd.status() {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => ExitCode::from(s.code().unwrap_or(1) as u8),
        Err(e) => {
            eprintln!("error: cannot start rivals-logger: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let cli = Cli::parse();
    match cli.command {
        Cmd::Launch(args) => launch(args, true),
        Cmd::Check(args) => launch(args, false),
        Cmd::Experiment(args) => experiment::main(args),
        Cmd::Log(cmd) => log_tools::main(cmd),
        Cmd::Inspect(cmd) => inspect::main(cmd),
        Cmd::Record(args) => record(args),
        Cmd::Replay(args) => replay(args),
        Cmd::Clean => {
            let cleaned = rivals_bus::clean_stale_runs();
            println!("removed the resources of {} stale run(s){}", cleaned.len(), if cleaned.is_empty() { String::new() } else { format!(": {}", cleaned.join(", ")) });
            ExitCode::SUCCESS
        }
    }
}

fn launch(args: LaunchArgs, start: bool) -> ExitCode {
    let plan = match launch_file::load(&args.file, &args.set) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if !start {
        for p in &plan.processes {
            println!("{} ({})", p.spec.name.get_ref(), p.exe.display());
            for t in &p.publishes {
                println!("  pub {t}");
            }
            for t in &p.subscribes {
                println!("  sub {t}");
            }
        }
        println!("{}: ok", args.file.display());
        return ExitCode::SUCCESS;
    }
    let stale = rivals_bus::clean_stale_runs();
    if !stale.is_empty() {
        tracing::info!("removed leftovers of {} crashed run(s)", stale.len());
    }
    let run_id = args.run_id.unwrap_or_else(run_dir::new_run_id);
    let ctx = match rivals_bus::RunContext::new(&run_id) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: --run-id: {e}");
            return ExitCode::from(2);
        }
    };
    let dir = match run_dir::RunDir::create(&args.runs_dir, &run_id) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: cannot create run directory in {}: {e}", args.runs_dir.display());
            return ExitCode::from(2);
        }
    };
    if let Err(e) = dir.write_manifest(&run_id, &plan, &args.set) {
        eprintln!("error: cannot write the manifest: {e}");
        return ExitCode::from(2);
    }
    if !args.quiet {
        eprintln!("[rivals] run {run_id}: {} processes, {} mode, seed {} -> {}", plan.processes.len(), plan.run.mode, plan.run.seed, dir.path.display());
    }
    // Claim the run before anything of it exists in shared memory, so a concurrent launcher's
    // stale-run clean-up never takes it for the leftovers of a dead one.
    if let Err(e) = ctx.write_owner(std::process::id()) {
        eprintln!("error: cannot claim run {run_id}: {e}");
        return ExitCode::FAILURE;
    }
    // Watch the trials if some process announces them.
    let events = rivals_contract::topics::TRIAL_EVENTS.name;
    let monitor = if plan.processes.iter().any(|p| p.publishes.iter().any(|t| t == events)) {
        match monitor::Monitor::start(&ctx, plan.run.trials, !args.quiet) {
            Ok(m) => Some(m),
            Err(e) => {
                eprintln!("error: cannot watch the run's trials: {e}");
                ctx.remove_resources();
                return ExitCode::FAILURE;
            }
        }
    } else {
        None
    };
    let observers: Vec<&str> = if monitor.is_some() { vec![events] } else { Vec::new() };
    let result = supervisor::run(&plan, &ctx, &dir, args.quiet, &observers);
    let trial_log = monitor.map(|m| m.finish());
    let removed = ctx.remove_resources();
    tracing::debug!("removed {removed} shared-memory entries of run {run_id}");
    match result {
        Ok((outcome, mut summary)) => {
            match trial_log {
                Some(Ok(log)) if !log.trials.is_empty() => match results::write(&dir.path, &log) {
                    Ok(table) => {
                        if !args.quiet {
                            let get = |k: &str| table.get(k).and_then(|v| v.as_integer()).unwrap_or(0);
                            let rate = |k: &str| 100.0 * table.get(k).and_then(|v| v.as_float()).unwrap_or(0.0);
                            eprintln!(
                                "[rivals] {} trials: passer {} interceptor {} draw {}; last {}: passer {:.0}% interceptor {:.0}% draw {:.0}%; curve: {}",
                                get("trials"),
                                get("passer_successes"),
                                get("interceptor_successes"),
                                get("draws"),
                                monitor::WINDOW,
                                rate("last50_passer"),
                                rate("last50_interceptor"),
                                rate("last50_draw"),
                                dir.path.join("learning_curve.png").display()
                            );
                        }
                        summary.insert("results".into(), toml::Value::Table(table));
                    }
                    Err(e) => eprintln!("[rivals] cannot write the results: {e}"),
                },
                Some(Err(e)) => eprintln!("[rivals] the trial monitor failed: {e}"),
                _ => {}
            }
            let _ = dir.write_summary(&summary);
            match &outcome {
                supervisor::RunOutcome::Succeeded => eprintln!("[rivals] run {run_id} succeeded"),
                supervisor::RunOutcome::Failed(m) => eprintln!("[rivals] run {run_id} FAILED: {m} (logs: {})", dir.path.join("logs").display()),
                supervisor::RunOutcome::Interrupted(s) => eprintln!("[rivals] run {run_id} interrupted by signal {s}"),
            }
            ExitCode::from(outcome.exit_code() as u8)
        }
        Err(e) => {
            eprintln!("error: run {run_id}: {e}");
            ExitCode::FAILURE
        }
    }
}
