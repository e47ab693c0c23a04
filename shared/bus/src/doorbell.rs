//! Doorbells: one counter per service of a run, in one shared page, that every publisher bumps
//! after each send. A subscriber that found its queue empty remembers the count it read before
//! looking; while the count stays there nothing was sent, and a poll of that subscriber is one
//! load of a cache line instead of an iceoryx2 `receive` (which walks the service's connection
//! list and every publisher's queue, cache lines the publishers' cores keep taking back).
//!
//! The page is `/dev/shm/<run prefix>doorbells`, so a run's clean-up removes it with the
//! iceoryx2 segments. A count only ever grows and survives the restart of any process; a
//! process that cannot map the page simply polls iceoryx2 every time. Each service of the
//! contract has a slot of its own; other services (test fixtures, benchmarks) share the spare
//! slots by a hash of their name. Sharing is safe: a ring of either service makes the other's
//! subscribers look at their queue once more, and no ring is ever missed.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use memmap2::MmapMut;
use rivals_contract::topics::ALL_TOPICS;

use crate::run::RunContext;

/// Bytes between two counters: one cache line each, so a publisher's bump does not take the
/// line of another service's subscribers.
const STRIDE: usize = 64;
/// The page: room for this many services.
const SLOTS: usize = 64;
const PAGE: usize = STRIDE * SLOTS;

/// How long a subscriber trusts a quiet doorbell before it receives anyway (see
/// `Subscriber::receive`): the longest a wait blocks ([`crate::wait::RECHECK`]).
pub const TRUST_NS: u64 = crate::wait::RECHECK.as_nanos() as u64;

/// `CLOCK_MONOTONIC_COARSE` in nanoseconds: a few nanoseconds to read, a few milliseconds
/// coarse, enough for [`TRUST_NS`].
pub fn coarse_ns() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec to write; CLOCK_MONOTONIC_COARSE exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC_COARSE, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// A run's mapped doorbell page.
pub struct Doorbells {
    map: MmapMut,
}

impl Doorbells {
    /// The page's file for run `ctx`.
    pub fn path(ctx: &RunContext) -> PathBuf {
        Path::new(crate::run::SHM_DIR).join(format!("{}doorbells", ctx.prefix()))
    }

    /// Opens (creating it if it is the first) the doorbell page of run `ctx`.
    pub fn open(ctx: &RunContext) -> std::io::Result<Arc<Doorbells>> {
        use std::os::unix::fs::OpenOptionsExt;
        let file = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).mode(0o600).open(Self::path(ctx))?;
        // Whoever comes first sizes it (zero-filled); growing it again to the same size is a no-op.
        if file.metadata()?.len() < PAGE as u64 {
            file.set_len(PAGE as u64)?;
        }
        // SAFETY: the file is this run's (0600, under the run's prefix) and PAGE bytes long; its
        // bytes are only ever accessed as aligned `AtomicU64`s, by this and the run's other
        // processes.
        let map = unsafe { MmapMut::map_mut(&file)? };
        Ok(Arc::new(Doorbells { map }))
    }

    /// The doorbell of service `topic`.
    pub fn bell(self: &Arc<Self>, topic: &str) -> Doorbell {
        Doorbell { page: Arc::clone(self), offset: slot(topic) * STRIDE }
    }
}

/// The slot of service `topic`: its place in the contract, else a spare slot by its name's
/// FNV-1a hash.
fn slot(topic: &str) -> usize {
    ALL_TOPICS.iter().position(|t| t.name == topic).unwrap_or_else(|| {
        let hash = topic.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
        ALL_TOPICS.len() + (hash % (SLOTS - ALL_TOPICS.len()) as u64) as usize
    })
}

/// One service's doorbell.
#[derive(Clone)]
pub struct Doorbell {
    page: Arc<Doorbells>,
    offset: usize,
}

impl Doorbell {
    fn counter(&self) -> &AtomicU64 {
        // SAFETY: `offset` is a multiple of 64 below PAGE in a page-aligned mapping that lives as
        // long as `self.page`.
        unsafe { &*(self.page.map.as_ptr().add(self.offset) as *const AtomicU64) }
    }

    /// After a send: the sample is in the queues before the count moves.
    pub fn ring(&self) {
        self.counter().fetch_add(1, Ordering::Release);
    }

    /// The count; read before looking at a queue, so a sample sent after it moves it on.
    pub fn count(&self) -> u64 {
        self.counter().load(Ordering::Acquire)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ring_in_one_mapping_is_seen_in_another_and_services_are_apart() {
        let ctx = RunContext::unique("doorbell");
        let a = Doorbells::open(&ctx).unwrap();
        let b = Doorbells::open(&ctx).unwrap();
        let (pa, pb) = (a.bell("percept/passer"), b.bell("percept/passer"));
        let other = b.bell("command/passer");
        assert_eq!(pb.count(), 0);
        pa.ring();
        pa.ring();
        assert_eq!(pb.count(), 2);
        assert_eq!(other.count(), 0);
        // A process joining later maps the same counts: nothing is reset.
        let c = Doorbells::open(&ctx).unwrap();
        assert_eq!(c.bell("percept/passer").count(), 2);
        assert!(ctx.shm_entries().contains(&Doorbells::path(&ctx)));
        ctx.remove_resources();
        assert!(!Doorbells::path(&ctx).exists());
    }

    #[test]
    fn every_service_of_the_contract_has_a_slot_of_its_own_and_others_share_the_rest() {
        assert!(ALL_TOPICS.len() + 8 <= SLOTS, "{} services, {SLOTS} doorbell slots", ALL_TOPICS.len());
        let mut own: Vec<usize> = ALL_TOPICS.iter().map(|t| slot(t.name)).collect();
        own.dedup();
        assert_eq!(own, (0..ALL_TOPICS.len()).collect::<Vec<_>>());
        for name in ["test/tick", "test/ack", "bench/ping", ""] {
            assert!((ALL_TOPICS.len()..SLOTS).contains(&slot(name)), "{name}");
        }
    }
}
