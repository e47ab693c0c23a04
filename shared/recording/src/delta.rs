//! Delta coding of camera frames: a frame of a mostly static field differs from the channel's
//! previous frame in a few small regions, so the recorder stores only those (the message's
//! header stays as it is, so its frame and sequence number read without decoding).
//!
//! A coded payload is either a key (`KEY`, then the payload's bytes) or a delta (`DELTA`, the
//! payload's length as `u32` LE, then runs of `u32` LE bytes to keep from the previous payload,
//! `u32` LE bytes that follow, those bytes; whatever follows the last run is kept). A channel's
//! first message in a file is a key, and so is one whose length changed. Decoding checks every
//! length against its bounds: damaged bytes are an error, never a panic.
//!
//! A camera frame that states where it changed since the channel's previous frame
//! ([`rivals_contract::CameraFrame::changes`]) is compared only there ([`frame_changes`],
//! [`encode_within`]): the same coding, for a few kB read instead of the whole image twice.

use core::mem::offset_of;
use std::ops::Range;

use rivals_contract::{CameraFrame, MAX_CHANGED_BOXES, PixelBox};

/// First byte of a key: the payload follows as it is.
const KEY: u8 = 0;
/// First byte of a delta against the previous payload.
const DELTA: u8 = 1;
/// Payloads are compared in blocks of this many bytes; a changed block is stored whole.
const BLOCK: usize = 64;

/// Payloads are first compared in spans of this many bytes (one `memcmp` each, at memory
/// speed); only a span that differs is compared block by block.
const SPAN: usize = 4096;

fn put_u32(out: &mut Vec<u8>, v: usize) {
    out.extend_from_slice(&(v as u32).to_le_bytes());
}

/// Appends the coding of `payload` against `base` (the channel's previous payload) to `out`,
/// and makes `base` equal to `payload` (copying only what changed).
pub fn encode(base: &mut Vec<u8>, payload: &[u8], out: &mut Vec<u8>) {
    encode_within(base, payload, std::slice::from_ref(&(0..payload.len())), out);
}

/// [`encode`] for a payload that differs from `base` only inside `ranges` (sorted, disjoint,
/// within the payload; otherwise the whole payload is compared): only those bytes are read.
/// The coding is the same format, read by [`decode`].
pub fn encode_within(base: &mut Vec<u8>, payload: &[u8], ranges: &[Range<usize>], out: &mut Vec<u8>) {
    if base.len() != payload.len() || base.is_empty() || u32::try_from(payload.len()).is_err() {
        out.push(KEY);
        out.extend_from_slice(payload);
        base.clear();
        base.extend_from_slice(payload);
        return;
    }
    let whole = 0..payload.len();
    let ordered = ranges.windows(2).all(|w| w[0].end <= w[1].start) && ranges.iter().all(|r| r.start <= r.end && r.end <= payload.len());
    let ranges = if ordered { ranges } else { std::slice::from_ref(&whole) };
    out.push(DELTA);
    put_u32(out, payload.len());
    let mut kept_to = 0;
    for range in ranges {
        code_range(base, payload, range.clone(), &mut kept_to, out);
    }
}

/// Codes the changed blocks of `payload[range]` (blocks counted from the range's start) as
/// runs after `kept_to`, and copies them into `base`.
fn code_range(base: &mut [u8], payload: &[u8], range: Range<usize>, kept_to: &mut usize, out: &mut Vec<u8>) {
    let len = range.end;
    let differs = |at: usize, base: &[u8]| {
        let end = (at + BLOCK).min(len);
        payload[at..end] != base[at..end]
    };
    let mut at = range.start;
    while at < len {
        // A span alike: skip it whole (a static field is most of every frame).
        let span_end = (at + SPAN).min(len);
        if (at - range.start).is_multiple_of(SPAN) && payload[at..span_end] == base[at..span_end] {
            at = span_end;
            continue;
        }
        if !differs(at, base) {
            at += BLOCK;
            continue;
        }
        // This block differs (checked above): the run goes on while the next ones do.
        let start = at;
        at += BLOCK;
        while at < len && differs(at, base) {
            at += BLOCK;
        }
        let end = at.min(len);
        put_u32(out, start - *kept_to);
        put_u32(out, end - start);
        out.extend_from_slice(&payload[start..end]);
        base[start..end].copy_from_slice(&payload[start..end]);
        *kept_to = end;
    }
}

/// Codes a camera frame's payload against `base` as a recorder does: from where the frame
/// states it changed when that statement is about `base` ([`frame_changes`], with `ranges` as
/// scratch), else comparing it whole ([`encode`]). True if it was coded from the statement.
pub fn encode_frame(base: &mut Vec<u8>, payload: &[u8], ranges: &mut Vec<Range<usize>>, out: &mut Vec<u8>) -> bool {
    let stated = frame_changes(base, payload, ranges);
    if stated {
        encode_within(base, payload, ranges, out);
    } else {
        encode(base, payload, out);
    }
    stated
}

