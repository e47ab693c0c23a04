//! `rivals-agent`: one agent (passer or interceptor) in its own process. It sees the world only
//! through its percepts and trial events, and publishes a velocity command every frame, with the
//! module that chose it, the action and every module's reliability.
//!
//! Policies: `learn` (the multi-module learning system, macro or primitive actions) or a scripted
//! behaviour: `approach` (passer), `block-left`, `block-right`, `random` (one side per trial),
//! `schedule` (right for trials 1-250, left for 251-500, random after), `still`.

mod control;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rivals_bus::{Bus, RunContext, Wake, Waiter, waitset};
use rivals_contract::*;
use rivals_learning::{Experience, LearningConfig, LearningSystem, checkpoint};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Role {
    Passer,
    Interceptor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Policy {
    Learn,
    Approach,
    BlockLeft,
    BlockRight,
    Random,
    Schedule,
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
    policy: Policy,
    /// Action set of the learner.
    #[arg(long, value_enum, default_value = "macro")]
    actions: Actions,
    /// Largest number of learning modules (1 = monolithic).
    #[arg(long, default_value_t = 2)]
    modules: usize,
    /// Evaluation: freeze learning and exploration.
    #[arg(long)]
    eval: bool,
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
    #[arg(long, default_value_t = 15)]
    max_macro_frames: u32,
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

/// A running macro action (semi-MDP step).
struct Running {
    state: u32,
    action: u32,
    reward: f64,
    frames: u32,
}

/// The learner side of the agent.
struct Learner {
    system: LearningSystem,
    macro_actions: bool,
    running: Option<Running>,
    last: Option<rivals_learning::Decision>,
}

/// Reward of a trial outcome for `agent`: +1 own success, -1 opponent success, 0 draw.
fn terminal_reward(agent: Agent, outcome: u8) -> f64 {
    match (agent, Outcome::from_u8(outcome)) {
        (Agent::Passer, Some(Outcome::PasserSuccess)) | (Agent::Interceptor, Some(Outcome::InterceptorSuccess)) => 1.0,
        (Agent::Passer, Some(Outcome::InterceptorSuccess)) | (Agent::Interceptor, Some(Outcome::PasserSuccess)) => -1.0,
        _ => 0.0,
    }
}

/// Per-frame cost, so that shorter successes are preferred.
const STEP_REWARD: f64 = -0.001;

impl Learner {
    fn state_of(&self, p: &Percept) -> u32 {
        if self.macro_actions { p.state_macro } else { p.state_primitive }
    }

    /// One frame: returns the action to run now.
    fn step(&mut self, p: &Percept, max_frames: u32) -> Result<u32, String> {
        let s = self.state_of(p);
        if let Some(r) = &mut self.running {
            r.frames += 1;
            r.reward += STEP_REWARD;
            let done = !self.macro_actions || s != r.state || r.frames >= max_frames;
            if !done {
                return Ok(r.action);
            }
            let e = Experience { state: r.state, action: r.action, reward: r.reward, next: Some(s), tau: r.frames };
            self.system.observe(e)?;
        }
        let d = self.system.act(s)?;
        let action = d.action;
        self.running = Some(Running { state: s, action, reward: 0.0, frames: 0 });
        self.last = Some(d);
        Ok(action)
    }

    fn end_trial(&mut self, reward: f64) -> Result<(), String> {
        if let Some(r) = self.running.take() {
            let e = Experience { state: r.state, action: r.action, reward: r.reward + reward, next: None, tau: r.frames + 1 };
            self.system.observe(e)?;
        }
        self.system.end_trial();
        Ok(())
    }
}

fn fnv(hash: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *hash = (*hash ^ *b as u64).wrapping_mul(0x100000001b3);
    }
}

fn percept_bytes(p: &Percept) -> Vec<u8> {
    let f = &p.features;
    let mut v = Vec::with_capacity(64);
    for x in [p.trial, p.trial_frame, p.state_primitive, p.state_macro, p.visible as u32] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    for x in [f.ball_front_x, f.ball_front_y, f.opponent_front_x, f.opponent_front_y, f.ball_omni_angle, f.ball_omni_dist, f.opponent_omni_angle, f.receiver_left_omni_angle, f.receiver_right_omni_angle] {
        v.extend_from_slice(&x.to_bits().to_le_bytes());
    }
    v
}

fn run(args: &Args) -> Result<(), String> {
    let agent = args.role.agent();
    if args.role == Role::Passer && matches!(args.policy, Policy::BlockLeft | Policy::BlockRight | Policy::Random | Policy::Schedule) {
        return Err(format!("--policy {:?} is an interceptor behaviour", args.policy));
    }
    if args.role == Role::Interceptor && (args.policy == Policy::Approach || args.actions == Actions::Primitive) {
        return Err("the interceptor has no primitive action space and no approach behaviour".into());
    }
    let seed: u64 = std::env::var("RIVALS_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let seed = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ agent as u64;
    let run_dir = std::env::var_os("RIVALS_RUN_DIR").map(PathBuf::from);
    let mut learner = if args.policy == Policy::Learn {
        let (n_states, n_actions) = match (agent, args.actions) {
            (Agent::Passer, Actions::Macro) => (3773, 3),
            (Agent::Passer, Actions::Primitive) => (61952, 27),
            (Agent::Interceptor, _) => (2695, 2),
        };
        let mut system = match &args.resume {
            Some(path) => {
                let s = checkpoint::load(path).map_err(|e| e.to_string())?;
                if s.n_states() != n_states || s.n_actions() != n_actions {
                    return Err(format!("{}: checkpoint is for {} x {}, this agent needs {n_states} x {n_actions}", path.display(), s.n_states(), s.n_actions()));
                }
                s
            }
            None => {
                let config = LearningConfig { initial_modules: args.modules.min(2), max_modules: args.modules, ..LearningConfig::default() };
                LearningSystem::new(config, n_states, n_actions, seed)?
            }
        };
        system.set_frozen(args.eval);
        if !args.use_modules.is_empty() {
            system.set_usable_modules(&args.use_modules)?;
        }
        Some(Learner { system, macro_actions: args.actions == Actions::Macro, running: None, last: None })
    } else {
        None
    };
    let ckpt_path = run_dir.as_ref().map(|d| d.join("checkpoints").join(format!("{}.ckpt", agent.name())));

    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let bus = Bus::join(&ctx, agent.name()).map_err(|e| e.to_string())?;
    let percepts = bus.subscriber(&topics::percept(agent)).map_err(|e| e.to_string())?;
    let events = bus.subscriber(&topics::TRIAL_EVENTS).map_err(|e| e.to_string())?;
    let commands = bus.publisher(&topics::command(agent)).map_err(|e| e.to_string())?;
    bus.wait_for_subscribers(&commands).map_err(|e| e.to_string())?;
    let ws = waitset().map_err(|e| e.to_string())?;
    let waiter = Waiter::new(&ws, &[&percepts, &events]).map_err(|e| e.to_string())?;

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut block_left = false;
    let mut digest: u64 = 0xcbf29ce484222325;
    let mut frames = 0u64;
    let mut trials = 0u32;
    let mut outcomes = [0u32; 4];
    let mut run_over = false;
    while !run_over {
        if waiter.wait(Duration::from_secs(3600)).map_err(|e| e.to_string())? == Wake::Stop {
            break;
        }
        // Events first: the sim sends them before the frames they precede.
        while let Some(e) = events.try_recv().map_err(|e| e.to_string())? {
            let e = *e.payload();
            match e.kind {
                k if k == TrialEventKind::Start as u8 => {
                    block_left = match args.policy {
                        Policy::BlockLeft => true,
                        Policy::BlockRight => false,
                        Policy::Random => rng.random_bool(0.5),
                        Policy::Schedule => match e.trial {
                            1..=250 => false,
                            251..=500 => true,
                            _ => rng.random_bool(0.5),
                        },
                        _ => false,
                    };
                }
                k if k == TrialEventKind::End as u8 => {
                    trials += 1;
                    outcomes[(e.outcome as usize).min(3)] += 1;
                    if let Some(l) = learner.as_mut() {
                        l.end_trial(terminal_reward(agent, e.outcome))?;
                        if args.checkpoint_every > 0 && trials % args.checkpoint_every == 0 && !args.eval {
                            if let Some(p) = &ckpt_path {
                                checkpoint::save(&l.system, p).map_err(|e| e.to_string())?;
                            }
                        }
                    }
                }
                _ => run_over = true,
            }
        }
        while let Some(sample) = percepts.try_recv().map_err(|e| e.to_string())? {
            let p = *sample.payload();
            let header = *sample.user_header();
            drop(sample);
            fnv(&mut digest, &percept_bytes(&p));
            frames += 1;
            let mut cmd = Command { agent: agent as u8, module: NONE_U16, action: NONE_U16, ..Command::default() };
            let f = &p.features;
            let v = match (&mut learner, args.policy) {
                (Some(l), _) => {
                    let a = l.step(&p, args.max_macro_frames)?;
                    let d = l.last.as_ref().expect("a decision was made");
                    cmd.module = d.module as u16;
                    cmd.action = a as u16;
                    cmd.is_macro = l.macro_actions as u16;
                    cmd.n_modules = d.log_reliability.len().min(MAX_MODULES) as u8;
                    for (slot, g) in cmd.reliability.iter_mut().zip(&d.log_reliability) {
                        *slot = *g as f32;
                    }
                    match (agent, l.macro_actions, a) {
                        (Agent::Passer, true, 0) => control::circle_ball(f, p.visible, 1.0),
                        (Agent::Passer, true, 1) => control::circle_ball(f, p.visible, -1.0),
                        (Agent::Passer, true, _) => control::approach_ball(f, p.visible),
                        (Agent::Passer, false, a) => {
                            let lv = |i: u32| i as f32 - 1.0;
                            [0.6 * lv(a / 9 % 3), 0.6 * lv(a / 3 % 3), 2.0 * lv(a % 3)]
                        }
                        (Agent::Interceptor, _, a) => control::block(f, p.visible, a == 0),
                    }
                }
                (None, Policy::Approach) => control::approach_ball(f, p.visible),
                (None, Policy::Still) => [0.0; 3],
                (None, _) => control::block(f, p.visible, block_left),
            };
            cmd.vx = v[0];
            cmd.vy = v[1];
            cmd.w = v[2];
            fnv(&mut digest, &[cmd.action as u8, cmd.module as u8]);
            commands.send(header.frame, Some(header.origin_ns), cmd).map_err(|e| e.to_string())?;
        }
    }
    if let (Some(l), Some(p)) = (&learner, &ckpt_path) {
        if !args.eval {
            checkpoint::save(&l.system, p).map_err(|e| e.to_string())?;
        }
    }
    let assigned = learner.as_ref().map(|l| format!(", experiences per module {:?}", l.system.assignments())).unwrap_or_default();
    println!(
        "{}: {trials} trials, {frames} frames, passer {} interceptor {} draw {}, {} percepts lost, digest {digest:016x}{assigned}",
        agent.name(),
        outcomes[Outcome::PasserSuccess as usize],
        outcomes[Outcome::InterceptorSuccess as usize],
        outcomes[Outcome::Draw as usize],
        percepts.gaps()
    );
    Ok(())
}
