//! The sample types. Fixed layout, no heap, no pointers: they live in shared memory.

use core::mem::{MaybeUninit, align_of, size_of};
use iceoryx2::prelude::ZeroCopySend;

/// The user header every sample carries.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/Header/v1")]
pub struct Header {
    /// Simulation / camera frame this sample belongs to.
    pub frame: u64,
    /// Per-publisher sequence number, starting at 0, +1 per sample sent: a gap means loss.
    pub seq: u64,
    /// `CLOCK_MONOTONIC` nanoseconds when the sample was sent.
    pub publish_ns: u64,
    /// `CLOCK_MONOTONIC` nanoseconds when the camera frame this sample derives from was published
    /// (end-to-end latency = receive time - `origin_ns`). Equals `publish_ns` for sources.
    pub origin_ns: u64,
    /// [`crate::LAYOUT_VERSION`] of the publisher's build.
    pub layout_version: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Which agent a sample concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Agent {
    /// The robot nearest the ball: reaches it and kicks it to a receiver.
    Passer = 0,
    /// The robot that tries to block the pass way.
    Interceptor = 1,
}

impl Agent {
    /// Both learning agents, in wire order.
    pub const ALL: [Agent; 2] = [Agent::Passer, Agent::Interceptor];

    /// Lower-case name used in service names and CLI arguments.
    pub fn name(self) -> &'static str {
        match self {
            Agent::Passer => "passer",
            Agent::Interceptor => "interceptor",
        }
    }

    /// Parses [`Agent::name`].
    pub fn from_name(name: &str) -> Option<Agent> {
        Agent::ALL.into_iter().find(|a| a.name() == name)
    }

    /// Decodes the wire byte.
    pub fn from_u8(v: u8) -> Option<Agent> {
        Agent::ALL.get(v as usize).copied()
    }
}

/// Which of an agent's two cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CameraKind {
    /// The normal, forward-looking camera.
    Front = 0,
    /// The omni-directional camera (a top-down disc around the robot).
    Omni = 1,
}

impl CameraKind {
    /// Both cameras, in wire order.
    pub const ALL: [CameraKind; 2] = [CameraKind::Front, CameraKind::Omni];

    /// Lower-case name used in service names.
    pub fn name(self) -> &'static str {
        match self {
            CameraKind::Front => "front",
            CameraKind::Omni => "omni",
        }
    }
}

/// Largest image width a camera frame sample can hold.
pub const MAX_IMAGE_WIDTH: usize = 640;
/// Largest image height a camera frame sample can hold.
pub const MAX_IMAGE_HEIGHT: usize = 480;
/// Bytes of the pixel buffer (RGB8, row-major, rows packed at `width * 3`).
pub const MAX_IMAGE_BYTES: usize = MAX_IMAGE_WIDTH * MAX_IMAGE_HEIGHT * 3;

/// One RGB image of one camera. Large: always written in place in a loaned sample
/// ([`CameraFrame::init_in_place`]), never built on the stack.
#[derive(Debug, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/CameraFrame/v1")]
pub struct CameraFrame {
    /// [`Agent`] as u8.
    pub agent: u8,
    /// [`CameraKind`] as u8.
    pub camera: u8,
    /// Image width in pixels (<= [`MAX_IMAGE_WIDTH`]).
    pub width: u16,
    /// Image height in pixels (<= [`MAX_IMAGE_HEIGHT`]).
    pub height: u16,
    /// Reserved, zero.
    pub reserved: u16,
    /// Trial the frame belongs to (1-based; 0 = no trial running).
    pub trial: u32,
    /// Frame index inside the trial (0 at trial start).
    pub trial_frame: u32,
    /// RGB8 pixels, `width * height * 3` bytes used, packed rows.
    pub pixels: [u8; MAX_IMAGE_BYTES],
}

