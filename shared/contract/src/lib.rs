//! The wire contract of Rivals.
//!
//! Every sample type that crosses a process boundary is defined here, once. Each type is
//! `#[repr(C)]`, [`ZeroCopySend`], carries an explicit versioned type name
//! (`rivals/<Type>/v<N>`) and has compile-time size and alignment assertions, so two processes
//! built from different layouts refuse each other at connect time instead of misreading bytes.
//!
//! Every sample travels with a [`Header`] (the iceoryx2 user header) that carries the frame
//! number, a per-publisher sequence number and monotonic timestamps, so each hop's latency can be
//! measured and every gap detected.
//!
//! The services themselves (name, payload type and QoS) are the [`Topic`] constants in
//! [`topics`]; every process opens a service through its topic, so they all open it identically.

pub mod layout;
pub mod samples;
pub mod topics;

pub use samples::*;
pub use topics::{Qos, Topic, TopicInfo, TopicVisitor};

/// Version of the sample layout. Bump it, and the `/vN` suffix of every changed type name,
/// whenever a field of a sample type changes.
pub const LAYOUT_VERSION: u32 = 1;

/// Reads the system-wide monotonic clock (`CLOCK_MONOTONIC`) in nanoseconds.
///
/// All processes of a machine share this clock, so a timestamp taken in one process can be
/// subtracted from one taken in another.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes into the timespec we own; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
