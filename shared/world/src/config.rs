//! Every constant of the world, as documented config values (the paper gives none of them).

use serde::{Deserialize, Serialize};

/// When the passer succeeds (the referee's rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PassSuccess {
    /// The kicked ball reaches a receiver (within `receiver_catch_radius`) without
    /// interception; a kick that misses is a draw. The default.
    #[default]
    Receiver,
    /// The paper's Fig. 8 text: "the learning agent successfully kicked the ball without
    /// interception by the opponent". Once the passer has kicked, the trial ends in its success
    /// when the ball reaches a receiver, leaves the field, stops, or the time runs out, unless
    /// the interceptor touches it first.
    Kick,
}

impl PassSuccess {
    /// The names accepted in scene files and on command lines.
    pub const NAMES: [&'static str; 2] = ["receiver", "kick"];

    /// The rule of a name in [`PassSuccess::NAMES`].
    pub fn from_name(name: &str) -> Option<PassSuccess> {
        match name {
            "receiver" => Some(PassSuccess::Receiver),
            "kick" => Some(PassSuccess::Kick),
            _ => None,
        }
    }
}

/// World constants. Defaults describe a small field like the paper's Fig. 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Field width (x extent), m. Default 4.0.
    pub field_width: f64,
    /// Field length (y extent), m. Default 3.0.
    pub field_length: f64,
    /// Simulation step = camera frame period, s. Default 1/30.
    pub dt: f64,
    /// Robot body radius, m. Default 0.12.
    pub robot_radius: f64,
    /// Ball radius, m. Default 0.035.
    pub ball_radius: f64,
    /// Rolling friction: the ball speed decays as `exp(-friction * t)`, 1/s. Default 0.6.
    pub ball_friction: f64,
    /// Below this speed the ball stops, m/s. Default 0.05.
    pub ball_stop_speed: f64,
    /// Largest translational speed of a robot, m/s. Default 0.6.
    pub max_speed: f64,
    /// Largest rotational speed of a robot, rad/s. Default 2.0.
    pub max_turn: f64,
    /// Speed the kicker gives the ball, m/s. Default 2.5.
    pub kick_speed: f64,
    /// Depth of the kick region in front of the robot body, m. Default 0.06.
    pub kick_depth: f64,
    /// Half-angle of the kick region, rad. Default 0.5.
    pub kick_half_angle: f64,
    /// A receiver catches the ball within this distance of its centre, m. Default 0.2.
    pub receiver_catch_radius: f64,
    /// Trial time-out (draw), frames. Default 300 (10 s at 30 Hz).
    pub timeout_frames: u32,
    /// When the passer succeeds. Default [`PassSuccess::Receiver`].
    pub pass_success: PassSuccess,
    /// Initial passer position (x, y) and heading.
    pub passer_start: [f64; 3],
    /// Initial ball position (x, y).
    pub ball_start: [f64; 2],
    /// Initial interceptor position (x, y) and heading.
    pub interceptor_start: [f64; 3],
    /// Left receiver position (x, y).
    pub receiver_left: [f64; 2],
    /// Right receiver position (x, y).
    pub receiver_right: [f64; 2],
    /// Uniform jitter of initial positions, +- m. Default 0.1.
    pub position_jitter: f64,
    /// Uniform jitter of initial headings, +- rad. Default 0.2.
    pub heading_jitter: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        let up = std::f64::consts::FRAC_PI_2;
        WorldConfig {
            field_width: 4.0,
            field_length: 3.0,
            dt: 1.0 / 30.0,
            robot_radius: 0.12,
            ball_radius: 0.035,
            ball_friction: 0.6,
            ball_stop_speed: 0.05,
            max_speed: 0.6,
            max_turn: 2.0,
            kick_speed: 2.5,
            kick_depth: 0.06,
            kick_half_angle: 0.5,
            receiver_catch_radius: 0.2,
            timeout_frames: 300,
            pass_success: PassSuccess::Receiver,
            passer_start: [0.0, -1.1, up],
            ball_start: [0.0, -0.6],
            interceptor_start: [0.0, 0.3, -up],
            receiver_left: [-1.4, 1.1],
            receiver_right: [1.4, 1.1],
            position_jitter: 0.1,
            heading_jitter: 0.2,
        }
    }
}

/// A world constant is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("world.{field}: {message}")]
pub struct ConfigError {
    /// The field (or fields) of [`WorldConfig`].
    pub field: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

fn bad(field: &'static str, message: impl Into<String>) -> ConfigError {
    ConfigError { field, message: message.into() }
}

impl WorldConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64, f: &'static str| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(bad(f, format!("must be > 0, got {v}"))) };
        pos(self.field_width, "field_width")?;
        pos(self.field_length, "field_length")?;
        pos(self.dt, "dt")?;
        pos(self.robot_radius, "robot_radius")?;
        pos(self.ball_radius, "ball_radius")?;
        pos(self.max_speed, "max_speed")?;
        pos(self.max_turn, "max_turn")?;
        pos(self.kick_speed, "kick_speed")?;
        pos(self.kick_depth, "kick_depth")?;
        pos(self.kick_half_angle, "kick_half_angle")?;
        pos(self.receiver_catch_radius, "receiver_catch_radius")?;
        if self.ball_friction.is_nan() || self.ball_friction < 0.0 {
            return Err(bad("ball_friction", "must be >= 0"));
        }
        if self.timeout_frames == 0 {
            return Err(bad("timeout_frames", "must be >= 1"));
        }
        if !(self.position_jitter >= 0.0 && self.heading_jitter >= 0.0) {
            return Err(bad("position_jitter / heading_jitter", "must be >= 0"));
        }
        let inside = |p: [f64; 2], f: &'static str| {
            if p[0].abs() <= self.field_width / 2.0 && p[1].abs() <= self.field_length / 2.0 { Ok(()) } else { Err(bad(f, format!("({}, {}) is outside the field", p[0], p[1]))) }
        };
        inside([self.passer_start[0], self.passer_start[1]], "passer_start")?;
        inside(self.ball_start, "ball_start")?;
        inside([self.interceptor_start[0], self.interceptor_start[1]], "interceptor_start")?;
        inside(self.receiver_left, "receiver_left")?;
        inside(self.receiver_right, "receiver_right")?;
        Ok(())
    }
}
