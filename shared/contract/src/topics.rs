//! The services of a run: name, payload type and QoS, defined once so every process opens each
//! service with the same builder.

use core::marker::PhantomData;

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
    /// Publishers the service admits.
    pub max_publishers: usize,
    /// Samples a subscriber may hold at once.
    pub max_borrowed: usize,
}

impl Qos {
    /// Large sensor samples: few subscribers, short queues (consumers want the latest frame).
    pub const SENSOR: Qos = Qos {
        subscriber_buffer: 4,
        history: 0,
        max_subscribers: 4,
        max_publishers: 2,
        max_borrowed: 2,
    };
    /// Small per-frame state samples.
    pub const STATE: Qos = Qos {
        subscriber_buffer: 16,
        history: 0,
        max_subscribers: 8,
        max_publishers: 2,
        max_borrowed: 2,
    };
    /// Rare events that must not be missed by a consumer that drains once per frame.
    pub const EVENTS: Qos = Qos {
        subscriber_buffer: 64,
        history: 0,
        max_subscribers: 8,
        max_publishers: 2,
        max_borrowed: 2,
    };
}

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicInfo {
    /// Service name.
    pub name: &'static str,
    /// Versioned type name of the payload.
    pub type_name: &'static str,
    /// Payload size in bytes.
    pub size: usize,
}

/// Camera frames of the passer's front camera.
pub const CAMERA_PASSER_FRONT: Topic<CameraFrame> = Topic::new("camera/passer/front", Qos::SENSOR);
/// Camera frames of the passer's omni-directional camera.
pub const CAMERA_PASSER_OMNI: Topic<CameraFrame> = Topic::new("camera/passer/omni", Qos::SENSOR);
/// Camera frames of the interceptor's front camera.
pub const CAMERA_INTERCEPTOR_FRONT: Topic<CameraFrame> =
    Topic::new("camera/interceptor/front", Qos::SENSOR);
/// Camera frames of the interceptor's omni-directional camera.
pub const CAMERA_INTERCEPTOR_OMNI: Topic<CameraFrame> =
    Topic::new("camera/interceptor/omni", Qos::SENSOR);
/// Percepts of the passer.
pub const PERCEPT_PASSER: Topic<Percept> = Topic::new("percept/passer", Qos::STATE);
/// Percepts of the interceptor.
pub const PERCEPT_INTERCEPTOR: Topic<Percept> = Topic::new("percept/interceptor", Qos::STATE);
/// Velocity commands of the passer.
pub const COMMAND_PASSER: Topic<Command> = Topic::new("command/passer", Qos::STATE);
/// Velocity commands of the interceptor.
pub const COMMAND_INTERCEPTOR: Topic<Command> = Topic::new("command/interceptor", Qos::STATE);
/// Ground truth of the simulated world.
pub const GROUND_TRUTH: Topic<GroundTruth> = Topic::new("world/ground_truth", Qos::STATE);
/// Trial start / end and run end.
pub const TRIAL_EVENTS: Topic<TrialEvent> = Topic::new("world/trial_events", Qos::EVENTS);
/// Flow control of a recorder: the lockstep simulator waits for it (see [`Ack`]).
pub const LOG_ACK: Topic<Ack> = Topic::new("log/ack", Qos::STATE);
/// Clock ticks of the runtime tests and benchmarks.
pub const TEST_TICK: Topic<Tick> = Topic::new("test/tick", Qos::STATE);
/// Acknowledgements of the runtime tests and benchmarks.
pub const TEST_ACK: Topic<Tick> = Topic::new("test/ack", Qos::STATE);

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

macro_rules! info {
    ($topic:expr, $t:ty, $name:literal) => {
        TopicInfo { name: $topic.name, type_name: $name, size: core::mem::size_of::<$t>() }
    };
}

