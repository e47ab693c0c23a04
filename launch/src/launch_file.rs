//! Launch files: parsing, `--set` overrides and validation before anything starts.
//!
//! ```toml
//! [run]
//! mode = "lockstep"      # or "realtime"
//! rate_hz = 30.0         # realtime frame rate
//! seed = 1
//! trials = 1500
//! stop_timeout_ms = 2000 # SIGTERM -> SIGKILL grace per process
//! recovery_every = 10    # stateful processes save a recovery state every N trials (0: off)
//! lead_us = 0            # realtime: waits poll from this long before each frame (0: off)
//! command_delay = 0      # lockstep: frames a robot's command comes late to the world (0-3)
//! external = []          # topics published from outside this file (a replay, another host)
//! host = "robot"         # with [[host]] groups: the one this launcher runs (`rivals launch --host`)
//!
//! [[process]]
//! name = "sim"
//! exe = "rivals-sim"     # bare name: next to `rivals`, then $PATH; with '/': relative to this file
//! args = []
//! env = { }
//! restart = "never"      # or "on-failure"
//! max_restarts = 0
//! restart_window_s = 60  # optional: only restarts in the last 60 s count against max_restarts
//! backoff_ms = 200       # doubled after every restart
//! restart_group = "robot" # optional: a restart of one member restarts every member
//! health_timeout_s = 10.0 # a process whose heartbeat stops this long is killed (0: off)
//! ends_run = true        # its clean exit ends the run
//! cpus = [0]             # optional: pin it to these CPUs (ones this machine lacks are dropped)
//! # publishes / subscribes: optional; by default the launcher asks `exe args --ports`
//!
//! [[host]]               # optional: a run split over hosts, each running its own launcher
//! name = "robot"
//! processes = ["sim", "perception", "bridge-robot"]
//! ```

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};
use toml::Spanned;

/// An error in a launch file (or its overrides), located by file, line and column.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{}: {message}", file.display(), location.map_or(String::new(), |(l, c)| format!(":{l}:{c}")))]
pub struct LaunchError {
    /// The launch file.
    pub file: PathBuf,
    /// 1-based line and column, if the error has a location in the file.
    pub location: Option<(usize, usize)>,
    /// What is wrong, naming the key.
    pub message: String,
}

/// Restart policy of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// A failure ends the run.
    #[default]
    Never,
    /// Restart after a non-zero exit, up to `max_restarts` times.
    OnFailure,
}

/// The `[run]` table.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// `lockstep` or `realtime`.
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Realtime frame rate.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Seed of every random choice of the run.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Trials the simulator runs.
    #[serde(default = "default_trials")]
    pub trials: u32,
    /// Grace between SIGTERM and SIGKILL, per process.
    #[serde(default = "default_stop_timeout")]
    pub stop_timeout_ms: u64,
    /// Stateful processes save their state every this many trials, so that a restarted
    /// process rewinds the run only to the last such boundary (0: recovery off).
    #[serde(default = "default_recovery_every")]
    pub recovery_every: u32,
    /// Realtime: every process's waits poll (yielding) from this many microseconds before each
    /// frame's boundary until its samples came, instead of sleeping through the wake-up
    /// (`rivals_bus::Cadence`); 0: off. For graphs whose sources tick on the run's epoch (the
    /// simulator), not for cameras with their own clock.
    #[serde(default, skip_serializing_if = "is_default")]
    pub lead_us: u64,
    /// Lockstep: the frames a robot's command comes late to the world
    /// ([`rivals_node::Settings::command_delay`]); 0: the command of frame k moves the world
    /// from k to k+1. With 1 the sim draws the next frame while perception and the agents are
    /// on this one.
    #[serde(default, skip_serializing_if = "is_default")]
    pub command_delay: u32,
    /// Topics that come from outside this file's processes (a replay, a bridge from another
    /// host): processes may subscribe to them, and `rivals replay --into` replays them when no
    /// `--topics` are given.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<String>,
    /// In a file with `[[host]]` groups: the host this launcher runs (`rivals launch --host`).
    /// Only its processes start, and its part of the graph is checked on its own (a bridge
    /// stands in for the other hosts' processes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

/// One `[[host]]` group: which processes run on that host.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// The host's name (`rivals launch --host NAME`).
    pub name: Spanned<String>,
    /// The processes it runs, by name.
    pub processes: Vec<Spanned<String>>,
}

