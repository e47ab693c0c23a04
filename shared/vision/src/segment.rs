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

/// Finds the centroid of every class in an RGB8 image.
pub fn segment(image: &[u8], width: usize) -> [Option<Blob>; 5] {
    let g = FIELD.map(|c| c as f64);
    let classes: Vec<([f64; 3], f64)> = Class::ALL
        .iter()
        .map(|c| {
            let d = [0, 1, 2].map(|k| c.colour()[k] as f64 - g[k]);
            (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        })
        .collect();
    let mut acc = [[0.0f64; 3]; 5];
    // Most of an image is plain field: a block of it is skipped with one comparison.
    let field_block: [u8; BLOCK * 3] = core::array::from_fn(|i| FIELD[i % 3]);
    for (b, block) in image.chunks(BLOCK * 3).enumerate() {
        if block == field_block.as_slice() {
            continue;
        }
        for (j, px) in block.chunks_exact(3).enumerate() {
            if px[0] == FIELD[0] && px[1] == FIELD[1] && px[2] == FIELD[2] {
                continue;
            }
            let i = b * BLOCK + j;
            let p = [px[0] as f64 - g[0], px[1] as f64 - g[1], px[2] as f64 - g[2]];
            let mut best: Option<(usize, f64, f64)> = None;
            for (k, (d, n2)) in classes.iter().enumerate() {
                let alpha = ((p[0] * d[0] + p[1] * d[1] + p[2] * d[2]) / n2).clamp(0.0, 1.0);
                let r = [0, 1, 2].map(|j| p[j] - alpha * d[j]);
                let residual = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                if alpha > 0.03 && best.is_none_or(|(_, _, br)| residual < br) {
                    best = Some((k, alpha, residual));
                }
            }
            if let Some((k, alpha, residual)) = best {
                if residual < 40.0 * 40.0 {
                    let (x, y) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
                    acc[k][0] += alpha * x;
                    acc[k][1] += alpha * y;
                    acc[k][2] += alpha;
                }
            }
        }
    }
    acc.map(|[sx, sy, m]| (m >= MIN_MASS).then(|| Blob { u: sx / m, v: sy / m, mass: m }))
}
