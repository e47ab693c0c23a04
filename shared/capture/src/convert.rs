//! Decode and resize in one pass: a lookup table from every output pixel to the raw pixel it
//! shows, built once per source size, applied per frame straight into the caller's buffer (the
//! loaned sample). YUYV is converted only at the sampled pixels; MJPEG is decoded (at the
//! smallest DCT scale that still covers the output) and then sampled.

use rivals_vision::OmniCamera;

use crate::{CaptureError, OmniCalibration, PixelFormat, StreamFormat, mjpeg};

/// What the output image is, relative to the raw image.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// The whole raw image, resized (nearest neighbour) to `width` x `height`.
    Resize {
        /// Output width, px.
        width: u16,
        /// Output height, px.
        height: u16,
    },
    /// A mirror image unwarped into the canonical omni disc of `camera` (what the simulator
    /// renders and perception reads), through the mirror's `calibration`.
    Omni {
        /// The canonical omni camera (its size and radial mapping).
        camera: OmniCamera,
        /// The real mirror's calibration (in raw-image pixels).
        calibration: OmniCalibration,
    },
}

impl Geometry {
    /// Output size, px.
    pub fn out_size(&self) -> (u16, u16) {
        match self {
            Geometry::Resize { width, height } => (*width, *height),
            Geometry::Omni { camera, .. } => (camera.size, camera.size),
        }
    }

    /// The raw-image point (continuous px) output pixel `(u, v)` shows, if any.
    fn source_point(&self, u: u16, v: u16, full: (u32, u32)) -> Option<(f64, f64)> {
        let (uc, vc) = (u as f64 + 0.5, v as f64 + 0.5);
        match self {
            Geometry::Resize { width, height } => Some((uc * full.0 as f64 / *width as f64, vc * full.1 as f64 / *height as f64)),
            Geometry::Omni { camera, calibration } => {
                let c = camera.radius();
                let (du, dv) = (c - uc, c - vc);
                let rho = du.hypot(dv) / c;
                if rho >= 1.0 {
                    return None;
                }
                let d = camera.half_radius_distance * rho / (1.0 - rho);
                calibration.image_point(d, du.atan2(dv))
            }
        }
    }
}

/// Marks an output pixel that shows nothing (black).
const NOTHING: u32 = u32::MAX;
/// In a YUYV table entry: the pixel is the second of its pair.
const ODD: u32 = 1 << 31;

/// The table of one raw layout.
#[derive(Debug, Default)]
struct Table {
    key: (u32, u32, usize),
    entries: Vec<u32>,
}

/// Converts raw frames of one stream into output images of one [`Geometry`].
#[derive(Debug)]
pub struct Converter {
    geometry: Geometry,
    stream: StreamFormat,
    table: Table,
}

impl Converter {
    /// A converter for frames of `stream`; an error if the sizes are out of range.
    pub fn new(geometry: Geometry, stream: StreamFormat) -> Result<Converter, CaptureError> {
        let (w, h) = geometry.out_size();
        if w == 0 || h == 0 || w as usize > rivals_contract::MAX_IMAGE_WIDTH || h as usize > rivals_contract::MAX_IMAGE_HEIGHT {
            return Err(CaptureError::Unsupported(format!("output size {w}x{h} is outside 1x1..{}x{}", rivals_contract::MAX_IMAGE_WIDTH, rivals_contract::MAX_IMAGE_HEIGHT)));
        }
        if stream.width == 0 || stream.height == 0 || (stream.format == PixelFormat::Yuyv && !stream.width.is_multiple_of(2)) {
            return Err(CaptureError::Unsupported(format!("raw size {}x{} (YUYV needs an even width)", stream.width, stream.height)));
        }
        if stream.format == PixelFormat::Yuyv && stream.row_bytes() < stream.width as usize * 2 {
            return Err(CaptureError::Unsupported(format!("stride {} is less than 2 x width {}", stream.row_bytes(), stream.width)));
        }
        Ok(Converter { geometry, stream, table: Table::default() })
    }

    /// Output size, px.
    pub fn out_size(&self) -> (u16, u16) {
        self.geometry.out_size()
    }

    /// The stream this converter reads.
    pub fn stream(&self) -> &StreamFormat {
        &self.stream
    }