fn default_mode() -> String {
    "lockstep".into()
}
fn default_rate() -> f64 {
    rivals_node::settings::DEFAULT_RATE_HZ
}
fn default_seed() -> u64 {
    1
}
fn default_trials() -> u32 {
    10
}
fn default_stop_timeout() -> u64 {
    2000
}
fn default_recovery_every() -> u32 {
    10
}
fn default_backoff() -> u64 {
    200
}

/// Heartbeats move at least every 50 ms, also while a process waits; 10 s without one is a
/// process that no longer runs, not a slow one.
/// True for a key at its default (left out when a launch file is written back).
fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

fn default_health_timeout() -> f64 {
    10.0
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings {
            mode: default_mode(),
            rate_hz: default_rate(),
            seed: default_seed(),
            trials: default_trials(),
            stop_timeout_ms: default_stop_timeout(),
            recovery_every: default_recovery_every(),
            lead_us: 0,
            command_delay: 0,
            external: Vec::new(),
            host: None,
        }
    }
}

/// One `[[process]]` entry.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Unique name (log file, output prefix, node name).
    pub name: Spanned<String>,
    /// Executable.
    pub exe: Spanned<String>,
    /// Arguments.
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Restart policy.
    #[serde(default)]
    pub restart: Restart,
    /// Restarts allowed with `on-failure` (within `restart_window_s`, if set).
    #[serde(default)]
    pub max_restarts: u32,
    /// Restart intensity: only restarts within the last this many seconds count against
    /// `max_restarts` (Erlang's intensity / period). Without it every restart counts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_window_s: Option<f64>,
    /// Delay before the first restart; doubled after each.
    #[serde(default = "default_backoff")]
    pub backoff_ms: u64,
    /// Restart strategy: processes that share a group are restarted together (Erlang's
    /// one-for-all); a process without one restarts alone (one-for-one). A lockstep run with
    /// recovery states always restarts as one group, from a trial boundary.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_group: Option<String>,
    /// Health check: a running process whose heartbeat ([`rivals_bus::health`]) has not moved for
    /// this many seconds is hung (frozen, stuck in a loop); it is killed, and its restart policy
    /// applies. 0 turns the check off.
    #[serde(default = "default_health_timeout")]
    pub health_timeout_s: f64,
    /// A clean exit of this process ends the run (the others are then stopped).
    #[serde(default)]
    pub ends_run: bool,
    /// Stop this process after every other one when the run ends (processes are otherwise
    /// stopped in reverse start order, the run's recorders after the rest): a hardware stand-in
    /// such as a servo-bus emulator, which the drivers talk to until they have stopped.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stop_last: bool,
    /// CPUs to pin the process to (empty: wherever the kernel puts it). CPUs the machine or
    /// the launcher's own affinity lacks are dropped with a warning ([`crate::affinity`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<usize>,
    /// Scheduling niceness, -20 (eager) to 19 (takes only what the others leave); set between
    /// fork and exec, so every thread of the process inherits it. Below 0 needs privileges.
    /// A recorder of small samples at 19 costs the lockstep run less.
    #[serde(default, skip_serializing_if = "is_default")]
    pub nice: i32,
    /// Topics published (default: asked from `exe --ports`).
    pub publishes: Option<Vec<Spanned<String>>>,
    /// Topics subscribed (default: asked from `exe --ports`).
    pub subscribes: Option<Vec<Spanned<String>>>,
}

impl ProcessSpec {
    /// An entry with every optional key at its default (as if only `name` and `exe` were written).
    pub fn new(name: &str, exe: &str) -> ProcessSpec {
        ProcessSpec {
            name: Spanned::new(0..0, name.to_string()),
            exe: Spanned::new(0..0, exe.to_string()),
            args: Vec::new(),
            env: BTreeMap::new(),
            restart: Restart::Never,
            max_restarts: 0,
            restart_window_s: None,
            backoff_ms: default_backoff(),
            restart_group: None,
            health_timeout_s: default_health_timeout(),
            ends_run: false,
            stop_last: false,
            cpus: Vec::new(),
            nice: 0,
            publishes: None,
            subscribes: None,
        }
    }