/// Metadata of a camera frame, everything but the pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraFrameMeta {
    /// Which robot.
    pub agent: Agent,
    /// Which camera.
    pub camera: CameraKind,
    /// Width in pixels.
    pub width: u16,
    /// Height in pixels.
    pub height: u16,
    /// Trial number.
    pub trial: u32,
    /// Frame in trial.
    pub trial_frame: u32,
}

impl CameraFrame {
    /// Writes the metadata into an uninitialised (loaned) sample and returns it as a frame whose
    /// pixel bytes are left as they were in the slot. Nothing is copied: the caller then renders
    /// straight into [`CameraFrame::image_mut`].
    ///
    /// Panics if the size exceeds [`MAX_IMAGE_WIDTH`] x [`MAX_IMAGE_HEIGHT`]: that is a
    /// configuration error that must be rejected before any frame is rendered.
    pub fn init_in_place(slot: &mut MaybeUninit<CameraFrame>, meta: CameraFrameMeta) -> &mut CameraFrame {
        assert!(
            (meta.width as usize) <= MAX_IMAGE_WIDTH && (meta.height as usize) <= MAX_IMAGE_HEIGHT,
            "camera image {}x{} exceeds {}x{}",
            meta.width,
            meta.height,
            MAX_IMAGE_WIDTH,
            MAX_IMAGE_HEIGHT
        );
        let p = slot.as_mut_ptr();
        // SAFETY: we write each scalar field through raw pointers into memory we exclusively own.
        // The pixel array is plain bytes; the slot is shared memory that the OS zero-filled when it
        // was mapped and that only ever held earlier frames, so every byte is initialised and
        // reading it as `u8` is defined. The array is never materialised on the stack.
        unsafe {
            core::ptr::addr_of_mut!((*p).agent).write(meta.agent as u8);
            core::ptr::addr_of_mut!((*p).camera).write(meta.camera as u8);
            core::ptr::addr_of_mut!((*p).width).write(meta.width);
            core::ptr::addr_of_mut!((*p).height).write(meta.height);
            core::ptr::addr_of_mut!((*p).reserved).write(0);
            core::ptr::addr_of_mut!((*p).trial).write(meta.trial);
            core::ptr::addr_of_mut!((*p).trial_frame).write(meta.trial_frame);
            slot.assume_init_mut()
        }
    }

    /// Metadata of this frame; `None` if agent or camera bytes are invalid.
    pub fn meta(&self) -> Option<CameraFrameMeta> {
        Some(CameraFrameMeta {
            agent: Agent::from_u8(self.agent)?,
            camera: CameraKind::ALL.get(self.camera as usize).copied()?,
            width: self.width,
            height: self.height,
            trial: self.trial,
            trial_frame: self.trial_frame,
        })
    }

    /// Number of pixel bytes in use (`width * height * 3`, clamped to the buffer).
    pub fn image_len(&self) -> usize {
        (self.width as usize * self.height as usize * 3).min(MAX_IMAGE_BYTES)
    }

    /// The used pixel bytes.
    pub fn image(&self) -> &[u8] {
        &self.pixels[..self.image_len()]
    }

    /// The used pixel bytes, writable.
    pub fn image_mut(&mut self) -> &mut [u8] {
        let n = self.image_len();
        &mut self.pixels[..n]
    }

    /// Bytes of the header part plus the used image: what a logger must store.
    pub fn used_bytes(&self) -> usize {
        core::mem::offset_of!(CameraFrame, pixels) + self.image_len()
    }
}

/// Visibility flag: the ball is seen by the front camera.
pub const VIS_BALL_FRONT: u16 = 1 << 0;
/// Visibility flag: the ball is seen by the omni camera.
pub const VIS_BALL_OMNI: u16 = 1 << 1;
/// Visibility flag: the opponent is seen by the front camera.
pub const VIS_OPPONENT_FRONT: u16 = 1 << 2;
/// Visibility flag: the opponent is seen by the omni camera.
pub const VIS_OPPONENT_OMNI: u16 = 1 << 3;
/// Visibility flag: the left receiver is seen by the omni camera.
pub const VIS_RECEIVER_LEFT_OMNI: u16 = 1 << 4;
/// Visibility flag: the right receiver is seen by the omni camera.
pub const VIS_RECEIVER_RIGHT_OMNI: u16 = 1 << 5;

