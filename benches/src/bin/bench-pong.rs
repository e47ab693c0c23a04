//! Benchmark helper: the far end of a ping-pong. Modes: `bus` (our blocking transport),
//! `raw` (plain iceoryx2 publish + notify, blocking listener), `idle` (a subscriber that only
//! waits, to measure idle CPU), `relay` (contract services from one run into another with
//! our bus alone: the bridge benchmark's baseline).

use std::time::Duration;

use clap::Parser;
use iceoryx2::prelude::*;
use rivals_bus::{Bus, RunContext, Waiter, Wake, waitset};
use rivals_contract::monotonic_ns;
use rivals_tests::fixtures::{TEST_ACK, TEST_TICK, Tick};

#[derive(Parser)]
struct Args {
    /// bus | raw | idle
    mode: String,
    /// Run id to join.
    run_id: String,
    /// Spin before blocking, in microseconds (bus mode).
    #[arg(long, default_value_t = 20)]
    spin_us: u64,
    /// Relay mode: the run the services are republished in.
    #[arg(long)]
    to: Option<String>,
    /// Relay mode: the contract services relayed (comma-separated).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
}

fn main() {
    iceoryx2::prelude::set_log_level(LogLevel::Warn);
    let args = Args::parse();
    let ctx = RunContext::new(&args.run_id).expect("run id");
    match args.mode.as_str() {
        "bus" => bus(&ctx, args.spin_us),
        "raw" => raw(&ctx),
        "raw-poll" => raw_poll(&ctx),
        "idle" => idle(&ctx),
        "relay" => relay(&ctx, &RunContext::new(args.to.as_deref().expect("--to RUN")).expect("run id"), &args.topics),
        m => panic!("unknown mode {m}"),
    }
}

fn bus(ctx: &RunContext, spin_us: u64) {
    let bus = Bus::join(ctx, "pong").unwrap();
    let ping = bus.subscriber(&TEST_TICK).unwrap();
    let pong = bus.publisher(&TEST_ACK).unwrap();
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[&ping]).unwrap().with_spin(Duration::from_micros(spin_us));
    loop {
        if waiter.wait(Duration::from_secs(30)).unwrap() != Wake::Data {
            return;
        }
        while let Some(s) = ping.try_recv().unwrap() {
            let one_way = monotonic_ns() - s.user_header().publish_ns;
            if s.payload().value == u64::MAX {
                return;
            }
            pong.send(0, None, Tick { value: s.payload().value, pad: [one_way, 0, 0, 0, 0, 0, 0] }).unwrap();
        }
    }
}

/// The same exchange with plain iceoryx2 calls and no events at all: both ends busy-poll their
/// subscriber, the physical floor of a hop (it burns a core on each side).
fn raw_poll(ctx: &RunContext) {
    use rivals_benches::raw;
    let node = raw::node(ctx);
    let open = |name: &str| raw::pubsub(&node, name);
    let sub = open("rawpoll/ping").subscriber_builder().create().unwrap();
    let publ = open("rawpoll/pong").publisher_builder().create().unwrap();
    let mut idle_since = std::time::Instant::now();
    loop {
        match sub.receive().unwrap() {
            Some(s) => {
                idle_since = std::time::Instant::now();
                let one_way = monotonic_ns() - s.user_header().0.publish_ns;
                if s.payload().0.value == u64::MAX {
                    return;
                }
                raw::send(&publ, Tick { value: s.payload().0.value, pad: [one_way, 0, 0, 0, 0, 0, 0] });
            }
            None => {
                // The ping side is gone if nothing came for this long.
                if idle_since.elapsed() > Duration::from_secs(30) {
                    return;
                }
                std::hint::spin_loop();
            }
        }
    }
}

