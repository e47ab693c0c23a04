//! The learning system alone: value-iteration throughput on a synthetic sparse model of the
//! primitive space, the time of a full solve, and the per-step cost of update + incremental
//! planning + gating for the paper's three spaces.
//!
//! `cargo bench -p rivals-benches --bench learning`

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rivals_benches::Percentiles;
use rivals_learning::{Experience, ForwardModel, LearningConfig, LearningSystem, Planner};

const GAMMA: f64 = 0.95;

/// Every pair of `n_states x n_actions` tried, each with `succ` successors near the state
/// (the locality real state spaces have), rewards on a few states.
fn synthetic_model(n_states: u32, n_actions: u32, succ: u32, rng: &mut ChaCha8Rng) -> ForwardModel {
    let mut m = ForwardModel::new(n_states, n_actions);
    for s in 0..n_states {
        for a in 0..n_actions {
            for _ in 0..succ {
                let next = (s + rng.random_range(0..64)) % n_states;
                let reward = if next.is_multiple_of(997) { 1.0 } else { 0.0 };
                m.learn(&Experience { state: s, action: a, reward, next: Some(next), tau: 1 }, GAMMA);
            }
        }
    }
    m
}

fn value_iteration() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let t0 = Instant::now();
    let model = synthetic_model(61_952, 27, 3, &mut rng);
    let terms: usize = model.pairs().iter().map(|p| p.outcomes.len()).sum();
    println!("synthetic model 61952 x 27: {} pairs, {terms} successor terms (built in {:.2} s)", model.pairs().len(), t0.elapsed().as_secs_f64());
    // Throughput: a fixed number of sweeps.
    let mut planner = Planner::new(61_952, 27, 0.0);
    let t = Instant::now();
    let stats = planner.solve(&model, 0.0, 20);
    let secs = t.elapsed().as_secs_f64();
    println!(
        "  value iteration, 20 sweeps: {:.3} s  ->  {:.2e} term backups/s, {:.2e} Q(s,a) backups/s  (goal >= 2e8 backups/s, one core)",
        secs,
        stats.term_backups as f64 / secs,
        stats.pair_backups as f64 / secs
    );
    // A full solve from scratch to 1e-6.
    let mut planner = Planner::new(61_952, 27, 0.0);
    let t = Instant::now();
    let stats = planner.solve(&model, 1e-6, 10_000);
    println!("  full solve from zero to max|dV| < 1e-6: {:.3} s, {} sweeps (includes compiling the snapshot)", t.elapsed().as_secs_f64(), stats.iterations);
    // Warm start after a little more experience.
    let mut m2 = model.clone();
    for _ in 0..1000 {
        let s = rng.random_range(0..61_952);
        m2.learn(&Experience { state: s, action: rng.random_range(0..27), reward: 1.0, next: Some((s + 1) % 61_952), tau: 1 }, GAMMA);
    }
    let t = Instant::now();
    let stats = planner.solve(&m2, 1e-6, 10_000);
    println!("  warm-started re-solve after 1000 new experiences: {:.3} s, {} sweeps", t.elapsed().as_secs_f64(), stats.iterations);
}

/// A stream of experiences with locality, like a robot moving through its state space.
fn per_step(name: &str, n_states: u32, n_actions: u32, steps: usize, warmup: usize) {
    let cfg = LearningConfig { initial_modules: 2, max_modules: 2, ..LearningConfig::default() };
    let mut sys = LearningSystem::new(cfg, n_states, n_actions, 3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut s = 0u32;
    let mut costs = Vec::with_capacity(steps);
    for i in 0..warmup + steps {
        let t0 = Instant::now();
        let d = sys.act(s).unwrap();
        let next = (s + d.action * 7 + rng.random_range(0..5)) % n_states;
        let end = i % 300 == 299;
        let reward = if next.is_multiple_of(101) { 1.0 } else { -0.01 };
        sys.observe(Experience { state: s, action: d.action, reward, next: if end { None } else { Some(next) }, tau: 1 }).unwrap();
        if end {
            sys.end_trial();
        }
        if i >= warmup {
            costs.push(t0.elapsed().as_nanos() as u64);
        }
        s = if end { rng.random_range(0..n_states) } else { next };
    }
    let p = Percentiles::of(&mut costs);
    println!("  {name:<28} {}   (goal p99 < 1000 us)", p.us());
}

fn main() {
    value_iteration();
    println!("per-step cost of act + observe (gate, delay buffer, model update, prioritised sweeping), 2 modules:");
    per_step("primitive 61952 x 27", 61_952, 27, 100_000, 100_000);
    per_step("passer macro 3773 x 3", 3_773, 3, 100_000, 100_000);
    per_step("interceptor macro 2695 x 2", 2_695, 2, 100_000, 100_000);
}
