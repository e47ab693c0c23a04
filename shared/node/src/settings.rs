//! The run's settings every node gets, read from the environment in one place.
//!
//! The launcher writes them with [`Settings::to_env`]; a process reads them with
//! [`Settings::from_env`], and a value that does not parse stops it with an error naming the
//! variable and the value. No other code reads `RIVALS_*` variables.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Default realtime rate: the paper's 30 Hz camera.
pub const DEFAULT_RATE_HZ: f64 = 30.0;

/// The clock mode of a run.
///
/// * **Lockstep**: the source is the clock master. It publishes frame k+1 only after every
///   barrier input delivered frame k; every consumer processes every sample in order. A run is a
///   pure function of its config and seed.
/// * **Realtime**: the source publishes at a fixed rate; consumers act on what arrived; a frame
///   whose barrier inputs did not arrive in time counts as a deadline miss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "kebab-case")]
pub enum ClockMode {
    /// Deterministic: frame k+1 after all barrier inputs of frame k.
    Lockstep,
    /// Fixed rate, deadline misses counted.
    Realtime {
        /// Frames per second.
        rate_hz: f64,
    },
}

/// A clock mode that does not exist, or a realtime rate out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClockModeError {
    /// Neither `lockstep` nor `realtime`.
    #[error("unknown mode {0:?}: expected \"lockstep\" or \"realtime\"")]
    UnknownMode(String),
    /// A realtime rate outside (0, 10000] Hz.
    #[error("rate_hz must be in (0, 10000], got {0}")]
    Rate(f64),
}

impl ClockMode {
    /// Parses a mode name and rate (`lockstep`, or `realtime` at `rate_hz`).
    pub fn parse(mode: &str, rate_hz: f64) -> Result<ClockMode, ClockModeError> {
        match mode {
            "lockstep" => Ok(ClockMode::Lockstep),
            "realtime" if rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 10_000.0 => Ok(ClockMode::Realtime { rate_hz }),
            "realtime" => Err(ClockModeError::Rate(rate_hz)),
            other => Err(ClockModeError::UnknownMode(other.to_string())),
        }
    }

    /// The mode's name.
    pub fn name(&self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime { .. } => "realtime",
        }
    }

    /// The realtime rate (the default rate in lockstep).
    pub fn rate_hz(&self) -> f64 {
        match self {
            ClockMode::Lockstep => DEFAULT_RATE_HZ,
            ClockMode::Realtime { rate_hz } => *rate_hz,
        }
    }

    /// The frame period in realtime mode.
    pub fn period(&self) -> Option<Duration> {
        match self {
            ClockMode::Lockstep => None,
            ClockMode::Realtime { rate_hz } => Some(Duration::from_secs_f64(1.0 / rate_hz)),
        }
    }

    /// True in lockstep mode.
    pub fn is_lockstep(&self) -> bool {
        matches!(self, ClockMode::Lockstep)
    }
}

/// A run setting that is missing or does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SettingsError {
    /// A variable's value does not parse.
    #[error("{var}={value:?} is not valid: {reason}")]
    Invalid {
        /// The variable.
        var: &'static str,
        /// Its value.
        value: String,
        /// What was expected.
        reason: String,
    },
    /// A required variable is not set.
    #[error("{var} is not set: start this process through `rivals launch`")]
    Missing {
        /// The variable.
        var: &'static str,
    },
}

