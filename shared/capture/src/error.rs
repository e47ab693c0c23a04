use std::path::PathBuf;

/// What can go wrong between a camera and a frame.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A settings or calibration file is malformed; names the file and the field.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field (and line, where known).
        message: String,
    },
    /// The camera device does not exist or cannot be opened.
    #[error("camera {device}: {message}")]
    Device {
        /// The device path.
        device: PathBuf,
        /// What happened (the driver's words).
        message: String,
    },
    /// The camera went away while streaming (unplugged).
    #[error("camera {device} was disconnected: {message}")]
    Unplugged {
        /// The device path.
        device: PathBuf,
        /// The error the driver gave.
        message: String,
    },
    /// A raw frame does not decode.
    #[error("frame {frame}: {message}")]
    BadFrame {
        /// Frame index in its source.
        frame: u64,
        /// What is wrong with it.
        message: String,
    },
    /// The asked-for conversion is impossible (a size out of range, a format not supported).
    #[error("{0}")]
    Unsupported(String),
}

impl CaptureError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> CaptureError {
        CaptureError::Io { path: path.into(), source }
    }
    pub(crate) fn config(path: impl Into<PathBuf>, message: impl Into<String>) -> CaptureError {
        CaptureError::Config { path: path.into(), message: message.into() }
    }
}

/// A value out of its range, or bytes that do not decode; the message names the field or says why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Invalid(pub String);
