//! What can go wrong with a recording: its file, its schemas, its messages, the writer.

use std::path::PathBuf;

/// A recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{}: not an MCAP file (no MCAP magic at the start)", .0.display())]
    NotMcap(PathBuf),
    /// A topic has no layout in the contract, so no schema can describe it.
    #[error("{topic}: no layout for {type_name}")]
    NoLayout {
        /// The topic.
        topic: String,
        /// Its sample type.
        type_name: String,
    },
    /// A schema the recording carries is malformed.
    #[error("schema: {0}")]
    Schema(String),
    /// A message does not fit its schema.
    #[error("message: {0}")]
    Message(String),
    /// The writer thread stopped, panicked or could not start.
    #[error("{}: the writer thread {what}", path.display())]
    Writer {
        /// The recording.
        path: PathBuf,
        /// `stopped`, `panicked`, or why it could not start.
        what: String,
    },
}
