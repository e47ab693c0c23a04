//! Colour segmentation: one coverage-weighted centroid per colour class.
//!
//! A pixel is modelled as a blend of the field colour G and one class colour C:
//! `p = G + alpha (C - G)`. For each non-field pixel the class with the smallest residual is
//! chosen and `alpha` (the pixel's coverage) weights its contribution to that class's centroid,
//! which makes centroids sub-pixel accurate on anti-aliased discs.

use rivals_contract::PixelBox;

use crate::camera::{Class, FIELD};

/// A detected blob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Centroid column (px, continuous).
    pub u: f64,
    /// Centroid row (px, continuous).
    pub v: f64,
    /// Summed coverage (about the blob's area in px).
    pub mass: f64,
}

/// Pixels compared at once when skipping plain field.
const BLOCK: usize = 16;

/// Blobs with less coverage than this are noise.
pub const MIN_MASS: f64 = 0.6;

/// A block's bytes in 8-byte words (a block of RGB pixels is a whole number of words).
const BLOCK_WORDS: usize = BLOCK * 3 / 8;
const _: () = assert!((BLOCK * 3).is_multiple_of(8));

/// Eight bytes as one word (fewer are zero-padded).
fn word(bytes: &[u8]) -> u64 {
    let mut w = [0u8; 8];
    let n = bytes.len().min(8);
    w[..n].copy_from_slice(&bytes[..n]);
    u64::from_ne_bytes(w)
}

/// A pixel's class (index into [`Class::ALL`]), its coverage and the residual of the blend.
type Classified = Option<(usize, f64, f64)>;

/// The class a non-field pixel of `colour` blends with the field (`g`), its coverage and the
/// residual of that blend; `None` if no class covers it by more than 3 %.
fn classify(colour: [u8; 3], g: [f64; 3], classes: &[([f64; 3], f64)]) -> Classified {
    let p = [colour[0] as f64 - g[0], colour[1] as f64 - g[1], colour[2] as f64 - g[2]];
    let mut best: Classified = None;
    for (k, (d, n2)) in classes.iter().enumerate() {
        let alpha = ((p[0] * d[0] + p[1] * d[1] + p[2] * d[2]) / n2).clamp(0.0, 1.0);
        let r = [0, 1, 2].map(|j| p[j] - alpha * d[j]);
        let residual = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        if alpha > 0.03 && best.is_none_or(|(_, _, br)| residual < br) {
            best = Some((k, alpha, residual));
        }
    }
    best
}

/// The classes of colours classified before: a direct-mapped table ([`classify`] depends on
/// the colour alone, so a hit is exactly what classifying again gives). A disc's anti-aliased
/// edge is a few hundred blends of its colour with the field's, the same from frame to frame.
#[derive(Debug, Clone)]
struct ClassCache(Vec<(u32, Classified)>);

impl ClassCache {
    /// Entries: a power of two, indexed by 10 bits.
    const SIZE: usize = 1 << 10;

    fn get(&mut self, colour: [u8; 3], classify: impl FnOnce() -> Classified) -> Classified {
        let key = u32::from_le_bytes([colour[0], colour[1], colour[2], 0]);
        // The product's top 10 bits: an index below SIZE.
        let slot = (key.wrapping_mul(0x9E37_79B1) >> 22) as usize;
        match self.0[slot] {
            (k, best) if k == key => best,
            _ => {
                let best = classify();
                self.0[slot] = (key, best);
                best
            }
        }
    }
}

impl Default for ClassCache {
    /// Empty: no key has a fourth byte.
    fn default() -> ClassCache {
        ClassCache(vec![(u32::MAX, None); Self::SIZE])
    }
}

/// Finds the centroid of every class in an RGB8 image.
pub fn segment(image: &[u8], width: usize) -> [Option<Blob>; 5] {
    segment_with(image, width, Shortcuts { skip_field: true, reuse_class: true })
}

/// The ways [`segment`] saves work; each leaves its result unchanged.
#[derive(Debug, Clone, Copy)]
struct Shortcuts {
    /// Skip blocks of plain field after one comparison (else look at every pixel).
    skip_field: bool,
    /// Reuse the last pixel's class for a pixel of the same colour (else classify each).
    reuse_class: bool,
}

