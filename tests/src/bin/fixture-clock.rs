//! Test fixture: a clock master. Lockstep: publishes tick k, then waits for one ack of k from
//! every expected subscriber before tick k+1. Realtime: publishes at the run's rate and counts
//! frames whose acks were late. Prints a digest of the acks at the end.

use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, ClockMode, RunContext, Settings, Waiter, Wake, waitset};
use rivals_node::stats::DeadlineStats;
use rivals_tests::fixtures::{TEST_ACK, TEST_TICK, Tick};

/// Tick value that ends the run.
const END_OF_RUN: u64 = u64::MAX;

#[derive(Parser)]
struct Args {
    /// Frames to publish (0 = until stopped).
    #[arg(long, default_value_t = 100)]
    frames: u64,
    /// Print the ports and exit.
    #[arg(long)]
    ports: bool,
}

fn main() -> std::process::ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        let mut ports = rivals_node::Ports::new();
        ports.output(&TEST_TICK);
        ports.input(&TEST_ACK);
        println!("{}", ports.to_json());
        return std::process::ExitCode::SUCCESS;
    }
    match run(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.stopped => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), rivals_bus::BusError> {
    let ctx = RunContext::from_env().map_err(|e| rivals_bus::BusError::new("run", e.to_string()))?;
    let settings = Settings::from_env().map_err(|e| rivals_bus::BusError::new("settings", e.to_string()))?;
    let mode = settings.mode;
    let mut bus = Bus::join(&ctx, "clock")?;
    bus.expect_subscribers(&settings);
    let ticks = bus.publisher(&TEST_TICK)?;
    let acks = bus.subscriber(&TEST_ACK)?;
    let followers = bus.expected_subscribers(TEST_TICK.name) as u64;
    bus.wait_for_subscribers(&ticks)?;
    println!("ready: {followers} followers, {mode:?}");
    let ws = waitset()?;
    let mut digest: u64 = 0xcbf29ce484222325;
    let mut frame = 0u64;
    match mode {
        ClockMode::Lockstep => {
            let waiter = Waiter::new(&ws, &[&acks])?;
            while args.frames == 0 || frame < args.frames {
                ticks.send(frame, None, Tick { value: frame, pad: [0; 7] })?;
                let mut got = 0;
                while got < followers {
                    match waiter.wait(Duration::from_secs(10))? {
                        Wake::Stop => return Err(rivals_bus::BusError::stopped("clock")),
                        Wake::Timeout => {
                            return Err(rivals_bus::BusError::new("clock", format!("lockstep stalled at frame {frame}")));
                        }
                        _ => {}
                    }
                    while let Some(a) = acks.try_recv()? {
                        if a.payload().value == frame {
                            got += 1;
                            digest = (digest ^ a.payload().pad[0]).wrapping_mul(0x100000001b3);
                        }
                    }
                }
                frame += 1;
            }
        }
        ClockMode::Realtime { .. } => {
            let waiter = Waiter::new(&ws, &[&acks])?.with_ticks(None, mode.period().expect("realtime has a period"))?;
            let mut stats = DeadlineStats::default();
            let mut acked_last = followers;
            while args.frames == 0 || frame < args.frames {
                if waiter.wait(Duration::from_secs(10))? == Wake::Stop {
                    break;
                }
                while let Some(a) = acks.try_recv()? {
                    if frame > 0 && a.payload().value == frame - 1 {
                        acked_last += 1;
                    }
                }
                if frame > 0 {
                    stats.record(acked_last >= followers);
                }
                acked_last = 0;
                ticks.send(frame, None, Tick { value: frame, pad: [0; 7] })?;
                frame += 1;
            }
            println!("deadline misses: {} of {}", stats.misses, stats.frames);
        }
    }
    // Tell the followers the run is over.
    ticks.send(frame, None, Tick { value: END_OF_RUN, pad: [0; 7] })?;
    println!("done: {frame} frames, digest {digest:016x}");
    Ok(())
}
