//! `rivals-sim`: the world simulator. Publishes each agent's front and omni camera frames
//! (rendered straight into the loaned samples), the ground truth and trial events; steps the
//! world on both agents' commands. Lockstep: frame k+1 only after both commands of frame k.
//! Realtime: a fixed rate, the latest command wins, late commands count as deadline misses.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use rivals_bus::{Bus, BusError, ClockMode, DeadlineStats, Publisher, RunContext, Subscriber, Wake, Waiter, waitset};
use rivals_contract::{Agent, CameraFrame, CameraFrameMeta, CameraKind, Command, GroundTruth, Outcome, TrialEvent, TrialEventKind, topics};
use rivals_vision::{SceneConfig, render_front, render_omni, scene};
use rivals_world::{Robot, World};

#[derive(Parser, Debug)]
#[command(about = "Rivals world simulator")]
struct Args {
    /// Scene file (`[world]`, `[cameras.*]`); defaults if absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Trials to run (default: $RIVALS_TRIALS, else 10).
    #[arg(long)]
    trials: Option<u32>,
    /// Seed (default: $RIVALS_SEED, else 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Stop the run after this many frames (the trial in progress is cut; 0 = no limit).
    #[arg(long, default_value_t = 0)]
    frames: u64,
    /// How long a lockstep frame may wait for the agents' commands before the run fails, s.
    #[arg(long, default_value_t = 30.0)]
    stall_timeout_s: f64,
    /// Print the topics this process publishes and subscribes to, then exit.
    #[arg(long)]
    ports: bool,
}

/// Frames a recorder may be behind in lockstep (camera queues hold 4).
const RECORDER_LAG: u64 = 3;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> Result<T, String> {
    match std::env::var(name) {
        Ok(v) => v.parse().map_err(|_| format!("{name}={v:?} is not valid")),
        Err(_) => Ok(default),
    }
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        for a in Agent::ALL {
            for c in CameraKind::ALL {
                println!("pub {}", topics::camera(a, c).name);
            }
        }
        println!("pub {}\npub {}", topics::GROUND_TRUTH.name, topics::TRIAL_EVENTS.name);
        for a in Agent::ALL {
            println!("sub {}", topics::command(a).name);
        }
        return ExitCode::SUCCESS;
    }
    rivals_bus::exit_code(run(&args))
}

struct Ports {
    cameras: Vec<(Agent, CameraKind, Publisher<CameraFrame>)>,
    truth: Publisher<GroundTruth>,
    events: Publisher<TrialEvent>,
    commands: [Subscriber<Command>; 2],
}

fn robot(a: Agent) -> Robot {
    match a {
        Agent::Passer => Robot::Passer,
        Agent::Interceptor => Robot::Interceptor,
    }
}

fn publish_frame(ports: &Ports, world: &World, cfg: &SceneConfig, frame: u64) -> Result<(), BusError> {
    for (agent, kind, publisher) in &ports.cameras {
        let seen = scene(world, robot(*agent));
        let (w, h) = match kind {
            CameraKind::Front => (cfg.cameras.front.width, cfg.cameras.front.height),
            CameraKind::Omni => (cfg.cameras.omni.size, cfg.cameras.omni.size),
        };
        let meta = CameraFrameMeta { agent: *agent, camera: *kind, width: w, height: h, trial: world.trial(), trial_frame: world.frame() };
        publisher.send_in_place(frame, None, |slot| {
            let image = CameraFrame::init_in_place(slot, meta).image_mut();
            match kind {
                CameraKind::Front => render_front(&cfg.cameras.front, &seen, image),
                CameraKind::Omni => render_omni(&cfg.cameras.omni, &seen, image),
            }
        })?;
    }
    let p = world.poses();
    let pose = |i: usize| [p[i].p.x as f32, p[i].p.y as f32, p[i].theta as f32];
    let (b, v) = (world.ball(), world.ball_velocity());
    ports.truth.send(
        frame,
        None,
        GroundTruth {
            trial: world.trial(),
            trial_frame: world.frame(),
            ball: [b.x as f32, b.y as f32, v.x as f32, v.y as f32],
            robots: [pose(0), pose(1), pose(2), pose(3)],
        },
    )
}

fn event(kind: TrialEventKind, outcome: Outcome, trial: u32, frames: u32, total: u32, receiver: u8) -> TrialEvent {
    TrialEvent { kind: kind as u8, outcome: outcome as u8, receiver, reserved: 0, trial, frames, total_trials: total }
}

