//! The bridge between hosts, on loopback: one-way latency from a publisher in run A to a
//! subscriber in run B through two `rivals-bridge` processes and Zenoh over TCP, next to the
//! same path with the network left out (a relay process republishing from one run into the
//! other over iceoryx2 alone); the sustained rate of 128x128 camera frames through the
//! bridge; and (optional) the split main job at 30 Hz for `BRIDGE_REALTIME_FRAMES` frames.
//!
//! Payloads: a command (the learners' sample, 52 bytes + the 40-byte header), a 64x48 and a
//! 128x128 camera frame. Rounds alternate the two paths; percentiles are medians over rounds.
//!
//! `cargo bench -p rivals-benches --bench bridge` (env `BRIDGE_ROUNDS` (5), `BRIDGE_SAMPLES`
//! per payload and round (300), `BRIDGE_RATE_S` (3), `BRIDGE_REALTIME_FRAMES` (0: skipped;
//! 3000 is the figure, 100 s)).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bytemuck::Zeroable;
use rivals_benches::{Percentiles, env_or, helper};
use rivals_bus::{Bus, Publisher, RunContext, RunGuard, Settings, Subscriber, Waiter, Wake, waitset};
use rivals_contract::{Agent, CameraFrame, CameraFrameMeta, CameraKind, Command as Cmd, monotonic_ns, topics};
use rivals_tests::free_port;

const SERVICES: &str = "command/passer,camera/passer/front";

/// A child process that is killed when dropped.
struct Proc(Child);
impl Drop for Proc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

fn bridge(run: &RunContext, side: &str, remote: &str, link: &str, role: &[&str]) -> Proc {
    let exe = helper("rivals-bridge");
    let child = Command::new(&exe)
        .args(["--side", side, "--remote", remote, "--link", link])
        .args(role)
        .env(Settings::RUN_ID, run.run_id())
        .env(Settings::MODE, "realtime")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("start {} ({e}): build it with `cargo build --release`", exe.display()));
    Proc(child)
}

/// One path from run `a` to run `b`: our publishers in `a`, our subscribers in `b`.
/// Fields drop in order: ports, the processes, then the runs' resources.
struct Path {
    name: &'static str,
    command: (Publisher<Cmd>, Subscriber<Cmd>),
    frame: (Publisher<CameraFrame>, Subscriber<CameraFrame>),
    _buses: (Bus, Bus),
    _procs: Vec<Proc>,
    _a: RunGuard,
    _b: RunGuard,
}

fn path(name: &'static str, through_bridge: bool) -> Path {
    let a = RunGuard(RunContext::unique("bra"));
    let b = RunGuard(RunContext::unique("brb"));
    let bus_a = Bus::join(&a.0, "bench-a").unwrap();
    let bus_b = Bus::join(&b.0, "bench-b").unwrap();
    let procs = if through_bridge {
        let port = free_port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let link = a.0.run_id().to_string();
        vec![bridge(&a.0, "a", "b", &link, &["--listen", &endpoint, "--out", SERVICES]), bridge(&b.0, "b", "a", &link, &["--connect", &endpoint, "--in", SERVICES])]
    } else {
        let child = Command::new(helper("bench-pong")).args(["relay", a.0.run_id(), "--to", b.0.run_id(), "--topics", SERVICES]).stdout(Stdio::null()).spawn().expect("start bench-pong");
        vec![Proc(child)]
    };
    let command = (bus_a.publisher(&topics::COMMAND_PASSER).unwrap(), bus_b.subscriber(&topics::COMMAND_PASSER).unwrap());
    let camera = topics::camera(Agent::Passer, CameraKind::Front);
    let frame = (bus_a.publisher(&camera).unwrap(), bus_b.subscriber(&camera).unwrap());
    Path { name, command, frame, _buses: (bus_a, bus_b), _procs: procs, _a: a, _b: b }
}

/// What a ping carries.
#[derive(Clone, Copy)]
enum Payload {
    Command,
    Frame(u16, u16),
}