/// Sentinel for "no state" (e.g. before the first camera frame).
pub const NO_STATE: u32 = u32::MAX;

/// What perception extracted from one agent's two camera frames of one frame.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/Percept/v1")]
pub struct Percept {
    /// [`Agent`] as u8.
    pub agent: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// `VIS_*` flags.
    pub visible: u16,
    /// Trial number (from the camera frames).
    pub trial: u32,
    /// Frame in trial.
    pub trial_frame: u32,
    /// State index in the primitive state space (61952 states), [`NO_STATE`] if not defined.
    pub state_primitive: u32,
    /// State index in this agent's macro-action state space, [`NO_STATE`] if not defined.
    pub state_macro: u32,
    /// Continuous features, see [`PerceptFeatures`].
    pub features: PerceptFeatures,
}

/// Continuous features of a percept. Image coordinates are normalised to [-1, 1]
/// (x to the right, y downwards); angles are radians in (-pi, pi], counter-clockwise,
/// 0 = straight ahead of the robot. A feature whose object is not visible is 0 and its flag clear.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/PerceptFeatures/v1")]
pub struct PerceptFeatures {
    /// Ball centroid x on the front image.
    pub ball_front_x: f32,
    /// Ball centroid y on the front image.
    pub ball_front_y: f32,
    /// Opponent centroid x on the front image.
    pub opponent_front_x: f32,
    /// Opponent centroid y on the front image.
    pub opponent_front_y: f32,
    /// Bearing of the ball on the omni image.
    pub ball_omni_angle: f32,
    /// Distance of the ball on the omni image (fraction of the image radius).
    pub ball_omni_dist: f32,
    /// Bearing of the opponent on the omni image.
    pub opponent_omni_angle: f32,
    /// Bearing of the left receiver on the omni image.
    pub receiver_left_omni_angle: f32,
    /// Bearing of the right receiver on the omni image.
    pub receiver_right_omni_angle: f32,
    /// Reserved, zero.
    pub reserved: [f32; 3],
}

/// Largest number of learning modules whose reliability a command reports.
pub const MAX_MODULES: usize = 8;

/// No action / no module.
pub const NONE_U16: u16 = u16::MAX;

/// A velocity command of one agent for one frame, plus what the learner did to choose it.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/Command/v1")]
pub struct Command {
    /// [`Agent`] as u8.
    pub agent: u8,
    /// Number of modules whose reliability is reported in `reliability`.
    pub n_modules: u8,
    /// Index of the module that acts, [`NONE_U16`] for scripted behaviours.
    pub module: u16,
    /// Primitive action index (0..27) or macro action index, [`NONE_U16`] if none.
    pub action: u16,
    /// 1 if `action` is a macro action.
    pub is_macro: u16,
    /// Desired forward velocity (m/s, robot frame).
    pub vx: f32,
    /// Desired leftward velocity (m/s, robot frame).
    pub vy: f32,
    /// Desired rotational velocity (rad/s, counter-clockwise).
    pub w: f32,
    /// Execution-time reliability of each module (log scale), first `n_modules` valid.
    pub reliability: [f32; MAX_MODULES],
}

/// Ground truth of the world at one frame (for evaluation and logging, never for learners).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/GroundTruth/v1")]
pub struct GroundTruth {
    /// Trial number.
    pub trial: u32,
    /// Frame in trial.
    pub trial_frame: u32,
    /// Ball position (m) and velocity (m/s).
    pub ball: [f32; 4],
    /// Poses `(x, y, theta)` of passer, interceptor, left receiver, right receiver.
    pub robots: [[f32; 3]; 4],
}

