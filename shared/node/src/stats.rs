//! Statistics every runtime keeps: deadline misses and latency percentiles.

/// Counts realtime deadline misses: a frame whose barrier inputs had not all arrived when the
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

    /// p50, p99 and max in microseconds, if any was recorded.
    pub fn summary_us(&mut self) -> Option<(f64, f64, f64)> {
        self.0.sort_unstable();
        let at = |q| percentile(&self.0, q).map(|v| v as f64 / 1000.0);
        Some((at(0.5)?, at(0.99)?, at(1.0)?))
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
        assert_eq!(d, DeadlineStats { frames: 3, misses: 1 });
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