    /// Converts raw frame `index` (for error messages) into `out` (`width * height * 3` RGB bytes).
    pub fn convert(&mut self, raw: &[u8], index: u64, out: &mut [u8]) -> Result<(), CaptureError> {
        let (w, h) = self.out_size();
        if out.len() != w as usize * h as usize * 3 {
            return Err(CaptureError::Unsupported(format!("output buffer of {} bytes for a {w}x{h} image", out.len())));
        }
        match self.stream.format {
            PixelFormat::Yuyv => {
                let (sw, sh, stride) = (self.stream.width, self.stream.height, self.stream.row_bytes());
                let need = stride * (sh as usize - 1) + sw as usize * 2;
                if raw.len() < need {
                    return Err(CaptureError::BadFrame { frame: index, message: format!("{} bytes, a {sw}x{sh} YUYV frame needs {need}", raw.len()) });
                }
                self.ensure_table(sw, sh, stride, 2);
                apply_yuyv(&self.table.entries, raw, out);
            }
            PixelFormat::Mjpeg => {
                let want = self.decode_size();
                let image = mjpeg::decode(raw, want).map_err(|e| CaptureError::BadFrame { frame: index, message: e.0 })?;
                self.ensure_table(image.width, image.height, image.width as usize * 3, 3);
                apply_rgb(&self.table.entries, &image.rgb, out);
            }
        }
        Ok(())
    }

    /// Builds the lookup table for the stream's frames now (it is otherwise built on the first
    /// frame, which would then come late): a node calls this when it starts.
    pub fn prepare(&mut self) {
        let (w, h, stride) = (self.stream.width, self.stream.height, self.stream.row_bytes());
        match self.stream.format {
            PixelFormat::Yuyv => self.ensure_table(w, h, stride, 2),
            PixelFormat::Mjpeg => {
                let (dw, dh) = mjpeg::decoded_size((w, h), self.decode_size());
                self.ensure_table(dw, dh, dw as usize * 3, 3);
            }
        }
    }

    /// The smallest decoded size that still covers the output's detail.
    fn decode_size(&self) -> (u16, u16) {
        match &self.geometry {
            Geometry::Resize { width, height } => (*width, *height),
            Geometry::Omni { camera, calibration } => {
                let scale = camera.size as f64 / (2.0 * calibration.outer_radius);
                let (w, h) = (self.stream.width as f64 * scale, self.stream.height as f64 * scale);
                (w.ceil().clamp(1.0, u16::MAX as f64) as u16, h.ceil().clamp(1.0, u16::MAX as f64) as u16)
            }
        }
    }

    /// Builds the table for a raw image of `sw` x `sh` (`stride` bytes per row, `bpp` bytes per
    /// pixel; YUYV when `bpp` is 2), unless it exists.
    fn ensure_table(&mut self, sw: u32, sh: u32, stride: usize, bpp: usize) {
        let key = (sw, sh, stride);
        if self.table.key == key && !self.table.entries.is_empty() {
            return;
        }
        let (w, h) = self.out_size();
        let full = (self.stream.width, self.stream.height);
        let (sx, sy) = (sw as f64 / full.0 as f64, sh as f64 / full.1 as f64);
        let mut entries = Vec::with_capacity(w as usize * h as usize);
        for v in 0..h {
            for u in 0..w {
                let entry = self.geometry.source_point(u, v, full).and_then(|(x, y)| {
                    let (x, y) = ((x * sx).floor(), (y * sy).floor());
                    if !(x >= 0.0 && y >= 0.0 && x < sw as f64 && y < sh as f64) {
                        return None;
                    }
                    let (x, y) = (x as usize, y as usize);
                    Some(if bpp == 2 { (y * stride + (x / 2) * 4) as u32 | if x % 2 == 1 { ODD } else { 0 } } else { (y * stride + x * bpp) as u32 })
                });
                entries.push(entry.unwrap_or(NOTHING));
            }
        }
        self.table = Table { key, entries };
    }
}

fn apply_yuyv(table: &[u32], raw: &[u8], out: &mut [u8]) {
    for (pixel, &entry) in out.chunks_exact_mut(3).zip(table) {
        if entry == NOTHING {
            pixel.fill(0);
            continue;
        }
        let base = (entry & !ODD) as usize;
        let y = raw[base + if entry & ODD != 0 { 2 } else { 0 }];
        pixel.copy_from_slice(&yuv_to_rgb(y, raw[base + 1], raw[base + 3]));
    }
}

fn apply_rgb(table: &[u32], rgb: &[u8], out: &mut [u8]) {
    for (pixel, &entry) in out.chunks_exact_mut(3).zip(table) {
        if entry == NOTHING {
            pixel.fill(0);
        } else {
            let i = entry as usize;
            pixel.copy_from_slice(&rgb[i..i + 3]);
        }
    }
}

/// BT.601 limited-range YCbCr to RGB, in integers (the conversion V4L2 YUYV cameras use).
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = 298 * (y as i32 - 16);
    let (d, e) = (u as i32 - 128, v as i32 - 128);
    let clip = |x: i32| ((x + 128) >> 8).clamp(0, 255) as u8;
    [clip(c + 409 * e), clip(c - 100 * d - 208 * e), clip(c + 516 * d)]
}