/// The same exchange with plain iceoryx2 calls: what our wrapper is measured against.
fn raw(ctx: &RunContext) {
    use rivals_benches::raw;
    let node = raw::node(ctx);
    let open = |name: &str| raw::pubsub(&node, name);
    let event = |name: &str| raw::event(&node, name);
    let sub = open("raw/ping").subscriber_builder().create().unwrap();
    let publ = open("raw/pong").publisher_builder().create().unwrap();
    let listener = event("raw/ping").listener_builder().create().unwrap();
    let notifier = event("raw/pong").notifier_builder().create().unwrap();
    loop {
        // Ok(0) is a timeout, Err an EINTR: neither ends the exchange; the end tick does.
        let _ = listener.timed_wait(|_| {}, Duration::from_secs(1));
        while let Some(s) = sub.receive().unwrap() {
            let one_way = monotonic_ns() - s.user_header().0.publish_ns;
            if s.payload().0.value == u64::MAX {
                return;
            }
            raw::send(&publ, Tick { value: s.payload().0.value, pad: [one_way, 0, 0, 0, 0, 0, 0] });
            notifier.notify().unwrap();
        }
    }
}

fn idle(ctx: &RunContext) {
    let bus = Bus::join(ctx, "idle").unwrap();
    let ping = bus.subscriber(&TEST_TICK).unwrap();
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[&ping]).unwrap();
    println!("idle-ready");
    loop {
        match waiter.wait(Duration::from_secs(3600)).unwrap() {
            Wake::Stop => return,
            _ => {
                if let Some(s) = ping.try_recv().unwrap()
                    && s.payload().value == u64::MAX
                {
                    return;
                }
            }
        }
    }
}

/// One relayed service: its subscriber in the first run and publisher in the second.
trait Hop {
    fn forward(&self);
    fn waitable(&self) -> &dyn rivals_bus::Waitable;
}

struct TypedHop<T: rivals_contract::Sample> {
    sub: rivals_bus::Subscriber<T>,
    publ: rivals_bus::Publisher<T>,
}

impl<T: rivals_contract::Sample> Hop for TypedHop<T> {
    /// Republishes every queued sample's used bytes, keeping its frame and origin time (what
    /// the bridge does, without the network).
    fn forward(&self) {
        while let Some(s) = self.sub.try_recv().unwrap() {
            let header = *s.user_header();
            let used = s.payload().used_bytes();
            let bytes = &bytemuck::bytes_of(s.payload())[..used];
            self.publ
                .send_in_place(header.frame, Some(header.origin_ns), |slot: &mut T| {
                    bytemuck::bytes_of_mut(slot)[..used].copy_from_slice(bytes);
                    Ok::<(), rivals_bus::BusError>(())
                })
                .unwrap();
        }
    }
    fn waitable(&self) -> &dyn rivals_bus::Waitable {
        &self.sub
    }
}

struct MakeHop<'a>(&'a Bus, &'a Bus);
impl rivals_contract::TopicVisitor for MakeHop<'_> {
    type Output = Box<dyn Hop>;
    fn visit<T: rivals_contract::Sample>(self, topic: &rivals_contract::Topic<T>) -> Box<dyn Hop> {
        Box::new(TypedHop { sub: self.0.subscriber(topic).unwrap(), publ: self.1.publisher(topic).unwrap() })
    }
}

fn relay(from: &RunContext, to: &RunContext, topics: &[String]) {
    let a = Bus::join(from, "relay").unwrap();
    let b = Bus::join(to, "relay").unwrap();
    let hops: Vec<Box<dyn Hop>> = topics.iter().map(|t| rivals_contract::topics::visit(t, MakeHop(&a, &b)).expect("a contract topic")).collect();
    let ws = waitset().unwrap();
    let waitables: Vec<&dyn rivals_bus::Waitable> = hops.iter().map(|h| h.waitable()).collect();
    let waiter = Waiter::new(&ws, &waitables).unwrap();
    println!("relay-ready");
    loop {
        if waiter.wait(Duration::from_secs(3600)).unwrap() == Wake::Stop {
            return;
        }
        for h in &hops {
            h.forward();
        }
    }
}