/// The settings of a run, the same for every node of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Run id (`[a-z0-9-]{1,32}`): isolates the run's shared memory.
    pub run_id: String,
    /// The process's name in the launch file (its node name and log name).
    pub process: String,
    /// Clock mode and rate.
    pub mode: ClockMode,
    /// Seed of every random choice of the run.
    pub seed: u64,
    /// Trials the source runs.
    pub trials: u32,
    /// The run directory (logs, checkpoints, records), if any.
    pub run_dir: Option<PathBuf>,
    /// Subscribers the launcher's graph has per topic: lockstep publishers wait for them before
    /// their first sample, so no consumer misses frame 0.
    pub subscribers: BTreeMap<String, usize>,
    /// A recorder's flow-control topic (`log/ack`) when the graph has a recorder.
    pub flow_control: Option<String>,
    /// Frames a lockstep source may run ahead of the recorder's acknowledgements (the launcher
    /// derives it from what the graph's recorders record, `rivals_contract::topics::recorder_lag`;
    /// `None`: the lag every recorder admits).
    pub recorder_lag: Option<u64>,
    /// How long a wait polls before it blocks, µs (`None`: the bus's default).
    pub spin_us: Option<u64>,
    /// Realtime: how long before each period boundary a wait starts polling for its frame (a
    /// source: for its tick), µs (`None` or 0: never, sleep until it comes; see
    /// `rivals_bus::Cadence`).
    pub lead_us: Option<u64>,
    /// Stateful nodes save their state every this many trials (0: no recovery), see
    /// [`crate::recovery`].
    pub recovery_every: u32,
    /// Resume from this trial boundary (set by the launcher when it restarts a run).
    pub resume: Option<u32>,
    /// Fault injection for tests: the process kills itself with SIGKILL once it has published
    /// this frame (only when it is not resuming).
    pub kill_at_frame: Option<u64>,
    /// Fault injection for tests: the process freezes itself with SIGSTOP once it has published
    /// this frame (only when it is not resuming), as a hung process would hang.
    pub stop_at_frame: Option<u64>,
    /// The run's epoch, `CLOCK_MONOTONIC` ns, the same for every process: realtime sources
    /// (cameras) number frames by the period since it, so frames of one instant agree.
    pub epoch_ns: Option<u64>,
    /// How often this process was restarted before this start (0: its first start). Fault
    /// injection fires in the first start only.
    pub restarts: u32,
    /// Lockstep: the frames a robot's command comes late to the world (0: the command of frame
    /// k moves the world from frame k to k+1; 1: from k+1 to k+2, as a camera-to-motor latency
    /// of one frame would). With a delay the sim steps on while perception and the agents work
    /// on the frame before, so the run's processes overlap (see `rivals_nodes::SimNode`).
    /// At most [`MAX_COMMAND_DELAY`]; realtime runs take 0.
    pub command_delay: u32,
}

/// The largest [`Settings::command_delay`]: with a delay of `d` frames `d + 1` camera frames of
/// each camera may be in flight, and a camera's subscriber queues hold 4
/// (`rivals_contract::Qos::SENSOR`).
pub const MAX_COMMAND_DELAY: u32 = 3;

impl Default for Settings {
    fn default() -> Self {
        Settings {
            run_id: String::new(),
            process: String::new(),
            mode: ClockMode::Lockstep,
            seed: 1,
            trials: 10,
            run_dir: None,
            subscribers: BTreeMap::new(),
            flow_control: None,
            recorder_lag: None,
            spin_us: None,
            lead_us: None,
            recovery_every: 0,
            resume: None,
            kill_at_frame: None,
            stop_at_frame: None,
            epoch_ns: None,
            restarts: 0,
            command_delay: 0,
        }
    }
}

/// Why a [`Settings::command_delay`] cannot be a run's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommandDelayError {
    /// Longer than [`MAX_COMMAND_DELAY`].
    #[error("at most {MAX_COMMAND_DELAY} frames (a camera's queues hold 4 frames), got {0}")]
    TooLong(u32),
    /// A delay in a realtime run.
    #[error("a command delay applies to lockstep runs only (realtime commands act when they come)")]
    Realtime,
}

/// Checks that `delay` can be the command delay of a run in `mode`.
pub fn check_command_delay(delay: u32, mode: &ClockMode) -> Result<(), CommandDelayError> {
    if delay > MAX_COMMAND_DELAY {
        return Err(CommandDelayError::TooLong(delay));
    }
    if delay > 0 && !mode.is_lockstep() {
        return Err(CommandDelayError::Realtime);
    }
    Ok(())
}

