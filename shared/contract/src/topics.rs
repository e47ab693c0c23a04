//! The services of a run: name, payload type and QoS, defined once so every process opens each
//! service with the same builder.

use core::marker::PhantomData;

use crate::layout::{Field, Layout};
use crate::samples::*;

/// Quality-of-service settings of a publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a subscriber queue holds before the oldest is dropped (safe overflow).
    pub subscriber_buffer: usize,
    /// Samples a late subscriber receives from the past.
    pub history: usize,
    /// Subscribers the service admits (memory is preallocated for all of them).
    pub max_subscribers: usize,
    /// Publishers the service admits. 1 makes the topic single-writer: one process of a run
    /// publishes it, and the bus refuses a second publisher (iceoryx2's own limit).
    pub max_publishers: usize,
    /// Samples a subscriber may hold at once.
    pub max_borrowed: usize,
    /// Samples come only when someone acts (an operator's request, an e-stop): a run may end
    /// without one, and nobody waits for them.
    pub on_demand: bool,
    /// Samples the queue of a subscriber that drains in batches holds (a recorder's passive
    /// inputs, see [`Qos::drained`]).
    pub drained_buffer: usize,
}

impl Qos {
    /// Large sensor samples: few subscribers, short queues (consumers want the latest frame).
    pub const SENSOR: Qos = Qos { subscriber_buffer: 4, history: 0, max_subscribers: 4, max_publishers: 1, max_borrowed: 2, on_demand: false, drained_buffer: SENSOR_DRAINED };
    /// Small per-frame state samples.
    pub const STATE: Qos = Qos { subscriber_buffer: 16, history: 0, max_subscribers: 12, max_publishers: 1, max_borrowed: 2, on_demand: false, drained_buffer: SMALL_DRAINED };
    /// Acknowledgements: small, and every recorder of a run may send its own.
    pub const ACKS: Qos = Qos { max_publishers: 4, ..Qos::STATE };
    /// Drain requests: small, and every source of a run (a robot's cameras) may send its own.
    pub const DRAINS: Qos = Qos { max_publishers: 8, ..Qos::STATE };
    /// Requests several operators may send, each one acted on once.
    pub const REQUESTS: Qos = Qos { max_publishers: 4, on_demand: true, ..Qos::EVENTS };
    /// A state republished at every frame; a late subscriber gets the newest at once.
    pub const STATUS: Qos = Qos { history: 1, ..Qos::STATE };
    /// Rare events that must not be missed by a consumer that drains once per frame.
    pub const EVENTS: Qos = Qos { subscriber_buffer: 64, history: 0, max_subscribers: 16, max_publishers: 1, max_borrowed: 2, on_demand: false, drained_buffer: SMALL_DRAINED };

    /// The depth of a queue drained in batches: [`Qos::drained_buffer`], at least
    /// [`Qos::subscriber_buffer`].
    pub const fn drained(&self) -> usize {
        if self.drained_buffer > self.subscriber_buffer { self.drained_buffer } else { self.subscriber_buffer }
    }
}

/// A recorder's passive queue of camera frames: 64 frames. A lockstep source runs at most the
/// shortest recorded queue minus one frames ahead of a recorder's acknowledgements
/// ([`recorder_lag`]), so the recorder can wake once per batch (asked to drain at half of that).
/// Measured, 100 lockstep trials of `launch/record.toml`, 3 alternating rounds in one build:
/// batches of 31 frames (64-deep queues) against 7 (16-deep) recorded the small services at
/// 15595 / 14915 / 15487 frames/s against 15120 / 14078 / 12619, every service at
/// 8452 / 7968 / 6791 against 7348 / 7395 / 6519 (faster in 6 of 6); with camera frames, batches
/// of 127 (256-deep) gained nothing over 31 (every service 7526 / 6385 / 6471 against
/// 7758 / 6879 / 7100): each frame a source draws then goes to a slot last used 256 frames ago.
pub const SENSOR_DRAINED: usize = 64;

/// A recorder's passive queue of small samples (percepts, commands, ground truth, events):
/// 1024, so a recording without camera frames drains once a trial (the trial events wake the
/// recorder) instead of every 31 frames. Measured 2026-12-21, 300 lockstep trials in
/// alternating rounds against 64: recorder CPU -23 % / -18 %, the run +2.0 % / +1.6 %. The
/// emulated-robot test's failures first seen with it (`tests/robot.rs`) had two causes that
/// were not the depth and are fixed: the recorder ended at the run's end event, before the
/// drivers' last wheel speeds; and a driver stalled past its servos' bus watchdog left them
/// tripped (refusing every goal) without knowing it.
pub const SMALL_DRAINED: usize = 1024;

