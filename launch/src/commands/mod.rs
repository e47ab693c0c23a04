//! The command line of `rivals`: one variant per subcommand, each a few lines over the library
//! or over a tool module of this binary.

mod foxglove;
mod inspect;
mod log_tools;
mod operator;
mod publish;

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use clap::{Parser, Subcommand};
use rivals::launch_file::{LaunchFile, ProcessSpec};
use rivals::session::{self, LaunchOptions};
use rivals::supervisor::RunOutcome;

/// Rivals: simultaneous multi-agent learning on a zero-copy shared-memory runtime.
#[derive(Parser, Debug)]
#[command(name = "rivals", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Validate a launch file, then start its processes and supervise the run.
    Launch(LaunchArgs),
    /// Validate a launch file and print the process graph; start nothing.
    Check(CheckArgs),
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
    /// Publish samples by hand on a service of a live run (`field=value` ...).
    Pub(publish::PubArgs),
    /// On a real field: ask the run's referee to start or end a trial, or to pause or resume its
    /// automatic decisions; refused when it does not fit the referee's state.
    Trial(operator::TrialArgs),
    /// Engage the software e-stop of a run (every motor driver latches at zero), or re-arm it.
    Estop(operator::EStopArgs),
    /// Serve a running run to the Foxglove app (WebSocket; "Open connection" in Foxglove).
    View(ViewArgs),
    /// Record a running run: attach the recorder to its services until the run ends.
    Record(RecordArgs),
    /// Run the paper's experiments on the multi-process system: CSV, PNG and a markdown report
    /// (`rivals-experiment`; `rivals experiment --help` lists its options).
    #[command(disable_help_flag = true)]
    Experiment {
        /// Arguments of `rivals-experiment`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

#[derive(clap::Args, Debug)]
struct CheckArgs {
    /// The launch files (TOML); `launch/*.toml` skips the Cargo manifest that lives there.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Override a setting: `run.seed=3`, `process.sim.args=["--x"]` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Swap check: the processes both graphs share (or `--processes`) must see the same topics
    /// with the same types in each FILE and in this one; every difference is named.
    #[arg(long, value_name = "OTHER")]
    against: Option<PathBuf>,
    /// With --against: the processes to compare (default: those named in both graphs).
    #[arg(long, value_delimiter = ',', requires = "against")]
    processes: Option<Vec<String>>,
    /// A file split over `[[host]]` groups: check this host's part (default: each host's).
    #[arg(long)]
    host: Option<String>,
}

#[derive(clap::Args, Debug)]
struct LaunchArgs {
    /// The launch file (TOML).
    #[arg(required_unless_present = "resume")]
    file: Option<PathBuf>,
    /// Override a setting: `run.seed=3`, `process.sim.args=["--x"]` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Continue the run in this run directory, whose launcher died, from the last trial
    /// boundary its processes saved (launch file, overrides and run id from its manifest).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["file", "set", "run_id"])]
    resume: Option<PathBuf>,
    /// Directory that receives `<run-id>/` (manifest, logs, results).
    #[arg(long, default_value = "runs", env = "RIVALS_RUNS_DIR")]
    runs_dir: PathBuf,
    /// Run id (default: UTC time + random suffix). `[a-z0-9-]{1,32}`.
    #[arg(long)]
    run_id: Option<String>,
    /// Do not echo process output to the terminal (it is still in the run's logs).
    #[arg(long)]
    quiet: bool,
    /// Replace the run directory of the same id if it exists (its files are deleted first).
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// A launch file split over `[[host]]` groups: run this host's processes (the same as
    /// `--set run.host=NAME`). Each host runs its own launcher; bridges join them.
    #[arg(long, conflicts_with = "resume")]
    host: Option<String>,
}

#[derive(clap::Args, Debug)]
struct RecordArgs {
    /// Run id, or `latest`.
    #[arg(long)]
    run: String,
    /// Output file (default: the run directory's recording.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where run directories are, for a run whose launcher did not note its own.
    #[arg(long, default_value = "runs", env = "RIVALS_RUNS_DIR")]
    runs_dir: PathBuf,
    /// Only these services (comma-separated).
    #[arg(long)]
    topics: Option<String>,
}

#[derive(clap::Args, Debug)]
struct ViewArgs {
    /// Run id, or `latest`.
    #[arg(long)]
    run: String,
    /// Port to serve on (0: any free one).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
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
    /// Services to replay (comma-separated; default: the launch file's `[run] external`
    /// topics, else all in the recording).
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
    #[arg(long, default_value = "runs", env = "RIVALS_RUNS_DIR")]
    runs_dir: PathBuf,
    /// Run id.
    #[arg(long)]
    run_id: Option<String>,
}

/// Runs the parsed command line; the exit code is the command's.
pub fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Cmd::Launch(args) => {
            let mut overrides = args.set;
            overrides.extend(args.host.as_deref().map(rivals::launch_file::host_override));
            let opts =
                LaunchOptions { file: args.file.unwrap_or_default(), overrides, runs_dir: args.runs_dir, run_id: args.run_id, quiet: args.quiet, resume: args.resume, overwrite: args.overwrite };
            return launch(&opts);
        }
        Cmd::Check(args) => check(&args),
        Cmd::Replay(args) => replay(args),
        Cmd::Log(cmd) => return log_tools::main(cmd),
        Cmd::Inspect(cmd) => return inspect::main(cmd),
        Cmd::Pub(args) => return publish::main(args),
        Cmd::Trial(args) => return operator::trial_main(args),
        Cmd::Estop(args) => return operator::estop_main(args),
        Cmd::Record(args) => record(args),
        Cmd::View(args) => view(args),
        Cmd::Experiment { args } => experiment(&args),
        Cmd::Clean => {
            let cleaned = rivals_bus::clean_stale_runs();
            println!("removed the resources of {} stale run(s){}", cleaned.len(), if cleaned.is_empty() { String::new() } else { format!(": {}", cleaned.join(", ")) });
            Ok(ExitCode::SUCCESS)
        }
    };
    result.unwrap_or_else(|e| {
        eprintln!("error: {e:#}");
        ExitCode::from(2)
    })
}

