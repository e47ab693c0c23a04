use std::path::PathBuf;

use crate::settings::SettingsError;

/// Why a node or a runtime failed.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A port could not be opened or used.
    #[error("{topic}: {message}")]
    Port {
        /// The topic.
        topic: String,
        /// What went wrong.
        message: String,
    },
    /// A run setting is missing or malformed.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Lockstep made no progress within the stall timeout.
    #[error("lockstep stalled: {0}")]
    Stalled(String),
    /// The node's own logic failed (bad configuration, bad input).
    #[error("{0}")]
    Logic(String),
}

impl NodeError {
    /// A port error.
    pub fn port(topic: &str, message: impl Into<String>) -> NodeError {
        NodeError::Port { topic: topic.to_string(), message: message.into() }
    }

    /// A failure of the node's logic.
    pub fn logic(message: impl std::fmt::Display) -> NodeError {
        NodeError::Logic(message.to_string())
    }

    /// A file error.
    pub fn file(path: impl Into<PathBuf>, source: std::io::Error) -> NodeError {
        NodeError::File { path: path.into(), source }
    }
}
