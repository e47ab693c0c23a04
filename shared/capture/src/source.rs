//! Where raw frames come from: a [`FrameSource`] is a V4L2 camera ([`crate::v4l2`]) or a
//! directory of raw frames ([`DirSource`]), both handing raw YUYV / MJPEG bytes to the same
//! converter. [`RawDirWriter`] writes such a directory (`--record-raw`, [`crate::synth`]).
//!
//! A directory holds `camera.toml` (the [`StreamFormat`]) and one file per frame,
//! `frame-000000.yuyv` (or `.mjpg`), read in name order.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::{CaptureError, StreamFormat};

/// One raw frame, lent by its source.
#[derive(Debug, Clone, Copy)]
pub struct Captured<'a> {
    /// The raw bytes (YUYV or one JPEG).
    pub data: &'a [u8],
    /// When it was captured, `CLOCK_MONOTONIC` ns (the run's clock).
    pub capture_ns: u64,
    /// Index of the frame in its source (0-based; a camera's own sequence).
    pub index: u64,
}

/// What [`FrameSource::next_frame`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// A frame was handed to the callback.
    Frame,
    /// No frame within the timeout.
    Timeout,
    /// The source has no more frames (a directory played once).
    End,
}

/// A camera: it hands raw frames of its [`StreamFormat`] to a callback.
pub trait FrameSource {
    /// What it delivers.
    fn format(&self) -> StreamFormat;
    /// Waits up to `timeout` for the next frame and lends it to `take`.
    fn next_frame(&mut self, timeout: Duration, take: &mut dyn FnMut(Captured<'_>) -> Result<(), CaptureError>) -> Result<Next, CaptureError>;
    /// For messages: the device or directory.
    fn describe(&self) -> String;
}

/// Which recorded frame comes next: in order, once or in a loop (the file sources' cursor).
#[derive(Debug, Clone)]
pub(crate) struct Playlist {
    len: usize,
    next: usize,
    played: u64,
    looped: bool,
}

impl Playlist {
    pub(crate) fn new(len: usize, looped: bool) -> Playlist {
        Playlist { len, next: 0, played: 0, looped }
    }

    /// The position of the next frame and its index among the frames played so far; `None`
    /// at the end of a playlist that does not loop.
    pub(crate) fn advance(&mut self) -> Option<(usize, u64)> {
        if self.next == self.len {
            if !self.looped || self.len == 0 {
                return None;
            }
            self.next = 0;
        }
        let at = (self.next, self.played);
        self.next += 1;
        self.played += 1;
        Some(at)
    }
}

/// The name of a directory's stream settings file.
pub const CAMERA_TOML: &str = "camera.toml";

/// A directory of raw frames, played in name order, once or in a loop.
#[derive(Debug)]
pub struct DirSource {
    dir: PathBuf,
    format: StreamFormat,
    files: Vec<PathBuf>,
    playlist: Playlist,
    buffer: Vec<u8>,
}

impl DirSource {
    /// Opens `dir`: reads `camera.toml` and lists the frames; errors name the file and field.
    pub fn open(dir: &Path, looped: bool) -> Result<DirSource, CaptureError> {
        let settings = dir.join(CAMERA_TOML);
        let text = std::fs::read_to_string(&settings).map_err(|e| CaptureError::io(&settings, e))?;
        let format: StreamFormat = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0);
            CaptureError::config(&settings, format!("line {line}: {}", e.message()))
        })?;
        if !(format.fps.is_finite() && format.fps > 0.0) {
            return Err(CaptureError::config(&settings, format!("fps {}: must be a positive number", format.fps)));
        }
        let ext = format.format.extension();
        let mut files: Vec<PathBuf> =
            std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == ext)).collect();
        files.sort();
        if files.is_empty() {
            return Err(CaptureError::config(dir, format!("no *.{ext} frames (camera.toml says format = {:?})", format.format)));
        }
        let playlist = Playlist::new(files.len(), looped);
        Ok(DirSource { dir: dir.to_path_buf(), format, files, playlist, buffer: Vec::new() })
    }

    /// Number of frame files.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// True if the directory has no frames (never: [`DirSource::open`] refuses it).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

impl FrameSource for DirSource {
    fn format(&self) -> StreamFormat {
        self.format
    }

    fn next_frame(&mut self, _timeout: Duration, take: &mut dyn FnMut(Captured<'_>) -> Result<(), CaptureError>) -> Result<Next, CaptureError> {
        let Some((at, index)) = self.playlist.advance() else { return Ok(Next::End) };
        let path = &self.files[at];
        self.buffer.clear();
        let mut file = std::fs::File::open(path).map_err(|e| CaptureError::io(path, e))?;
        std::io::Read::read_to_end(&mut file, &mut self.buffer).map_err(|e| CaptureError::io(path, e))?;
        take(Captured { data: &self.buffer, capture_ns: rivals_contract::monotonic_ns(), index })?;
        Ok(Next::Frame)
    }

    fn describe(&self) -> String {
        format!("directory {}", self.dir.display())
    }
}

/// Writes raw frames into a directory [`DirSource`] can play.
#[derive(Debug)]
pub struct RawDirWriter {
    dir: PathBuf,
    format: StreamFormat,
    written: u64,
}

impl RawDirWriter {
    /// Creates `dir` (and its parents) and writes `camera.toml`.
    pub fn create(dir: &Path, format: StreamFormat) -> Result<RawDirWriter, CaptureError> {
        std::fs::create_dir_all(dir).map_err(|e| CaptureError::io(dir, e))?;
        let settings = dir.join(CAMERA_TOML);
        let text = toml::to_string(&format).map_err(|e| CaptureError::config(&settings, e.to_string()))?;
        std::fs::write(&settings, text).map_err(|e| CaptureError::io(&settings, e))?;
        Ok(RawDirWriter { dir: dir.to_path_buf(), format, written: 0 })
    }

