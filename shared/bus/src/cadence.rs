//! When a realtime waiter polls instead of sleeping (per run: the launch file's `[run] lead_us`,
//! `RIVALS_LEAD_US` in a process's environment; `launch/sim.toml` sets 100 us). A realtime
//! run's sources tick on absolute period boundaries since the run's epoch ([`crate::wait::Ticks`]),
//! so every frame starts at a boundary and ripples through its stages within a millisecond or
//! so. A consumer asleep in the kernel when its sample comes must be woken through it, and on
//! this 2-vCPU VM that costs both ends: 100-400 us to the woken process, and the publisher's
//! notify pays for the wake-up too. A [`Cadence`] has a waiter poll (yielding) from a lead before
//! each boundary until its frame's samples came; between the windows it sleeps as before, so a
//! run stays idle between frames and an idle stream costs one window.
//!
//! Measured on 2 vCPUs at 30 Hz, `RIVALS_LEAD_US=100` against off, alternating rounds:
//! * the main job (`launch/sim.toml`), 450 frames, 3 rounds: frame-to-command p50 259 / 316 /
//!   295 us against 481 / 560 / 564 us, p99 700 / 1077 / 1323 against 980 / 1404 / 1204 us; the
//!   sim's step 190-230 us against 320-390 us; each learner's CPU 0.22-0.27 s against
//!   0.11-0.13 s a run of 15 s;
//! * with the recorder of every service and `rivals hz` (the pipeline bench's realtime run,
//!   `launch/record.toml`), 1800 frames, 2 rounds: p50 669 / 683 us against 802 / 809 us, but
//!   p99 2084 / 2604 us against 2005 / 1912 us. Six processes polling on two cores take the CPU
//!   from the one doing the work (likely: a yielding poller that slept most of the period is
//!   ahead of the worker in the scheduler's fairness, so it keeps being picked).
//!
//! So it was off by default. Since the main job draws the passer's cameras in a process of
//! their own (`rivals-render`, one more hop in realtime), it pays with everything on too: the
//! recorder of every service, 900 frames, 5 alternating rounds, p50 506-597 us against
//! 819-999 us and p99 2191-2373 us against 2010-2596 us (lower in 4 of 5; medians 2252 against
//! 2507 us), 0 deadline misses against 1, for 0.15-0.2 s more CPU per process in 30 s (about
//! 0.6 % of a core). So `launch/sim.toml` (and `record.toml`, which includes it) sets
//! `lead_us = 100`. It stays off where sources keep their own clock (cameras): a stream that
//! does not arrive on the boundaries would cost a window in vain each period.

use std::cell::Cell;
use std::time::Duration;

/// How long after its boundary a waiter polls for a frame's first sample before it sleeps. A
/// window that closes without data marks the stream idle (paused, stopped, ended): the waiter
/// then sleeps until data comes.
pub const REALTIME_HORIZON: Duration = Duration::from_millis(3);

/// How long after a sample of a frame a waiter polls for the frame's next sample (perception's
/// second camera, drawn right after the first). Measured with a 100 us lead: a 300 us gap
/// p50 332 / 295 us against 413 / 370 us with 50 us.
pub const REALTIME_GAP: Duration = Duration::from_micros(300);

/// A realtime stream's poll windows: from `lead` before each boundary until `horizon` after it,
/// or until `gap` after the frame's latest sample once one came. Times are `CLOCK_MONOTONIC`
/// nanoseconds, the clock of the run's epoch.
#[derive(Debug)]
pub struct Cadence {
    epoch_ns: u64,
    period_ns: u64,
    lead_ns: u64,
    horizon_ns: u64,
    gap_ns: u64,
    /// The latest sample seen (0: none yet).
    last_ns: Cell<u64>,
    /// False until data came, and after a window closed without data until data comes again.
    live: Cell<bool>,
}

