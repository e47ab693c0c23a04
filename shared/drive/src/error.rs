use std::path::PathBuf;

/// What can go wrong between a command and a wheel.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The serial port cannot be opened or used.
    #[error("serial port {port}: {message}")]
    Port {
        /// The port.
        port: PathBuf,
        /// The cause.
        message: String,
    },
    /// A servo did not answer, answered garbage, or reported an error.
    #[error("servo {id} on {port}: {message}")]
    Servo {
        /// Its id.
        id: u8,
        /// The port.
        port: PathBuf,
        /// What happened (time-out, checksum error, the servo's error code).
        message: String,
    },
    /// A drive configuration is malformed; names the file and field.
    #[error("{path}: {message}")]
    Config {
        /// The file (or the argument).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// A setting out of its range; the message names the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidSetting(pub String);