    /// With these arguments.
    pub fn args<S: AsRef<str>>(mut self, args: &[S]) -> ProcessSpec {
        self.args = args.iter().map(|a| a.as_ref().to_string()).collect();
        self
    }

    /// Its clean exit ends the run.
    pub fn ends_run(mut self) -> ProcessSpec {
        self.ends_run = true;
        self
    }
}

/// A parsed launch file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Arguments with their values (defaults, or `--set args.NAME=...`); `${NAME}` in strings
    /// uses them ([`crate::expand`]). Kept in the resolved file to show what a run used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub args: Option<toml::Table>,
    /// Run settings.
    #[serde(default)]
    pub run: RunSettings,
    /// Processes, in start order.
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
    /// Hosts of a split run (none: every process runs here).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub host: Vec<HostSpec>,
}

impl LaunchFile {
    /// The file as TOML text, readable by [`load`].
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a launch file serialises to TOML")
    }
}

/// A validated process, ready to start.
#[derive(Debug, Clone)]
pub struct ResolvedProcess {
    /// The entry as written (after overrides).
    pub spec: ProcessSpec,
    /// Absolute executable path.
    pub exe: PathBuf,
    /// Topics it publishes.
    pub publishes: Vec<String>,
    /// Topics it subscribes to.
    pub subscribes: Vec<String>,
    /// Its `--ports` declaration (with payload types), unless the launch file declared the
    /// topics itself.
    pub declared: Option<rivals_node::PortsDecl>,
}

impl ResolvedProcess {
    /// The payload type of one of its topics: as its `--ports` declared it, else the contract's.
    pub fn topic_type(&self, topic: &str) -> Option<String> {
        let declared = self.declared.as_ref().and_then(|d| d.inputs.iter().chain(&d.outputs).find(|p| p.topic == topic).map(|p| p.type_name.clone()));
        declared.or_else(|| rivals_contract::topics::find(topic).map(|t| t.type_name.to_string()))
    }

    /// True for a recorder the run planned for (it publishes the flow control, `log/ack`):
    /// lockstep sources pace themselves on it, and the launcher stops it after every other
    /// process, so it records what they publish until they end.
    pub fn records_the_run(&self) -> bool {
        self.publishes.iter().any(|t| t == rivals_contract::topics::LOG_ACK.name)
    }
}

/// A launch file that passed every check.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The file it came from.
    pub file: PathBuf,
    /// Settings after overrides.
    pub run: RunSettings,
    /// Processes in start order.
    pub processes: Vec<ResolvedProcess>,
    /// The launch file after overrides (for the manifest).
    pub resolved: LaunchFile,
}

impl Plan {
    /// Subscriber count per topic in the graph (lockstep publishers wait for them).
    pub fn expected_subscribers(&self) -> BTreeMap<String, usize> {
        let mut counts = BTreeMap::new();
        for p in &self.processes {
            for t in &p.subscribes {
                *counts.entry(t.clone()).or_insert(0) += 1;
            }
        }
        counts
    }

    /// The processes that record the run for it ([`ResolvedProcess::records_the_run`]).
    fn recorders(&self) -> impl Iterator<Item = &ResolvedProcess> {
        self.processes.iter().filter(|p| p.records_the_run())
    }

    /// The flow-control topic of the run's recorders (`log/ack`), if the graph has one.
    pub fn flow_control(&self) -> Option<String> {
        self.recorders().next().map(|_| rivals_contract::topics::LOG_ACK.name.to_string())
    }

    /// Frames a lockstep source may run ahead of the recorders' acknowledgements: what the
    /// shortest passive queue of what they subscribe to holds, minus one
    /// ([`rivals_contract::topics::recorder_lag`]); `None` without a recorder.
    pub fn recorder_lag(&self) -> Option<u64> {
        self.recorders().next()?;
        Some(rivals_contract::topics::recorder_lag(self.recorders().flat_map(|p| p.subscribes.iter().map(String::as_str))))
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
    (line, col)
}

struct Source<'a> {
    file: &'a Path,
    text: &'a str,
}

impl Source<'_> {
    fn error_at(&self, span: Option<std::ops::Range<usize>>, message: impl Into<String>) -> LaunchError {
        LaunchError { file: self.file.to_path_buf(), location: span.map(|s| line_col(self.text, s.start)), message: message.into() }
    }
}

