//! A real camera as a source node: raw frames from a [`FrameSource`] (a V4L2 device or a
//! directory of raw frames, the same decode path) are converted straight into the loaned
//! [`CameraFrame`] (decode + resize, or the omni mirror's unwarp), one write per frame.
//!
//! Frame numbers: in lockstep a camera counts its frames, and its barrier on its agent's
//! percept holds it until perception has used the frame (a file source then never outruns the
//! graph). In realtime a frame's number is its capture time's period since the run's epoch,
//! the same in every camera process, so a robot's front and omni frames of one instant pair up
//! in perception; a late percept is a deadline miss.

use std::path::PathBuf;
use std::time::Duration;

use rivals_capture::{Converter, FrameSource, Geometry, Next, RawSink, SourceSpec};
use rivals_contract::{Agent, CameraFrame, CameraFrameMeta, CameraKind, Percept, TrialEvent, TrialEventKind, topics};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Kind, Node, NodeError, Output, Ports, Settings};

/// How a camera node runs.
#[derive(Debug, Clone)]
pub struct CameraOptions {
    /// Whose camera.
    pub agent: Agent,
    /// Which of its cameras.
    pub camera: CameraKind,
    /// A frame must arrive within this long, else the node fails (a silent camera is reported,
    /// not waited on forever).
    pub timeout: Duration,
    /// Also store every raw frame here (`--record-raw`: a directory, or a file ending in `.mcap`).
    pub record_raw: Option<PathBuf>,
    /// An emulated robot: synthesize its raw frames into this directory first, unless there
    /// (see [`rivals_capture::synth::ensure`]).
    pub synthesize: Option<(PathBuf, rivals_capture::synth::SynthOptions)>,
}

/// The output geometry, or where its calibration will be read when the node starts.
#[derive(Debug, Clone)]
pub enum GeometrySpec {
    /// Known now.
    Ready(Geometry),
    /// The omni unwarp, with the mirror calibration in a file.
    Omni {
        /// The canonical omni camera.
        camera: rivals_vision::OmniCamera,
        /// The calibration file.
        calibration: PathBuf,
    },
}

/// Where a camera process's frames come from, as its command line says.
#[derive(Debug, Clone)]
pub enum CameraInput {
    /// A V4L2 device.
    Device(rivals_capture::v4l2::V4l2Options),
    /// A directory of raw frames.
    Dir {
        /// The directory.
        dir: PathBuf,
        /// Start over at its end.
        looped: bool,
    },
    /// An MCAP file of raw frames.
    Mcap {
        /// The file.
        path: PathBuf,
        /// Start over at its end.
        looped: bool,
    },
    /// An emulated robot's frames under `root` (synthesized there first if missing; looped).
    Emulated {
        /// The directory of the four cameras' frames and the mirror calibration.
        root: PathBuf,
        /// Frames per camera to synthesize.
        frames: u32,
        /// Seed of the synthesized world.
        seed: u64,
    },
}

/// Everything a camera process is given, as plain data: [`CameraSetup::node`] builds the node.
#[derive(Debug, Clone)]
pub struct CameraSetup {
    /// Whose camera.
    pub agent: Agent,
    /// Which camera.
    pub camera: CameraKind,
    /// The frames.
    pub input: CameraInput,
    /// The mirror calibration (omni; an emulated robot has its own).
    pub calibration: Option<PathBuf>,
    /// The scene whose camera models the frames are converted to.
    pub scene: rivals_vision::SceneConfig,
    /// A frame must come within this long.
    pub timeout: Duration,
    /// Also store the raw frames here.
    pub record_raw: Option<PathBuf>,
}

impl CameraSetup {
    /// The source to open.
    pub fn source(&self) -> SourceSpec {
        match &self.input {
            CameraInput::Device(options) => SourceSpec::V4l2(options.clone()),
            CameraInput::Dir { dir, looped } => SourceSpec::Dir { dir: dir.clone(), looped: *looped },
            CameraInput::Mcap { path, looped } => SourceSpec::Mcap { path: path.clone(), looped: *looped },
            CameraInput::Emulated { root, .. } => SourceSpec::Dir { dir: rivals_capture::synth::camera_dir(root, self.agent, self.camera), looped: true },
        }
    }

    /// The camera node (nothing is opened before it starts).
    pub fn node(&self) -> Result<CameraNode, NodeError> {
        if self.timeout.is_zero() {
            return Err(NodeError::logic("the frame timeout must be more than 0 s"));
        }
        let calibration = self.calibration.clone().or_else(|| match &self.input {
            CameraInput::Emulated { root, .. } => Some(root.join(rivals_capture::synth::CALIBRATION_FILE)),
            _ => None,
        });
        let cams = &self.scene.cameras;
        let geometry = match self.camera {
            CameraKind::Front => GeometrySpec::Ready(Geometry::Resize { width: cams.front.width, height: cams.front.height }),
            CameraKind::Omni => GeometrySpec::Omni {
                camera: cams.omni.clone(),
                calibration: calibration.ok_or_else(|| NodeError::logic("an omni camera needs --calibration FILE (the mirror's centre, radii and radius-to-distance table)"))?,
            },
        };
        let synthesize = match &self.input {
            CameraInput::Emulated { root, frames, seed } => Some((root.clone(), rivals_capture::synth::SynthOptions { frames: *frames, seed: *seed, scene: self.scene.clone(), ..Default::default() })),
            _ => None,
        };
        let options = CameraOptions { agent: self.agent, camera: self.camera, timeout: self.timeout, record_raw: self.record_raw.clone(), synthesize };
        Ok(CameraNode::new(options, self.source(), geometry))
    }
}

