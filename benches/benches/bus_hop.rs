//! One bus hop between two processes: one-way latency of our blocking transport against a raw
//! iceoryx2 publish + notify ping-pong measured in the same run; CPU of an idle subscriber; and
//! the cost of publishing a camera frame written in place.
//!
//! The floor is raw iceoryx2 with both ends busy-polling (no events); rounds of the four
//! variants alternate and the percentiles pool every round.
//!
//! `cargo bench -p rivals-benches --bench bus_hop` (env `BUS_HOP_ROUNDS`, `BUS_HOP_IDLE_S`,
//! `BUS_HOP_ALTERNATIONS`).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rivals_benches::{Percentiles, cpu_time, env_or, helper};
use rivals_bus::{Bus, RunContext, RunGuard, Waiter, Wake, waitset};
use rivals_contract::{Agent, CameraFrame, CameraFrameMeta, CameraKind, monotonic_ns, topics};
use rivals_tests::fixtures::{TEST_ACK, TEST_TICK, Tick};

fn spawn_pong(mode: &str, ctx: &RunContext, spin_us: u64) -> Child {
    Command::new(helper("bench-pong"))
        .args([mode, ctx.run_id(), "--spin-us", &spin_us.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start bench-pong (build it with `cargo build --release -p rivals-benches`)")
}

/// Ping-pong over our bus; returns one-way latencies of both legs (ns).
fn bus_pingpong(rounds: u64, spin_us: u64) -> Vec<u64> {
    let guard = RunGuard(RunContext::unique("benchbus"));
    let bus = Bus::join(&guard.0, "ping").unwrap();
    let ping = bus.publisher(&TEST_TICK).unwrap();
    let pong = bus.subscriber(&TEST_ACK).unwrap();
    let mut child = spawn_pong("bus", &guard.0, spin_us);
    while ping.subscriber_count() == 0 {
        bus.node().wait(Duration::from_millis(1)).unwrap();
    }
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[&pong]).unwrap().with_spin(Duration::from_micros(spin_us));
    let mut lat = Vec::with_capacity(2 * rounds as usize);
    for i in 0..rounds + 200 {
        ping.send(i, None, Tick { value: i, ..Tick::default() }).unwrap();
        loop {
            assert_ne!(waiter.wait(Duration::from_secs(5)).unwrap(), Wake::Timeout, "pong silent");
            if let Some(s) = pong.try_recv().unwrap() {
                let back = monotonic_ns() - s.user_header().publish_ns;
                if i >= 200 {
                    lat.push(s.payload().pad[0]);
                    lat.push(back);
                }
                break;
            }
        }
    }
    ping.send(0, None, Tick { value: u64::MAX, ..Tick::default() }).unwrap();
    child.wait().unwrap();
    lat
}

/// The same ping-pong with plain iceoryx2 calls (publish, notify, blocking listener).
fn raw_pingpong(rounds: u64) -> Vec<u64> {
    let guard = RunGuard(RunContext::unique("benchraw"));
    use rivals_benches::raw;
    let node = raw::node(&guard.0);
    let open = |name: &str| raw::pubsub(&node, name);
    let event = |name: &str| raw::event(&node, name);
    let ping_service = open("raw/ping");
    let publ = ping_service.publisher_builder().create().unwrap();
    let sub = open("raw/pong").subscriber_builder().create().unwrap();
    let notifier = event("raw/ping").notifier_builder().create().unwrap();
    let listener = event("raw/pong").listener_builder().create().unwrap();
    let mut child = spawn_pong("raw", &guard.0, 0);
    while ping_service.dynamic_config().number_of_subscribers() == 0 {
        node.wait(Duration::from_millis(1)).unwrap();
    }
    let send = |v: u64| {
        raw::send(&publ, Tick { value: v, ..Tick::default() });
        notifier.notify().unwrap();
    };
    let mut lat = Vec::with_capacity(2 * rounds as usize);
    for i in 0..rounds + 200 {
        send(i);
        loop {
            if let Some(s) = sub.receive().unwrap() {
                let back = monotonic_ns() - s.user_header().0.publish_ns;
                if i >= 200 {
                    lat.push(s.payload().0.pad[0]);
                    lat.push(back);
                }
                break;
            }
            // EINTR (e.g. SIGCHLD) is not an error for a benchmark loop: wait again.
            let _ = listener.timed_wait(|_| {}, Duration::from_secs(1));
            assert!(child.try_wait().unwrap().is_none(), "bench-pong (raw) ended early");
        }
    }
    send(u64::MAX);
    child.wait().unwrap();
    lat
}

/// The floor: plain iceoryx2 publish and a busy-polling subscriber on both ends (no events).
fn raw_poll_pingpong(rounds: u64) -> Vec<u64> {
    let guard = RunGuard(RunContext::unique("benchpoll"));
    use rivals_benches::raw;
    let node = raw::node(&guard.0);
    let open = |name: &str| raw::pubsub(&node, name);
    let ping_service = open("rawpoll/ping");
    let publ = ping_service.publisher_builder().create().unwrap();
    let sub = open("rawpoll/pong").subscriber_builder().create().unwrap();
    let mut child = spawn_pong("raw-poll", &guard.0, 0);
    while ping_service.dynamic_config().number_of_subscribers() == 0 {
        node.wait(Duration::from_millis(1)).unwrap();
    }
    let send = |v: u64| raw::send(&publ, Tick { value: v, ..Tick::default() });
    let mut lat = Vec::with_capacity(2 * rounds as usize);
    for i in 0..rounds + 200 {
        send(i);
        let started = Instant::now();
        loop {
            if let Some(s) = sub.receive().unwrap() {
                let back = monotonic_ns() - s.user_header().0.publish_ns;
                if i >= 200 {
                    lat.push(s.payload().0.pad[0]);
                    lat.push(back);
                }
                break;
            }
            assert!(started.elapsed() < Duration::from_secs(5), "bench-pong (raw-poll) silent");
            std::hint::spin_loop();
        }
    }
    send(u64::MAX);
    child.wait().unwrap();
    lat
}

fn idle_cpu(seconds: u64) -> f64 {
    let guard = RunGuard(RunContext::unique("benchidle"));
    let bus = Bus::join(&guard.0, "idlepub").unwrap();
    let ping = bus.publisher(&TEST_TICK).unwrap();
    let mut child = spawn_pong("idle", &guard.0, 20);
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "idle-ready");
    let pid = child.id();
    let before = cpu_time(pid).unwrap();
    let start = Instant::now();
    std::thread::sleep(Duration::from_secs(seconds)); // the measurement window, not synchronisation
    let used = cpu_time(pid).unwrap() - before;
    let wall = start.elapsed();
    ping.send(0, None, Tick { value: u64::MAX, ..Tick::default() }).unwrap();
    child.wait().unwrap();
    100.0 * used.as_secs_f64() / wall.as_secs_f64()
}

