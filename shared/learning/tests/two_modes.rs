//! A synthetic environment whose transition law switches between two known modes at known
//! times. Once learnt, the gate must follow the true mode; a monolithic learner must do worse.

use rivals_learning::{Experience, Exploration, LearningConfig, LearningSystem, Ties};

const S: u32 = 30;
const A: u32 = 3;
const SEGMENT: usize = 300;

fn step(mode: usize, s: u32, a: u32) -> u32 {
    match mode {
        0 => (s + a + 1) % S,
        _ => (s + 2 * a + 7) % S,
    }
}

struct Trace {
    /// (true mode, acting module, probability the acting module's model gave the transition)
    steps: Vec<(usize, usize, f64)>,
}

fn run(system: &mut LearningSystem, segments: usize, first_mode: usize) -> Trace {
    let mut s = 0;
    let mut steps = Vec::new();
    for seg in 0..segments {
        let mode = (first_mode + seg) % 2;
        for _ in 0..SEGMENT {
            let d = system.act(s).unwrap();
            let next = step(mode, s, d.action);
            let p = system.modules()[d.module].model.prediction(s, d.action, Some(next), &system.config().prior);
            steps.push((mode, d.module, p));
            system.observe(Experience { state: s, action: d.action, reward: 0.0, next: Some(next), tau: 1 }).unwrap();
            s = next;
        }
    }
    Trace { steps }
}

fn config(max_modules: usize) -> LearningConfig {
    LearningConfig { initial_modules: max_modules.min(2), max_modules, exploration: Exploration::EpsilonGreedy { epsilon: 1.0 }, ..LearningConfig::default() }
}

/// Module that best predicts `mode` (most pairs whose most frequent successor matches it).
fn module_of_mode(system: &LearningSystem, mode: usize) -> usize {
    let score = |m: usize| {
        let model = &system.modules()[m].model;
        (0..S).flat_map(|s| (0..A).map(move |a| (s, a))).filter(|&(s, a)| model.probability(s, a, Some(step(mode, s, a))) > 0.5).count()
    };
    (0..system.modules().len()).max_by_key(|&m| score(m)).unwrap()
}

#[test]
fn the_gate_follows_the_true_mode_and_beats_a_monolithic_learner() {
    let cfg = config(2);
    let (window, hold) = (cfg.window, cfg.hold);
    let mut multi = LearningSystem::new(cfg, S, A, 7).unwrap();
    run(&mut multi, 12, 0); // learning
    let m0 = module_of_mode(&multi, 0);
    let m1 = module_of_mode(&multi, 1);
    assert_ne!(m0, m1, "the two modules specialised on different modes");
    multi.set_frozen(true);
    let eval = run(&mut multi, 10, 1);
    let want = |mode: usize| if mode == 0 { m0 } else { m1 };
    let right = eval.steps.iter().filter(|(mode, module, _)| *module == want(*mode)).count();
    let fraction = right as f64 / eval.steps.len() as f64;
    eprintln!("gate matched the true mode on {:.2}% of {} steps", 100.0 * fraction, eval.steps.len());
    assert!(fraction >= 0.95, "gate matched the true mode on {:.1}% of steps", 100.0 * fraction);

    // Every change of mode is followed within T + H steps.
    for seg in 1..10 {
        let start = seg * SEGMENT;
        let mode = eval.steps[start].0;
        let lag = eval.steps[start..].iter().position(|(_, module, _)| *module == want(mode)).unwrap();
        eprintln!("segment {seg}: switched after {lag} steps (bound T + H = {})", window + hold);
        assert!(lag <= window + hold, "segment {seg}: switched after {lag} steps");
    }

    let mut mono = LearningSystem::new(config(1), S, A, 7).unwrap();
    run(&mut mono, 12, 0);
    mono.set_frozen(true);
    let mono_eval = run(&mut mono, 10, 1);
    let mean_p = |t: &Trace| t.steps.iter().map(|x| x.2).sum::<f64>() / t.steps.len() as f64;
    let (pm, p1) = (mean_p(&eval), mean_p(&mono_eval));
    eprintln!("acting model's mean prediction probability: multi-module {pm:.3}, monolithic {p1:.3}");
    assert!(pm > p1 + 0.3, "acting model's prediction: multi-module {pm:.3}, monolithic {p1:.3}");
}

/// Modules that exist from the start, all empty, tie on every transition: with random
/// tie-breaking both learn from the first steps; with the lowest index module 0 takes them all.
#[test]
fn modules_present_from_the_start_share_the_first_experiences_only_with_random_ties() {
    let first_steps = |ties: Ties| {
        let cfg = LearningConfig { ties, min_acting_experiences: 0, ..config(2) };
        let mut system = LearningSystem::new(cfg, S, A, 11).unwrap();
        let mut s = 0;
        for _ in 0..60 {
            let d = system.act(s).unwrap();
            let next = step(0, s, d.action);
            system.observe(Experience { state: s, action: d.action, reward: 0.0, next: Some(next), tau: 1 }).unwrap();
            s = next;
        }
        system.assignments().to_vec()
    };
    let lowest = first_steps(Ties::Lowest);
    assert_eq!(lowest[1], 0, "lowest index: module 1 never wins a tie ({lowest:?})");
    let random = first_steps(Ties::Random);
    assert!(random[0] > 0 && random[1] > 0, "random ties: both modules learn ({random:?})");
}
