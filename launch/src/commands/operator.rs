//! The operator of a real field: `rivals trial start|passer|interceptor|draw|pause|resume` asks
//! the run's referee (`referee/requests`) and waits for its state to confirm, refusing at once
//! what does not fit the state it reports; `rivals estop [--rearm]` latches every motor driver
//! at zero (or releases them) and waits until each reports it.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use rivals_bus::{Bus, Subscriber};
use rivals_contract::{DriveState, EStop, EStopAction, RefereeState, TrialAction, TrialRequest, WheelSpeeds, topics};

/// `rivals trial` arguments.
#[derive(clap::Args, Debug)]
pub struct TrialArgs {
    /// start, passer, interceptor, draw (end the trial so), pause or resume (the referee's
    /// automatic decisions).
    #[arg(value_parser = parse_action)]
    action: TrialAction,
    /// Run id, or `latest`.
    #[arg(long)]
    run: String,
    /// How long to wait for the referee, s.
    #[arg(long, default_value_t = 3.0)]
    timeout_s: f64,
}

/// `rivals estop` arguments.
#[derive(clap::Args, Debug)]
pub struct EStopArgs {
    /// Run id, or `latest`.
    #[arg(long)]
    run: String,
    /// Release a latched e-stop (the wheels move again with the next command).
    #[arg(long)]
    rearm: bool,
    /// How long to wait for the motor drivers to confirm, s.
    #[arg(long, default_value_t = 3.0)]
    timeout_s: f64,
}

/// How long one attempt waits for a confirmation before the request goes out again.
const RETRY: Duration = Duration::from_millis(300);

fn parse_action(s: &str) -> Result<TrialAction, String> {
    TrialAction::from_name(s).ok_or_else(|| format!("{s:?}: use start, passer, interceptor, draw, pause or resume"))
}

fn join(run: &str, what: &str) -> anyhow::Result<Bus> {
    rivals_bus::quiet_iceoryx();
    let ctx = super::inspect::resolve(run)?;
    Ok(Bus::join(&ctx, &format!("{what}-{}", std::process::id()))?)
}

/// The next sample of `sub` within `until` (its newest, if several are queued).
fn next<T: rivals_contract::Sample>(sub: &Subscriber<T>, until: Instant) -> anyhow::Result<Option<T>> {
    loop {
        let mut newest = None;
        while let Some(s) = sub.try_recv()? {
            newest = Some(*s.payload());
        }
        if newest.is_some() {
            return Ok(newest);
        }
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        // A wake without a sample (a notification of a send before this subscriber was
        // connected) is no answer yet: wait on until `until`.
        sub.wait_timeout(left)?;
    }
}

/// Why `action` does not fit `state`, if it does not (the referee refuses it too).
pub fn refusal(action: TrialAction, state: &RefereeState) -> Option<String> {
    let running = state.running == 1;
    match action {
        TrialAction::Start if running => Some(format!("trial {} is running; end it first (passer, interceptor or draw)", state.trial)),
        TrialAction::Passer | TrialAction::Interceptor | TrialAction::Draw if !running => Some(format!("no trial is running ({} ended so far); `rivals trial start` starts one", state.ended)),
        TrialAction::Pause if state.paused == 1 => Some("the referee is paused already".into()),
        TrialAction::Resume if state.paused == 0 => Some("the referee is not paused".into()),
        _ => None,
    }
}