    /// Appends one raw frame.
    pub fn write(&mut self, data: &[u8]) -> Result<(), CaptureError> {
        let path = self.dir.join(format!("frame-{:06}.{}", self.written, self.format.format.extension()));
        std::fs::write(&path, data).map_err(|e| CaptureError::io(&path, e))?;
        self.written += 1;
        Ok(())
    }

    /// Frames written.
    pub fn written(&self) -> u64 {
        self.written
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PixelFormat;

    #[test]
    fn a_directory_plays_back_what_was_written_in_order_and_loops() {
        let dir = std::env::temp_dir().join(format!("rivals-dirsource-{}", std::process::id()));
        let format = StreamFormat { format: PixelFormat::Yuyv, width: 2, height: 1, stride: 0, fps: 30.0 };
        let mut w = RawDirWriter::create(&dir, format).unwrap();
        for i in 0..3u8 {
            w.write(&[i, 128, i, 128]).unwrap();
        }
        let mut s = DirSource::open(&dir, true).unwrap();
        assert_eq!(s.format(), format);
        let mut seen = Vec::new();
        for _ in 0..5 {
            assert_eq!(
                s.next_frame(Duration::ZERO, &mut |c| {
                    seen.push((c.index, c.data[0]));
                    Ok(())
                })
                .unwrap(),
                Next::Frame
            );
        }
        assert_eq!(seen, [(0, 0), (1, 1), (2, 2), (3, 0), (4, 1)]);
        let mut once = DirSource::open(&dir, false).unwrap();
        for _ in 0..3 {
            once.next_frame(Duration::ZERO, &mut |_| Ok(())).unwrap();
        }
        assert_eq!(once.next_frame(Duration::ZERO, &mut |_| Ok(())).unwrap(), Next::End);
        std::fs::write(dir.join(CAMERA_TOML), "format = \"yuyv\"\nwidth = 2\nheight = 1\nfps = \"fast\"\n").unwrap();
        let e = DirSource::open(&dir, false).unwrap_err().to_string();
        assert!(e.contains("camera.toml") && e.contains("line 4"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Which source to open, as the launch file says; opened only when the node starts (so a
/// graph can be checked on a machine without the camera).
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// A V4L2 camera.
    V4l2(crate::v4l2::V4l2Options),
    /// An MCAP file of raw frames ([`crate::mcap_raw`]), played once or in a loop.
    Mcap {
        /// The file.
        path: PathBuf,
        /// Start over at the end.
        looped: bool,
    },
    /// A directory of raw frames, played once or in a loop.
    Dir {
        /// The directory.
        dir: PathBuf,
        /// Start over at the end.
        looped: bool,
    },
}

impl SourceSpec {
    /// Opens the source.
    pub fn open(&self) -> Result<Box<dyn FrameSource>, CaptureError> {
        Ok(match self {
            SourceSpec::V4l2(options) => Box::new(crate::v4l2::V4l2Source::open(options)?),
            SourceSpec::Dir { dir, looped } => Box::new(DirSource::open(dir, *looped)?),
            SourceSpec::Mcap { path, looped } => Box::new(crate::McapSource::open(path, *looped)?),
        })
    }
}

/// Where raw frames are stored: a directory, or an MCAP file (a path ending in `.mcap`).
pub enum RawSink {
    /// A directory [`DirSource`] plays.
    Dir(RawDirWriter),
    /// An MCAP file [`crate::McapSource`] plays.
    Mcap(Box<crate::McapRawWriter>),
}

impl RawSink {
    /// Creates the sink `path` names, for frames of `format`.
    pub fn create(path: &Path, format: StreamFormat) -> Result<RawSink, CaptureError> {
        Ok(if path.extension().is_some_and(|e| e == "mcap") { RawSink::Mcap(Box::new(crate::McapRawWriter::create(path, format)?)) } else { RawSink::Dir(RawDirWriter::create(path, format)?) })
    }

    /// Appends one raw frame.
    pub fn write(&mut self, data: &[u8], capture_ns: u64) -> Result<(), CaptureError> {
        match self {
            RawSink::Dir(w) => w.write(data),
            RawSink::Mcap(w) => w.write(data, capture_ns),
        }
    }

    /// Frames written.
    pub fn written(&self) -> u64 {
        match self {
            RawSink::Dir(w) => w.written(),
            RawSink::Mcap(w) => w.written(),
        }
    }

    /// Completes the sink (an MCAP file gets its summary); returns the frames written.
    pub fn finish(self) -> Result<u64, CaptureError> {
        match self {
            RawSink::Dir(w) => Ok(w.written()),
            RawSink::Mcap(w) => w.finish(),
        }
    }
}

/// Captures `frames` raw frames of `source` into `path` (a directory, or an `.mcap` file)
/// without a run (`rivals-camera --record-raw PATH` outside a launch); returns how many were written.
pub fn record_raw(source: &mut dyn FrameSource, path: &Path, frames: u64, timeout: Duration) -> Result<u64, CaptureError> {
    let mut sink = RawSink::create(path, source.format())?;
    while sink.written() < frames {
        match source.next_frame(timeout, &mut |raw| sink.write(raw.data, raw.capture_ns))? {
            Next::Frame => {}
            Next::End => break,
            Next::Timeout => return Err(CaptureError::Unsupported(format!("{}: no frame within {timeout:?}", source.describe()))),
        }
    }
    sink.finish()
}
