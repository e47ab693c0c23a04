//! The sample types. Fixed layout, no heap, no pointers: they live in shared memory.
//!
//! Each type is declared once with [`wire!`]: the macro writes the `#[repr(C)]` struct, derives
//! [`bytemuck::Pod`] (which proves at compile time that the type has no padding and every bit
//! pattern is valid) and generates its [`Layout`] from the same field list, so a field can not be
//! added without its layout.

use core::mem::size_of;

use bytemuck::{Pod, Zeroable};

use crate::WireError;
use crate::layout::{Field, Layout};

/// Declares wire structs: `#[repr(C)]`, `Pod`, and a [`Layout`] generated from the fields.
macro_rules! wire {
    ($(
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    )*) => {$(
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        #[repr(C)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty ),*
        }

        impl Layout for $name {
            fn describe(prefix: &str, base: usize, out: &mut Vec<Field>) {
                $(
                    <$ty as Layout>::describe(
                        &crate::layout::join(prefix, stringify!($field)),
                        base + core::mem::offset_of!($name, $field),
                        out,
                    );
                )*
            }
        }
    )*};
}

/// Declares a `u8` wire enum with `name()`, `ALL` and a checked `TryFrom<u8>`.
macro_rules! wire_enum {
    ($(#[$meta:meta])* pub enum $name:ident { $( $(#[$vmeta:meta])* $variant:ident = $value:literal => $text:literal ),* $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        #[repr(u8)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value ),*
        }

        impl $name {
            /// Every value, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$variant),*];

            /// Every wire value with its name (decoders print names).
            pub const NAMES: &'static [(u8, &'static str)] = &[$(($value, $text)),*];

            /// Lower-case name (service names, CLI arguments, CSV files).
            pub fn name(self) -> &'static str {
                match self { $($name::$variant => $text),* }
            }

            /// The value named `name` ([`Self::name`]).
            pub fn from_name(name: &str) -> Option<$name> {
                Self::ALL.iter().copied().find(|v| v.name() == name)
            }
        }

        impl core::str::FromStr for $name {
            type Err = WireError;
            /// Parses a [`Self::name`] (command-line values: `--agent passer`).
            fn from_str(text: &str) -> Result<$name, WireError> {
                Self::from_name(text).ok_or_else(|| WireError::UnknownName { what: stringify!($name), name: text.to_string(), choices: Self::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ") })
            }
        }

        impl TryFrom<u8> for $name {
            type Error = WireError;
            fn try_from(v: u8) -> Result<$name, WireError> {
                match v {
                    $($value => Ok($name::$variant),)*
                    other => Err(WireError::UnknownValue { what: stringify!($name), value: other }),
                }
            }
        }

        impl From<$name> for u8 {
            fn from(v: $name) -> u8 {
                v as u8
            }
        }
    };
}

wire! {
    /// The user header every sample carries.
    pub struct Header {
        /// Frame this sample belongs to (the clock source's frame counter).
        pub frame: u64,
        /// Per-publisher sequence number, starting at 0, +1 per sample sent: a gap means loss.
        pub seq: u64,
        /// `CLOCK_MONOTONIC` nanoseconds when the sample was sent.
        pub publish_ns: u64,
        /// `CLOCK_MONOTONIC` nanoseconds when the camera frame this sample derives from was
        /// published (end-to-end latency = receive time - `origin_ns`). Equals `publish_ns` for sources.
        pub origin_ns: u64,
        /// [`crate::LAYOUT_VERSION`] of the publisher's build.
        pub layout_version: u32,
        /// Reserved, zero.
        pub reserved: u32,
    }
}

