//! Nodes: the one shape every Rivals process has.
//!
//! A [`Node`] declares its [`Ports`] (inputs and outputs, each a contract topic) as data when it
//! is built, and has a lifecycle: [`Node::start`] once with the run's [`Settings`],
//! [`Node::step`] on its inputs producing outputs, [`Node::stop`] once with a summary line.
//! A node reaches the world only through an [`Io`], so its logic runs unchanged
//!
//! * in its own process, over iceoryx2 shared memory (`rivals_bus::runner`), and
//! * wired to other nodes in one process over memory ([`local::Local`], the in-process
//!   pipeline and the tests' way to run a node without a bus), and
//! * sharing a process with another node on either runtime ([`Chain`]: a robot's lane, each
//!   node keeping its own ports).
//!
//! The runtimes own everything every loop needs: settings, waits for subscribers, lockstep and
//! realtime pacing ([`Kind`]), stall detection, statistics. A node only says what to do with a
//! sample.

pub mod chain;
mod error;
pub mod io;
pub mod local;
pub mod ports;
pub mod recovery;
pub mod settings;
pub mod stats;

pub use chain::Chain;
pub use error::NodeError;
pub use io::{Delivered, Io, Transport, Wired};
pub use ports::{AnyInput, AnyOutput, Input, Output, PortDecl, Ports, PortsDecl, Role};
pub use settings::{ClockMode, ClockModeError, Settings, SettingsError};

/// Wakes a node that is fed from outside its ports (a network link, a device thread): calling
/// [`Waker::wake`] from any thread makes the runtime step the node soon (see
/// [`Node::attach_waker`]). Wakes coalesce: several before a step cause one step.
#[derive(Clone)]
pub struct Waker(std::sync::Arc<dyn Fn() + Send + Sync>);

impl Waker {
    /// A waker that runs `wake` (the runtime's signal) on every [`Waker::wake`].
    pub fn new(wake: impl Fn() + Send + Sync + 'static) -> Waker {
        Waker(std::sync::Arc::new(wake))
    }

    /// Asks the runtime to step the node.
    pub fn wake(&self) {
        (self.0)()
    }
}

impl std::fmt::Debug for Waker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Waker")
    }
}

/// How a runtime paces a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The clock of the run (simulator, camera, replay): stepped once per frame. In lockstep the
    /// next step waits until every [`Role::Barrier`] input delivered the frame just published; in
    /// realtime it is stepped at the run's rate and a frame whose barrier inputs are late counts
    /// as a deadline miss.
    Source,
    /// Stepped whenever a sample arrives on one of its waking inputs (perception, agents,
    /// recorder).
    Reactive,
}

/// What a step tells the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Step again.
    Continue,
    /// The node is done (a source ran its last frame, a consumer saw the run's end).
    Finished,
}

/// How a node's run ended, passed to [`Node::stop`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// The node finished its work.
    Finished,
    /// A stop was requested (SIGINT / SIGTERM) before that.
    Stopped,
}

/// A unit of computation with declared ports. See the crate docs and ARCHITECTURE.md's "how to
/// write a node".
pub trait Node {
    /// The node's name (the iceoryx2 node name, the summary's prefix).
    fn name(&self) -> &str;

    /// The ports, declared when the node was built.
    fn ports(&self) -> &Ports;

    /// How the runtime paces it.
    fn kind(&self) -> Kind {
        Kind::Reactive
    }

    /// A reactive node that must act on time as well as on input (a motor driver's watchdog):
    /// it is also stepped when this long passed without a waking sample. `None` (the default):
    /// stepped on input only. The in-process runtime ([`local::Local`]) steps on input only.
    fn poll_interval(&self) -> Option<std::time::Duration> {
        None
    }

    /// A reactive node whose wake-ups leave it slack (a recorder the run planned for: the
    /// sources ask it to drain once per batch of frames and run on until it is a batch behind)
    /// returns true: its waits block in the kernel at once instead of polling first, so the
    /// cores stay with the pipeline between its drains. The default (false): the run's polling
    /// waits. A run's explicit spin setting ([`Settings::spin_us`]) applies to every node.
    fn blocks_at_once(&self) -> bool {
        false
    }

    /// A reactive node fed from outside its ports (a bridge's network link) keeps a clone of
    /// the runtime's `waker` and returns true; the runtime then also steps it whenever the waker
    /// is woken. Called once, before [`Node::start`]. The default (false): fed by its ports
    /// alone. The in-process runtime ([`local::Local`]) does not offer a waker.
    fn attach_waker(&mut self, _waker: &Waker) -> bool {
        false
    }

    /// A lockstep source: the frame every [`Role::Barrier`] input must have delivered before
    /// its next step, given the frame it published last (`None`: step again at once). The
    /// default is that frame itself. A source whose barrier inputs act a frame late (the sim
    /// with a [`Settings::command_delay`]) names an older one, so its next frame overlaps its
    /// consumers' work on this one.
    fn barrier_frame(&self, published: u64) -> Option<u64> {
        Some(published)
    }

    /// A realtime source that learned where the run ends (a camera reading the referee's run
    /// end): the frame in flight then has no deadline, since its consumers may have stopped.
    fn run_end_frame(&self) -> Option<u64> {
        None
    }

    /// Called once after the ports are open, before the first step.
    fn start(&mut self, _settings: &Settings) -> Result<(), NodeError> {
        Ok(())
    }

    /// One step: take what arrived, publish what follows from it.
    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError>;

    /// Called once at the end, also after a stop request; returns the node's summary line.
    fn stop<I: Io>(&mut self, io: &mut I, ended: Ended) -> Result<String, NodeError>;
}