impl Payload {
    fn label(self) -> String {
        match self {
            Payload::Command => format!("command ({} B)", size_of::<Cmd>()),
            Payload::Frame(w, h) => format!("camera frame {w}x{h} ({} kB)", (w as usize * h as usize * 3 + 24) / 1000),
        }
    }
}

fn send(p: &Path, payload: Payload, frame: u64) {
    match payload {
        Payload::Command => {
            let mut c = Cmd::zeroed();
            c.agent = Agent::Passer as u8;
            p.command.0.send(frame, None, c).unwrap();
        }
        Payload::Frame(w, h) => {
            p.frame
                .0
                .send_in_place(frame, None, |f: &mut CameraFrame| {
                    let meta = CameraFrameMeta { agent: Agent::Passer, camera: CameraKind::Front, width: w, height: h, capture_ns: monotonic_ns() };
                    for (i, b) in f.set_meta(meta).expect("the bench's sizes fit").iter_mut().enumerate() {
                        *b = (i as u64 ^ frame) as u8;
                    }
                    Ok::<(), rivals_bus::BusError>(())
                })
                .unwrap();
        }
    }
}

/// Takes every queued sample of the payload's service; returns the one-way latency of the
/// sample of `frame` if it came.
fn take(p: &Path, payload: Payload, frame: u64) -> Option<u64> {
    let mut hit = None;
    let mut note = |h: &rivals_contract::Header| {
        if h.frame == frame {
            hit = Some(monotonic_ns().saturating_sub(h.origin_ns));
        }
    };
    match payload {
        Payload::Command => {
            while let Some(s) = p.command.1.try_recv().unwrap() {
                note(s.user_header());
            }
        }
        Payload::Frame(..) => {
            while let Some(s) = p.frame.1.try_recv().unwrap() {
                note(s.user_header());
            }
        }
    }
    hit
}

fn waitable(p: &Path, payload: Payload) -> &dyn rivals_bus::Waitable {
    match payload {
        Payload::Command => &p.command.1,
        Payload::Frame(..) => &p.frame.1,
    }
}

/// Sends one sample at a time and waits for it on the far side: one-way latencies (ns).
fn pings(p: &Path, payload: Payload, n: u64, first_frame: u64) -> Vec<u64> {
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[waitable(p, payload)]).unwrap();
    let mut lat = Vec::with_capacity(n as usize);
    for frame in first_frame..first_frame + n {
        send(p, payload, frame);
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(l) = take(p, payload, frame) {
                lat.push(l);
                break;
            }
            assert!(Instant::now() < deadline, "{}: frame {frame} of {} did not arrive", p.name, payload.label());
            assert_ne!(waiter.wait(Duration::from_millis(100)).unwrap(), Wake::Stop);
        }
    }
    lat
}

