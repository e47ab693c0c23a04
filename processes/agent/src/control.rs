//! Ball-gazing controls: the behaviours behind the macro actions and the scripted opponents,
//! computed from percept features only (what a real robot sees).

use rivals_contract::{PerceptFeatures, VIS_BALL_OMNI, VIS_RECEIVER_LEFT_OMNI, VIS_RECEIVER_RIGHT_OMNI};

/// A velocity command (m/s, m/s, rad/s in the robot frame).
pub type Velocity = [f32; 3];

const TURN_GAIN: f32 = 2.5;
const SPEED: f32 = 0.5;

fn wrap(a: f32) -> f32 {
    let mut a = a % std::f32::consts::TAU;
    if a > std::f32::consts::PI {
        a -= std::f32::consts::TAU;
    } else if a <= -std::f32::consts::PI {
        a += std::f32::consts::TAU;
    }
    a
}

/// Turn towards the ball (gazing); with no ball in sight, spin to search for it.
fn gaze(f: &PerceptFeatures, visible: u16) -> f32 {
    if visible & VIS_BALL_OMNI != 0 { TURN_GAIN * f.ball_omni_angle } else { 1.5 }
}

/// Passer: circle the ball counter-clockwise (`dir = 1`) or clockwise (`-1`) at kicking distance.
pub fn circle_ball(f: &PerceptFeatures, visible: u16, dir: f32) -> Velocity {
    let keep = 1.5 * (f.ball_omni_dist - 0.3);
    [keep.clamp(-SPEED, SPEED), dir * 0.4, gaze(f, visible)]
}

/// Passer: approach the ball head-on; the kicker fires when it enters the kick region.
pub fn approach_ball(f: &PerceptFeatures, visible: u16) -> Velocity {
    if visible & VIS_BALL_OMNI == 0 {
        return [0.0, 0.0, 1.5];
    }
    let a = f.ball_omni_angle;
    let forward = if a.abs() < 0.5 { SPEED } else { 0.1 };
    [forward, 0.8 * a.sin(), TURN_GAIN * a]
}

/// Interceptor: stand between the ball and a receiver (`left = true`: the left one), facing the
/// ball at a safe distance, so the pass way to that receiver is blocked.
pub fn block(f: &PerceptFeatures, visible: u16, left: bool) -> Velocity {
    let (angle, flag) = if left {
        (f.receiver_left_omni_angle, VIS_RECEIVER_LEFT_OMNI)
    } else {
        (f.receiver_right_omni_angle, VIS_RECEIVER_RIGHT_OMNI)
    };
    if visible & VIS_BALL_OMNI == 0 || visible & flag == 0 {
        return [0.0, 0.0, 1.5];
    }
    // On the line ball-receiver, the receiver is straight behind (pi away from the ball).
    let error = wrap(std::f32::consts::PI - angle + f.ball_omni_angle);
    let keep = 1.2 * (f.ball_omni_dist - 0.7);
    [keep.clamp(-SPEED, SPEED), (1.5 * error).clamp(-SPEED, SPEED), gaze(f, visible)]
}
