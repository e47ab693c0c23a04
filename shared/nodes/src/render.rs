//! Simulated cameras: robots' front and omni camera frames drawn from the world's ground truth.
//!
//! [`Cameras`] draws some robots' frames straight into the loaned samples; the simulator uses
//! it for the robots it draws itself, and [`RenderNode`] (the `rivals-render` process) for the
//! others. A robot's frames drawn in a process on its own core, beside its perception, are read
//! there while still in that core's cache, and the two robots' frames are drawn in parallel.
//! Both draw from the published [`GroundTruth`], so a frame is the same bytes whoever draws it
//! (and a recording's ground truth reproduces its camera frames).

use std::collections::HashMap;

use rivals_contract::{Agent, CameraFrame, CameraFrameMeta, CameraKind, GroundTruth, TrialEvent, TrialEventKind, monotonic_ns, topics};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports};
use rivals_vision::{Drawn, SceneConfig, render_front_over, render_omni_over, robot, scene_at};
use rivals_world::{Pose, Position, World};

/// The ground truth of `world` at its current frame.
pub(crate) fn ground_truth(world: &World) -> GroundTruth {
    let p = world.poses();
    let pose = |i: usize| [p[i].p.x as f32, p[i].p.y as f32, p[i].theta as f32];
    let (b, v) = (world.ball(), world.ball_velocity());
    GroundTruth { trial: world.trial(), trial_frame: world.frame(), ball: [b.x as f32, b.y as f32, v.x as f32, v.y as f32], robots: [pose(0), pose(1), pose(2), pose(3)] }
}

/// The poses (in robot order) and the ball position a ground truth sample states.
fn world_of(truth: &GroundTruth) -> ([Pose; 4], Position) {
    let pose = |r: &[f32; 3]| Pose { p: Position::new(r[0] as f64, r[1] as f64), theta: r[2] as f64 };
    let r = &truth.robots;
    ([pose(&r[0]), pose(&r[1]), pose(&r[2]), pose(&r[3])], Position::new(truth.ball[0] as f64, truth.ball[1] as f64))
}

/// Some robots' camera outputs and what was drawn into each loaned slot (a publisher's slots
/// are reused, and a slot that holds this camera's earlier render is redrawn only where discs
/// were and are: the same bytes as a full render; a slot not seen yet is drawn whole).
pub(crate) struct Cameras {
    outputs: Vec<(Agent, CameraKind, Output<CameraFrame>)>,
    drawn: HashMap<(usize, usize), Drawn>,
    /// Each output's last frame: its capture time and its slot's key in `drawn` (what it drew
    /// stays there until that slot is drawn again, which is after the next frame at the
    /// earliest). A frame differs from the one before only where either drew, which it states
    /// for recorders ([`CameraFrame::set_changed`]).
    last: Vec<Option<(u64, (usize, usize))>>,
}

impl Cameras {
    /// Declares the front and omni camera outputs of `agents` (in [`Agent::ALL`] order).
    pub(crate) fn declare(ports: &mut Ports, agents: &[Agent]) -> Cameras {
        let mut outputs = Vec::new();
        for a in Agent::ALL.iter().filter(|a| agents.contains(a)) {
            for c in CameraKind::ALL {
                outputs.push((*a, *c, ports.output(&topics::camera(*a, *c))));
            }
        }
        let last = vec![None; outputs.len()];
        Cameras { outputs, drawn: HashMap::new(), last }
    }

    /// Draws and publishes every declared camera's frame `frame` of the world `truth` states.
    /// `origin_ns` is the publish time of that ground truth (`None` when this process is its
    /// source).
    pub(crate) fn publish<I: Io>(&mut self, io: &mut I, cfg: &SceneConfig, frame: u64, origin_ns: Option<u64>, truth: &GroundTruth) -> Result<(), NodeError> {
        let (poses, ball) = world_of(truth);
        let (drawn, last) = (&mut self.drawn, &mut self.last);
        for (index, (agent, kind, out)) in self.outputs.iter().enumerate() {
            let seen = scene_at(&poses, ball, &cfg.world, robot(*agent));
            let (cams, agent, kind) = (&cfg.cameras, *agent, *kind);
            let (width, height) = match kind {
                CameraKind::Front => (cams.front.width, cams.front.height),
                CameraKind::Omni => (cams.omni.size, cams.omni.size),
            };
            io.send_with(*out, frame, origin_ns, |slot| {
                let key = (index, std::ptr::from_ref(&*slot) as usize);
                let capture_ns = monotonic_ns();
                let image = slot.set_meta(CameraFrameMeta { agent, camera: kind, width, height, capture_ns }).map_err(NodeError::logic)?;
                let previous = drawn.get(&key);
                let now = match kind {
                    CameraKind::Front => render_front_over(&cams.front, &seen, image, previous),
                    CameraKind::Omni => render_omni_over(&cams.omni, &seen, image, previous),
                };
                if let Some((since_ns, before)) = last[index].and_then(|(since_ns, at)| Some((since_ns, drawn.get(&at)?))) {
                    slot.set_changed(since_ns, &now.changed_since(before));
                }
                last[index] = Some((capture_ns, key));
                drawn.insert(key, now);
                Ok(())
            })?;
        }
        Ok(())
    }
}

