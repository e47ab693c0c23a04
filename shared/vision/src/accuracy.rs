//! Perception accuracy against ground truth over varied scenes.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rivals_world::{Pose, Position, Robot, Vec2, World, WorldConfig, unit, wrap_angle};

use crate::{Cameras, Features, render_and_perceive, state_indices};

/// Accuracy figures.
#[derive(Debug, Clone, Default)]
pub struct Accuracy {
    /// Scenes evaluated (each gives one frame per agent).
    pub scenes: usize,
    /// Frames whose primitive index matched (passer frames only).
    pub primitive_ok: usize,
    /// Passer frames whose macro index matched.
    pub passer_macro_ok: usize,
    /// Interceptor frames whose macro index matched.
    pub interceptor_macro_ok: usize,
    /// Sum, count and max of omni bearing errors (rad).
    pub angle_err_sum: f64,
    /// Angles compared.
    pub angle_count: usize,
    /// Largest angle error.
    pub angle_err_max: f64,
}

/// A random scene: robots anywhere on the field, the ball often near the passer's front.
pub fn random_scene(world: &mut World, rng: &mut ChaCha8Rng) {
    let c = world.config().clone();
    let (hx, hy) = (c.field_width / 2.0 - 0.2, c.field_length / 2.0 - 0.2);
    let pose = |rng: &mut ChaCha8Rng| Pose { p: Position::new(rng.random_range(-hx..hx), rng.random_range(-hy..hy)), theta: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI) };
    let passer = pose(rng);
    let interceptor = pose(rng);
    let ball = if rng.random_bool(0.5) {
        let d = rng.random_range(0.2..1.5);
        let a = passer.theta + rng.random_range(-0.7..0.7);
        let p = passer.p + unit(a) * d;
        Position::new(p.x.clamp(-hx, hx), p.y.clamp(-hy, hy))
    } else {
        Position::new(rng.random_range(-hx..hx), rng.random_range(-hy..hy))
    };
    let r = *world.poses();
    world.set_state([passer, interceptor, r[2], r[3]], ball, Vec2::zeros());
}

fn bearings(f: &Features) -> [Option<f64>; 4] {
    [f.ball_omni.map(|b| b.0), f.opponent_omni, f.receiver_left_omni, f.receiver_right_omni]
}

/// Evaluates `scenes` random scenes with seed `seed`.
pub fn evaluate(cams: &Cameras, scenes: usize, seed: u64) -> Accuracy {
    let mut world = World::new(WorldConfig::default(), seed).expect("default world");
    world.start_trial();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut front = vec![0u8; cams.front.width as usize * cams.front.height as usize * 3];
    let mut omni = vec![0u8; cams.omni.size as usize * cams.omni.size as usize * 3];
    let mut acc = Accuracy { scenes, ..Accuracy::default() };
    for _ in 0..scenes {
        random_scene(&mut world, &mut rng);
        for agent in [Robot::Passer, Robot::Interceptor] {
            let seen = render_and_perceive(&world, agent, cams, &mut front, &mut omni);
            let truth = Features::from_ground_truth(&world, agent, cams);
            let (sp, sm) = state_indices(agent, &seen);
            let (tp, tm) = state_indices(agent, &truth);
            match agent {
                Robot::Interceptor => acc.interceptor_macro_ok += (sm == tm) as usize,
                _ => {
                    acc.primitive_ok += (sp == tp) as usize;
                    acc.passer_macro_ok += (sm == tm) as usize;
                }
            }
            for (a, b) in bearings(&seen).into_iter().zip(bearings(&truth)) {
                if let (Some(a), Some(b)) = (a, b) {
                    let e = wrap_angle(a - b).abs();
                    acc.angle_err_sum += e;
                    acc.angle_count += 1;
                    acc.angle_err_max = acc.angle_err_max.max(e);
                }
            }
        }
    }
    acc
}

impl Accuracy {
    /// Fractions matched: (primitive, passer macro, interceptor macro).
    pub fn fractions(&self) -> (f64, f64, f64) {
        let n = self.scenes.max(1) as f64;
        (self.primitive_ok as f64 / n, self.passer_macro_ok as f64 / n, self.interceptor_macro_ok as f64 / n)
    }

    /// Mean omni bearing error, degrees.
    pub fn mean_angle_error_deg(&self) -> f64 {
        (self.angle_err_sum / self.angle_count.max(1) as f64).to_degrees()
    }
}
