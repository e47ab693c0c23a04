//! `rivals-dynamixel-emulator`: a Dynamixel servo bus on a pseudo-terminal
//! ([`rivals_drive::emulator`]), for development and tests without a motor board. It links
//! `--link PATH` to its terminal (give that path to `rivals-motors --port`), serves until
//! SIGINT / SIGTERM, logs every change to `--log` (CSV) and removes the link on exit. In a
//! launch file give it `stop_last = true`, so the drivers stop (and zero the wheels) first.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use rivals_drive::emulator::{Emulator, EmulatorOptions};

#[derive(Parser, Debug)]
#[command(about = "An emulated Dynamixel servo bus on a pseudo-terminal")]
struct Args {
    /// Make this path a link to the emulator's terminal.
    #[arg(long)]
    link: PathBuf,
    /// Servo ids on the bus.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    ids: Vec<u8>,
    /// Servos that never answer.
    #[arg(long, value_delimiter = ',')]
    mute: Vec<u8>,
    /// Answer with a wrong CRC.
    #[arg(long)]
    corrupt_crc: bool,
    /// CSV log of every change (t_ns,id,event,value).
    #[arg(long)]
    log: Option<PathBuf>,
}

fn run(args: Args) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone()).context("cannot install signal handlers")?;
    }
    let mut emulator = Emulator::open(EmulatorOptions { ids: args.ids.clone(), mute: args.mute, corrupt_crc: args.corrupt_crc, log: args.log })?;
    if args.link.symlink_metadata().is_ok() {
        std::fs::remove_file(&args.link).with_context(|| format!("cannot replace {}", args.link.display()))?;
    }
    if let Some(dir) = args.link.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::os::unix::fs::symlink(emulator.port_path(), &args.link).with_context(|| format!("cannot link {}", args.link.display()))?;
    eprintln!("dynamixel emulator: servos {:?} on {} (linked from {})", args.ids, emulator.port_path().display(), args.link.display());
    let served = (|| {
        while !stop.load(Ordering::Relaxed) {
            emulator.serve_once(Duration::from_millis(5))?;
        }
        anyhow::Ok(())
    })();
    let _ = std::fs::remove_file(&args.link);
    served?;
    let stops = emulator.events().iter().filter(|e| matches!(e.kind, rivals_drive::emulator::EventKind::WatchdogStop(_))).count();
    println!("dynamixel emulator: {} events, {stops} bus-watchdog stops", emulator.events().len());
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rivals-dynamixel-emulator: {e:#}");
            ExitCode::FAILURE
        }
    }
}
