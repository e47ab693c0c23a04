//! Blocking on arrival: a WaitSet over the listeners of several subscribers, with optional
//! ticks for realtime clocks. Idle processes sleep in the kernel (~0 CPU); a termination
//! signal ends every wait.

use std::cell::Cell;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::cadence::{Cadence, nanos};
use crate::error::BusError;
use crate::ports::Waitable;

/// How long a waiter polls for data before it blocks in the kernel. A short bounded spin cuts the
/// wake-up latency of back-to-back samples (see the bus benchmark) without burning a core.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(20);

/// How long a lockstep waiter polls (yielding the CPU between polls) before it blocks. A
/// lockstep frame takes 50-80 us, so a waiter that polls for longer than a frame finds its next
/// sample without a wake-up through the kernel; measured on 2 cores, 600 trials of the main job
/// in 3 alternating rounds: 20 us 12.6-13.3k frames/s, 100 us 14.7-15.6k, 300 us 15.1-16.5k,
/// 1000 us 15.4-16.4k. A wait with nothing to come polls once for this long, then sleeps.
pub const LOCKSTEP_SPIN: Duration = Duration::from_micros(300);

/// Polls of a spinning wait between two reads of the clock.
const POLLS_PER_CLOCK_READ: u32 = 8;

/// Why a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// At least one attached subscriber has data.
    Data,
    /// The next tick of the waiter's [`Ticks`] came (realtime clock).
    Tick,
    /// The timeout passed with no data.
    Timeout,
    /// SIGINT or SIGTERM arrived: shut down.
    Stop,
}

/// Creates the WaitSet a [`Waiter`] borrows.
pub fn waitset() -> Result<WaitSet<ipc::Service>, BusError> {
    WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| BusError::new("waitset", format!("cannot create waitset: {e:?}")))
}

/// The longest a wait blocks before it looks at its subscribers' queues again.
pub const RECHECK: Duration = Duration::from_millis(50);

/// A realtime clock: ticks at the boundaries of its period since an epoch, on
/// `CLOCK_MONOTONIC` (the clock of [`rivals_contract::monotonic_ns`] and of the launcher's
/// `RIVALS_EPOCH_NS`). The ticks are absolute, so every source of a run ticks in phase however
/// late each one started, and a source that was held up is back in phase at its next tick (an
/// iceoryx2 WaitSet interval counts from when it was attached, so a camera process delayed
/// between its start-up alignment and the attach would tick out of phase with its twin for the
/// whole run, eating into the time perception has to pair their frames).
///
/// A boundary that passed before the wait for it began (the step before it overran) is skipped,
/// not ticked at once: the source's next step comes at the boundary after. A camera then never
/// captures twice in one period; it numbers a frame by its capture's period, so a second capture
/// in one period took the next period's number, and every frame after it was one ahead of its
/// twin's for the rest of the run (perception could pair none in time).
#[derive(Debug)]
pub struct Ticks {
    epoch_ns: u64,
    period_ns: u64,
    next_ns: Cell<u64>,
    skipped: Cell<u64>,
}

impl Ticks {
    /// Ticks every `period` since `epoch_ns` (since `now_ns` if `None`); the first is the first
    /// boundary after `now_ns`.
    pub fn new(epoch_ns: Option<u64>, period: Duration, now_ns: u64) -> Ticks {
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
        let ticks = Ticks { epoch_ns: epoch_ns.unwrap_or(now_ns), period_ns, next_ns: Cell::new(0), skipped: Cell::new(0) };
        ticks.next_ns.set(ticks.boundary_after(now_ns));
        ticks
    }

    /// The first boundary after `now_ns`.
    fn boundary_after(&self, now_ns: u64) -> u64 {
        match now_ns.checked_sub(self.epoch_ns) {
            None => self.epoch_ns,
            Some(since) => self.epoch_ns.saturating_add((since / self.period_ns + 1).saturating_mul(self.period_ns)),
        }
    }

    /// The next tick, in `CLOCK_MONOTONIC` nanoseconds.
    pub fn next_ns(&self) -> u64 {
        self.next_ns.get()
    }

    /// Periods skipped so far: boundaries that had passed when the wait for them began.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }

    /// At the start of a wait at `now_ns`: skips the boundaries that have passed already, so the
    /// wait is for the first boundary after `now_ns`.
    fn skip_passed(&self, now_ns: u64) {
        let next = self.next_ns.get();
        if now_ns >= next {
            let after = self.boundary_after(now_ns);
            self.skipped.set(self.skipped.get() + (after - next) / self.period_ns);
            self.next_ns.set(after);
        }
    }