/// Reads, overrides and validates a launch file. Nothing is started.
pub fn load(file: &Path, overrides: &[String]) -> Result<Plan, LaunchError> {
    let text = std::fs::read_to_string(file).map_err(|e| LaunchError { file: file.to_path_buf(), location: None, message: format!("cannot read launch file: {e}") })?;
    let src = Source { file, text: &text };
    let table: toml::Table = toml::from_str(&text).map_err(|e| src.error_at(e.span(), e.message().to_string()))?;
    if crate::expand::needed(&table) || text.contains("${launch_dir}") {
        return load_expanded(&src, table, overrides);
    }
    let original: LaunchFile = toml::from_str(&text).map_err(|e| src.error_at(e.span(), e.message().to_string()))?;

    let parsed = if overrides.is_empty() {
        original.clone()
    } else {
        let mut table = table;
        for o in overrides {
            apply_override(&mut table, o).map_err(|m| src.error_at(None, format!("--set {o}: {m}")))?;
        }
        let resolved = toml::to_string(&table).expect("a TOML table serialises");
        toml::from_str::<LaunchFile>(&resolved).map_err(|e| src.error_at(None, format!("after --set overrides: {}", e.message())))?
    };
    validate(&src, Some(&original), parsed, !overrides.is_empty())
}

/// A launch file with includes or arguments: merged, `--set args.*` applied, substituted, the
/// other overrides applied, then validated (errors name the keys; the merged file has no lines).
fn load_expanded(src: &Source, table: toml::Table, overrides: &[String]) -> Result<Plan, LaunchError> {
    let mut table = crate::expand::merge_includes(src.file, table, &mut Vec::new())?;
    let (arg_sets, other_sets): (Vec<&String>, Vec<&String>) = overrides.iter().partition(|o| o.trim_start().starts_with("args."));
    for o in arg_sets {
        let name = o.trim_start().trim_start_matches("args.").split('=').next().unwrap_or("").trim();
        let declared = table.get("args").and_then(toml::Value::as_table).is_some_and(|a| a.contains_key(name));
        if !declared {
            return Err(src.error_at(None, format!("--set {o}: the launch file declares no argument {name:?} in [args]")));
        }
        apply_override(&mut table, o).map_err(|m| src.error_at(None, format!("--set {o}: {m}")))?;
    }
    crate::expand::substitute(src.file, &mut table)?;
    for o in other_sets {
        apply_override(&mut table, o).map_err(|m| src.error_at(None, format!("--set {o}: {m}")))?;
    }
    let resolved = toml::to_string(&table).expect("a TOML table serialises");
    let parsed = toml::from_str::<LaunchFile>(&resolved).map_err(|e| src.error_at(None, format!("after includes and arguments: {}", e.message())))?;
    validate(src, None, parsed, true)
}

/// Applies `key=value` to the document. Keys are dotted paths; `process.<name>.<key>` addresses
/// the process entry with that name. The value is parsed as TOML, else taken as a string.
pub(crate) fn apply_override(table: &mut toml::Table, spec: &str) -> Result<(), String> {
    let (key, raw) = spec.split_once('=').ok_or("expected key=value")?;
    let key = key.trim();
    if key.is_empty() {
        return Err("empty key".into());
    }
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}")).ok().and_then(|mut t| t.remove("v")).unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    let (target, rest): (&mut toml::Table, &[&str]) = if parts[0] == "process" {
        let name = parts.get(1).ok_or("expected process.<name>.<key>")?;
        if parts.len() < 3 {
            return Err("expected process.<name>.<key>".into());
        }
        let procs = table.get_mut("process").and_then(|v| v.as_array_mut()).ok_or("the launch file has no [[process]] entries")?;
        let entry = procs.iter_mut().filter_map(|v| v.as_table_mut()).find(|t| t.get("name").and_then(|n| n.as_str()) == Some(*name)).ok_or_else(|| format!("no process named {name:?}"))?;
        (entry, &parts[2..])
    } else {
        (table, &parts[..])
    };
    let mut cur = target;
    for p in &rest[..rest.len() - 1] {
        cur = cur.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new())).as_table_mut().ok_or_else(|| format!("{p} is not a table"))?;
    }
    cur.insert(rest[rest.len() - 1].to_string(), value);
    Ok(())
}

