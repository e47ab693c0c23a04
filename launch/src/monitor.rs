//! The launcher's view of a run in progress: it subscribes to the trial events (like any other
//! process, without disturbing the run), shows a progress bar with the success rates so far, and
//! keeps every trial's outcome for the summary and the learning curve.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rivals_bus::{Bus, RunContext};
use rivals_contract::{Outcome, TrialEventKind, topics};

use crate::results::{TrialRow, write_csv};

/// Trials over which the "so far" rates are computed (the paper's success rate window).
pub const WINDOW: usize = 50;

/// One finished trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialResult {
    /// Trial number (1-based).
    pub trial: u32,
    /// Outcome.
    pub outcome: Outcome,
    /// Frames the trial lasted.
    pub frames: u32,
    /// The receiver that got the ball on a passer success (0 left, 1 right).
    pub receiver: Option<u8>,
}

/// `left`, `right` or empty, as `trials.csv` writes a receiver.
pub fn receiver_name(receiver: Option<u8>) -> &'static str {
    match receiver {
        Some(0) => "left",
        Some(1) => "right",
        _ => "",
    }
}

/// Everything the monitor saw.
#[derive(Debug, Clone, Default)]
pub struct TrialLog {
    /// Finished trials in order.
    pub trials: Vec<TrialResult>,
    /// Trial events lost (sequence gaps); 0 unless the monitor fell behind.
    pub lost_events: u64,
    /// True once the simulator announced the end of the run.
    pub run_ended: bool,
}

impl TrialLog {
    /// The trials as `trials.csv` rows.
    pub fn rows(&self) -> impl DoubleEndedIterator<Item = TrialRow> + '_ {
        self.trials.iter().map(|t| TrialRow { trial: t.trial, outcome: t.outcome.name().to_string(), frames: t.frames, receiver: receiver_name(t.receiver).to_string() })
    }

    /// Rates `(passer, interceptor, draw)` over the last `WINDOW` trials up to index `end`.
    pub fn window_rates(&self, end: usize) -> (f64, f64, f64) {
        let start = end.saturating_sub(WINDOW);
        let slice = &self.trials[start..end];
        let n = slice.len().max(1) as f64;
        let count = |o: Outcome| slice.iter().filter(|t| t.outcome == o).count() as f64 / n;
        (count(Outcome::PasserSuccess), count(Outcome::InterceptorSuccess), count(Outcome::Draw))
    }
}

/// The monitor could not watch the run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum MonitorError {
    /// Joining the run's bus or receiving its trial events failed.
    #[error("trial monitor: {0}")]
    Bus(#[from] rivals_bus::BusError),
    /// The trial journal (`trials.csv`) could not be written.
    #[error("trial monitor: {0}")]
    Journal(String),
    /// A trial event carries a value this version does not know.
    #[error("trial monitor: malformed trial event: {0}")]
    Malformed(String),
    /// The monitor thread could not start or panicked.
    #[error("trial monitor: {0}")]
    Thread(String),
}

/// What the launcher tells the monitor thread.
enum Control {
    /// Stop watching.
    Stop,
    /// The run restarts after trial `.0`: forget later trials, then reply.
    Rewind(u32, Sender<()>),
}

/// A running monitor.
pub struct Monitor {
    control: Sender<Control>,
    handle: JoinHandle<Result<TrialLog, MonitorError>>,
}

fn rates_message(log: &TrialLog) -> String {
    let (p, i, d) = log.window_rates(log.trials.len());
    format!("last {WINDOW}: passer {:.0}% interceptor {:.0}% draw {:.0}%", 100.0 * p, 100.0 * i, 100.0 * d)
}

impl Monitor {
    /// Subscribes to the run's trial events and returns once the subscription exists (so no
    /// event of the run is missed). `show` draws the bar on a terminal, or prints a line every
    /// tenth of the run otherwise.
    ///
    /// `journal` is kept equal to the trials seen so far (`trials.csv` of the run directory,
    /// so a launcher that dies leaves them for `rivals launch --resume`); `log` holds the trials
    /// of a resumed run before its restart.
    pub fn start(ctx: &RunContext, total_trials: u32, show: bool, journal: Option<PathBuf>, log: TrialLog) -> Result<Monitor, MonitorError> {
        let (control, control_rx) = crossbeam_channel::unbounded::<Control>();
        let (ready_tx, ready_rx) = bounded::<Result<(), MonitorError>>(1);
        let ctx = ctx.clone();
        let handle = std::thread::Builder::new()
            .name("monitor".into())
            .spawn(move || watch(&ctx, total_trials, show, journal, log, &ready_tx, &control_rx))
            .map_err(|e| MonitorError::Thread(format!("cannot start the monitor thread: {e}")))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Monitor { control, handle }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(match handle.join() {
                Ok(Err(e)) => e,
                _ => MonitorError::Thread("the monitor thread ended before it was ready".into()),
            }),
        }
    }

    /// The run restarts after trial `trial` (the processes were stopped and start again from
    /// that boundary): the monitor takes every event that arrived, then forgets the trials after
    /// `trial`. Returns once that is done, so no event of the old run is counted after it.
    pub fn rewind(&self, trial: u32) -> Result<(), MonitorError> {
        let (done, wait) = bounded(1);
        self.control.send(Control::Rewind(trial, done)).map_err(|_| MonitorError::Thread("the monitor thread is gone".into()))?;
        wait.recv().map_err(|_| MonitorError::Thread("the monitor thread ended during a rewind".into()))
    }

    /// Stops watching and returns what was seen.
    pub fn finish(self) -> Result<TrialLog, MonitorError> {
        let _ = self.control.send(Control::Stop);
        self.handle.join().map_err(|_| MonitorError::Thread("the monitor thread panicked".into()))?
    }
}