/// Numbers frames (see the module docs).
#[derive(Debug, Default)]
struct FrameClock {
    lockstep: bool,
    epoch_ns: Option<u64>,
    period_ns: u64,
    last: Option<u64>,
    /// Frames whose capture slot was taken already (two captures in one period), numbered on.
    renumbered: u64,
}

impl FrameClock {
    fn number(&mut self, capture_ns: u64) -> u64 {
        let next = self.last.map_or(0, |f| f + 1);
        let frame = match (self.lockstep, self.epoch_ns) {
            (false, Some(epoch)) => {
                let slot = capture_ns.saturating_sub(epoch) / self.period_ns.max(1);
                if slot < next {
                    self.renumbered += 1;
                }
                slot.max(next)
            }
            _ => next,
        };
        self.last = Some(frame);
        frame
    }
}

/// The camera node.
pub struct CameraNode {
    ports: Ports,
    out: Output<CameraFrame>,
    events: Input<TrialEvent>,
    options: CameraOptions,
    spec: SourceSpec,
    geometry: GeometrySpec,
    provided: Option<Box<dyn FrameSource>>,
    opened: Option<(Box<dyn FrameSource>, Converter)>,
    recorder: Option<RawSink>,
    clock: FrameClock,
    published: u64,
    run_end: Option<u64>,
}

impl CameraNode {
    /// A camera node that will read `spec` and convert its frames to `geometry` (whose output
    /// size must be the scene's camera model, as perception checks). Nothing is opened before
    /// [`Node::start`].
    pub fn new(options: CameraOptions, spec: SourceSpec, geometry: GeometrySpec) -> CameraNode {
        let mut ports = Ports::new();
        let out = ports.output(&topics::camera(options.agent, options.camera));
        let _percepts: Input<Percept> = ports.barrier(&topics::percept(options.agent));
        // Read, not waited on: a camera stops when the run's referee ends the run.
        let events = ports.input_with(&topics::TRIAL_EVENTS, rivals_node::Role::Passive);
        CameraNode { ports, out, events, options, spec, geometry, provided: None, opened: None, recorder: None, clock: FrameClock::default(), published: 0, run_end: None }
    }
}

impl CameraNode {
    /// A camera node on a source of the caller's (another kind of camera: anything that hands
    /// out raw YUYV or MJPEG frames through [`FrameSource`]).
    pub fn with_source(options: CameraOptions, source: Box<dyn FrameSource>, geometry: Geometry) -> CameraNode {
        let spec = SourceSpec::Dir { dir: PathBuf::new(), looped: false };
        let mut node = CameraNode::new(options, spec, GeometrySpec::Ready(geometry));
        node.provided = Some(source);
        node
    }
}