/// [`segment`] with or without its shortcuts.
fn segment_with(image: &[u8], width: usize, shortcuts: Shortcuts) -> [Option<Blob>; 5] {
    segment_blocks(image, width, shortcuts, None, &mut Vec::new(), None)
}

/// Whole blocks of an image of `len` bytes (a last partial block is scanned apart).
fn whole_blocks(len: usize) -> usize {
    len / (BLOCK * 3)
}

/// Segments the blocks `only` marks (a bitmap over block indices; all if `None`) in order, and
/// marks in `occupied` (cleared first) every block that is not plain field. Every block it
/// leaves out must be plain field: then the sums are the same, term by term and in the same
/// order, as those of the whole image.
fn segment_blocks(image: &[u8], width: usize, shortcuts: Shortcuts, only: Option<&[u64]>, occupied: &mut Vec<u64>, mut cache: Option<&mut ClassCache>) -> [Option<Blob>; 5] {
    let g = FIELD.map(|c| c as f64);
    let classes: Vec<([f64; 3], f64)> = Class::ALL
        .iter()
        .map(|c| {
            let d = [0, 1, 2].map(|k| c.colour()[k] as f64 - g[k]);
            (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        })
        .collect();
    let mut acc = [[0.0f64; 3]; 5];
    // The class of a pixel depends on its colour alone, and a disc's inside is one colour: the
    // last colour's class is reused for the next pixel of that colour.
    let mut last: Option<([u8; 3], Classified)> = None;
    let mut scan = |b: usize, block: &[u8]| {
        for (j, px) in block.chunks_exact(3).enumerate() {
            if px[0] == FIELD[0] && px[1] == FIELD[1] && px[2] == FIELD[2] {
                continue;
            }
            let colour = [px[0], px[1], px[2]];
            let best = match last {
                Some((c, best)) if shortcuts.reuse_class && c == colour => best,
                _ => {
                    let best = match cache.as_deref_mut() {
                        Some(c) => c.get(colour, || classify(colour, g, &classes)),
                        None => classify(colour, g, &classes),
                    };
                    last = Some((colour, best));
                    best
                }
            };
            if let Some((k, alpha, residual)) = best
                && residual < 40.0 * 40.0
            {
                let i = b * BLOCK + j;
                let (x, y) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
                acc[k][0] += alpha * x;
                acc[k][1] += alpha * y;
                acc[k][2] += alpha;
            }
        }
    };
    // Most of an image is plain field: a block of it is skipped after comparing its bytes, as
    // 8-byte words, with the field's (a slice or array comparison calls `memcmp` for each
    // block: a third of the segmentation's time).
    let field_block: [u8; BLOCK * 3] = core::array::from_fn(|i| FIELD[i % 3]);
    let field_words: [u64; BLOCK_WORDS] = core::array::from_fn(|k| word(&field_block[8 * k..]));
    let blocks = whole_blocks(image.len());
    occupied.clear();
    occupied.resize(blocks.div_ceil(64), 0);
    let mut visit = |b: usize| {
        let block = &image[b * BLOCK * 3..(b + 1) * BLOCK * 3];
        let differs = block.chunks_exact(8).zip(&field_words).fold(0, |d, (w, f)| d | (word(w) ^ f));
        if differs != 0 {
            occupied[b / 64] |= 1 << (b % 64);
        }
        if differs != 0 || !shortcuts.skip_field {
            scan(b, block);
        }
    };
    match only {
        None => (0..blocks).for_each(&mut visit),
        Some(bits) => {
            for (w, &word) in bits.iter().enumerate() {
                let mut left = word;
                while left != 0 {
                    let b = w * 64 + left.trailing_zeros() as usize;
                    left &= left - 1;
                    if b < blocks {
                        visit(b);
                    }
                }
            }
        }
    }
    scan(blocks, &image[blocks * BLOCK * 3..]);
    acc.map(|[sx, sy, m]| (m >= MIN_MASS).then(|| Blob { u: sx / m, v: sy / m, mass: m }))
}

/// Segments one camera's images frame after frame. A frame that states where it changed since
/// the frame this segmenter saw last (its capture time, the same size) is scanned only there
/// and where that frame was not plain field: outside both, it is plain field. Anything else
/// (the first frame, a real camera's, one after a dropped frame) is scanned whole. Either way
/// the result is [`segment`]'s on the whole image, bit for bit.
#[derive(Debug, Default, Clone)]
pub struct Segmenter {
    /// The frame seen last: capture time, width, image bytes.
    last: Option<(u64, usize, usize)>,
    /// Its blocks that were not plain field (a bitmap over block indices).
    occupied: Vec<u64>,
    /// The blocks to scan (reused).
    scan: Vec<u64>,
    /// The classes of the colours seen so far.
    classes: ClassCache,
    /// Frames scanned whole and only where they changed.
    counts: (u64, u64),
}

impl Segmenter {
    /// The blobs of `image` (`width` pixels a row), captured at `capture_ns`; `changes` is where
    /// it may differ from the frame captured at its time (a [`rivals_contract::CameraFrame`]'s
    /// [`changes`](rivals_contract::CameraFrame::changes)), if its publisher said.
    pub fn segment(&mut self, image: &[u8], width: usize, capture_ns: u64, changes: Option<(u64, &[PixelBox])>) -> [Option<Blob>; 5] {
        let shortcuts = Shortcuts { skip_field: true, reuse_class: true };
        let height = (image.len() / 3).checked_div(width).unwrap_or(0);
        let last = self.last;
        let blobs = match changes {
            Some((since, boxes)) if last == Some((since, width, image.len())) && boxes.iter().all(|b| fits(b, width, height)) => {
                self.scan.clone_from(&self.occupied);
                for b in boxes {
                    mark_box(&mut self.scan, b, width);
                }
                self.counts.1 += 1;
                segment_blocks(image, width, shortcuts, Some(&self.scan), &mut self.occupied, Some(&mut self.classes))
            }
            _ => {
                self.counts.0 += 1;
                segment_blocks(image, width, shortcuts, None, &mut self.occupied, Some(&mut self.classes))
            }
        };
        self.last = Some((capture_ns, width, image.len()));
        blobs
    }

    /// Frames segmented so far: (scanned whole, scanned only where they changed).
    pub fn counts(&self) -> (u64, u64) {
        self.counts
    }
}

/// True if `b` lies inside a `width` x `height` image (the contract's rule).
fn fits(b: &PixelBox, width: usize, height: usize) -> bool {
    matches!((u16::try_from(width), u16::try_from(height)), (Ok(w), Ok(h)) if b.fits(w, h))
}

/// Marks in `bits` every block that holds a pixel of box `b` (beyond the bitmap: the last
/// partial block, which is always scanned).
fn mark_box(bits: &mut [u64], b: &PixelBox, width: usize) {
    if b.x0 >= b.x1 || bits.is_empty() {
        return;
    }
    for y in usize::from(b.y0)..usize::from(b.y1) {
        let (first, last) = ((y * width + usize::from(b.x0)) / BLOCK, (y * width + usize::from(b.x1) - 1) / BLOCK);
        for block in first..=last.min(bits.len() * 64 - 1) {
            bits[block / 64] |= 1 << (block % 64);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Random patches on plain field, at widths that are and are not multiples of a block.
    fn patch(image: &mut [u8], width: usize, height: usize, rng: &mut rand_chacha::ChaCha8Rng, inside: (usize, usize, usize, usize)) {
        let (x0, x1, y0, y1) = inside;
        let colour = match rng.random_range(0..3) {
            0 => FIELD,
            1 => Class::ALL[rng.random_range(0..Class::ALL.len())].colour(),
            _ => [rng.random(), rng.random(), rng.random()],
        };
        let a: f64 = rng.random_range(0.0..=1.0);
        for y in y0..y1.min(height) {
            for x in x0..x1.min(width) {
                if rng.random_bool(0.8) {
                    let i = (y * width + x) * 3;
                    for k in 0..3 {
                        image[i + k] = (FIELD[k] as f64 + a * (colour[k] as f64 - FIELD[k] as f64)).round() as u8;
                    }
                }
            }
        }
    }

    /// Frame after frame, each changed only inside the boxes it states (against the frame
    /// before, by capture time): the segmenter finds what segmenting each whole image finds, bit
    /// for bit, and scans whole only the frames whose statement it cannot use.
    #[test]
    fn a_segmenter_finds_what_the_whole_image_holds_scanning_only_where_frames_changed() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..60 {
            let (width, height) = (rng.random_range(1..90usize), rng.random_range(1..60usize));
            let mut image: Vec<u8> = (0..width * height).flat_map(|_| FIELD).collect();
            for _ in 0..rng.random_range(0..4) {
                let (x, y) = (rng.random_range(0..width), rng.random_range(0..height));
                patch(&mut image, width, height, &mut rng, (x, x + 6, y, y + 6));
            }
            let mut seg = Segmenter::default();
            let (mut capture, mut unusable) = (1000u64, 1u64);
            assert_eq!(format!("{:?}", seg.segment(&image, width, capture, None)), format!("{:?}", segment(&image, width)));
            for frame in 0..40 {
                let mut boxes = Vec::new();
                for _ in 0..rng.random_range(0..5) {
                    let (x0, y0) = (rng.random_range(0..width), rng.random_range(0..height));
                    let (x1, y1) = (rng.random_range(x0..=width), rng.random_range(y0..=height));
                    patch(&mut image, width, height, &mut rng, (x0, x1, y0, y1));
                    boxes.push(PixelBox { x0: x0 as u16, x1: x1 as u16, y0: y0 as u16, y1: y1 as u16 });
                }
                // Now and then a statement that names another frame, or a box past the image.
                let since = if rng.random_bool(0.1) { capture + 1 } else { capture };
                if rng.random_bool(0.05) {
                    boxes.push(PixelBox { x0: 0, x1: width as u16 + 1, y0: 0, y1: 1 });
                }
                unusable += u64::from(since != capture || boxes.iter().any(|b| usize::from(b.x1) > width));
                capture += 33;
                let got = seg.segment(&image, width, capture, Some((since, &boxes)));
                assert_eq!(format!("{got:?}"), format!("{:?}", segment(&image, width)), "case {case} ({width}x{height}), frame {frame}");
            }
            assert_eq!(seg.counts(), (unusable, 41 - unusable), "case {case}");
        }
    }

    /// A frame stated against a frame of another size is scanned whole.
    #[test]
    fn a_statement_about_a_frame_of_another_size_is_not_used() {
        let mut seg = Segmenter::default();
        let small: Vec<u8> = (0..16 * 4).flat_map(|_| FIELD).collect();
        let mut large: Vec<u8> = (0..32 * 4).flat_map(|_| FIELD).collect();
        large[3 * 40..3 * 41].copy_from_slice(&Class::Ball.colour());
        seg.segment(&small, 16, 1, None);
        let got = seg.segment(&large, 32, 2, Some((1, &[])));
        assert_eq!(got, segment(&large, 32));
        assert!(got[Class::Ball as usize].is_some());
        assert_eq!(seg.counts(), (2, 0));
    }

    /// The shortcuts (skipping plain-field blocks, reusing a colour's class) find what
    /// classifying every pixel finds: images of plain field with patches of random pixels and of
    /// class colours (blended or not), at widths that are and are not multiples of a block, with
    /// and without a partial last block.
    #[test]
    fn the_shortcuts_find_what_classifying_every_pixel_finds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..400 {
            let (width, height) = (rng.random_range(1..70usize), rng.random_range(1..40usize));
            let mut image: Vec<u8> = (0..width * height).flat_map(|_| FIELD).collect();
            for _ in 0..rng.random_range(0..6) {
                let colour = if rng.random_bool(0.5) { Class::ALL[rng.random_range(0..Class::ALL.len())].colour() } else { [rng.random(), rng.random(), rng.random()] };
                let (x0, y0) = (rng.random_range(0..width), rng.random_range(0..height));
                let a: f64 = rng.random_range(0.0..=1.0);
                for y in y0..(y0 + rng.random_range(1..8)).min(height) {
                    for x in x0..(x0 + rng.random_range(1..8)).min(width) {
                        let i = (y * width + x) * 3;
                        for k in 0..3 {
                            image[i + k] = (FIELD[k] as f64 + a * (colour[k] as f64 - FIELD[k] as f64)).round() as u8;
                        }
                    }
                }
            }
            let plain = segment_with(&image, width, Shortcuts { skip_field: false, reuse_class: false });
            for (skip_field, reuse_class) in [(true, true), (true, false), (false, true)] {
                assert_eq!(segment_with(&image, width, Shortcuts { skip_field, reuse_class }), plain, "case {case}: {width}x{height}, skip {skip_field}, reuse {reuse_class}");
            }
        }
    }
}
