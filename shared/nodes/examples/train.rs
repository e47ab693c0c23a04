//! In-process training with no IPC, for quick experiments with rewards and controls:
//! `cargo run --release -p rivals-nodes --example train -- [trials] [seed] [passer] [interceptor] [modules]`
//! where passer is `learn|approach|pass-left|pass-right|pass-random|still` and interceptor
//! `learn|block-left|block-right|random|schedule|still`. Prints the outcomes of every 100 trials,
//! then 100 frozen (greedy) trials. From the environment, for quick sweeps: `LEARNING` (learning
//! settings, as `rivals-agent --learning`: `LEARNING="gamma=0.95 ties=random"`), `MACRO` (max
//! macro frames), `ACTIONS=primitive`, `PASS=kick` (the kick success rule).

use rivals_contract::{Agent, Outcome};
use rivals_learning::{LearningConfig, LearningSystem};
use rivals_nodes::Pipeline;
use rivals_policy::{ActionSet, Brain, Learner, Policy, agent_seed};
use rivals_vision::SceneConfig;

/// The policy named `s` (`rivals-agent --policy` names; `alternate` with period 10), else `still`.
fn policy(s: &str) -> Policy {
    Policy::from_name(s, 10).unwrap_or(Policy::Still)
}

fn brain(agent: Agent, p: Policy, seed: u64, modules: usize) -> Brain {
    let seed = agent_seed(seed, agent);
    let learner = (p == Policy::Learn).then(|| {
        let prim = agent == Agent::Passer && std::env::var("ACTIONS").is_ok_and(|v| v == "primitive");
        let set = if prim { ActionSet::Primitive } else { ActionSet::Macro };
        let (s, a) = set.space(agent).unwrap();
        let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
        // LEARNING="key=value key=value": learning settings, as `rivals-agent --learning`.
        let settings: Vec<String> = std::env::var("LEARNING").unwrap_or_default().split_whitespace().map(String::from).collect();
        let config = LearningConfig::with_modules(modules).with_overrides(&settings).unwrap();
        Learner::new(LearningSystem::new(config, s, a, seed).unwrap(), !prim, env("MACRO", 60.0) as u32)
    });
    Brain::new(agent, p, learner, seed).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: &str| args.get(i).cloned().unwrap_or_else(|| d.to_string());
    let trials: u32 = arg(1, "1500").parse().unwrap();
    let seed: u64 = arg(2, "1").parse().unwrap();
    let modules: usize = arg(5, "2").parse().unwrap();
    let passer = brain(Agent::Passer, policy(&arg(3, "learn")), seed, modules);
    let interceptor = brain(Agent::Interceptor, policy(&arg(4, "learn")), seed, modules);
    let mut scene = SceneConfig::default();
    if std::env::var("PASS").is_ok_and(|v| v == "kick") {
        scene.world.pass_success = rivals_world::PassSuccess::Kick;
    }
    let mut p = Pipeline::new(scene, seed, passer, interceptor).unwrap();
    let started = std::time::Instant::now();
    let mut window = [0u32; 4];
    let mut timeouts = 0;
    let mut frames_sum = 0u64;
    for t in 1..=trials {
        let trial = p.run_trial().unwrap();
        window[trial.outcome as usize] += 1;
        timeouts += (trial.frames >= 300) as u32;
        frames_sum += trial.frames as u64;
        if t % 100 == 0 {
            println!(
                "trials {:>5}: passer {:>3} interceptor {:>3} draw {:>3} (of the last 100)",
                t,
                window[Outcome::PasserSuccess as usize],
                window[Outcome::InterceptorSuccess as usize],
                window[Outcome::Draw as usize]
            );
            let assigned: Vec<_> = p.brains().iter().filter_map(|b| b.learning_system().map(|s| s.assignments().to_vec())).collect();
            println!("    time-outs {timeouts}, mean frames {}, experiences per module {assigned:?}", frames_sum / 100);
            window = [0; 4];
            timeouts = 0;
            frames_sum = 0;
        }
    }
    for i in 0..2 {
        if let Some(l) = p.brain_mut(i).learner_mut() {
            l.system_mut().set_frozen(true);
        }
    }
    let mut eval = [0u32; 4];
    for _ in 0..100 {
        eval[p.run_trial().unwrap().outcome as usize] += 1;
    }
    println!("frozen, 100 trials: passer {} interceptor {} draw {}", eval[1], eval[2], eval[3]);
    let s = started.elapsed().as_secs_f64();
    println!("{} frames in {s:.1} s ({:.0} frames/s)", p.frames(), p.frames() as f64 / s);
}
