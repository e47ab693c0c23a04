//! Live introspection of a running run, without disturbing it: `rivals topics`, `rivals echo`,
//! `rivals hz` and `rivals latency`. They join the run's bus as one more subscriber (lockstep
//! sources do not wait for it; its queue overflows safely if it is slow). `rivals hz` and
//! `rivals topics` use passive ones, drained every 20 ms and counting by sequence numbers, so
//! watching a run's rates costs the run no notification and no wake-up per sample.

use anyhow::{Context as _, anyhow, bail};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use rivals_bus::{Bus, RunContext, Subscriber, Waiter, Wake, waitset};
use rivals_contract::layout::schema_json;
use rivals_contract::*;
use rivals_recording::Schema;

/// `rivals topics|echo|hz|latency|ps|stop` arguments. `--run latest` is the newest live run.
#[derive(clap::Subcommand, Debug)]
pub enum InspectCmd {
    /// The run's services: type, publishers, subscribers, and rate over one second.
    Topics {
        /// Run id, or `latest`.
        #[arg(long)]
        run: String,
    },
    /// Print the samples of one service as they arrive, decoded; ends with the run.
    Echo {
        /// Run id, or `latest`.
        #[arg(long)]
        run: String,
        /// Service name, e.g. `command/passer`.
        topic: String,
        /// Stop after this many samples.
        #[arg(long, default_value_t = 10)]
        count: u64,
    },
    /// Rate of one service, every second; ends with the run.
    Hz {
        /// Run id, or `latest`.
        #[arg(long)]
        run: String,
        /// Service name.
        topic: String,
        /// Seconds to measure.
        #[arg(long, default_value_t = 5)]
        seconds: u64,
    },
    /// End-to-end latency: camera frame published -> command published, p50 / p99 / max.
    Latency {
        /// Run id, or `latest`.
        #[arg(long)]
        run: String,
        /// Seconds to measure.
        #[arg(long, default_value_t = 5)]
        seconds: u64,
    },
    /// The live runs: id, mode, processes, trials done, age.
    Ps,
    /// Stop a live run as Ctrl-C would (its launcher tears it down in order); waits for it.
    Stop {
        /// Run id, or `latest`.
        run: String,
    },
}

/// The run `run` names (`latest`: the newest live one); it must be live.
pub fn resolve(run: &str) -> anyhow::Result<RunContext> {
    if run == "latest" {
        return rivals_bus::live_runs().into_iter().next().ok_or_else(|| anyhow!("--run latest: no run is live"));
    }
    let ctx = RunContext::new(run).context("--run")?;
    if !ctx.is_live() && ctx.shm_entries().is_empty() {
        bail!("--run {run}: no running run with that id (`rivals ps` lists them)");
    }
    Ok(ctx)
}

fn join(ctx: &RunContext) -> anyhow::Result<Bus> {
    Ok(Bus::join(ctx, &format!("inspect-{}", std::process::id()))?)
}

/// What an inspector does with one typed subscriber.
trait Visit {
    fn visit<T: Sample>(&mut self, run: &Live, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()>;
}

/// Adapts a [`Visit`] to the contract's by-name dispatch.
struct ByName<'a, V: Visit> {
    run: &'a Live,
    info: &'static TopicInfo,
    v: &'a mut V,
}

impl<V: Visit> TopicVisitor for ByName<'_, V> {
    type Output = anyhow::Result<()>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        self.v.visit(self.run, topic, self.info)
    }
}

/// A live run being inspected: its bus and whether it still runs.
pub struct Live {
    bus: Bus,
    ctx: RunContext,
}

impl Live {
    fn open(run: &str) -> anyhow::Result<Live> {
        let ctx = resolve(run)?;
        Ok(Live { bus: join(&ctx)?, ctx })
    }

    /// True once the run's launcher is gone.
    fn ended(&self) -> bool {
        !self.ctx.is_live()
    }
}

