//! Camera models and rendering of coloured objects into RGB buffers.
//!
//! * **Front camera**: a pinhole at `height` above the ground, pitched down by `pitch`, with a
//!   horizontal field of view `hfov`. Objects are drawn as anti-aliased discs at the projection
//!   of their ground position.
//! * **Omni-directional camera**: a top-down disc around the robot, forward = image up, left =
//!   image left; a point at distance d appears at radius `R * d / (d + d0)` (compressive, so the
//!   whole field fits).

use nalgebra::{IsometryMatrix3, Matrix3, Point3, Rotation3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use rivals_world::{Pose, Position, Robot, Vec2, World, WorldConfig};

/// RGB of the field.
pub const FIELD: [u8; 3] = [30, 110, 40];

/// The coloured object classes perception knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Class {
    /// The ball (orange).
    Ball = 0,
    /// The passer (magenta).
    Passer = 1,
    /// The interceptor (yellow).
    Interceptor = 2,
    /// The left receiver (blue).
    ReceiverLeft = 3,
    /// The right receiver (white).
    ReceiverRight = 4,
}

impl Class {
    /// All classes.
    pub const ALL: [Class; 5] = [Class::Ball, Class::Passer, Class::Interceptor, Class::ReceiverLeft, Class::ReceiverRight];

    /// The marker colour.
    pub fn colour(self) -> [u8; 3] {
        match self {
            Class::Ball => [255, 130, 0],
            Class::Passer => [200, 0, 200],
            Class::Interceptor => [240, 230, 0],
            Class::ReceiverLeft => [0, 60, 255],
            Class::ReceiverRight => [255, 255, 255],
        }
    }

    /// The class of a robot.
    pub fn of_robot(r: Robot) -> Class {
        match r {
            Robot::Passer => Class::Passer,
            Robot::Interceptor => Class::Interceptor,
            Robot::ReceiverLeft => Class::ReceiverLeft,
            Robot::ReceiverRight => Class::ReceiverRight,
        }
    }
}

/// Front camera model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrontCamera {
    /// Image width, px. Default 64.
    pub width: u16,
    /// Image height, px. Default 48.
    pub height: u16,
    /// Horizontal field of view, rad. Default 1.6 (about 92 degrees).
    pub hfov: f64,
    /// Mounting height, m. Default 0.2.
    pub mount_height: f64,
    /// Downward pitch, rad. Default 0.55.
    pub pitch: f64,
}

impl Default for FrontCamera {
    fn default() -> Self {
        FrontCamera { width: 64, height: 48, hfov: 1.6, mount_height: 0.2, pitch: 0.55 }
    }
}

/// Omni-directional camera model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OmniCamera {
    /// Image side, px (square). Default 128.
    pub size: u16,
    /// Distance at which an object appears at half the image radius, m. Default 0.8.
    pub half_radius_distance: f64,
}

impl Default for OmniCamera {
    fn default() -> Self {
        OmniCamera { size: 128, half_radius_distance: 0.8 }
    }
}

/// Where an object lands on an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Column (px, continuous, 0 = left edge).
    pub u: f64,
    /// Row (px, continuous, 0 = top edge).
    pub v: f64,
    /// Disc radius, px.
    pub radius: f64,
}

impl FrontCamera {
    fn focal(&self) -> f64 {
        self.width as f64 / 2.0 / (self.hfov / 2.0).tan()
    }

    /// The rigid transform from the robot's frame (x forward, y left, z up; origin on the
    /// ground below the lens) to the camera's (x right, y down, z along the optical axis).
    pub fn extrinsics(&self) -> IsometryMatrix3<f64> {
        let (s, c) = self.pitch.sin_cos();
        // Rows: the camera's axes in the robot's frame (right, image-down, optical axis).
        let rows = Matrix3::new(0.0, -1.0, 0.0, -s, 0.0, -c, c, 0.0, -s);
        let rotation = Rotation3::from_matrix_unchecked(rows);
        let lens = Vector3::new(0.0, 0.0, self.mount_height);
        IsometryMatrix3::from_parts(Translation3::from(-(rotation * lens)), rotation)
    }

    /// The pinhole's projection matrix (pixels from camera coordinates, homogeneous).
    pub fn intrinsics(&self) -> Matrix3<f64> {
        let f = self.focal();
        Matrix3::new(f, 0.0, self.width as f64 / 2.0, 0.0, f, self.height as f64 / 2.0, 0.0, 0.0, 1.0)
    }

