//! The two clock modes every process follows.
//!
//! * **Lockstep**: the simulator is the clock master. It publishes frame k+1 only after every
//!   agent's command for frame k arrived; every consumer processes every sample in order. A run is
//!   a pure function of its config and seed.
//! * **Realtime**: the source publishes at a fixed rate (30 Hz by default); consumers act on the
//!   latest sample; a frame whose commands did not arrive in time counts as a deadline miss.

use std::time::Duration;

/// Environment variable carrying the clock mode (`lockstep` | `realtime`).
pub const ENV_MODE: &str = "RIVALS_MODE";
/// Environment variable carrying the realtime rate in Hz.
pub const ENV_RATE_HZ: &str = "RIVALS_RATE_HZ";
/// Default realtime rate: the paper's 30 Hz camera.
pub const DEFAULT_RATE_HZ: f64 = 30.0;

/// The clock mode of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockMode {
    /// Deterministic: frame k+1 after all commands of frame k.
    Lockstep,
    /// Fixed rate, latest sample wins, deadline misses counted.
    Realtime {
        /// Frames per second.
        rate_hz: f64,
    },
}

impl ClockMode {
    /// Parses a mode name and rate (`lockstep`, or `realtime` at `rate_hz`).
    pub fn parse(mode: &str, rate_hz: f64) -> Result<ClockMode, String> {
        match mode {
            "lockstep" => Ok(ClockMode::Lockstep),
            "realtime" if rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 10_000.0 => {
                Ok(ClockMode::Realtime { rate_hz })
            }
            "realtime" => Err(format!("rate_hz must be in (0, 10000], got {rate_hz}")),
            other => Err(format!("unknown mode {other:?}: expected \"lockstep\" or \"realtime\"")),
        }
    }

    /// The mode of this process, from `RIVALS_MODE` and `RIVALS_RATE_HZ` (lockstep if unset).
    pub fn from_env() -> Result<ClockMode, String> {
        let mode = std::env::var(ENV_MODE).unwrap_or_else(|_| "lockstep".into());
        let rate = match std::env::var(ENV_RATE_HZ) {
            Ok(r) => r.parse::<f64>().map_err(|_| format!("{ENV_RATE_HZ}={r:?} is not a number"))?,
            Err(_) => DEFAULT_RATE_HZ,
        };
        ClockMode::parse(&mode, rate)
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

/// Counts realtime deadline misses: a frame whose expected inputs had not all arrived when the
/// next frame was due.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct DeadlineStats {
    /// Frames checked.
    pub frames: u64,
    /// Frames that missed their deadline.
    pub misses: u64,
}

impl DeadlineStats {
    /// Records one frame: `on_time` says whether every input for it arrived before its deadline.
    pub fn record(&mut self, on_time: bool) {
        self.frames += 1;
        if !on_time {
            self.misses += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_reject() {
        assert_eq!(ClockMode::parse("lockstep", 30.0), Ok(ClockMode::Lockstep));
        assert_eq!(ClockMode::parse("realtime", 30.0).unwrap().period(), Some(Duration::from_secs_f64(1.0 / 30.0)));
        assert!(ClockMode::parse("realtime", 0.0).is_err());
        assert!(ClockMode::parse("fast", 30.0).unwrap_err().contains("unknown mode"));
    }

    #[test]
    fn deadline_stats_count_misses() {
        let mut d = DeadlineStats::default();
        d.record(true);
        d.record(false);
        d.record(true);
        assert_eq!(d, DeadlineStats { frames: 3, misses: 1 });
    }
}