/// The variables, in one list: (variable, what it carries).
pub const VARIABLES: &[(&str, &str)] = &[
    (Settings::RUN_ID, "run id"),
    (Settings::PROCESS, "process name"),
    (Settings::MODE, "lockstep | realtime"),
    (Settings::RATE_HZ, "realtime rate, Hz"),
    (Settings::SEED, "seed"),
    (Settings::TRIALS, "trials"),
    (Settings::RUN_DIR, "run directory"),
    (Settings::SUBSCRIBERS, "topic=count,..."),
    (Settings::FLOW_CONTROL, "recorder flow-control topic"),
    (Settings::RECORDER_LAG, "lockstep: frames a source may run ahead of the recorder"),
    (Settings::SPIN_US, "poll before blocking, us (tuning)"),
    (Settings::LEAD_US, "realtime: poll from this long before each frame, us (tuning; unset or 0: off)"),
    (Settings::RECOVERY_EVERY, "trials between recovery states (0: off)"),
    (Settings::RESUME, "trial boundary to resume from"),
    (Settings::KILL_AT_FRAME, "fault injection: SIGKILL self after this frame"),
    (Settings::STOP_AT_FRAME, "fault injection: SIGSTOP self after this frame"),
    (Settings::EPOCH_NS, "the run's epoch, CLOCK_MONOTONIC ns (realtime frame numbers)"),
    (Settings::RESTARTS, "restarts of this process before this start"),
    (Settings::COMMAND_DELAY, "lockstep: frames a command comes late to the world (0-3)"),
];

impl Settings {
    /// Variable of [`Settings::run_id`].
    pub const RUN_ID: &'static str = "RIVALS_RUN_ID";
    /// Variable of [`Settings::process`].
    pub const PROCESS: &'static str = "RIVALS_PROCESS_NAME";
    /// Variable of the mode name.
    pub const MODE: &'static str = "RIVALS_MODE";
    /// Variable of the realtime rate.
    pub const RATE_HZ: &'static str = "RIVALS_RATE_HZ";
    /// Variable of [`Settings::seed`].
    pub const SEED: &'static str = "RIVALS_SEED";
    /// Variable of [`Settings::trials`].
    pub const TRIALS: &'static str = "RIVALS_TRIALS";
    /// Variable of [`Settings::run_dir`].
    pub const RUN_DIR: &'static str = "RIVALS_RUN_DIR";
    /// Variable of [`Settings::subscribers`].
    pub const SUBSCRIBERS: &'static str = "RIVALS_SUBSCRIBERS";
    /// Variable of [`Settings::flow_control`].
    pub const FLOW_CONTROL: &'static str = "RIVALS_FLOW_CONTROL";
    /// Variable of [`Settings::recorder_lag`].
    pub const RECORDER_LAG: &'static str = "RIVALS_RECORDER_LAG";
    /// Variable of [`Settings::spin_us`].
    pub const SPIN_US: &'static str = "RIVALS_SPIN_US";
    /// Variable of [`Settings::lead_us`].
    pub const LEAD_US: &'static str = "RIVALS_LEAD_US";
    /// Variable of [`Settings::recovery_every`].
    pub const RECOVERY_EVERY: &'static str = "RIVALS_RECOVERY_EVERY";
    /// Variable of [`Settings::resume`].
    pub const RESUME: &'static str = "RIVALS_RESUME_TRIAL";
    /// Variable of [`Settings::kill_at_frame`].
    pub const KILL_AT_FRAME: &'static str = "RIVALS_FAULT_KILL_AT_FRAME";
    /// Variable of [`Settings::stop_at_frame`].
    pub const STOP_AT_FRAME: &'static str = "RIVALS_FAULT_STOP_AT_FRAME";
    /// Variable of [`Settings::epoch_ns`].
    pub const EPOCH_NS: &'static str = "RIVALS_EPOCH_NS";
    /// Variable of [`Settings::restarts`].
    pub const RESTARTS: &'static str = "RIVALS_RESTARTS";
    /// Variable of [`Settings::command_delay`].
    pub const COMMAND_DELAY: &'static str = "RIVALS_COMMAND_DELAY";

