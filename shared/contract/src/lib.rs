//! The wire contract of Rivals.
//!
//! Every sample type that crosses a process boundary is defined here, once. Each type is
//! `#[repr(C)]` and [`bytemuck::Pod`] (no padding, every bit pattern valid), carries an explicit
//! versioned type name (`rivals/<Type>/v<N>`, [`Sample::TYPE_NAME`]) and has compile-time size
//! and alignment assertions, so two processes built from different layouts refuse each other at
//! connect time instead of misreading bytes.
//!
//! Every sample travels with a [`Header`] that carries the frame number, a per-publisher
//! sequence number and monotonic timestamps, so each hop's latency can be measured and every gap
//! detected.
//!
//! The services themselves (name, payload type and QoS) are the [`Topic`] constants in
//! [`topics`], declared in one list. This crate knows nothing of IPC: the bus wraps these types
//! for iceoryx2, the in-process transport moves them as they are.

pub mod layout;
pub mod samples;
pub mod topics;

pub use layout::Layout;
pub use samples::*;
pub use topics::{Qos, Topic, TopicInfo, TopicVisitor};

/// Version of the sample layout. Bump it, and the `/vN` suffix of every changed type name,
/// whenever a field of a sample type changes.
pub const LAYOUT_VERSION: u32 = 3;

/// A wire value that does not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// An enum byte with no variant.
    #[error("unknown {what} value {value}")]
    UnknownValue {
        /// The enum.
        what: &'static str,
        /// The byte.
        value: u8,
    },
    /// A name with no variant (a command-line value).
    #[error("{name:?}: not a valid {what} (use one of {choices})")]
    UnknownName {
        /// The enum.
        what: &'static str,
        /// The name given.
        name: String,
        /// The names there are.
        choices: String,
    },
    /// A camera image larger than a frame sample holds.
    #[error("camera image {width}x{height} exceeds {}x{}", MAX_IMAGE_WIDTH, MAX_IMAGE_HEIGHT)]
    ImageTooLarge {
        /// Width asked for.
        width: u16,
        /// Height asked for.
        height: u16,
    },
    /// A field whose value no honest publisher sends (NaN, infinite, out of its range).
    #[error("field {field}: {why}")]
    BadField {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        why: String,
    },
}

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