/// Where a camera frame's payload (the [`CameraFrame`] bytes up to its used image) may differ
/// from `base`, the channel's previous payload, as byte ranges in `out` (sorted, disjoint): its
/// metadata and the rows of the boxes its publisher stated ([`CameraFrame::changes`]). False
/// (and `out` left empty) when the frame states nothing, or its statement is not about `base`
/// (another capture time, another size) or does not fit: then the whole payload is compared.
pub fn frame_changes(base: &[u8], payload: &[u8], out: &mut Vec<Range<usize>>) -> bool {
    out.clear();
    let pixels = offset_of!(CameraFrame, pixels);
    let (Some(meta), Some(base_meta)) = (payload.get(..pixels), base.get(..pixels)) else { return false };
    if base.len() != payload.len() {
        return false;
    }
    let u16_at = |bytes: &[u8], at: usize| u16::from_ne_bytes([bytes[at], bytes[at + 1]]) as usize;
    let u64_at = |bytes: &[u8], at: usize| bytemuck::pod_read_unaligned::<u64>(&bytes[at..at + 8]);
    let (width, height) = (u16_at(meta, offset_of!(CameraFrame, width)), u16_at(meta, offset_of!(CameraFrame, height)));
    let since = u64_at(meta, offset_of!(CameraFrame, changed_since_ns));
    let same_size = (width, height) == (u16_at(base_meta, offset_of!(CameraFrame, width)), u16_at(base_meta, offset_of!(CameraFrame, height)));
    let boxes = u16_at(meta, offset_of!(CameraFrame, changed_boxes));
    if since == 0 || since != u64_at(base_meta, offset_of!(CameraFrame, capture_ns)) || !same_size || boxes > MAX_CHANGED_BOXES || pixels + width * height * 3 != payload.len() {
        return false;
    }
    let first = offset_of!(CameraFrame, changed);
    let mut stated = [(0usize, 0usize, 0usize, 0usize); MAX_CHANGED_BOXES];
    for (k, slot) in stated.iter_mut().enumerate().take(boxes) {
        let b: PixelBox = bytemuck::pod_read_unaligned(&meta[first + k * size_of::<PixelBox>()..][..size_of::<PixelBox>()]);
        if !b.fits(width as u16, height as u16) {
            return false;
        }
        *slot = (b.x0 as usize, b.x1 as usize, b.y0 as usize, b.y1 as usize);
    }
    let stated = &mut stated[..boxes];
    stated.sort_unstable();
    // Row by row, the boxes that cover it from left to right, overlaps merged: sorted and
    // disjoint as they are made.
    out.push(0..pixels);
    let (top, bottom) = stated.iter().fold((height, 0), |(t, b), s| (t.min(s.2), b.max(s.3)));
    for y in top..bottom {
        let row = pixels + y * width * 3;
        for &(x0, x1, y0, y1) in stated.iter() {
            if x0 == x1 || !(y0..y1).contains(&y) {
                continue;
            }
            let (a, b) = (row + x0 * 3, row + x1 * 3);
            match out.last_mut() {
                Some(last) if a <= last.end => last.end = last.end.max(b),
                _ => out.push(a..b),
            }
        }
    }
    true
}

/// Why a coded payload cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeltaError {
    /// The coded payload is empty.
    #[error("a delta-coded message with no bytes")]
    Empty,
    /// Its first byte is neither a key nor a delta.
    #[error("a delta-coded message of unknown kind {0}")]
    Kind(u8),
    /// A delta whose previous message is not there (the channel's first message in the file).
    #[error("a delta-coded message without the message it is coded against")]
    NoBase,
    /// A length that does not fit the message or its base.
    #[error("a delta-coded message whose lengths do not fit ({0})")]
    Bounds(&'static str),
}

fn read_u32(bytes: &[u8], at: &mut usize) -> Result<usize, DeltaError> {
    let b = bytes.get(*at..*at + 4).ok_or(DeltaError::Bounds("cut short"))?;
    *at += 4;
    Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
}