fn validate(src: &Source, original: Option<&LaunchFile>, parsed: LaunchFile, overridden: bool) -> Result<Plan, LaunchError> {
    let mode = match rivals_bus::ClockMode::parse(&parsed.run.mode, parsed.run.rate_hz) {
        Ok(mode) => mode,
        Err(m) => {
            let span = locate_key(src.text, "mode");
            return Err(src.error_at(span, format!("run.mode / run.rate_hz: {m}")));
        }
    };
    if let Err(m) = rivals_node::settings::check_command_delay(parsed.run.command_delay, &mode) {
        let span = locate_key(src.text, "command_delay");
        return Err(src.error_at(span, format!("run.command_delay: {m}")));
    }
    if parsed.process.is_empty() {
        return Err(src.error_at(None, "no [[process]] entries: nothing to launch"));
    }
    // Spans come from the file as written; overrides keep the process list (they address
    // processes by name), so index i of `original` is entry i of `parsed`.
    let span_of = |i: usize, f: fn(&ProcessSpec) -> std::ops::Range<usize>| original.and_then(|o| o.process.get(i)).map(f);
    let suffix = if overridden { " (after --set overrides)" } else { "" };

    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, p) in parsed.process.iter().enumerate() {
        let name = p.name.get_ref().as_str();
        if !valid_name(name) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process.name {name:?}: use letters, digits, '-' and '_'")));
        }
        if let Some(first) = seen.insert(name, i) {
            let first_line = span_of(first, |p| p.name.span()).map(|s| line_col(src.text, s.start).0).unwrap_or(0);
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process.name: duplicate process name {name:?} (first defined on line {first_line})")));
        }
        if p.restart == Restart::Never && p.max_restarts > 0 {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: max_restarts = {} needs restart = \"on-failure\"", p.max_restarts)));
        }
        if !(p.health_timeout_s.is_finite() && p.health_timeout_s >= 0.0) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: health_timeout_s = {}: must be a number of seconds, 0 or more", p.health_timeout_s)));
        }
        if let Some(c) = p.cpus.iter().find(|&&c| c > crate::affinity::MAX_CPU) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: cpus: {c} is not a CPU number (0 to {})", crate::affinity::MAX_CPU)));
        }
        if !(crate::affinity::NICE_RANGE).contains(&p.nice) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: nice = {}: must be -20 to 19", p.nice)));
        }
        if let Some(g) = p.restart_group.as_deref().filter(|g| g.is_empty()) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: restart_group = {g:?}: name the group")));
        }
        if let Some(w) = p.restart_window_s.filter(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(src.error_at(span_of(i, |p| p.name.span()), format!("process {name:?}: restart_window_s = {w}: must be a positive number of seconds")));
        }
    }

    let selected = select_host(src, original, &parsed)?;
    let base = src.file.parent().unwrap_or(Path::new("."));
    let mut processes = Vec::new();
    // The index in the file of each entry of `processes` (for error locations).
    let mut index_in_file = Vec::new();
    for (i, p) in parsed.process.iter().enumerate().filter(|(i, _)| selected.contains(i)) {
        index_in_file.push(i);
        let exe = resolve_exe(base, p.exe.get_ref()).ok_or_else(|| {
            src.error_at(
                span_of(i, |p| p.exe.span()),
                format!("process {:?}: exe {:?} not found (looked next to the rivals binary and on $PATH; build it with `cargo build`){suffix}", p.name.get_ref(), p.exe.get_ref()),
            )
        })?;
        let (publishes, subscribes, declared) = match (&p.publishes, &p.subscribes) {
            (None, None) => query_ports(&exe, &p.args).map(|d| (d.outputs.iter().map(|p| p.topic.clone()).collect(), d.inputs.iter().map(|p| p.topic.clone()).collect(), Some(d))).map_err(|e| {
                let message = match e {
                    // The process refused its arguments: its own words are the whole story.
                    PortsError::Refused(m) => m,
                    PortsError::NoDeclaration(m) => format!("{m}; declare `publishes` and `subscribes` for executables that do not answer --ports"),
                };
                src.error_at(span_of(i, |p| p.exe.span()), format!("process {:?}: {message}", p.name.get_ref()))
            })?,
            (pubs, subs) => (pubs.iter().flatten().map(|s| s.get_ref().clone()).collect(), subs.iter().flatten().map(|s| s.get_ref().clone()).collect(), None),
        };
        processes.push(ResolvedProcess { spec: p.clone(), exe, publishes, subscribes, declared });
    }

    // Optional inputs (a recorder's "every service") that nobody in this graph feeds are not
    // part of the graph.
    let published: std::collections::HashSet<String> = processes.iter().flat_map(|p| p.publishes.iter().cloned()).chain(parsed.run.external.iter().cloned()).collect();
    for p in processes.iter_mut() {
        let optional: Vec<String> = p.declared.iter().flat_map(|d| d.inputs.iter().filter(|i| i.optional).map(|i| i.topic.clone())).collect();
        p.subscribes.retain(|t| published.contains(t) || !optional.contains(t));
    }

    // Single-writer topics (the contract's QoS says so): one publisher in the whole graph.
    for info in rivals_contract::topics::ALL_TOPICS.iter().filter(|t| t.qos.single_writer()) {
        let writers: Vec<(usize, &str)> = processes.iter().enumerate().filter(|(_, p)| p.publishes.iter().any(|t| t == info.name)).map(|(i, p)| (i, p.spec.name.get_ref().as_str())).collect();
        if let [(_, first), (i, second), ..] = writers.as_slice() {
            let i = &index_in_file[*i];
            let also_external = if parsed.run.external.iter().any(|t| t == info.name) { " (and it is listed as external)" } else { "" };
            return Err(src.error_at(span_of(*i, |p| p.name.span()), format!("topic {:?} has one writer per run, but processes {first:?} and {second:?} both publish it{also_external}", info.name)));
        }
        if let ([(i, only)], true) = (writers.as_slice(), parsed.run.external.iter().any(|t| t == info.name)) {
            let i = &index_in_file[*i];
            return Err(src.error_at(span_of(*i, |p| p.name.span()), format!("topic {:?} has one writer per run: process {only:?} publishes it, so it cannot also be external", info.name)));
        }
    }
    if let Some(t) = parsed.run.external.iter().find(|t| rivals_contract::topics::find(t).is_none()) {
        return Err(src.error_at(locate_key(src.text, "external"), format!("run.external: {t:?} is not a topic of the contract")));
    }
    for (i, p) in processes.iter().enumerate() {
        for (j, topic) in p.subscribes.iter().enumerate() {
            let published = processes.iter().any(|q| q.publishes.contains(topic)) || parsed.run.external.contains(topic);
            if !published {
                let span = original.and_then(|o| o.process.get(index_in_file[i])).and_then(|o| o.subscribes.as_ref().and_then(|s| s.get(j)).map(|s| s.span()).or(Some(o.name.span())));
                return Err(src.error_at(
                    span,
                    format!("process {:?} subscribes to {topic:?}, but no process in this launch file publishes it (list topics that come from elsewhere in `[run] external`)", p.spec.name.get_ref()),
                ));
            }
        }
    }

    Ok(Plan { file: src.file.to_path_buf(), run: parsed.run.clone(), processes, resolved: parsed })
}