/// Frames a lockstep source may run ahead of the acknowledgements of a recorder whose passive
/// queues are those of `recorded` (their shortest minus one); [`SAFE_RECORDER_LAG`] if it
/// records nothing of the contract.
pub fn recorder_lag<'a>(recorded: impl IntoIterator<Item = &'a str>) -> u64 {
    recorded.into_iter().filter_map(find).map(|t| t.qos.drained() as u64 - 1).min().unwrap_or(SAFE_RECORDER_LAG)
}

/// The shortest (`longest == false`) or longest passive queue of the contract.
const fn drained_extreme(longest: bool) -> usize {
    let mut found = if longest { 0 } else { usize::MAX };
    let mut i = 0;
    while i < ALL_TOPICS.len() {
        let depth = ALL_TOPICS[i].qos.drained();
        if (longest && depth > found) || (!longest && depth < found) {
            found = depth;
        }
        i += 1;
    }
    found
}

/// The lag every recorder admits, whatever it records (the shortest passive queue of the
/// contract minus one): what a source assumes when the launcher did not say.
pub const SAFE_RECORDER_LAG: u64 = drained_extreme(false) as u64 - 1;

/// The largest lag any recorder admits (the longest passive queue of the contract minus one):
/// a larger one is not a lag of this contract.
pub const MAX_RECORDER_LAG: u64 = drained_extreme(true) as u64 - 1;

/// A typed service of the run.
#[derive(Debug)]
pub struct Topic<T> {
    /// Service name, relative to the run (e.g. `camera/passer/front`).
    pub name: &'static str,
    /// QoS every process opens the service with.
    pub qos: Qos,
    _payload: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    /// Declares a topic.
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Topic { name, qos, _payload: PhantomData }
    }
}

/// Untyped description of a topic, for tools (launcher validation, logger, introspection).
#[derive(Debug, Clone, Copy)]
pub struct TopicInfo {
    /// Service name.
    pub name: &'static str,
    /// Versioned type name of the payload.
    pub type_name: &'static str,
    /// Payload size in bytes.
    pub size: usize,
    /// QoS.
    pub qos: Qos,
    /// The payload's layout.
    pub fields: fn() -> Vec<Field>,
}

impl Qos {
    /// True if one process of a run publishes the topic (see [`Qos::max_publishers`]).
    pub const fn single_writer(&self) -> bool {
        self.max_publishers == 1
    }
}

impl PartialEq for TopicInfo {
    fn eq(&self, other: &Self) -> bool {
        (self.name, self.type_name, self.size, self.qos) == (other.name, other.type_name, other.size, other.qos)
    }
}
impl Eq for TopicInfo {}

impl<T: Sample> Topic<T> {
    /// The untyped description.
    pub fn info(&self) -> TopicInfo {
        TopicInfo { name: self.name, type_name: T::TYPE_NAME, size: core::mem::size_of::<T>(), qos: self.qos, fields: <T as Layout>::fields }
    }
}

/// Something done with one typed topic chosen by its service name at run time (recorder,
/// replay, introspection and the node runtimes open services by name).
pub trait TopicVisitor {
    /// What the visit gives.
    type Output;
    /// Called with the typed topic.
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output;
}