/// `rivals check FILE`: the graph as the launcher sees it.
fn check(args: &CheckArgs) -> anyhow::Result<ExitCode> {
    if let Some(other) = &args.against {
        return check_swap(args, other);
    }
    let mut failed = 0;
    for file in &args.files {
        if is_cargo_manifest(file) {
            println!("{}: a Cargo manifest, not a launch file: skipped", file.display());
            continue;
        }
        // A split file is checked host by host: each host's part must be a whole graph.
        let hosts = match &args.host {
            Some(h) => vec![Some(h.clone())],
            None => {
                let names = rivals::launch_file::host_names(file);
                if names.is_empty() { vec![None] } else { names.into_iter().map(Some).collect() }
            }
        };
        for host in hosts {
            if !check_one(file, &args.set, host.as_deref()) {
                failed += 1;
            }
        }
    }
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

/// Checks `file` (with `host`'s part, for a split file) and prints its graph; false if it fails.
fn check_one(file: &Path, set: &[String], host: Option<&str>) -> bool {
    let mut set = set.to_vec();
    set.extend(host.map(rivals::launch_file::host_override));
    let on = host.map_or(String::new(), |h| format!(" (host {h})"));
    match session::check(file, &set) {
        Ok(plan) => {
            for p in &plan.processes {
                println!("{} ({})", p.spec.name.get_ref(), p.exe.display());
                for t in &p.publishes {
                    println!("  pub {t}");
                }
                // A process of chained nodes (a lane) may read a topic once per node.
                let mut seen: Vec<&String> = Vec::new();
                for t in &p.subscribes {
                    if seen.contains(&t) {
                        continue;
                    }
                    seen.push(t);
                    match p.subscribes.iter().filter(|s| *s == t).count() {
                        1 => println!("  sub {t}"),
                        n => println!("  sub {t} ({n} subscribers: its chained nodes each read it)"),
                    }
                }
            }
            println!("{}{on}: ok", file.display());
            true
        }
        Err(e) => {
            eprintln!("error: {e}");
            false
        }
    }
}

/// `rivals check FILE --against OTHER`: the swap checker ([`rivals::swap`]).
fn check_swap(args: &CheckArgs, other: &Path) -> anyhow::Result<ExitCode> {
    let reference = session::check(other, &[]).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut differences = 0;
    for file in &args.files {
        let plan = session::check(file, &args.set).map_err(|e| anyhow::anyhow!("{e}"))?;
        let found = rivals::swap::compare(&plan, &reference, args.processes.as_deref());
        let shared: Vec<String> = match &args.processes {
            Some(p) => p.clone(),
            None => plan.processes.iter().map(|p| p.spec.name.get_ref().clone()).filter(|n| reference.processes.iter().any(|q| q.spec.name.get_ref() == n)).collect(),
        };
        for d in &found {
            println!("{}: {d}", file.display());
        }
        if found.is_empty() {
            println!("{} vs {}: {} see the same topics with the same types", file.display(), other.display(), shared.join(", "));
        }
        differences += found.len();
    }
    Ok(if differences == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// True for a Cargo manifest (`[package]` or `[workspace]`), which sits among the launch files.
fn is_cargo_manifest(file: &std::path::Path) -> bool {
    let text = std::fs::read_to_string(file).unwrap_or_default();
    let table: toml::Table = toml::from_str(&text).unwrap_or_default();
    file.file_name().is_some_and(|n| n == "Cargo.toml") && (table.contains_key("package") || table.contains_key("workspace"))
}

/// `rivals launch FILE`: one run, reported on the terminal.
fn launch(opts: &LaunchOptions) -> ExitCode {
    let finished = match session::launch(opts) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    if let Some(e) = &finished.results_error {
        eprintln!("[rivals] {e}");
    }
    if let Some(line) = session::results_line(&finished).filter(|_| !opts.quiet) {
        eprintln!("[rivals] {line}");
    }
    let (id, logs) = (&finished.run_id, finished.dir.path.join("logs"));
    match &finished.outcome {
        RunOutcome::Succeeded => eprintln!("[rivals] run {id} succeeded"),
        RunOutcome::Failed(m) => eprintln!("[rivals] run {id} FAILED: {m} (logs: {})", logs.display()),
        RunOutcome::Interrupted(s) => eprintln!("[rivals] run {id} interrupted by signal {s}"),
    }
    ExitCode::from(finished.outcome.exit_code() as u8)
}

/// `rivals replay FILE --into LAUNCH`: the launch file plus a replayer process, launched.
fn replay(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.into).with_context(|| format!("--into {}", args.into.display()))?;
    let mut graph: LaunchFile = toml::from_str(&text).with_context(|| format!("--into {}", args.into.display()))?;
    let file = std::fs::canonicalize(&args.file).unwrap_or(args.file.clone());
    let mut replay_args = vec!["--file".to_string(), file.display().to_string()];
    // The services to replay: as given, else the ones the consumers expect from outside.
    match (&args.topics, graph.run.external.is_empty()) {
        (Some(t), _) => replay_args.extend(["--topics".into(), t.clone()]),
        (None, false) => replay_args.extend(["--topics".into(), graph.run.external.join(",")]),
        (None, true) => {}
    }
    // The replayer now publishes what came from outside.
    graph.run.external.clear();
    match (args.speed, args.as_fast_as_possible, &args.pace_on) {
        (Some(x), _, _) => replay_args.extend(["--speed".into(), x.to_string()]),
        (None, true, _) => {}
        (None, false, Some(p)) => replay_args.extend(["--pace-on".into(), p.clone()]),
        (None, false, None) => bail!("give --pace-on TOPICS (lockstep), --speed X or --as-fast-as-possible"),
    }
    graph.process.push(ProcessSpec::new("replay", "rivals-replay").args(&replay_args));
    // Next to the original, so relative executables resolve the same way.
    let dir = args.into.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(".replay-{}.toml", std::process::id()));
    std::fs::write(&tmp, graph.to_toml()).with_context(|| tmp.display().to_string())?;
    let opts = LaunchOptions { file: tmp.clone(), overrides: Vec::new(), runs_dir: args.runs_dir, run_id: args.run_id, quiet: false, resume: None, overwrite: false };
    let code = launch(&opts);
    let _ = std::fs::remove_file(&tmp);
    Ok(code)
}

/// A program installed next to `rivals` (`cargo build` puts the workspace's binaries together).
fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let me = std::env::current_exe().context("cannot find the rivals executable")?;
    let exe = me.parent().map(|d| d.join(name)).filter(|p| p.exists());
    exe.with_context(|| format!("{name} not found next to rivals; build it with `cargo build --release`"))
}