/// Decodes `coded` against `base` (the channel's previous payload, empty if none) into `base`.
pub fn decode(base: &mut Vec<u8>, coded: &[u8]) -> Result<(), DeltaError> {
    let (&kind, body) = coded.split_first().ok_or(DeltaError::Empty)?;
    match kind {
        KEY => {
            base.clear();
            base.extend_from_slice(body);
            Ok(())
        }
        DELTA => {
            if base.is_empty() {
                return Err(DeltaError::NoBase);
            }
            let mut at = 0;
            if read_u32(body, &mut at)? != base.len() {
                return Err(DeltaError::Bounds("the length differs from the base's"));
            }
            let mut pos = 0usize;
            while at < body.len() {
                let skip = read_u32(body, &mut at)?;
                let n = read_u32(body, &mut at)?;
                let start = pos.checked_add(skip).ok_or(DeltaError::Bounds("a run past the end"))?;
                let end = start.checked_add(n).filter(|&e| e <= base.len()).ok_or(DeltaError::Bounds("a run past the end"))?;
                let bytes = body.get(at..at + n).ok_or(DeltaError::Bounds("a run cut short"))?;
                base[start..end].copy_from_slice(bytes);
                at += n;
                pos = end;
            }
            Ok(())
        }
        other => Err(DeltaError::Kind(other)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(frames: &[Vec<u8>]) -> usize {
        let (mut enc_base, mut dec_base, mut total) = (Vec::new(), Vec::new(), 0);
        for f in frames {
            let mut coded = Vec::new();
            encode(&mut enc_base, f, &mut coded);
            total += coded.len();
            decode(&mut dec_base, &coded).unwrap();
            assert_eq!(&dec_base, f);
            assert_eq!(&enc_base, f);
        }
        total
    }

    #[test]
    fn a_frame_that_changed_in_one_place_is_stored_as_that_place() {
        let first = vec![7u8; 49_152];
        let mut second = first.clone();
        second[10_000..10_010].fill(200);
        let total = round_trip(&[first.clone(), second]);
        // The key, then one 64-byte block (two when the change straddles blocks) and its run.
        assert!(total < first.len() + 1 + 5 + 2 * 8 + 2 * BLOCK, "{total}");
    }

    #[test]
    fn a_length_change_is_a_key_and_the_tail_block_is_compared() {
        let a: Vec<u8> = (0..1000u32).map(|i| i as u8).collect();
        let mut b = a.clone();
        b[999] ^= 1;
        let c: Vec<u8> = (0..77u32).map(|i| (i * 3) as u8).collect();
        round_trip(&[a, b, c, Vec::new(), vec![1, 2, 3]]);
    }

    #[test]
    fn damaged_deltas_are_errors() {
        let mut base = Vec::new();
        assert_eq!(decode(&mut base, &[]), Err(DeltaError::Empty));
        assert_eq!(decode(&mut base, &[9]), Err(DeltaError::Kind(9)));
        assert_eq!(decode(&mut base, &[DELTA, 4, 0, 0, 0]), Err(DeltaError::NoBase));
        base = vec![0; 4];
        assert!(matches!(decode(&mut base, &[DELTA, 5, 0, 0, 0]), Err(DeltaError::Bounds(_))));
        // A run of 3 bytes at offset 2 of a 4-byte payload.
        assert!(matches!(decode(&mut base, &[DELTA, 4, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, 1, 2, 3]), Err(DeltaError::Bounds(_))));
        // A run that claims more bytes than follow.
        assert!(matches!(decode(&mut base, &[DELTA, 4, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 1]), Err(DeltaError::Bounds(_))));
    }

    /// A camera frame's payload bytes: `width` x `height`, captured at `capture_ns`, stating
    /// `changed` since `since_ns` (0: nothing stated), pixels from `paint`.
    fn frame(width: u16, height: u16, capture_ns: u64, since_ns: u64, changed: &[PixelBox], paint: impl Fn(usize, usize) -> u8) -> Vec<u8> {
        use rivals_contract::{Agent, CameraFrameMeta, CameraKind};
        let mut f: Box<CameraFrame> = bytemuck::zeroed_box();
        let image = f.set_meta(CameraFrameMeta { agent: Agent::Passer, camera: CameraKind::Omni, width, height, capture_ns }).unwrap();
        for (i, px) in image.iter_mut().enumerate() {
            *px = paint(i / 3 % width as usize, i / 3 / width as usize);
        }
        if since_ns != 0 {
            f.set_changed(since_ns, changed);
        }
        bytemuck::bytes_of(&*f)[..f.used_bytes()].to_vec()
    }

    /// Codes `payload` as the writer does ([`encode_frame`]).
    fn code(base: &mut Vec<u8>, payload: &[u8]) -> (bool, Vec<u8>) {
        let (mut ranges, mut coded) = (Vec::new(), Vec::new());
        let stated = encode_frame(base, payload, &mut ranges, &mut coded);
        (stated, coded)
    }

    #[test]
    fn a_frame_that_states_where_it_changed_is_read_only_there() {
        let field = |_, _| 50u8;
        let disc = |x0: usize, y0: usize| move |x: usize, y: usize| if (x0..x0 + 4).contains(&x) && (y0..y0 + 3).contains(&y) { 200 } else { 50 };
        let first = frame(32, 16, 100, 0, &[], field);
        let moved = [PixelBox { x0: 3, x1: 7, y0: 2, y1: 5 }, PixelBox { x0: 5, x1: 9, y0: 4, y1: 7 }];
        let second = frame(32, 16, 200, 100, &moved, disc(5, 4));
        let (mut enc, mut dec) = (Vec::new(), Vec::new());
        let (stated, coded) = code(&mut enc, &first);
        assert!(!stated);
        decode(&mut dec, &coded).unwrap();
        let mut ranges = Vec::new();
        assert!(frame_changes(&enc, &second, &mut ranges));
        // The metadata, then rows 2..7 of the two overlapping boxes, merged per row.
        let px = offset_of!(CameraFrame, pixels);
        let row = |y: usize, x0: usize, x1: usize| px + (y * 32 + x0) * 3..px + (y * 32 + x1) * 3;
        assert_eq!(ranges, vec![0..px, row(2, 3, 7), row(3, 3, 7), row(4, 3, 9), row(5, 5, 9), row(6, 5, 9)]);
        let (stated, coded) = code(&mut enc, &second);
        assert!(stated);
        decode(&mut dec, &coded).unwrap();
        assert_eq!(dec, second);
        assert_eq!(enc, second);
        // A frame about another capture, of another size, or with a box outside the image is
        // compared whole, and still decodes.
        let about_another = frame(32, 16, 300, 150, &moved, disc(9, 9));
        let (stated, coded) = code(&mut enc, &about_another);
        assert!(!stated);
        decode(&mut dec, &coded).unwrap();
        assert_eq!(dec, about_another);
        let mut outside = frame(32, 16, 400, 300, &moved, field);
        let boxes = offset_of!(CameraFrame, changed);
        outside[boxes + 2..boxes + 4].copy_from_slice(&33u16.to_ne_bytes());
        assert!(!frame_changes(&enc, &outside, &mut ranges) && ranges.is_empty());
        let other_size = frame(16, 32, 400, 300, &moved, field);
        assert!(!frame_changes(&enc, &other_size, &mut ranges));
    }

    #[test]
    fn ranges_out_of_order_are_compared_whole() {
        let (a, mut b) = (vec![1u8; 300], vec![1u8; 300]);
        b[10] = 2;
        b[250] = 3;
        let (mut base, mut coded, mut dec) = (a.clone(), Vec::new(), a);
        encode_within(&mut base, &b, &[200..260, 0..20], &mut coded);
        decode(&mut dec, &coded).unwrap();
        assert_eq!(dec, b);
    }

    proptest! {
        /// Frames that change only inside the boxes they state decode to themselves when coded
        /// from those boxes.
        #[test]
        fn frames_coded_from_their_stated_changes_decode_to_themselves(steps in proptest::collection::vec(proptest::collection::vec((0u16..40, 0u16..12, 0u16..24, 0u16..12, any::<u8>()), 0..5), 1..6)) {
            let (w, h) = (40u16, 24u16);
            let mut pixels = vec![9u8; w as usize * h as usize];
            let (mut enc, mut dec) = (Vec::new(), Vec::new());
            let mut since = 0;
            for (t, boxes) in steps.iter().enumerate() {
                let stated: Vec<PixelBox> = boxes.iter().map(|&(x0, dx, y0, dy, _)| PixelBox { x0, x1: (x0 + dx).min(w), y0, y1: (y0 + dy).min(h) }).collect();
                for (b, &(.., v)) in stated.iter().zip(boxes) {
                    for y in b.y0..b.y1 {
                        for x in b.x0..b.x1 {
                            pixels[(y * w + x) as usize] = v;
                        }
                    }
                }
                let capture = 1000 + t as u64;
                let payload = frame(w, h, capture, since, &stated, |x, y| pixels[y * w as usize + x]);
                let (coded_from_changes, coded) = code(&mut enc, &payload);
                prop_assert_eq!(coded_from_changes, t > 0);
                decode(&mut dec, &coded).unwrap();
                prop_assert_eq!(&dec, &payload);
                since = capture;
            }
        }

        #[test]
        fn any_sequence_of_frames_decodes_to_itself(frames in proptest::collection::vec((0usize..300, proptest::collection::vec((0usize..300, any::<u8>()), 0..8)), 1..6)) {
            // Frames of a few lengths with a few bytes set, so deltas and keys both occur.
            let frames: Vec<Vec<u8>> = frames.into_iter().map(|(len, sets)| {
                let mut f = vec![0u8; len];
                for (at, v) in sets { if at < len { f[at] = v; } }
                f
            }).collect();
            round_trip(&frames);
        }

        #[test]
        fn any_bytes_decode_or_fail_without_panic(base in proptest::collection::vec(any::<u8>(), 0..64), coded in proptest::collection::vec(any::<u8>(), 0..64)) {
            let mut b = base;
            let _ = decode(&mut b, &coded);
        }
    }
}
