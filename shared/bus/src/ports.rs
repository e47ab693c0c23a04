//! The node of a process and its typed ports.

use core::mem::MaybeUninit;
use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use rivals_contract::{Header, LAYOUT_VERSION, Sample, Topic, monotonic_ns};
use rivals_node::Settings;

use crate::doorbell::{Doorbell, Doorbells};
use crate::error::BusError;
use crate::run::RunContext;

/// How long a lockstep publisher waits for its expected subscribers before giving up.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// A sample type as iceoryx2 sees it: the contract's plain type under its versioned name. The
/// contract knows nothing of IPC; this wrapper is where its types meet iceoryx2.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Wire<T>(pub T);

impl Default for Wire<Header> {
    fn default() -> Self {
        Wire(Header::default())
    }
}

// SAFETY: `T: Sample` is `#[repr(C)]` + `Pod` (no pointers, no padding, every bit pattern
// valid) and `Wire` is `repr(transparent)`; the type name carries the layout version.
unsafe impl<T: Sample> ZeroCopySend for Wire<T> {
    unsafe fn type_name() -> &'static str {
        T::TYPE_NAME
    }
}

/// A process's attachment to the bus of a run: one iceoryx2 node, isolated by the run's
/// prefix and root path.
pub struct Bus {
    node: Node<ipc::Service>,
    ctx: RunContext,
    /// The run's doorbell page (`None` if it could not be mapped: then every poll receives).
    doorbells: Option<std::sync::Arc<Doorbells>>,
    expected_subscribers: std::collections::BTreeMap<String, usize>,
}

impl Bus {
    /// Joins the run `ctx` as a node named `name`. SIGINT / SIGTERM are caught by iceoryx2 and
    /// reported by every wait as [`crate::Wake::Stop`], from the first blocking wait on or from
    /// [`crate::catch_stop_signals`] (the node runner calls it; joining does not, so a tool whose
    /// process handles signals itself keeps its handlers).
    pub fn join(ctx: &RunContext, name: &str) -> Result<Bus, BusError> {
        let config = ctx.iceoryx_config();
        let node_name = NodeName::new(name).map_err(|e| BusError::new(name, format!("invalid node name: {e:?}")))?;
        let node = NodeBuilder::new().name(&node_name).config(&config).create::<ipc::Service>().map_err(|e| BusError::new(name, format!("cannot create node: {e:?}")))?;
        let doorbells = Doorbells::open(ctx).map_err(|e| tracing::warn!("{}: cannot map the run's doorbells ({e}): polls receive every time", Doorbells::path(ctx).display())).ok();
        ctx.make_private();
        Ok(Bus { node, ctx: ctx.clone(), doorbells, expected_subscribers: Default::default() })
    }

    /// Sets the subscriber counts lockstep publishers wait for ([`Settings::subscribers`]).
    pub fn expect_subscribers(&mut self, settings: &Settings) {
        self.expected_subscribers = settings.subscribers.clone();
    }

    /// The run this bus belongs to.
    pub fn run(&self) -> &RunContext {
        &self.ctx
    }

    /// The underlying iceoryx2 node (for tools that need raw access).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Subscriber count the launcher expects on `topic` (0 when unknown).
    pub fn expected_subscribers(&self, topic: &str) -> usize {
        self.expected_subscribers.get(topic).copied().unwrap_or(0)
    }

