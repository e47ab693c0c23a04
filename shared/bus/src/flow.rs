//! A recorder's flow control, on the source's side: the source paces itself on the recorder's
//! acknowledgements (`log/ack`) so a recording loses nothing, and asks the recorder to drain
//! (`log/drain`) once per batch of frames, so the recorder does not wake at every sample.
//!
//! Lockstep: the source may run a lag of frames ahead of the newest acknowledged frame: one
//! fewer than the recorder's shortest queue holds ([`topics::recorder_lag`] of what it records,
//! which the launcher passes as [`Settings::recorder_lag`]; 63 for a recorder of camera
//! frames, 1023 without them, see `topics::SMALL_DRAINED`). It asks for a drain when it is half the lag ahead, so a recorder
//! that keeps up never makes it wait. With several recorders (one of camera frames, one of the
//! rest) the source paces itself on the one furthest behind. Realtime: no
//! waiting (a frame is never held back for a recorder); a drain request for every frame, sent
//! once its barrier inputs are in (the runner), so the recorder drains while the pipeline is idle.

use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

use rivals_contract::topics;
use rivals_contract::{Ack, DrainRequest};
use rivals_node::{NodeError, Settings};

use crate::ports::{Bus, Publisher, PublisherId, Subscriber, Waitable};
use crate::runner::RunnerError;
use crate::wait::{RECHECK, Waiter, Wake};

/// The two flow-control services of a source in a run with a recorder.
pub struct RecorderFlow {
    /// Frames the source may run ahead of the acknowledgements.
    lag: u64,
    acks: Subscriber<Ack>,
    drains: Publisher<DrainRequest>,
    /// What each recorder acknowledged.
    recorders: RefCell<Acknowledged<PublisherId>>,
    /// The newest frame every recorder acknowledged.
    acked: Cell<Option<u64>>,
    /// The acknowledgement level the last drain request was sent at (one request per level).
    requested_at: Cell<Option<Option<u64>>>,
}

impl RecorderFlow {
    /// Opens the flow-control services if `settings` says the run has a recorder.
    pub fn open(bus: &Bus, settings: &Settings) -> Result<Option<RecorderFlow>, RunnerError> {
        match &settings.flow_control {
            Some(t) if t == topics::LOG_ACK.name => {
                let lag = settings.recorder_lag.unwrap_or(topics::SAFE_RECORDER_LAG);
                // Every recorder the run planned for takes the drain requests.
                let recorders = RefCell::new(Acknowledged::new(settings.expected_subscribers(topics::LOG_DRAIN.name)));
                Ok(Some(RecorderFlow { lag, acks: bus.subscriber(&topics::LOG_ACK)?, drains: bus.publisher(&topics::LOG_DRAIN)?, recorders, acked: Cell::new(None), requested_at: Cell::new(None) }))
            }
            _ => Ok(None),
        }
    }

    /// The acknowledgement subscriber, for the [`Waiter`] a lockstep source blocks on.
    pub fn acks(&self) -> &dyn Waitable {
        &self.acks
    }

    fn take_acks(&self) -> Result<(), RunnerError> {
        let mut recorders = self.recorders.borrow_mut();
        while let Some(s) = self.acks.try_recv()? {
            // A recorder not heard before beyond the planned count is a restarted one: its
            // predecessor's publisher is gone, and so is what it acknowledged.
            if recorders.ack(s.origin(), s.payload().frame) {
                recorders.retain(&self.acks.publishers());
            }
        }
        self.acked.set(recorders.of_all());
        Ok(())
    }

    /// Frames published but not acknowledged, before publishing frame `next`.
    fn ahead(&self, next: u64) -> u64 {
        self.acked.get().map_or(next, |a| next.saturating_sub(a + 1))
    }

    /// Sends a drain request (once per acknowledgement level unless `again`).
    fn request(&self, next: u64, again: bool) -> Result<(), RunnerError> {
        let acked = self.acked.get();
        if again || self.requested_at.get() != Some(acked) {
            let newest = next.saturating_sub(1);
            self.drains.send(newest, None, DrainRequest { frame: newest, acked: acked.unwrap_or(u64::MAX) })?;
            self.requested_at.set(Some(acked));
        }
        Ok(())
    }

