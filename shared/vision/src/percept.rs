//! The wire percept of an agent's features: visibility flags, features and state indices.

use rivals_contract::{Agent, NO_STATE, Percept, PerceptFeatures, VIS_BALL_FRONT, VIS_BALL_OMNI, VIS_OPPONENT_FRONT, VIS_OPPONENT_OMNI, VIS_RECEIVER_LEFT_OMNI, VIS_RECEIVER_RIGHT_OMNI};
use rivals_world::Robot;

use crate::features::Features;
use crate::state_indices;

/// Converts features to the wire percept.
pub fn to_percept(agent: Agent, trial: u32, trial_frame: u32, f: &Features) -> Percept {
    let robot = if agent == Agent::Passer { Robot::Passer } else { Robot::Interceptor };
    let (primitive, macro_state) = state_indices(robot, f);
    let mut visible = 0;
    let mut flag = |cond: bool, bit: u16| {
        if cond {
            visible |= bit;
        }
    };
    flag(f.ball_front.is_some(), VIS_BALL_FRONT);
    flag(f.ball_omni.is_some(), VIS_BALL_OMNI);
    flag(f.opponent_front.is_some(), VIS_OPPONENT_FRONT);
    flag(f.opponent_omni.is_some(), VIS_OPPONENT_OMNI);
    flag(f.receiver_left_omni.is_some(), VIS_RECEIVER_LEFT_OMNI);
    flag(f.receiver_right_omni.is_some(), VIS_RECEIVER_RIGHT_OMNI);
    let (bx, by) = f.ball_front.unwrap_or((0.0, 0.0));
    let (ox, oy) = f.opponent_front.unwrap_or((0.0, 0.0));
    let (ba, bd) = f.ball_omni.unwrap_or((0.0, 0.0));
    Percept {
        agent: agent as u8,
        reserved: 0,
        visible,
        trial,
        trial_frame,
        state_primitive: primitive.unwrap_or(NO_STATE),
        state_macro: macro_state,
        features: PerceptFeatures {
            ball_front_x: bx as f32,
            ball_front_y: by as f32,
            opponent_front_x: ox as f32,
            opponent_front_y: oy as f32,
            ball_omni_angle: ba as f32,
            ball_omni_dist: bd as f32,
            opponent_omni_angle: f.opponent_omni.unwrap_or(0.0) as f32,
            receiver_left_omni_angle: f.receiver_left_omni.unwrap_or(0.0) as f32,
            receiver_right_omni_angle: f.receiver_right_omni.unwrap_or(0.0) as f32,
            reserved: [0.0; 3],
        },
    }
}
