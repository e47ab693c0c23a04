//! The one runner: a [`Node`] in its own process over iceoryx2.
//!
//! It owns what every process loop needs: `--ports` (JSON from the node's declaration), the
//! run's [`Settings`] from the environment, joining the run's bus, opening the declared ports,
//! waiting for the graph's subscribers, pacing ([`Kind::Source`]: lockstep barrier or realtime
//! ticks, recorder flow control, stall detection; [`Kind::Reactive`]: wake on input), stopping
//! on SIGINT / SIGTERM, and the statistics (gaps, deadline misses, frame-to-input latency)
//! appended to the node's summary line.

use iceoryx2::prelude::{WaitSet, ipc};
use std::cell::RefCell;
use std::process::ExitCode;
use std::rc::Rc;
use std::time::{Duration, Instant};

use rivals_contract::{Header, Sample, Topic};
use rivals_node::io::{RawInput, RawOutput, Transport, Wired};
use rivals_node::stats::{DeadlineStats, InputReport, Latencies, NodeReport, TimeReport, round};
use rivals_node::{Ended, Flow, Kind, Node, NodeError, Role, Settings};

use crate::cadence::Cadence;
use crate::error::BusError;
use crate::flow::RecorderFlow;
use crate::ports::{Bus, Publisher, Received, Subscriber, Waitable};
use crate::run::RunContext;
use crate::wait::{Waiter, Wake, waitset};

/// What the runner takes from a process's command line.
#[derive(Debug, Clone, clap::Args)]
pub struct RunnerArgs {
    /// Print this process's ports (topics, types, roles) as JSON, then exit.
    #[arg(long)]
    pub ports: bool,
    /// How long a lockstep source waits for a frame's barrier inputs (or the recorder) before
    /// the run fails, s.
    #[arg(long, default_value_t = 30.0)]
    pub stall_timeout_s: f64,
}

impl From<BusError> for RunnerError {
    fn from(e: BusError) -> Self {
        RunnerError::Bus(e)
    }
}

/// Why a run of a node failed.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// The node failed.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The bus failed.
    #[error(transparent)]
    Bus(BusError),
    /// The run id is not valid.
    #[error(transparent)]
    Run(#[from] crate::run::RunError),
}

fn bus_err(e: BusError) -> NodeError {
    NodeError::port(&e.subject, e.message)
}

/// A subscriber shared between a node's port table and the runner's waits.
pub struct SharedSubscriber<T: Sample>(Rc<Subscriber<T>>);

impl<T: Sample> RawInput<T> for SharedSubscriber<T> {
    type Msg = Received<T>;
    fn receive(&self) -> Result<Option<Received<T>>, NodeError> {
        self.0.try_recv().map_err(bus_err)
    }
    fn has_data(&self) -> bool {
        self.0.has_data()
    }
    fn gaps(&self) -> u64 {
        self.0.gaps()
    }
    fn received(&self) -> u64 {
        self.0.received()
    }
}

impl<T: Sample> RawOutput<T> for Publisher<T> {
    fn send_with(&self, frame: u64, origin_ns: Option<u64>, write: &mut dyn FnMut(&mut T) -> Result<(), NodeError>) -> Result<Header, NodeError> {
        self.send_in_place(frame, origin_ns, write)
    }
    fn subscribers(&self) -> usize {
        self.subscriber_count()
    }
}

impl From<BusError> for NodeError {
    fn from(e: BusError) -> Self {
        bus_err(e)
    }
}

/// The iceoryx2 transport: every opened subscriber is also kept here, by role, for the waits.
pub struct IoxTransport<'a> {
    bus: &'a Bus,
    waitables: RefCell<Vec<(Role, Rc<dyn Waitable>)>>,
}

impl<'a> IoxTransport<'a> {
    /// Opens ports on `bus`.
    pub fn new(bus: &'a Bus) -> Self {
        IoxTransport { bus, waitables: RefCell::new(Vec::new()) }
    }

    fn waitables(&self, roles: &[Role]) -> Vec<Rc<dyn Waitable>> {
        self.waitables.borrow().iter().filter(|(r, _)| roles.contains(r)).map(|(_, w)| Rc::clone(w)).collect()
    }
}

