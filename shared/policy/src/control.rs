//! Ball-gazing controls: the behaviours behind the macro actions and the scripted opponents,
//! computed from percept features only (what a real robot sees).

use rivals_contract::{PerceptFeatures, VIS_BALL_OMNI, VIS_RECEIVER_LEFT_OMNI, VIS_RECEIVER_RIGHT_OMNI};
use rivals_world::wrap_angle;

/// A velocity command (m/s, m/s, rad/s in the robot frame).
pub type Velocity = [f32; 3];

const TURN_GAIN: f32 = 2.5;
const SPEED: f32 = 0.5;

/// Turn towards the ball (gazing); with no ball in sight, spin to search for it.
fn gaze(f: &PerceptFeatures, visible: u16) -> f32 {
    if visible & VIS_BALL_OMNI != 0 { TURN_GAIN * f.ball_omni_angle } else { 1.5 }
}

/// Passer: circle the ball counter-clockwise (`dir = 1`) or clockwise (`-1`) at kicking distance.
pub fn circle_ball(f: &PerceptFeatures, visible: u16, dir: f32) -> Velocity {
    let keep = 1.5 * (f.ball_omni_dist - 0.3);
    [keep.clamp(-SPEED, SPEED), dir * 0.4, gaze(f, visible)]
}

/// Half-width of the centre sector of the passer's ball-receiver angle bins (7 sectors).
pub const AIM_SECTOR: f32 = std::f32::consts::PI / 7.0;

/// Angle from the ball to a receiver on the omni image, if both are seen.
fn receiver_offset(f: &PerceptFeatures, visible: u16, left: bool) -> Option<f32> {
    let (angle, flag) = if left { (f.receiver_left_omni_angle, VIS_RECEIVER_LEFT_OMNI) } else { (f.receiver_right_omni_angle, VIS_RECEIVER_RIGHT_OMNI) };
    (visible & flag != 0 && visible & VIS_BALL_OMNI != 0).then(|| wrap_angle(angle - f.ball_omni_angle))
}

/// Passer: approach the ball head-on; the kicker fires when it enters the kick region. If a
/// receiver is in the centre sector behind the ball (the state says "aligned"), the approach
/// aims: it turns to face that receiver and slides sideways to keep the ball on its heading, so
/// the kick goes to the receiver. With `aim = false` it always goes straight at the ball.
pub fn approach_ball(f: &PerceptFeatures, visible: u16, aim: bool) -> Velocity {
    if visible & VIS_BALL_OMNI == 0 {
        return [0.0, 0.0, 1.5];
    }
    let a = f.ball_omni_angle;
    let aim = [true, false]
        .into_iter()
        .filter_map(|left| receiver_offset(f, visible, left).map(|d| (d, if left { f.receiver_left_omni_angle } else { f.receiver_right_omni_angle })))
        .filter(|(d, _)| aim && d.abs() < AIM_SECTOR)
        .min_by(|x, y| x.0.abs().total_cmp(&y.0.abs()));
    match aim {
        Some((_, receiver)) => {
            let (ahead, lateral) = (f.ball_omni_dist * a.cos(), f.ball_omni_dist * a.sin());
            let aligned = receiver.abs() < 0.06 && lateral.abs() < 0.03;
            // Close in to just outside the kick region while aligning; go once aligned.
            let forward = if aligned { SPEED } else { (1.5 * (ahead - 0.26)).clamp(-0.2, 0.2) };
            [forward, (4.0 * lateral).clamp(-SPEED, SPEED), 4.0 * receiver]
        }
        None => {
            let forward = if a.abs() < 0.5 { SPEED } else { 0.1 };
            [forward, 0.8 * a.sin(), TURN_GAIN * a]
        }
    }
}

/// Scripted passer: circle the ball towards the chosen receiver until it is behind the ball,
/// then approach and kick.
pub fn pass_to(f: &PerceptFeatures, visible: u16, left: bool) -> Velocity {
    match receiver_offset(f, visible, left) {
        Some(d) if d.abs() < 0.15 => approach_ball(f, visible, true),
        // d > 0: receiver left of the ball: circle clockwise (the robot moves right).
        Some(d) => circle_ball(f, visible, if d > 0.0 { -1.0 } else { 1.0 }),
        None => circle_ball(f, visible, 1.0),
    }
}

/// Interceptor: stand between the ball and a receiver (`left = true`: the left one), facing the
/// ball at a safe distance, so the pass way to that receiver is blocked.
pub fn block(f: &PerceptFeatures, visible: u16, left: bool) -> Velocity {
    let (angle, flag) = if left { (f.receiver_left_omni_angle, VIS_RECEIVER_LEFT_OMNI) } else { (f.receiver_right_omni_angle, VIS_RECEIVER_RIGHT_OMNI) };
    if visible & VIS_BALL_OMNI == 0 || visible & flag == 0 {
        return [0.0, 0.0, 1.5];
    }
    // On the line ball-receiver, the receiver is straight behind (pi away from the ball).
    let error = wrap_angle(std::f32::consts::PI - angle + f.ball_omni_angle);
    let keep = 1.2 * (f.ball_omni_dist - 0.7);
    [keep.clamp(-SPEED, SPEED), (1.5 * error).clamp(-SPEED, SPEED), gaze(f, visible)]
}

/// Primitive action `a` (0..27): each of `(vx, vy, w)` in {-max, 0, +max}.
pub fn primitive(a: u32) -> Velocity {
    let level = |i: u32| i as f32 - 1.0;
    [0.6 * level(a / 9 % 3), 0.6 * level(a / 3 % 3), 2.0 * level(a % 3)]
}