/// Sends until samples arrive on the far side (the bridges have connected).
fn warm_up(p: &Path, payload: Payload) {
    let start = Instant::now();
    let mut frame = 1_000_000;
    loop {
        send(p, payload, frame);
        std::thread::sleep(Duration::from_millis(20));
        if take(p, payload, frame).is_some() {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{}: nothing arrives", p.name);
        frame += 1;
    }
    pings(p, payload, 50, 2_000_000);
}

/// 128x128 frames back to back with at most `window` in flight, for `secs`: frames/s.
fn rate(p: &Path, secs: f64, window: u64) -> f64 {
    let payload = Payload::Frame(128, 128);
    let ws = waitset().unwrap();
    let waiter = Waiter::new(&ws, &[waitable(p, payload)]).unwrap();
    let (mut sent, mut got) = (0u64, 0u64);
    let start = Instant::now();
    let base = 10_000_000;
    while start.elapsed().as_secs_f64() < secs {
        while sent < got + window {
            send(p, payload, base + sent);
            sent += 1;
        }
        assert_ne!(waiter.wait(Duration::from_secs(10)).unwrap(), Wake::Timeout, "{}: the frame stream stalled", p.name);
        while p.frame.1.try_recv().unwrap().is_some() {
            got += 1;
        }
    }
    got as f64 / start.elapsed().as_secs_f64()
}

fn main() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let rounds = env_or("BRIDGE_ROUNDS", 5);
    let samples = env_or("BRIDGE_SAMPLES", 300);
    let rate_s = env_or("BRIDGE_RATE_S", 3) as f64;
    let payloads = [Payload::Command, Payload::Frame(64, 48), Payload::Frame(128, 128)];
    let paths = [path("iceoryx2 relay", false), path("zenoh bridge", true)];
    for p in &paths {
        for payload in payloads {
            warm_up(p, payload);
        }
    }
    println!("bridge hop, one way, run A -> run B on loopback ({rounds} alternating rounds x {samples} samples; medians of round percentiles)");
    let mut frame = 0;
    let mut results: Vec<Vec<Vec<Percentiles>>> = vec![vec![Vec::new(); payloads.len()]; paths.len()];
    for _ in 0..rounds {
        for (pi, p) in paths.iter().enumerate() {
            for (k, payload) in payloads.iter().enumerate() {
                let mut lat = pings(p, *payload, samples, frame);
                frame += samples;
                results[pi][k].push(Percentiles::of(&mut lat));
            }
        }
    }
    for (k, payload) in payloads.iter().enumerate() {
        let relay = Percentiles::median_of(&results[0][k]);
        let bridge = Percentiles::median_of(&results[1][k]);
        println!("  {:<28} {:<15} {}", payload.label(), paths[0].name, relay.us());
        println!("  {:<28} {:<15} {}   (x{:.1} p50, x{:.1} p99)", "", paths[1].name, bridge.us(), bridge.p50 / relay.p50, bridge.p99 / relay.p99);
    }
    let mut rates = vec![Vec::new(); paths.len()];
    for _ in 0..3 {
        for (pi, p) in paths.iter().enumerate() {
            rates[pi].push(rate(p, rate_s / 3.0, 2));
        }
    }
    for (pi, p) in paths.iter().enumerate() {
        rates[pi].sort_by(f64::total_cmp);
        let r = rates[pi][1];
        println!("sustained 128x128 camera frames through the {:<15} {r:>8.0} frames/s ({:.0} MB/s; 2 in flight; median of 3)", p.name, r * 49_176.0 / 1e6);
    }
    drop(paths);
    let frames = env_or("BRIDGE_REALTIME_FRAMES", 0);
    if frames > 0 {
        realtime_split(frames);
    }
}

/// The split main job (launch/split.toml) at 30 Hz for `frames` frames: the sim's deadline
/// misses and frame-to-command latency, as the launchers report them.
fn realtime_split(frames: u64) {
    let scratch = std::env::temp_dir().join(format!("rivals-bench-split-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let file = format!("{}/../launch/split.toml", env!("CARGO_MANIFEST_DIR"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let link = format!("bench{}", std::process::id());
    let start = |host: &str| {
        Command::new(helper("rivals"))
            .args(["launch", &file, "--host", host, "--quiet", "--run-id", &format!("{link}-{host}")])
            .args(["--set", "run.mode=\"realtime\"", "--set", &format!("process.sim.args=[\"--frames\", \"{frames}\"]")])
            .args(["--set", &format!("args.listen={endpoint:?}"), "--set", &format!("args.robot={endpoint:?}"), "--set", &format!("args.link={link:?}")])
            .current_dir(&scratch)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (robot, ws) = (start("robot"), start("workstation"));
    let (r, w) = (robot.wait_with_output().unwrap(), ws.wait_with_output().unwrap());
    assert!(r.status.success() && w.status.success(), "split realtime run failed");
    let log = std::fs::read_to_string(scratch.join("runs").join(format!("{link}-robot")).join("logs/sim.log")).unwrap();
    let line = log.lines().find(|l| l.contains("deadline misses")).unwrap_or("no sim summary").to_string();
    println!("split main job at 30 Hz over the bridge: {line}");
    let _ = std::fs::remove_dir_all(&scratch);
}
