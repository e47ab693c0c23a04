//! The world of the pass game (the paper's Fig. 1), as pure, deterministic logic.
//!
//! A rectangular field with a ball (rolling friction), the passer, the interceptor and two
//! stationary receivers. Robots are omni-directional: a command is desired velocities
//! `(x_d, y_d, w_d)` in the robot frame. A pinball-like kicker kicks the ball whenever it enters
//! the kick region in front of a robot. A referee ends each trial: passer success (the ball
//! reaches a receiver untouched by the interceptor), interceptor success (it touches or blocks the
//! ball), or draw (time-out, or the ball leaves the field or stops without reaching anyone).
//!
//! Frame: x to the right, y up the field (from the passer towards the receivers), angles
//! counter-clockwise from +x. Units: metres, seconds, radians.

mod config;
mod geometry;
mod sim;

pub use config::{ConfigError, PassSuccess, WorldConfig};
pub use geometry::{Pose, Position, Vec2, angle_of, unit, wrap_angle};
pub use sim::{Outcome, PRIMITIVE_ACTIONS, Robot, StepResult, World, primitive_action};