    fn open_pubsub<T: Sample>(&self, topic: &Topic<T>) -> Result<PubSubFactory<ipc::Service, Wire<T>, Wire<Header>>, BusError> {
        let name = service_name(topic.name)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<Wire<T>>()
            .user_header::<Wire<Header>>()
            .subscriber_max_buffer_size(topic.qos.drained())
            .history_size(topic.qos.history)
            .max_subscribers(topic.qos.max_subscribers)
            .max_publishers(topic.qos.max_publishers)
            .subscriber_max_borrowed_samples(topic.qos.max_borrowed)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IncompatibleTypes) => BusError::new(
                    topic.name,
                    format!(
                        "sample layout mismatch: this process was built with {} (layout v{LAYOUT_VERSION}, {} bytes) \
                         but the running service uses another layout; rebuild all processes from the same source",
                        T::TYPE_NAME,
                        core::mem::size_of::<T>()
                    ),
                ),
                other => BusError::new(topic.name, format!("cannot open service: {other:?}")),
            })
    }

    fn open_event(&self, topic: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, BusError> {
        let name = service_name(topic)?;
        self.node.service_builder(&name).event().max_listeners(16).max_notifiers(16).open_or_create().map_err(|e| BusError::new(topic, format!("cannot open event service: {e:?}")))
    }

    /// Publisher and subscriber counts of `topic` if the service exists; never creates it
    /// (for introspection that must not disturb a run).
    pub fn peek<T: Sample>(&self, topic: &Topic<T>) -> Result<Option<(usize, usize)>, BusError> {
        let name = service_name(topic.name)?;
        match self.node.service_builder(&name).publish_subscribe::<Wire<T>>().user_header::<Wire<Header>>().open() {
            Ok(service) => {
                let d = service.dynamic_config();
                Ok(Some((d.number_of_publishers(), d.number_of_subscribers())))
            }
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(BusError::new(topic.name, format!("cannot open service: {e:?}"))),
        }
    }

    /// A publisher on `topic`.
    pub fn publisher<T: Sample>(&self, topic: &Topic<T>) -> Result<Publisher<T>, BusError> {
        let service = self.open_pubsub(topic)?;
        let publisher = service.publisher_builder().max_loaned_samples(2).create().map_err(|e| match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers if topic.qos.single_writer() => {
                BusError::new(topic.name, "has one writer per run and another process of this run already publishes it: a second publisher is refused".to_string())
            }
            other => BusError::new(topic.name, format!("cannot create publisher: {other:?}")),
        })?;
        let notifier = self.open_event(topic.name)?.notifier_builder().create().map_err(|e| BusError::new(topic.name, format!("cannot create notifier: {e:?}")))?;
        Ok(Publisher { topic: topic.name, service, publisher, notifier, bell: self.bell(topic.name), seq: Cell::new(0) })
    }

    /// A subscriber on `topic` that can block until data arrives (see [`crate::Waiter`]).
    pub fn subscriber<T: Sample>(&self, topic: &Topic<T>) -> Result<Subscriber<T>, BusError> {
        let mut sub = self.open_subscriber(topic, None, topic.qos.subscriber_buffer)?;
        // The listener after the subscriber: a notification it gets is of a sample sent while
        // the subscriber existed.
        let listener = self.open_event(topic.name)?.listener_builder().create().map_err(|e| BusError::new(topic.name, format!("cannot create listener: {e:?}")))?;
        sub.listener = Some(listener);
        Ok(sub)
    }

    /// A subscriber on `topic` that is only read, never waited on, and drained in batches (a
    /// recorder's passive inputs): it has no listener, so the publisher's notification after
    /// each send is not sent to it (one system call fewer per sample for the publisher, and no
    /// wake-up of this process), and its queue holds [`rivals_contract::Qos::drained`] samples.
    pub fn passive_subscriber<T: Sample>(&self, topic: &Topic<T>) -> Result<Subscriber<T>, BusError> {
        self.open_subscriber(topic, None, topic.qos.drained())
    }

    fn bell(&self, topic: &str) -> Option<Doorbell> {
        self.doorbells.as_ref().map(|d| d.bell(topic))
    }

    fn open_subscriber<T: Sample>(&self, topic: &Topic<T>, listener: Option<Listener<ipc::Service>>, buffer: usize) -> Result<Subscriber<T>, BusError> {
        let service = self.open_pubsub(topic)?;
        let subscriber = service.subscriber_builder().buffer_size(buffer).create().map_err(|e| BusError::new(topic.name, format!("cannot create subscriber: {e:?}")))?;
        Ok(Subscriber {
            topic: topic.name,
            service,
            subscriber,
            listener,
            bell: self.bell(topic.name),
            empty_at: Cell::new(None),
            next: RefCell::new(None),
            last_seq: RefCell::new(Vec::new()),
            gaps: Cell::new(0),
            received: Cell::new(0),
            connection_warned: Cell::new(false),
        })
    }

    /// Blocks (sleeping, not spinning) until `publisher` has at least the subscriber count the
    /// launcher expects for its topic. Lockstep publishers call this before their first sample, so
    /// no consumer misses frame 0.
    pub fn wait_for_subscribers<T: Sample>(&self, publisher: &Publisher<T>) -> Result<(), BusError> {
        self.wait_until_subscribed(publisher.topic, || publisher.subscriber_count(), self.expected_subscribers(publisher.topic))
    }

    /// Blocks (sleeping 1 ms at a time, beating the process's heartbeat) until `count()` reaches
    /// `want` subscribers of `topic`; an error after [`CONNECT_TIMEOUT`] or on SIGINT / SIGTERM.
    pub fn wait_until_subscribed(&self, topic: &str, count: impl Fn() -> usize, want: usize) -> Result<(), BusError> {
        let start = Instant::now();
        while count() < want {
            crate::health::beat();
            let stop = match self.node.wait(Duration::from_millis(1)) {
                Ok(()) => crate::stop::stop_seen(),
                Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) => true,
                // Any signal ends the sleep early, also a stop and continue: only SIGINT /
                // SIGTERM stop the wait.
                Err(iceoryx2::node::NodeWaitFailure::Interrupt) => crate::stop::stop_requested(),
            };
            if stop {
                crate::stop::note_stop_request();
                return Err(BusError::stopped(topic));
            }
            if start.elapsed() > CONNECT_TIMEOUT {
                return Err(BusError::new(topic, format!("only {} of {want} expected subscribers connected after {CONNECT_TIMEOUT:?}", count())));
            }
        }
        Ok(())
    }
}