impl Default for Header {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

wire_enum! {
    /// Which agent a sample concerns.
    pub enum Agent {
        /// The robot nearest the ball: reaches it and kicks it to a receiver.
        Passer = 0 => "passer",
        /// The robot that tries to block the pass way.
        Interceptor = 1 => "interceptor",
    }
}

wire_enum! {
    /// Which of an agent's two cameras.
    pub enum CameraKind {
        /// The normal, forward-looking camera.
        Front = 0 => "front",
        /// The omni-directional camera (a top-down disc around the robot).
        Omni = 1 => "omni",
    }
}

wire_enum! {
    /// Kinds of [`TrialEvent`].
    pub enum TrialEventKind {
        /// A trial starts with this frame.
        Start = 0 => "start",
        /// A trial ended before this frame; `outcome` says how.
        End = 1 => "end",
        /// The run is over: no further frames follow.
        RunEnd = 2 => "run-end",
    }
}

wire_enum! {
    /// Outcomes of a trial.
    pub enum Outcome {
        /// Not decided (Start / RunEnd events).
        None = 0 => "none",
        /// The ball reached a receiver without interception.
        PasserSuccess = 1 => "passer",
        /// The interceptor touched or blocked the ball.
        InterceptorSuccess = 2 => "interceptor",
        /// Time-out: neither succeeded.
        Draw = 3 => "draw",
    }
}

/// Largest image width a camera frame sample can hold.
pub const MAX_IMAGE_WIDTH: usize = 640;
/// Largest image height a camera frame sample can hold.
pub const MAX_IMAGE_HEIGHT: usize = 480;
/// Bytes of the pixel buffer (RGB8, row-major, rows packed at `width * 3`).
pub const MAX_IMAGE_BYTES: usize = MAX_IMAGE_WIDTH * MAX_IMAGE_HEIGHT * 3;

/// The pixel buffer of a camera frame: a variable-length tail in a recording (only
/// `width * height * 3` bytes are used and stored).
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(transparent)]
pub struct Image(pub [u8; MAX_IMAGE_BYTES]);

/// Most boxes a camera frame can name as where it changed ([`CameraFrame::changed`]).
pub const MAX_CHANGED_BOXES: usize = 16;

wire! {
    /// A box of pixels, columns `x0..x1` by rows `y0..y1` (empty when `x0 == x1` or `y0 == y1`).
    pub struct PixelBox {
        /// First column.
        pub x0: u16,
        /// One past the last column.
        pub x1: u16,
        /// First row.
        pub y0: u16,
        /// One past the last row.
        pub y1: u16,
    }
}

impl PixelBox {
    /// True if the box is well formed (`x0 <= x1`, `y0 <= y1`) and inside a `width` x `height`
    /// image.
    pub fn fits(&self, width: u16, height: u16) -> bool {
        self.x0 <= self.x1 && self.x1 <= width && self.y0 <= self.y1 && self.y1 <= height
    }
}

wire! {
    /// One RGB image of one camera. A sensor sample: it knows nothing of trials (those are in
    /// the trial events and the ground truth). Large: always written in place in a loaned sample,
    /// never built on the stack.
    ///
    /// A publisher that knows where its image changed since its previous one (the simulator's
    /// renderer: only where discs were and are) says so ([`CameraFrame::set_changed`]), so a
    /// recorder reads and compares only those pixels. A frame that says nothing
    /// (`changed_since_ns` = 0, what [`CameraFrame::set_meta`] leaves) may differ anywhere.
    pub struct CameraFrame {
        /// [`Agent`] as u8.
        pub agent: u8,
        /// [`CameraKind`] as u8.
        pub camera: u8,
        /// Image width in pixels (<= [`MAX_IMAGE_WIDTH`]).
        pub width: u16,
        /// Image height in pixels (<= [`MAX_IMAGE_HEIGHT`]).
        pub height: u16,
        /// Boxes used in `changed` (<= [`MAX_CHANGED_BOXES`]).
        pub changed_boxes: u16,
        /// Capture time of the image on the run's clock (`CLOCK_MONOTONIC` ns): the driver's
        /// timestamp for a real camera, the render time for the simulator.
        pub capture_ns: u64,
        /// `capture_ns` of the frame of this camera that `changed` is relative to: outside those
        /// boxes this image's pixels are that frame's. 0: unknown, the image may differ anywhere.
        pub changed_since_ns: u64,
        /// Where the image may differ from the frame `changed_since_ns` names.
        pub changed: [PixelBox; MAX_CHANGED_BOXES],
        /// RGB8 pixels, `width * height * 3` bytes used, packed rows.
        pub pixels: Image,
    }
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
    /// Capture time, `CLOCK_MONOTONIC` ns.
    pub capture_ns: u64,
}

impl CameraFrame {
    /// Writes the metadata into a (loaned) frame, leaving the pixel bytes as they were, and
    /// returns the used part of the image for the caller to render into. Nothing is copied.
    pub fn set_meta(&mut self, meta: CameraFrameMeta) -> Result<&mut [u8], WireError> {
        if meta.width as usize > MAX_IMAGE_WIDTH || meta.height as usize > MAX_IMAGE_HEIGHT {
            return Err(WireError::ImageTooLarge { width: meta.width, height: meta.height });
        }
        self.agent = meta.agent.into();
        self.camera = meta.camera.into();
        self.width = meta.width;
        self.height = meta.height;
        self.capture_ns = meta.capture_ns;
        self.changed_since_ns = 0;
        self.changed_boxes = 0;
        Ok(self.image_mut())
    }

