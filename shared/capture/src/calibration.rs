//! The calibration of a real omni-directional camera (a camera looking up into a convex
//! mirror): where the mirror's centre is on the image, the ring between the inner radius (the
//! robot's own reflection) and the outer radius (the mirror's rim) that shows the field, and the
//! measured mapping from image radius to ground distance. Loaded from a TOML file:
//!
//! ```toml
//! center = [160.0, 120.0]      # px, (column, row)
//! inner_radius = 12.0          # px
//! outer_radius = 115.0         # px
//! forward_deg = 0.0            # image direction of "straight ahead": 0 = up, + = counter-clockwise
//! mirrored = false             # true if the image is mirror-reversed
//! radius_to_distance = [[12.0, 0.05], [40.0, 0.35], [70.0, 0.9], [95.0, 1.8], [115.0, 3.5]]
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::CaptureError;

/// An omni camera's calibration (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OmniCalibration {
    /// Mirror centre on the image, px (column, row).
    pub center: [f64; 2],
    /// Radius inside which the image shows the robot itself, px.
    pub inner_radius: f64,
    /// Radius of the mirror's rim, px.
    pub outer_radius: f64,
    /// Image direction in which objects straight ahead appear, degrees; 0 = up (towards row
    /// 0), positive = counter-clockwise on the screen.
    #[serde(default)]
    pub forward_deg: f64,
    /// True if the image is mirror-reversed (left and right swapped).
    #[serde(default)]
    pub mirrored: bool,
    /// Measured `[radius px, ground distance m]` pairs, both strictly increasing; linear in
    /// between, undefined outside.
    pub radius_to_distance: Vec<[f64; 2]>,
}

impl OmniCalibration {
    /// Reads and checks a calibration file; errors name the file and the field.
    pub fn load(path: &Path) -> Result<OmniCalibration, CaptureError> {
        let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
        let calibration: OmniCalibration = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1);
            CaptureError::config(
                path,
                match line {
                    Some(l) => format!("line {l}: {}", e.message()),
                    None => e.message().to_string(),
                },
            )
        })?;
        calibration.validate().map_err(|m| CaptureError::config(path, m.0))?;
        Ok(calibration)
    }

    /// Writes the calibration as TOML.
    pub fn save(&self, path: &Path) -> Result<(), CaptureError> {
        let text = toml::to_string(self).map_err(|e| CaptureError::config(path, e.to_string()))?;
        std::fs::write(path, text).map_err(|e| CaptureError::io(path, e))
    }

    /// Checks the values; the message names the field.
    pub fn validate(&self) -> Result<(), crate::Invalid> {
        self.check().map_err(crate::Invalid)
    }

    fn check(&self) -> Result<(), String> {
        let finite = |v: f64| v.is_finite();
        if !self.center.iter().copied().all(finite) {
            return Err(format!("center {:?}: must be finite", self.center));
        }
        if !(finite(self.inner_radius) && self.inner_radius >= 0.0) {
            return Err(format!("inner_radius {}: must be 0 or more", self.inner_radius));
        }
        if !(finite(self.outer_radius) && self.outer_radius > self.inner_radius) {
            return Err(format!("outer_radius {}: must be more than inner_radius {}", self.outer_radius, self.inner_radius));
        }
        if !finite(self.forward_deg) {
            return Err(format!("forward_deg {}: must be finite", self.forward_deg));
        }
        if self.radius_to_distance.len() < 2 {
            return Err("radius_to_distance: needs at least two [radius, distance] points".into());
        }
        for (i, w) in self.radius_to_distance.windows(2).enumerate() {
            let ([r0, d0], [r1, d1]) = (w[0], w[1]);
            if !(r0.is_finite() && d0.is_finite() && r1.is_finite() && d1.is_finite()) {
                return Err(format!("radius_to_distance[{}]: values must be finite", i + 1));
            }
            if !(r1 > r0 && d1 > d0) {
                return Err(format!("radius_to_distance[{}] = [{r1}, {d1}]: radius and distance must both increase (previous [{r0}, {d0}])", i + 1));
            }
        }
        if self.radius_to_distance[0][1] < 0.0 {
            return Err("radius_to_distance[0]: distance must be 0 or more".into());
        }
        Ok(())
    }

    /// Ground distance (m) seen at image radius `r` (px); `None` outside the visible ring or the table.
    pub fn distance_at(&self, r: f64) -> Option<f64> {
        if r < self.inner_radius || r > self.outer_radius {
            return None;
        }
        interpolate(&self.radius_to_distance, r, 0, 1)
    }

    /// Image radius (px) at which ground distance `d` (m) appears; `None` outside the table or the ring.
    pub fn radius_at(&self, d: f64) -> Option<f64> {
        interpolate(&self.radius_to_distance, d, 1, 0).filter(|r| (self.inner_radius..=self.outer_radius).contains(r))
    }

    /// The image point (column, row, px) at ground distance `d` and bearing `bearing` (rad,
    /// counter-clockwise from straight ahead), if the mirror shows it.
    pub fn image_point(&self, d: f64, bearing: f64) -> Option<(f64, f64)> {
        let r = self.radius_at(d)?;
        let phi = self.forward_deg.to_radians() + if self.mirrored { -bearing } else { bearing };
        Some((self.center[0] - r * phi.sin(), self.center[1] - r * phi.cos()))
    }

    /// Ground distance (m) and bearing (rad) shown at image point (column, row), if any.
    pub fn ground_point(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (dx, dy) = (self.center[0] - x, self.center[1] - y);
        let d = self.distance_at(dx.hypot(dy))?;
        let phi = dx.atan2(dy) - self.forward_deg.to_radians();
        Some((d, if self.mirrored { -phi } else { phi }))
    }

    /// The calibration of the synthetic mirror camera the emulated robot uses (320x240).
    pub fn synthetic() -> OmniCalibration {
        OmniCalibration {
            center: [161.5, 118.5],
            inner_radius: 10.0,
            outer_radius: 116.0,
            forward_deg: 90.0,
            mirrored: true,
            radius_to_distance: vec![[10.0, 0.04], [40.0, 0.33], [70.0, 0.85], [95.0, 1.7], [116.0, 3.6]],
        }
    }
}