/// Every topic of the contract, with its payload type name and size.
pub const ALL_TOPICS: &[TopicInfo] = &[
    info!(CAMERA_PASSER_FRONT, CameraFrame, "rivals/CameraFrame/v1"),
    info!(CAMERA_PASSER_OMNI, CameraFrame, "rivals/CameraFrame/v1"),
    info!(CAMERA_INTERCEPTOR_FRONT, CameraFrame, "rivals/CameraFrame/v1"),
    info!(CAMERA_INTERCEPTOR_OMNI, CameraFrame, "rivals/CameraFrame/v1"),
    info!(PERCEPT_PASSER, Percept, "rivals/Percept/v1"),
    info!(PERCEPT_INTERCEPTOR, Percept, "rivals/Percept/v1"),
    info!(COMMAND_PASSER, Command, "rivals/Command/v1"),
    info!(COMMAND_INTERCEPTOR, Command, "rivals/Command/v1"),
    info!(GROUND_TRUTH, GroundTruth, "rivals/GroundTruth/v1"),
    info!(TRIAL_EVENTS, TrialEvent, "rivals/TrialEvent/v1"),
    info!(LOG_ACK, Ack, "rivals/Ack/v1"),
    info!(TEST_TICK, Tick, "rivals/Tick/v1"),
    info!(TEST_ACK, Tick, "rivals/Tick/v1"),
];

/// Something done with one typed topic chosen by its service name at run time (recorder,
/// replay and introspection open services by name).
pub trait TopicVisitor {
    /// What the visit gives.
    type Output;
    /// Called with the typed topic.
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output;
}

/// Calls `v` with the typed topic of service `name`; `None` if the contract has none.
pub fn visit<V: TopicVisitor>(name: &str, v: V) -> Option<V::Output> {
    macro_rules! by_name {
        ($($t:ident),*) => {
            $(if name == $t.name { return Some(v.visit(&$t)); })*
        };
    }
    by_name!(
        CAMERA_PASSER_FRONT,
        CAMERA_PASSER_OMNI,
        CAMERA_INTERCEPTOR_FRONT,
        CAMERA_INTERCEPTOR_OMNI,
        PERCEPT_PASSER,
        PERCEPT_INTERCEPTOR,
        COMMAND_PASSER,
        COMMAND_INTERCEPTOR,
        GROUND_TRUTH,
        TRIAL_EVENTS,
        LOG_ACK,
        TEST_TICK,
        TEST_ACK
    );
    None
}

/// Looks a topic up by service name.
pub fn find(name: &str) -> Option<&'static TopicInfo> {
    ALL_TOPICS.iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn topic_infos_agree_with_the_types() {
        // SAFETY: type_name only returns a static string.
        unsafe {
            assert_eq!(find("camera/passer/omni").unwrap().type_name, CameraFrame::type_name());
            assert_eq!(find("percept/passer").unwrap().type_name, Percept::type_name());
            assert_eq!(find("command/interceptor").unwrap().type_name, Command::type_name());
            assert_eq!(find("world/ground_truth").unwrap().type_name, GroundTruth::type_name());
            assert_eq!(find("world/trial_events").unwrap().type_name, TrialEvent::type_name());
            assert_eq!(find("test/tick").unwrap().type_name, Tick::type_name());
        }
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
    fn every_type_name_carries_a_version() {
        for t in ALL_TOPICS {
            assert!(t.type_name.starts_with("rivals/") && t.type_name.contains("/v"), "{}", t.type_name);
        }
    }

    #[test]
    fn camera_frame_is_written_in_place() {
        let mut slot: Box<core::mem::MaybeUninit<CameraFrame>> = Box::new_zeroed();
        let meta = CameraFrameMeta {
            agent: Agent::Interceptor,
            camera: CameraKind::Omni,
            width: 8,
            height: 4,
            trial: 3,
            trial_frame: 9,
        };
        let frame = CameraFrame::init_in_place(&mut slot, meta);
        frame.image_mut().fill(7);
        assert_eq!(frame.image().len(), 8 * 4 * 3);
        assert_eq!(frame.meta(), Some(meta));
        assert_eq!(frame.pixels[8 * 4 * 3], 0, "bytes past the image are untouched");
    }
}