    /// Reads the settings from this process's environment.
    pub fn from_env() -> Result<Settings, SettingsError> {
        Settings::from_vars(|name| std::env::var(name).ok())
    }

    /// Reads the settings through `get` (tests pass a map).
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Settings, SettingsError> {
        fn parse<T: std::str::FromStr>(var: &'static str, value: Option<String>, default: T, what: &str) -> Result<T, SettingsError> {
            match value {
                None => Ok(default),
                Some(v) => v.trim().parse().map_err(|_| SettingsError::Invalid { var, value: v, reason: format!("expected {what}") }),
            }
        }
        let d = Settings::default();
        let run_id = get(Self::RUN_ID).ok_or(SettingsError::Missing { var: Self::RUN_ID })?;
        let rate = parse(Self::RATE_HZ, get(Self::RATE_HZ), DEFAULT_RATE_HZ, "a number")?;
        let mode_name = get(Self::MODE).unwrap_or_else(|| "lockstep".into());
        let mode = ClockMode::parse(&mode_name, rate).map_err(|e| SettingsError::Invalid { var: Self::MODE, value: mode_name.clone(), reason: e.to_string() })?;
        let subscribers = match get(Self::SUBSCRIBERS) {
            None => BTreeMap::new(),
            Some(v) => parse_subscribers(&v).map_err(|reason| SettingsError::Invalid { var: Self::SUBSCRIBERS, value: v.clone(), reason })?,
        };
        let flow_control = match get(Self::FLOW_CONTROL).filter(|v| !v.is_empty()) {
            None => None,
            Some(v) if rivals_contract::topics::find(&v).is_some() => Some(v),
            Some(v) => return Err(SettingsError::Invalid { var: Self::FLOW_CONTROL, value: v, reason: "not a topic of the contract".into() }),
        };
        // The process name builds paths in the run directory (logs, heartbeats, states): letters,
        // digits, '-' and '_' only, so no name reaches outside it.
        let process = get(Self::PROCESS).unwrap_or_default();
        if !process.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') || process.len() > 64 {
            return Err(SettingsError::Invalid { var: Self::PROCESS, value: process, reason: "use letters, digits, '-' and '_' (at most 64)".into() });
        }
        // A lag longer than the recorder's queues would lose samples: only the contract's lags.
        let recorder_lag = get(Self::RECORDER_LAG).map(|v| parse(Self::RECORDER_LAG, Some(v), 0u64, "a number of frames")).transpose()?;
        if let Some(lag) = recorder_lag.filter(|&l| l == 0 || l > rivals_contract::topics::MAX_RECORDER_LAG) {
            return Err(SettingsError::Invalid {
                var: Self::RECORDER_LAG,
                value: lag.to_string(),
                reason: format!("expected 1 to {} frames (a recorder's longest queue minus one)", rivals_contract::topics::MAX_RECORDER_LAG),
            });
        }
        let command_delay: u32 = parse(Self::COMMAND_DELAY, get(Self::COMMAND_DELAY), 0, "a number of frames")?;
        if let Err(e) = check_command_delay(command_delay, &mode) {
            return Err(SettingsError::Invalid { var: Self::COMMAND_DELAY, value: command_delay.to_string(), reason: e.to_string() });
        }
        Ok(Settings {
            command_delay,
            run_id,
            process,
            mode,
            seed: parse(Self::SEED, get(Self::SEED), d.seed, "an unsigned integer")?,
            trials: parse(Self::TRIALS, get(Self::TRIALS), d.trials, "an unsigned integer")?,
            run_dir: get(Self::RUN_DIR).filter(|v| !v.is_empty()).map(PathBuf::from),
            subscribers,
            flow_control,
            recorder_lag,
            spin_us: get(Self::SPIN_US).map(|v| parse(Self::SPIN_US, Some(v), 0, "microseconds")).transpose()?,
            lead_us: get(Self::LEAD_US).map(|v| parse(Self::LEAD_US, Some(v), 0, "microseconds")).transpose()?,
            recovery_every: parse(Self::RECOVERY_EVERY, get(Self::RECOVERY_EVERY), d.recovery_every, "an unsigned integer")?,
            resume: get(Self::RESUME).map(|v| parse(Self::RESUME, Some(v), 0, "a trial number")).transpose()?,
            kill_at_frame: get(Self::KILL_AT_FRAME).map(|v| parse(Self::KILL_AT_FRAME, Some(v), 0, "a frame number")).transpose()?,
            stop_at_frame: get(Self::STOP_AT_FRAME).map(|v| parse(Self::STOP_AT_FRAME, Some(v), 0, "a frame number")).transpose()?,
            epoch_ns: get(Self::EPOCH_NS).map(|v| parse(Self::EPOCH_NS, Some(v), 0, "CLOCK_MONOTONIC nanoseconds")).transpose()?,
            restarts: get(Self::RESTARTS).map(|v| parse(Self::RESTARTS, Some(v), 0, "a count")).transpose()?.unwrap_or(0) as u32,
        })
    }

    /// The environment a process of this run gets.
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        let mut env = vec![
            (Self::RUN_ID, self.run_id.clone()),
            (Self::PROCESS, self.process.clone()),
            (Self::MODE, self.mode.name().to_string()),
            (Self::RATE_HZ, self.mode.rate_hz().to_string()),
            (Self::SEED, self.seed.to_string()),
            (Self::TRIALS, self.trials.to_string()),
            (Self::SUBSCRIBERS, format_subscribers(&self.subscribers)),
            (Self::FLOW_CONTROL, self.flow_control.clone().unwrap_or_default()),
        ];
        if let Some(d) = &self.run_dir {
            env.push((Self::RUN_DIR, d.display().to_string()));
        }
        if let Some(lag) = self.recorder_lag {
            env.push((Self::RECORDER_LAG, lag.to_string()));
        }
        if let Some(us) = self.spin_us {
            env.push((Self::SPIN_US, us.to_string()));
        }
        if let Some(us) = self.lead_us {
            env.push((Self::LEAD_US, us.to_string()));
        }
        env.push((Self::RECOVERY_EVERY, self.recovery_every.to_string()));
        if let Some(k) = self.resume {
            env.push((Self::RESUME, k.to_string()));
        }
        if let Some(f) = self.kill_at_frame {
            env.push((Self::KILL_AT_FRAME, f.to_string()));
        }
        if let Some(f) = self.stop_at_frame {
            env.push((Self::STOP_AT_FRAME, f.to_string()));
        }
        if self.restarts > 0 {
            env.push((Self::RESTARTS, self.restarts.to_string()));
        }
        if let Some(t) = self.epoch_ns {
            env.push((Self::EPOCH_NS, t.to_string()));
        }
        if self.command_delay > 0 {
            env.push((Self::COMMAND_DELAY, self.command_delay.to_string()));
        }
        env
    }

    /// Subscribers the graph has on `topic` (0 when the launcher did not say).
    pub fn expected_subscribers(&self, topic: &str) -> usize {
        self.subscribers.get(topic).copied().unwrap_or(0)
    }
}

