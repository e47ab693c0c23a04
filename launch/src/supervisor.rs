//! Starts the processes of a plan, supervises them (restart policy), and tears the run down in
//! order on success, failure, Ctrl-C or SIGTERM. Children die with the launcher even when it is
//! SIGKILLed (`PR_SET_PDEATHSIG`), and every run's shared memory is removed at the end.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError};
use signal_hook::consts::{SIGCHLD, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

use crate::launch_file::{Plan, ResolvedProcess, Restart};
use crate::run_dir::{ProcessSummary, Rewind, RunDir, RunSummary};
use rivals_bus::RunContext;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunOutcome {
    /// Every process finished cleanly.
    Succeeded,
    /// A process failed (after its restarts); the message says which and how.
    Failed(String),
    /// SIGINT / SIGTERM stopped the run.
    Interrupted(i32),
}

impl RunOutcome {
    /// The launcher's exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunOutcome::Succeeded => 0,
            RunOutcome::Failed(_) => 1,
            RunOutcome::Interrupted(sig) => 128 + sig,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum State {
    Running,
    /// Waiting to be restarted at this instant.
    Backoff(Instant),
    /// Exited cleanly (or was stopped by the launcher).
    Done(String),
    /// Failed with no restarts left.
    Failed(String),
}

struct Slot {
    proc: ResolvedProcess,
    child: Option<Child>,
    restarts: u32,
    restart_causes: Vec<String>,
    state: State,
    log: Arc<Mutex<File>>,
    log_path: PathBuf,
    /// When each restart within the restart window happened.
    restart_times: Vec<Instant>,
    stopped_by_us: bool,
    /// The heartbeat counter last read, and when it last moved.
    heartbeat: Option<u64>,
    heartbeat_moved: Instant,
    /// Set when the health check killed the process: why.
    hung: Option<String>,
    /// The threads copying the running process's stdout and stderr into its log: each says
    /// when it reached the end of its stream, and how many there are.
    pumps: Option<(mpsc::Receiver<()>, usize)>,
}

/// How long the launcher waits, after a process exited, for its last output to reach its log
/// (the copying threads see the end of the pipes at once unless a process the child started
/// still holds them).
const OUTPUT_DRAIN: Duration = Duration::from_secs(1);

/// How long the launcher waits for the removal of one dead process's iceoryx2 resources.
const DEAD_NODE_CLEANUP: Duration = Duration::from_secs(5);

/// How often the launcher reads the heartbeats.
const HEALTH_POLL: Duration = Duration::from_millis(250);

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// Runs a validated plan to the end.
/// `observers` are topics the launcher itself subscribes to (the monitor): lockstep publishers
/// wait for them too. `resume` starts every process from that trial boundary (a resumed run).
/// `on_rewind` is told the trial a lockstep run restarts after, once its
/// processes are stopped and before they start again (the monitor forgets the later trials).
///
/// A process that fails and may restart (`restart = "on-failure"`) restarts alone, unless the
/// run keeps recovery states ([`rivals_node::recovery`]): then every process is stopped and the
/// whole run starts again from the last trial boundary they all saved, and repeats the lost
/// trials exactly.
pub fn run(
    plan: &Plan,
    ctx: &RunContext,
    dir: &RunDir,
    quiet: bool,
    observers: &[&str],
    resume: Option<u32>,
    on_rewind: &mut dyn FnMut(u32) -> std::io::Result<()>,
) -> std::io::Result<(RunOutcome, RunSummary)> {
    // Register before the first spawn so no SIGCHLD is missed.
    let mut signals = Signals::new([SIGINT, SIGTERM, SIGCHLD])?;
    let handle = signals.handle();
    let (tx, rx) = crossbeam_channel::unbounded::<i32>();
    let signal_thread = std::thread::spawn(move || {
        for s in signals.forever() {
            if tx.send(s).is_err() {
                break;
            }
        }
    });

    let mut counts = plan.expected_subscribers();
    for t in observers {
        *counts.entry(t.to_string()).or_insert(0) += 1;
    }

    let mut slots = Vec::new();
    for p in &plan.processes {
        let log = OpenOptions::new().create(true).append(true).open(dir.log_path(p.spec.name.get_ref()))?;
        slots.push(Slot {
            proc: p.clone(),
            child: None,
            restarts: 0,
            restart_causes: Vec::new(),
            state: State::Running,
            log: Arc::new(Mutex::new(log)),
            log_path: dir.log_path(p.spec.name.get_ref()),
            restart_times: Vec::new(),
            stopped_by_us: false,
            heartbeat: None,
            heartbeat_moved: Instant::now(),
            hung: None,
            pumps: None,
        });
    }
    // A recorder in the graph publishes `log/ack`: lockstep sources then wait for it, running
    // ahead of it by what the shortest queue of what the recorders record holds.
    let (flow_control, recorder_lag) = (plan.flow_control(), plan.recorder_lag());
    let mode = rivals_bus::ClockMode::parse(&plan.run.mode, plan.run.rate_hz).map_err(std::io::Error::other)?;
    let settings = rivals_bus::Settings {
        run_id: ctx.run_id().to_string(),
        process: String::new(),
        mode,
        seed: plan.run.seed,
        trials: plan.run.trials,
        run_dir: Some(dir.path.clone()),
        subscribers: counts,
        flow_control,
        recorder_lag,
        spin_us: None,
        lead_us: (plan.run.lead_us > 0).then_some(plan.run.lead_us),
        recovery_every: plan.run.recovery_every,
        resume,
        kill_at_frame: None,
        stop_at_frame: None,
        restarts: 0,
        // One epoch for the whole run, restarts included, so realtime frame numbers agree.
        epoch_ns: Some(rivals_contract::monotonic_ns()),
        command_delay: plan.run.command_delay,
    };
    let mut env = ChildEnv { settings, quiet };
    let lockstep = env.settings.mode.is_lockstep();
    let mut outcome = None;
    let mut rewinds = Vec::new();
    let run_started = Instant::now();
    for slot in slots.iter_mut() {
        if let Err(e) = spawn(slot, &env, &dir.path) {
            outcome = Some(RunOutcome::Failed(format!("cannot start process {:?}: {e}", slot.proc.spec.name.get_ref())));
            break;
        }
    }

    let stop_timeout = Duration::from_millis(plan.run.stop_timeout_ms);
    let mut finishing: Option<Instant> = None;
    while outcome.is_none() {
        // Reap whatever exited.
        for slot in slots.iter_mut() {
            reap(slot, &mut finishing, stop_timeout);
        }
        if let Some(f) = slots.iter().find_map(|s| match &s.state {
            State::Failed(m) => Some(m.clone()),
            _ => None,
        }) {
            outcome = Some(RunOutcome::Failed(f));
            break;
        }
        // The run's recorders record until every other process has ended, then they are
        // stopped (and take what is still queued): so they hold all the others published.
        let others = slots.iter().filter(|s| !s.proc.records_the_run());
        if others.clone().next().is_some() && others.clone().all(|s| matches!(s.state, State::Done(_))) {
            for slot in slots.iter_mut().filter(|s| s.proc.records_the_run()) {
                let mut interrupted = None;
                stop(slot, &rx, stop_timeout, &mut interrupted);
                if let Some(s) = interrupted {
                    outcome = Some(RunOutcome::Interrupted(s));
                }
            }
        }
        if outcome.is_some() {
            break;
        }
        if slots.iter().all(|s| matches!(s.state, State::Done(_))) {
            outcome = Some(RunOutcome::Succeeded);
            break;
        }
        let now = Instant::now();
        if finishing.is_some_and(|f| now >= f) {
            outcome = Some(RunOutcome::Succeeded);
            break;
        }
        // A due restart in a run with recovery states rewinds the whole run.
        let due = slots.iter().any(|s| matches!(s.state, State::Backoff(at) if now >= at));
        let resume = if due && lockstep && finishing.is_none() { rivals_node::recovery::resume_point(&dir.path) } else { None };
        if let (true, Some(trial)) = (due, resume) {
            match rewind(&mut slots, &mut env, ctx, &rx, stop_timeout, trial, &dir.path, on_rewind) {
                Ok(r) => rewinds.push(r),
                Err(e) => outcome = Some(RunOutcome::Failed(format!("cannot restart the run from trial {trial}: {e}"))),
            }
            continue;
        }
        // Restarts that are due, each with its restart group.
        for i in 0..slots.len() {
            if matches!(slots[i].state, State::Backoff(at) if now >= at) {
                let mut interrupted = None;
                restart_with_group(&mut slots, i, &rx, stop_timeout, &mut interrupted);
                if let Some(s) = interrupted {
                    outcome = Some(RunOutcome::Interrupted(s));
                }
            }
        }
        if outcome.is_some() {
            break;
        }
        if slots.iter().any(|s| matches!(s.state, State::Backoff(at) if now >= at)) {
            // What the failed process left in iceoryx2 goes before its successor joins.
            ctx.remove_dead_nodes(DEAD_NODE_CLEANUP);
        }
        for slot in slots.iter_mut() {
            if matches!(slot.state, State::Backoff(at) if now >= at)
                && let Err(e) = spawn(slot, &env, &dir.path)
            {
                slot.state = State::Failed(format!("cannot restart process {:?}: {e}", slot.proc.spec.name.get_ref()));
            }
        }
        let watched = check_health(&mut slots, &dir.path);
        let next_timer = slots
            .iter()
            .filter_map(|s| match s.state {
                State::Backoff(at) => Some(at),
                _ => None,
            })
            .chain(finishing)
            .chain(watched.then(|| Instant::now() + HEALTH_POLL))
            .min();
        let signal = match next_timer {
            Some(at) => match rx.recv_timeout(at.saturating_duration_since(Instant::now())) {
                Ok(s) => Some(s),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => None,
            },
            None => rx.recv().ok(),
        };
        if let Some(s @ (SIGINT | SIGTERM)) = signal {
            outcome = Some(RunOutcome::Interrupted(s));
        }
    }
    let mut outcome = outcome.expect("loop ends with an outcome");
    if !quiet && let RunOutcome::Interrupted(_) = outcome {
        crate::console::eline("[rivals] stop requested: tearing down");
    }
    let _ = teardown(&mut slots, &rx, stop_timeout);
    handle.close();
    let _ = signal_thread.join();

    let processes = slots
        .iter()
        .map(|s| {
            let status = match &s.state {
                State::Done(m) | State::Failed(m) => m.clone(),
                other => format!("{other:?}"),
            };
            let name = s.proc.spec.name.get_ref().clone();
            let stats = std::fs::read_to_string(rivals_node::stats::NodeReport::path(&dir.path, &name)).ok().and_then(|t| toml::from_str(&t).ok());
            (name, ProcessSummary { restarts: s.restarts, status, restart_causes: s.restart_causes.clone(), stats })
        })
        .collect::<std::collections::BTreeMap<String, ProcessSummary>>();
    // A run whose processes ended cleanly but one of them never got a sample on a declared
    // input did not do what its graph says (a stand-in that publishes nothing, a wrong topic).
    if outcome == RunOutcome::Succeeded {
        let on_demand = |t: &str| rivals_contract::topics::find(t).is_some_and(|i| i.qos.on_demand);
        // Only inputs of the graph: a recorder's optional services that nobody feeds are not.
        let in_graph = |name: &str, t: &str| slots.iter().any(|s| s.proc.spec.name.get_ref() == name && s.proc.subscribes.iter().any(|x| x == t));
        let starved = processes.iter().find_map(|(name, p)| p.stats.as_ref()?.inputs.iter().find(|(t, i)| i.received == 0 && !on_demand(t) && in_graph(name, t)).map(|(t, _)| (name, t)));
        if let Some((name, topic)) = starved {
            outcome = RunOutcome::Failed(format!("process {name:?} never received a sample on its input {topic:?}; does its publisher publish?"));
        }
    }
    let summary = RunSummary {
        run_id: ctx.run_id().to_string(),
        outcome: match &outcome {
            RunOutcome::Succeeded => RunSummary::SUCCEEDED.to_string(),
            RunOutcome::Failed(m) => format!("failed: {m}"),
            RunOutcome::Interrupted(s) => format!("interrupted by signal {s}"),
        },
        wall_s: rivals_node::stats::round(run_started.elapsed().as_secs_f64(), 2),
        processes,
        rewinds,
        results: None,
    };
    Ok((outcome, summary))
}

/// Stops every process, rewinds the run to boundary `trial` and starts every process again from
/// it.
#[allow(clippy::too_many_arguments)]
fn rewind(
    slots: &mut [Slot],
    env: &mut ChildEnv,
    ctx: &RunContext,
    rx: &Receiver<i32>,
    stop_timeout: Duration,
    trial: u32,
    run_dir: &std::path::Path,
    on_rewind: &mut dyn FnMut(u32) -> std::io::Result<()>,
) -> std::io::Result<Rewind> {
    let failed: Vec<String> = slots.iter().filter(|s| matches!(s.state, State::Backoff(_))).map(|s| s.proc.spec.name.get_ref().clone()).collect();
    crate::console::eline(&format!("[rivals] {}: rewinding the run to the end of trial {trial}", failed.join(", ")));
    let started = Instant::now();
    if let Some(s) = teardown(slots, rx, stop_timeout) {
        return Err(std::io::Error::other(format!("stopped by signal {s} while rewinding")));
    }
    on_rewind(trial)?;
    rivals_node::recovery::forget_after(run_dir, trial);
    // Nothing of the run is alive now: remove what the dead left before anyone joins again.
    ctx.remove_dead_nodes(DEAD_NODE_CLEANUP);
    env.settings.resume = Some(trial);
    for slot in slots.iter_mut() {
        spawn(slot, env, run_dir)?;
    }
    let restart_ms = started.elapsed().as_secs_f64() * 1e3;
    crate::console::eline(&format!("[rivals] run restarted from the end of trial {trial} in {restart_ms:.0} ms"));
    Ok(Rewind { after_trial: trial, failed, restart_ms: (restart_ms * 10.0).round() / 10.0 })
}

/// What every child of the run gets: the run's settings (its name set per child).
struct ChildEnv {
    settings: rivals_bus::Settings,
    quiet: bool,
}

/// Stops the other running members of slot `failed`'s restart group and schedules them to start
/// again with it (one-for-all within the group).
fn restart_with_group(slots: &mut [Slot], failed: usize, rx: &Receiver<i32>, stop_timeout: Duration, interrupted: &mut Option<i32>) {
    let Some(group) = slots[failed].proc.spec.restart_group.clone() else { return };
    let at = match slots[failed].state {
        State::Backoff(at) => at,
        _ => return,
    };
    let cause = format!("restarted with its group {group:?}: {:?} {}", slots[failed].proc.spec.name.get_ref(), slots[failed].restart_causes.last().map_or("failed", String::as_str));
    for (j, slot) in slots.iter_mut().enumerate() {
        if j == failed || slot.proc.spec.restart_group.as_ref() != Some(&group) || slot.child.is_none() {
            continue;
        }
        crate::console::eline(&format!("[rivals] process {:?} {cause}", slot.proc.spec.name.get_ref()));
        stop(slot, rx, stop_timeout, interrupted);
        slot.restarts += 1;
        slot.restart_causes.push(cause.clone());
        slot.state = State::Backoff(at);
    }
}

/// Reads the heartbeat of every running process with a health check, and kills one whose
/// heartbeat has not moved for its `health_timeout_s` (its reaping then applies the restart
/// policy). Returns whether any process is watched.
fn check_health(slots: &mut [Slot], run_dir: &std::path::Path) -> bool {
    let mut watched = false;
    for slot in slots.iter_mut() {
        let timeout = slot.proc.spec.health_timeout_s;
        let Some(child) = slot.child.as_ref() else { continue };
        if timeout <= 0.0 || slot.hung.is_some() || slot.state != State::Running {
            continue;
        }
        watched = true;
        let name = slot.proc.spec.name.get_ref();
        let beat = rivals_bus::health::read(&rivals_bus::health::path(run_dir, name));
        if beat.is_none() || beat != slot.heartbeat {
            // Starting (no heartbeat yet: not watched until it has one) or making progress.
            slot.heartbeat = beat;
            slot.heartbeat_moved = Instant::now();
            continue;
        }
        if slot.heartbeat_moved.elapsed().as_secs_f64() >= timeout {
            let why = format!("hung: no progress (heartbeat) for {timeout} s, killed");
            crate::console::eline(&format!("[rivals] process {name:?} {why}"));
            slot.hung = Some(why);
            // SAFETY: kill(2) on our own child; SIGKILL also ends a stopped (SIGSTOP) process.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGKILL) };
        }
    }
    watched
}

fn spawn(slot: &mut Slot, env: &ChildEnv, run_dir: &std::path::Path) -> std::io::Result<()> {
    let spec = &slot.proc.spec;
    let name = spec.name.get_ref().clone();
    // The new incarnation's heartbeat starts from nothing (the old counter must not count).
    let heartbeat = rivals_bus::health::path(run_dir, &name);
    if let Err(e) = std::fs::remove_file(&heartbeat)
        && e.kind() != std::io::ErrorKind::NotFound
    {
        return Err(e);
    }
    slot.heartbeat = None;
    slot.heartbeat_moved = Instant::now();
    slot.hung = None;
    let mut cmd = Command::new(&slot.proc.exe);
    let run_dir = run_dir.display().to_string();
    let fill = |s: &String| s.replace(crate::expand::RUN_DIR_PLACEHOLDER, &run_dir);
    cmd.args(spec.args.iter().map(fill)).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let settings = rivals_bus::Settings { process: name.clone(), restarts: slot.restarts, ..env.settings.clone() };
    cmd.envs(settings.to_env());
    cmd.envs(spec.env.iter().map(|(k, v)| (k, fill(v))));
    let (cpus, missing) = crate::affinity::usable(&spec.cpus);
    if !missing.is_empty() && slot.restarts == 0 {
        crate::console::eline(&format!("[rivals] {name}: cpus {missing:?} are not available here; pinned to {cpus:?}{}", if cpus.is_empty() { " (not pinned)" } else { "" }));
    }
    crate::affinity::pin(&mut cmd, &cpus);
    crate::affinity::nice(&mut cmd, spec.nice);
    let launcher = std::process::id() as libc::pid_t;
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            // Own process group: a terminal Ctrl-C reaches only the launcher, which then tears
            // down in order.
            libc::setpgid(0, 0);
            // Die with the launcher, even if it is SIGKILLed.
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() != launcher {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn()?;
    {
        let mut log = slot.log.lock().expect("log lock");
        let _ = writeln!(log, "--- [rivals] start {name} (pid {}, restart {})", child.id(), slot.restarts);
    }
    let streams: Vec<Box<dyn std::io::Read + Send>> =
        [child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>), child.stderr.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>)].into_iter().flatten().collect();
    let (done, pumped) = mpsc::channel();
    slot.pumps = Some((pumped, streams.len()));
    for stream in streams {
        let (log, name, quiet, done) = (Arc::clone(&slot.log), name.clone(), env.quiet, done.clone());
        std::thread::spawn(move || {
            forward_lines(stream, &name, &log, quiet);
            let _ = done.send(());
        });
    }
    slot.child = Some(child);
    slot.state = State::Running;
    slot.stopped_by_us = false;
    Ok(())
}

fn forward_lines(stream: Box<dyn std::io::Read + Send>, name: &str, log: &Mutex<File>, quiet: bool) {
    let reader = BufReader::new(stream);
    for line in reader.split(b'\n') {
        let Ok(line) = line else { break };
        let text = String::from_utf8_lossy(&line);
        if let Ok(mut f) = log.lock() {
            let _ = writeln!(f, "{text}");
        }
        if !quiet {
            // "[sim] sim: 3 trials" says the name twice: the process's own prefix goes.
            let shown = text.strip_prefix(name).and_then(|t| t.strip_prefix(": ")).unwrap_or(&text);
            crate::console::line(&format!("[{name}] {shown}"));
        }
    }
}

fn reap(slot: &mut Slot, finishing: &mut Option<Instant>, stop_timeout: Duration) {
    let Some(child) = slot.child.as_mut() else { return };
    let Ok(Some(status)) = child.try_wait() else { return };
    slot.child = None;
    let name = slot.proc.spec.name.get_ref().clone();
    let how = slot.hung.take().unwrap_or_else(|| describe(status));
    drain_output(slot);
    {
        let mut log = slot.log.lock().expect("log lock");
        let _ = writeln!(log, "--- [rivals] {name} {how}");
    }
    if status.success() || slot.stopped_by_us {
        slot.state = State::Done(how);
        if slot.proc.spec.ends_run && finishing.is_none() {
            *finishing = Some(Instant::now() + stop_timeout);
        }
        return;
    }
    let spec = &slot.proc.spec;
    // Restart intensity: with a window, only the restarts within it count.
    if let Some(window) = spec.restart_window_s.map(Duration::from_secs_f64) {
        slot.restart_times.retain(|t| t.elapsed() < window);
    }
    let counted = if spec.restart_window_s.is_some() { slot.restart_times.len() as u32 } else { slot.restarts };
    if spec.restart == Restart::OnFailure && counted < spec.max_restarts {
        slot.restart_times.push(Instant::now());
        let backoff = Duration::from_millis(spec.backoff_ms.saturating_mul(1 << slot.restarts.min(16)));
        slot.restarts += 1;
        slot.restart_causes.push(how.clone());
        crate::console::eline(&format!("[rivals] process {name:?} {how}; restart {}/{} in {} ms", slot.restarts, spec.max_restarts, backoff.as_millis()));
        slot.state = State::Backoff(Instant::now() + backoff);
    } else {
        let detail = match (spec.restart, spec.restart_window_s) {
            (Restart::OnFailure, Some(w)) => {
                format!("process {name:?} {how} after {} restarts, {counted} of them in the last {w} s (max_restarts = {} per restart_window_s = {w})", slot.restarts, spec.max_restarts)
            }
            (Restart::OnFailure, None) => format!("process {name:?} {how} after {} restarts (max_restarts = {})", slot.restarts, spec.max_restarts),
            _ => format!("process {name:?} {how} (restart = \"never\")"),
        };
        slot.state = State::Failed(format!("{detail}{}", last_lines(&slot.log_path, 5)));
    }
}

/// The last `n` lines a process wrote (its log), for a failure message; empty if none.
fn last_lines(log: &std::path::Path, n: usize) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with("--- [rivals]")).collect();
    let tail = &lines[lines.len().saturating_sub(n)..];
    if tail.is_empty() { String::new() } else { format!("; its last lines:\n    {}", tail.join("\n    ")) }
}