    /// True if the next tick has come by `now_ns`; it is then taken, and the one after is the
    /// first boundary after `now_ns`.
    fn take(&self, now_ns: u64) -> bool {
        if now_ns < self.next_ns.get() {
            return false;
        }
        self.next_ns.set(self.boundary_after(now_ns));
        true
    }

    /// How long from `now_ns` until the next tick.
    fn until_next(&self, now_ns: u64) -> Duration {
        Duration::from_nanos(self.next_ns.get().saturating_sub(now_ns))
    }
}

/// Blocks until one of its subscribers has data, its clock ticks, a timeout, or a stop signal.
pub struct Waiter<'a> {
    waitset: &'a WaitSet<ipc::Service>,
    subscribers: Vec<&'a dyn Waitable>,
    guards: Vec<WaitSetGuard<'a, 'a, ipc::Service>>,
    ticks: Option<Ticks>,
    /// A WaitSet needs an attachment to wait on: a clock without subscribers keeps one.
    keep_alive: Option<WaitSetGuard<'a, 'static, ipc::Service>>,
    spin: Duration,
    yielding: bool,
    cadence: Option<Cadence>,
    /// A waiter with a clock also returns when a publisher notified it.
    reports_notifications: bool,
    /// The last wait of a clocked waiter returned [`Wake::Data`]: the next one continues it, so
    /// a tick that came in between is taken, not skipped as if a step had overrun.
    resumed: std::cell::Cell<bool>,
}