fn service_name(topic: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(&format!("rivals/{topic}")).map_err(|e| BusError::new(topic, format!("invalid service name: {e:?}")))
}

/// A typed publisher: stamps the [`Header`] (sequence number, timestamps, layout version) and
/// wakes the subscribers after every send.
pub struct Publisher<T: Sample> {
    topic: &'static str,
    service: PubSubFactory<ipc::Service, Wire<T>, Wire<Header>>,
    publisher: IoxPublisher<ipc::Service, Wire<T>, Wire<Header>>,
    notifier: Notifier<ipc::Service>,
    bell: Option<Doorbell>,
    seq: Cell<u64>,
}

impl<T: Sample> Publisher<T> {
    /// The topic name.
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// Subscribers registered with the service whose registration is complete, so that this
    /// publisher's next send connects to them.
    ///
    /// Not iceoryx2's `number_of_subscribers()`: that count rises when a new subscriber takes
    /// its slot, before it has written its details and bumped the list's change counter, and a
    /// send in that window does not see the list change, so it skips the new subscriber (a
    /// lockstep recorder lost its first percept that way, once in many CI runs). Listing reads
    /// only complete entries, one instruction before the change counter moves.
    pub fn subscriber_count(&self) -> usize {
        let mut count = 0;
        self.service.dynamic_config().list_subscribers(|_| {
            count += 1;
            iceoryx2::prelude::CallbackProgression::Continue
        });
        count
    }

    /// Sends a small sample by value. `origin_ns` is the publish time of the camera frame this
    /// sample derives from (`None` for a source: then it equals the publish time).
    pub fn send(&self, frame: u64, origin_ns: Option<u64>, value: T) -> Result<Header, BusError> {
        self.send_in_place(frame, origin_ns, |slot| {
            *slot = value;
            Ok(())
        })
    }