fn trial(args: &TrialArgs) -> anyhow::Result<String> {
    let bus = join(&args.run, "trial")?;
    let states = bus.subscriber(&topics::REFEREE_STATE)?;
    let timeout = Duration::from_secs_f64(args.timeout_s.max(0.0));
    let before = next(&states, Instant::now() + timeout)?.ok_or_else(|| anyhow!("run {}: no referee state within {timeout:?} (does the run have a referee?)", args.run))?;
    if let Some(why) = refusal(args.action, &before) {
        bail!("refused: {why}");
    }
    let request = TrialRequest { action: args.action.into(), reserved: 0, reserved2: 0, sender_pid: std::process::id() };
    let until = Instant::now() + timeout;
    // iceoryx2 0.10 sometimes fails to connect a new publisher to a running subscriber
    // (iceoryx2#129): a request that is not confirmed goes out again on a fresh publisher.
    while Instant::now() < until {
        let requests = bus.publisher(&topics::TRIAL_REQUESTS)?;
        requests.send(0, None, request)?;
        let attempt = (Instant::now() + RETRY).min(until);
        while let Some(s) = next(&states, attempt)? {
            if s.applied > before.applied {
                return Ok(match args.action {
                    TrialAction::Start => format!("trial {} started", s.trial),
                    TrialAction::Pause => "the referee's automatic decisions are paused".into(),
                    TrialAction::Resume => "the referee's automatic decisions are resumed".into(),
                    end => format!("trial {} ended: {}", s.trial, end.name()),
                });
            }
            if s.refused > before.refused {
                bail!("the referee refused {}: the state changed meanwhile (trial {}, {})", args.action.name(), s.trial, if s.running == 1 { "running" } else { "not running" });
            }
        }
    }
    bail!("the referee did not confirm {} within {timeout:?}", args.action.name())
}

fn estop(args: &EStopArgs) -> anyhow::Result<String> {
    let bus = join(&args.run, "estop")?;
    let drivers: Vec<(&str, Subscriber<WheelSpeeds>)> =
        rivals_contract::Agent::ALL.iter().map(|a| bus.subscriber(&topics::wheels(*a)).map(|s| (a.name(), s))).collect::<Result<_, _>>().context("cannot open the motor drivers' topics")?;
    let action = if args.rearm { EStopAction::Rearm } else { EStopAction::Engage };
    let sample = EStop { action: action.into(), reserved: 0, reserved2: 0, sender_pid: std::process::id() };
    let until = Instant::now() + Duration::from_secs_f64(args.timeout_s.max(0.0));
    let mut confirmed: Vec<&str> = Vec::new();
    // Sent again on a fresh publisher until every driver confirms (iceoryx2#129, see `trial`);
    // engaging or re-arming twice changes nothing.
    while Instant::now() < until && confirmed.len() < drivers.len() {
        let estop = bus.publisher(&topics::ESTOP)?;
        estop.send(0, None, sample)?;
        let attempt = (Instant::now() + RETRY).min(until);
        for (agent, sub) in &drivers {
            if confirmed.contains(agent) {
                continue;
            }
            while let Some(w) = next(sub, attempt)? {
                let engaged = w.state == u8::from(DriveState::EStopped);
                if engaged != args.rearm {
                    confirmed.push(*agent);
                    break;
                }
            }
        }
    }
    let missing: Vec<&str> = drivers.iter().map(|(a, _)| *a).filter(|a| !confirmed.contains(a)).collect();
    let what = if args.rearm { "re-armed" } else { "engaged (latched)" };
    if confirmed.is_empty() {
        bail!("e-stop sent, but no motor driver confirmed it within {:.1} s (does the run drive motors?)", args.timeout_s);
    }
    let note = if missing.is_empty() { String::new() } else { format!("; no confirmation from {}", missing.join(", ")) };
    let confirmed: Vec<&str> = drivers.iter().map(|(a, _)| *a).filter(|a| confirmed.contains(a)).collect();
    Ok(format!("e-stop {what}: {}{note}", confirmed.join(", ")))
}

fn report(result: anyhow::Result<String>) -> ExitCode {
    match result {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Runs `rivals trial`.
pub fn trial_main(args: TrialArgs) -> ExitCode {
    report(trial(&args))
}

/// Runs `rivals estop`.
pub fn estop_main(args: EStopArgs) -> ExitCode {
    report(estop(&args))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_that_do_not_fit_the_state_are_refused_before_sending() {
        let idle = RefereeState { running: 0, paused: 0, reserved: 0, trial: 3, ended: 3, refused: 0, applied: 0 };
        let running = RefereeState { running: 1, trial: 4, ..idle };
        assert!(refusal(TrialAction::Draw, &idle).unwrap().contains("no trial is running"));
        assert!(refusal(TrialAction::Start, &running).unwrap().contains("trial 4 is running"));
        assert_eq!(refusal(TrialAction::Start, &idle), None);
        assert_eq!(refusal(TrialAction::Interceptor, &running), None);
        assert!(refusal(TrialAction::Resume, &idle).is_some());
        assert!(refusal(TrialAction::Pause, &RefereeState { paused: 1, ..idle }).is_some());
    }
}
