//! Delta coding of camera frames: a frame of a mostly static field differs from the channel's
//! previous frame in a few small regions, so the recorder stores only those (the message's
//! header stays as it is, so its frame and sequence number read without decoding).
//!
//! A coded payload is either a key (`KEY`, then the payload's bytes) or a delta (`DELTA`, the
//! payload's length as `u32` LE, then runs of `u32` LE bytes to keep from the previous payload,
//! `u32` LE bytes that follow, those bytes; whatever follows the last run is kept). A channel's
//! first message in a file is a key, and so is one whose length changed. Decoding checks every
//! length against its bounds: damaged bytes are an error, never a panic.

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
    if base.len() != payload.len() || base.is_empty() || u32::try_from(payload.len()).is_err() {
        out.push(KEY);
        out.extend_from_slice(payload);
        base.clear();
        base.extend_from_slice(payload);
        return;
    }
    out.push(DELTA);
    put_u32(out, payload.len());
    let len = payload.len();
    let differs = |at: usize, base: &[u8]| {
        let end = (at + BLOCK).min(len);
        payload[at..end] != base[at..end]
    };
    let (mut kept_to, mut at) = (0, 0);
    while at < len {
        // A span alike: skip it whole (a static field is most of every frame).
        let span_end = (at + SPAN).min(len);
        if at % SPAN == 0 && payload[at..span_end] == base[at..span_end] {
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
        put_u32(out, start - kept_to);
        put_u32(out, end - start);
        out.extend_from_slice(&payload[start..end]);
        base[start..end].copy_from_slice(&payload[start..end]);
        kept_to = end;
    }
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

    proptest! {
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