    /// Projects a ground point given in the robot frame (forward, left) with physical radius
    /// `size`; `None` if it is behind the camera or its centre falls outside the image.
    pub fn project(&self, local: Vec2, size: f64) -> Option<Projection> {
        let in_camera = self.extrinsics().transform_point(&Point3::new(local.x, local.y, 0.0));
        let z = in_camera.z;
        if z < 0.05 {
            return None;
        }
        let pixel = self.intrinsics() * in_camera.coords;
        let (u, v) = (pixel.x / pixel.z, pixel.y / pixel.z);
        let inside = (0.0..self.width as f64).contains(&u) && (0.0..self.height as f64).contains(&v);
        inside.then_some(Projection { u, v, radius: (self.focal() * size / z).max(0.8) })
    }
}

impl OmniCamera {
    /// Image radius, px.
    pub fn radius(&self) -> f64 {
        self.size as f64 / 2.0
    }

    /// Projects a point given in the robot frame (forward, left) with physical radius `size`.
    pub fn project(&self, local: Vec2, size: f64) -> Projection {
        let d = local.norm();
        let bearing = local.y.atan2(local.x);
        let r = self.radius() * d / (d + self.half_radius_distance);
        let c = self.radius();
        // Apparent size shrinks with distance; at least ~1.5 px so the object stays detectable.
        let radius = (self.radius() * size / (d + self.half_radius_distance) * 1.5).max(1.5);
        Projection { u: c - r * bearing.sin(), v: c - r * bearing.cos(), radius }
    }

    /// Bearing (rad, counter-clockwise from forward) of an image point.
    pub fn bearing(&self, u: f64, v: f64) -> f64 {
        let c = self.radius();
        (c - u).atan2(c - v)
    }

    /// Distance (m) of an image point, inverting the radial mapping.
    pub fn distance(&self, u: f64, v: f64) -> f64 {
        let c = self.radius();
        let rho = ((u - c).hypot(v - c) / self.radius()).min(0.999);
        self.half_radius_distance * rho / (1.0 - rho)
    }
}

/// Robots wear a colour marker of this fraction of their body radius (a smaller marker is
/// clipped and occluded less often).
pub const MARKER_FRACTION: f64 = 0.5;

/// An object as a camera of `viewer` sees it: class, robot-frame position, physical radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    /// Colour class.
    pub class: Class,
    /// (forward, left) in the viewer's frame, m.
    pub local: Vec2,
    /// Physical radius, m.
    pub size: f64,
}

/// The objects around `viewer` (every robot but itself, and the ball), farthest first.
pub fn scene(world: &World, viewer: Robot) -> Vec<Seen> {
    scene_at(world.poses(), world.ball(), world.config(), viewer)
}

/// [`scene`] of a world given by its robots' poses (in [`Robot`] order) and its ball: what a
/// renderer that is told the ground truth, not handed the world, draws.
pub fn scene_at(poses: &[Pose; 4], ball: Position, config: &WorldConfig, viewer: Robot) -> Vec<Seen> {
    let me = poses[viewer as usize];
    let mut seen: Vec<Seen> = [Robot::Passer, Robot::Interceptor, Robot::ReceiverLeft, Robot::ReceiverRight]
        .into_iter()
        .filter(|r| *r != viewer)
        .map(|r| Seen { class: Class::of_robot(r), local: me.to_local(poses[r as usize].p), size: config.robot_radius * MARKER_FRACTION })
        .collect();
    seen.push(Seen { class: Class::Ball, local: me.to_local(ball), size: config.ball_radius });
    seen.sort_by(|a, b| b.local.norm().total_cmp(&a.local.norm()));
    seen
}

fn fill_field(image: &mut [u8]) {
    for px in image.chunks_exact_mut(3) {
        px.copy_from_slice(&FIELD);
    }
}

/// A pixel box, `x0..x1` by `y0..y1`.
type PixelBox = (usize, usize, usize, usize);

/// What a render drew over the plain field: the pixel boxes of its discs. Filling them with the
/// field again restores the plain field, so a later render into the same image need only
/// redraw where discs were and are ([`render_front_over`], [`render_omni_over`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Drawn(Vec<PixelBox>);

impl Drawn {
    /// The pixel boxes drawn, each `(x0, x1, y0, y1)`: columns `x0..x1` by rows `y0..y1`.
    /// Outside them the image is the plain field, so two renders of a camera differ only
    /// inside the boxes of either.
    pub fn boxes(&self) -> &[(usize, usize, usize, usize)] {
        &self.0
    }