/// A process or host name: letters, digits, `-` and `_`.
fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The override that makes a launcher run `host`'s part of a split file (`--host NAME`).
pub fn host_override(host: &str) -> String {
    format!("run.host={host:?}")
}

/// The file's processes this launcher runs: all of them, or with `[[host]]` groups those of
/// `run.host`. Every group is checked: known, unique names; each process on exactly one host.
fn select_host(src: &Source, original: Option<&LaunchFile>, parsed: &LaunchFile) -> Result<Vec<usize>, LaunchError> {
    let all: Vec<usize> = (0..parsed.process.len()).collect();
    let host_span = |h: usize| original.and_then(|o| o.host.get(h)).map(|h| h.name.span());
    if parsed.host.is_empty() {
        return match &parsed.run.host {
            Some(h) => Err(src.error_at(locate_key(src.text, "host"), format!("run.host = {h:?}, but the file declares no [[host]] groups"))),
            None => Ok(all),
        };
    }
    let mut owner: HashMap<&str, &str> = HashMap::new();
    for (h, host) in parsed.host.iter().enumerate() {
        let name = host.name.get_ref().as_str();
        if !valid_name(name) {
            return Err(src.error_at(host_span(h), format!("host.name {name:?}: use letters, digits, '-' and '_'")));
        }
        if parsed.host[..h].iter().any(|o| o.name.get_ref() == name) {
            return Err(src.error_at(host_span(h), format!("host.name: duplicate host {name:?}")));
        }
        for (k, p) in host.processes.iter().enumerate() {
            let span = original.and_then(|o| o.host.get(h)).and_then(|o| o.processes.get(k)).map(|p| p.span());
            let p = p.get_ref().as_str();
            if !parsed.process.iter().any(|q| q.name.get_ref() == p) {
                return Err(src.error_at(span, format!("host {name:?}: no process named {p:?}")));
            }
            if let Some(other) = owner.insert(p, name) {
                return Err(src.error_at(span, format!("process {p:?} is on two hosts, {other:?} and {name:?}")));
            }
        }
    }
    if let Some(p) = parsed.process.iter().find(|p| !owner.contains_key(p.name.get_ref().as_str())) {
        return Err(src.error_at(None, format!("process {:?} is on no [[host]]: with host groups, every process names its host", p.name.get_ref())));
    }
    let names: Vec<&str> = parsed.host.iter().map(|h| h.name.get_ref().as_str()).collect();
    let Some(chosen) = &parsed.run.host else {
        return Err(src.error_at(None, format!("the file splits the run over the hosts {names:?}: choose the one this launcher runs with --host NAME")));
    };
    if !names.contains(&chosen.as_str()) {
        return Err(src.error_at(locate_key(src.text, "host"), format!("run.host = {chosen:?}: the file's hosts are {names:?}")));
    }
    Ok(all.into_iter().filter(|&i| owner.get(parsed.process[i].name.get_ref().as_str()) == Some(&chosen.as_str())).collect())
}

