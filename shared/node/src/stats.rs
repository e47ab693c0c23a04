//! Statistics every runtime keeps: deadline misses and latency percentiles, and the report
//! a node's run leaves.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Counts realtime deadline misses: a frame whose barrier inputs had not all arrived when the
/// next frame was due.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeadlineStats {
    /// Frames checked.
    pub frames: u64,
    /// Frames that missed their deadline.
    pub misses: u64,
    /// Frames published before the barrier inputs first delivered (the graph downstream was
    /// still starting: a camera of a robot up before its twin); not counted in `frames`.
    #[serde(default)]
    pub warmup: u64,
    /// Periods in which the source published no frame: a step overran into the next period,
    /// whose tick is then skipped (a camera never captures twice in one period).
    #[serde(default)]
    pub skipped: u64,
}

impl DeadlineStats {
    /// Records one frame: `on_time` says whether every input for it arrived before its deadline.
    /// Until the first frame is on time, frames count as warm-up, not as misses.
    pub fn record(&mut self, on_time: bool) {
        if self.frames == 0 && self.misses == 0 && !on_time {
            self.warmup += 1;
            return;
        }
        self.frames += 1;
        if !on_time {
            self.misses += 1;
        }
    }
}

/// The value at quantile `q` (0..=1, nearest rank) of sorted `values`.
pub fn percentile<T: Copy>(sorted: &[T], q: f64) -> Option<T> {
    if sorted.is_empty() {
        return None;
    }
    Some(sorted[((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize])
}

/// Latencies in nanoseconds, summarised as percentiles.
#[derive(Debug, Default, Clone)]
pub struct Latencies(Vec<u64>);

impl Latencies {
    /// Adds one latency.
    pub fn record(&mut self, ns: u64) {
        self.0.push(ns);
    }

    /// Number recorded.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True if none was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The percentiles as a report (rounded to 0.1 us), if any latency was recorded.
    pub fn report(&mut self) -> Option<LatencyReport> {
        let samples = self.0.len() as u64;
        self.summary_us().map(|(p50, p99, max)| LatencyReport { p50_us: round(p50, 1), p99_us: round(p99, 1), max_us: round(max, 1), samples })
    }

    /// p50, p99 and max in microseconds, if any was recorded.
    pub fn summary_us(&mut self) -> Option<(f64, f64, f64)> {
        self.0.sort_unstable();
        let at = |q| percentile(&self.0, q).map(|v| v as f64 / 1000.0);
        Some((at(0.5)?, at(0.99)?, at(1.0)?))
    }
}

/// Rounds to `digits` decimals (figures for people, not for arithmetic).
pub fn round(v: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (v * k).round() / k
}

/// Frame-to-command latency percentiles, microseconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Samples measured.
    pub samples: u64,
}

/// What one input of a node got.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputReport {
    /// Samples received.
    pub received: u64,
    /// Samples lost (sequence gaps).
    pub lost: u64,
    /// Samples refused: garbage (failed checks, another layout version), frames from the
    /// future at a barrier, or refused by the node (see `rivals_node::Io::rejected`).
    #[serde(default)]
    pub rejected: u64,
}

/// What a node's run measured, written by its runtime when it stops (`stats/<process>.toml`
/// in the run directory) and gathered by the launcher into `summary.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeReport {
    /// `finished` or `stopped`.
    pub ended: String,
    /// From start to stop, seconds.
    pub wall_s: f64,
    /// Frames this node published (the last frame number plus one).
    pub frames_published: u64,
    /// Of them per second of `wall_s`.
    pub frames_per_s: f64,
    /// Realtime sources: ticks that missed their deadline, and ticks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline_misses: Option<DeadlineStats>,
    /// Sources: the frame-to-command latency of their barrier inputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencyReport>,
    /// Where the node's wall time went (see [`TimeReport`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<TimeReport>,
    /// Wake-up latency: from the publish of the sample that made the node runnable (the
    /// newest barrier sample of a frame, for a source) to the start of the step it caused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wake: Option<LatencyReport>,
    /// Every input by topic (of a topic two chained nodes both read, the worse queue).
    pub inputs: BTreeMap<String, InputReport>,
}

/// Where a node's wall time went: its own steps (compute), its waits (spinning, then blocked in
/// the kernel), and the rest (start, stop, the runtime's bookkeeping between the two).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeReport {
    /// Seconds inside the node's steps.
    pub step_s: f64,
    /// Seconds waiting for input (or a tick).
    pub wait_s: f64,
    /// Steps taken.
    pub steps: u64,
    /// CPU seconds the whole process used (every thread, user and system: a recorder's writer
    /// thread, the spinning of its waits).
    #[serde(default)]
    pub cpu_s: f64,
}

impl NodeReport {
    /// Where a process's report goes in its run directory.
    pub fn path(run_dir: &Path, process: &str) -> PathBuf {
        run_dir.join("stats").join(format!("{process}.toml"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadline_stats_count_misses() {
        let mut d = DeadlineStats::default();
        d.record(true);
        d.record(false);
        d.record(true);
        assert_eq!(d, DeadlineStats { frames: 3, misses: 1, warmup: 0, skipped: 0 });
    }

    #[test]
    fn frames_before_the_first_on_time_one_are_warm_up() {
        let mut d = DeadlineStats::default();
        for on_time in [false, false, true, false, true] {
            d.record(on_time);
        }
        assert_eq!(d, DeadlineStats { frames: 3, misses: 1, warmup: 2, skipped: 0 });
    }

    #[test]
    fn percentiles_use_the_nearest_rank() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&v, 0.5), Some(51));
        assert_eq!(percentile(&v, 0.99), Some(99));
        assert_eq!(percentile(&v, 1.0), Some(100));
        assert_eq!(percentile::<u64>(&[], 0.5), None);
        let mut l = Latencies::default();
        l.record(3000);
        l.record(1000);
        assert_eq!(l.summary_us(), Some((3.0, 3.0, 3.0)));
    }
}
