//! Test fixture: a hostile (or broken) publisher. It joins a run and, on every frame of the
//! ground truth, publishes garbage on both agents' command and percept topics: NaN and infinite
//! numbers, out-of-range enums, counts and state indices, the other agent's samples, and frame
//! numbers from the far future or the past. Everything it sends is refusable: a receiver that
//! checks its input loses nothing of the real run. It ends with the run.

use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, BusError, RunContext, Wake, Waiter, waitset};
use rivals_contract::{Agent, Command, GroundTruth, Percept, Sample, TrialEvent, topics};

#[derive(Parser)]
struct Args {
    /// Print the ports and exit.
    #[arg(long)]
    ports: bool,
}

fn main() -> std::process::ExitCode {
    rivals_bus::init_logging();
    if Args::parse().ports {
        let mut ports = rivals_node::Ports::new();
        ports.input(&topics::GROUND_TRUTH);
        ports.input(&topics::TRIAL_EVENTS);
        for agent in [Agent::Passer, Agent::Interceptor] {
            ports.output(&topics::command(agent));
            ports.output(&topics::percept(agent));
        }
        println!("{}", ports.to_json());
        return std::process::ExitCode::SUCCESS;
    }
    match run() {
        Ok(sent) => {
            println!("hostile: {sent} garbage samples sent");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The garbage commands of frame `frame` for `agent`, `kind` picks which.
fn bad_command(agent: Agent, frame: u64, kind: u64) -> (u64, Command) {
    let valid = Command { agent: agent as u8, ..Command::default() };
    match kind % 7 {
        0 => (frame, Command { vx: f32::NAN, ..valid }),
        1 => (frame, Command { w: f32::INFINITY, vy: f32::NEG_INFINITY, ..valid }),
        2 => (frame, Command { agent: 7, ..valid }),
        3 => (frame, Command { n_modules: 200, ..valid }),
        4 => (frame, Command { is_macro: 9, ..valid }),
        // Frames no source has published (a barrier refuses them).
        5 => (u64::MAX - kind, valid),
        _ => (1 << 60, Command { agent: 1 - agent as u8, ..valid }),
    }
}

/// The garbage percepts of frame `frame` for `agent`.
fn bad_percept(agent: Agent, frame: u64, kind: u64) -> (u64, Percept) {
    let valid = Percept { agent: agent as u8, ..Percept::default() };
    let mut p = valid;
    match kind % 6 {
        0 => p.features.ball_front_x = f32::NAN,
        1 => p.features.opponent_omni_angle = f32::INFINITY,
        2 => p.agent = 200,
        3 => p.agent = 1 - agent as u8,
        4 => (p.state_macro, p.state_primitive) = (u32::MAX - 1, 9_999_999),
        // A frame already answered, with a plausible body.
        _ => return (frame.saturating_sub(1), valid),
    }
    (frame, p)
}

fn run() -> Result<u64, BusError> {
    let ctx = RunContext::from_env().map_err(|e| BusError::new("run", e.to_string()))?;
    let name = std::env::var("RIVALS_PROCESS_NAME").unwrap_or_else(|_| "hostile".into());
    let bus = Bus::join(&ctx, &name)?;
    let truth = bus.subscriber(&topics::GROUND_TRUTH)?;
    let events = bus.subscriber(&topics::TRIAL_EVENTS)?;
    let agents = [Agent::Passer, Agent::Interceptor];
    let commands = [bus.publisher(&topics::command(agents[0]))?, bus.publisher(&topics::command(agents[1]))?];
    let percepts = [bus.publisher(&topics::percept(agents[0]))?, bus.publisher(&topics::percept(agents[1]))?];
    let ws = waitset()?;
    let waiter = Waiter::new(&ws, &[&truth, &events])?;
    let mut sent = 0u64;
    let mut kind = 0u64;
    loop {
        if waiter.wait(Duration::from_secs(3600))? == Wake::Stop {
            return Ok(sent);
        }
        while let Some(e) = events.try_recv()? {
            let e: TrialEvent = *e.payload();
            if e.ends_run() {
                return Ok(sent);
            }
        }
        while let Some(t) = truth.try_recv()? {
            let _: &GroundTruth = t.payload();
            let frame = t.user_header().frame;
            // Two of each per frame: few enough that no queue overflows onto a real sample.
            for _ in 0..2 {
                for (i, agent) in agents.into_iter().enumerate() {
                    let (f, c) = bad_command(agent, frame, kind);
                    commands[i].send(f, None, c)?;
                    if frame > 0 {
                        let (f, p) = bad_percept(agent, frame, kind);
                        percepts[i].send(f, None, p)?;
                        sent += 1;
                    }
                    sent += 1;
                }
                kind += 1;
            }
        }
    }
}
