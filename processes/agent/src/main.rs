//! `rivals-agent`: one agent (passer or interceptor) in its own process. It sees the world only
//! through its percepts and trial events, and publishes a velocity command every frame, with the
//! module that chose it, the action and every module's reliability.
//!
//! Policies: `learn` (the multi-module learning system, macro or primitive actions) or a scripted
//! behaviour: `approach`, `pass-left`, `pass-right`, `pass-random` (passer), `block-left`, `block-right`, `random` (one side per trial),
//! `schedule` (right for trials 1-250, left for 251-500, random after), `alternate` (left for
//! `--period` trials, then right, ...), `still`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

mod records;

use clap::{Parser, ValueEnum};
use records::Records;
use rivals_bus::{Bus, RunContext, Wake, Waiter, waitset};
use rivals_contract::*;
use rivals_learning::checkpoint;
use rivals_policy::{ActionSet, Brain, Learner, Policy, agent_seed, fresh_learner};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Role {
    Passer,
    Interceptor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PolicyArg {
    Learn,
    Approach,
    PassLeft,
    PassRight,
    PassRandom,
    BlockLeft,
    BlockRight,
    Random,
    Schedule,
    Alternate,
    Still,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Actions {
    /// Macro actions with ball-gazing control (passer 3, interceptor 2).
    Macro,
    /// The 27 primitive velocity actions (passer only).
    Primitive,
}

#[derive(Parser, Debug)]
#[command(about = "Rivals agent: learner or scripted opponent")]
struct Args {
    /// Which robot this process drives.
    #[arg(long, value_enum)]
    role: Role,
    /// What drives it.
    #[arg(long, value_enum, default_value = "learn")]
    policy: PolicyArg,
    /// Action set of the learner.
    #[arg(long, value_enum, default_value = "macro")]
    actions: Actions,
    /// Largest number of learning modules (1 = monolithic).
    #[arg(long, default_value_t = 2)]
    modules: usize,
    /// Evaluation: freeze learning and exploration.
    #[arg(long)]
    eval: bool,
    /// Trials per side of `--policy alternate` (left first).
    #[arg(long, default_value_t = 10)]
    period: u32,
    /// Modules allowed to act, e.g. `0` or `0,1` (default: all).
    #[arg(long, value_delimiter = ',')]
    use_modules: Vec<usize>,
    /// Continue from this checkpoint.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Save a checkpoint every N trials (and always at the end), 0 = only at the end.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: u32,
    /// Longest a macro action lasts before it is re-chosen, frames.
    #[arg(long, default_value_t = 60)]
    max_macro_frames: u32,
    /// Also write every decision (frame, module, action, reliabilities) to
    /// `$RIVALS_RUN_DIR/agents/<agent>.decisions.csv`.
    #[arg(long)]
    trace: bool,
    /// Print the topics this process publishes and subscribes to, then exit.
    #[arg(long)]
    ports: bool,
}

impl Role {
    fn agent(self) -> Agent {
        match self {
            Role::Passer => Agent::Passer,
            Role::Interceptor => Agent::Interceptor,
        }
    }
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    let agent = args.role.agent();
    if args.ports {
        println!("sub {}\nsub {}\npub {}", topics::percept(agent).name, topics::TRIAL_EVENTS.name, topics::command(agent).name);
        return ExitCode::SUCCESS;
    }
    rivals_bus::exit_code(run(&args))
}

fn policy(p: PolicyArg, args: &Args) -> Policy {
    match p {
        PolicyArg::Learn => Policy::Learn,
        PolicyArg::Approach => Policy::Approach,
        PolicyArg::PassLeft => Policy::PassLeft,
        PolicyArg::PassRight => Policy::PassRight,
        PolicyArg::PassRandom => Policy::PassRandom,
        PolicyArg::BlockLeft => Policy::BlockLeft,
        PolicyArg::BlockRight => Policy::BlockRight,
        PolicyArg::Random => Policy::Random,
        PolicyArg::Schedule => Policy::Schedule,
        PolicyArg::Alternate => Policy::Alternate { period: args.period },
        PolicyArg::Still => Policy::Still,
    }
}

fn build_brain(args: &Args, agent: Agent, seed: u64) -> Result<Brain, String> {
    let policy = policy(args.policy, args);
    let actions = match args.actions {
        Actions::Macro => ActionSet::Macro,
        Actions::Primitive => ActionSet::Primitive,
    };
    let learner = if policy == Policy::Learn {
        let (n_states, n_actions) = actions.space(agent)?;
        let mut system = match &args.resume {
            Some(path) => {
                let s = checkpoint::load(path).map_err(|e| e.to_string())?;
                if s.n_states() != n_states || s.n_actions() != n_actions {
                    return Err(format!("{}: checkpoint is for {} x {}, this agent needs {n_states} x {n_actions}", path.display(), s.n_states(), s.n_actions()));
                }
                s
            }
            None => fresh_learner(agent, actions, args.modules, args.max_macro_frames, seed)?.system().clone(),
        };
        system.set_frozen(args.eval);
        if !args.use_modules.is_empty() {
            system.set_usable_modules(&args.use_modules)?;
        }
        Some(Learner::new(system, actions == ActionSet::Macro, args.max_macro_frames))
    } else {
        None
    };
    Brain::new(agent, policy, learner, seed)
}

fn run(args: &Args) -> Result<(), String> {
    let agent = args.role.agent();
    let seed: u64 = match std::env::var("RIVALS_SEED") {
        Ok(s) => s.parse().map_err(|_| format!("RIVALS_SEED={s:?} is not a number"))?,
        Err(_) => 1,
    };
    let mut brain = build_brain(args, agent, agent_seed(seed, agent))?;
    let run_dir = std::env::var_os("RIVALS_RUN_DIR").map(PathBuf::from);
    let ckpt_path = run_dir.as_ref().map(|d| d.join("checkpoints").join(format!("{}.ckpt", agent.name())));
    let mut records = match &run_dir {
        Some(d) => Some(Records::create(&d.join("agents"), agent, args.trace && brain.learner().is_some())?),
        None => None,
    };

    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let bus = Bus::join(&ctx, agent.name()).map_err(|e| e.to_string())?;
    let percepts = bus.subscriber(&topics::percept(agent)).map_err(|e| e.to_string())?;
    let events = bus.subscriber(&topics::TRIAL_EVENTS).map_err(|e| e.to_string())?;
    let commands = bus.publisher(&topics::command(agent)).map_err(|e| e.to_string())?;
    bus.wait_for_subscribers(&commands).map_err(|e| e.to_string())?;
    let ws = waitset().map_err(|e| e.to_string())?;
    let waiter = Waiter::new(&ws, &[&percepts, &events]).map_err(|e| e.to_string())?;

    let mut frames = 0u64;
    let mut trials = 0u32;
    let mut outcomes = [0u32; 4];
    let mut run_over = false;
    let save = |brain: &Brain| -> Result<(), String> {
        match (brain.learning_system(), &ckpt_path) {
            (Some(s), Some(p)) if !args.eval => checkpoint::save(s, p).map_err(|e| e.to_string()),
            _ => Ok(()),
        }
    };
    // Events are handled before the percepts they precede: the sim sends a trial's start
    // before its first frame, so a percept of a newer trial means its start is waiting.
    let mut handle_events = |brain: &mut Brain, records: &mut Option<Records>, run_over: &mut bool| -> Result<(), String> {
        while let Some(e) = events.try_recv().map_err(|e| e.to_string())? {
            let e = *e.payload();
            match e.kind {
                k if k == TrialEventKind::Start as u8 => brain.start_trial(e.trial),
                k if k == TrialEventKind::End as u8 => {
                    trials += 1;
                    outcomes[(e.outcome as usize).min(3)] += 1;
                    let record = brain.end_trial(e.outcome)?;
                    if let Some(r) = records.as_mut() {
                        r.trial(&record)?;
                    }
                    if args.checkpoint_every > 0 && trials % args.checkpoint_every == 0 {
                        save(brain)?;
                    }
                }
                _ => *run_over = true,
            }
        }
        Ok(())
    };
    while !run_over {
        if waiter.wait(Duration::from_secs(3600)).map_err(|e| e.to_string())? == Wake::Stop {
            break;
        }
        handle_events(&mut brain, &mut records, &mut run_over)?;
        while let Some(sample) = percepts.try_recv().map_err(|e| e.to_string())? {
            let p = *sample.payload();
            let header = *sample.user_header();
            drop(sample);
            if p.trial != brain.trial() {
                handle_events(&mut brain, &mut records, &mut run_over)?;
            }
            frames += 1;
            let cmd = brain.command(&p)?;
            if let (Some(r), Some(l)) = (records.as_mut(), brain.learner()) {
                r.decision(header.frame, &p, &cmd, l)?;
            }
            commands.send(header.frame, Some(header.origin_ns), cmd).map_err(|e| e.to_string())?;
        }
    }
    let trials = trials;
    let outcomes = outcomes;
    save(&brain)?;
    if let Some(r) = records.as_mut() {
        r.flush()?;
    }
    let assigned = brain.learning_system().map(|s| format!(", experiences per module {:?}", s.assignments())).unwrap_or_default();
    println!(
        "{}: {trials} trials, {frames} frames, passer {} interceptor {} draw {}, {} percepts lost, digest {:016x}{assigned}",
        agent.name(),
        outcomes[Outcome::PasserSuccess as usize],
        outcomes[Outcome::InterceptorSuccess as usize],
        outcomes[Outcome::Draw as usize],
        percepts.gaps(),
        brain.digest(),
    );
    Ok(())
}
