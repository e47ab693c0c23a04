//! MJPEG frames to RGB (the pure-Rust `jpeg-decoder`, which supplies the standard Huffman
//! tables UVC cameras leave out).

/// A decoded frame.
#[derive(Debug)]
pub struct Decoded {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// RGB8, packed rows.
    pub rgb: Vec<u8>,
}

/// Decodes one JPEG at the smallest DCT scale (1, 1/2, 1/4, 1/8) that is at least `want` in
/// one axis; grey images become RGB. The error says why the bytes are not a JPEG.
pub fn decode(bytes: &[u8], want: (u16, u16)) -> Result<Decoded, crate::Invalid> {
    decode_inner(bytes, want).map_err(crate::Invalid)
}

fn decode_inner(bytes: &[u8], want: (u16, u16)) -> Result<Decoded, String> {
    let mut decoder = jpeg_decoder::Decoder::new(bytes);
    let (width, height) = decoder.scale(want.0, want.1).map_err(|e| format!("not a JPEG image: {e}"))?;
    let pixels = decoder.decode().map_err(|e| format!("JPEG does not decode: {e}"))?;
    let info = decoder.info().ok_or("JPEG without a frame header")?;
    let rgb = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels,
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&g| [g, g, g]).collect(),
        other => return Err(format!("JPEG pixel format {other:?} is not supported (RGB or grey only)")),
    };
    let (width, height) = (width as u32, height as u32);
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(format!("JPEG decoded to {} bytes, expected {width}x{height}x3", rgb.len()));
    }
    Ok(Decoded { width, height, rgb })
}

/// The size `decode` gives a `full`-size JPEG asked for `want`: the smallest DCT scale (1/8,
/// 1/4, 1/2, 1) at least `want` in one axis, as `jpeg-decoder` chooses it.
pub fn decoded_size(full: (u32, u32), want: (u16, u16)) -> (u32, u32) {
    let scaled = |len: u32, eighths: u32| (len * eighths - 1) / 8 + 1;
    let eighths = [1, 2, 4].into_iter().find(|&n| scaled(full.0, n) >= want.0 as u32 || scaled(full.1, n) >= want.1 as u32).unwrap_or(8);
    (scaled(full.0, eighths), scaled(full.1, eighths))
}

/// Encodes an RGB image as a baseline JPEG (the synthetic camera's MJPEG frames).
pub fn encode(rgb: &[u8], width: u16, height: u16, quality: u8) -> Result<Vec<u8>, crate::Invalid> {
    let mut out = Vec::new();
    let encoder = jpeg_encoder::Encoder::new(&mut out, quality);
    encoder.encode(rgb, width, height, jpeg_encoder::ColorType::Rgb).map_err(|e| crate::Invalid(format!("cannot encode JPEG: {e}")))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 16x16 blocks of flat colour: JPEG keeps a flat block's colour (DC only), so decoding is
    /// exact up to the YCbCr rounding of the codec.
    #[test]
    fn flat_blocks_decode_to_their_colours() {
        let colours = [[230u8, 120, 20], [20, 200, 40], [250, 240, 10], [30, 60, 220]];
        let (w, h) = (32usize, 32usize);
        let mut rgb = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let c = colours[(y / 16) * 2 + x / 16];
                rgb[(y * w + x) * 3..][..3].copy_from_slice(&c);
            }
        }
        let jpeg = encode(&rgb, w as u16, h as u16, 100).unwrap();
        let d = decode(&jpeg, (w as u16, h as u16)).unwrap();
        assert_eq!((d.width, d.height), (32, 32));
        for (i, (a, b)) in d.rgb.iter().zip(&rgb).enumerate() {
            assert!((*a as i32 - *b as i32).abs() <= 2, "byte {i}: {a} vs {b}");
        }
        assert_eq!(decoded_size((32, 32), (16, 16)), (16, 16));
        assert_eq!(decoded_size((640, 480), (64, 48)), (80, 60), "1/8 scale covers 64x48");
        let half = decode(&jpeg, (16, 16)).unwrap();
        assert_eq!((half.width, half.height), (16, 16), "decoded at the 1/2 DCT scale");
        assert!((half.rgb[0] as i32 - 230).abs() <= 2);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for bytes in [&b""[..], b"\xff\xd8\xff", b"hello world", &[0xff; 64]] {
            assert!(decode(bytes, (8, 8)).is_err());
        }
    }
}
