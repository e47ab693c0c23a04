//! Camera capture, without IPC: what turns a real camera's bytes into the contract's
//! [`CameraFrame`](rivals_contract::CameraFrame) image.
//!
//! ```text
//!  FrameSource (V4L2 mmap stream │ directory or MCAP of raw frames) ──► raw YUYV / MJPEG bytes
//!      ──► Converter: decode + resize (front) or unwarp (omni, by its calibration), one pass,
//!          written straight into the caller's buffer (the loaned sample)
//! ```
//! The file source goes through the same converter as a real camera, so everything but the
//! ioctls is tested without hardware. [`synth`] makes such directories from the simulator's
//! renderings (an emulated robot's cameras).

pub mod calibration;
pub mod convert;
mod error;
pub mod format;
pub mod mcap_raw;
pub mod mjpeg;
pub mod source;
pub mod synth;
pub mod v4l2;

pub use calibration::OmniCalibration;
pub use convert::{Converter, Geometry};
pub use error::{CaptureError, Invalid};
pub use format::{PixelFormat, StreamFormat};
pub use mcap_raw::{McapRawWriter, McapSource};
pub use source::{Captured, DirSource, FrameSource, Next, RawDirWriter, RawSink, SourceSpec, record_raw};