/// The names of a launch file's `[[host]]` groups (empty for a one-host file); the file is
/// only parsed (for `rivals check`, which checks every host's part).
pub fn host_names(file: &Path) -> Vec<String> {
    let parsed = std::fs::read_to_string(file).ok().and_then(|t| toml::from_str::<toml::Table>(&t).ok());
    let hosts = parsed.as_ref().and_then(|t| t.get("host")).and_then(toml::Value::as_array);
    hosts.into_iter().flatten().filter_map(|h| h.get("name").and_then(toml::Value::as_str).map(str::to_string)).collect()
}

fn locate_key(text: &str, key: &str) -> Option<std::ops::Range<usize>> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let t = line.trim_start();
        if t.starts_with(key) && t[key.len()..].trim_start().starts_with('=') {
            let start = offset + (line.len() - t.len());
            return Some(start..start + key.len());
        }
        offset += line.len();
    }
    None
}

/// Finds an executable: a path with '/' is relative to the launch file; a bare name is looked up
/// next to the running `rivals` binary, then on `$PATH`.
pub fn resolve_exe(base: &Path, exe: &str) -> Option<PathBuf> {
    let is_exec = |p: &Path| {
        use std::os::unix::fs::PermissionsExt;
        p.is_file() && p.metadata().map(|m| m.permissions().mode() & 0o111 != 0).unwrap_or(false)
    };
    if exe.contains('/') {
        let p = base.join(exe);
        return is_exec(&p).then(|| p.canonicalize().unwrap_or(p));
    }
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Ok(me) = std::env::current_exe()
        && let Some(d) = me.parent()
    {
        dirs.push(d.to_path_buf());
        // `cargo test` binaries live in target/<profile>/deps: also look one level up.
        if d.ends_with("deps") {
            dirs.extend(d.parent().map(Path::to_path_buf));
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        dirs.extend(std::env::split_paths(&path));
    }
    dirs.into_iter().map(|d| d.join(exe)).find(|p| is_exec(p))
}

/// Why a process's `--ports` answer could not be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum PortsError {
    /// The process ran and refused (its arguments, most often): its own error, verbatim.
    Refused(String),
    /// It could not be run, or it printed no port declaration (not a rivals process).
    NoDeclaration(String),
}