    /// States that outside `boxes` this image is the one captured at `since_ns` (this camera's
    /// previous frame). More boxes than [`MAX_CHANGED_BOXES`] are stated as the one box around
    /// them all; boxes are clipped to the image. Call it after [`CameraFrame::set_meta`].
    pub fn set_changed(&mut self, since_ns: u64, boxes: &[PixelBox]) {
        let clip = |b: &PixelBox| {
            let (x1, y1) = (b.x1.min(self.width), b.y1.min(self.height));
            PixelBox { x0: b.x0.min(x1), x1, y0: b.y0.min(y1), y1 }
        };
        let n = if boxes.len() <= MAX_CHANGED_BOXES {
            for (slot, b) in self.changed.iter_mut().zip(boxes) {
                *slot = clip(b);
            }
            boxes.len()
        } else {
            let around = boxes.iter().fold(PixelBox { x0: u16::MAX, x1: 0, y0: u16::MAX, y1: 0 }, |a, b| PixelBox { x0: a.x0.min(b.x0), x1: a.x1.max(b.x1), y0: a.y0.min(b.y0), y1: a.y1.max(b.y1) });
            self.changed[0] = clip(&around);
            1
        };
        self.changed_boxes = n as u16;
        self.changed_since_ns = since_ns;
    }

    /// Where this image may differ from the frame captured at the returned time, if its
    /// publisher said ([`CameraFrame::set_changed`]); `None`: it may differ anywhere.
    pub fn changes(&self) -> Option<(u64, &[PixelBox])> {
        let n = self.changed_boxes as usize;
        (self.changed_since_ns != 0 && n <= MAX_CHANGED_BOXES).then(|| (self.changed_since_ns, &self.changed[..n]))
    }

    /// Metadata of this frame; an error if the agent or camera byte is unknown.
    pub fn meta(&self) -> Result<CameraFrameMeta, WireError> {
        Ok(CameraFrameMeta { agent: Agent::try_from(self.agent)?, camera: CameraKind::try_from(self.camera)?, width: self.width, height: self.height, capture_ns: self.capture_ns })
    }

    /// Number of pixel bytes in use (`width * height * 3`, clamped to the buffer).
    pub fn image_len(&self) -> usize {
        (self.width as usize * self.height as usize * 3).min(MAX_IMAGE_BYTES)
    }

    /// The used pixel bytes.
    pub fn image(&self) -> &[u8] {
        &self.pixels.0[..self.image_len()]
    }

    /// The used pixel bytes, writable.
    pub fn image_mut(&mut self) -> &mut [u8] {
        let n = self.image_len();
        &mut self.pixels.0[..n]
    }

