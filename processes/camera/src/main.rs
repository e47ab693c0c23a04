//! `rivals-camera`: one camera ([`rivals_nodes::CameraNode`]) as a process. Reads a V4L2 device
//! (`--device`) or a directory of raw frames (`--dir`, the same decode path), and publishes
//! `camera/<agent>/<camera>`. Outside a run it records raw frames (`--record-raw DIR
//! --frames N`) or synthesizes an emulated robot's four cameras (`--synthesize DIR`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::Parser;
use rivals_bus::RunnerArgs;
use rivals_capture::synth::{CALIBRATION_FILE, SynthOptions, camera_dir, synthesize};
use rivals_capture::v4l2::V4l2Options;
use rivals_capture::{Geometry, PixelFormat, SourceSpec};
use rivals_contract::{Agent, CameraKind};
use rivals_nodes::{CameraNode, CameraOptions, GeometrySpec};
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
    /// Play the directory in a loop.
    #[arg(long = "loop", requires = "dir")]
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
    /// Store every raw frame in this directory (a directory --dir can play).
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

fn build(args: &Args) -> anyhow::Result<CameraNode> {
    let scene = SceneConfig::load(args.scene.as_deref())?;
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0) {
        bail!("--timeout-s {}: must be a positive number of seconds", args.timeout_s);
    }
    let spec = match (&args.device, &args.dir, &args.emulated) {
        (Some(device), None, None) => SourceSpec::V4l2(V4l2Options { device: device.clone(), format: args.format, width: args.width, height: args.height, fps: args.fps }),
        (None, Some(dir), None) => SourceSpec::Dir { dir: dir.clone(), looped: args.looped },
        (None, None, Some(root)) => SourceSpec::Dir { dir: camera_dir(root, args.agent, args.camera), looped: true },
        _ => bail!("give the camera: --device /dev/videoN, --dir DIR or --emulated DIR"),
    };
    let calibration = args.calibration.clone().or_else(|| args.emulated.as_ref().map(|root| root.join(CALIBRATION_FILE)));
    let geometry = match args.camera {
        CameraKind::Front => GeometrySpec::Ready(Geometry::Resize { width: scene.cameras.front.width, height: scene.cameras.front.height }),
        CameraKind::Omni => {
            let calibration = calibration.context("--camera omni needs --calibration FILE (the mirror's centre, radii and radius-to-distance table)")?;
            GeometrySpec::Omni { camera: scene.cameras.omni.clone(), calibration }
        }
    };
    let synthesize = args.emulated.as_ref().map(|root| (root.clone(), SynthOptions { frames: u32::try_from(args.frames).unwrap_or(u32::MAX), seed: args.seed, scene: scene.clone(), ..SynthOptions::default() }));
    let options = CameraOptions { agent: args.agent, camera: args.camera, timeout: Duration::from_secs_f64(args.timeout_s), record_raw: args.record_raw.clone(), synthesize };
    Ok(CameraNode::new(options, spec, geometry))
}

/// The modes that need no run: synthesizing and recording raw frames.
fn offline(args: &Args) -> Option<anyhow::Result<String>> {
    if let Some(dir) = &args.synthesize {
        let frames = u32::try_from(args.frames).unwrap_or(u32::MAX);
        let options = SynthOptions { frames, seed: args.seed, scene: match SceneConfig::load(args.scene.as_deref()) { Ok(s) => s, Err(e) => return Some(Err(e.into())) }, ..SynthOptions::default() };
        return Some(synthesize(dir, &options).map(|_| format!("synthesized {frames} frames of 4 cameras into {}", dir.display())).map_err(Into::into));
    }
    let dir = args.record_raw.as_ref().filter(|_| std::env::var_os(rivals_bus::Settings::RUN_ID).is_none() && !args.runner.ports)?;
    Some((|| {
        let node_spec = match (&args.device, &args.dir) {
            (Some(device), None) => SourceSpec::V4l2(V4l2Options { device: device.clone(), format: args.format, width: args.width, height: args.height, fps: args.fps }),
            (None, Some(d)) => SourceSpec::Dir { dir: d.clone(), looped: false },
            _ => bail!("give the camera: --device /dev/videoN or --dir DIR"),
        };
        let mut source = node_spec.open()?;
        let n = rivals_capture::record_raw(source.as_mut(), dir, args.frames, Duration::from_secs_f64(args.timeout_s))?;
        Ok(format!("recorded {n} raw frames of {} into {}", source.describe(), dir.display()))
    })())
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if let Some(result) = offline(&args) {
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
    rivals_bus::runner::main(build(&args), &args.runner)
}