fn wire_outcome(o: rivals_world::Outcome) -> (Outcome, u8) {
    match o {
        rivals_world::Outcome::PasserSuccess { receiver } => (Outcome::PasserSuccess, receiver),
        rivals_world::Outcome::InterceptorSuccess => (Outcome::InterceptorSuccess, 255),
        rivals_world::Outcome::Draw => (Outcome::Draw, 255),
    }
}

fn velocity(c: &Command) -> [f64; 3] {
    [c.vx as f64, c.vy as f64, c.w as f64]
}

/// Frame-to-command latencies: camera frame published (the command's `origin_ns`) to command
/// published, both CLOCK_MONOTONIC stamps of the headers.
#[derive(Default)]
struct Latencies(Vec<u64>);

impl Latencies {
    fn record(&mut self, h: &rivals_contract::Header) {
        self.0.push(h.publish_ns.saturating_sub(h.origin_ns));
    }

    fn report(&mut self) -> String {
        if self.0.is_empty() {
            return String::new();
        }
        self.0.sort_unstable();
        let at = |q: f64| self.0[((self.0.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0;
        format!("; frame-to-command latency p50 {:.0} us p99 {:.0} us max {:.0} us over {} commands", at(0.5), at(0.99), at(1.0), self.0.len())
    }
}

fn run(args: &Args) -> Result<(), String> {
    let cfg = SceneConfig::load(args.scene.as_deref())?;
    let trials = match args.trials {
        Some(t) => t,
        None => env_or("RIVALS_TRIALS", 10)?,
    };
    let seed = match args.seed {
        Some(s) => s,
        None => env_or("RIVALS_SEED", 1)?,
    };
    let mode = ClockMode::from_env()?;
    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let bus = Bus::join(&ctx, "sim").map_err(|e| e.to_string())?;
    let mut cameras = Vec::new();
    for a in Agent::ALL {
        for c in CameraKind::ALL {
            cameras.push((a, c, bus.publisher(&topics::camera(a, c)).map_err(|e| e.to_string())?));
        }
    }
    let ports = Ports {
        cameras,
        truth: bus.publisher(&topics::GROUND_TRUTH).map_err(|e| e.to_string())?,
        events: bus.publisher(&topics::TRIAL_EVENTS).map_err(|e| e.to_string())?,
        commands: [
            bus.subscriber(&topics::COMMAND_PASSER).map_err(|e| e.to_string())?,
            bus.subscriber(&topics::COMMAND_INTERCEPTOR).map_err(|e| e.to_string())?,
        ],
    };
    for (_, _, p) in &ports.cameras {
        bus.wait_for_subscribers(p).map_err(|e| e.to_string())?;
    }
    bus.wait_for_subscribers(&ports.truth).map_err(|e| e.to_string())?;
    bus.wait_for_subscribers(&ports.events).map_err(|e| e.to_string())?;

    let mut world = World::new(cfg.world.clone(), seed)?;
    let ws = waitset().map_err(|e| e.to_string())?;
    let subs: [&dyn rivals_bus::Waitable; 2] = [&ports.commands[0], &ports.commands[1]];
    let waiter = match mode.period() {
        None => Waiter::new(&ws, &subs),
        Some(p) => Waiter::new(&ws, &subs).and_then(|w| w.with_interval(p)),
    }
    .map_err(|e| e.to_string())?;
    let stall = Duration::from_secs_f64(args.stall_timeout_s);
    // A recorder in a lockstep run: pace on its acknowledgements (at most RECORDER_LAG frames
    // unacknowledged, fewer than the camera queues hold), so the recording loses nothing.
    let flow = std::env::var(rivals_bus::ENV_FLOW_CONTROL).unwrap_or_default();
    let acks = if mode.is_lockstep() && flow == topics::LOG_ACK.name { Some(bus.subscriber(&topics::LOG_ACK).map_err(|e| e.to_string())?) } else { None };
    let ack_ws = waitset().map_err(|e| e.to_string())?;
    let ack_waiter = match &acks {
        Some(a) => Some(Waiter::new(&ack_ws, &[a as &dyn rivals_bus::Waitable]).map_err(|e| e.to_string())?),
        None => None,
    };
    let mut acked: Option<u64> = None;
    let mut frame: u64 = 0;
    let mut tally = [0u32; 4];
    let mut deadlines = DeadlineStats::default();
    let mut last_cmd = [[0.0; 3]; 2];
    let mut latencies = Latencies::default();
    let started = Instant::now();
    let mut stopped = false;
    'trials: for _ in 0..trials {
        if args.frames > 0 && frame >= args.frames {
            break;
        }
        world.start_trial();
        ports.events.send(frame, None, event(TrialEventKind::Start, Outcome::None, world.trial(), 0, trials, 255)).map_err(|e| e.to_string())?;
        loop {
            if let (Some(a), Some(w)) = (&acks, &ack_waiter) {
                let deadline = Instant::now() + stall;
                loop {
                    while let Some(s) = a.try_recv().map_err(|e| e.to_string())? {
                        acked = Some(acked.unwrap_or(0).max(s.payload().frame));
                    }
                    if frame < RECORDER_LAG || acked.is_some_and(|f| f + RECORDER_LAG >= frame) {
                        break;
                    }
                    match w.wait(deadline.saturating_duration_since(Instant::now())).map_err(|e| e.to_string())? {
                        Wake::Stop => {
                            stopped = true;
                            break 'trials;
                        }
                        Wake::Timeout => return Err(format!("lockstep stalled: the recorder acknowledged no frame after {acked:?} within {stall:?}")),
                        _ => {}
                    }
                }
            }
            publish_frame(&ports, &world, &cfg, frame).map_err(|e| e.to_string())?;
            let mut got: [Option<[f64; 3]>; 2] = [None, None];
            match mode {
                ClockMode::Lockstep => {
                    let deadline = Instant::now() + stall;
                    while got.iter().any(Option::is_none) {
                        for (i, sub) in ports.commands.iter().enumerate() {
                            while let Some(c) = sub.try_recv().map_err(|e| e.to_string())? {
                                if c.user_header().frame == frame {
                                    got[i] = Some(velocity(c.payload()));
                                    latencies.record(c.user_header());
                                }
                            }
                        }
                        if got.iter().all(Option::is_some) {
                            break;
                        }
                        match waiter.wait(deadline.saturating_duration_since(Instant::now())).map_err(|e| e.to_string())? {
                            Wake::Stop => {
                                stopped = true;
                                break 'trials;
                            }
                            Wake::Timeout => {
                                let missing: Vec<_> = Agent::ALL.iter().zip(&got).filter(|(_, g)| g.is_none()).map(|(a, _)| a.name()).collect();
                                return Err(format!("lockstep stalled: no command of frame {frame} from {missing:?} within {stall:?}"));
                            }
                            _ => {}
                        }
                    }
                }
                ClockMode::Realtime { .. } => {
                    // Sleep until the next tick; whatever arrived for this frame by then counts.
                    if waiter.wait(Duration::from_secs(3600)).map_err(|e| e.to_string())? == Wake::Stop {
                        stopped = true;
                        break 'trials;
                    }
                    for (i, sub) in ports.commands.iter().enumerate() {
                        while let Some(c) = sub.try_recv().map_err(|e| e.to_string())? {
                            if c.user_header().frame == frame {
                                got[i] = Some(velocity(c.payload()));
                                latencies.record(c.user_header());
                            }
                        }
                    }
                    deadlines.record(got.iter().all(Option::is_some));
                }
            }
            for i in 0..2 {
                if let Some(c) = got[i] {
                    last_cmd[i] = c;
                }
            }
            let result = world.step(last_cmd[0], last_cmd[1]);
            frame += 1;
            if args.frames > 0 && frame >= args.frames && result.outcome.is_none() {
                break 'trials;
            }
            if let Some(o) = result.outcome {
                let (outcome, receiver) = wire_outcome(o);
                tally[outcome as usize] += 1;
                ports.events
                    .send(frame, None, event(TrialEventKind::End, outcome, world.trial(), world.frame(), trials, receiver))
                    .map_err(|e| e.to_string())?;
                break;
            }
        }
    }
    ports.events.send(frame, None, event(TrialEventKind::RunEnd, Outcome::None, world.trial(), 0, trials, 255)).map_err(|e| e.to_string())?;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "sim: {} trials, {frame} frames in {secs:.2} s ({:.0} frames/s); passer {} interceptor {} draw {}{}{}{}",
        world.trial(),
        frame as f64 / secs.max(1e-9),
        tally[Outcome::PasserSuccess as usize],
        tally[Outcome::InterceptorSuccess as usize],
        tally[Outcome::Draw as usize],
        if mode.is_lockstep() { String::new() } else { format!("; deadline misses {} of {}", deadlines.misses, deadlines.frames) },
        latencies.report(),
        if stopped { " (stopped)" } else { "" }
    );
    Ok(())
}