    /// Loans a slot in shared memory and lets `write` fill it in place: nothing is built on the
    /// stack and copied. The slot holds whatever bytes it last held (zeros at first): `write`
    /// sets every field it needs. Returns the header sent.
    pub fn send_in_place<E: From<BusError>>(&self, frame: u64, origin_ns: Option<u64>, write: impl FnOnce(&mut T) -> Result<(), E>) -> Result<Header, E> {
        let mut sample = self.publisher.loan_uninit().map_err(|e| BusError::new(self.topic, format!("cannot loan a sample: {e:?}")))?;
        let slot: &mut MaybeUninit<Wire<T>> = sample.payload_mut();
        // SAFETY: the slot is shared memory that the OS zero-filled when it was mapped and that
        // since only ever held samples of this type, so every byte is initialised; `T: Pod`
        // makes any initialised bytes a valid `T`.
        write(unsafe { &mut slot.assume_init_mut().0 })?;
        let seq = self.seq.get();
        let now = monotonic_ns();
        let header = Header { frame, seq, publish_ns: now, origin_ns: origin_ns.unwrap_or(now), layout_version: LAYOUT_VERSION, reserved: 0 };
        *sample.user_header_mut() = Wire(header);
        // SAFETY: the payload is initialised (see above).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| BusError::new(self.topic, format!("cannot send: {e:?}")))?;
        self.seq.set(seq + 1);
        if let Some(b) = &self.bell {
            b.ring();
        }
        self.notifier.notify().map_err(|e| BusError::new(self.topic, format!("cannot notify: {e:?}")))?;
        Ok(header)
    }
}

/// An iceoryx2 sample of ours.
type IoxSample<T> = iceoryx2::sample::Sample<ipc::Service, Wire<T>, Wire<Header>>;

/// One received sample, borrowed from shared memory until dropped.
pub struct Received<T: Sample>(IoxSample<T>);

impl<T: Sample> Received<T> {
    /// The payload, in shared memory.
    pub fn payload(&self) -> &T {
        &self.0.payload().0
    }

    /// The header.
    pub fn user_header(&self) -> &Header {
        &self.0.user_header().0
    }

    /// The publisher that sent it.
    pub fn origin(&self) -> PublisherId {
        self.0.origin()
    }
}

/// Which publisher of a service sent a sample (unique across restarts: a restarted process's
/// publisher has a new one).
pub type PublisherId = iceoryx2::identifiers::UniquePublisherId;

impl<T: Sample> rivals_node::Delivered<T> for Received<T> {
    fn header(&self) -> &Header {
        self.user_header()
    }
    fn payload(&self) -> &T {
        Received::payload(self)
    }
}

/// A typed subscriber with a listener to block on, and sequence-gap accounting.
pub struct Subscriber<T: Sample> {
    topic: &'static str,
    service: PubSubFactory<ipc::Service, Wire<T>, Wire<Header>>,
    subscriber: IoxSubscriber<ipc::Service, Wire<T>, Wire<Header>>,
    /// `None` for a passive subscriber (nothing to block on).
    listener: Option<Listener<ipc::Service>>,
    /// The sample [`Subscriber::has_data`] took off the queue, for the next
    /// [`Subscriber::try_recv`]: a poll that finds data has then received it, and the receive
    /// after it is free (iceoryx2's `has_samples` costs as much as a `receive`).
    next: RefCell<Option<IoxSample<T>>>,
    /// The service's doorbell ([`crate::doorbell`]), and the count it showed before the last
    /// receive that found the queue empty, with when that was: while it shows that count,
    /// nothing was sent since.
    bell: Option<Doorbell>,
    empty_at: Cell<Option<(u64, u64)>>,
    /// The last sequence number seen of each publisher (a restarted or second publisher counts
    /// from 0 on its own).
    last_seq: RefCell<Vec<(PublisherId, u64)>>,
    gaps: Cell<u64>,
    received: Cell<u64>,
    connection_warned: Cell<bool>,
}

