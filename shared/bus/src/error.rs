//! The bus error: what failed, on which topic.

/// A bus operation failed. The message names the topic (or port) it concerns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{subject}: {message}")]
pub struct BusError {
    /// Topic, node or port the error concerns.
    pub subject: String,
    /// What went wrong.
    pub message: String,
    /// True if the operation ended because SIGINT / SIGTERM arrived, not because of a fault.
    pub stopped: bool,
}

impl BusError {
    /// A fault on `subject`.
    pub fn new(subject: impl Into<String>, message: impl Into<String>) -> Self {
        BusError { subject: subject.into(), message: message.into(), stopped: false }
    }

    /// A wait on `subject` ended by a stop signal.
    pub fn stopped(subject: impl Into<String>) -> Self {
        BusError { subject: subject.into(), message: "stop requested".into(), stopped: true }
    }
}