/// `d` in nanoseconds (saturating).
pub(crate) fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl Cadence {
    /// The cadence of a run with `period` since `epoch_ns`. `lead`, `horizon` and `gap` are
    /// clamped to a quarter of the period each, so the windows of a fast run never cover it.
    pub fn new(epoch_ns: u64, period: Duration, lead: Duration, horizon: Duration, gap: Duration) -> Cadence {
        let period_ns = nanos(period).max(1);
        let quarter = |d: Duration| nanos(d).min(period_ns / 4);
        Cadence { epoch_ns, period_ns, lead_ns: quarter(lead), horizon_ns: quarter(horizon), gap_ns: quarter(gap), last_ns: Cell::new(0), live: Cell::new(false) }
    }

    /// Polls from `lead` before each boundary, with [`REALTIME_HORIZON`] and [`REALTIME_GAP`].
    pub fn realtime(epoch_ns: u64, period: Duration, lead: Duration) -> Cadence {
        Cadence::new(epoch_ns, period, lead, REALTIME_HORIZON, REALTIME_GAP)
    }

    /// The boundary of the frame whose window `now_ns` is in or after: the last one at or before
    /// `now + lead` (the epoch before it).
    fn boundary(&self, now_ns: u64) -> u64 {
        let since = (now_ns + self.lead_ns).saturating_sub(self.epoch_ns);
        self.epoch_ns + since / self.period_ns * self.period_ns
    }

    /// A sample came at `now_ns`: the stream is live.
    pub fn data(&self, now_ns: u64) {
        self.last_ns.set(now_ns.max(self.last_ns.get()));
        self.live.set(true);
    }

    /// If `now_ns` is inside a poll window: until when to poll.
    pub fn poll_until(&self, now_ns: u64) -> Option<u64> {
        if !self.live.get() {
            return None;
        }
        let boundary = self.boundary(now_ns);
        let last = self.last_ns.get();
        let end = if last >= boundary { last + self.gap_ns } else { boundary + self.horizon_ns };
        (now_ns < end).then_some(end)
    }

    /// A window that closed at `now_ns`: if none of its frame's samples came, the stream is idle
    /// and waits sleep until data comes.
    pub fn closed(&self, now_ns: u64) {
        if self.last_ns.get() < self.boundary(now_ns) {
            self.live.set(false);
        }
    }

    /// When the next window opens after `now_ns` (`None` while the stream is idle).
    pub fn next_open(&self, now_ns: u64) -> Option<u64> {
        self.live.get().then(|| (self.boundary(now_ns) + self.period_ns - self.lead_ns).max(now_ns))
    }

    /// When a realtime source starts polling for its tick at `tick_ns`: `lead` before it.
    pub fn tick_poll_from(&self, tick_ns: u64) -> u64 {
        tick_ns.saturating_sub(self.lead_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: u64 = 1_000;
    const MS: u64 = 1_000_000;
    const EPOCH: u64 = 1_000 * MS;

    fn cadence() -> Cadence {
        // 10 ms frames; poll from 100 us before each boundary to 2 ms after it, 300 us after a sample.
        Cadence::new(EPOCH, Duration::from_millis(10), Duration::from_micros(100), Duration::from_millis(2), Duration::from_micros(300))
    }

    #[test]
    fn a_stream_with_no_data_yet_never_polls() {
        let c = cadence();
        assert_eq!(c.poll_until(EPOCH + 5 * MS), None);
        assert_eq!(c.next_open(EPOCH + 5 * MS), None);
    }

    #[test]
    fn windows_open_a_lead_before_each_boundary_and_close_a_gap_after_the_frames_data() {
        let c = cadence();
        // Frame 3's first sample 400 us after its boundary.
        c.data(EPOCH + 30 * MS + 400 * US);
        // Right after it, the gap: poll 300 us more for the frame's next sample.
        assert_eq!(c.poll_until(EPOCH + 30 * MS + 500 * US), Some(EPOCH + 30 * MS + 700 * US));
        // A second sample extends it.
        c.data(EPOCH + 30 * MS + 600 * US);
        assert_eq!(c.poll_until(EPOCH + 30 * MS + 700 * US), Some(EPOCH + 30 * MS + 900 * US));
        // After the gap: sleep until frame 4's window, 100 us before its boundary.
        assert_eq!(c.poll_until(EPOCH + 31 * MS), None);
        assert_eq!(c.next_open(EPOCH + 31 * MS), Some(EPOCH + 39 * MS + 900 * US));
        // In frame 4's window: poll until 2 ms past its boundary.
        assert_eq!(c.poll_until(EPOCH + 39 * MS + 900 * US), Some(EPOCH + 42 * MS));
        assert_eq!(c.poll_until(EPOCH + 41 * MS), Some(EPOCH + 42 * MS));
    }

    #[test]
    fn a_window_without_data_makes_the_stream_idle_until_data_comes() {
        let c = cadence();
        c.data(EPOCH + 30 * MS + 400 * US);
        let end = c.poll_until(EPOCH + 39 * MS + 900 * US).unwrap();
        c.closed(end);
        assert_eq!(c.poll_until(end + MS), None, "idle: no polling");
        assert_eq!(c.next_open(end + MS), None, "idle: sleep until data");
        c.data(EPOCH + 70 * MS + 400 * US);
        assert_eq!(c.next_open(EPOCH + 71 * MS), Some(EPOCH + 79 * MS + 900 * US));
    }

    #[test]
    fn a_window_that_closes_after_data_keeps_the_stream_live() {
        let c = cadence();
        c.data(EPOCH + 30 * MS + 400 * US);
        c.closed(EPOCH + 30 * MS + 700 * US);
        assert_eq!(c.next_open(EPOCH + 31 * MS), Some(EPOCH + 39 * MS + 900 * US));
    }

    #[test]
    fn a_fast_run_keeps_windows_within_a_quarter_of_its_period() {
        // 1 kHz: the 2 ms horizon and 300 us gap clamp to 250 us.
        let c = Cadence::new(EPOCH, Duration::from_millis(1), Duration::from_micros(100), Duration::from_millis(2), Duration::from_micros(300));
        c.data(EPOCH + 5 * MS + 100 * US);
        assert_eq!(c.poll_until(EPOCH + 5 * MS + 200 * US), Some(EPOCH + 5 * MS + 350 * US));
        assert_eq!(c.poll_until(EPOCH + 5 * MS + 950 * US), Some(EPOCH + 6 * MS + 250 * US));
        assert_eq!(c.tick_poll_from(EPOCH + 6 * MS), EPOCH + 5 * MS + 900 * US);
    }
}