impl Transport for IoxTransport<'_> {
    type In<T: Sample> = SharedSubscriber<T>;
    type Out<T: Sample> = Publisher<T>;

    fn open_input<T: Sample>(&self, topic: &Topic<T>, role: Role) -> Result<SharedSubscriber<T>, NodeError> {
        // A passive input is read at the node's steps and never waited on: no listener.
        if role == Role::Passive {
            return Ok(SharedSubscriber(Rc::new(self.bus.passive_subscriber(topic)?)));
        }
        let sub = Rc::new(self.bus.subscriber(topic)?);
        self.waitables.borrow_mut().push((role, Rc::clone(&sub) as Rc<dyn Waitable>));
        Ok(SharedSubscriber(sub))
    }

    fn open_output<T: Sample>(&self, topic: &Topic<T>) -> Result<Publisher<T>, NodeError> {
        Ok(self.bus.publisher(topic)?)
    }
}

/// A process's main: builds the node (an error is logged and fails the process), then [`run`].
pub fn main<N: Node, E: std::fmt::Display>(built: Result<N, E>, args: &RunnerArgs) -> ExitCode {
    match built {
        Ok(node) => run(node, args),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs `node` as this process: answers `--ports`, else joins the run and runs the node to
/// its end. Returns the process's exit code (errors are logged).
pub fn run<N: Node>(mut node: N, args: &RunnerArgs) -> ExitCode {
    if args.ports {
        println!("{}", node.ports().to_json());
        return ExitCode::SUCCESS;
    }
    crate::exit_code(run_node(&mut node, args))
}

/// Runs `node` in this process to its end; prints its summary line.
pub fn run_node<N: Node>(node: &mut N, args: &RunnerArgs) -> Result<(), RunnerError> {
    let settings = Settings::from_env().map_err(NodeError::from)?;
    if !(args.stall_timeout_s.is_finite() && args.stall_timeout_s > 0.0) {
        return Err(NodeError::logic(format!("--stall-timeout-s {}: must be a positive number of seconds", args.stall_timeout_s)).into());
    }
    crate::catch_stop_signals();
    let ctx = RunContext::new(&settings.run_id)?;
    let name = if settings.process.is_empty() { node.name().to_string() } else { settings.process.clone() };
    let mut bus = Bus::join(&ctx, &name)?;
    if let Some(dir) = &settings.run_dir {
        let path = crate::health::path(dir, &name);
        let heartbeat = crate::health::Heartbeat::create(&path).map_err(|e| NodeError::logic(format!("cannot create the heartbeat {}: {e}", path.display())))?;
        crate::health::install(heartbeat);
    }
    bus.expect_subscribers(&settings);
    let transport = IoxTransport::new(&bus);
    let mut io = Wired::open(&transport, node.ports())?;
    for out in io.outputs() {
        bus.wait_until_subscribed(out.topic(), || out.subscribers(), settings.expected_subscribers(out.topic()))?;
    }
    // A node fed from outside its ports (a bridge) is also stepped when its waker is woken.
    let wakeup = crate::wakeup::Wakeup::new()?;
    let external = node.kind() == Kind::Reactive && node.attach_waker(&wakeup.waker());
    node.start(&settings)?;
    let started = Instant::now();
    let stall = Duration::from_secs_f64(args.stall_timeout_s);
    let (ended, mut stats) = match node.kind() {
        Kind::Source => run_source(node, &mut io, &transport, &bus, &settings, stall)?,
        Kind::Reactive => run_reactive(node, &mut io, &transport, &settings, external.then_some(&wakeup))?,
    };
    let summary = node.stop(&mut io, ended)?;
    let extra = format_stats(&settings, &stats.deadlines, &mut stats.latencies, node.kind(), &barrier_kind(&io));
    println!("{summary}{extra}{}", if ended == Ended::Stopped { " (stopped)" } else { "" });
    if let Some(dir) = &settings.run_dir {
        let report = report(&io, &settings, ended, started.elapsed(), &mut stats, node.kind());
        write_report(&NodeReport::path(dir, &name), &report);
    }
    Ok(())
}

/// What a node's loop measured.
#[derive(Debug, Default)]
struct LoopStats {
    /// Realtime sources: deadline misses.
    deadlines: DeadlineStats,
    /// Sources: frame-to-barrier-input latencies.
    latencies: Latencies,
    /// From the publish of the sample that made the node runnable to its step.
    wake: Latencies,
    /// Time in the node's steps, in waits, and the steps taken.
    step: Duration,
    wait: Duration,
    steps: u64,
}

impl LoopStats {
    /// Runs `f` as a wait, counting its time.
    fn waiting<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let r = f();
        self.wait += t.elapsed();
        r
    }

    /// Runs `f` as a step of the node, counting its time.
    fn stepping<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let r = f();
        self.step += t.elapsed();
        self.steps += 1;
        r
    }

    /// Records the wake-up latency of a step that `publish_ns` (the oldest waking sample's
    /// publish time) made runnable.
    fn woken_by(&mut self, publish_ns: Option<u64>) {
        if let Some(p) = publish_ns {
            self.wake.record(rivals_contract::monotonic_ns().saturating_sub(p));
        }
    }
}