/// Kinds of [`TrialEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum TrialEventKind {
    /// A trial starts with this frame.
    Start = 0,
    /// A trial ended at this frame; `outcome` says how.
    End = 1,
    /// The run is over: no further frames follow.
    RunEnd = 2,
}

/// Outcomes of a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Outcome {
    /// Not decided (Start / RunEnd events).
    None = 0,
    /// The ball reached a receiver without interception.
    PasserSuccess = 1,
    /// The interceptor touched or blocked the ball.
    InterceptorSuccess = 2,
    /// Time-out: neither succeeded.
    Draw = 3,
}

impl Outcome {
    /// Decodes the wire byte.
    pub fn from_u8(v: u8) -> Option<Outcome> {
        [Outcome::None, Outcome::PasserSuccess, Outcome::InterceptorSuccess, Outcome::Draw]
            .get(v as usize)
            .copied()
    }
}

/// Start and end of trials, and the end of the run.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/TrialEvent/v1")]
pub struct TrialEvent {
    /// [`TrialEventKind`] as u8.
    pub kind: u8,
    /// [`Outcome`] as u8.
    pub outcome: u8,
    /// Which receiver got the ball on passer success (0 left, 1 right), else 255.
    pub receiver: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// Trial number (1-based).
    pub trial: u32,
    /// Frames the trial lasted (End), 0 otherwise.
    pub frames: u32,
    /// Total trials of the run.
    pub total_trials: u32,
}

/// A clock tick: the minimal sample used by runtime tests and the bus benchmark.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/Tick/v1")]
pub struct Tick {
    /// Free value chosen by the sender (e.g. the frame number being acknowledged).
    pub value: u64,
    /// Pads the sample to 64 bytes (a typical small message).
    pub pad: [u64; 7],
}

/// A recorder's flow-control acknowledgement: it drained every queue and `frame` is the newest
/// frame it has seen.
/// A lockstep simulator waits for it so a recording loses nothing (see `log/ack`).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("rivals/Ack/v1")]
pub struct Ack {
    /// Newest frame received (after a full drain of every queue).
    pub frame: u64,
    /// Samples the recorder received so far (all topics).
    pub samples: u64,
}

/// What every sample type of the contract is: plain data that crosses processes, with the
/// bytes a recording keeps and whether it announces the end of a run.
pub trait Sample: core::fmt::Debug + ZeroCopySend + Sized + 'static {
    /// Bytes of the payload worth keeping (a camera frame: its used image only).
    fn used_bytes(&self) -> usize {
        size_of::<Self>()
    }
    /// True for the sample that ends a run ([`TrialEventKind::RunEnd`]).
    fn ends_run(&self) -> bool {
        false
    }
}

impl Sample for CameraFrame {
    fn used_bytes(&self) -> usize {
        CameraFrame::used_bytes(self)
    }
}
impl Sample for Percept {}
impl Sample for Command {}
impl Sample for GroundTruth {}
impl Sample for TrialEvent {
    fn ends_run(&self) -> bool {
        self.kind == TrialEventKind::RunEnd as u8
    }
}
impl Sample for Tick {}
impl Sample for Ack {}

macro_rules! assert_layout {
    ($t:ty, $size:expr, $align:expr) => {
        const _: () = assert!(size_of::<$t>() == $size, concat!("size of ", stringify!($t)));
        const _: () = assert!(align_of::<$t>() == $align, concat!("align of ", stringify!($t)));
    };
}

assert_layout!(Header, 40, 8);
assert_layout!(CameraFrame, 16 + MAX_IMAGE_BYTES, 4);
assert_layout!(PerceptFeatures, 48, 4);
assert_layout!(Percept, 20 + 48, 4);
assert_layout!(Command, 20 + 4 * MAX_MODULES, 4);
assert_layout!(GroundTruth, 8 + 16 + 48, 4);
assert_layout!(TrialEvent, 16, 4);
assert_layout!(Tick, 64, 8);
assert_layout!(Ack, 16, 8);
