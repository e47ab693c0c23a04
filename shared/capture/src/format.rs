//! The pixel formats cheap USB cameras deliver, and a stream's negotiated format.

use serde::{Deserialize, Serialize};

/// A raw frame's pixel format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// YUYV 4:2:2, packed: `Y0 U Y1 V` per two pixels, BT.601 limited range.
    Yuyv,
    /// Motion JPEG: one JPEG per frame (its Huffman tables may be omitted, as UVC allows).
    Mjpeg,
}

impl PixelFormat {
    /// The V4L2 fourcc.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Mjpeg => *b"MJPG",
        }
    }

    /// Parses a fourcc or a name (`YUYV`, `yuyv`, `MJPG`, `mjpeg`).
    pub fn parse(text: &str) -> Option<PixelFormat> {
        match text.to_ascii_lowercase().as_str() {
            "yuyv" | "yuy2" => Some(PixelFormat::Yuyv),
            "mjpg" | "mjpeg" => Some(PixelFormat::Mjpeg),
            _ => None,
        }
    }

    /// The file extension raw frames of this format are stored with.
    pub fn extension(self) -> &'static str {
        match self {
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Mjpeg => "mjpg",
        }
    }
}

/// What a source delivers: format, size (px), bytes per row (YUYV) and frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamFormat {
    /// Pixel format.
    pub format: PixelFormat,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Bytes per row of a YUYV frame (0: packed, `width * 2`).
    #[serde(default)]
    pub stride: u32,
    /// Frames per second.
    pub fps: f64,
}

impl StreamFormat {
    /// Bytes per YUYV row.
    pub fn row_bytes(&self) -> usize {
        if self.stride == 0 { self.width as usize * 2 } else { self.stride as usize }
    }
}
