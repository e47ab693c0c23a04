//! `rivals-replay`: publishes recorded samples into a run, so perception or a learner can be
//! re-run on recorded data. Messages go out in their original publish order (the recorded
//! headers' CLOCK_MONOTONIC publish times), with their recorded frame numbers and payload bytes.
//!
//! Pacing: `--pace-on TOPICS` (lockstep: before a message of a newer frame, wait until every
//! listed service delivered the previous frame, so no consumer queue overflows), `--speed X`
//! (the recorded clock, X times faster), or neither (as fast as possible; consumers may drop).

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use rivals_bus::{Bus, Publisher, RunContext, Subscriber, Wake, Waitable, Waiter, waitset};
use rivals_contract::*;
use rivals_recording::Recording;

#[derive(Parser, Debug)]
#[command(about = "Rivals replay: recorded samples into a fresh run")]
struct Args {
    /// The recording.
    #[arg(long)]
    file: PathBuf,
    /// Services to replay (comma-separated; default: every sample service in the file).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Lockstep pacing: services whose delivery of frame k releases frame k+1.
    #[arg(long, value_delimiter = ',')]
    pace_on: Vec<String>,
    /// Follow the recorded clock, this many times faster (1 = as recorded).
    #[arg(long, conflicts_with = "pace_on")]
    speed: Option<f64>,
    /// Print the topics this process publishes and subscribes to, then exit.
    #[arg(long)]
    ports: bool,
}

/// Frames the replay may run ahead of a recorder (its queues hold at least 4).
const RECORDER_LAG: u64 = 3;

/// One recorded message to publish.
struct Item {
    topic: usize,
    frame: u64,
    publish_ns: u64,
    payload: Vec<u8>,
}

/// A typed publisher that sends recorded payload bytes.
trait Out {
    fn send(&self, frame: u64, payload: &[u8]) -> Result<(), String>;
    fn wait_ready(&self, bus: &Bus) -> Result<(), String>;
}

struct TypedOut<T: Sample>(Publisher<T>);

impl<T: Sample> Out for TypedOut<T> {
    fn send(&self, frame: u64, payload: &[u8]) -> Result<(), String> {
        if payload.len() > std::mem::size_of::<T>() {
            return Err(format!("{}: recorded payload of {} bytes is larger than the type ({})", self.0.topic(), payload.len(), std::mem::size_of::<T>()));
        }
        self.0
            .send_in_place(frame, None, |slot| {
                // SAFETY: the slot is at least size_of::<T>() bytes and payload is no longer; the
                // recorded bytes are a sample of this very layout (checked by type name).
                unsafe { std::ptr::copy_nonoverlapping(payload.as_ptr(), slot.as_mut_ptr().cast::<u8>(), payload.len()) };
            })
            .map_err(|e| e.to_string())
    }
    fn wait_ready(&self, bus: &Bus) -> Result<(), String> {
        bus.wait_for_subscribers(&self.0).map_err(|e| e.to_string())
    }
}

/// Opens the typed publisher of a service.
struct OpenOut<'a>(&'a Bus);

impl TopicVisitor for OpenOut<'_> {
    type Output = Result<Box<dyn Out>, String>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        Ok(Box::new(TypedOut(self.0.publisher(topic).map_err(|e| e.to_string())?)))
    }
}

fn open_out(bus: &Bus, name: &str) -> Result<Box<dyn Out>, String> {
    topics::visit(name, OpenOut(bus)).unwrap_or_else(|| Err(format!("cannot replay {name:?}")))
}

/// A paced consumer output: the newest frame it delivered.
trait Pace {
    fn waitable(&self) -> &dyn Waitable;
    fn drain(&self) -> Result<Option<u64>, String>;
}

impl<T: Sample> Pace for Subscriber<T> {
    fn waitable(&self) -> &dyn Waitable {
        self
    }
    fn drain(&self) -> Result<Option<u64>, String> {
        let mut newest = None;
        while let Some(s) = self.try_recv().map_err(|e| e.to_string())? {
            newest = Some(s.user_header().frame);
        }
        Ok(newest)
    }
}

/// Opens the typed subscriber of a paced consumer output.
struct OpenPace<'a>(&'a Bus);

impl TopicVisitor for OpenPace<'_> {
    type Output = Result<Box<dyn Pace>, String>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        Ok(Box::new(self.0.subscriber(topic).map_err(|e| e.to_string())?))
    }
}

fn open_pace(bus: &Bus, name: &str) -> Result<Box<dyn Pace>, String> {
    topics::visit(name, OpenPace(bus)).unwrap_or_else(|| Err(format!("--pace-on: unknown service {name:?}")))
}

