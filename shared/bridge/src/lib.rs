//! The bridge: selected services of a run forwarded to and from another host over Zenoh.
//!
//! A [`BridgeNode`] is an ordinary node: its inputs are the local services it sends out, its
//! outputs the remote services it publishes here, both declared by its options (the launch
//! file's arguments), so the launcher checks each host's graph with it like any other process.
//! On the wire a message is the sample's header and payload bytes ([`wire`]); the receiving
//! side checks type name, size and layout version before anything is published locally.
//!
//! * **Lockstep** needs nothing special: the bridge forwards every sample in order and loses
//!   none (Zenoh's reliable TCP link, blocking congestion control), so the frame-by-frame
//!   handshake (the sim waits for both commands of a frame) runs across hosts unchanged. It
//!   starts forwarding only once the remote side's subscribers are there. A remote that goes
//!   away before the run's end fails the bridge naming it, and so the run.
//! * **Realtime**: a lost remote is reported and waited for; when it comes back (its launcher
//!   restarted it), forwarding resumes. Samples taken while it is away are dropped and counted.
//! * **Presence** is Zenoh liveliness: each side declares `rivals/<link>/bridge/<side>` and
//!   watches the remote's. A killed process closes its connection (reported at once); a silent
//!   network drops it after the lease ([`Endpoints::lease`]).

mod link;
mod node;
pub mod wire;

pub use link::{Endpoints, Event, Link};
pub use node::{BridgeNode, BridgeOptions};

/// Why a bridge failed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Zenoh refused (configuration, session, declaration, send).
    #[error("zenoh: {0}")]
    Link(String),
    /// A message from the remote that this build cannot take: another type, layout or size.
    #[error("{topic}: refused from the remote: {why}")]
    Mismatch {
        /// The service.
        topic: String,
        /// What differs.
        why: String,
    },
    /// A service the options name is not one this bridge can forward.
    #[error("{topic}: {message}")]
    Topic {
        /// The service.
        topic: String,
        /// What is wrong.
        message: String,
    },
}

impl BridgeError {
    fn mismatch(topic: &str, why: String) -> BridgeError {
        BridgeError::Mismatch { topic: topic.to_string(), why }
    }
    fn topic(topic: &str, message: impl Into<String>) -> BridgeError {
        BridgeError::Topic { topic: topic.to_string(), message: message.into() }
    }
}

impl From<BridgeError> for rivals_node::NodeError {
    fn from(e: BridgeError) -> Self {
        match e {
            BridgeError::Mismatch { topic, why } => rivals_node::NodeError::port(&topic, format!("refused from the remote: {why}")),
            BridgeError::Topic { topic, message } => rivals_node::NodeError::port(&topic, message),
            other => rivals_node::NodeError::logic(other),
        }
    }
}
