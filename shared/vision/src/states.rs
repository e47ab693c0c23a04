//! Quantisation of features into the paper's state spaces.
//!
//! * primitive (passer, Sec. IV): ball centroid on the front image 11 x 11, angle
//!   ball-interceptor 8, angles ball-left receiver 8 and ball-right receiver 8: 61952 states;
//! * passer with macro actions (Sec. V): ball y on the front image 11, angle ball-interceptor 7,
//!   angles ball-receivers 7 x 7: 3773 states;
//! * interceptor with macro actions (Sec. V): passer y on the front image 11, angle ball-passer
//!   5, angles ball-receivers 7 x 7: 2695 states.
//!
//! Image coordinates in [-1, 1] are cut into equal bins; angles in (-pi, pi] into equal sectors
//! starting at -pi. Objects that are not visible get documented bins, never garbage:
//! * ball off the front image: x bin = the edge on the side where the omni camera sees it
//!   (0 left, 10 right), y bin = 10 (bottom row) if it is within [`NEAR_BALL`] m, else 0;
//!   with no omni sighting either, x = 5 and y = 0;
//! * interceptor not seeing the passer on its front image: y bin 0;
//! * an object missing on the omni image: its angle from the ball counts as 0.

use crate::features::Features;

/// Distance under which an off-image ball is taken to be near the robot's feet.
pub const NEAR_BALL: f64 = 0.4;

/// A mixed-radix state space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateSpace {
    /// Name.
    pub name: &'static str,
    /// Bins of each feature, most significant first.
    pub dims: &'static [u32],
}

/// The passer's primitive space.
pub const PRIMITIVE: StateSpace = StateSpace { name: "primitive", dims: &[11, 11, 8, 8, 8] };
/// The passer's macro-action space.
pub const PASSER_MACRO: StateSpace = StateSpace { name: "passer-macro", dims: &[11, 7, 7, 7] };
/// The interceptor's macro-action space.
pub const INTERCEPTOR_MACRO: StateSpace = StateSpace { name: "interceptor-macro", dims: &[11, 5, 7, 7] };

impl StateSpace {
    /// Number of states.
    pub fn size(&self) -> u32 {
        self.dims.iter().product()
    }

    /// Index of a bin tuple (each bin < its dim).
    pub fn encode(&self, bins: &[u32]) -> u32 {
        assert_eq!(bins.len(), self.dims.len());
        bins.iter().zip(self.dims).fold(0, |acc, (b, d)| {
            assert!(b < d, "bin {b} out of range {d}");
            acc * d + b
        })
    }

    /// Bin tuple of an index.
    pub fn decode(&self, mut index: u32) -> Vec<u32> {
        let mut bins = vec![0; self.dims.len()];
        for (b, d) in bins.iter_mut().zip(self.dims).rev() {
            *b = index % d;
            index /= d;
        }
        bins
    }
}

/// Bin of `x` in [-1, 1] cut into `n` equal bins (values outside are clamped).
pub fn image_bin(x: f64, n: u32) -> u32 {
    (((x + 1.0) / 2.0 * n as f64).floor().max(0.0) as u32).min(n - 1)
}

/// Sector of an angle in (-pi, pi] cut into `n` equal sectors starting at -pi.
pub fn angle_bin(a: f64, n: u32) -> u32 {
    let t = (a + std::f64::consts::PI) / std::f64::consts::TAU;
    ((t * n as f64).floor().max(0.0) as u32).min(n - 1)
}

fn ball_image_bins(f: &Features, n: u32) -> (u32, u32) {
    match (f.ball_front, f.ball_omni) {
        (Some((x, y)), _) => (image_bin(x, n), image_bin(y, n)),
        (None, Some((bearing, dist))) => {
            let x = if bearing > 0.0 { 0 } else { n - 1 };
            let y = if dist < NEAR_BALL { n - 1 } else { 0 };
            (x, y)
        }
        (None, None) => (n / 2, 0),
    }
}

/// The passer's primitive state (61952).
pub fn passer_primitive(f: &Features) -> u32 {
    let (bx, by) = ball_image_bins(f, 11);
    PRIMITIVE.encode(&[bx, by, angle_bin(f.angle_from_ball(f.opponent_omni), 8), angle_bin(f.angle_from_ball(f.receiver_left_omni), 8), angle_bin(f.angle_from_ball(f.receiver_right_omni), 8)])
}

/// The passer's macro-action state (3773).
pub fn passer_macro(f: &Features) -> u32 {
    let (_, by) = ball_image_bins(f, 11);
    PASSER_MACRO.encode(&[by, angle_bin(f.angle_from_ball(f.opponent_omni), 7), angle_bin(f.angle_from_ball(f.receiver_left_omni), 7), angle_bin(f.angle_from_ball(f.receiver_right_omni), 7)])
}

/// The interceptor's macro-action state (2695); the opponent is the passer.
pub fn interceptor_macro(f: &Features) -> u32 {
    let py = f.opponent_front.map_or(0, |(_, y)| image_bin(y, 11));
    INTERCEPTOR_MACRO.encode(&[py, angle_bin(f.angle_from_ball(f.opponent_omni), 5), angle_bin(f.angle_from_ball(f.receiver_left_omni), 7), angle_bin(f.angle_from_ball(f.receiver_right_omni), 7)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_three_spaces_have_the_papers_sizes() {
        assert_eq!(PRIMITIVE.size(), 61952);
        assert_eq!(PASSER_MACRO.size(), 3773);
        assert_eq!(INTERCEPTOR_MACRO.size(), 2695);
    }

    #[test]
    fn indices_round_trip() {
        for space in [PRIMITIVE, PASSER_MACRO, INTERCEPTOR_MACRO] {
            for i in (0..space.size()).step_by(7).chain([space.size() - 1]) {
                assert_eq!(space.encode(&space.decode(i)), i, "{}", space.name);
            }
        }
    }

    #[test]
    fn bin_edges() {
        assert_eq!(image_bin(-1.0, 11), 0);
        assert_eq!(image_bin(1.0, 11), 10);
        assert_eq!(image_bin(-1.0 + 2.0 / 11.0 - 1e-9, 11), 0);
        assert_eq!(image_bin(-1.0 + 2.0 / 11.0 + 1e-9, 11), 1);
        assert_eq!(image_bin(7.0, 11), 10, "clamped");
        assert_eq!(angle_bin(-PI + 1e-9, 8), 0);
        assert_eq!(angle_bin(PI, 8), 7);
        assert_eq!(angle_bin(-1e-9, 8), 3);
        assert_eq!(angle_bin(1e-9, 8), 4);
        assert_eq!(angle_bin(0.0, 7), 3, "odd counts put 0 mid-sector");
        assert_eq!(angle_bin(0.0, 5), 2);
    }

    #[test]
    fn invisible_objects_get_documented_bins() {
        let f = Features { ball_omni: Some((1.0, 0.2)), ..Features::default() };
        assert_eq!(PRIMITIVE.decode(passer_primitive(&f))[..2], [0, 10], "off-image left, near");
        let f = Features { ball_omni: Some((-1.0, 2.0)), ..Features::default() };
        assert_eq!(PRIMITIVE.decode(passer_primitive(&f))[..2], [10, 0], "off-image right, far");
        let f = Features::default();
        assert_eq!(PRIMITIVE.decode(passer_primitive(&f)), vec![5, 0, 4, 4, 4]);
        assert_eq!(INTERCEPTOR_MACRO.decode(interceptor_macro(&f)), vec![0, 2, 3, 3]);
    }
}