    /// Bytes of the header part plus the used image: what a recording stores.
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

wire! {
    /// Continuous features of a percept. Image coordinates are normalised to [-1, 1]
    /// (x to the right, y downwards); angles are radians in (-pi, pi], counter-clockwise,
    /// 0 = straight ahead of the robot. A feature whose object is not visible is 0 and its flag clear.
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

    /// What perception extracted from one agent's two camera frames of one frame.
    pub struct Percept {
        /// [`Agent`] as u8.
        pub agent: u8,
        /// Reserved, zero.
        pub reserved: u8,
        /// `VIS_*` flags.
        pub visible: u16,
        /// Trial number (from the trial events; 0 = no trial running).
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
}

/// Largest number of learning modules whose reliability a command reports.
pub const MAX_MODULES: usize = 8;

/// No action / no module.
pub const NONE_U16: u16 = u16::MAX;

wire! {
    /// A velocity command of one agent for one frame, plus what the learner did to choose it.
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

    /// Start and end of trials, and the end of the run.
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

    /// A recorder's flow-control acknowledgement: it drained every queue and `frame` is the
    /// newest frame every per-frame service delivered. A lockstep source waits for it so a
    /// recording loses nothing (see `log/ack`).
    pub struct Ack {
        /// Newest frame received on every per-frame service (after a full drain of every queue).
        pub frame: u64,
        /// Samples the recorder received so far (all topics).
        pub samples: u64,
    }

    /// A source's request to a recorder to drain its queues now: sent when the source has run
    /// half its lag ahead of the acknowledgements (lockstep) or after every frame (realtime),
    /// so the recorder wakes once per batch of frames instead of at every sample (see
    /// `log/drain`).
    pub struct DrainRequest {
        /// The newest frame the source has published.
        pub frame: u64,
        /// The newest frame the recorder had acknowledged to the source (`u64::MAX`: none).
        pub acked: u64,
    }
}

wire_enum! {
    /// What a motor driver is doing with one robot's wheels.
    pub enum DriveState {
        /// Commands are executed.
        Running = 0 => "running",
        /// No command arrived within the watchdog time: the wheels are held at zero.
        Watchdog = 1 => "watchdog",
        /// The e-stop is engaged (latched until re-armed): the wheels are held at zero.
        EStopped = 2 => "estop",
        /// The driver is shutting down: the wheels were set to zero.
        Stopped = 3 => "stopped",
    }
}

wire_enum! {
    /// What an [`EStop`] sample asks for.
    pub enum EStopAction {
        /// Stop every motor now and keep it stopped (latched).
        Engage = 0 => "engage",
        /// Release a latched e-stop (an explicit operator action).
        Rearm = 1 => "rearm",
    }
}

wire_enum! {
    /// What an operator asks the referee for ([`TrialRequest`]).
    pub enum TrialAction {
        /// Start the next trial.
        Start = 0 => "start",
        /// End the running trial: the passer succeeded.
        Passer = 1 => "passer",
        /// End the running trial: the interceptor succeeded.
        Interceptor = 2 => "interceptor",
        /// End the running trial as a draw.
        Draw = 3 => "draw",
        /// Pause the referee's automatic decisions (the running trial stays open).
        Pause = 4 => "pause",
        /// Resume the referee's automatic decisions.
        Resume = 5 => "resume",
    }
}

/// Most wheels a [`WheelSpeeds`] sample carries.
pub const MAX_WHEELS: usize = 4;

wire! {
    /// What a motor driver sent to one robot's wheels for one command (or watchdog tick).
    pub struct WheelSpeeds {
        /// [`Agent`] as u8.
        pub agent: u8,
        /// [`DriveState`] as u8.
        pub state: u8,
        /// Wheels in use (first `n_wheels` of `speeds`).
        pub n_wheels: u8,
        /// Reserved, zero.
        pub reserved: u8,
        /// Wheel angular speeds sent to the board (rad/s, positive drives the robot forward).
        pub speeds: [f32; MAX_WHEELS],
        /// Commands clamped so far (not executable as asked: a wheel over its limit, vy on a
        /// differential drive).
        pub clamped: u32,
        /// Commands rejected so far (non-finite values); they never reached a motor.
        pub rejected: u32,
        /// Watchdog stops so far (no command within the watchdog time).
        pub watchdog_stops: u32,
    }

    /// A software e-stop: engage latches every motor driver of the run at zero until a re-arm.
    pub struct EStop {
        /// [`EStopAction`] as u8.
        pub action: u8,
        /// Reserved, zero.
        pub reserved: u8,
        /// Reserved, zero.
        pub reserved2: u16,
        /// Process id of the sender (for the log).
        pub sender_pid: u32,
    }

    /// An operator's request to the referee.
    pub struct TrialRequest {
        /// [`TrialAction`] as u8.
        pub action: u8,
        /// Reserved, zero.
        pub reserved: u8,
        /// Reserved, zero.
        pub reserved2: u16,
        /// Process id of the sender (for the log).
        pub sender_pid: u32,
    }

    /// The referee's state, republished on every change (history 1: a late operator sees it).
    pub struct RefereeState {
        /// 1 while a trial runs.
        pub running: u8,
        /// 1 while automatic decisions are paused.
        pub paused: u8,
        /// Reserved, zero.
        pub reserved: u16,
        /// The running trial, or the last one (0: none yet).
        pub trial: u32,
        /// Trials ended so far.
        pub ended: u32,
        /// Operator requests refused so far (they did not fit the state).
        pub refused: u32,
        /// Operator requests applied so far.
        pub applied: u32,
    }
}

impl Default for Percept {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}
impl Default for Command {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}
impl Default for GroundTruth {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl TrialEvent {
    /// The event's kind; an error for an unknown byte.
    pub fn kind(&self) -> Result<TrialEventKind, WireError> {
        TrialEventKind::try_from(self.kind)
    }

    /// The event's outcome; an error for an unknown byte.
    pub fn outcome(&self) -> Result<Outcome, WireError> {
        Outcome::try_from(self.outcome)
    }
}

/// What every sample type of the contract is: plain data that crosses processes, with a
/// versioned type name, its layout, the bytes a recording keeps and whether it ends a run.
pub trait Sample: Pod + Layout + core::fmt::Debug + Send + 'static {
    /// Versioned type name (`rivals/<Type>/v<N>`): processes with another layout refuse it.
    const TYPE_NAME: &'static str;
    /// Bytes of the payload worth keeping (a camera frame: its used image only).
    fn used_bytes(&self) -> usize {
        size_of::<Self>()
    }
    /// True for the sample that ends a run ([`TrialEventKind::RunEnd`]).
    fn ends_run(&self) -> bool {
        false
    }
    /// Checks what no honest publisher sends: unknown enum values, non-finite numbers, sizes
    /// out of range. Receivers drop (and count) a sample that fails it, so garbage from a broken
    /// or hostile publisher never reaches a node.
    fn check(&self) -> Result<(), WireError> {
        Ok(())
    }
}

/// A sample type's name, one of its fields, and the names of that field's values.
type EnumField = (&'static str, &'static str, &'static [(u8, &'static str)]);