/// Reads the recording: the selected topics and their messages in publish order.
fn load(args: &Args) -> Result<(Vec<String>, Vec<Item>), String> {
    let mut rec = Recording::open(&args.file)?;
    let mut names: Vec<String> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut items = Vec::new();
    let wanted = |t: &str| if args.topics.is_empty() { topics::find(t).is_some() && !t.starts_with("test/") && t != topics::LOG_ACK.name } else { args.topics.iter().any(|w| w == t) };
    rec.scan(|m| {
        if !wanted(&m.channel.topic) || m.data.len() < std::mem::size_of::<Header>() {
            return;
        }
        let expected = topics::find(&m.channel.topic).map(|t| t.type_name);
        if expected != Some(m.channel.type_name.as_str()) {
            return;
        }
        let i = *index.entry(m.channel.topic.clone()).or_insert_with(|| {
            names.push(m.channel.topic.clone());
            names.len() - 1
        });
        let frame = u64::from_le_bytes(m.data[0..8].try_into().expect("8 bytes"));
        let publish_ns = u64::from_le_bytes(m.data[16..24].try_into().expect("8 bytes"));
        items.push(Item { topic: i, frame, publish_ns, payload: m.data[std::mem::size_of::<Header>()..].to_vec() });
    });
    if let Some(d) = &rec.damage {
        eprintln!("replay: {}: reading stopped early ({d}); replaying what was read", args.file.display());
    }
    for t in &args.topics {
        if !names.contains(t) {
            return Err(format!("{}: no messages on {t:?} to replay", args.file.display()));
        }
    }
    items.sort_by_key(|m| m.publish_ns);
    Ok((names, items))
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        return match load(&args) {
            Ok((names, _)) => {
                for n in names {
                    println!("pub {n}");
                }
                for p in &args.pace_on {
                    println!("sub {p}");
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        };
    }
    rivals_bus::exit_code(run(&args))
}

fn run(args: &Args) -> Result<(), String> {
    let (names, items) = load(args)?;
    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let bus = Bus::join(&ctx, "replay").map_err(|e| e.to_string())?;
    let outs: Vec<Box<dyn Out>> = names.iter().map(|n| open_out(&bus, n)).collect::<Result<_, _>>()?;
    let paces: Vec<Box<dyn Pace>> = args.pace_on.iter().map(|n| open_pace(&bus, n)).collect::<Result<_, _>>()?;
    for o in &outs {
        o.wait_ready(&bus)?;
    }
    let ws = waitset().map_err(|e| e.to_string())?;
    let waitables: Vec<&dyn Waitable> = paces.iter().map(|p| p.waitable()).collect();
    let waiter = Waiter::new(&ws, &waitables).map_err(|e| e.to_string())?;
    // A recorder in the run (`log/ack`): stay at most RECORDER_LAG frames ahead of it, as the
    // simulator does, so the recording of the replayed run loses nothing either.
    let flow = std::env::var(rivals_bus::ENV_FLOW_CONTROL).unwrap_or_default();
    let acks: Option<Subscriber<Ack>> = if flow == topics::LOG_ACK.name { Some(bus.subscriber(&topics::LOG_ACK).map_err(|e| e.to_string())?) } else { None };
    let ack_ws = waitset().map_err(|e| e.to_string())?;
    let ack_waiter = match &acks {
        Some(a) => Some(Waiter::new(&ack_ws, &[a as &dyn Waitable]).map_err(|e| e.to_string())?),
        None => None,
    };
    let mut acked: Option<u64> = None;
    let mut delivered: Vec<Option<u64>> = vec![None; paces.len()];
    let is_event: Vec<bool> = names.iter().map(|n| n == topics::TRIAL_EVENTS.name).collect();
    let mut current: Option<u64> = None;
    let started = Instant::now();
    let t0 = items.first().map_or(0, |m| m.publish_ns);
    for (k, m) in items.iter().enumerate() {
        // Before a newer frame, and before the last message (the run's end), the frames so far
        // must have come out of every paced consumer.
        let last = k + 1 == items.len();
        if let Some(c) = current.filter(|c| (m.frame > *c || last) && !paces.is_empty()) {
            // Lockstep: frame c must have come out of every paced consumer first.
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                for (d, p) in delivered.iter_mut().zip(&paces) {
                    if let Some(f) = p.drain()? {
                        *d = Some(d.map_or(f, |x| x.max(f)));
                    }
                }
                if delivered.iter().all(|d| d.is_some_and(|f| f >= c)) {
                    break;
                }
                match waiter.wait(deadline.saturating_duration_since(Instant::now())).map_err(|e| e.to_string())? {
                    Wake::Stop => return Ok(()),
                    Wake::Timeout => return Err(format!("replay stalled: {:?} did not deliver frame {c} within 30 s", args.pace_on)),
                    _ => {}
                }
            }
        }
        if let (Some(a), Some(w)) = (&acks, &ack_waiter) {
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                while let Some(s) = a.try_recv().map_err(|e| e.to_string())? {
                    acked = Some(acked.unwrap_or(0).max(s.payload().frame));
                }
                if m.frame < RECORDER_LAG || acked.is_some_and(|f| f + RECORDER_LAG >= m.frame) {
                    break;
                }
                match w.wait(deadline.saturating_duration_since(Instant::now())).map_err(|e| e.to_string())? {
                    Wake::Stop => return Ok(()),
                    Wake::Timeout => return Err(format!("replay stalled: the recorder acknowledged no frame after {acked:?} within 30 s")),
                    _ => {}
                }
            }
        }
        if let Some(speed) = args.speed {
            let due = Duration::from_nanos(((m.publish_ns - t0) as f64 / speed.max(1e-6)) as u64);
            let now = started.elapsed();
            if due > now {
                // Following the recorded clock is the point of --speed: this wait is the pacing.
                std::thread::sleep(due - now);
            }
        }
        outs[m.topic].send(m.frame, &m.payload)?;
        // Trial events are stamped with the frame that follows and make no output: only the
        // other services' frames are waited for.
        if !is_event[m.topic] {
            current = Some(current.map_or(m.frame, |c| c.max(m.frame)));
        }
    }
    println!("replay: {} samples of {} services in {:.2} s", items.len(), names.len(), started.elapsed().as_secs_f64());
    Ok(())
}
