//! A V4L2 camera (`linuxvideo`, pure Rust: no libclang): format negotiation from the launch
//! file's settings, mmap streaming, `poll` with a time-out so a silent camera is reported, and
//! a clear error when the device is missing or unplugged.
//!
//! Time stamps: `linuxvideo` 0.3 does not hand out the driver's buffer time stamp, so a frame's
//! capture time is `CLOCK_MONOTONIC` when its buffer is dequeued, right after `poll` reported
//! it; that is later than the driver's stamp by the wake-up latency (well under a frame).
//! Buffers are taken in the order the driver filled them.

use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use linuxvideo::format::{PixFormat, PixelFormat as Fourcc};
use linuxvideo::stream::ReadStream;
use linuxvideo::{Device, Fract};

use crate::{CaptureError, Captured, FrameSource, Next, PixelFormat, StreamFormat};

/// What to ask the camera for.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Options {
    /// Device node, e.g. `/dev/video0`.
    pub device: PathBuf,
    /// Pixel format.
    pub format: PixelFormat,
    /// Width, px (the driver may pick the nearest size it has).
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
}

/// A streaming V4L2 camera.
pub struct V4l2Source {
    device: PathBuf,
    stream: ReadStream,
    format: StreamFormat,
    index: u64,
}

impl std::fmt::Debug for V4l2Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Source").field("device", &self.device).field("format", &self.format).finish_non_exhaustive()
    }
}

fn device_error(device: &Path, e: std::io::Error) -> CaptureError {
    let message = match e.raw_os_error() {
        Some(libc::ENOENT) => "no such device (is the camera plugged in?)".to_string(),
        Some(libc::EACCES) => format!("{e} (is the user in the `video` group?)"),
        Some(libc::ENOTTY) => "not a V4L2 device".to_string(),
        _ => e.to_string(),
    };
    CaptureError::Device { device: device.to_path_buf(), message }
}

impl V4l2Source {
    /// Opens the camera, negotiates format, size and rate, and starts streaming.
    pub fn open(options: &V4l2Options) -> Result<V4l2Source, CaptureError> {
        let path = &options.device;
        let device = Device::open(path).map_err(|e| device_error(path, e))?;
        let fourcc = Fourcc::from_fourcc(options.format.fourcc());
        let capture = device.video_capture(PixFormat::new(options.width, options.height, fourcc)).map_err(|e| device_error(path, e))?;
        let got = capture.format();
        if got.pixel_format() != fourcc {
            return Err(CaptureError::Device {
                device: path.clone(),
                message: format!("asked for {:?}, the driver offers {}", options.format, String::from_utf8_lossy(&got.pixel_format().as_fourcc())),
            });
        }
        let fps = if options.fps.is_finite() && options.fps > 0.0 {
            let interval = capture.set_frame_interval(Fract::new(1000, (options.fps * 1000.0).round() as u32)).map_err(|e| device_error(path, e))?;
            interval.denominator() as f64 / interval.numerator().max(1) as f64
        } else {
            options.fps
        };
        let format = StreamFormat { format: options.format, width: got.width(), height: got.height(), stride: got.bytes_per_line(), fps };
        let stream = capture.into_stream().map_err(|e| device_error(path, e))?;
        Ok(V4l2Source { device: path.clone(), stream, format, index: 0 })
    }
}

impl FrameSource for V4l2Source {
    fn format(&self) -> StreamFormat {
        self.format
    }

    fn next_frame(&mut self, timeout: Duration, take: &mut dyn FnMut(Captured<'_>) -> Result<(), CaptureError>) -> Result<Next, CaptureError> {
        let mut fd = libc::pollfd { fd: self.stream.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
        // SAFETY: one valid pollfd we own, for the duration of the call.
        let ready = unsafe { libc::poll(&mut fd, 1, ms) };
        if ready < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(Next::Timeout);
            }
            return Err(CaptureError::Unplugged { device: self.device.clone(), message: e.to_string() });
        }
        if ready == 0 {
            return Ok(Next::Timeout);
        }
        if fd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 && fd.revents & libc::POLLIN == 0 {
            return Err(CaptureError::Unplugged { device: self.device.clone(), message: format!("poll reported 0x{:x}", fd.revents) });
        }
        let index = self.index;
        let mut inner: Option<CaptureError> = None;
        let dequeued = self.stream.dequeue(|buffer| {
            if buffer.is_error() {
                inner = Some(CaptureError::BadFrame { frame: index, message: "the driver flagged the buffer as corrupt".into() });
                return Ok(());
            }
            if let Err(e) = take(Captured { data: &buffer, capture_ns: rivals_contract::monotonic_ns(), index }) {
                inner = Some(e);
            }
            Ok(())
        });
        dequeued.map_err(|e| CaptureError::Unplugged { device: self.device.clone(), message: e.to_string() })?;
        self.index += 1;
        match inner {
            Some(e) => Err(e),
            None => Ok(Next::Frame),
        }
    }

    fn describe(&self) -> String {
        format!("V4L2 camera {}", self.device.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_camera_is_a_clear_error() {
        let options = V4l2Options { device: "/dev/video-rivals-missing".into(), format: PixelFormat::Yuyv, width: 640, height: 480, fps: 30.0 };
        let e = V4l2Source::open(&options).unwrap_err().to_string();
        assert!(e.contains("/dev/video-rivals-missing") && e.contains("plugged in"), "{e}");
    }

    #[test]
    fn a_file_that_is_not_a_camera_is_refused() {
        let options = V4l2Options { device: "/dev/null".into(), format: PixelFormat::Mjpeg, width: 640, height: 480, fps: 30.0 };
        let e = V4l2Source::open(&options).unwrap_err().to_string();
        assert!(e.contains("/dev/null"), "{e}");
    }
}
