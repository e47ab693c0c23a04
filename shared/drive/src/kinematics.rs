//! Drive kinematics: a body velocity `(vx, vy, w)` (m/s forward, m/s left, rad/s
//! counter-clockwise, robot frame) to wheel angular speeds (rad/s, positive drives the robot
//! forward or counter-clockwise around it), and back.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A drive and its geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Kinematics {
    /// Two wheels on one axle (wheels: left, right). Cannot move sideways.
    Differential {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Distance between the wheels' contact points, m.
        track_width: f64,
    },
    /// Three omni wheels at 120° (wheels: front-left at 60°, rear at 180°, front-right at
    /// 300°, angles counter-clockwise from forward), each rolling tangentially.
    Omni3 {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Distance from the centre to each wheel, m.
        base_radius: f64,
    },
    /// Four mecanum wheels (wheels: front-left, front-right, rear-left, rear-right).
    Mecanum4 {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Half the wheelbase (centre to axle), m.
        half_length: f64,
        /// Half the track (centre to wheel), m.
        half_width: f64,
    },
}

/// Wheel speeds of one command, with whether they had to be changed to be executable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelSpeeds {
    /// Speeds, rad/s; the first [`Kinematics::wheels`] are used.
    pub speeds: [f64; 4],
    /// Wheels in use.
    pub n: usize,
    /// True if the command was not executable as asked (a sideways velocity on a differential
    /// drive, a wheel over the limit) and was changed.
    pub clamped: bool,
}

impl WheelSpeeds {
    /// All wheels at rest.
    pub fn zero(n: usize) -> WheelSpeeds {
        WheelSpeeds { speeds: [0.0; 4], n, clamped: false }
    }

    /// The used speeds.
    pub fn used(&self) -> &[f64] {
        &self.speeds[..self.n]
    }
}

/// Sideways speeds below this (m/s) on a differential drive are rounding, not a request.
const SIDEWAYS_EPSILON: f64 = 1e-6;

impl Kinematics {
    /// Number of wheels.
    pub fn wheels(&self) -> usize {
        match self {
            Kinematics::Differential { .. } => 2,
            Kinematics::Omni3 { .. } => 3,
            Kinematics::Mecanum4 { .. } => 4,
        }
    }

