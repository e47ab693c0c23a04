//! The features the paper uses, from images (what robots see) or from ground truth (the
//! reference perception is checked against).

use rivals_world::{Robot, World, wrap_angle};

use crate::camera::{Class, FrontCamera, OmniCamera, scene};
use crate::segment::{Blob, Segmenter, segment};

/// Camera models of an agent.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Cameras {
    /// Front camera.
    pub front: FrontCamera,
    /// Omni-directional camera.
    pub omni: OmniCamera,
}

/// What an agent perceives. `None` = not visible.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Features {
    /// Ball centroid on the front image, normalised to [-1, 1] (x right, y down).
    pub ball_front: Option<(f64, f64)>,
    /// Opponent centroid on the front image, normalised.
    pub opponent_front: Option<(f64, f64)>,
    /// Ball bearing (rad) and distance (m) on the omni image.
    pub ball_omni: Option<(f64, f64)>,
    /// Opponent bearing on the omni image.
    pub opponent_omni: Option<f64>,
    /// Left receiver bearing on the omni image.
    pub receiver_left_omni: Option<f64>,
    /// Right receiver bearing on the omni image.
    pub receiver_right_omni: Option<f64>,
}

/// The opponent of a learning agent.
pub fn opponent(agent: Robot) -> Robot {
    match agent {
        Robot::Interceptor => Robot::Passer,
        _ => Robot::Interceptor,
    }
}

fn normalise(u: f64, v: f64, w: u16, h: u16) -> (f64, f64) {
    (u / w as f64 * 2.0 - 1.0, v / h as f64 * 2.0 - 1.0)
}

impl Features {
    /// Perception: segments the two images of `agent` and computes its features.
    pub fn from_images(agent: Robot, cams: &Cameras, front: &[u8], omni: &[u8]) -> Features {
        Features::from_blobs(agent, cams, segment(front, cams.front.width as usize), segment(omni, cams.omni.size as usize))
    }

    /// The features of the two images' blobs.
    fn from_blobs(agent: Robot, cams: &Cameras, fb: [Option<Blob>; 5], ob: [Option<Blob>; 5]) -> Features {
        let opp = Class::of_robot(opponent(agent));
        let front_of = |c: Class| fb[c as usize].map(|b| normalise(b.u, b.v, cams.front.width, cams.front.height));
        let bearing = |c: Class| ob[c as usize].map(|b| cams.omni.bearing(b.u, b.v));
        Features {
            ball_front: front_of(Class::Ball),
            opponent_front: front_of(opp),
            ball_omni: ob[Class::Ball as usize].map(|b| (cams.omni.bearing(b.u, b.v), cams.omni.distance(b.u, b.v))),
            opponent_omni: bearing(opp),
            receiver_left_omni: bearing(Class::ReceiverLeft),
            receiver_right_omni: bearing(Class::ReceiverRight),
        }
    }

    /// The same features computed from the true world state with the same camera models.
    pub fn from_ground_truth(world: &World, agent: Robot, cams: &Cameras) -> Features {
        let seen = scene(world, agent);
        let find = |c: Class| seen.iter().find(|s| s.class == c).copied().expect("every class is in the scene");
        let front_of = |c: Class| {
            let s = find(c);
            cams.front.project(s.local, s.size).map(|p| normalise(p.u, p.v, cams.front.width, cams.front.height))
        };
        let bearing = |c: Class| {
            let l = find(c).local;
            Some(l.y.atan2(l.x))
        };
        let opp = Class::of_robot(opponent(agent));
        let ball = find(Class::Ball).local;
        Features {
            ball_front: front_of(Class::Ball),
            opponent_front: front_of(opp),
            ball_omni: Some((ball.y.atan2(ball.x), ball.norm())),
            opponent_omni: bearing(opp),
            receiver_left_omni: bearing(Class::ReceiverLeft),
            receiver_right_omni: bearing(Class::ReceiverRight),
        }
    }

    /// Angle from the ball to `other` on the omni image, wrapped to (-pi, pi]; 0 if either is
    /// not visible.
    pub fn angle_from_ball(&self, other: Option<f64>) -> f64 {
        match (self.ball_omni, other) {
            (Some((b, _)), Some(o)) => wrap_angle(o - b),
            _ => 0.0,
        }
    }
}

/// Perception of one agent's two cameras frame after frame: what [`Features::from_images`]
/// computes, with each camera's [`Segmenter`], so a frame that states where it changed since
/// the camera's previous one is scanned only where anything but plain field can be.
#[derive(Debug, Clone, Default)]
pub struct Perceiver {
    front: Segmenter,
    omni: Segmenter,
}

impl Perceiver {
    /// The features of one frame's front and omni images (the sizes of `cams`).
    pub fn features(&mut self, agent: Robot, cams: &Cameras, front: &rivals_contract::CameraFrame, omni: &rivals_contract::CameraFrame) -> Features {
        let fb = self.front.segment(front.image(), cams.front.width as usize, front.capture_ns, front.changes());
        let ob = self.omni.segment(omni.image(), cams.omni.size as usize, omni.capture_ns, omni.changes());
        Features::from_blobs(agent, cams, fb, ob)
    }

    /// Images segmented so far: (whole, only where they changed).
    pub fn counts(&self) -> (u64, u64) {
        let (f, o) = (self.front.counts(), self.omni.counts());
        (f.0 + o.0, f.1 + o.1)
    }
}
