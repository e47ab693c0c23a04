//! `rivals-logger`: records every sample of every service of a run into one MCAP file
//! (`rivals-recording` conventions): the exact header and payload bytes, receive and publish
//! times, one channel per service, a layout schema per type.
//!
//! The receive loop only copies bytes; a writer thread compresses and writes. Sequence numbers
//! are checked per service: a gap is written into the file and reported at the end. Started by
//! a lockstep launch file it is a flow-controlled subscriber (`log/ack`): the simulator never
//! runs more than a few frames ahead of it, so nothing is lost. Attached to a running run
//! (`rivals record --run`) it records best effort and reports every gap.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, Publisher, RunContext, Subscriber, Wake, Waitable, Waiter, waitset};
use rivals_contract::*;
use rivals_recording::{Sample as Record, Writer};

#[derive(Parser, Debug)]
#[command(about = "Rivals recorder: every sample of a run into one MCAP file")]
struct Args {
    /// Output file (default: $RIVALS_RUN_DIR/recording.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record only these services (comma-separated names; default: every run service).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Write uncompressed chunks.
    #[arg(long)]
    no_compression: bool,
    /// Attached to a run that did not plan for a recorder: no flow control, best effort.
    #[arg(long)]
    attach: bool,
    /// Scheduling niceness of the recorder (0 = as the pipeline). A positive value lets the
    /// pipeline processes have the cores first (flow control keeps the recording lossless), but
    /// a starved recorder also starts late and, in lockstep, holds the run back; it measured no
    /// faster on 2 cores, so the default is 0.
    #[arg(long, default_value_t = 0)]
    nice: i32,
    /// Print the topics this process publishes and subscribes to, then exit.
    #[arg(long)]
    ports: bool,
}

/// The services a recorder records by default: every one of the contract but the test ones.
fn run_topics() -> Vec<&'static TopicInfo> {
    topics::ALL_TOPICS.iter().filter(|t| !t.name.starts_with("test/") && t.name != topics::LOG_ACK.name).collect()
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        for t in selected(&args).unwrap_or_default() {
            println!("sub {}", t.name);
        }
        if !args.attach {
            println!("pub {}", topics::LOG_ACK.name);
        }
        return ExitCode::SUCCESS;
    }
    rivals_bus::exit_code(run(&args))
}

fn selected(args: &Args) -> Result<Vec<&'static TopicInfo>, String> {
    if args.topics.is_empty() {
        return Ok(run_topics());
    }
    args.topics.iter().map(|n| topics::find(n).ok_or_else(|| format!("--topics: unknown service {n:?} (known: {})", run_topics().iter().map(|t| t.name).collect::<Vec<_>>().join(", ")))).collect()
}

/// One recorded service: a typed subscriber turned into byte records.
trait Tap {
    fn topic(&self) -> &'static str;
    fn waitable(&self) -> &dyn Waitable;
    /// Takes every queued sample; returns how many, and the newest frame number seen.
    fn drain(&self, writer: &Writer) -> Result<u64, String>;
    fn last_frame(&self) -> Option<u64>;
    fn received(&self) -> u64;
    fn missing(&self) -> u64;
    /// True once a sample announced the end of the run.
    fn ended(&self) -> bool;
}

struct TypedTap<T: Sample> {
    sub: Subscriber<T>,
    channel: u16,
    ended: Cell<bool>,
    last_seq: Cell<Option<u64>>,
    last_frame: Cell<Option<u64>>,
    missing: Cell<u64>,
}

fn as_bytes<T>(v: &T, len: usize) -> &[u8] {
    // SAFETY: every sample type is repr(C) plain data with no padding-sensitive invariants;
    // `len` never exceeds size_of::<T>() (checked by the `used` functions).
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), len.min(std::mem::size_of::<T>())) }
}

impl<T: Sample> Tap for TypedTap<T> {
    fn topic(&self) -> &'static str {
        self.sub.topic()
    }
    fn waitable(&self) -> &dyn Waitable {
        &self.sub
    }
    fn drain(&self, writer: &Writer) -> Result<u64, String> {
        let mut n = 0;
        while let Some(s) = self.sub.try_recv().map_err(|e| e.to_string())? {
            let recv_ns = monotonic_ns();
            let h = *s.user_header();
            let payload = as_bytes(s.payload(), s.payload().used_bytes());
            if s.payload().ends_run() {
                self.ended.set(true);
            }
            let mut data = Vec::with_capacity(std::mem::size_of::<Header>() + payload.len());
            data.extend_from_slice(as_bytes(&h, std::mem::size_of::<Header>()));
            data.extend_from_slice(payload);
            drop(s);
            if let Some(last) = self.last_seq.get() {
                if h.seq > last + 1 {
                    self.missing.set(self.missing.get() + h.seq - last - 1);
                    writer.gap(recv_ns, self.topic(), last + 1, h.seq - last - 1)?;
                }
            }
            self.last_seq.set(Some(h.seq));
            self.last_frame.set(Some(h.frame));
            writer.write(Record { channel: self.channel, recv_ns, publish_ns: h.publish_ns, seq: h.seq, data })?;
            n += 1;
        }
        Ok(n)
    }
    fn last_frame(&self) -> Option<u64> {
        self.last_frame.get()
    }
    fn received(&self) -> u64 {
        self.sub.received()
    }
    fn missing(&self) -> u64 {
        self.missing.get()
    }
    fn ended(&self) -> bool {
        self.ended.get()
    }
}