/// Piecewise-linear interpolation of column `to` at `x` in column `from` (increasing).
fn interpolate(table: &[[f64; 2]], x: f64, from: usize, to: usize) -> Option<f64> {
    let (first, last) = (table.first()?, table.last()?);
    if !(x >= first[from] && x <= last[from]) {
        return None;
    }
    let i = table.partition_point(|p| p[from] < x).clamp(1, table.len() - 1);
    let (a, b) = (table[i - 1], table[i]);
    let t = (x - a[from]) / (b[from] - a[from]);
    Some(a[to] + t * (b[to] - a[to]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_calibration_survives_a_file_round_trip() {
        let dir = std::env::temp_dir().join(format!("rivals-calib-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("omni.toml");
        let c = OmniCalibration::synthetic();
        c.save(&path).unwrap();
        assert_eq!(OmniCalibration::load(&path).unwrap(), c);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn image_and_ground_points_invert_each_other() {
        let c = OmniCalibration::synthetic();
        for d in [0.1, 0.5, 1.0, 2.0, 3.0] {
            for bearing in [-3.0, -1.2, 0.0, 0.7, 2.5] {
                let (x, y) = c.image_point(d, bearing).unwrap();
                let (d2, b2) = c.ground_point(x, y).unwrap();
                assert!((d - d2).abs() < 1e-9, "distance {d} came back as {d2}");
                let diff = (bearing - b2).rem_euclid(std::f64::consts::TAU);
                assert!(diff < 1e-9 || (std::f64::consts::TAU - diff) < 1e-9, "bearing {bearing} came back as {b2}");
            }
        }
        assert_eq!(c.distance_at(5.0), None, "inside the inner radius shows the robot");
        assert_eq!(c.radius_at(10.0), None, "beyond the table");
    }

    #[test]
    fn malformed_calibrations_name_the_field() {
        let dir = std::env::temp_dir().join(format!("rivals-calib-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("omni.toml");
        let cases = [
            ("center = [1.0, 2.0]\ninner_radius = 10.0\nouter_radius = 5.0\nradius_to_distance = [[1.0, 0.1], [2.0, 0.2]]\n", "outer_radius"),
            ("center = [1.0, 2.0]\ninner_radius = 1.0\nouter_radius = 5.0\nradius_to_distance = [[1.0, 0.1], [2.0, 0.05]]\n", "radius_to_distance[1]"),
            ("center = [1.0, 2.0]\ninner_radius = 1.0\nouter_radius = 5.0\nradius_to_distance = [[1.0, 0.1]]\n", "at least two"),
            ("center = [1.0, 2.0]\ninner_radius = 1.0\nouter_radius = 5.0\nradius = 3\nradius_to_distance = [[1.0, 0.1], [2.0, 0.2]]\n", "line 4"),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, text).unwrap();
            let e = OmniCalibration::load(&path).unwrap_err().to_string();
            assert!(e.contains(expected) && e.contains("omni.toml"), "{e:?} should name {expected:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