    /// Checks the geometry; the message names the field.
    pub fn validate(&self) -> Result<(), crate::InvalidSetting> {
        let positive = |name: &str, v: f64| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(crate::InvalidSetting(format!("{name} = {v}: must be a positive length in m"))) };
        match *self {
            Kinematics::Differential { wheel_radius, track_width } => positive("wheel_radius", wheel_radius).and(positive("track_width", track_width)),
            Kinematics::Omni3 { wheel_radius, base_radius } => positive("wheel_radius", wheel_radius).and(positive("base_radius", base_radius)),
            Kinematics::Mecanum4 { wheel_radius, half_length, half_width } => positive("wheel_radius", wheel_radius).and(positive("half_length", half_length)).and(positive("half_width", half_width)),
        }
    }

    fn omni3_matrix(wheel_radius: f64, base_radius: f64) -> Matrix3<f64> {
        let row = |deg: f64| {
            let a = deg.to_radians();
            // The wheel rolls along the tangent (-sin a, cos a); spinning adds base_radius * w.
            [-a.sin() / wheel_radius, a.cos() / wheel_radius, base_radius / wheel_radius]
        };
        let (r0, r1, r2) = (row(60.0), row(180.0), row(300.0));
        Matrix3::new(r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])
    }

    /// Wheel speeds for a body velocity, clamped to `max_wheel_speed` (rad/s) by scaling every
    /// wheel alike (the direction of travel is kept).
    pub fn inverse(&self, vx: f64, vy: f64, w: f64, max_wheel_speed: f64) -> WheelSpeeds {
        let mut out = WheelSpeeds::zero(self.wheels());
        match *self {
            Kinematics::Differential { wheel_radius: r, track_width } => {
                out.clamped = vy.abs() > SIDEWAYS_EPSILON;
                let half = track_width / 2.0;
                out.speeds[0] = (vx - w * half) / r;
                out.speeds[1] = (vx + w * half) / r;
            }
            Kinematics::Omni3 { wheel_radius, base_radius } => {
                let s = Self::omni3_matrix(wheel_radius, base_radius) * Vector3::new(vx, vy, w);
                out.speeds[..3].copy_from_slice(s.as_slice());
            }
            Kinematics::Mecanum4 { wheel_radius: r, half_length, half_width } => {
                let k = half_length + half_width;
                out.speeds = [(vx - vy - k * w) / r, (vx + vy + k * w) / r, (vx + vy - k * w) / r, (vx - vy + k * w) / r];
            }
        }
        let peak = out.used().iter().fold(0.0f64, |m, s| m.max(s.abs()));
        if peak > max_wheel_speed {
            let scale = max_wheel_speed / peak;
            out.speeds.iter_mut().for_each(|s| *s *= scale);
            out.clamped = true;
        }
        out
    }

    /// The fastest straight-ahead speed (m/s) with no wheel above `max_wheel_speed` (rad/s): a
    /// command faster than this is scaled down to it.
    pub fn top_forward_speed(&self, max_wheel_speed: f64) -> f64 {
        let wheels = self.inverse(1.0, 0.0, 0.0, f64::INFINITY);
        let peak = wheels.used().iter().fold(0.0f64, |m, s| m.max(s.abs()));
        if peak > 0.0 { max_wheel_speed / peak } else { 0.0 }
    }

    /// The body velocity `(vx, vy, w)` the wheel speeds produce.
    pub fn forward(&self, wheels: &[f64]) -> [f64; 3] {
        match *self {
            Kinematics::Differential { wheel_radius: r, track_width } => {
                let (l, rr) = (wheels[0] * r, wheels[1] * r);
                [(l + rr) / 2.0, 0.0, (rr - l) / track_width]
            }
            Kinematics::Omni3 { wheel_radius, base_radius } => {
                let m = Self::omni3_matrix(wheel_radius, base_radius);
                let inverse = m.try_inverse().unwrap_or_else(Matrix3::zeros);
                let v = inverse * Vector3::new(wheels[0], wheels[1], wheels[2]);
                [v.x, v.y, v.z]
            }
            Kinematics::Mecanum4 { wheel_radius: r, half_length, half_width } => {
                let [fl, fr, rl, rr] = [wheels[0], wheels[1], wheels[2], wheels[3]];
                let k = half_length + half_width;
                [r / 4.0 * (fl + fr + rl + rr), r / 4.0 * (-fl + fr + rl - rr), r / (4.0 * k) * (-fl + fr - rl + rr)]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drives() -> [Kinematics; 3] {
        [
            Kinematics::Differential { wheel_radius: 0.033, track_width: 0.16 },
            Kinematics::Omni3 { wheel_radius: 0.03, base_radius: 0.1 },
            Kinematics::Mecanum4 { wheel_radius: 0.04, half_length: 0.1, half_width: 0.12 },
        ]
    }

    #[test]
    fn forward_undoes_inverse_for_every_drive() {
        for k in drives() {
            for (vx, vy, w) in [(0.2, 0.0, 0.0), (0.0, 0.0, 1.5), (0.15, 0.0, -0.7), (-0.1, 0.08, 0.4), (0.0, -0.2, 0.0)] {
                let vy = if matches!(k, Kinematics::Differential { .. }) { 0.0 } else { vy };
                let wheels = k.inverse(vx, vy, w, 1e9);
                assert!(!wheels.clamped, "{k:?} {vx} {vy} {w}");
                let back = k.forward(wheels.used());
                for (a, b) in back.iter().zip([vx, vy, w]) {
                    assert!((a - b).abs() < 1e-9, "{k:?}: {back:?} vs {:?}", (vx, vy, w));
                }
            }
        }
    }

    #[test]
    fn the_top_forward_speed_is_the_fastest_unclamped_straight_command() {
        for k in drives() {
            let top = k.top_forward_speed(6.0);
            assert!(top > 0.0, "{k:?}");
            assert!(!k.inverse(top * 0.999, 0.0, 0.0, 6.0).clamped, "{k:?}");
            assert!(k.inverse(top * 1.001, 0.0, 0.0, 6.0).clamped, "{k:?}");
        }
        // Axle drives: every wheel turns at its limit, so the speed is the rim's.
        assert!((drives()[2].top_forward_speed(6.0) - 0.24).abs() < 1e-12);
        assert!((drives()[0].top_forward_speed(6.0) - 6.0 * 0.033).abs() < 1e-12);
    }

    #[test]
    fn a_differential_drive_cannot_go_sideways_and_says_so() {
        let k = &drives()[0];
        let wheels = k.inverse(0.1, 0.2, 0.0, 1e9);
        assert!(wheels.clamped);
        assert_eq!(k.forward(wheels.used())[1], 0.0);
        assert!((k.forward(wheels.used())[0] - 0.1).abs() < 1e-12, "the executable part is kept");
    }

    #[test]
    fn a_wheel_over_its_limit_scales_every_wheel_and_keeps_the_direction() {
        for k in drives() {
            let free = k.inverse(0.5, 0.0, 2.0, 1e9);
            let limited = k.inverse(0.5, 0.0, 2.0, 5.0);
            assert!(limited.clamped, "{k:?}");
            let peak = limited.used().iter().fold(0.0f64, |m, s| m.max(s.abs()));
            assert!((peak - 5.0).abs() < 1e-9);
            let ratio = limited.speeds[0] / free.speeds[0];
            for (a, b) in limited.used().iter().zip(free.used()) {
                assert!((a - b * ratio).abs() < 1e-9, "all wheels scale alike");
            }
        }
    }

    #[test]
    fn positive_forward_speed_turns_every_wheel_forward_on_axle_drives() {
        for k in [&drives()[0], &drives()[2]] {
            assert!(k.inverse(0.2, 0.0, 0.0, 1e9).used().iter().all(|s| *s > 0.0), "{k:?}");
        }
    }
}