/// Asks a rivals process which topics it publishes and subscribes to, given its arguments:
/// `exe args... --ports` prints its port declaration as JSON ([`rivals_node::PortsDecl`]).
/// A failure shows the process's own error message verbatim.
pub(crate) fn query_ports(exe: &Path, args: &[String]) -> Result<rivals_node::PortsDecl, PortsError> {
    let out = Command::new(exe).args(args).arg("--ports").output().map_err(|e| PortsError::NoDeclaration(format!("cannot run {} --ports: {e}", exe.display())))?;
    let name = exe.file_name().map_or_else(|| exe.display().to_string(), |n| n.to_string_lossy().to_string());
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let said = err.trim_end().lines().filter(|l| !l.trim().is_empty()).map(|l| format!("  {name}: {l}")).collect::<Vec<_>>().join("\n");
        return Err(PortsError::Refused(format!("`{name} {}` refused its arguments ({}):\n{said}", args.join(" "), describe_exit(out.status))));
    }
    rivals_node::PortsDecl::from_json(&String::from_utf8_lossy(&out.stdout)).map_err(|e| PortsError::NoDeclaration(format!("`{} --ports` did not print a port declaration: {e}", exe.display())))
}

fn describe_exit(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "failed".into(),
    }
}

/// Plans built in memory, for the tests of the modules that read them.
#[cfg(test)]
pub(crate) mod test_plans {
    use super::*;

    /// A process of `publishes` and `subscribes` (its exe `/bin/true`).
    pub fn process(name: &str, publishes: &[&str], subscribes: &[&str]) -> ResolvedProcess {
        ResolvedProcess {
            spec: ProcessSpec::new(name, "x"),
            exe: "/bin/true".into(),
            publishes: publishes.iter().map(|s| s.to_string()).collect(),
            subscribes: subscribes.iter().map(|s| s.to_string()).collect(),
            declared: None,
        }
    }

    /// A plan of `processes` from `file`, with default run settings.
    pub fn plan(file: &str, processes: Vec<ResolvedProcess>) -> Plan {
        Plan { file: file.into(), run: RunSettings::default(), processes, resolved: LaunchFile { args: None, run: RunSettings::default(), process: Vec::new(), host: Vec::new() } }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorder_lag_is_what_the_recorders_queues_hold() {
        use rivals_contract::topics::{SENSOR_DRAINED, SMALL_DRAINED};
        let sim: (&str, &[&str], &[&str]) = ("sim", &["camera/passer/omni", "world/ground_truth"], &["command/passer", "log/ack"]);
        let plan_of = |ps: &[(&str, &[&str], &[&str])]| test_plans::plan("x.toml", ps.iter().map(|(n, p, s)| test_plans::process(n, p, s)).collect());
        assert_eq!((plan_of(&[sim]).flow_control(), plan_of(&[sim]).recorder_lag()), (None, None));
        let small = plan_of(&[sim, ("logger", &["log/ack"], &["log/drain", "world/ground_truth", "command/passer"])]);
        assert_eq!(small.flow_control().as_deref(), Some("log/ack"));
        assert_eq!(small.recorder_lag(), Some(SMALL_DRAINED as u64 - 1));
        // A second recorder of camera frames: the sources keep to the shorter queues.
        let both = plan_of(&[sim, ("logger", &["log/ack"], &["world/ground_truth"]), ("frames", &["log/ack"], &["camera/passer/omni"])]);
        assert_eq!(both.recorder_lag(), Some(SENSOR_DRAINED as u64 - 1));
    }

    #[test]
    fn line_and_column_are_one_based() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 7), (2, 2));
    }

    #[test]
    fn overrides_address_run_keys_and_processes_by_name() {
        let mut t: toml::Table = toml::from_str("[run]\nseed = 1\n[[process]]\nname = \"a\"\nexe = \"x\"\n[[process]]\nname = \"b\"\nexe = \"y\"\n").unwrap();
        apply_override(&mut t, "run.seed=7").unwrap();
        apply_override(&mut t, "process.b.args=[\"--fast\"]").unwrap();
        apply_override(&mut t, "run.mode=realtime").unwrap();
        assert_eq!(t["run"]["seed"].as_integer(), Some(7));
        assert_eq!(t["run"]["mode"].as_str(), Some("realtime"));
        assert_eq!(t["process"][1]["args"][0].as_str(), Some("--fast"));
        assert!(apply_override(&mut t, "process.zz.args=[]").unwrap_err().to_string().contains("no process named"));
        assert!(apply_override(&mut t, "novalue").is_err());
    }
}