/// When a process is stopped at the end of a run: the others first, then the recorders (they
/// record what the others publish until these end: a motor driver's zeroing, say), then the
/// `stop_last` ones (hardware stand-ins the others talk to until they have stopped).
fn stop_rank(p: &ResolvedProcess) -> u8 {
    match (p.spec.stop_last, p.records_the_run()) {
        (true, _) => 2,
        (false, true) => 1,
        (false, false) => 0,
    }
}

/// Stops every running child by [`stop_rank`], each rank in reverse start order: SIGTERM, wait
/// up to `timeout`, SIGKILL.
fn teardown(slots: &mut [Slot], rx: &Receiver<i32>, timeout: Duration) -> Option<i32> {
    let mut interrupted = None;
    for rank in 0..=2 {
        for slot in slots.iter_mut().rev().filter(|s| stop_rank(&s.proc) == rank) {
            stop(slot, rx, timeout, &mut interrupted);
        }
    }
    // Restarts still pending never happen.
    for slot in slots.iter_mut() {
        if let State::Backoff(_) = slot.state {
            slot.state = State::Done("not restarted: run ended".into());
        }
    }
    interrupted
}

/// Waits (up to [`OUTPUT_DRAIN`]) until an exited process's last output is in its log, so its
/// exit line follows that output and a launcher that ends with the process loses none of it.
fn drain_output(slot: &mut Slot) {
    let Some((pumped, streams)) = slot.pumps.take() else { return };
    let until = Instant::now() + OUTPUT_DRAIN;
    for _ in 0..streams {
        if pumped.recv_timeout(until.saturating_duration_since(Instant::now())).is_err() {
            return;
        }
    }
}

/// Stops one running child: SIGTERM, wait up to `timeout`, SIGKILL.
fn stop(slot: &mut Slot, rx: &Receiver<i32>, timeout: Duration, interrupted: &mut Option<i32>) {
    let Some(child) = slot.child.as_mut() else { return };
    slot.stopped_by_us = true;
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let deadline = Instant::now() + timeout;
    let mut status = None;
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            status = Some(s);
            break;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        // Woken by SIGCHLD (or any signal), else by the deadline. A stop request is kept.
        if let Ok(s @ (SIGINT | SIGTERM)) = rx.recv_timeout(left) {
            *interrupted = Some(s);
        }
    }
    let status = match status {
        Some(s) => s,
        None => {
            let _ = child.kill();
            match child.wait() {
                Ok(s) => s,
                Err(_) => return,
            }
        }
    };
    drain_output(slot);
    let how = format!("{} (stopped by the launcher)", describe(status));
    if let Ok(mut log) = slot.log.lock() {
        let _ = writeln!(log, "--- [rivals] {} {how}", slot.proc.spec.name.get_ref());
    }
    slot.child = None;
    slot.state = State::Done(how);
}