/// Parses `topic=count,topic=count`; every entry must be well formed.
fn parse_subscribers(spec: &str) -> Result<BTreeMap<String, usize>, String> {
    let mut map = BTreeMap::new();
    for entry in spec.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        let (k, v) = entry.split_once('=').ok_or_else(|| format!("entry {entry:?} is not topic=count"))?;
        let n = v.trim().parse().map_err(|_| format!("entry {entry:?}: {v:?} is not a count"))?;
        if k.trim().is_empty() {
            return Err(format!("entry {entry:?} has no topic"));
        }
        map.insert(k.trim().to_string(), n);
    }
    Ok(map)
}

/// Formats [`Settings::subscribers`] for its variable.
pub fn format_subscribers(map: &BTreeMap<String, usize>) -> String {
    map.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(",")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn read(vars: &[(&str, &str)]) -> Result<Settings, SettingsError> {
        let m: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        Settings::from_vars(|k| m.get(k).cloned())
    }

    #[test]
    fn settings_round_trip_through_the_environment() {
        let mut s = Settings { run_id: "abc".into(), process: "sim".into(), mode: ClockMode::Realtime { rate_hz: 60.0 }, seed: 9, trials: 3, ..Settings::default() };
        s.subscribers.insert("camera/passer/front".into(), 2);
        s.flow_control = Some("log/ack".into());
        s.recorder_lag = Some(rivals_contract::topics::MAX_RECORDER_LAG);
        s.run_dir = Some("/tmp/x".into());
        s.spin_us = Some(0);
        s.lead_us = Some(250);
        s.recovery_every = 10;
        s.resume = Some(20);
        s.kill_at_frame = Some(77);
        s.stop_at_frame = Some(78);
        s.epoch_ns = Some(123_456_789);
        s.restarts = 2;
        let env: Vec<(String, String)> = s.to_env().into_iter().map(|(k, v)| (k.to_string(), v)).collect();
        let m: HashMap<String, String> = env.into_iter().collect();
        assert_eq!(Settings::from_vars(|k| m.get(k).cloned()).unwrap(), s);
    }

    #[test]
    fn a_process_name_cannot_reach_outside_the_run_directory() {
        for bad in ["../x", "a/b", "..", "x.y", "a b"] {
            let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_PROCESS_NAME", bad)]).unwrap_err().to_string();
            assert!(e.contains("RIVALS_PROCESS_NAME"), "{bad}: {e}");
        }
        assert_eq!(read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_PROCESS_NAME", "passer_2-b")]).unwrap().process, "passer_2-b");
    }

    #[test]
    fn a_bad_value_is_named() {
        let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_SEED", "x1")]).unwrap_err().to_string();
        assert!(e.contains("RIVALS_SEED") && e.contains("x1"), "{e}");
        let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_SUBSCRIBERS", "camera/passer/front=2,garbage")]).unwrap_err().to_string();
        assert!(e.contains("RIVALS_SUBSCRIBERS") && e.contains("garbage"), "{e}");
        let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_MODE", "fast")]).unwrap_err().to_string();
        assert!(e.contains("unknown mode"), "{e}");
        assert!(matches!(read(&[]), Err(SettingsError::Missing { var: "RIVALS_RUN_ID" })));
        assert!(read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_FLOW_CONTROL", "log/nack")]).is_err());
        let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_SPIN_US", "-5")]).unwrap_err().to_string();
        assert!(e.contains("RIVALS_SPIN_US") && e.contains("-5"), "{e}");
        // A lag the recorders' queues cannot hold, or none at all, is refused by name.
        for lag in ["0", "5000"] {
            let e = read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_RECORDER_LAG", lag)]).unwrap_err().to_string();
            assert!(e.contains("RIVALS_RECORDER_LAG") && e.contains(lag) && e.contains(&rivals_contract::topics::MAX_RECORDER_LAG.to_string()), "{e}");
        }
        assert_eq!(read(&[("RIVALS_RUN_ID", "a"), ("RIVALS_RECORDER_LAG", "63")]).unwrap().recorder_lag, Some(63));
    }

    #[test]
    fn modes_parse_and_reject() {
        assert_eq!(ClockMode::parse("lockstep", 30.0), Ok(ClockMode::Lockstep));
        assert_eq!(ClockMode::parse("realtime", 30.0).unwrap().period(), Some(Duration::from_secs_f64(1.0 / 30.0)));
        assert!(ClockMode::parse("realtime", 0.0).is_err());
    }
}