    /// Where a frame that drew this may differ from one that drew `before`: both renders'
    /// boxes, as a camera frame states them ([`rivals_contract::CameraFrame::set_changed`]).
    pub fn changed_since(&self, before: &Drawn) -> Vec<rivals_contract::PixelBox> {
        let to_wire = |&(x0, x1, y0, y1): &(usize, usize, usize, usize)| {
            let c = |v: usize| u16::try_from(v).unwrap_or(u16::MAX);
            rivals_contract::PixelBox { x0: c(x0), x1: c(x1), y0: c(y0), y1: c(y1) }
        };
        before.boxes().iter().chain(self.boxes()).map(to_wire).collect()
    }
}

/// Draws an anti-aliased disc (coverage-weighted blend with what is below); returns the box of
/// pixels it may have changed.
fn disc(image: &mut [u8], width: usize, height: usize, p: Projection, colour: [u8; 3]) -> PixelBox {
    let (x0, x1) = ((p.u - p.radius - 1.0).floor().max(0.0) as usize, ((p.u + p.radius + 1.0).ceil() as usize).min(width));
    let (y0, y1) = ((p.v - p.radius - 1.0).floor().max(0.0) as usize, ((p.v + p.radius + 1.0).ceil() as usize).min(height));
    // Squared-distance bounds, with a margin far above hypot's error: outside `outer2` a pixel
    // has no coverage, inside `inner2` full coverage (`a` = 1 blends to the colour exactly), so
    // only the rim needs the distance. The rim takes the square root of the squared distance
    // already at hand: glibc's `hypot` cost the renderer a fifth of its time (the main job's
    // render step 4.5 -> 3.5 us), and the bytes stay those of the `hypot` test (checked on
    // 20 000 random discs, rim cases included).
    let outer2 = ((p.radius + 0.5) * (1.0 + 1e-9)).powi(2);
    // (Full coverage is taken from the bound only for radii above 1 px, where the margin is
    // many orders above the rounding of `radius + 0.5 - d`.)
    let inner2 = if p.radius > 1.0 { ((p.radius - 0.5) * (1.0 - 1e-9)).powi(2) } else { -1.0 };
    for y in y0..y1 {
        for x in x0..x1 {
            let (dx, dy) = (x as f64 + 0.5 - p.u, y as f64 + 0.5 - p.v);
            let d2 = dx * dx + dy * dy;
            if d2 > outer2 {
                continue;
            }
            if d2 < inner2 {
                let i = (y * width + x) * 3;
                image[i..i + 3].copy_from_slice(&colour);
                continue;
            }
            let d = d2.sqrt();
            let a = (p.radius + 0.5 - d).clamp(0.0, 1.0);
            if a > 0.0 {
                let i = (y * width + x) * 3;
                for k in 0..3 {
                    let below = image[i + k] as f64;
                    image[i + k] = (below + a * (colour[k] as f64 - below)).round() as u8;
                }
            }
        }
    }
    (x0, x1.max(x0), y0, y1.max(y0))
}

/// The plain field in the image: everywhere (`previous` = `None`: the image holds anything),
/// or only in the boxes an earlier render into this image drew.
fn clear(image: &mut [u8], width: usize, previous: Option<&Drawn>) {
    match previous {
        None => fill_field(image),
        Some(Drawn(boxes)) => {
            for &(x0, x1, y0, y1) in boxes {
                for y in y0..y1 {
                    fill_field(&mut image[(y * width + x0) * 3..(y * width + x1) * 3]);
                }
            }
        }
    }
}

/// Renders `viewer`'s front camera into `image` (RGB8, `width * height * 3` bytes), in place.
pub fn render_front(cam: &FrontCamera, objects: &[Seen], image: &mut [u8]) {
    render_front_over(cam, objects, image, None);
}

/// [`render_front`] into an image that holds an earlier render of this camera, which drew
/// `previous` (`None`: the image holds anything): the same bytes, written only where discs
/// were or are. Returns what this render drew.
pub fn render_front_over(cam: &FrontCamera, objects: &[Seen], image: &mut [u8], previous: Option<&Drawn>) -> Drawn {
    let (w, h) = (cam.width as usize, cam.height as usize);
    debug_assert_eq!(image.len(), w * h * 3);
    clear(image, w, previous);
    Drawn(objects.iter().filter_map(|o| cam.project(o.local, o.size).map(|p| disc(image, w, h, p, o.class.colour()))).collect())
}

/// Renders `viewer`'s omni camera into `image` (RGB8, `size * size * 3` bytes), in place.
pub fn render_omni(cam: &OmniCamera, objects: &[Seen], image: &mut [u8]) {
    render_omni_over(cam, objects, image, None);
}