/// Simulated cameras as a node: each ground truth sample becomes the front and omni camera
/// frames of its robots, stamped with the ground truth's frame. Ends with the run.
pub struct RenderNode {
    ports: Ports,
    cfg: SceneConfig,
    truth: Input<GroundTruth>,
    events: Input<TrialEvent>,
    cameras: Cameras,
    rendered: u64,
    run_over: bool,
}

impl RenderNode {
    /// Draws the cameras of `agents` with the camera models of `cfg` (the simulator's).
    pub fn new(cfg: SceneConfig, agents: &[Agent]) -> Result<RenderNode, NodeError> {
        if agents.is_empty() {
            return Err(NodeError::logic("a renderer needs at least one agent whose cameras it draws"));
        }
        let mut ports = Ports::new();
        let truth = ports.input(&topics::GROUND_TRUTH);
        let events = ports.input(&topics::TRIAL_EVENTS);
        let cameras = Cameras::declare(&mut ports, agents);
        Ok(RenderNode { ports, cfg, truth, events, cameras, rendered: 0, run_over: false })
    }
}

impl Node for RenderNode {
    fn name(&self) -> &str {
        "render"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        while let Some(e) = io.recv(self.events)? {
            self.run_over |= e.payload().kind().map_err(|e| NodeError::port(topics::TRIAL_EVENTS.name, e.to_string()))? == TrialEventKind::RunEnd;
        }
        while let Some(t) = io.recv(self.truth)? {
            let (frame, origin, truth) = (t.header().frame, t.header().origin_ns, *t.payload());
            drop(t);
            self.cameras.publish(io, &self.cfg, frame, Some(origin), &truth)?;
            self.rendered += 1;
        }
        Ok(if self.run_over { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        Ok(format!("render: {} frames drawn, {} ground truth samples lost", self.rendered, io.gaps(self.truth.any())))
    }
}

#[cfg(test)]
mod tests {
    use super::RenderNode;
    use crate::sim::{SimNode, SimOptions};
    use rivals_contract::{Agent, CameraFrame, CameraKind, Command, GroundTruth, PixelBox, topics};
    use rivals_node::local::Local;
    use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};
    use rivals_vision::SceneConfig;

    /// Both agents' commands for every ground truth frame, varying with the frame so the robots
    /// turn and drive (and the drawn discs move from frame to frame).
    struct Driver {
        ports: Ports,
        truth: Input<GroundTruth>,
        commands: [Output<Command>; 2],
    }

    impl Node for Driver {
        fn name(&self) -> &str {
            "driver"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            while let Some(t) = io.recv(self.truth)? {
                let frame = t.header().frame;
                drop(t);
                for (i, out) in self.commands.iter().enumerate() {
                    let phase = frame as f32 * 0.05 + i as f32;
                    io.send(*out, frame, None, Command { agent: i as u8, vx: 0.3 * phase.sin(), vy: 0.2 * phase.cos(), w: 0.8 * (phase * 0.7).sin(), ..Command::default() })?;
                }
            }
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(String::new())
        }
    }

    /// One received camera frame.
    #[derive(Clone)]
    struct Got {
        frame: u64,
        camera: usize,
        width: u16,
        height: u16,
        image: Vec<u8>,
        capture_ns: u64,
        changes: Option<(u64, Vec<PixelBox>)>,
    }

    /// Keeps every frame of the passer's two cameras.
    struct Collector {
        ports: Ports,
        cameras: [Input<CameraFrame>; 2],
        frames: Vec<Got>,
    }

    impl Node for Collector {
        fn name(&self) -> &str {
            "collector"
        }
        fn ports(&self) -> &Ports {
            &self.ports
        }
        fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
            for (k, input) in self.cameras.iter().enumerate() {
                while let Some(f) = io.recv(*input)? {
                    let p = f.payload();
                    let changes = p.changes().map(|(since, boxes)| (since, boxes.to_vec()));
                    self.frames.push(Got { frame: f.header().frame, camera: k, width: p.width, height: p.height, image: p.image().to_vec(), capture_ns: p.capture_ns, changes });
                }
            }
            Ok(Flow::Continue)
        }
        fn stop<I: Io>(&mut self, _io: &mut I, _e: Ended) -> Result<String, NodeError> {
            Ok(String::new())
        }
    }

