//! Blocking on arrival: a WaitSet over the listeners of several subscribers, with an optional
//! interval for realtime clocks. Idle processes sleep in the kernel (~0 CPU); a termination
//! signal ends every wait.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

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
    /// The interval elapsed (realtime clock tick).
    Tick,
    /// The timeout passed with no data.
    Timeout,
    /// SIGINT or SIGTERM arrived: shut down.
    Stop,
}

/// Creates the WaitSet a [`Waiter`] borrows.
pub fn waitset() -> Result<WaitSet<ipc::Service>, BusError> {
    WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| BusError::new("waitset", format!("cannot create waitset: {e:?}")))
}

/// The longest a wait blocks before it looks at its subscribers' queues again.
pub const RECHECK: Duration = Duration::from_millis(50);

/// Blocks until one of its subscribers has data, its interval ticks, a timeout, or a stop signal.
pub struct Waiter<'a> {
    waitset: &'a WaitSet<ipc::Service>,
    subscribers: Vec<&'a dyn Waitable>,
    guards: Vec<WaitSetGuard<'a, 'a, ipc::Service>>,
    interval: Option<WaitSetGuard<'a, 'static, ipc::Service>>,
    spin: Duration,
    yielding: bool,
}

impl<'a> Waiter<'a> {
    /// Attaches `subscribers` to `waitset`.
    pub fn new(waitset: &'a WaitSet<ipc::Service>, subscribers: &[&'a dyn Waitable]) -> Result<Self, BusError> {
        let mut guards = Vec::with_capacity(subscribers.len());
        for s in subscribers {
            let attachment = s.attachment().ok_or_else(|| BusError::new("waitset", "cannot attach a passive subscriber (it has no listener)".to_string()))?;
            guards.push(waitset.attach_notification(attachment).map_err(|e| BusError::new("waitset", format!("cannot attach: {e:?}")))?);
        }
        Ok(Waiter { waitset, subscribers: subscribers.to_vec(), guards, interval: None, spin: DEFAULT_SPIN, yielding: false })
    }

    /// Adds a periodic tick (realtime clock).
    pub fn with_interval(mut self, period: Duration) -> Result<Self, BusError> {
        let waitset: &'a WaitSet<ipc::Service> = self.waitset;
        self.interval = Some(
            waitset
                .attach_interval(period)
                .map_err(|e| BusError::new("waitset", format!("cannot attach interval: {e:?}")))?,
        );
        Ok(self)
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

    fn any_ready(&self) -> bool {
        self.subscribers.iter().any(|s| s.ready())
    }

    fn drain_listeners(&self) {
        for s in &self.subscribers {
            // Draining is mandatory: an undrained listener keeps the WaitSet awake (100% CPU).
            s.drain();
        }
    }

    /// Waits until data is queued on any attached subscriber, the interval ticks, `timeout`
    /// passes, or a stop signal arrives. Data already queued returns at once.
    pub fn wait(&self, timeout: Duration) -> Result<Wake, BusError> {
        if self.interval.is_none() && self.any_ready() {
            return Ok(Wake::Data);
        }
        if self.interval.is_none() && !self.spin.is_zero() {
            let spin_end = Instant::now() + self.spin.min(timeout);
            // The clock is read every few polls: a poll finds data sooner when it is all it does.
            loop {
                for _ in 0..POLLS_PER_CLOCK_READ {
                    if self.any_ready() {
                        return Ok(Wake::Data);
                    }
                    if self.yielding {
                        std::thread::yield_now();
                    } else {
                        std::hint::spin_loop();
                    }
                }
                if Instant::now() >= spin_end {
                    break;
                }
            }
        }
        let deadline = Instant::now() + timeout;
        loop {
            crate::health::beat();
            let mut ticked = false;
            let result = self.waitset.wait_and_process_once_with_timeout(
                |id| {
                    if let Some(interval) = &self.interval {
                        if id.has_event_from(interval) {
                            ticked = true;
                        }
                    }
                    CallbackProgression::Continue
                },
                // Never block longer than RECHECK: a notification that got lost (seen about once
                // in a hundred lockstep runs with a recorder under load: a queued sample nobody
                // was woken for, and a 30 s stall) then costs at most that long.
                deadline.saturating_duration_since(Instant::now()).min(RECHECK),
            );
            self.drain_listeners();
            match result {
                Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => return Ok(Wake::Stop),
                Ok(_) => {}
                Err(e) => return Err(BusError::new("waitset", format!("wait failed: {e:?}"))),
            }
            if ticked {
                return Ok(Wake::Tick);
            }
            if self.interval.is_none() && self.any_ready() {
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
