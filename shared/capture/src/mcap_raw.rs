//! Raw camera frames in an MCAP file: one channel, `raw/<format>`, whose metadata is the
//! [`StreamFormat`] (`format`, `width`, `height`, `stride`, `fps`); each message is one raw frame
//! as the camera delivered it, logged at its capture time. [`McapRawWriter`] writes it
//! (`rivals-camera --record-raw FILE.mcap`), [`McapSource`] plays it back through the same
//! converter as a camera (`--mcap FILE`). The source reads the whole file into memory at open:
//! for captures longer than memory, record into a directory.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::{CaptureError, Captured, FrameSource, Next, PixelFormat, StreamFormat};

/// The message encoding of raw frames.
pub const ENCODING: &str = "rivals.raw-frame";

fn mcap_error(path: &Path, e: impl std::fmt::Display) -> CaptureError {
    CaptureError::config(path, format!("MCAP: {e}"))
}

/// Writes raw frames into an MCAP file.
pub struct McapRawWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channel: u16,
    written: u64,
}

impl McapRawWriter {
    /// Creates `path` for frames of `format`.
    pub fn create(path: &Path, format: StreamFormat) -> Result<McapRawWriter, CaptureError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| CaptureError::io(dir, e))?;
        }
        let file = File::create(path).map_err(|e| CaptureError::io(path, e))?;
        let mut writer = mcap::WriteOptions::new().compression(None).profile("rivals-raw").create(BufWriter::new(file)).map_err(|e| mcap_error(path, e))?;
        let meta: BTreeMap<String, String> = [
            ("format", format!("{:?}", format.format).to_lowercase()),
            ("width", format.width.to_string()),
            ("height", format.height.to_string()),
            ("stride", format.stride.to_string()),
            ("fps", format.fps.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let topic = format!("raw/{}", format.format.extension());
        let channel = writer.add_channel(0, &topic, ENCODING, &meta).map_err(|e| mcap_error(path, e))?;
        Ok(McapRawWriter { path: path.to_path_buf(), writer, channel, written: 0 })
    }

    /// Appends one raw frame captured at `capture_ns`.
    pub fn write(&mut self, data: &[u8], capture_ns: u64) -> Result<(), CaptureError> {
        let header = mcap::records::MessageHeader { channel_id: self.channel, sequence: self.written as u32, log_time: capture_ns, publish_time: capture_ns };
        self.writer.write_to_known_channel(&header, data).map_err(|e| mcap_error(&self.path, e))?;
        self.written += 1;
        Ok(())
    }

    /// Frames written.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<u64, CaptureError> {
        self.writer.finish().map_err(|e| mcap_error(&self.path, e))?;
        Ok(self.written)
    }
}

/// Plays an MCAP file of raw frames, once or in a loop.
#[derive(Debug)]
pub struct McapSource {
    path: PathBuf,
    format: StreamFormat,
    frames: Vec<Vec<u8>>,
    playlist: crate::source::Playlist,
}

impl McapSource {
    /// Opens and reads `path`; errors name the file and what is wrong with it.
    pub fn open(path: &Path, looped: bool) -> Result<McapSource, CaptureError> {
        let bytes = std::fs::read(path).map_err(|e| CaptureError::io(path, e))?;
        let stream = mcap::MessageStream::new(&bytes).map_err(|e| mcap_error(path, e))?;
        let (mut format, mut frames) = (None, Vec::new());
        for message in stream {
            let message = message.map_err(|e| mcap_error(path, e))?;
            if message.channel.message_encoding != ENCODING {
                continue;
            }
            if format.is_none() {
                format = Some(stream_format(path, &message.channel.metadata)?);
            }
            frames.push(message.data.into_owned());
        }
        let format = format.ok_or_else(|| mcap_error(path, format!("no {ENCODING} messages (not a raw-frame recording)")))?;
        let playlist = crate::source::Playlist::new(frames.len(), looped);
        Ok(McapSource { path: path.to_path_buf(), format, frames, playlist })
    }

    /// Frames in the file.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True if it holds no frame (never: [`McapSource::open`] refuses such a file).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

fn stream_format(path: &Path, meta: &BTreeMap<String, String>) -> Result<StreamFormat, CaptureError> {
    let field = |k: &str| meta.get(k).ok_or_else(|| mcap_error(path, format!("channel metadata has no {k:?}")));
    let number = |k: &str| -> Result<f64, CaptureError> { field(k)?.parse::<f64>().map_err(|_| mcap_error(path, format!("channel metadata {k} = {:?} is not a number", meta[k]))) };
    let format = PixelFormat::parse(field("format")?).ok_or_else(|| mcap_error(path, format!("channel metadata format = {:?}: not yuyv or mjpeg", meta["format"])))?;
    let fps = number("fps")?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(mcap_error(path, format!("channel metadata fps = {fps}: must be positive")));
    }
    Ok(StreamFormat { format, width: number("width")? as u32, height: number("height")? as u32, stride: number("stride")? as u32, fps })
}

impl FrameSource for McapSource {
    fn format(&self) -> StreamFormat {
        self.format
    }

    fn next_frame(&mut self, _timeout: Duration, take: &mut dyn FnMut(Captured<'_>) -> Result<(), CaptureError>) -> Result<Next, CaptureError> {
        let Some((at, index)) = self.playlist.advance() else { return Ok(Next::End) };
        take(Captured { data: &self.frames[at], capture_ns: rivals_contract::monotonic_ns(), index })?;
        Ok(Next::Frame)
    }

    fn describe(&self) -> String {
        format!("raw-frame recording {}", self.path.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_frames_survive_an_mcap_round_trip_and_garbage_is_an_error() {
        let dir = std::env::temp_dir().join(format!("rivals-mcap-raw-{}", std::process::id()));
        let path = dir.join("raw.mcap");
        let format = StreamFormat { format: PixelFormat::Mjpeg, width: 32, height: 16, stride: 0, fps: 15.0 };
        let mut w = McapRawWriter::create(&path, format).unwrap();
        let frames: Vec<Vec<u8>> = (0..4u8).map(|i| vec![i; 10 + i as usize]).collect();
        for (i, f) in frames.iter().enumerate() {
            w.write(f, 1000 + i as u64).unwrap();
        }
        assert_eq!(w.finish().unwrap(), 4);
        let mut s = McapSource::open(&path, true).unwrap();
        assert_eq!(s.format(), format);
        let mut seen = Vec::new();
        for _ in 0..5 {
            s.next_frame(Duration::ZERO, &mut |c| {
                seen.push(c.data.to_vec());
                Ok(())
            })
            .unwrap();
        }
        assert_eq!(seen[..4], frames[..]);
        assert_eq!(seen[4], frames[0], "looped");
        std::fs::write(&path, b"not an mcap").unwrap();
        let e = McapSource::open(&path, false).unwrap_err().to_string();
        assert!(e.contains("raw.mcap") && e.contains("MCAP"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