/// Calls `v` with the typed topic of a service name.
fn dispatch(run: &Live, name: &str, v: &mut impl Visit) -> anyhow::Result<()> {
    let info = topics::find(name).ok_or_else(|| anyhow!("unknown service {name:?} (known: {})", topics::ALL_TOPICS.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")))?;
    topics::visit(name, ByName { run, info, v }).unwrap_or_else(|| Err(anyhow!("unknown service {name:?}")))
}

/// How a receive loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Until {
    /// The time was up, or the callback had enough.
    Done,
    /// The run ended.
    RunEnded,
}

/// The longest a live tool waits before it looks whether the run still runs.
const RUN_CHECK: Duration = Duration::from_millis(200);

/// Receives on `sub` for `secs` (or until `f` says stop, or the run ends), calling `f` per sample.
fn receive<T: Sample>(run: &Live, sub: &Subscriber<T>, secs: f64, mut f: impl FnMut(&Header, &T) -> bool) -> anyhow::Result<Until> {
    let ws = waitset()?;
    let waiter = Waiter::new(&ws, &[sub])?;
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        while let Some(s) = sub.try_recv()? {
            if !f(s.user_header(), s.payload()) {
                return Ok(Until::Done);
            }
        }
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(Until::Done);
        }
        if run.ended() {
            return Ok(Until::RunEnded);
        }
        if waiter.wait(left.min(RUN_CHECK))? == Wake::Stop {
            return Ok(Until::Done);
        }
    }
}

/// What a subscriber saw: the first and the newest sequence number, and how many samples.
#[derive(Default)]
struct Seen {
    first: Option<u64>,
    newest: Option<u64>,
    count: u64,
}

/// A passive subscriber of any type, noting the sequence numbers of what arrives (for `topics`
/// and `hz`).
trait Counter {
    fn drain(&self, seen: &mut Seen) -> anyhow::Result<()>;
}

impl<T: Sample> Counter for Subscriber<T> {
    fn drain(&self, seen: &mut Seen) -> anyhow::Result<()> {
        while let Some(s) = self.try_recv()? {
            seen.first.get_or_insert(s.user_header().seq);
            seen.newest = Some(s.user_header().seq);
            seen.count += 1;
        }
        Ok(())
    }
}

