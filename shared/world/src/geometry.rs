//! 2D geometry of the field on nalgebra: a position is a [`Position`] (`Point2`), an offset or
//! a velocity a [`Vec2`] (`Vector2`), and a robot's [`Pose`] is a position and a heading whose
//! [`Pose::isometry`] maps the robot's frame (forward, left) into the field's.

use nalgebra::{Isometry2, Point2, RealField, Vector2};

/// A position on the field, m.
pub type Position = Point2<f64>;

/// An offset (m) or a velocity (m/s).
pub type Vec2 = Vector2<f64>;

/// The unit vector at angle `a` (rad, counter-clockwise from +x).
pub fn unit(a: f64) -> Vec2 {
    Vec2::new(a.cos(), a.sin())
}

/// The angle of `v` (rad, counter-clockwise from +x).
pub fn angle_of(v: Vec2) -> f64 {
    v.y.atan2(v.x)
}

/// Position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position.
    pub p: Position,
    /// Heading (angle of the robot's forward axis).
    pub theta: f64,
}

impl Default for Pose {
    fn default() -> Self {
        Pose { p: Position::origin(), theta: 0.0 }
    }
}

impl Pose {
    /// A pose at `(x, y)` with heading `theta`.
    pub const fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { p: Position::new(x, y), theta }
    }

    /// The rigid transform from the robot's frame (forward, left) to the field's.
    pub fn isometry(&self) -> Isometry2<f64> {
        Isometry2::new(self.p.coords, self.theta)
    }

    /// Expresses a field point in this robot's frame: (forward, left).
    pub fn to_local(&self, world: Position) -> Vec2 {
        self.isometry().inverse_transform_point(&world).coords
    }

    /// Expresses an offset given in this robot's frame in the field's.
    pub fn to_field(&self, local: Vec2) -> Vec2 {
        self.isometry().transform_vector(&local)
    }
}

/// Wraps an angle to (-pi, pi], in `f64` (the world) or `f32` (the wire's commands).
pub fn wrap_angle<T: RealField + Copy>(a: T) -> T {
    let (pi, tau) = (T::pi(), T::two_pi());
    let mut a = a % tau;
    if a <= -pi {
        a += tau;
    } else if a > pi {
        a -= tau;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrapping_and_local_frames() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5_f64) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(4.0_f32) - (4.0 - std::f32::consts::TAU)).abs() < 1e-6, "f32 too");
        let pose = Pose::new(1.0, 1.0, PI / 2.0);
        let local = pose.to_local(Position::new(1.0, 2.0));
        assert!((local.x - 1.0).abs() < 1e-12 && local.y.abs() < 1e-12, "a point ahead is forward");
        let left = pose.to_local(Position::new(0.0, 1.0));
        assert!((left.y - 1.0).abs() < 1e-12, "a point at -x is to the left when facing +y");
        let back = pose.p + pose.to_field(local);
        assert!((back - Position::new(1.0, 2.0)).norm() < 1e-12, "to_field undoes to_local");
        assert!((angle_of(unit(0.7)) - 0.7).abs() < 1e-12);
    }
}