/// Rewrites the journal from `log` (a start or a rewind).
fn rewrite_journal(journal: &Option<PathBuf>, log: &TrialLog) -> Result<(), MonitorError> {
    match journal {
        Some(path) => write_csv(path, log.rows()).map_err(|e| MonitorError::Journal(e.to_string())),
        None => Ok(()),
    }
}

/// Appends the last trial of `log` to the journal.
fn append_journal(journal: &Option<PathBuf>, log: &TrialLog) -> Result<(), MonitorError> {
    let (Some(path), Some(row)) = (journal, log.rows().next_back()) else { return Ok(()) };
    let err = |e: &dyn std::fmt::Display| MonitorError::Journal(format!("{}: {e}", path.display()));
    let file = std::fs::OpenOptions::new().append(true).create(true).open(path).map_err(|e| err(&e))?;
    let mut w = csv::WriterBuilder::new().has_headers(log.trials.len() == 1).from_writer(file);
    w.serialize(row).map_err(|e| err(&e))?;
    w.flush().map_err(|e| err(&e))
}

fn watch(
    ctx: &RunContext,
    total_trials: u32,
    show: bool,
    journal: Option<PathBuf>,
    mut log: TrialLog,
    ready: &Sender<Result<(), MonitorError>>,
    control: &Receiver<Control>,
) -> Result<TrialLog, MonitorError> {
    rewrite_journal(&journal, &log)?;
    let setup = || -> Result<_, MonitorError> {
        let bus = Bus::join(ctx, "rivals-monitor")?;
        let events = bus.subscriber(&topics::TRIAL_EVENTS)?;
        Ok((bus, events))
    };
    let (_bus, events) = match setup() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e.clone()));
            return Err(e);
        }
    };
    let terminal = show && std::io::stderr().is_terminal();
    let bar = ProgressBar::with_draw_target(Some(total_trials as u64), if terminal { ProgressDrawTarget::stderr_with_hz(5) } else { ProgressDrawTarget::hidden() });
    bar.set_style(ProgressStyle::with_template("[rivals] {bar:30.cyan/blue} {pos}/{len} trials  {msg}  ({elapsed} < {eta})").unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "));
    let mut total = total_trials;
    bar.set_position(log.trials.len() as u64);
    if terminal {
        crate::console::attach_bar(&bar);
    }
    loop {
        let request = match control.try_recv() {
            Ok(c) => Some(c),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Control::Stop),
        };
        let stopping = matches!(request, Some(Control::Stop));
        if !stopping {
            // Wake on the publisher's notification: receiving right away also connects this
            // subscriber to the publisher while it is alive (iceoryx2 connects lazily, and a
            // short run's publisher may be gone before a slow poll would first look).
            events.wait_timeout(Duration::from_millis(50))?;
        }
        while let Some(sample) = events.try_recv()? {
            let e = *sample.payload();
            if e.total_trials > 0 && bar.length() != Some(e.total_trials as u64) {
                bar.set_length(e.total_trials as u64);
                total = e.total_trials;
            }
            let kind = e.kind().map_err(|w| MonitorError::Malformed(format!("trial {}: {w}", e.trial)))?;
            if kind == TrialEventKind::End {
                let outcome = e.outcome().map_err(|w| MonitorError::Malformed(format!("trial {}: {w}", e.trial)))?;
                log.trials.push(TrialResult { trial: e.trial, outcome, frames: e.frames, receiver: (e.receiver < 2).then_some(e.receiver) });
                append_journal(&journal, &log)?;
                bar.set_position(log.trials.len() as u64);
                bar.set_message(rates_message(&log));
                if show && !terminal && (log.trials.len() as u32).is_multiple_of((total / 10).max(1)) {
                    crate::console::eline(&format!("[rivals] {}/{} trials, {}", log.trials.len(), total, rates_message(&log)));
                }
            } else if kind == TrialEventKind::RunEnd {
                log.run_ended = true;
            }
        }
        if let Some(Control::Rewind(trial, done)) = request {
            log.trials.retain(|t| t.trial <= trial);
            log.run_ended = false;
            rewrite_journal(&journal, &log)?;
            bar.set_position(log.trials.len() as u64);
            let _ = done.send(());
        }
        if stopping {
            break;
        }
    }
    crate::console::detach_bar();
    bar.finish_and_clear();
    log.lost_events = events.gaps();
    Ok(log)
}
