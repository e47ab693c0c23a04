//! Physics, trials and the referee.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, PassSuccess, WorldConfig};
use crate::geometry::{Pose, Position, Vec2, unit, wrap_angle};

/// The robots, in wire order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Robot {
    /// Kicks to a receiver.
    Passer = 0,
    /// Blocks the pass way.
    Interceptor = 1,
    /// Stationary receiver on the left.
    ReceiverLeft = 2,
    /// Stationary receiver on the right.
    ReceiverRight = 3,
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome {
    /// The ball reached receiver 0 (left) or 1 (right) without interception.
    PasserSuccess {
        /// 0 left, 1 right.
        receiver: u8,
    },
    /// The interceptor touched or blocked the ball.
    InterceptorSuccess,
    /// Time-out or ball out of the field.
    Draw,
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepResult {
    /// Set when the trial ended with this step.
    pub outcome: Option<Outcome>,
    /// The passer's kicker fired this step.
    pub passer_kicked: bool,
}

/// Number of primitive actions: each of `(x_d, y_d, w_d)` in {-1, 0, +1} x its maximum.
pub const PRIMITIVE_ACTIONS: u32 = 27;

/// The velocities of primitive action `a` (0..27) as fractions of the maxima:
/// `a = 9 * ix + 3 * iy + iw` with each index 0 = -1, 1 = 0, 2 = +1.
pub fn primitive_action(a: u32) -> [f64; 3] {
    let level = |i: u32| i as f64 - 1.0;
    [level(a / 9 % 3), level(a / 3 % 3), level(a % 3)]
}

/// The simulated world.
#[derive(Debug, Clone)]
pub struct World {
    config: WorldConfig,
    seed: u64,
    /// The random stream of the trial in progress, seeded from (seed, trial).
    rng: ChaCha8Rng,
    robots: [Pose; 4],
    ball: Position,
    ball_vel: Vec2,
    trial: u32,
    frame: u32,
    passer_kicked: bool,
}

/// The seed of trial `trial`'s random stream (SplitMix64 of the pair).
fn trial_seed(seed: u64, trial: u32) -> u64 {
    let mut z = seed ^ (trial as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl World {
    /// A world seeded with `seed`; call [`World::start_trial`] before stepping.
    pub fn new(config: WorldConfig, seed: u64) -> Result<World, ConfigError> {
        config.validate()?;
        let mut w =
            World { config, seed, rng: ChaCha8Rng::seed_from_u64(seed), robots: [Pose::default(); 4], ball: Position::origin(), ball_vel: Vec2::zeros(), trial: 0, frame: 0, passer_kicked: false };
        w.place();
        Ok(w)
    }

    /// The configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// Continues as if trials `1..=trial` had been played: the next [`World::start_trial`]
    /// starts trial `trial + 1`, exactly as it would have in an uninterrupted run.
    pub fn resume_after(&mut self, trial: u32) {
        self.trial = trial;
        self.frame = 0;
        self.passer_kicked = false;
    }

    /// Pose of a robot.
    pub fn pose(&self, r: Robot) -> Pose {
        self.robots[r as usize]
    }

    /// All poses, in [`Robot`] order.
    pub fn poses(&self) -> &[Pose; 4] {
        &self.robots
    }

    /// Ball position.
    pub fn ball(&self) -> Position {
        self.ball
    }

    /// Ball velocity.
    pub fn ball_velocity(&self) -> Vec2 {
        self.ball_vel
    }

    /// Current trial (1-based after the first `start_trial`).
    pub fn trial(&self) -> u32 {
        self.trial
    }

    /// Frames since the trial started.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// Overrides the state (tests and scene sampling).
    pub fn set_state(&mut self, robots: [Pose; 4], ball: Position, ball_vel: Vec2) {
        self.robots = robots;
        self.ball = ball;
        self.ball_vel = ball_vel;
    }

    fn jitter(&mut self, amount: f64) -> f64 {
        if amount > 0.0 { self.rng.random_range(-amount..=amount) } else { 0.0 }
    }

    fn place(&mut self) {
        let c = self.config.clone();
        let pj = c.position_jitter;
        let hj = c.heading_jitter;
        let pose = |p: [f64; 3], w: &mut World| Pose { p: Position::new(p[0] + w.jitter(pj), p[1] + w.jitter(pj)), theta: wrap_angle(p[2] + w.jitter(hj)) };
        let passer = pose(c.passer_start, self);
        let interceptor = pose(c.interceptor_start, self);
        self.robots =
            [passer, interceptor, Pose::new(c.receiver_left[0], c.receiver_left[1], -std::f64::consts::FRAC_PI_2), Pose::new(c.receiver_right[0], c.receiver_right[1], -std::f64::consts::FRAC_PI_2)];
        self.ball = Position::new(c.ball_start[0] + self.jitter(pj), c.ball_start[1] + self.jitter(pj));
        self.ball_vel = Vec2::zeros();
    }

    /// Starts the next trial: Fig. 1's initial positions with jitter. Each trial's randomness
    /// is seeded from the run's seed and the trial number alone, so a world can start any trial
    /// without replaying the ones before it ([`World::resume_after`]).
    pub fn start_trial(&mut self) {
        self.trial += 1;
        self.rng = ChaCha8Rng::seed_from_u64(trial_seed(self.seed, self.trial));
        self.frame = 0;
        self.passer_kicked = false;
        self.place();
    }

    fn move_robot(&mut self, i: usize, cmd: [f64; 3]) {
        let c = &self.config;
        let local = Vec2::new(cmd[0], cmd[1]);
        let speed = local.norm();
        let local = if speed > c.max_speed { local * (c.max_speed / speed) } else { local };
        let w = cmd[2].clamp(-c.max_turn, c.max_turn);
        let pose = &mut self.robots[i];
        pose.p += pose.to_field(local) * c.dt;
        pose.theta = wrap_angle(pose.theta + w * c.dt);
        let (hx, hy) = (c.field_width / 2.0 - c.robot_radius, c.field_length / 2.0 - c.robot_radius);
        pose.p.x = pose.p.x.clamp(-hx, hx);
        pose.p.y = pose.p.y.clamp(-hy, hy);
    }

    fn separate_robots(&mut self) {
        let min = 2.0 * self.config.robot_radius;
        // Passer vs interceptor push each other apart equally; receivers are immovable.
        for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3)] {
            let d = self.robots[b].p - self.robots[a].p;
            let n = d.norm();
            if n < min && n > 1e-9 {
                let push = d * ((min - n) / n);
                if b >= 2 {
                    self.robots[a].p -= push;
                } else {
                    self.robots[a].p -= push * 0.5;
                    self.robots[b].p += push * 0.5;
                }
            }
        }
    }

    /// 0 if the ball is nearer the left receiver, else 1.
    fn nearer_receiver(&self) -> u8 {
        let d = |r: usize| (self.ball - self.robots[r].p).norm();
        if d(2) <= d(3) { 0 } else { 1 }
    }

    /// Advances one frame with the passer's and interceptor's commands `(x_d, y_d, w_d)`
    /// (m/s, m/s, rad/s, robot frame). Returns the outcome if the trial ended.
    pub fn step(&mut self, passer: [f64; 3], interceptor: [f64; 3]) -> StepResult {
        let mut result = StepResult::default();
        self.move_robot(0, passer);
        self.move_robot(1, interceptor);
        self.separate_robots();
        let c = self.config.clone();

        self.ball += self.ball_vel * c.dt;
        self.ball_vel *= (-c.ball_friction * c.dt).exp();
        if self.ball_vel.norm() < c.ball_stop_speed {
            self.ball_vel = Vec2::zeros();
        }

        for i in 0..2 {
            let pose = self.robots[i];
            let local = pose.to_local(self.ball);
            let dist = local.norm();
            let bearing = local.y.atan2(local.x);
            let body = c.robot_radius + c.ball_radius;
            let in_kick_region = dist <= body + c.kick_depth && bearing.abs() <= c.kick_half_angle;
            if i == 1 && (in_kick_region || dist < body) {
                // The interceptor touched the ball: interception.
                result.outcome = Some(Outcome::InterceptorSuccess);
                self.frame += 1;
                return result;
            }
            if in_kick_region {
                self.ball_vel = unit(pose.theta) * c.kick_speed;
                self.ball = pose.p + unit(pose.theta) * (body + c.kick_depth + 1e-3);
                self.passer_kicked = true;
                result.passer_kicked = true;
            } else if dist < body {
                // Pushed by the body: the ball is moved out and bounces off.
                let n = (self.ball - pose.p) * (1.0 / dist.max(1e-9));
                self.ball = pose.p + n * body;
                let vn = self.ball_vel.dot(&n);
                if vn < 0.0 {
                    self.ball_vel -= n * (2.0 * vn);
                }
            }
        }

        for (k, r) in [(0u8, 2usize), (1, 3)] {
            if (self.ball - self.robots[r].p).norm() <= c.receiver_catch_radius {
                result.outcome = Some(if self.passer_kicked { Outcome::PasserSuccess { receiver: k } } else { Outcome::Draw });
            }
        }
        // Under the kick rule a kicked ball that was not intercepted is a success however the
        // trial ends; the receiver is the one nearer the ball.
        let kicked_free = c.pass_success == PassSuccess::Kick && self.passer_kicked;
        let unintercepted = if kicked_free { Outcome::PasserSuccess { receiver: self.nearer_receiver() } } else { Outcome::Draw };
        if result.outcome.is_none() && (self.ball.x.abs() > c.field_width / 2.0 || self.ball.y.abs() > c.field_length / 2.0) {
            result.outcome = Some(unintercepted);
        }
        if result.outcome.is_none() && kicked_free && self.ball_vel == Vec2::zeros() {
            result.outcome = Some(unintercepted);
        }
        self.frame += 1;
        if result.outcome.is_none() && self.frame >= c.timeout_frames {
            result.outcome = Some(unintercepted);
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angle_of;
    use std::f64::consts::FRAC_PI_2;

    fn quiet() -> WorldConfig {
        WorldConfig { position_jitter: 0.0, heading_jitter: 0.0, ..WorldConfig::default() }
    }

    fn world_with(passer: Pose, interceptor: Pose, ball: Position, vel: Vec2) -> World {
        let mut w = World::new(quiet(), 1).unwrap();
        w.start_trial();
        let r = *w.poses();
        w.set_state([passer, interceptor, r[2], r[3]], ball, vel);
        w
    }

    const STILL: [f64; 3] = [0.0; 3];
    const FAR: Pose = Pose::new(1.8, -1.3, 0.0);

    #[test]
    fn primitive_actions_cover_the_27_combinations() {
        let all: std::collections::HashSet<[i64; 3]> = (0..PRIMITIVE_ACTIONS).map(|a| primitive_action(a).map(|v| v as i64)).collect();
        assert_eq!(all.len(), 27);
        assert_eq!(primitive_action(13), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn friction_slows_the_ball_exponentially_and_stops_it() {
        let mut w = world_with(FAR, Pose::new(-1.8, -1.3, 0.0), Position::new(0.0, 0.0), Vec2::new(1.0, 0.0));
        w.step(STILL, STILL);
        let expect = (-0.6f64 / 30.0).exp();
        assert!((w.ball_velocity().x - expect).abs() < 1e-12);
        for _ in 0..300 {
            w.step(STILL, STILL);
        }
        assert_eq!(w.ball_velocity(), Vec2::zeros(), "the ball came to rest");
    }

    #[test]
    fn the_kicker_fires_when_the_ball_enters_the_kick_region() {
        let passer = Pose::new(0.0, -1.0, FAR_UP);
        // Ball just inside the kick region in front of the passer.
        let mut w = world_with(passer, FAR, Position::new(0.0, -1.0 + 0.12 + 0.035 + 0.03), Vec2::zeros());
        let r = w.step(STILL, STILL);
        assert!(r.passer_kicked);
        assert!((w.ball_velocity().y - 2.5).abs() < 1e-9 && w.ball_velocity().x.abs() < 1e-9);
        // Beside the robot (outside the half-angle): no kick.
        let mut w = world_with(passer, FAR, Position::new(0.19, -1.0), Vec2::zeros());
        assert!(!w.step(STILL, STILL).passer_kicked);
    }

    const FAR_UP: f64 = FRAC_PI_2;

    #[test]
    fn a_kick_to_a_receiver_is_a_passer_success() {
        // Passer aimed at the right receiver (1.4, 1.1) from (0.4, -0.6).
        let from = Position::new(0.4, -0.6);
        let heading = angle_of(Position::new(1.4, 1.1) - from);
        let passer = Pose { p: from, theta: heading };
        let ball = from + unit(heading) * 0.18;
        let mut w = world_with(passer, FAR, ball, Vec2::zeros());
        let mut outcome = None;
        for _ in 0..200 {
            if let Some(o) = w.step(STILL, STILL).outcome {
                outcome = Some(o);
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::PasserSuccess { receiver: 1 }));
    }

    #[test]
    fn the_interceptor_blocking_the_pass_way_wins() {
        let from = Position::new(0.0, -0.6);
        let heading = angle_of(Position::new(-1.4, 1.1) - from);
        let passer = Pose { p: from, theta: heading };
        let ball = from + unit(heading) * 0.18;
        // Interceptor standing on the line to the left receiver.
        let block = Pose { p: from + unit(heading) * 1.0, theta: 0.0 };
        let mut w = world_with(passer, block, ball, Vec2::zeros());
        let mut outcome = None;
        for _ in 0..200 {
            if let Some(o) = w.step(STILL, STILL).outcome {
                outcome = Some(o);
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::InterceptorSuccess));
    }

    fn outcome_of(mut w: World, frames: usize) -> Option<Outcome> {
        (0..frames).find_map(|_| w.step(STILL, STILL).outcome)
    }

    fn kick_rule_world(passer: Pose, interceptor: Pose, ball: Position) -> World {
        let mut w = World::new(WorldConfig { pass_success: PassSuccess::Kick, ..quiet() }, 1).unwrap();
        w.start_trial();
        let r = *w.poses();
        w.set_state([passer, interceptor, r[2], r[3]], ball, Vec2::zeros());
        w
    }

    #[test]
    fn under_the_kick_rule_a_kick_that_misses_the_receivers_succeeds_unless_intercepted() {
        // Kicked straight along +x from the middle: no receiver there; the ball leaves the field
        // (or stops) untouched.
        let passer = Pose::new(0.0, -0.6, 0.0);
        let ball = Position::new(0.18, -0.6);
        assert_eq!(outcome_of(world_with(passer, FAR, ball, Vec2::zeros()), 300), Some(Outcome::Draw), "the receiver rule: a miss is a draw");
        assert_eq!(outcome_of(kick_rule_world(passer, FAR, ball), 300), Some(Outcome::PasserSuccess { receiver: 1 }), "the kick rule: kicked, not intercepted");
        // The same kick into an interceptor standing on its line is an interception either way.
        let block = Pose::new(1.0, -0.6, 0.0);
        assert_eq!(outcome_of(kick_rule_world(passer, block, ball), 300), Some(Outcome::InterceptorSuccess));
        // Without a kick, the kick rule changes nothing: the time-out is a draw.
        assert_eq!(outcome_of(kick_rule_world(FAR, Pose::new(-1.8, -1.3, 0.0), Position::new(0.0, 0.0)), 300), Some(Outcome::Draw));
    }

    #[test]
    fn a_trial_without_a_pass_times_out_as_a_draw() {
        let mut w = World::new(quiet(), 3).unwrap();
        w.start_trial();
        let mut frames = 0;
        let outcome = loop {
            frames += 1;
            if let Some(o) = w.step(STILL, STILL).outcome {
                break o;
            }
        };
        assert_eq!(outcome, Outcome::Draw);
        assert_eq!(frames, 300);
    }

    #[test]
    fn a_ball_leaving_the_field_is_a_draw() {
        let mut w = world_with(FAR, Pose::new(-1.8, -1.3, 0.0), Position::new(0.0, 1.4), Vec2::new(0.0, 2.0));
        let mut outcome = None;
        for _ in 0..30 {
            if let Some(o) = w.step(STILL, STILL).outcome {
                outcome = Some(o);
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::Draw));
    }

    #[test]
    fn robots_do_not_overlap_and_speeds_are_clamped() {
        let a = Pose::new(0.0, 0.0, 0.0);
        let b = Pose::new(0.5, 0.0, std::f64::consts::PI);
        let mut w = world_with(a, b, Position::new(-1.5, -1.2), Vec2::zeros());
        for _ in 0..60 {
            w.step([5.0, 0.0, 0.0], [5.0, 0.0, 0.0]);
            let d = (w.pose(Robot::Passer).p - w.pose(Robot::Interceptor).p).norm();
            assert!(d >= 0.24 - 1e-9, "overlap: {d}");
        }
        let mut w = world_with(a, FAR, Position::new(-1.5, -1.2), Vec2::zeros());
        w.step([10.0, 0.0, 0.0], STILL);
        assert!((w.pose(Robot::Passer).p.x - 0.6 / 30.0).abs() < 1e-12, "clamped to max_speed");
    }

    #[test]
    fn same_seed_same_trials() {
        let run = |seed| {
            let mut w = World::new(WorldConfig::default(), seed).unwrap();
            let mut trace = Vec::new();
            for _ in 0..3 {
                w.start_trial();
                for k in 0..50 {
                    w.step(primitive_action(k % 27).map(|v| v * 0.6), primitive_action((k * 7) % 27).map(|v| v * 0.6));
                }
                trace.push((w.ball(), w.pose(Robot::Passer), w.pose(Robot::Interceptor)));
            }
            trace
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn a_resumed_world_starts_the_next_trial_as_the_uninterrupted_one() {
        let mut played = World::new(WorldConfig::default(), 9).unwrap();
        for _ in 0..4 {
            played.start_trial();
            for k in 0..30 {
                played.step(primitive_action(k % 27), primitive_action(3));
            }
        }
        played.start_trial();
        let mut resumed = World::new(WorldConfig::default(), 9).unwrap();
        resumed.resume_after(4);
        resumed.start_trial();
        assert_eq!(resumed.trial(), 5);
        assert_eq!((resumed.ball(), resumed.poses()), (played.ball(), played.poses()));
        let mut other = World::new(WorldConfig::default(), 9).unwrap();
        other.resume_after(5);
        other.start_trial();
        assert_ne!(other.ball(), played.ball(), "each trial has its own jitter");
    }

    #[test]
    fn bad_config_is_rejected_with_the_field() {
        let e = World::new(WorldConfig { dt: 0.0, ..WorldConfig::default() }, 1).unwrap_err();
        assert_eq!((e.field, e.to_string().starts_with("world.dt:")), ("dt", true));
        let e = World::new(WorldConfig { ball_start: [9.0, 0.0], ..WorldConfig::default() }, 1).unwrap_err();
        assert_eq!(e.field, "ball_start", "{e}");
    }
}