    /// Runs a sim (drawing `sim_draws`), a renderer of the passer's cameras if the sim does not
    /// draw them, the driver and the collector for `frames` frames; returns the passer's frames.
    fn passer_frames(sim_draws: &[Agent], frames: u64) -> Vec<Got> {
        let cfg = SceneConfig::default();
        let mut g = Local::new(Settings { seed: 7, trials: 1000, ..Settings::default() });
        g.add(SimNode::new(cfg.clone(), SimOptions { frames, render: sim_draws.to_vec(), ..SimOptions::default() })).unwrap();
        if !sim_draws.contains(&Agent::Passer) {
            g.add(RenderNode::new(cfg.clone(), &[Agent::Passer]).unwrap()).unwrap();
        }
        let mut dp = Ports::new();
        let truth = dp.input(&topics::GROUND_TRUTH);
        let commands = [dp.output(&topics::COMMAND_PASSER), dp.output(&topics::COMMAND_INTERCEPTOR)];
        g.add(Driver { ports: dp, truth, commands }).unwrap();
        let mut cp = Ports::new();
        let cameras = [cp.input(&topics::camera(Agent::Passer, CameraKind::Front)), cp.input(&topics::camera(Agent::Passer, CameraKind::Omni))];
        let collector = g.add(Collector { ports: cp, cameras, frames: Vec::new() }).unwrap();
        g.run().unwrap();
        g.node::<Collector>(collector).unwrap().frames.clone()
    }

    #[test]
    fn a_renderer_draws_the_same_frames_as_the_simulator_does() {
        let by_sim = passer_frames(Agent::ALL, 60);
        let by_renderer = passer_frames(&[Agent::Interceptor], 60);
        assert_eq!(by_sim.len(), 120, "60 frames of two cameras");
        // The robots moved: the frames are not all the same picture.
        assert!(by_sim.windows(4).any(|w| w[0].image != w[2].image), "the scene should change over the frames");
        assert_eq!(by_sim.len(), by_renderer.len());
        for (a, b) in by_sim.iter().zip(&by_renderer) {
            assert_eq!((a.frame, a.camera, a.width, a.height), (b.frame, b.camera, b.width, b.height));
            assert!(a.image == b.image, "frame {} camera {} differs", a.frame, a.camera);
        }
    }

    /// Every frame after a camera's first states where it may differ from the one before
    /// (named by its capture time), and it differs nowhere else.
    #[test]
    fn a_frame_states_where_it_changed_since_the_one_before() {
        for sim_draws in [Agent::ALL, &[Agent::Interceptor]] {
            let frames = passer_frames(sim_draws, 60);
            for camera in 0..2 {
                let mine: Vec<&Got> = frames.iter().filter(|g| g.camera == camera).collect();
                assert!(mine[0].changes.is_none(), "a camera's first frame has nothing before it");
                let mut changed = 0;
                for w in mine.windows(2) {
                    let (since, boxes) = w[1].changes.as_ref().unwrap_or_else(|| panic!("frame {} states nothing", w[1].frame));
                    assert_eq!(*since, w[0].capture_ns, "frame {} is stated against the frame before it", w[1].frame);
                    let width = w[1].width as usize;
                    for (px, (a, b)) in w[0].image.chunks(3).zip(w[1].image.chunks(3)).enumerate() {
                        let (x, y) = ((px % width) as u16, (px / width) as u16);
                        let inside = boxes.iter().any(|b| (b.x0..b.x1).contains(&x) && (b.y0..b.y1).contains(&y));
                        assert!(inside || a == b, "frame {}: pixel ({x}, {y}) changed outside the stated boxes", w[1].frame);
                        changed += usize::from(a != b);
                    }
                }
                assert!(changed > 0, "the discs moved");
            }
        }
    }

    /// Perception segments the renderer's frames only where they changed (and where the frame
    /// before had discs), and finds exactly what segmenting each whole image finds.
    #[test]
    fn frames_segmented_where_they_changed_give_what_whole_images_give() {
        let frames = passer_frames(&[Agent::Interceptor], 200);
        for camera in 0..2 {
            let mut seg = rivals_vision::segment::Segmenter::default();
            for g in frames.iter().filter(|g| g.camera == camera) {
                let changes = g.changes.as_ref().map(|(since, boxes)| (*since, boxes.as_slice()));
                let got = seg.segment(&g.image, g.width as usize, g.capture_ns, changes);
                let whole = rivals_vision::segment::segment(&g.image, g.width as usize);
                assert_eq!(format!("{got:?}"), format!("{whole:?}"), "frame {} camera {camera}", g.frame);
            }
            assert_eq!(seg.counts(), (1, 199), "camera {camera}: all but the first frame from their statements");
        }
    }

    #[test]
    fn a_renderer_of_no_agent_is_refused() {
        assert!(RenderNode::new(SceneConfig::default(), &[]).is_err());
    }
}