/// The fields that hold a wire enum, by sample type and field name: one table, so schemas and
/// decoders can name the values (`outcome=passer`, not `outcome=1`).
const ENUM_FIELDS: &[EnumField] = &[
    (TrialEvent::TYPE_NAME, "kind", TrialEventKind::NAMES),
    (TrialEvent::TYPE_NAME, "outcome", Outcome::NAMES),
    (CameraFrame::TYPE_NAME, "agent", Agent::NAMES),
    (CameraFrame::TYPE_NAME, "camera", CameraKind::NAMES),
    (Percept::TYPE_NAME, "agent", Agent::NAMES),
    (Command::TYPE_NAME, "agent", Agent::NAMES),
    (WheelSpeeds::TYPE_NAME, "agent", Agent::NAMES),
    (WheelSpeeds::TYPE_NAME, "state", DriveState::NAMES),
    (EStop::TYPE_NAME, "action", EStopAction::NAMES),
    (TrialRequest::TYPE_NAME, "action", TrialAction::NAMES),
];

/// The names of the values of field `field` of sample type `type_name`, if it holds an enum.
pub fn field_enum(type_name: &str, field: &str) -> Option<&'static [(u8, &'static str)]> {
    ENUM_FIELDS.iter().find(|(t, f, _)| *t == type_name && *f == field).map(|(_, _, names)| *names)
}

/// `Err` naming `field` unless every value is finite.
fn finite(field: &'static str, values: &[f32]) -> Result<(), WireError> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => Err(WireError::BadField { field, why: format!("{v} is not a finite number") }),
    }
}

/// Implements [`Sample`] with the type's versioned name.
#[macro_export]
macro_rules! sample {
    ($t:ty, $name:literal) => {
        impl $crate::Sample for $t {
            const TYPE_NAME: &'static str = $name;
        }
    };
}

sample!(Header, "rivals/Header/v1");
sample!(Ack, "rivals/Ack/v1");
sample!(DrainRequest, "rivals/DrainRequest/v1");

impl Sample for Percept {
    const TYPE_NAME: &'static str = "rivals/Percept/v1";
    fn check(&self) -> Result<(), WireError> {
        Agent::try_from(self.agent)?;
        let f = &self.features;
        let values = [
            f.ball_front_x,
            f.ball_front_y,
            f.opponent_front_x,
            f.opponent_front_y,
            f.ball_omni_angle,
            f.ball_omni_dist,
            f.opponent_omni_angle,
            f.receiver_left_omni_angle,
            f.receiver_right_omni_angle,
        ];
        finite("features", &values)
    }
}

impl Sample for Command {
    const TYPE_NAME: &'static str = "rivals/Command/v1";
    fn check(&self) -> Result<(), WireError> {
        Agent::try_from(self.agent)?;
        finite("vx, vy, w", &[self.vx, self.vy, self.w])?;
        if self.n_modules as usize > MAX_MODULES {
            return Err(WireError::BadField { field: "n_modules", why: format!("{} is more than {MAX_MODULES}", self.n_modules) });
        }
        if self.is_macro > 1 {
            return Err(WireError::BadField { field: "is_macro", why: format!("{} is not 0 or 1", self.is_macro) });
        }
        Ok(())
    }
}

impl Sample for GroundTruth {
    const TYPE_NAME: &'static str = "rivals/GroundTruth/v1";
    fn check(&self) -> Result<(), WireError> {
        finite("ball", &self.ball)?;
        finite("robots", self.robots.as_flattened())
    }
}