/// [`render_omni`] over an earlier render of this camera (see [`render_front_over`]).
pub fn render_omni_over(cam: &OmniCamera, objects: &[Seen], image: &mut [u8], previous: Option<&Drawn>) -> Drawn {
    let s = cam.size as usize;
    debug_assert_eq!(image.len(), s * s * 3);
    clear(image, s, previous);
    Drawn(objects.iter().map(|o| disc(image, s, s, cam.project(o.local, o.size), o.class.colour())).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pinhole written out by hand: depth along the pitched optical axis, then similar
    /// triangles. The nalgebra model must agree with it everywhere in view.
    fn closed_form(cam: &FrontCamera, local: Vec2) -> Option<(f64, f64)> {
        let (s, c) = cam.pitch.sin_cos();
        let z = local.x * c + cam.mount_height * s;
        let down = cam.mount_height * c - local.x * s;
        let f = cam.focal();
        (z >= 0.05).then(|| (cam.width as f64 / 2.0 - f * local.y / z, cam.height as f64 / 2.0 + f * down / z))
    }

    /// Rendering over an earlier render of the same camera gives the bytes of a full render,
    /// whatever earlier render each image holds (images reused out of order, as a publisher's
    /// slots are), with discs near the edges and leaving the view.
    #[test]
    fn a_render_over_an_earlier_one_equals_a_full_render() {
        let (front, omni) = (FrontCamera::default(), OmniCamera::default());
        let classes = [Class::Ball, Class::Passer, Class::Interceptor, Class::ReceiverLeft];
        let scene_at = |t: usize| -> Vec<Seen> {
            (0..4)
                .map(|k| {
                    let a = 0.37 * t as f64 + 1.7 * k as f64;
                    Seen { class: classes[k], local: Vec2::new(0.2 + 1.4 * (a.sin() + 1.0), 1.6 * (1.3 * a).cos()), size: 0.02 + 0.03 * k as f64 }
                })
                .take(1 + t % 4)
                .collect()
        };
        let fs = front.width as usize * front.height as usize * 3;
        let os = omni.size as usize * omni.size as usize * 3;
        // A publisher's reused slot: its front image and what was drawn there, its omni likewise.
        type Slot = (Vec<u8>, Option<Drawn>, Vec<u8>, Option<Drawn>);
        let mut slots: Vec<Slot> = (0..3).map(|_| (vec![7u8; fs], None, vec![9u8; os], None)).collect();
        let (mut full_front, mut full_omni) = (vec![0u8; fs], vec![0u8; os]);
        for t in 0..200 {
            let seen = scene_at(t);
            let slot = &mut slots[(t * 7 + t / 3) % 3];
            slot.1 = Some(render_front_over(&front, &seen, &mut slot.0, slot.1.as_ref()));
            slot.3 = Some(render_omni_over(&omni, &seen, &mut slot.2, slot.3.as_ref()));
            render_front(&front, &seen, &mut full_front);
            render_omni(&omni, &seen, &mut full_omni);
            assert!(slot.0 == full_front && slot.2 == full_omni, "scene {t}: the render over an earlier one differs");
        }
    }

    /// Two renders of a camera differ only inside the boxes either drew (what the simulator
    /// states in each frame for a recorder, [`Drawn::boxes`]): every pixel outside them is the
    /// same in both.
    #[test]
    fn renders_differ_only_where_either_drew() {
        let (front, omni) = (FrontCamera::default(), OmniCamera::default());
        let classes = [Class::Ball, Class::Passer, Class::Interceptor, Class::ReceiverLeft];
        let scene_at = |t: usize| -> Vec<Seen> {
            (0..4)
                .map(|k| Seen { class: classes[k], local: Vec2::new(0.1 + 0.013 * (t * (k + 1)) as f64 % 3.0, 1.5 - 0.021 * (t * (k + 2)) as f64 % 3.0), size: 0.03 + 0.02 * k as f64 })
                .take(1 + t % 4)
                .collect()
        };
        let check = |w: usize, h: usize, render: &dyn Fn(&[Seen], &mut [u8]) -> Drawn| {
            let (mut before, mut now) = (vec![0u8; w * h * 3], vec![0u8; w * h * 3]);
            let mut drawn_before = render(&scene_at(0), &mut before);
            for t in 1..120 {
                let drawn = render(&scene_at(t), &mut now);
                let inside = |x: usize, y: usize| drawn.boxes().iter().chain(drawn_before.boxes()).any(|&(x0, x1, y0, y1)| (x0..x1).contains(&x) && (y0..y1).contains(&y));
                for y in 0..h {
                    for x in 0..w {
                        let i = (y * w + x) * 3;
                        assert!(inside(x, y) || before[i..i + 3] == now[i..i + 3], "scene {t}: pixel ({x}, {y}) changed outside the boxes drawn");
                    }
                }
                std::mem::swap(&mut before, &mut now);
                drawn_before = drawn;
            }
        };
        check(front.width as usize, front.height as usize, &|seen, image| render_front_over(&front, seen, image, None));
        let s = omni.size as usize;
        check(s, s, &|seen, image| render_omni_over(&omni, seen, image, None));
    }

    /// The disc as first written: the exact distance of every pixel in the box.
    fn disc_exact(image: &mut [u8], width: usize, height: usize, p: Projection, colour: [u8; 3]) -> PixelBox {
        let (x0, x1) = ((p.u - p.radius - 1.0).floor().max(0.0) as usize, ((p.u + p.radius + 1.0).ceil() as usize).min(width));
        let (y0, y1) = ((p.v - p.radius - 1.0).floor().max(0.0) as usize, ((p.v + p.radius + 1.0).ceil() as usize).min(height));
        for y in y0..y1 {
            for x in x0..x1 {
                let d = (x as f64 + 0.5 - p.u).hypot(y as f64 + 0.5 - p.v);
                let a = (p.radius + 0.5 - d).clamp(0.0, 1.0);
                if a > 0.0 {
                    let i = (y * width + x) * 3;
                    for k in 0..3 {
                        let below = image[i + k] as f64;
                        image[i + k] = (below + a * (colour[k] as f64 - below)).round() as u8;
                    }
                }
            }
        }
        (x0, x1.max(x0), y0, y1.max(y0))
    }

    /// The disc's squared-distance shortcuts change no byte: random centres (some off the
    /// image), radii from below a pixel to wider than the image (many on the 0.5 px and 1 px
    /// edges of the shortcuts, and radii that put pixel centres exactly on the rim), over a
    /// random background.
    #[test]
    fn a_disc_draws_the_bytes_of_the_exact_distance_test() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (w, h) = (40usize, 30usize);
        for case in 0..20_000 {
            let radius = match case % 4 {
                0 => rng.random_range(0.0..3.0),
                1 => [0.5, 1.0, 1.5, 2.0, 0.5 + 1e-12, 1.0 + 1e-12, 2.5][rng.random_range(0..7)],
                2 => rng.random_range(3.0..60.0),
                _ => rng.random_range(0..40) as f64 * 0.25,
            };
            let centre = |n: usize, rng: &mut rand_chacha::ChaCha8Rng| if case % 8 == 3 { rng.random_range(0..n) as f64 + 0.5 } else { rng.random_range(-5.0..n as f64 + 5.0) };
            let p = Projection { u: centre(w, &mut rng), v: centre(h, &mut rng), radius };
            let colour = [rng.random(), rng.random(), rng.random()];
            let background: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
            let (mut fast, mut exact) = (background.clone(), background);
            let boxes = (disc(&mut fast, w, h, p, colour), disc_exact(&mut exact, w, h, p, colour));
            assert!(fast == exact && boxes.0 == boxes.1, "case {case}: {p:?} drew other bytes than the exact test");
        }
    }

    #[test]
    fn the_front_camera_projects_like_a_pitched_pinhole() {
        let cam = FrontCamera::default();
        let mut seen = 0;
        for i in 0..40 {
            for j in -20..20 {
                let local = Vec2::new(0.05 * i as f64, 0.05 * j as f64);
                match (cam.project(local, 0.02), closed_form(&cam, local)) {
                    (Some(p), Some((u, v))) => {
                        assert!((p.u - u).abs() < 1e-9 && (p.v - v).abs() < 1e-9, "{local:?}: {p:?} vs ({u}, {v})");
                        seen += 1;
                    }
                    (None, Some((u, v))) => assert!(!(0.0..64.0).contains(&u) || !(0.0..48.0).contains(&v), "{local:?} is in view at ({u}, {v})"),
                    (Some(p), None) => panic!("{local:?} is behind the camera but projects to {p:?}"),
                    (None, None) => {}
                }
            }
        }
        assert!(seen > 100, "only {seen} points in view");
        let ahead = cam.project(Vec2::new(1.0, 0.0), 0.02).expect("a point ahead is in view");
        assert!((ahead.u - 32.0).abs() < 1e-9, "straight ahead is the middle column: {ahead:?}");
    }
}