fn report(io: &Wired<IoxTransport>, settings: &Settings, ended: Ended, wall: Duration, stats: &mut LoopStats, kind: Kind) -> NodeReport {
    let frames = io.last_sent().map_or(0, |f| f + 1);
    let wall_s = wall.as_secs_f64();
    let realtime_source = kind == Kind::Source && !settings.mode.is_lockstep();
    NodeReport {
        ended: if ended == Ended::Stopped { "stopped" } else { "finished" }.to_string(),
        wall_s: round(wall_s, 2),
        frames_published: frames,
        frames_per_s: round(frames as f64 / wall_s.max(1e-9), 1),
        deadline_misses: realtime_source.then_some(stats.deadlines),
        latency: stats.latencies.report(),
        time: Some(TimeReport { step_s: round(stats.step.as_secs_f64(), 3), wait_s: round(stats.wait.as_secs_f64(), 3), steps: stats.steps, cpu_s: round(process_cpu_s(), 3) }),
        wake: stats.wake.report(),
        inputs: inputs_by_topic(io.inputs().iter().map(|p| (p.topic(), InputReport { received: p.received(), lost: p.gaps(), rejected: p.rejected() }))),
    }
}

/// The report's inputs, one per topic: where a process has two queues of one topic (the
/// nodes of a [`rivals_node::Chain`] both read it), the worst of them (the fewest received,
/// the most lost and rejected), so a starved or lossy queue is not hidden by the other.
fn inputs_by_topic<'a>(queues: impl Iterator<Item = (&'a str, InputReport)>) -> std::collections::BTreeMap<String, InputReport> {
    let mut inputs = std::collections::BTreeMap::<String, InputReport>::new();
    for (topic, q) in queues {
        inputs
            .entry(topic.to_string())
            .and_modify(|worst| {
                worst.received = worst.received.min(q.received);
                worst.lost = worst.lost.max(q.lost);
                worst.rejected = worst.rejected.max(q.rejected);
            })
            .or_insert(q);
    }
    inputs
}

