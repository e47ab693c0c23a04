//! The Rivals bus: typed publish/subscribe over iceoryx2 shared memory, and the runner that
//! runs a [`rivals_node::Node`] as a process on it.
//!
//! * [`RunContext`]: per-run isolation (unique iceoryx2 prefix and root path) and clean-up.
//! * [`Bus`]: a process's node; opens every service through its [`rivals_contract::Topic`], so
//!   all processes use identical QoS.
//! * [`Publisher`] / [`Subscriber`]: stamp and check the [`rivals_contract::Header`]; the
//!   publisher wakes subscribers through a paired event service. [`Wire`] is where the
//!   contract's plain types meet iceoryx2.
//! * [`Waiter`]: blocks on several subscribers (and an optional realtime interval) without
//!   spinning; SIGINT / SIGTERM end every wait with [`Wake::Stop`].
//! * [`Cadence`]: when a realtime waiter polls ahead of its next frame instead of sleeping.
//! * [`Wakeup`]: a wake source any thread can trigger (a node fed from a network link).
//! * [`runner`]: a node in its own process (ports, settings, pacing, statistics).

mod cadence;
mod doorbell;
mod error;
mod flow;
pub mod health;
mod ports;
mod run;
pub mod runner;
mod stop;
mod wait;
mod wakeup;

pub use cadence::{Cadence, REALTIME_GAP, REALTIME_HORIZON};
pub use error::BusError;
pub use ports::{Attachment, Bus, CONNECT_TIMEOUT, Publisher, Received, Subscriber, Waitable, Wire};
pub use rivals_node::{ClockMode, Settings};
pub use run::{DEFAULT_IPC_BASE, ENV_IPC_BASE, OWNER_FILE, RUN_DIR_FILE, RunContext, RunError, RunGuard, clean_stale_runs, live_runs, process_alive};
pub use runner::{RunnerArgs, run};
pub use stop::{catch_stop_signals, stop_requested};
pub use wait::{DEFAULT_SPIN, LOCKSTEP_SPIN, Waiter, Wake, waitset};
pub use wakeup::Wakeup;

/// Routes all output (ours and iceoryx2's) into `tracing`, filtered by `RUST_LOG`
/// (default `info`, with Zenoh's own chatter at `warn`). iceoryx2's own messages are
/// pre-filtered at Warn, so they stay quiet.
pub fn init_logging() {
    use tracing_subscriber::EnvFilter;
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn"));
    // Colour only on a terminal: a launched process's stderr is a pipe into its log file.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi).with_target(false).try_init();
}

/// Silences iceoryx2's warnings (errors still show): for tools that attach to a run which may
/// vanish under them and say so themselves in one line.
pub fn quiet_iceoryx() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// The exit code of a process's main work: success, or the error logged and a failure code.
pub fn exit_code<E: std::fmt::Display>(result: Result<(), E>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}