/// Declares every topic of the contract once: the typed constants, [`ALL_TOPICS`] and the
/// by-name dispatch [`visit`] are generated from this one list.
macro_rules! topics {
    ($( $(#[$meta:meta])* $konst:ident : $t:ty = $name:literal, $qos:ident; )*) => {
        $( $(#[$meta])* pub const $konst: Topic<$t> = Topic::new($name, Qos::$qos); )*

        /// Every topic of the contract, with its payload type name, size and layout.
        pub const ALL_TOPICS: &[TopicInfo] = &[
            $( TopicInfo { name: $name, type_name: <$t as Sample>::TYPE_NAME, size: core::mem::size_of::<$t>(), qos: Qos::$qos, fields: <$t as Layout>::fields }, )*
        ];

        /// Calls `v` with the typed topic of service `name`; `None` if the contract has none.
        pub fn visit<V: TopicVisitor>(name: &str, v: V) -> Option<V::Output> {
            $( if name == $name { return Some(v.visit(&$konst)); } )*
            None
        }
    };
}

topics! {
    /// Camera frames of the passer's front camera.
    CAMERA_PASSER_FRONT: CameraFrame = "camera/passer/front", SENSOR;
    /// Camera frames of the passer's omni-directional camera.
    CAMERA_PASSER_OMNI: CameraFrame = "camera/passer/omni", SENSOR;
    /// Camera frames of the interceptor's front camera.
    CAMERA_INTERCEPTOR_FRONT: CameraFrame = "camera/interceptor/front", SENSOR;
    /// Camera frames of the interceptor's omni-directional camera.
    CAMERA_INTERCEPTOR_OMNI: CameraFrame = "camera/interceptor/omni", SENSOR;
    /// Percepts of the passer.
    PERCEPT_PASSER: Percept = "percept/passer", STATE;
    /// Percepts of the interceptor.
    PERCEPT_INTERCEPTOR: Percept = "percept/interceptor", STATE;
    /// Velocity commands of the passer.
    COMMAND_PASSER: Command = "command/passer", STATE;
    /// Velocity commands of the interceptor.
    COMMAND_INTERCEPTOR: Command = "command/interceptor", STATE;
    /// Ground truth of the simulated world.
    GROUND_TRUTH: GroundTruth = "world/ground_truth", STATE;
    /// Trial start / end and run end.
    TRIAL_EVENTS: TrialEvent = "world/trial_events", EVENTS;
    /// What the passer's motor driver sent to its wheels.
    WHEELS_PASSER: WheelSpeeds = "motors/passer", STATE;
    /// What the interceptor's motor driver sent to its wheels.
    WHEELS_INTERCEPTOR: WheelSpeeds = "motors/interceptor", STATE;
    /// The software e-stop of the run: any operator may send it, every motor driver obeys and
    /// latches it (in the run directory, so it survives a restart of the driver).
    ESTOP: EStop = "robot/estop", REQUESTS;
    /// Operator requests to the referee (`rivals trial ...`).
    TRIAL_REQUESTS: TrialRequest = "referee/requests", REQUESTS;
    /// The referee's state, republished at every frame it sees.
    REFEREE_STATE: RefereeState = "referee/state", STATUS;
    /// Flow control of a recorder: a lockstep source waits for it (see [`Ack`]).
    LOG_ACK: Ack = "log/ack", ACKS;
    /// Flow control of a recorder: a source asks it to drain its queues (see [`DrainRequest`]).
    LOG_DRAIN: DrainRequest = "log/drain", DRAINS;
}

/// The flow-control services between sources and a recorder: not run data, so neither
/// recorded by default nor replayed.
pub const FLOW_CONTROL: [&str; 2] = [LOG_ACK.name, LOG_DRAIN.name];

/// The camera topic of an agent's camera.
pub fn camera(agent: Agent, camera: CameraKind) -> Topic<CameraFrame> {
    match (agent, camera) {
        (Agent::Passer, CameraKind::Front) => CAMERA_PASSER_FRONT,
        (Agent::Passer, CameraKind::Omni) => CAMERA_PASSER_OMNI,
        (Agent::Interceptor, CameraKind::Front) => CAMERA_INTERCEPTOR_FRONT,
        (Agent::Interceptor, CameraKind::Omni) => CAMERA_INTERCEPTOR_OMNI,
    }
}

/// The percept topic of an agent.
pub fn percept(agent: Agent) -> Topic<Percept> {
    match agent {
        Agent::Passer => PERCEPT_PASSER,
        Agent::Interceptor => PERCEPT_INTERCEPTOR,
    }
}

/// The command topic of an agent.
pub fn command(agent: Agent) -> Topic<Command> {
    match agent {
        Agent::Passer => COMMAND_PASSER,
        Agent::Interceptor => COMMAND_INTERCEPTOR,
    }
}

/// The wheel-speed topic of an agent's motor driver.
pub fn wheels(agent: Agent) -> Topic<WheelSpeeds> {
    match agent {
        Agent::Passer => WHEELS_PASSER,
        Agent::Interceptor => WHEELS_INTERCEPTOR,
    }
}

/// Looks a topic up by service name.
pub fn find(name: &str) -> Option<&'static TopicInfo> {
    ALL_TOPICS.iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_infos_agree_with_the_types() {
        assert_eq!(find("camera/passer/omni").unwrap().type_name, CameraFrame::TYPE_NAME);
        assert_eq!(find("percept/passer").unwrap().type_name, Percept::TYPE_NAME);
        assert_eq!(find("command/interceptor").unwrap().type_name, Command::TYPE_NAME);
        assert_eq!(find("world/ground_truth").unwrap(), &GROUND_TRUTH.info());
        assert_eq!(find("world/trial_events").unwrap().type_name, TrialEvent::TYPE_NAME);
        let mut names: Vec<_> = ALL_TOPICS.iter().map(|t| t.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), ALL_TOPICS.len(), "topic names are unique");
    }

    #[test]
    fn every_topic_can_be_visited_by_name() {
        struct Name;
        impl TopicVisitor for Name {
            type Output = &'static str;
            fn visit<T: Sample>(self, topic: &Topic<T>) -> &'static str {
                topic.name
            }
        }
        for t in ALL_TOPICS {
            assert_eq!(visit(t.name, Name), Some(t.name));
        }
        assert_eq!(visit("nope", Name), None);
    }

    #[test]
    fn a_recorder_of_camera_frames_admits_the_shortest_lag() {
        let small = ["percept/passer", "command/passer", "world/ground_truth", "world/trial_events"];
        assert_eq!(recorder_lag(small), SMALL_DRAINED as u64 - 1);
        assert_eq!(recorder_lag(small.into_iter().chain(["camera/passer/omni"])), SENSOR_DRAINED as u64 - 1);
        assert_eq!(recorder_lag(["not/a/topic"]), SAFE_RECORDER_LAG);
        // Whatever a recorder records, the safe lag fits its queues.
        for t in ALL_TOPICS {
            assert!(SAFE_RECORDER_LAG <= recorder_lag([t.name]) && recorder_lag([t.name]) <= MAX_RECORDER_LAG, "{}", t.name);
            assert!(t.qos.drained() >= t.qos.subscriber_buffer, "{}", t.name);
        }
    }

    #[test]
    fn every_type_name_carries_a_version() {
        for t in ALL_TOPICS {
            assert!(t.type_name.starts_with("rivals/") && t.type_name.contains("/v"), "{}", t.type_name);
        }
    }

    #[test]
    fn a_frame_states_where_it_changed_and_a_bad_statement_is_refused() {
        let mut frame: Box<CameraFrame> = bytemuck::zeroed_box();
        let meta = CameraFrameMeta { agent: Agent::Passer, camera: CameraKind::Front, width: 8, height: 4, capture_ns: 5 };
        frame.set_meta(meta).unwrap();
        assert_eq!(frame.changes(), None, "a new image states nothing");
        let b = PixelBox { x0: 1, x1: 3, y0: 0, y1: 2 };
        frame.set_changed(4, &[b, PixelBox { x0: 6, x1: 20, y0: 3, y1: 9 }]);
        assert_eq!(frame.changes(), Some((4, &[b, PixelBox { x0: 6, x1: 8, y0: 3, y1: 4 }][..])), "clipped to the image");
        assert!(frame.check().is_ok());
        frame.set_changed(4, &[b; MAX_CHANGED_BOXES + 1]);
        assert_eq!(frame.changes(), Some((4, &[b][..])), "too many boxes: the one around them all");
        frame.set_meta(meta).unwrap();
        assert_eq!(frame.changes(), None, "the next image in the slot states nothing until told");
        (frame.changed_since_ns, frame.changed_boxes, frame.changed[0]) = (4, 1, PixelBox { x0: 0, x1: 9, y0: 0, y1: 1 });
        assert!(matches!(frame.check(), Err(crate::WireError::BadField { field: "changed", .. })), "a box past the image");
        frame.changed_boxes = MAX_CHANGED_BOXES as u16 + 1;
        assert!(matches!(frame.check(), Err(crate::WireError::BadField { field: "changed_boxes", .. })));
    }

    #[test]
    fn camera_frame_metadata_is_written_in_place() {
        let mut frame: Box<CameraFrame> = bytemuck::zeroed_box();
        frame.pixels.0[8 * 4 * 3] = 9;
        let meta = CameraFrameMeta { agent: Agent::Interceptor, camera: CameraKind::Omni, width: 8, height: 4, capture_ns: 5 };
        frame.set_meta(meta).unwrap().fill(7);
        assert_eq!(frame.image().len(), 8 * 4 * 3);
        assert_eq!(frame.meta().unwrap(), meta);
        assert_eq!(frame.pixels.0[8 * 4 * 3], 9, "bytes past the image are untouched");
        assert!(frame.set_meta(CameraFrameMeta { width: 641, ..meta }).is_err());
        frame.agent = 7;
        assert!(frame.meta().is_err(), "an unknown agent byte is an error");
    }
}