impl<'a> Waiter<'a> {
    /// Attaches `subscribers` to `waitset`.
    pub fn new(waitset: &'a WaitSet<ipc::Service>, subscribers: &[&'a dyn Waitable]) -> Result<Self, BusError> {
        let mut guards = Vec::with_capacity(subscribers.len());
        for s in subscribers {
            let attachment = s.attachment().ok_or_else(|| BusError::new("waitset", "cannot attach a passive subscriber (it has no listener)".to_string()))?;
            guards.push(waitset.attach_notification(attachment).map_err(|e| BusError::new("waitset", format!("cannot attach: {e:?}")))?);
        }
        Ok(Waiter {
            waitset,
            subscribers: subscribers.to_vec(),
            guards,
            ticks: None,
            keep_alive: None,
            spin: DEFAULT_SPIN,
            yielding: false,
            cadence: None,
            reports_notifications: false,
            resumed: std::cell::Cell::new(false),
        })
    }

    /// Adds a realtime clock: [`Wake::Tick`] at every `period` boundary since `epoch_ns` (the
    /// run's epoch; since now if `None`), the first one after now.
    pub fn with_ticks(mut self, epoch_ns: Option<u64>, period: Duration) -> Result<Self, BusError> {
        if self.guards.is_empty() {
            let waitset: &'a WaitSet<ipc::Service> = self.waitset;
            self.keep_alive = Some(waitset.attach_interval(RECHECK).map_err(|e| BusError::new("waitset", format!("cannot attach interval: {e:?}")))?);
        }
        self.ticks = Some(Ticks::new(epoch_ns, period, rivals_contract::monotonic_ns()));
        Ok(self)
    }

    /// The waiter's clock, if it has one.
    pub fn ticks(&self) -> Option<&Ticks> {
        self.ticks.as_ref()
    }

    /// True if the clock's next tick has come (and takes it).
    fn ticked(&self) -> bool {
        self.ticks.as_ref().is_some_and(|t| t.take(rivals_contract::monotonic_ns()))
    }

    /// A waiter with a clock also returns [`Wake::Data`] when one of its subscribers' publishers
    /// notified it while it blocked: an edge, not a level (a clocked waiter's samples may stay
    /// queued until its tick, so it cannot ask whether data is there).
    pub fn reporting_notifications(mut self) -> Self {
        self.reports_notifications = true;
        self
    }

    /// Sets the bounded spin before blocking (zero: block at once).
    pub fn with_spin(mut self, spin: Duration) -> Self {
        self.spin = spin;
        self
    }

    /// Yields the CPU between the spin's polls instead of spinning on it: with more processes
    /// than cores (a lockstep pipeline and its recorder on two cores) a waiter that spun would
    /// hold a core another process needs; a yield hands it over.
    pub fn yielding(mut self, yielding: bool) -> Self {
        self.yielding = yielding;
        self
    }

    /// Polls ahead of realtime frames (see [`Cadence`]): a waiter with a clock from the
    /// cadence's lead before each tick, one without in the cadence's windows around the arrival
    /// of its samples. Between them it sleeps as before.
    pub fn with_cadence(mut self, cadence: Cadence) -> Self {
        self.cadence = Some(cadence);
        self
    }

    /// True if a subscriber has data. A yielding waiter trusts quiet doorbells (its empty polls
    /// are the CPU the other processes need); a spinning one asks the queues.
    fn any_ready(&self) -> bool {
        let ready = self.subscribers.iter().any(|s| if self.yielding { s.ready() } else { s.ready_exact() });
        if let (true, Some(c)) = (ready, &self.cadence) {
            c.data(rivals_contract::monotonic_ns());
        }
        ready
    }

    /// Polls until data (for a clock: its tick) or `until_ns`, yielding the CPU or spinning
    /// between polls. True if it came. The clock is read every few polls: a poll finds data
    /// sooner when it is all it does.
    fn poll(&self, until_ns: u64, yielding: bool) -> bool {
        let clocked = self.ticks.is_some();
        loop {
            for _ in 0..POLLS_PER_CLOCK_READ {
                if !clocked && self.any_ready() {
                    return true;
                }
                if yielding {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            let now = rivals_contract::monotonic_ns();
            if clocked && self.ticks.as_ref().is_some_and(|t| now >= t.next_ns()) {
                return true;
            }
            if now >= until_ns {
                return false;
            }
        }
    }

    /// The cadence's poll before a tick or in a window, if `now_ns` is in one: `Some(true)` if
    /// the tick or data came, `Some(false)` if the window closed (or `deadline_ns` passed).
    fn poll_ahead(&self, now_ns: u64, deadline_ns: u64) -> Option<bool> {
        let c = self.cadence.as_ref()?;
        if let Some(t) = &self.ticks {
            return (now_ns >= c.tick_poll_from(t.next_ns())).then(|| self.poll(t.next_ns(), true));
        }
        let window_end = c.poll_until(now_ns)?;
        let came = self.poll(window_end.min(deadline_ns), true);
        if !came && window_end <= deadline_ns {
            c.closed(rivals_contract::monotonic_ns());
        }
        Some(came)
    }

    /// How long a wait may block at `now_ns` before the cadence's next poll.
    fn until_next_poll(&self, now_ns: u64) -> Option<Duration> {
        let c = self.cadence.as_ref()?;
        let open = match &self.ticks {
            Some(t) => c.tick_poll_from(t.next_ns()),
            None => c.next_open(now_ns)?,
        };
        Some(Duration::from_nanos(open.saturating_sub(now_ns)))
    }

    fn drain_listeners(&self) {
        for s in &self.subscribers {
            // Draining is mandatory: an undrained listener keeps the WaitSet awake (100% CPU).
            s.drain();
        }
    }

    /// Waits until data is queued on any attached subscriber, `timeout` passes, or a stop signal
    /// arrives; data already queued returns at once. A waiter with a clock waits for its next
    /// tick instead of data; a boundary that passed before the wait began is skipped ([`Ticks`]).
    pub fn wait(&self, timeout: Duration) -> Result<Wake, BusError> {
        if crate::stop::stop_seen() {
            return Ok(Wake::Stop);
        }
        let clocked = self.ticks.is_some();
        if !clocked && self.any_ready() {
            return Ok(Wake::Data);
        }
        if !clocked && !self.spin.is_zero() && self.poll(rivals_contract::monotonic_ns().saturating_add(nanos(self.spin.min(timeout))), self.yielding) {
            return Ok(Wake::Data);
        }
        if let Some(t) = &self.ticks {
            if self.resumed.replace(false) {
                if self.ticked() {
                    return Ok(Wake::Tick);
                }
            } else {
                t.skip_passed(rivals_contract::monotonic_ns());
            }
        }
        let deadline = Instant::now() + timeout;
        let deadline_ns = rivals_contract::monotonic_ns().saturating_add(nanos(timeout));
        loop {
            crate::health::beat();
            if self.ticked() {
                return Ok(Wake::Tick);
            }
            match self.poll_ahead(rivals_contract::monotonic_ns(), deadline_ns) {
                Some(true) if clocked => continue,
                Some(true) => return Ok(Wake::Data),
                Some(false) if Instant::now() >= deadline => return Ok(Wake::Timeout),
                Some(false) => continue,
                None => {}
            }
            // Never block longer than RECHECK: a notification that got lost (seen about once
            // in a hundred lockstep runs with a recorder under load: a queued sample nobody
            // was woken for, and a 30 s stall) then costs at most that long.
            let mut block = deadline.saturating_duration_since(Instant::now()).min(RECHECK);
            if let Some(t) = &self.ticks {
                block = block.min(t.until_next(rivals_contract::monotonic_ns()));
            }
            if let Some(next) = self.until_next_poll(rivals_contract::monotonic_ns()) {
                block = block.min(next);
            }
            let notified = std::cell::Cell::new(false);
            let result = self.waitset.wait_and_process_once_with_timeout(
                |id| {
                    notified.set(notified.get() || self.guards.iter().any(|g| id.has_event_from(g)));
                    CallbackProgression::Continue
                },
                block,
            );
            self.drain_listeners();
            match result {
                Ok(WaitSetRunResult::TerminationRequest) => {
                    crate::stop::note_stop_request();
                    return Ok(Wake::Stop);
                }
                // Any signal ends the wait early, also a stop and continue (Ctrl-Z then `fg`, a
                // debugger, SIGSTOP / SIGCONT): only SIGINT / SIGTERM stop the node.
                Ok(WaitSetRunResult::Interrupt) if crate::stop::stop_requested() => return Ok(Wake::Stop),
                Ok(_) => {}
                Err(e) => return Err(BusError::new("waitset", format!("wait failed: {e:?}"))),
            }
            if self.ticked() {
                return Ok(Wake::Tick);
            }
            if !clocked && self.any_ready() {
                return Ok(Wake::Data);
            }
            if clocked && self.reports_notifications && notified.get() {
                self.resumed.set(true);
                return Ok(Wake::Data);
            }
            if Instant::now() >= deadline {
                return Ok(Wake::Timeout);
            }
        }
    }

    /// Number of attached subscribers.
    pub fn len(&self) -> usize {
        self.guards.len()
    }

    /// True if no subscriber is attached.
    pub fn is_empty(&self) -> bool {
        self.guards.is_empty()
    }
}

use iceoryx2::waitset::WaitSetRunResult;

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn ticks_fall_on_the_period_boundaries_since_the_epoch_however_late_the_clock_starts() {
        // Started 37 ms into the run's 33 ms periods: the first tick is the boundary at 66 ms.
        let t = Ticks::new(Some(1_000 * MS), Duration::from_millis(33), 1_037 * MS);
        assert_eq!(t.next_ns(), 1_066 * MS);
        assert!(!t.take(1_065 * MS));
        assert!(t.take(1_066 * MS));
        assert_eq!(t.next_ns(), 1_099 * MS);
        // Woken 2 ms late: still the next boundary, the phase is kept.
        assert!(t.take(1_101 * MS));
        assert_eq!(t.next_ns(), 1_132 * MS);
    }

    #[test]
    fn a_wait_that_begins_after_its_boundary_waits_for_the_next_one() {
        let t = Ticks::new(Some(0), Duration::from_millis(10), 5 * MS);
        assert_eq!(t.next_ns(), 10 * MS);
        // The step overran three boundaries (10, 20, 30, 40 ms): no tick at once, the next is 50.
        t.skip_passed(43 * MS);
        assert_eq!((t.next_ns(), t.skipped()), (50 * MS, 4));
        assert!(!t.take(49 * MS));
        assert!(t.take(50 * MS));
        // A wait that begins before its boundary skips nothing.
        t.skip_passed(52 * MS);
        assert_eq!((t.next_ns(), t.skipped()), (60 * MS, 4));
    }

    #[test]
    fn a_woken_wait_that_sees_its_boundary_late_still_ticks_once() {
        let t = Ticks::new(Some(0), Duration::from_millis(10), 5 * MS);
        // Woken past three boundaries (the machine stalled inside the wait): one tick.
        assert!(t.take(43 * MS));
        assert!(!t.take(49 * MS));
        assert_eq!(t.next_ns(), 50 * MS);
    }

    #[test]
    fn ticks_without_an_epoch_count_from_the_start_and_before_the_epoch_wait_for_it() {
        let t = Ticks::new(None, Duration::from_millis(10), 7 * MS);
        assert_eq!(t.next_ns(), 17 * MS);
        let early = Ticks::new(Some(100 * MS), Duration::from_millis(10), 40 * MS);
        assert_eq!(early.next_ns(), 100 * MS);
    }

    fn thread_cpu() -> Duration {
        let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime(2) into a valid timespec.
        assert_eq!(unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) }, 0);
        Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
    }

    #[test]
    fn a_cadence_waiter_polls_in_its_windows_and_sleeps_once_its_stream_goes_idle() {
        use crate::cadence::Cadence;
        let wakeup = crate::wakeup::Wakeup::new().unwrap();
        let ws = waitset().unwrap();
        // 20 ms frames; poll from 5 ms before each boundary to 5 ms after it.
        let period = Duration::from_millis(20);
        let cadence = Cadence::new(rivals_contract::monotonic_ns(), period, Duration::from_millis(5), Duration::from_millis(5), Duration::from_millis(1));
        let waiter = Waiter::new(&ws, &[&wakeup as &dyn Waitable]).unwrap().with_spin(Duration::ZERO).with_cadence(cadence);
        // No data yet: the stream is not live, the wait sleeps through 10 windows.
        let cpu = thread_cpu();
        assert_eq!(waiter.wait(Duration::from_millis(200)).unwrap(), Wake::Timeout);
        let asleep = thread_cpu() - cpu;
        // One sample makes it live: the next wait polls through its next window (5-10 ms of
        // CPU), finds nothing, and then sleeps until data comes.
        wakeup.waker().wake();
        assert_eq!(waiter.wait(Duration::from_secs(10)).unwrap(), Wake::Data);
        assert!(wakeup.take());
        let cpu = thread_cpu();
        assert_eq!(waiter.wait(Duration::from_millis(200)).unwrap(), Wake::Timeout);
        let idle = thread_cpu() - cpu;
        assert!(asleep < Duration::from_millis(20), "a waiter without data polled: {asleep:?} of CPU in 200 ms");
        // A window slept through costs tens of microseconds. A polled one costs 5-10 ms on an idle
        // machine, but its polls yield: with the other tests of the binary running on both
        // cores it got 1.4 ms once (CI), so the bound only tells polling from sleeping.
        assert!(idle > Duration::from_micros(300), "a live stream's next window was not polled: {idle:?} of CPU");
        assert!(idle < Duration::from_millis(40), "an idle stream kept polling: {idle:?} of CPU in 200 ms (10 windows would be 100 ms)");
        // Data while asleep still wakes it.
        let waker = wakeup.waker();
        let t = std::thread::spawn(move || waker.wake());
        assert_eq!(waiter.wait(Duration::from_secs(10)).unwrap(), Wake::Data);
        t.join().unwrap();
    }

    /// The realtime source's wait: a publisher's notification ends it early (the runner then
    /// asks the recorder to drain), and no tick is lost or skipped for it, even when the wait
    /// is resumed after its boundary passed.
    #[test]
    fn a_clock_waiter_reports_notifications_and_still_takes_every_tick() {
        let wakeup = crate::wakeup::Wakeup::new().unwrap();
        let ws = waitset().unwrap();
        let period = Duration::from_secs(1);
        let w = Waiter::new(&ws, &[&wakeup as &dyn Waitable]).unwrap().with_ticks(Some(rivals_contract::monotonic_ns()), period).unwrap().reporting_notifications();
        let due = w.ticks().unwrap().next_ns();
        let waker = wakeup.waker();
        let t = std::thread::spawn(move || waker.wake());
        assert_eq!(w.wait(Duration::from_secs(5)).unwrap(), Wake::Data);
        t.join().unwrap();
        assert!(rivals_contract::monotonic_ns() < due, "the notification was reported only at the tick");
        // The wake stays pending (a source reads its inputs at its next step): an edge, so the
        // next wait ends at the tick, not at once.
        assert!(wakeup.ready());
        assert_eq!(w.wait(Duration::from_secs(5)).unwrap(), Wake::Tick);
        assert!(rivals_contract::monotonic_ns() >= due, "a tick before its boundary");
        // Resumed after its boundary passed: the tick is taken, not skipped.
        let due = w.ticks().unwrap().next_ns();
        assert!(wakeup.take(), "the step takes the pending wake");
        wakeup.waker().wake();
        assert_eq!(w.wait(Duration::from_secs(5)).unwrap(), Wake::Data);
        while rivals_contract::monotonic_ns() <= due {
            std::hint::spin_loop();
        }
        assert_eq!(w.wait(Duration::from_secs(5)).unwrap(), Wake::Tick);
        assert_eq!(w.ticks().unwrap().skipped(), 0);
        assert!(w.ticks().unwrap().next_ns() > due);
    }

    #[test]
    fn a_clock_waiter_without_subscribers_ticks_on_its_boundaries() {
        let ws = waitset().unwrap();
        let period = Duration::from_millis(5);
        let w = Waiter::new(&ws, &[]).unwrap().with_ticks(Some(rivals_contract::monotonic_ns()), period).unwrap();
        for _ in 0..3 {
            let due = w.ticks().unwrap().next_ns();
            assert_eq!(w.wait(Duration::from_secs(5)).unwrap(), Wake::Tick);
            assert!(rivals_contract::monotonic_ns() >= due, "a tick before its boundary");
        }
    }
}