    /// Frames ahead of the acknowledgements at which the source asks the recorder to drain.
    fn drain_at(&self) -> u64 {
        self.lag / 2
    }

    /// Lockstep, before frame `next`: asks for a drain at [`RecorderFlow::drain_at`] frames
    /// ahead and waits (asking again every [`RECHECK`]) while the recorder is more than
    /// its lag behind.
    pub fn before_frame(&self, next: u64, waiter: &Waiter, stall: Duration) -> Result<Wake, RunnerError> {
        let deadline = Instant::now() + stall;
        let mut asked = false;
        loop {
            self.take_acks()?;
            let ahead = self.ahead(next);
            if ahead >= self.drain_at() {
                self.request(next, asked)?;
            }
            if ahead <= self.lag {
                return Ok(Wake::Data);
            }
            asked = true;
            let left = deadline.saturating_duration_since(Instant::now());
            match waiter.wait(left.min(RECHECK))? {
                Wake::Stop => return Ok(Wake::Stop),
                Wake::Timeout if left.is_zero() => {
                    return Err(NodeError::Stalled(format!("the recorder acknowledged no frame after {:?} within {stall:?}", self.acked.get())).into());
                }
                _ => {}
            }
        }
    }

    /// Realtime, once frame `frame`'s barrier inputs are in (or at the next tick): a drain
    /// request, never a wait.
    pub fn after_frame(&self, frame: u64) -> Result<(), RunnerError> {
        self.take_acks()?;
        self.request(frame + 1, true)
    }
}

/// The newest frame each recorder acknowledged, by its acknowledgement publisher.
#[derive(Debug)]
struct Acknowledged<Id> {
    /// Recorders the run planned for (at least one).
    planned: usize,
    newest: Vec<(Id, u64)>,
}

impl<Id: PartialEq + Copy> Acknowledged<Id> {
    fn new(planned: usize) -> Self {
        Acknowledged { planned: planned.max(1), newest: Vec::new() }
    }

    /// Notes recorder `id`'s acknowledgement of `frame`; true if `id` is new and makes more
    /// recorders than planned (then [`Acknowledged::retain`] the live ones).
    fn ack(&mut self, id: Id, frame: u64) -> bool {
        match self.newest.iter_mut().find(|(r, _)| *r == id) {
            Some((_, newest)) => {
                *newest = (*newest).max(frame);
                false
            }
            None => {
                self.newest.push((id, frame));
                self.newest.len() > self.planned
            }
        }
    }

    /// Forgets the recorders not in `live`.
    fn retain(&mut self, live: &[Id]) {
        self.newest.retain(|(r, _)| live.contains(r));
    }

    /// The newest frame every planned recorder acknowledged: none until each has.
    fn of_all(&self) -> Option<u64> {
        if self.newest.len() < self.planned {
            return None;
        }
        self.newest.iter().map(|(_, f)| *f).min()
    }
}

#[cfg(test)]
mod tests {
    use super::Acknowledged;

    #[test]
    fn the_source_paces_on_the_recorder_furthest_behind() {
        let mut a = Acknowledged::new(2);
        assert!(!a.ack('c', 500));
        assert_eq!(a.of_all(), None, "one of two recorders acknowledged");
        assert!(!a.ack('s', 900));
        assert_eq!(a.of_all(), Some(500));
        assert!(!a.ack('c', 700));
        assert!(!a.ack('c', 600), "an older acknowledgement does not move it back");
        assert_eq!(a.of_all(), Some(700));
    }

    #[test]
    fn a_restarted_recorder_replaces_its_predecessor() {
        let mut a = Acknowledged::new(2);
        a.ack('c', 500);
        a.ack('s', 900);
        // `c` is killed; its successor `d` acknowledges where the rewound run is.
        assert!(a.ack('d', 120));
        a.retain(&['s', 'd']);
        assert_eq!(a.of_all(), Some(120));
    }

    #[test]
    fn one_recorder_is_planned_at_least() {
        let mut a = Acknowledged::new(0);
        assert_eq!(a.of_all(), None);
        a.ack(1, 10);
        assert_eq!(a.of_all(), Some(10));
    }
}