impl<T: Sample> Subscriber<T> {
    /// The topic name.
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// iceoryx2's `receive`, skipped while the doorbell says nothing was sent since the queue
    /// was last found empty. At least every [`crate::doorbell::TRUST_NS`] it receives anyway,
    /// so a publisher that does not ring (one that could not map the page, or a build from
    /// before doorbells, whose samples are then refused by their layout version) is still heard.
    fn receive(&self) -> Result<Option<IoxSample<T>>, iceoryx2::port::ReceiveError> {
        let count = self.bell.as_ref().map(Doorbell::count);
        if let (Some(count), Some((quiet, since))) = (count, self.empty_at.get())
            && count == quiet
            && crate::doorbell::coarse_ns().saturating_sub(since) < crate::doorbell::TRUST_NS
        {
            return Ok(None);
        }
        let sample = self.subscriber.receive()?;
        if sample.is_none() {
            self.empty_at.set(count.map(|c| (c, crate::doorbell::coarse_ns())));
        }
        Ok(sample)
    }

    /// The publishers of the service now (a dead process's are gone once the launcher has
    /// removed its resources, which it does before a successor starts).
    pub fn publishers(&self) -> Vec<PublisherId> {
        let mut ids = Vec::new();
        self.service.dynamic_config().list_publishers(|p| {
            ids.push(p.publisher_id);
            iceoryx2::prelude::CallbackProgression::Continue
        });
        ids
    }

    /// Takes the oldest queued sample, if any. Never blocks.
    pub fn try_recv(&self) -> Result<Option<Received<T>>, BusError> {
        let sample = match self.next.borrow_mut().take() {
            Some(s) => Some(s),
            None => self.receive().map_err(|e| BusError::new(self.topic, format!("cannot receive: {e:?}")))?,
        };
        if let Some(s) = &sample {
            let seq = s.user_header().0.seq;
            let origin = s.origin();
            let mut seen = self.last_seq.borrow_mut();
            match seen.iter_mut().find(|(id, _)| *id == origin) {
                Some((_, last)) => {
                    if seq > *last + 1 {
                        self.gaps.set(self.gaps.get() + (seq - *last - 1));
                    }
                    *last = seq;
                }
                None => seen.push((origin, seq)),
            }
            self.received.set(self.received.get() + 1);
        }
        Ok(sample.map(Received))
    }

    /// True if a sample is queued (a quiet doorbell is trusted). A subscriber that cannot
    /// connect to every publisher of its service sees no samples; that is said once in the log
    /// (it explains a stall).
    pub fn has_data(&self) -> bool {
        self.looks_queued(true)
    }

    fn looks_queued(&self, trust_bell: bool) -> bool {
        if self.next.borrow().is_some() {
            return true;
        }
        let received = if trust_bell { self.receive() } else { self.subscriber.receive() };
        match received {
            Ok(Some(sample)) => {
                *self.next.borrow_mut() = Some(sample);
                return true;
            }
            Ok(None) => return false,
            // Every sample it may borrow is held (or another failure): ask the queue instead.
            Err(_) => {}
        }
        match self.subscriber.has_samples() {
            Ok(b) => b,
            Err(e) => {
                if !self.connection_warned.replace(true) {
                    tracing::warn!("{}: cannot connect to every publisher ({e:?}): no samples until it can", self.topic);
                }
                false
            }
        }
    }

    /// Blocks until the publisher notifies new data or `timeout` passes, on this subscriber's
    /// listener alone: no WaitSet and no termination-signal handling, for a thread of a process
    /// that handles signals itself (the launcher). Returns whether data is queued.
    pub fn wait_timeout(&self, timeout: Duration) -> Result<bool, BusError> {
        if self.has_data() {
            return Ok(true);
        }
        let Some(listener) = &self.listener else {
            return Err(BusError::new(self.topic, "a passive subscriber cannot wait (it has no listener)".to_string()));
        };
        // An interrupted wait (EINTR) is a wake like any other.
        let _ = listener.timed_wait(|_| {}, timeout);
        Ok(self.has_data())
    }

    /// Samples lost between received ones (sequence-number gaps), so far.
    pub fn gaps(&self) -> u64 {
        self.gaps.get()
    }

    /// Samples received so far.
    pub fn received(&self) -> u64 {
        self.received.get()
    }
}