fn camera_copy_cost(frames: u64) {
    let guard = RunGuard(RunContext::unique("benchcam"));
    let bus = Bus::join(&guard.0, "cam").unwrap();
    let cam = bus.publisher(&topics::CAMERA_PASSER_FRONT).unwrap();
    let _sub = bus.subscriber(&topics::CAMERA_PASSER_FRONT).unwrap();
    let meta = CameraFrameMeta { agent: Agent::Passer, camera: CameraKind::Front, width: 640, height: 480, capture_ns: 0 };
    let mut written = 0usize;
    let mut publish_ns = Vec::new();
    let mut total_ns = Vec::new();
    for i in 0..frames {
        let t0 = monotonic_ns();
        let mut t_rendered = 0;
        cam.send_in_place(i, None, |frame: &mut CameraFrame| {
            let img = frame.set_meta(meta).expect("640x480 fits");
            img.fill((i & 0xff) as u8); // the "renderer": writes every image byte once, in place
            written = img.len();
            t_rendered = monotonic_ns();
            Ok::<(), rivals_bus::BusError>(())
        })
        .unwrap();
        let t1 = monotonic_ns();
        total_ns.push(t1 - t0);
        publish_ns.push(t1 - t_rendered);
        // Drain so the slot returns to the publisher.
        while _sub.try_recv().unwrap().is_some() {}
    }
    let mut copy_ns = Vec::new();
    let src = vec![1u8; rivals_contract::MAX_IMAGE_BYTES];
    let mut dst = vec![0u8; rivals_contract::MAX_IMAGE_BYTES];
    for _ in 0..frames {
        let t0 = monotonic_ns();
        dst.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&dst);
        copy_ns.push(monotonic_ns() - t0);
    }
    println!("camera frame 640x480 RGB, written in place into the loaned sample:");
    println!("  bytes written per frame      {written} (one image = {} bytes)", 640 * 480 * 3);
    println!("  write + send                 {}", Percentiles::of(&mut total_ns).us());
    println!("  send after the write         {}", Percentiles::of(&mut publish_ns).us());
    println!("  (one extra copy would cost   {})", Percentiles::of(&mut copy_ns).us());
}

fn main() {
    iceoryx2::prelude::set_log_level(LogLevel::Warn);
    // `cargo bench` passes --bench; ignore arguments.
    let rounds = env_or("BUS_HOP_ROUNDS", 20_000);
    let idle_s = env_or("BUS_HOP_IDLE_S", 10);
    println!("bus hop, two processes, 64-byte sample, {rounds} round trips each (one-way, both legs)");
    // Alternating rounds; the figures are medians over rounds, compared in one run.
    let round_count = env_or("BUS_HOP_ALTERNATIONS", 3);
    let (mut poll_r, mut raw_r, mut ours_r, mut block_r) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..round_count {
        poll_r.push(Percentiles::of(&mut raw_poll_pingpong(rounds)));
        raw_r.push(Percentiles::of(&mut raw_pingpong(rounds)));
        ours_r.push(Percentiles::of(&mut bus_pingpong(rounds, rivals_bus::DEFAULT_SPIN.as_micros() as u64)));
        block_r.push(Percentiles::of(&mut bus_pingpong(rounds, 0)));
    }
    println!("  (medians over {round_count} alternating rounds)");
    let poll_p = Percentiles::median_of(&poll_r);
    let raw_p = Percentiles::median_of(&raw_r);
    let ours_p = Percentiles::median_of(&ours_r);
    let block_p = Percentiles::median_of(&block_r);
    println!("  raw iceoryx2 busy-poll, no events (floor)  {}", poll_p.us());
    println!("  raw iceoryx2 (notify + blocking listener)  {}", raw_p.us());
    println!("  rivals bus (20 us spin, then block)        {}", ours_p.us());
    println!("  rivals bus (block at once)                 {}", block_p.us());
    println!("  ratio ours/raw busy-poll p50 {:.2}  p99 {:.2}   goal <= 1.2", ours_p.p50 / poll_p.p50, ours_p.p99 / poll_p.p99);
    println!(
        "  ratio ours/raw notify+block p50 {:.2}  p99 {:.2}   (block at once: p50 {:.2}  p99 {:.2})",
        ours_p.p50 / raw_p.p50,
        ours_p.p99 / raw_p.p99,
        block_p.p50 / raw_p.p50,
        block_p.p99 / raw_p.p99
    );
    let cpu = idle_cpu(idle_s);
    println!("idle subscriber CPU over {idle_s} s: {cpu:.3} %   goal < 1 %");
    camera_copy_cost(2000);
}