/// `rivals record --run ID`: starts `rivals-logger --attach` on that run's services.
fn record(args: RecordArgs) -> anyhow::Result<ExitCode> {
    let ctx = inspect::resolve(&args.run)?;
    let run = ctx.run_id().to_string();
    let out = args.out.unwrap_or_else(|| ctx.run_dir().unwrap_or_else(|| args.runs_dir.join(&run)).join("recording.mcap"));
    let mut cmd = std::process::Command::new(sibling("rivals-logger")?);
    cmd.arg("--attach").arg("--out").arg(&out).env(rivals_bus::Settings::RUN_ID, &run);
    if let Some(t) = &args.topics {
        cmd.arg("--topics").arg(t);
    }
    let status = cmd.status().context("cannot start rivals-logger")?;
    Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::from(status.code().unwrap_or(1) as u8) })
}

/// `rivals view --run ID`: the live view attached to a running run, until it ends.
fn view(args: ViewArgs) -> anyhow::Result<ExitCode> {
    let ctx = inspect::resolve(&args.run)?;
    let mut cmd = std::process::Command::new(sibling("rivals-view")?);
    cmd.arg("--port").arg(args.port.to_string()).arg("--host").arg(&args.host).env(rivals_bus::Settings::RUN_ID, ctx.run_id());
    if let Some(t) = &args.topics {
        cmd.arg("--topics").arg(t);
    }
    let status = cmd.status().context("cannot start rivals-view")?;
    Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::from(status.code().unwrap_or(1) as u8) })
}

/// `rivals experiment ...`: becomes `rivals-experiment ...` (the experiments are their own
/// crate, which builds on this one's library).
fn experiment(args: &[String]) -> anyhow::Result<ExitCode> {
    let exe = sibling("rivals-experiment")?;
    let err = std::process::Command::new(&exe).args(args).exec();
    Err(err).with_context(|| format!("cannot start {}", exe.display()))
}