impl Sample for CameraFrame {
    const TYPE_NAME: &'static str = "rivals/CameraFrame/v3";
    fn used_bytes(&self) -> usize {
        CameraFrame::used_bytes(self)
    }
    fn check(&self) -> Result<(), WireError> {
        self.meta()?;
        if self.width as usize > MAX_IMAGE_WIDTH || self.height as usize > MAX_IMAGE_HEIGHT {
            return Err(WireError::ImageTooLarge { width: self.width, height: self.height });
        }
        if self.changed_boxes as usize > MAX_CHANGED_BOXES {
            return Err(WireError::BadField { field: "changed_boxes", why: format!("{} is more than {MAX_CHANGED_BOXES}", self.changed_boxes) });
        }
        if let Some(b) = self.changed[..self.changed_boxes as usize].iter().find(|b| !b.fits(self.width, self.height)) {
            return Err(WireError::BadField { field: "changed", why: format!("box {}..{} x {}..{} is not inside the {}x{} image", b.x0, b.x1, b.y0, b.y1, self.width, self.height) });
        }
        Ok(())
    }
}
impl Sample for TrialEvent {
    const TYPE_NAME: &'static str = "rivals/TrialEvent/v1";
    fn ends_run(&self) -> bool {
        self.kind() == Ok(TrialEventKind::RunEnd)
    }
    fn check(&self) -> Result<(), WireError> {
        self.kind()?;
        self.outcome()?;
        if !matches!(self.receiver, 0 | 1 | 255) {
            return Err(WireError::BadField { field: "receiver", why: format!("{} is not 0, 1 or 255", self.receiver) });
        }
        Ok(())
    }
}

impl Sample for WheelSpeeds {
    const TYPE_NAME: &'static str = "rivals/WheelSpeeds/v1";
    fn check(&self) -> Result<(), WireError> {
        Agent::try_from(self.agent)?;
        DriveState::try_from(self.state)?;
        if self.n_wheels as usize > MAX_WHEELS {
            return Err(WireError::BadField { field: "n_wheels", why: format!("{} is more than {MAX_WHEELS}", self.n_wheels) });
        }
        finite("speeds", &self.speeds)
    }
}

impl Sample for EStop {
    const TYPE_NAME: &'static str = "rivals/EStop/v1";
    fn check(&self) -> Result<(), WireError> {
        EStopAction::try_from(self.action).map(|_| ())
    }
}

impl Sample for TrialRequest {
    const TYPE_NAME: &'static str = "rivals/TrialRequest/v1";
    fn check(&self) -> Result<(), WireError> {
        TrialAction::try_from(self.action).map(|_| ())
    }
}

impl Sample for RefereeState {
    const TYPE_NAME: &'static str = "rivals/RefereeState/v1";
    fn check(&self) -> Result<(), WireError> {
        if self.running > 1 || self.paused > 1 {
            return Err(WireError::BadField { field: "running, paused", why: "not 0 or 1".into() });
        }
        Ok(())
    }
}

impl EStop {
    /// The action; an error for an unknown byte.
    pub fn action(&self) -> Result<EStopAction, WireError> {
        EStopAction::try_from(self.action)
    }
}

impl TrialRequest {
    /// The action; an error for an unknown byte.
    pub fn action(&self) -> Result<TrialAction, WireError> {
        TrialAction::try_from(self.action)
    }
}

macro_rules! assert_layout {
    ($t:ty, $size:expr, $align:expr) => {
        const _: () = assert!(size_of::<$t>() == $size, concat!("size of ", stringify!($t)));
        const _: () = assert!(core::mem::align_of::<$t>() == $align, concat!("align of ", stringify!($t)));
    };
}

assert_layout!(Header, 40, 8);
assert_layout!(PixelBox, 8, 2);
assert_layout!(CameraFrame, 24 + 8 * MAX_CHANGED_BOXES + MAX_IMAGE_BYTES, 8);
assert_layout!(PerceptFeatures, 48, 4);
assert_layout!(Percept, 20 + 48, 4);
assert_layout!(Command, 20 + 4 * MAX_MODULES, 4);
assert_layout!(GroundTruth, 8 + 16 + 48, 4);
assert_layout!(TrialEvent, 16, 4);
assert_layout!(Ack, 16, 8);
assert_layout!(DrainRequest, 16, 8);
assert_layout!(WheelSpeeds, 4 + 16 + 12, 4);
assert_layout!(EStop, 8, 4);
assert_layout!(TrialRequest, 8, 4);
assert_layout!(RefereeState, 20, 4);
