//! The camera process's arguments ([`CameraArgs`]): which camera, where its frames come from,
//! and the two modes that need no run (synthesizing an emulated robot's frames, recording a
//! device's raw frames). `rivals-camera` parses them and hands the node to the runner.

use std::path::PathBuf;
use std::time::Duration;

use rivals_capture::PixelFormat;
use rivals_capture::synth::{SynthOptions, synthesize};
use rivals_capture::v4l2::V4l2Options;
use rivals_contract::{Agent, CameraKind};
use rivals_node::NodeError;
use rivals_vision::SceneConfig;

use crate::camera::{CameraInput, CameraNode, CameraSetup};

/// Everything `rivals-camera` takes besides the runner's arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct CameraArgs {
    /// Whose camera: passer or interceptor.
    #[arg(long, default_value = "passer")]
    pub agent: Agent,
    /// Which camera: front or omni.
    #[arg(long, default_value = "front")]
    pub camera: CameraKind,
    /// V4L2 device node (e.g. /dev/video0).
    #[arg(long, conflicts_with = "dir")]
    pub device: Option<PathBuf>,
    /// Directory of raw frames (camera.toml + frame-NNNNNN.yuyv|mjpg) instead of a device.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// An MCAP file of raw frames (what `--record-raw FILE.mcap` writes) instead of a device.
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    pub mcap: Option<PathBuf>,
    /// Play the directory or MCAP file in a loop.
    #[arg(long = "loop")]
    pub looped: bool,
    /// An emulated robot: play DIR/<agent>-<camera> (looped) with DIR's omni calibration,
    /// synthesizing DIR first if it is not there (the four cameras share it).
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    pub emulated: Option<PathBuf>,
    /// Device pixel format: yuyv or mjpeg.
    #[arg(long, value_parser = parse_format, default_value = "yuyv")]
    pub format: PixelFormat,
    /// Device capture width, px.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Device capture height, px.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Device frame rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Omni mirror calibration file (TOML; required for --camera omni).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Scene file: the camera models the frames are converted to (perception's).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Fail when no frame arrives within this many seconds.
    #[arg(long, default_value_t = 2.0)]
    pub timeout_s: f64,
    /// Store every raw frame here: a directory (--dir plays it) or FILE.mcap (--mcap plays it).
    #[arg(long)]
    pub record_raw: Option<PathBuf>,
    /// Frames to record with --record-raw outside a run, or to synthesize (--synthesize, --emulated).
    #[arg(long, default_value_t = 300)]
    pub frames: u64,
    /// Write an emulated robot's four cameras (raw frames of a simulated world) into this
    /// directory and exit.
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    pub synthesize: Option<PathBuf>,
    /// Seed of --synthesize.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn parse_format(s: &str) -> Result<PixelFormat, String> {
    PixelFormat::parse(s).ok_or_else(|| format!("{s:?}: use yuyv or mjpeg"))
}

fn frames_u32(frames: u64) -> Result<u32, NodeError> {
    u32::try_from(frames).map_err(|_| NodeError::logic(format!("--frames {frames}: at most {}", u32::MAX)))
}

fn scene(path: Option<&std::path::Path>) -> Result<SceneConfig, NodeError> {
    SceneConfig::load(path).map_err(NodeError::logic)
}

impl CameraArgs {
    /// The camera these arguments describe (the input must be exactly one of `--device`,
    /// `--dir`, `--mcap`, `--emulated`).
    pub fn setup(&self) -> Result<CameraSetup, NodeError> {
        let input = match (&self.device, &self.dir, &self.mcap, &self.emulated) {
            (Some(device), None, None, None) => CameraInput::Device(V4l2Options { device: device.clone(), format: self.format, width: self.width, height: self.height, fps: self.fps }),
            (None, Some(dir), None, None) => CameraInput::Dir { dir: dir.clone(), looped: self.looped },
            (None, None, Some(path), None) => CameraInput::Mcap { path: path.clone(), looped: self.looped },
            (None, None, None, Some(root)) => CameraInput::Emulated { root: root.clone(), frames: frames_u32(self.frames)?, seed: self.seed },
            _ => return Err(NodeError::logic("give the camera: --device /dev/videoN, --dir DIR, --mcap FILE or --emulated DIR")),
        };
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0) {
            return Err(NodeError::logic(format!("--timeout-s {}: must be a positive number of seconds", self.timeout_s)));
        }
        Ok(CameraSetup {
            agent: self.agent,
            camera: self.camera,
            input,
            calibration: self.calibration.clone(),
            scene: scene(self.scene.as_deref())?,
            timeout: Duration::from_secs_f64(self.timeout_s),
            record_raw: self.record_raw.clone(),
        })
    }

    /// The camera node.
    pub fn node(&self) -> Result<CameraNode, NodeError> {
        self.setup()?.node()
    }

    /// The modes that need no run, if one is asked for: `--synthesize`, and `--record-raw`
    /// when not `in_run`. Returns the line to print.
    pub fn offline(&self, in_run: bool) -> Option<Result<String, NodeError>> {
        if let Some(dir) = &self.synthesize {
            return Some((|| {
                let options = SynthOptions { frames: frames_u32(self.frames)?, seed: self.seed, scene: scene(self.scene.as_deref())?, ..SynthOptions::default() };
                synthesize(dir, &options).map_err(NodeError::logic)?;
                Ok(format!("synthesized {} frames of 4 cameras into {}", options.frames, dir.display()))
            })());
        }
        let dir = self.record_raw.as_ref().filter(|_| !in_run)?;
        Some((|| {
            let mut source = self.setup()?.source().open().map_err(NodeError::logic)?;
            let n = rivals_capture::record_raw(source.as_mut(), dir, self.frames, Duration::from_secs_f64(self.timeout_s)).map_err(NodeError::logic)?;
            Ok(format!("recorded {n} raw frames of {} into {}", source.describe(), dir.display()))
        })())
    }
}
