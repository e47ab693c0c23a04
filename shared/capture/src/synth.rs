//! Synthetic raw camera frames: the simulator's world rendered by each robot's cameras and
//! stored as a real camera would deliver them. The front camera's image is enlarged to a
//! camera-like size; the omni image is warped into a mirror image through
//! [`OmniCalibration::synthetic`], so the camera node's unwarp is exercised end to end. This is
//! the emulated robot's camera ([`crate::DirSource`] plays it) and the fixture of the tests.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rivals_contract::{Agent, CameraKind};
use rivals_vision::{OmniCamera, SceneConfig, render_front, render_omni, robot, scene};
use rivals_world::{World, primitive_action};

use crate::convert::encode_yuyv;
use crate::{CaptureError, OmniCalibration, PixelFormat, RawDirWriter, StreamFormat, mjpeg};

/// What to synthesize.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    /// Frames per camera.
    pub frames: u32,
    /// Seed of the world and the random motions.
    pub seed: u64,
    /// The scene (its camera models are the canonical images).
    pub scene: SceneConfig,
    /// Format of the front cameras' frames.
    pub front_format: PixelFormat,
    /// Format of the omni cameras' frames.
    pub omni_format: PixelFormat,
    /// Raw front image size, px.
    pub front_size: (u32, u32),
    /// Frame rate written into `camera.toml`.
    pub fps: f64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions { frames: 90, seed: 1, scene: SceneConfig::default(), front_format: PixelFormat::Yuyv, omni_format: PixelFormat::Mjpeg, front_size: (320, 240), fps: 30.0 }
    }
}

/// Raw omni images are this size, px (the synthetic calibration's).
pub const OMNI_RAW_SIZE: (u32, u32) = (320, 240);

/// The file of the mirror calibration in a synthesized directory.
pub const CALIBRATION_FILE: &str = "omni-calibration.toml";

/// The directory of one camera's frames inside a synthesized directory.
pub fn camera_dir(root: &Path, agent: Agent, camera: CameraKind) -> PathBuf {
    root.join(format!("{}-{}", agent.name(), camera.name()))
}

/// Writes `frames` raw frames of each of the four cameras under `root` (one directory per
/// camera, see [`camera_dir`]) and the omni calibration ([`CALIBRATION_FILE`]).
pub fn synthesize(root: &Path, options: &SynthOptions) -> Result<(), CaptureError> {
    synthesize_with(root, options, |_, _, _, _| {})
}

/// [`synthesize`], also handing every canonical image (what the simulator would publish) to
/// `canonical_image(frame, agent, camera, rgb)`: the reference a round trip is checked against.
pub fn synthesize_with(root: &Path, options: &SynthOptions, mut canonical_image: impl FnMut(u32, Agent, CameraKind, &[u8])) -> Result<(), CaptureError> {
    let cams = &options.scene.cameras;
    let calibration = OmniCalibration::synthetic();
    calibration.save(&root.join(CALIBRATION_FILE)).or_else(|_| {
        std::fs::create_dir_all(root).map_err(|e| CaptureError::io(root, e))?;
        calibration.save(&root.join(CALIBRATION_FILE))
    })?;
    let (fw, fh) = options.front_size;
    let mut writers = Vec::new();
    for agent in Agent::ALL {
        for camera in CameraKind::ALL {
            let (format, (width, height)) = match camera {
                CameraKind::Front => (options.front_format, (fw, fh)),
                CameraKind::Omni => (options.omni_format, OMNI_RAW_SIZE),
            };
            let stream = StreamFormat { format, width, height, stride: 0, fps: options.fps };
            writers.push((*agent, *camera, stream, RawDirWriter::create(&camera_dir(root, *agent, *camera), stream)?));
        }
    }
    let mut world = World::new(options.scene.world.clone(), options.seed).map_err(|e| CaptureError::Unsupported(format!("world: {e}")))?;
    world.start_trial();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
    let mut actions = [0u32; 2];
    let mut canonical = Vec::new();
    for frame in 0..options.frames {
        for (agent, camera, stream, writer) in &mut writers {
            let seen = scene(&world, robot(*agent));
            let (cw, ch) = match camera {
                CameraKind::Front => (cams.front.width as u32, cams.front.height as u32),
                CameraKind::Omni => (cams.omni.size as u32, cams.omni.size as u32),
            };
            canonical.clear();
            canonical.resize((cw * ch * 3) as usize, 0);
            match camera {
                CameraKind::Front => render_front(&cams.front, &seen, &mut canonical),
                CameraKind::Omni => render_omni(&cams.omni, &seen, &mut canonical),
            }
            canonical_image(frame, *agent, *camera, &canonical);
            let rgb = match camera {
                CameraKind::Front => enlarge(&canonical, (cw, ch), (stream.width, stream.height)),
                CameraKind::Omni => to_mirror(&canonical, &cams.omni, &calibration, (stream.width, stream.height)),
            };
            let raw = match stream.format {
                PixelFormat::Yuyv => encode_yuyv(&rgb, stream.width as usize, stream.height as usize),
                PixelFormat::Mjpeg => mjpeg::encode(&rgb, stream.width as u16, stream.height as u16, 92).map_err(|e| CaptureError::Unsupported(e.0))?,
            };
            writer.write(&raw)?;
        }
        if frame % 10 == 0 {
            actions = [rng.random_range(0..27), rng.random_range(0..27)];
        }
        let velocity = |a: u32| {
            let [x, y, w] = primitive_action(a);
            [x * 0.3, y * 0.3, w * 1.0]
        };
        if world.step(velocity(actions[0]), velocity(actions[1])).outcome.is_some() {
            world.start_trial();
        }
    }
    Ok(())
}