impl Node for CameraNode {
    fn name(&self) -> &str {
        "camera"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn kind(&self) -> Kind {
        Kind::Source
    }

    fn run_end_frame(&self) -> Option<u64> {
        self.run_end
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        if let Some((root, options)) = &self.options.synthesize
            && rivals_capture::synth::ensure(root, options).map_err(|e| NodeError::logic(format!("synthesizing the emulated cameras: {e}")))?
        {
            tracing::info!("synthesized the emulated robot's camera frames into {}", root.display());
        }
        let geometry = match &self.geometry {
            GeometrySpec::Ready(g) => g.clone(),
            GeometrySpec::Omni { camera, calibration } => {
                Geometry::Omni { camera: camera.clone(), calibration: rivals_capture::OmniCalibration::load(calibration).map_err(|e| NodeError::logic(e.to_string()))? }
            }
        };
        let source = match self.provided.take() {
            Some(source) => source,
            None => self.spec.open().map_err(|e| NodeError::logic(e.to_string()))?,
        };
        let mut converter = Converter::new(geometry, source.format()).map_err(|e| NodeError::logic(format!("{}: {e}", source.describe())))?;
        let fps = source.format().fps;
        self.clock.period_ns = if fps.is_finite() && fps > 0.0 { (1e9 / fps) as u64 } else { 33_333_333 };
        self.clock.lockstep = settings.mode.is_lockstep();
        self.clock.epoch_ns = settings.epoch_ns;
        if let Some(period) = settings.mode.period() {
            self.clock.period_ns = period.as_nanos() as u64;
        }
        if let Some(dir) = &self.options.record_raw {
            self.recorder = Some(RawSink::create(dir, source.format()).map_err(|e| NodeError::logic(format!("--record-raw: {e}")))?);
        }
        converter.prepare();
        self.opened = Some((source, converter));
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        while let Some(e) = io.recv(self.events)? {
            if e.payload().kind() == Ok(TrialEventKind::RunEnd) {
                self.run_end = Some(e.header().frame);
                return Ok(Flow::Finished);
            }
        }
        let (agent, camera) = (self.options.agent, self.options.camera);
        let (source, converter) = self.opened.as_mut().ok_or_else(|| NodeError::logic("the camera was not started"))?;
        let (width, height) = converter.out_size();
        let (recorder, clock, out) = (&mut self.recorder, &mut self.clock, self.out);
        let mut failed: Option<NodeError> = None;
        let next = source.next_frame(self.options.timeout, &mut |raw| {
            if let Some(r) = recorder.as_mut() {
                r.write(raw.data, raw.capture_ns)?;
            }
            let frame = clock.number(raw.capture_ns);
            let meta = CameraFrameMeta { agent, camera, width, height, capture_ns: raw.capture_ns };
            let sent = io.send_with(out, frame, None, |slot| {
                let image = slot.set_meta(meta).map_err(NodeError::logic)?;
                converter.convert(raw.data, raw.index, image).map_err(|e| NodeError::logic(e.to_string()))
            });
            if let Err(e) = sent {
                failed = Some(e);
            }
            Ok(())
        });
        let next = next.map_err(|e| NodeError::logic(format!("{}: {e}", source.describe())))?;
        if let Some(e) = failed {
            return Err(e);
        }
        match next {
            Next::Frame => {
                self.published += 1;
                Ok(Flow::Continue)
            }
            Next::End => Ok(Flow::Finished),
            Next::Timeout => Err(NodeError::logic(format!("{}: no frame within {:?} (is the camera streaming?)", source.describe(), self.options.timeout))),
        }
    }

    fn stop<I: Io>(&mut self, _io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        let recorded = match self.recorder.take() {
            Some(sink) => Some(sink.finish().map_err(|e| NodeError::logic(format!("--record-raw: {e}")))?),
            None => None,
        };
        let Some((source, _)) = &self.opened else { return Ok(format!("camera {}/{}: not started", self.options.agent.name(), self.options.camera.name())) };
        let f = source.format();
        let raw = recorded.map_or(String::new(), |n| format!(", {n} raw frames recorded"));
        Ok(format!(
            "camera {}/{}: {} frames published from {} ({:?} {}x{}), {} renumbered{raw}",
            self.options.agent.name(),
            self.options.camera.name(),
            self.published,
            source.describe(),
            f.format,
            f.width,
            f.height,
            self.clock.renumbered
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rivals_capture::{CaptureError, Captured, PixelFormat, StreamFormat};
    use rivals_node::local::Local;

    /// A camera that delivers `frames` frames, then nothing.
    struct Stalling {
        frames: u64,
    }

    impl FrameSource for Stalling {
        fn format(&self) -> StreamFormat {
            StreamFormat { format: PixelFormat::Yuyv, width: 4, height: 2, stride: 0, fps: 30.0 }
        }
        fn next_frame(&mut self, _timeout: Duration, take: &mut dyn FnMut(Captured<'_>) -> Result<(), CaptureError>) -> Result<Next, CaptureError> {
            if self.frames == 0 {
                return Ok(Next::Timeout);
            }
            self.frames -= 1;
            take(Captured { data: &[16, 128, 16, 128, 235, 128, 235, 128, 16, 128, 16, 128, 235, 128, 235, 128], capture_ns: 0, index: 0 })?;
            Ok(Next::Frame)
        }
        fn describe(&self) -> String {
            "a stalling test camera".into()
        }
    }

    #[test]
    fn a_camera_that_stops_delivering_is_reported_not_waited_on() {
        let options = CameraOptions { agent: Agent::Passer, camera: CameraKind::Front, timeout: Duration::from_millis(50), record_raw: None, synthesize: None };
        let node = CameraNode::with_source(options, Box::new(Stalling { frames: 0 }), Geometry::Resize { width: 2, height: 1 });
        let mut graph = Local::new(Settings::default());
        graph.add(node).unwrap();
        let e = graph.run_steps(1).unwrap_err().to_string();
        assert!(e.contains("a stalling test camera") && e.contains("no frame within 50ms"), "{e}");
    }

    #[test]
    fn realtime_frames_are_numbered_by_their_period_since_the_epoch() {
        let mut c = FrameClock { lockstep: false, epoch_ns: Some(1_000), period_ns: 100, ..FrameClock::default() };
        assert_eq!(c.number(1_050), 0);
        assert_eq!(c.number(1_160), 1);
        assert_eq!(c.number(1_420), 4, "a skipped period leaves a gap");
        assert_eq!(c.number(1_450), 5, "two captures in one period: the second moves on");
        assert_eq!(c.renumbered, 1);
        let mut l = FrameClock { lockstep: true, epoch_ns: Some(1_000), period_ns: 100, ..FrameClock::default() };
        assert_eq!([l.number(9_999), l.number(1), l.number(5)], [0, 1, 2], "lockstep counts");
    }
}