/// CPU seconds this process used so far (all threads, user and system; 0 if unknown).
pub fn process_cpu_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0.0;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// Writes the node's report; a failure is logged, it does not fail the node.
fn write_report(path: &std::path::Path, report: &NodeReport) {
    let written = path.parent().map_or(Ok(()), std::fs::create_dir_all).and_then(|_| {
        let text = toml::to_string(report).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    });
    if let Err(e) = written {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
}

/// A waiter on `subscribers` with the run's spin setting.
fn waiter_for<'a>(ws: &'a WaitSet<ipc::Service>, subscribers: &[&'a dyn Waitable], settings: &Settings) -> Result<Waiter<'a>, BusError> {
    waiter_blocking_if(ws, subscribers, settings, false)
}

/// A waiter on `subscribers` with the run's spin setting, or, if `at_once` and the run sets no
/// spin explicitly, one that blocks at once ([`Node::blocks_at_once`]).
fn waiter_blocking_if<'a>(ws: &'a WaitSet<ipc::Service>, subscribers: &[&'a dyn Waitable], settings: &Settings, at_once: bool) -> Result<Waiter<'a>, BusError> {
    // Lockstep waits yield while they poll (measured: a recorder of the small services cost
    // the pipeline 19 % with spinning polls, 1 % with yielding ones). Realtime waits spin:
    // with yielding polls the emulated robot's servo watchdog tripped (tests/operator.rs).
    // They also poll longer (LOCKSTEP_SPIN): the next sample is at most a frame away.
    let lockstep = settings.mode.is_lockstep();
    let spin = match settings.spin_us {
        Some(us) => Duration::from_micros(us),
        None if at_once => Duration::ZERO,
        None if lockstep => crate::wait::LOCKSTEP_SPIN,
        None => crate::wait::DEFAULT_SPIN,
    };
    let waiter = Waiter::new(ws, subscribers)?.yielding(lockstep).with_spin(spin);
    Ok(match cadence(settings) {
        Some(c) => waiter.with_cadence(c),
        None => waiter,
    })
}

/// A realtime run's cadence (its period since its epoch) if polling ahead is on
/// (`RIVALS_LEAD_US`, from the launch file's `[run] lead_us`; off unless set): its waits then
/// poll around each frame's arrival instead of sleeping through it ([`Cadence`]). Only for
/// graphs whose sources tick on the epoch (see ARCHITECTURE.md).
fn cadence(settings: &Settings) -> Option<Cadence> {
    let period = settings.mode.period()?;
    let epoch = settings.epoch_ns?;
    let lead = settings.lead_us.filter(|&us| us > 0)?;
    Some(Cadence::realtime(epoch, period, Duration::from_micros(lead)))
}

fn run_reactive<N: Node>(node: &mut N, io: &mut Wired<IoxTransport>, transport: &IoxTransport, settings: &Settings, wakeup: Option<&crate::wakeup::Wakeup>) -> Result<(Ended, LoopStats), RunnerError> {
    let waking = transport.waitables(&[Role::Wake]);
    let mut refs: Vec<&dyn Waitable> = waking.iter().map(|w| w.as_ref()).collect();
    refs.extend(wakeup.map(|w| w as &dyn Waitable));
    let ws = waitset()?;
    let waiter = waiter_blocking_if(&ws, &refs, settings, node.blocks_at_once())?;
    let timeout = node.poll_interval().unwrap_or(Duration::from_secs(3600));
    let mut stats = LoopStats::default();
    loop {
        if stats.waiting(|| waiter.wait(timeout))? == Wake::Stop {
            return Ok((Ended::Stopped, stats));
        }
        if let Some(w) = wakeup {
            w.take();
        }
        stats.woken_by(oldest_waking(io)?);
        if stats.stepping(|| node.step(io))? == Flow::Finished {
            return Ok((Ended::Finished, stats));
        }
        inject_fault(io, settings);
    }
}

/// The publish time of the oldest sample waiting on a waking input (it is held for the node's
/// next receive, which it does not change).
fn oldest_waking(io: &mut Wired<IoxTransport>) -> Result<Option<u64>, NodeError> {
    let mut oldest: Option<u64> = None;
    for port in io.inputs_mut().iter_mut().filter(|p| p.role() == Role::Wake && p.has_data()) {
        if let Some(h) = port.peek()? {
            oldest = Some(oldest.map_or(h.publish_ns, |o| o.min(h.publish_ns)));
        }
    }
    Ok(oldest)
}

/// Fault injection ([`Settings::kill_at_frame`], [`Settings::stop_at_frame`]): once this
/// process has published the frame, it dies as `kill -9` would kill it, with nothing cleaned up,
/// or freezes as `kill -STOP` would freeze it. A resuming or restarted process never does.
fn inject_fault(io: &Wired<IoxTransport>, settings: &Settings) {
    crate::health::beat();
    if settings.resume.is_some() || settings.restarts > 0 {
        return;
    }
    let due = |at: Option<u64>| at.zip(io.last_sent()).is_some_and(|(at, sent)| sent >= at);
    for (at, signal, name) in [(settings.kill_at_frame, libc::SIGKILL, "SIGKILL"), (settings.stop_at_frame, libc::SIGSTOP, "SIGSTOP")] {
        if due(at) {
            eprintln!("fault injection: {name} at frame {}", io.last_sent().unwrap_or(0));
            // SAFETY: raise(3) on this process; neither signal can be caught.
            unsafe { libc::raise(signal) };
        }
    }
}

fn run_source<N: Node>(node: &mut N, io: &mut Wired<IoxTransport>, transport: &IoxTransport, bus: &Bus, settings: &Settings, stall: Duration) -> Result<(Ended, LoopStats), RunnerError> {
    let barriers = transport.waitables(&[Role::Barrier]);
    let refs: Vec<&dyn Waitable> = barriers.iter().map(|w| w.as_ref()).collect();
    let ws = waitset()?;
    // A source whose barrier inputs act late (`Node::barrier_frame` older than the frame just
    // published: the sim of a run with a command delay) may hold later samples on one input
    // while it waits for another: a wait on all of them would return at once and spin. It waits
    // on one missing input at a time instead. Runs without a delay keep one wait on all (a
    // source that names older frames without a delay still works, polling without a pause).
    let lagging = settings.mode.is_lockstep() && settings.command_delay > 0;
    let one_sets = refs.iter().filter(|_| lagging).map(|_| waitset()).collect::<Result<Vec<_>, _>>()?;
    let one_waiters = refs.iter().zip(&one_sets).map(|(r, ws)| waiter_for(ws, &[*r], settings)).collect::<Result<Vec<_>, _>>()?;
    let waiter = match settings.mode.period() {
        None => waiter_for(&ws, &refs, settings)?,
        Some(p) => {
            align_to_epoch(settings.epoch_ns, p);
            waiter_for(&ws, &refs, settings)?.with_ticks(settings.epoch_ns, p)?.reporting_notifications()
        }
    };
    // A recorder in the run: lockstep paces on its acknowledgements, so the recording loses
    // nothing; both modes ask it to drain in batches.
    let recorder = RecorderFlow::open(bus, settings)?;
    let ack_ws = waitset()?;
    let ack_waiter = match &recorder {
        Some(f) if settings.mode.is_lockstep() => Some(waiter_for(&ack_ws, &[f.acks()], settings)?),
        _ => None,
    };
    let mut stats = LoopStats::default();
    // Realtime: a frame's deadline is judged at the next tick but counted after the next step,
    // which may learn that the run ended at or before it (then the frame had no deadline).
    let mut judged: Option<(u64, bool)> = None;
    let ended = loop {
        let next = io.last_sent().map_or(0, |f| f + 1);
        if let (Some(f), Some(w)) = (&recorder, &ack_waiter)
            && stats.waiting(|| f.before_frame(next, w, stall))? == Wake::Stop
        {
            break Ended::Stopped;
        }
        let flow = stats.stepping(|| node.step(io))?;
        if let Some((frame, on_time)) = judged.take() {
            // A source that learned of the run's end in this step: the frame in flight when
            // the run ended has no deadline (its consumers may already have stopped).
            if node.run_end_frame().is_none() {
                if !on_time {
                    tracing::debug!("deadline miss: frame {frame} (its barrier inputs were late)");
                }
                stats.deadlines.record(on_time);
            }
        }
        if flow == Flow::Finished {
            break Ended::Finished;
        }
        inject_fault(io, settings);
        let Some(frame) = io.last_sent() else { continue };
        // Realtime: the recorder is asked to drain once the frame's barrier inputs are in (the
        // pipeline is then idle until the next tick, so the recorder's work does not delay the
        // frame), or at the tick if they are late.
        let mut drain_due = recorder.is_some() && !settings.mode.is_lockstep();
        if settings.mode.is_lockstep() {
            // The frame the barrier inputs must have delivered: the one just published, or an
            // older one for a source whose inputs act late (none: step again at once).
            let Some(wanted) = node.barrier_frame(frame) else { continue };
            let deadline = Instant::now() + stall;
            loop {
                let missing = barrier_missing(io, wanted, frame)?;
                let Some(&(first, _)) = missing.first() else {
                    let newest = record_latencies(io, wanted, &mut stats.latencies)?;
                    stats.woken_by(newest);
                    break;
                };
                let w = if wanted == frame { &waiter } else { one_waiters.get(first).unwrap_or(&waiter) };
                match stats.waiting(|| w.wait(deadline.saturating_duration_since(Instant::now())))? {
                    Wake::Stop => return Ok((Ended::Stopped, stats)),
                    Wake::Timeout => {
                        let topics: Vec<&str> = missing.iter().map(|&(_, t)| t).collect();
                        return Err(NodeError::Stalled(format!("no sample of frame {wanted} on {topics:?} within {stall:?}")).into());
                    }
                    _ => {}
                }
            }
        } else {
            // Sleep until the next tick; whatever arrived for this frame by then counts.
            loop {
                match stats.waiting(|| waiter.wait(Duration::from_secs(3600)))? {
                    Wake::Stop => return Ok((Ended::Stopped, stats)),
                    Wake::Tick => break,
                    Wake::Data if drain_due && barrier_missing(io, frame, frame)?.is_empty() => {
                        recorder.as_ref().expect("a due drain has a recorder").after_frame(frame)?;
                        drain_due = false;
                    }
                    _ => {}
                }
            }
            if drain_due {
                recorder.as_ref().expect("a due drain has a recorder").after_frame(frame)?;
            }
            stats.deadlines.skipped = waiter.ticks().map_or(0, |t| t.skipped());
            judged = Some((frame, barrier_missing(io, frame, frame)?.is_empty()));
            record_latencies(io, frame, &mut stats.latencies)?;
        }
    };
    Ok((ended, stats))
}

/// Waits for the next period boundary since the run's epoch, so every realtime source of a run
/// (the cameras of one robot, in separate processes) ticks in phase: frame k of every camera is
/// taken at the same instant, and perception pairs them at once. A clock alignment, at most
/// one period, once at start.
fn align_to_epoch(epoch_ns: Option<u64>, period: Duration) {
    let (Some(epoch), Ok(period)) = (epoch_ns, u64::try_from(period.as_nanos())) else { return };
    if period == 0 {
        return;
    }
    let now = rivals_contract::monotonic_ns();
    let since = now.saturating_sub(epoch);
    let next = epoch + since.div_ceil(period) * period;
    std::thread::sleep(Duration::from_nanos(next.saturating_sub(now)));
}

/// What a source's barrier inputs are, for its summary line: the part of their topic names before
/// the `/` (`command` for the sim, `percept` for a camera).
fn barrier_kind(io: &Wired<IoxTransport>) -> String {
    let mut kinds: Vec<&str> = io.inputs().iter().filter(|p| p.role() == Role::Barrier).map(|p| p.topic().split('/').next().unwrap_or("")).collect();
    kinds.dedup();
    if kinds.is_empty() { "input".to_string() } else { kinds.join("+") }
}

fn format_stats(settings: &Settings, deadlines: &DeadlineStats, latencies: &mut Latencies, kind: Kind, barrier: &str) -> String {
    let mut s = String::new();
    if kind == Kind::Source && !settings.mode.is_lockstep() {
        s.push_str(&format!("; deadline misses {} of {}", deadlines.misses, deadlines.frames));
        if deadlines.warmup > 0 {
            s.push_str(&format!(" (after {} warm-up frames)", deadlines.warmup));
        }
        if deadlines.skipped > 0 {
            s.push_str(&format!(", {} periods skipped (a step overran)", deadlines.skipped));
        }
    }
    let n = latencies.len();
    if let Some((p50, p99, max)) = latencies.summary_us() {
        s.push_str(&format!("; frame-to-{barrier} latency p50 {p50:.0} us p99 {p99:.0} us max {max:.0} us over {n} {barrier}s"));
    }
    s
}

/// The barrier inputs that have not delivered frame `wanted` yet, as (index among the barrier
/// inputs, which is their order in the transport's waitables too, topic) (older samples are dropped;
/// one of a later frame up to `published` stays queued for the node; one of a frame not yet
/// published cannot be an answer: it is refused and counted).
fn barrier_missing(io: &mut Wired<IoxTransport>, wanted: u64, published: u64) -> Result<Vec<(usize, &'static str)>, NodeError> {
    let mut missing = Vec::new();
    for (i, port) in io.inputs_mut().iter_mut().filter(|p| p.role() == Role::Barrier).enumerate() {
        loop {
            match port.peek()? {
                Some(h) if h.frame < wanted => port.discard(),
                Some(h) if h.frame > published => {
                    port.discard();
                    port.count_rejected();
                }
                Some(_) => break,
                None => {
                    missing.push((i, port.topic()));
                    break;
                }
            }
        }
    }
    Ok(missing)
}

/// Records the frame-to-input latency of every barrier input holding its sample of `frame`:
/// the camera frame's publish time (the sample's `origin_ns`) to the sample's publish time.
/// Returns the newest of those samples' publish times (the one the source waited for last).
fn record_latencies(io: &mut Wired<IoxTransport>, frame: u64, latencies: &mut Latencies) -> Result<Option<u64>, NodeError> {
    let mut newest: Option<u64> = None;
    for port in io.inputs_mut().iter_mut().filter(|p| p.role() == Role::Barrier) {
        if let Some(h) = port.peek()?.filter(|h| h.frame == frame) {
            latencies.record(h.publish_ns.saturating_sub(h.origin_ns));
            newest = Some(newest.map_or(h.publish_ns, |n| n.max(h.publish_ns)));
        }
    }
    Ok(newest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_queues_of_one_topic_report_the_worse() {
        let q = |received, lost, rejected| InputReport { received, lost, rejected };
        let inputs = inputs_by_topic([("world/ground_truth", q(10, 0, 1)), ("percept/passer", q(9, 1, 0)), ("world/ground_truth", q(0, 2, 0))].into_iter());
        assert_eq!(inputs.len(), 2);
        assert_eq!(inputs["world/ground_truth"], q(0, 2, 1));
        assert_eq!(inputs["percept/passer"], q(9, 1, 0));
    }
}