/// Nearest-neighbour enlargement of an RGB image.
fn enlarge(src: &[u8], from: (u32, u32), to: (u32, u32)) -> Vec<u8> {
    let mut out = Vec::with_capacity((to.0 * to.1 * 3) as usize);
    for y in 0..to.1 {
        let sy = (y as u64 * from.1 as u64 / to.1 as u64) as usize;
        for x in 0..to.0 {
            let sx = (x as u64 * from.0 as u64 / to.0 as u64) as usize;
            let i = (sy * from.0 as usize + sx) * 3;
            out.extend_from_slice(&src[i..i + 3]);
        }
    }
    out
}

/// The mirror image a calibrated omni camera would see of the canonical disc `src`.
fn to_mirror(src: &[u8], omni: &OmniCamera, calibration: &OmniCalibration, to: (u32, u32)) -> Vec<u8> {
    let mut out = vec![0u8; (to.0 * to.1 * 3) as usize];
    let c = omni.radius();
    for y in 0..to.1 {
        for x in 0..to.0 {
            let Some((d, bearing)) = calibration.ground_point(x as f64 + 0.5, y as f64 + 0.5) else { continue };
            let rho = d / (d + omni.half_radius_distance);
            let (u, v) = (c - rho * c * bearing.sin(), c - rho * c * bearing.cos());
            let (u, v) = (u.floor() as i64, v.floor() as i64);
            if u < 0 || v < 0 || u >= omni.size as i64 || v >= omni.size as i64 {
                continue;
            }
            let i = (v as usize * omni.size as usize + u as usize) * 3;
            let o = ((y * to.0 + x) * 3) as usize;
            out[o..o + 3].copy_from_slice(&src[i..i + 3]);
        }
    }
    out
}

/// The marker a complete synthesized directory holds.
const COMPLETE: &str = "complete";

/// Synthesizes `root` unless a complete one is there; safe when several processes (the four
/// cameras of one emulated robot) call it at once: one synthesizes under an exclusive lock
/// (`flock` on `<root>.lock`), the others wait on the lock and then find it done. Returns
/// true if this call synthesized it.
pub fn ensure(root: &Path, options: &SynthOptions) -> Result<bool, CaptureError> {
    use std::os::fd::AsRawFd;
    if root.join(COMPLETE).exists() {
        return Ok(false);
    }
    let parent = root.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| CaptureError::io(parent, e))?;
    let lock_path = PathBuf::from(format!("{}.lock", root.display()));
    let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(|e| CaptureError::io(&lock_path, e))?;
    // SAFETY: flock on a descriptor we own; released when `lock` is closed.
    if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) } != 0 {
        return Err(CaptureError::io(&lock_path, std::io::Error::last_os_error()));
    }
    if root.join(COMPLETE).exists() {
        return Ok(false);
    }
    if root.exists() {
        std::fs::remove_dir_all(root).map_err(|e| CaptureError::io(root, e))?;
    }
    synthesize(root, options)?;
    std::fs::write(root.join(COMPLETE), b"").map_err(|e| CaptureError::io(root, e))?;
    Ok(true)
}