/// RGB to BT.601 limited-range YCbCr (the inverse of [`yuv_to_rgb`] up to rounding).
pub fn rgb_to_yuv(rgb: [u8; 3]) -> [u8; 3] {
    let [r, g, b] = rgb.map(|c| c as i32);
    let y = ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16;
    let u = ((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128;
    let v = ((112 * r - 94 * g - 18 * b + 128) >> 8) + 128;
    [y, u, v].map(|c| c.clamp(0, 255) as u8)
}

/// Packs an RGB image (even width) as YUYV: each pair of pixels shares the mean of their chroma.
pub fn encode_yuyv(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(width * height * 2);
    for row in rgb.chunks_exact(width * 3).take(height) {
        for pair in row.chunks_exact(6) {
            let a = rgb_to_yuv([pair[0], pair[1], pair[2]]);
            let b = rgb_to_yuv([pair[3], pair[4], pair[5]]);
            let mean = |i: usize| (a[i] as u16 + b[i] as u16).div_ceil(2) as u8;
            out.extend_from_slice(&[a[0], mean(1), b[0], mean(2)]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(format: PixelFormat, width: u32, height: u32) -> StreamFormat {
        StreamFormat { format, width, height, stride: 0, fps: 30.0 }
    }

    #[test]
    fn yuyv_decodes_exactly_on_known_values() {
        // Reference values of the BT.601 limited-range integer conversion.
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        assert_eq!(yuv_to_rgb(81, 90, 240), [255, 0, 0]);
        assert_eq!(yuv_to_rgb(145, 54, 34), [0, 255, 1]);
        assert_eq!(yuv_to_rgb(41, 240, 110), [0, 0, 255]);
        assert_eq!(yuv_to_rgb(126, 128, 128), [128, 128, 128]);
        // A 4x2 frame, each pixel pair with its own chroma, through the converter unresized.
        let raw = [16, 128, 235, 128, 81, 90, 81, 240, 145, 54, 145, 34, 41, 240, 126, 110];
        let mut c = Converter::new(Geometry::Resize { width: 4, height: 2 }, stream(PixelFormat::Yuyv, 4, 2)).unwrap();
        let mut out = [0u8; 4 * 2 * 3];
        c.convert(&raw, 0, &mut out).unwrap();
        let expected: Vec<u8> = [yuv_to_rgb(16, 128, 128), yuv_to_rgb(235, 128, 128), [255, 0, 0], [255, 0, 0], [0, 255, 1], [0, 255, 1], [0, 0, 255], yuv_to_rgb(126, 240, 110)].concat();
        assert_eq!(out.to_vec(), expected);
    }

    #[test]
    fn yuyv_rows_with_padding_are_read_by_their_stride() {
        let mut raw = vec![0u8; 2 * 12];
        raw[..8].copy_from_slice(&[235, 128, 235, 128, 16, 128, 16, 128]);
        raw[12..20].copy_from_slice(&[16, 128, 16, 128, 235, 128, 235, 128]);
        let s = StreamFormat { stride: 12, ..stream(PixelFormat::Yuyv, 4, 2) };
        let mut c = Converter::new(Geometry::Resize { width: 2, height: 2 }, s).unwrap();
        let mut out = [0u8; 12];
        c.convert(&raw, 0, &mut out).unwrap();
        assert_eq!(out, [255, 255, 255, 0, 0, 0, 0, 0, 0, 255, 255, 255]);
    }

    #[test]
    fn a_short_frame_is_an_error_naming_it() {
        let mut c = Converter::new(Geometry::Resize { width: 2, height: 2 }, stream(PixelFormat::Yuyv, 4, 4)).unwrap();
        let e = c.convert(&[0; 10], 7, &mut [0; 12]).unwrap_err().to_string();
        assert!(e.contains("frame 7") && e.contains("needs 32"), "{e}");
    }

    #[test]
    fn resizing_picks_the_nearest_pixel() {
        // 4x4 RGB -> YUYV -> 2x2: each output pixel shows the centre-nearest raw pixel.
        let mut rgb = vec![0u8; 4 * 4 * 3];
        for (i, p) in rgb.chunks_exact_mut(3).enumerate() {
            if (i % 4) >= 2 {
                p.copy_from_slice(&[255, 255, 255]);
            }
        }
        let raw = encode_yuyv(&rgb, 4, 4);
        let mut c = Converter::new(Geometry::Resize { width: 2, height: 2 }, stream(PixelFormat::Yuyv, 4, 4)).unwrap();
        let mut out = [0u8; 12];
        c.convert(&raw, 0, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 255, 255, 255, 0, 0, 0, 255, 255, 255]);
    }

    #[test]
    fn rgb_survives_the_yuyv_round_trip_within_rounding() {
        for rgb in [[0, 0, 0], [255, 255, 255], [230, 120, 20], [20, 200, 40], [250, 240, 10], [30, 60, 220]] {
            let back = {
                let [y, u, v] = rgb_to_yuv(rgb);
                yuv_to_rgb(y, u, v)
            };
            for k in 0..3 {
                assert!((back[k] as i32 - rgb[k] as i32).abs() <= 3, "{rgb:?} came back as {back:?}");
            }
        }
    }
}
