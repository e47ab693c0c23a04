//! A wake source any thread can trigger: a Linux eventfd that the runner's WaitSet blocks on next
//! to the subscribers' listeners. It is how a node fed from outside its ports (a network bridge)
//! is stepped on arrival without polling ([`rivals_node::Node::attach_waker`]).

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;

use crate::error::BusError;
use crate::ports::{Attachment, Waitable};

/// The eventfd and the pending flag, shared by the [`Wakeup`] and its wakers.
struct Shared {
    fd: OwnedFd,
    pending: AtomicBool,
}

/// The runner's end: attached to a WaitSet, ready while a wake is pending.
pub struct Wakeup {
    shared: Arc<Shared>,
    /// The same descriptor for iceoryx2's WaitSet, not owning it (`shared` keeps it open).
    view: EventFdView,
}

/// The eventfd as iceoryx2's WaitSet sees it.
#[derive(Debug)]
struct EventFdView(FileDescriptor);

impl FileDescriptorBased for EventFdView {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}
impl SynchronousMultiplexing for EventFdView {}

impl Wakeup {
    /// A new wake source.
    pub fn new() -> Result<Wakeup, BusError> {
        // SAFETY: eventfd(2) with valid flags; the result is checked.
        let raw = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if raw < 0 {
            return Err(BusError::new("wakeup", format!("cannot create an eventfd: {}", std::io::Error::last_os_error())));
        }
        // SAFETY: `raw` is a new descriptor that nothing else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: the descriptor stays open as long as `shared`, which outlives the view.
        let view = EventFdView(unsafe { FileDescriptor::non_owning_new_unchecked(fd.as_raw_fd()) });
        Ok(Wakeup { shared: Arc::new(Shared { fd, pending: AtomicBool::new(false) }), view })
    }

    /// A waker for the node: marks a wake pending and wakes the WaitSet. Safe from any thread.
    pub fn waker(&self) -> rivals_node::Waker {
        let shared = Arc::clone(&self.shared);
        rivals_node::Waker::new(move || {
            if !shared.pending.swap(true, Ordering::AcqRel) {
                let one: u64 = 1;
                // SAFETY: an 8-byte write from a valid buffer to an open eventfd. A full counter
                // (EAGAIN) already wakes the reader, so the result needs no handling.
                let _ = unsafe { libc::write(shared.fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
            }
        })
    }

    /// Takes the pending wake (call before stepping the node: a wake after it steps it again).
    pub fn take(&self) -> bool {
        self.shared.pending.swap(false, Ordering::AcqRel)
    }
}

impl Waitable for Wakeup {
    fn attachment(&self) -> Option<&dyn Attachment> {
        Some(&self.view)
    }
    fn drain(&self) {
        let mut count: u64 = 0;
        // SAFETY: an 8-byte read into a valid buffer from an open non-blocking eventfd.
        let _ = unsafe { libc::read(self.shared.fd.as_raw_fd(), (&mut count as *mut u64).cast(), 8) };
    }
    fn ready(&self) -> bool {
        self.shared.pending.load(Ordering::Acquire)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wait::{Waiter, Wake, waitset};
    use std::time::Duration;

    #[test]
    fn a_wake_from_another_thread_ends_a_wait_and_is_taken_once() {
        let wakeup = Wakeup::new().unwrap();
        let ws = waitset().unwrap();
        let waiter = Waiter::new(&ws, &[&wakeup as &dyn Waitable]).unwrap().with_spin(Duration::ZERO);
        assert_eq!(waiter.wait(Duration::from_millis(20)).unwrap(), Wake::Timeout);
        let waker = wakeup.waker();
        let t = std::thread::spawn(move || {
            waker.wake();
            waker.wake();
        });
        assert_eq!(waiter.wait(Duration::from_secs(10)).unwrap(), Wake::Data);
        t.join().unwrap();
        assert!(wakeup.take());
        assert!(!wakeup.take());
        assert_eq!(waiter.wait(Duration::from_millis(20)).unwrap(), Wake::Timeout);
    }
}