/// Opens the typed subscriber a service's payload type needs.
struct OpenTap<'a> {
    bus: &'a Bus,
    channel: u16,
}

impl TopicVisitor for OpenTap<'_> {
    type Output = Result<Box<dyn Tap>, String>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        let sub = self.bus.subscriber(topic).map_err(|e| e.to_string())?;
        Ok(Box::new(TypedTap { sub, channel: self.channel, ended: Cell::new(false), last_seq: Cell::new(None), last_frame: Cell::new(None), missing: Cell::new(0) }))
    }
}

fn open_tap(bus: &Bus, info: &TopicInfo, channel: u16) -> Result<Box<dyn Tap>, String> {
    topics::visit(info.name, OpenTap { bus, channel }).unwrap_or_else(|| Err(format!("the recorder cannot record {:?}", info.name)))
}

fn run(args: &Args) -> Result<(), String> {
    let selected = selected(args)?;
    if args.nice != 0 {
        // SAFETY: setpriority on this process only.
        if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, args.nice) } != 0 {
            tracing::warn!("cannot set niceness {}: {}", args.nice, std::io::Error::last_os_error());
        }
    }
    let out = match (&args.out, std::env::var_os("RIVALS_RUN_DIR")) {
        (Some(p), _) => p.clone(),
        (None, Some(d)) => PathBuf::from(d).join("recording.mcap"),
        (None, None) => PathBuf::from("recording.mcap"),
    };
    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let (writer, channels) = Writer::create(&out, &selected, !args.no_compression)?;
    let bus = Bus::join(&ctx, "logger").map_err(|e| e.to_string())?;
    let mut taps = Vec::new();
    for (info, ch) in selected.iter().zip(&channels) {
        taps.push(open_tap(&bus, info, *ch)?);
    }
    // The run's end is announced on the trial events; watch them even if they are not recorded
    // (then this subscriber is not in the graph, so no lockstep source counts it).
    let events_recorded = selected.iter().any(|t| t.name == topics::TRIAL_EVENTS.name);
    let events: Option<Subscriber<TrialEvent>> = if events_recorded { None } else { Some(bus.subscriber(&topics::TRIAL_EVENTS).map_err(|e| e.to_string())?) };
    let acks: Option<Publisher<Ack>> = if args.attach { None } else { Some(bus.publisher(&topics::LOG_ACK).map_err(|e| e.to_string())?) };
    // Wake once per frame, not once per sample: on the last samples of a frame (commands,
    // else percepts, else whatever is recorded) and on the trial events; every wake drains
    // every queue. Fewer wakes leave the cores to the pipeline.
    let wake_on = ["command/", "percept/", "world/ground_truth", "camera/"]
        .iter()
        .find(|prefix| taps.iter().any(|t| t.topic().starts_with(**prefix)))
        .copied()
        .unwrap_or("");
    let ws = waitset().map_err(|e| e.to_string())?;
    let mut waitables: Vec<&dyn Waitable> = taps.iter().filter(|t| wake_on.is_empty() || t.topic().starts_with(wake_on) || t.topic() == topics::TRIAL_EVENTS.name).map(|t| t.waitable()).collect();
    if let Some(e) = &events {
        waitables.push(e);
    }
    let waiter = Waiter::new(&ws, &waitables).map_err(|e| e.to_string())?;
    let mut run_ended = false;
    let mut total = 0u64;
    let mut acked: Option<u64> = None;
    loop {
        let stopped = waiter.wait(Duration::from_millis(500)).map_err(|e| e.to_string())? == Wake::Stop;
        for t in &taps {
            total += t.drain(&writer)?;
        }
        if let Some(e) = &events {
            while let Some(s) = e.try_recv().map_err(|e| e.to_string())? {
                run_ended |= s.payload().kind == TrialEventKind::RunEnd as u8;
            }
        }
        run_ended |= taps.iter().any(|t| t.ended());
        if let Some(a) = &acks {
            // Acknowledge the newest frame that every per-frame service has delivered (events are
            // stamped with the next frame, so they do not count). The sim stays at most
            // RECORDER_LAG frames ahead of it, fewer than any queue holds.
            if let Some(frame) = taps.iter().filter(|t| t.topic() != topics::TRIAL_EVENTS.name).filter_map(|t| t.last_frame()).min() {
                if acked != Some(frame) {
                    a.send(frame, None, Ack { frame, samples: total }).map_err(|e| e.to_string())?;
                    acked = Some(frame);
                }
            }
        }
        if run_ended || stopped {
            // Whatever is still queued was published before the end: take it too.
            for t in &taps {
                total += t.drain(&writer)?;
            }
            break;
        }
    }
    let mut summary = BTreeMap::new();
    summary.insert("run_id".to_string(), ctx.run_id().to_string());
    summary.insert("ended".to_string(), if run_ended { "run end" } else { "stopped" }.to_string());
    summary.insert("flow_control".to_string(), acks.is_some().to_string());
    let mut missing_total = 0;
    for t in &taps {
        summary.insert(format!("received.{}", t.topic()), t.received().to_string());
        summary.insert(format!("missing.{}", t.topic()), t.missing().to_string());
        missing_total += t.missing();
    }
    let stats = writer.finish(summary)?;
    println!(
        "logger: {total} samples ({:.1} MB before compression) in {}, {missing_total} lost{}",
        stats.bytes as f64 / 1e6,
        out.display(),
        if missing_total > 0 { " (gaps are recorded in the file)" } else { "" }
    );
    Ok(())
}