/// What a [`crate::Waiter`] needs of a subscriber (or another wake source), independent of its
/// payload type.
pub trait Waitable {
    /// What the WaitSet blocks on (a subscriber's listener, woken by the publisher); `None` for
    /// a passive subscriber.
    fn attachment(&self) -> Option<&dyn Attachment>;
    /// Consumes the pending notifications (mandatory after a wake: an undrained attachment
    /// keeps the WaitSet awake).
    fn drain(&self);
    /// True if data is queued (a subscriber trusts a quiet doorbell, [`crate::doorbell`]).
    fn ready(&self) -> bool;
    /// True if data is queued, asking the queue itself: for a spinning poll, which holds its
    /// core anyway, and to which reading the doorbell would only add a cache-line transfer
    /// per sample (`cargo bench -p rivals-benches --bench bus_hop`).
    fn ready_exact(&self) -> bool {
        self.ready()
    }
}

/// A file-descriptor based thing a WaitSet can block on.
pub trait Attachment: SynchronousMultiplexing + std::fmt::Debug {}
impl<T: SynchronousMultiplexing + std::fmt::Debug> Attachment for T {}

impl<T: Sample> Waitable for Subscriber<T> {
    fn attachment(&self) -> Option<&dyn Attachment> {
        self.listener.as_ref().map(|l| l as &dyn Attachment)
    }
    fn drain(&self) {
        if let Some(l) = &self.listener {
            let _ = l.try_wait(|_| {});
        }
    }
    fn ready(&self) -> bool {
        self.has_data()
    }
    fn ready_exact(&self) -> bool {
        self.looks_queued(false)
    }
}

#[cfg(test)]
mod tests {
    use rivals_contract::Command;
    use rivals_contract::topics::COMMAND_PASSER;

    use super::Bus;
    use crate::run::{RunContext, RunGuard};

    fn command() -> Command {
        Command::default()
    }

    #[test]
    fn a_quiet_doorbell_skips_the_receive_and_a_ring_ends_the_quiet() {
        let run = RunGuard(RunContext::unique("bell"));
        let bus = Bus::join(&run.0, "t").unwrap();
        let other = Bus::join(&run.0, "u").unwrap();
        let sub = bus.subscriber(&COMMAND_PASSER).unwrap();
        let publ = other.publisher(&COMMAND_PASSER).unwrap();
        assert!(sub.bell.is_some() && publ.bell.is_some(), "both ends have the service's doorbell");
        assert!(sub.try_recv().unwrap().is_none());
        let quiet = sub.empty_at.get().expect("an empty receive remembers the count").0;
        publ.send(0, None, command()).unwrap();
        publ.send(1, None, command()).unwrap();
        assert_eq!(sub.bell.as_ref().unwrap().count(), quiet + 2, "each send rings once, seen through the other mapping");
        assert!(sub.has_data());
        assert_eq!(sub.try_recv().unwrap().unwrap().user_header().frame, 0);
        // Both sends rang before the queue was last looked at: the second sample is not hidden.
        assert_eq!(sub.try_recv().unwrap().unwrap().user_header().frame, 1);
        assert!(sub.try_recv().unwrap().is_none());
        assert!(!sub.has_data());
    }

    #[test]
    fn a_publisher_that_does_not_ring_is_heard_once_the_quiet_is_no_longer_trusted() {
        let run = RunGuard(RunContext::unique("bellvalve"));
        let bus = Bus::join(&run.0, "t").unwrap();
        let sub = bus.subscriber(&COMMAND_PASSER).unwrap();
        let mut publ = bus.publisher(&COMMAND_PASSER).unwrap();
        publ.bell = None;
        assert!(sub.try_recv().unwrap().is_none());
        let (count, _) = sub.empty_at.get().unwrap();
        publ.send(0, None, command()).unwrap();
        // Found empty just now (a time after the coarse clock's reading): the quiet is trusted.
        sub.empty_at.set(Some((count, u64::MAX)));
        assert!(sub.try_recv().unwrap().is_none(), "the doorbell did not move, so the queue is not looked at");
        // Found empty longer ago than the trust lasts: the queue is looked at again.
        sub.empty_at.set(Some((count, 0)));
        assert_eq!(sub.try_recv().unwrap().unwrap().user_header().frame, 0);
    }
}