/// Every existing service of the run with its publishers and subscribers, and a subscriber.
struct Rows(Vec<(&'static TopicInfo, usize, usize, Box<dyn Counter>)>);
impl Visit for Rows {
    fn visit<T: Sample>(&mut self, run: &Live, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()> {
        let Some((pubs, subs)) = run.bus.peek(topic)? else { return Ok(()) };
        let info = topics::find(info.name).expect("a contract topic");
        self.0.push((info, pubs, subs, Box::new(run.bus.passive_subscriber(topic)?)));
        Ok(())
    }
}

fn list_topics(run: &Live) -> anyhow::Result<()> {
    let mut rows = Rows(Vec::new());
    for t in topics::ALL_TOPICS {
        dispatch(run, t.name, &mut rows)?;
    }
    // One second for all of them together, drained on a clock (passive subscribers, as for
    // `hz`: the run's publishers neither notify nor wake this tool), counted by sequence numbers.
    let ws = waitset()?;
    let clock = Waiter::new(&ws, &[])?.with_ticks(None, HZ_DRAIN)?;
    let mut seen: Vec<Seen> = rows.0.iter().map(|_| Seen::default()).collect();
    let start = Instant::now();
    loop {
        for (s, r) in seen.iter_mut().zip(&rows.0) {
            r.3.drain(s)?;
        }
        if start.elapsed() >= Duration::from_secs(1) || clock.wait(HZ_DRAIN)? == Wake::Stop {
            break;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let counts = seen.iter().map(|s| (published(None, s.first, s.newest) as f64 / secs).round() as u64);
    println!("{:<26} {:<24} {:>10} {:>11} {:>9}", "service", "type", "publishers", "subscribers", "samples/s");
    for ((info, pubs, subs, _), n) in rows.0.iter().zip(counts) {
        // This tool's own subscriber is not one of the run's.
        println!("{:<26} {:<24} {:>10} {:>11} {:>9}", info.name, info.type_name, pubs, subs, n);
    }
    Ok(())
}

struct Echo(u64, Until);
impl Visit for Echo {
    fn visit<T: Sample>(&mut self, run: &Live, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()> {
        let schema = Schema::parse(schema_json(info.type_name, info.size).context("no layout")?.as_bytes())?;
        let sub = run.bus.subscriber(topic)?;
        let mut left = self.0;
        self.1 = receive(run, &sub, 3600.0 * 24.0, |h, p| {
            let mut data = bytemuck::bytes_of(h).to_vec();
            data.extend_from_slice(bytemuck::bytes_of(p));
            let line = match schema.decode(&data) {
                Ok(d) => d.to_line(),
                Err(e) => format!("cannot decode: {e}"),
            };
            // A reader that went away (`rivals echo ... | head`) ends the echo.
            use std::io::Write as _;
            let mut out = std::io::stdout().lock();
            if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
                return false;
            }
            left -= 1;
            left > 0
        })?;
        Ok(())
    }
}

struct Hz(u64, Until);

/// How often `rivals hz` drains its queue.
const HZ_DRAIN: Duration = Duration::from_millis(20);

impl Visit for Hz {
    /// A passive subscriber, drained on a clock: the publisher neither notifies this tool nor
    /// wakes it per sample (in a realtime run, a watcher woken by every camera frame delayed
    /// the frame's perception). The rate comes from the publisher's sequence numbers, so it is
    /// exact even when the tool's queue overflows (a fast lockstep run); what the queue dropped
    /// is counted as not seen.
    fn visit<T: Sample>(&mut self, run: &Live, topic: &Topic<T>, _: &TopicInfo) -> anyhow::Result<()> {
        let sub = run.bus.passive_subscriber(topic)?;
        let ws = waitset()?;
        let clock = Waiter::new(&ws, &[])?.with_ticks(None, HZ_DRAIN)?;
        // The sequence number of the newest sample seen before the current second.
        let mut before: Option<u64> = None;
        for _ in 0..self.0 {
            let mut seen = Seen::default();
            let start = Instant::now();
            let end = start + Duration::from_secs(1);
            while Instant::now() < end {
                sub.drain(&mut seen)?;
                if run.ended() {
                    self.1 = Until::RunEnded;
                    return Ok(());
                }
                if clock.wait(HZ_DRAIN)? == Wake::Stop {
                    return Ok(());
                }
            }
            let published = published(before, seen.first, seen.newest);
            before = seen.newest.or(before);
            // The second ends at the first drain after it: a rate over the time it took.
            let hz = published as f64 / start.elapsed().as_secs_f64();
            println!("{}: {hz:.0} Hz, {} not seen by this tool so far ({} seen in this second)", topic.name, sub.gaps(), seen.count);
        }
        Ok(())
    }
}

/// Samples published in a second, from the sequence numbers seen: from the newest one seen
/// before it (`before`; in the first second, from the first one seen in it) to the newest one
/// seen in it. A publisher that restarted (its numbers begin again) counts from its restart.
fn published(before: Option<u64>, first: Option<u64>, newest: Option<u64>) -> u64 {
    match (before, first, newest) {
        (Some(b), Some(f), Some(n)) if f > b => n - b,
        (_, Some(f), Some(n)) => n.saturating_sub(f) + 1,
        _ => 0,
    }
}

fn ended_note(until: Until) {
    if until == Until::RunEnded {
        println!("run ended");
    }
}

/// `rivals ps`: the live runs.
fn ps() -> anyhow::Result<()> {
    let runs = rivals_bus::live_runs();
    if runs.is_empty() {
        println!("no live runs");
        return Ok(());
    }
    println!("{:<34} {:<9} {:>9} {:>11} {:>8} {:>8}  directory", "run", "mode", "processes", "trials", "age", "pid");
    for ctx in runs {
        let dir = ctx.run_dir();
        let manifest = dir.as_deref().and_then(|d| rivals::run_dir::Manifest::read(d).ok());
        let (mode, processes, total) =
            manifest.as_ref().map_or(("?".to_string(), "?".to_string(), "?".to_string()), |m| (m.launch.run.mode.clone(), m.launch.process.len().to_string(), m.launch.run.trials.to_string()));
        let done = dir.as_deref().and_then(|d| std::fs::read_to_string(d.join("trials.csv")).ok()).map_or(0, |t| t.lines().count().saturating_sub(1));
        let age = ctx.claimed_at().and_then(|t| t.elapsed().ok()).map_or("?".to_string(), |a| format!("{}s", a.as_secs()));
        let pid = ctx.owner().map_or("?".to_string(), |p| p.to_string());
        println!("{:<34} {:<9} {:>9} {:>11} {:>8} {:>8}  {}", ctx.run_id(), mode, processes, format!("{done}/{total}"), age, pid, dir.map_or(String::new(), |d| d.display().to_string()));
    }
    Ok(())
}

/// `rivals stop RUN`: SIGTERM to its launcher, which tears the run down in order; waits.
fn stop(run: &str) -> anyhow::Result<()> {
    let ctx = resolve(run)?;
    let pid = ctx.owner().filter(|p| rivals_bus::process_alive(*p)).ok_or_else(|| anyhow!("run {}: its launcher is gone (`rivals clean` removes what it left)", ctx.run_id()))?;
    // SAFETY: kill(2) with a pid read from the run's owner file, checked alive just above.
    if unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) } != 0 {
        bail!("run {}: cannot signal its launcher (pid {pid}): {}", ctx.run_id(), std::io::Error::last_os_error());
    }
    let end = Instant::now() + Duration::from_secs(60);
    while rivals_bus::process_alive(pid) {
        if Instant::now() > end {
            bail!("run {}: its launcher (pid {pid}) did not stop within 60 s", ctx.run_id());
        }
        // Polls the launcher's pid: there is nothing to wait on for another process's exit.
        std::thread::sleep(Duration::from_millis(20));
    }
    println!("run {} stopped", ctx.run_id());
    Ok(())
}

/// Runs an inspection command.
pub fn main(cmd: InspectCmd) -> ExitCode {
    // iceoryx2 explains a vanishing run in multi-line warnings; these tools say it in one line.
    rivals_bus::quiet_iceoryx();
    let r = match cmd {
        InspectCmd::Topics { run } => Live::open(&run).and_then(|live| list_topics(&live)),
        InspectCmd::Echo { run, topic, count } => Live::open(&run).and_then(|live| {
            let mut e = Echo(count.max(1), Until::Done);
            dispatch(&live, &topic, &mut e)?;
            ended_note(e.1);
            Ok(())
        }),
        InspectCmd::Hz { run, topic, seconds } => Live::open(&run).and_then(|live| {
            let mut h = Hz(seconds.max(1), Until::Done);
            dispatch(&live, &topic, &mut h)?;
            ended_note(h.1);
            Ok(())
        }),
        InspectCmd::Latency { run, seconds } => Live::open(&run).and_then(|live| latency(&live.bus, seconds)),
        InspectCmd::Ps => ps(),
        InspectCmd::Stop { run } => stop(&run),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn latency(bus: &Bus, seconds: u64) -> anyhow::Result<()> {
    let subs = [bus.subscriber(&topics::COMMAND_PASSER)?, bus.subscriber(&topics::COMMAND_INTERCEPTOR)?];
    let ws = waitset()?;
    let waiter = Waiter::new(&ws, &[&subs[0], &subs[1]])?;
    let end = Instant::now() + Duration::from_secs(seconds);
    let (mut e2e, mut delivery) = (Vec::new(), Vec::new());
    while !end.saturating_duration_since(Instant::now()).is_zero() {
        if waiter.wait(end.saturating_duration_since(Instant::now()))? == Wake::Stop {
            break;
        }
        for s in &subs {
            while let Some(c) = s.try_recv()? {
                let h = c.user_header();
                e2e.push(h.publish_ns.saturating_sub(h.origin_ns));
                delivery.push(monotonic_ns().saturating_sub(h.publish_ns));
            }
        }
    }
    if e2e.is_empty() {
        bail!("no command arrived");
    }
    for (label, v) in [("camera frame published -> command published", &mut e2e), ("command published -> received here", &mut delivery)] {
        v.sort_unstable();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        println!("{label}: p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} commands", at(0.5), at(0.99), at(1.0), v.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::published;

    #[test]
    fn a_rate_is_counted_by_sequence_numbers_whatever_the_queue_dropped() {
        // First second: samples 0..=29 published, 0, 7 and 29 seen.
        assert_eq!(published(None, Some(0), Some(29)), 30);
        // Next second: 30..=59 published, only 58 and 59 seen (the queue overflowed).
        assert_eq!(published(Some(29), Some(58), Some(59)), 30);
        // Nothing seen: nothing counted.
        assert_eq!(published(Some(59), None, None), 0);
        // The publisher restarted (numbers begin at 0 again): counted from its restart.
        assert_eq!(published(Some(59), Some(0), Some(9)), 10);
    }
}
