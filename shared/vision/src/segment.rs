//! Colour segmentation: one coverage-weighted centroid per colour class.
//!
//! A pixel is modelled as a blend of the field colour G and one class colour C:
//! `p = G + alpha (C - G)`. For each non-field pixel the class with the smallest residual is
//! chosen and `alpha` (the pixel's coverage) weights its contribution to that class's centroid,
//! which makes centroids sub-pixel accurate on anti-aliased discs.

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
            let i = b * BLOCK + j;
            let colour = [px[0], px[1], px[2]];
            let best = match last {
                Some((c, best)) if shortcuts.reuse_class && c == colour => best,
                _ => {
                    let best = classify(colour, g, &classes);
                    last = Some((colour, best));
                    best
                }
            };
            if let Some((k, alpha, residual)) = best {
                if residual < 40.0 * 40.0 {
                    let (x, y) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
                    acc[k][0] += alpha * x;
                    acc[k][1] += alpha * y;
                    acc[k][2] += alpha;
                }
            }
        }
    };
    // Most of an image is plain field: a block of it is skipped after comparing its bytes, as
    // 8-byte words, with the field's (a slice or array comparison calls `memcmp` for each
    // block: a third of the segmentation's time).
    let field_block: [u8; BLOCK * 3] = core::array::from_fn(|i| FIELD[i % 3]);
    let field_words: [u64; BLOCK_WORDS] = core::array::from_fn(|k| word(&field_block[8 * k..]));
    let mut blocks = image.chunks_exact(BLOCK * 3);
    let mut b = 0;
    for block in blocks.by_ref() {
        let differs = block.chunks_exact(8).zip(&field_words).fold(0, |d, (w, f)| d | (word(w) ^ f));
        if differs != 0 || !shortcuts.skip_field {
            scan(b, block);
        }
        b += 1;
    }
    scan(b, blocks.remainder());
    acc.map(|[sx, sy, m]| (m >= MIN_MASS).then(|| Blob { u: sx / m, v: sy / m, mass: m }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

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
