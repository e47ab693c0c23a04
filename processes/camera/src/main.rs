//! `rivals-camera`: one camera ([`rivals_nodes::CameraNode`]) as a process. Reads a V4L2 device
//! (`--device`) or a directory of raw frames (`--dir`, the same decode path), and publishes
//! `camera/<agent>/<camera>`. Outside a run it records raw frames (`--record-raw DIR
//! --frames N`) or synthesizes an emulated robot's four cameras (`--synthesize DIR`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_capture::synth::{SynthOptions, synthesize};
use rivals_capture::v4l2::V4l2Options;
use rivals_capture::PixelFormat;
use rivals_contract::{Agent, CameraKind};
use rivals_nodes::{CameraInput, CameraSetup};
use rivals_vision::SceneConfig;

#[derive(Parser, Debug)]
#[command(about = "Rivals camera: a V4L2 camera or a directory of raw frames as a robot's camera")]
struct Args {
    /// Whose camera: passer or interceptor.
    #[arg(long, default_value = "passer")]
    agent: Agent,
    /// Which camera: front or omni.
    #[arg(long, default_value = "front")]
    camera: CameraKind,
    /// V4L2 device node (e.g. /dev/video0).
    #[arg(long, conflicts_with = "dir")]
    device: Option<PathBuf>,
    /// Directory of raw frames (camera.toml + frame-NNNNNN.yuyv|mjpg) instead of a device.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// An MCAP file of raw frames (what `--record-raw FILE.mcap` writes) instead of a device.
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    mcap: Option<PathBuf>,
    /// Play the directory or MCAP file in a loop.
    #[arg(long = "loop")]
    looped: bool,
    /// An emulated robot: play DIR/<agent>-<camera> (looped) with DIR's omni calibration,
    /// synthesizing DIR first if it is not there (the four cameras share it).
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    emulated: Option<PathBuf>,
    /// Device pixel format: yuyv or mjpeg.
    #[arg(long, value_parser = parse_format, default_value = "yuyv")]
    format: PixelFormat,
    /// Device capture width, px.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Device capture height, px.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Device frame rate.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Omni mirror calibration file (TOML; required for --camera omni).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Scene file: the camera models the frames are converted to (perception's).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Fail when no frame arrives within this many seconds.
    #[arg(long, default_value_t = 2.0)]
    timeout_s: f64,
    /// Store every raw frame here: a directory (--dir plays it) or FILE.mcap (--mcap plays it).
    #[arg(long)]
    record_raw: Option<PathBuf>,
    /// Frames to record with --record-raw outside a run, or to synthesize (--synthesize, --emulated).
    #[arg(long, default_value_t = 300)]
    frames: u64,
    /// Write an emulated robot's four cameras (raw frames of a simulated world) into this
    /// directory and exit.
    #[arg(long, conflicts_with_all = ["device", "dir"])]
    synthesize: Option<PathBuf>,
    /// Seed of --synthesize.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    runner: RunnerArgs,
}

fn parse_format(s: &str) -> Result<PixelFormat, String> {
    PixelFormat::parse(s).ok_or_else(|| format!("{s:?}: use yuyv or mjpeg"))
}

impl Args {
    fn setup(&self) -> anyhow::Result<CameraSetup> {
        let input = match (&self.device, &self.dir, &self.mcap, &self.emulated) {
            (Some(device), None, None, None) => CameraInput::Device(V4l2Options { device: device.clone(), format: self.format, width: self.width, height: self.height, fps: self.fps }),
            (None, Some(dir), None, None) => CameraInput::Dir { dir: dir.clone(), looped: self.looped },
            (None, None, Some(path), None) => CameraInput::Mcap { path: path.clone(), looped: self.looped },
            (None, None, None, Some(root)) => CameraInput::Emulated { root: root.clone(), frames: u32::try_from(self.frames)?, seed: self.seed },
            _ => bail!("give the camera: --device /dev/videoN, --dir DIR, --mcap FILE or --emulated DIR"),
        };
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0) {
            bail!("--timeout-s {}: must be a positive number of seconds", self.timeout_s);
        }
        let scene = SceneConfig::load(self.scene.as_deref())?;
        Ok(CameraSetup { agent: self.agent, camera: self.camera, input, calibration: self.calibration.clone(), scene, timeout: Duration::from_secs_f64(self.timeout_s), record_raw: self.record_raw.clone() })
    }

    /// The modes that need no run: synthesizing and recording raw frames.
    fn offline(&self) -> Option<anyhow::Result<String>> {
        if let Some(dir) = &self.synthesize {
            return Some((|| {
                let options = SynthOptions { frames: u32::try_from(self.frames)?, seed: self.seed, scene: SceneConfig::load(self.scene.as_deref())?, ..SynthOptions::default() };
                synthesize(dir, &options)?;
                Ok(format!("synthesized {} frames of 4 cameras into {}", options.frames, dir.display()))
            })());
        }
        let dir = self.record_raw.as_ref().filter(|_| std::env::var_os(rivals_bus::Settings::RUN_ID).is_none() && !self.runner.ports)?;
        Some((|| {
            let mut source = self.setup()?.source().open()?;
            let n = rivals_capture::record_raw(source.as_mut(), dir, self.frames, Duration::from_secs_f64(self.timeout_s))?;
            Ok(format!("recorded {n} raw frames of {} into {}", source.describe(), dir.display()))
        })())
    }
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if let Some(result) = args.offline() {
        return match result {
            Ok(line) => {
                println!("{line}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("rivals-camera: {e:#}");
                ExitCode::FAILURE
            }
        };
    }
    rivals_bus::runner::main(args.setup().and_then(|s| Ok(s.node()?)), &args.runner)
}
