//! Test fixture: acknowledges every tick (value = tick frame, pad[0] = a value derived from the
//! frame and the seed). Options make it fail, crash or hang, for the launcher's tests.

use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, RunContext, Waiter, Wake, waitset};
use rivals_tests::fixtures::{TEST_ACK, TEST_TICK, Tick};

#[derive(Parser)]
struct Args {
    /// Exit at once with this code (before joining the bus).
    #[arg(long)]
    fail_immediately: Option<u8>,
    /// Abort (SIGABRT) when this frame arrives.
    #[arg(long)]
    crash_at: Option<u64>,
    /// Freeze (SIGSTOP itself) when this frame arrives, as a hung process would.
    #[arg(long)]
    freeze_at: Option<u64>,
    /// After the first tick, compute forever without looking at signals (needs SIGKILL).
    #[arg(long)]
    hang: bool,
    /// Print the ports and exit.
    #[arg(long)]
    ports: bool,
}

fn main() -> std::process::ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        let mut ports = rivals_node::Ports::new();
        ports.output(&TEST_ACK);
        ports.input(&TEST_TICK);
        println!("{}", ports.to_json());
        return std::process::ExitCode::SUCCESS;
    }
    if let Some(code) = args.fail_immediately {
        eprintln!("failing on purpose with code {code}");
        return std::process::ExitCode::from(code);
    }
    match run(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), rivals_bus::BusError> {
    let ctx = RunContext::from_env().map_err(|e| rivals_bus::BusError::new("run", e.to_string()))?;
    let seed: u64 = std::env::var("RIVALS_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    let name = std::env::var("RIVALS_PROCESS_NAME").unwrap_or_else(|_| "follower".into());
    let bus = Bus::join(&ctx, &name)?;
    rivals_bus::catch_stop_signals();
    // Beat like every runner-based process, so the launcher's health check watches it.
    if let Some(dir) = std::env::var_os("RIVALS_RUN_DIR") {
        let heartbeat = rivals_bus::health::Heartbeat::create(&rivals_bus::health::path(std::path::Path::new(&dir), &name)).map_err(|e| rivals_bus::BusError::new("health", e.to_string()))?;
        rivals_bus::health::install(heartbeat);
    }
    let ticks = bus.subscriber(&TEST_TICK)?;
    let acks = bus.publisher(&TEST_ACK)?;
    let ws = waitset()?;
    let waiter = Waiter::new(&ws, &[&ticks])?;
    println!("ready");
    let mut handled = 0u64;
    loop {
        match waiter.wait(Duration::from_secs(3600))? {
            Wake::Stop => break,
            Wake::Timeout | Wake::Tick => continue,
            Wake::Data => {}
        }
        while let Some(t) = ticks.try_recv()? {
            let frame = t.payload().value;
            if frame == u64::MAX {
                println!("end of run after {handled} ticks, {} lost", ticks.gaps());
                return Ok(());
            }
            if args.crash_at == Some(frame) {
                eprintln!("crashing on purpose at frame {frame}");
                std::process::abort();
            }
            if args.freeze_at == Some(frame) {
                eprintln!("freezing on purpose at frame {frame}");
                // SAFETY: raise(3) on this process.
                unsafe { libc::raise(libc::SIGSTOP) };
            }
            if args.hang {
                println!("hanging");
                let mut x = 0u64;
                loop {
                    x = std::hint::black_box(x.wrapping_add(1));
                }
            }
            let derived = frame.wrapping_mul(0x9e3779b97f4a7c15) ^ seed;
            acks.send(t.user_header().frame, Some(t.user_header().origin_ns), Tick { value: frame, pad: [derived, 0, 0, 0, 0, 0, 0] })?;
            handled += 1;
        }
    }
    println!("stopped after {handled} ticks, {} lost", ticks.gaps());
    Ok(())
}
