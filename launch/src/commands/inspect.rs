//! Live introspection of a running run, without disturbing it: `rivals topics`, `rivals echo`,
//! `rivals hz` and `rivals latency`. They join the run's bus as one more subscriber (lockstep
//! sources do not wait for it; its queue overflows safely if it is slow).

use anyhow::{Context as _, anyhow, bail};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use rivals_bus::{Bus, RunContext, Subscriber, Wake, Waiter, waitset};
use rivals_contract::layout::schema_json;
use rivals_contract::*;
use rivals_recording::Schema;

/// `rivals topics|echo|hz|latency` arguments.
#[derive(clap::Subcommand, Debug)]
pub enum InspectCmd {
    /// The run's services: type, publishers, subscribers, and rate over one second.
    Topics {
        /// Run id.
        #[arg(long)]
        run: String,
    },
    /// Print the samples of one service as they arrive, decoded.
    Echo {
        /// Run id.
        #[arg(long)]
        run: String,
        /// Service name, e.g. `command/passer`.
        topic: String,
        /// Stop after this many samples.
        #[arg(long, default_value_t = 10)]
        count: u64,
    },
    /// Rate of one service, every second.
    Hz {
        /// Run id.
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
        /// Run id.
        #[arg(long)]
        run: String,
        /// Seconds to measure.
        #[arg(long, default_value_t = 5)]
        seconds: u64,
    },
}

fn join(run: &str) -> anyhow::Result<Bus> {
    let ctx = RunContext::new(run).context("--run")?;
    if ctx.shm_entries().is_empty() {
        bail!("--run {run}: no running run with that id");
    }
    Ok(Bus::join(&ctx, &format!("inspect-{}", std::process::id()))?)
}

/// What an inspector does with one typed subscriber.
trait Visit {
    fn visit<T: Sample>(&mut self, bus: &Bus, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()>;
}

/// Adapts a [`Visit`] to the contract's by-name dispatch.
struct ByName<'a, V: Visit> {
    bus: &'a Bus,
    info: &'static TopicInfo,
    v: &'a mut V,
}

impl<V: Visit> TopicVisitor for ByName<'_, V> {
    type Output = anyhow::Result<()>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        self.v.visit(self.bus, topic, self.info)
    }
}

/// Calls `v` with the typed topic of a service name.
fn dispatch(bus: &Bus, name: &str, v: &mut impl Visit) -> anyhow::Result<()> {
    let info = topics::find(name).ok_or_else(|| anyhow!("unknown service {name:?} (known: {})", topics::ALL_TOPICS.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")))?;
    topics::visit(name, ByName { bus, info, v }).unwrap_or_else(|| Err(anyhow!("unknown service {name:?}")))
}

/// Receives on `sub` for `secs` (or until `stop` says so), calling `f` per sample.
fn receive<T: Sample>(sub: &Subscriber<T>, secs: f64, mut f: impl FnMut(&Header, &T) -> bool) -> anyhow::Result<()> {
    let ws = waitset()?;
    let waiter = Waiter::new(&ws, &[sub])?;
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() || waiter.wait(left)? == Wake::Stop {
            return Ok(());
        }
        while let Some(s) = sub.try_recv()? {
            if !f(s.user_header(), s.payload()) {
                return Ok(());
            }
        }
    }
}

struct Row(Vec<String>);
impl Visit for Row {
    fn visit<T: Sample>(&mut self, bus: &Bus, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()> {
        let Some((pubs, subs)) = bus.peek(topic)? else { return Ok(()) };
        let sub = bus.subscriber(topic)?;
        let mut n = 0u64;
        receive(&sub, 1.0, |_, _| {
            n += 1;
            true
        })?;
        self.0.push(format!("{:<26} {:<24} {:>10} {:>11} {:>9}", info.name, info.type_name, pubs, subs, n));
        Ok(())
    }
}

struct Echo(u64);
impl Visit for Echo {
    fn visit<T: Sample>(&mut self, bus: &Bus, topic: &Topic<T>, info: &TopicInfo) -> anyhow::Result<()> {
        let schema = Schema::parse(schema_json(info.type_name, info.size).context("no layout")?.as_bytes())?;
        let sub = bus.subscriber(topic)?;
        let mut left = self.0;
        receive(&sub, 3600.0, |h, p| {
            let mut data = bytemuck::bytes_of(h).to_vec();
            data.extend_from_slice(bytemuck::bytes_of(p));
            match schema.decode(&data) {
                Ok(d) => println!("{}", d.to_line()),
                Err(e) => eprintln!("cannot decode: {e}"),
            }
            left -= 1;
            left > 0
        })
    }
}

struct Hz(u64);
impl Visit for Hz {
    fn visit<T: Sample>(&mut self, bus: &Bus, topic: &Topic<T>, _: &TopicInfo) -> anyhow::Result<()> {
        let sub = bus.subscriber(topic)?;
        for _ in 0..self.0 {
            let mut n = 0u64;
            receive(&sub, 1.0, |_, _| {
                n += 1;
                true
            })?;
            println!("{}: {n} Hz, {} lost so far", topic.name, sub.gaps());
        }
        Ok(())
    }
}

/// Runs an inspection command.
pub fn main(cmd: InspectCmd) -> ExitCode {
    let r = match cmd {
        InspectCmd::Topics { run } => join(&run).and_then(|bus| {
            let mut rows = Row(Vec::new());
            for t in topics::ALL_TOPICS {
                dispatch(&bus, t.name, &mut rows)?;
            }
            println!("{:<26} {:<24} {:>10} {:>11} {:>9}", "service", "type", "publishers", "subscribers", "samples/s");
            for r in rows.0 {
                println!("{r}");
            }
            Ok(())
        }),
        InspectCmd::Echo { run, topic, count } => join(&run).and_then(|bus| dispatch(&bus, &topic, &mut Echo(count.max(1)))),
        InspectCmd::Hz { run, topic, seconds } => join(&run).and_then(|bus| dispatch(&bus, &topic, &mut Hz(seconds.max(1)))),
        InspectCmd::Latency { run, seconds } => join(&run).and_then(|bus| latency(&bus, seconds)),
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
