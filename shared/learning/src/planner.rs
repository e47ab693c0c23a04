//! The planner of one module: `Q(s,a) = sum_s' P(s'|s,a) [R(s,a,s') + gamma^tau max_a' Q(s',a')]`
//! on its forward model. A full solve is value iteration over a compact snapshot of the known
//! pairs (warm-started from the current values); after every experience, prioritised sweeping
//! propagates the change to predecessors within a fixed budget, so the per-step cost stays small.
//!
//! Because the model stores reward and `gamma^tau` sums per successor, one backup is
//! `Q(s,a) = (sum_o reward_sum_o + discount_sum_o * V(next_o)) / N(s,a)`: semi-MDP discounting
//! comes for free.

use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::model::{ForwardModel, TERMINAL};

/// Values and the sweep queue of one module.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Planner {
    n_actions: u32,
    q_init: f64,
    q: Vec<f64>,
    v: Vec<f64>,
    /// Pending sweeps: (priority bits, state). Pop order depends only on the contents.
    queue: BinaryHeap<(u64, u32)>,
}

impl PartialEq for Planner {
    fn eq(&self, other: &Self) -> bool {
        self.n_actions == other.n_actions && self.q_init == other.q_init && self.q == other.q && self.v == other.v && self.queue.clone().into_sorted_vec() == other.queue.clone().into_sorted_vec()
    }
}

/// What a full solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// Sweeps over all known pairs.
    pub iterations: usize,
    /// Successor terms evaluated (one "backup" of `P * (R + gamma^tau V)`).
    pub term_backups: u64,
    /// State-action Q updates.
    pub pair_backups: u64,
    /// Largest value change of the last sweep.
    pub residual: f64,
}

/// A compact, cache-friendly snapshot of a model for full solves.
struct Compiled {
    /// States with at least one tried pair, in order.
    states: Vec<u32>,
    /// `states[i]`'s pairs are `pair_start[i]..pair_start[i+1]`.
    pair_start: Vec<u32>,
    /// Per pair: key, constant part (mean reward), term range.
    pair_key: Vec<u32>,
    pair_reward: Vec<f64>,
    term_start: Vec<u32>,
    /// Per term: successor (TERMINAL mapped to the zero slot `n_states`) and `E[gamma^tau]` weight.
    term_next: Vec<u32>,
    term_discount: Vec<f64>,
    /// Whether the state has untried actions (their Q is `q_init`).
    has_untried: Vec<bool>,
}

impl Planner {
    /// A planner with every Q at `q_init`.
    pub fn new(n_states: u32, n_actions: u32, q_init: f64) -> Self {
        Planner { n_actions, q_init, q: vec![q_init; n_states as usize * n_actions as usize], v: vec![q_init; n_states as usize], queue: BinaryHeap::new() }
    }

    /// True if the tables have the size of an `n_states x n_actions` space.
    pub fn fits(&self, n_states: u32, n_actions: u32) -> bool {
        self.n_actions == n_actions && self.v.len() == n_states as usize && self.q.len() == n_states as usize * n_actions as usize && self.queue.iter().all(|(_, s)| *s < n_states)
    }

    /// `Q(s, a)`.
    pub fn q(&self, state: u32, action: u32) -> f64 {
        self.q[(state * self.n_actions + action) as usize]
    }

    /// All Q values of a state.
    pub fn q_row(&self, state: u32) -> &[f64] {
        let a = self.n_actions as usize;
        &self.q[state as usize * a..(state as usize + 1) * a]
    }

    /// `V(s) = max_a Q(s, a)`.
    pub fn value(&self, state: u32) -> f64 {
        self.v[state as usize]
    }

    fn v_of(&self, next: u32) -> f64 {
        if next == TERMINAL { 0.0 } else { self.v[next as usize] }
    }

    /// One Bellman backup of a tried pair; returns the new Q.
    fn backup(&mut self, model: &ForwardModel, key: u32) -> f64 {
        let pair = model.pair_by_key(key).expect("backup of a tried pair");
        let mut acc = 0.0;
        for o in &pair.outcomes {
            acc += o.reward_sum + o.discount_sum * self.v_of(o.next);
        }
        let q = acc / pair.total as f64;
        self.q[key as usize] = q;
        q
    }

    fn refresh_value(&mut self, state: u32) -> f64 {
        let v = self.q_row(state).iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let old = self.v[state as usize];
        self.v[state as usize] = v;
        (v - old).abs()
    }

    fn push(&mut self, state: u32, priority: f64) {
        self.queue.push((priority.to_bits(), state));
    }

    /// Incremental planning after the pair `key` learnt a new experience: back it up, then
    /// sweep at most `budget` states in order of their value change, propagating changes larger
    /// than `threshold` to predecessors. Returns the number of pair backups done.
    pub fn update(&mut self, model: &ForwardModel, key: u32, budget: usize, threshold: f64) -> usize {
        let state = key / self.n_actions;
        self.backup(model, key);
        let mut backups = 1;
        let change = self.refresh_value(state);
        if change > threshold {
            self.push(state, change);
        }
        let mut swept = 0;
        while swept < budget {
            let Some((_, s)) = self.queue.pop() else { break };
            swept += 1;
            for i in 0..model.predecessors(s).len() {
                let pred = model.predecessors(s)[i];
                self.backup(model, pred);
                backups += 1;
                let p = pred / self.n_actions;
                let c = self.refresh_value(p);
                if c > threshold {
                    self.push(p, c);
                }
            }
        }
        backups
    }

    /// Drops pending sweeps (e.g. before a full solve made them moot).
    pub fn clear_queue(&mut self) {
        self.queue.clear();
    }

    fn compile(&self, model: &ForwardModel) -> Compiled {
        let n_states = model.n_states();
        let mut order: Vec<u32> = (0..model.pairs().len() as u32).collect();
        order.sort_unstable_by_key(|&i| model.pairs()[i as usize].key);
        let mut c = Compiled {
            states: Vec::new(),
            pair_start: Vec::new(),
            pair_key: Vec::with_capacity(order.len()),
            pair_reward: Vec::with_capacity(order.len()),
            term_start: Vec::with_capacity(order.len() + 1),
            term_next: Vec::new(),
            term_discount: Vec::new(),
            has_untried: Vec::new(),
        };
        let mut tried_in_state = 0;
        for &i in &order {
            let p = &model.pairs()[i as usize];
            let s = p.key / self.n_actions;
            if c.states.last() != Some(&s) {
                if !c.states.is_empty() {
                    c.has_untried.push(tried_in_state < self.n_actions);
                }
                c.states.push(s);
                c.pair_start.push(c.pair_key.len() as u32);
                tried_in_state = 0;
            }
            tried_in_state += 1;
            let total = p.total as f64;
            c.pair_key.push(p.key);
            c.pair_reward.push(p.outcomes.iter().map(|o| o.reward_sum).sum::<f64>() / total);
            c.term_start.push(c.term_next.len() as u32);
            for o in &p.outcomes {
                c.term_next.push(if o.next == TERMINAL { n_states } else { o.next });
                c.term_discount.push(o.discount_sum / total);
            }
        }
        if !c.states.is_empty() {
            c.has_untried.push(tried_in_state < self.n_actions);
        }
        c.pair_start.push(c.pair_key.len() as u32);
        c.term_start.push(c.term_next.len() as u32);
        c
    }

    /// Value iteration (Gauss-Seidel, warm-started) until the largest value change is below
    /// `tolerance` or `max_iterations` sweeps were made.
    pub fn solve(&mut self, model: &ForwardModel, tolerance: f64, max_iterations: usize) -> SolveStats {
        let c = self.compile(model);
        // Values with a zero slot for TERMINAL at index n_states.
        let mut v = std::mem::take(&mut self.v);
        v.push(0.0);
        let mut stats = SolveStats { iterations: 0, term_backups: 0, pair_backups: 0, residual: 0.0 };
        let mut qs = vec![0.0; c.pair_key.len()];
        while stats.iterations < max_iterations {
            let mut residual: f64 = 0.0;
            for (si, &s) in c.states.iter().enumerate() {
                let (p0, p1) = (c.pair_start[si] as usize, c.pair_start[si + 1] as usize);
                let mut best = if c.has_untried[si] { self.q_init } else { f64::NEG_INFINITY };
                // `p` indexes the compiled model's parallel arrays and `qs` alike.
                #[allow(clippy::needless_range_loop)]
                for p in p0..p1 {
                    let (t0, t1) = (c.term_start[p] as usize, c.term_start[p + 1] as usize);
                    let mut q = c.pair_reward[p];
                    for t in t0..t1 {
                        // SAFETY-free indexing: term_next < v.len() by construction.
                        q += c.term_discount[t] * v[c.term_next[t] as usize];
                    }
                    qs[p] = q;
                    best = best.max(q);
                }
                stats.term_backups += (c.term_start[p1] - c.term_start[p0]) as u64;
                stats.pair_backups += (p1 - p0) as u64;
                residual = residual.max((best - v[s as usize]).abs());
                v[s as usize] = best;
            }
            stats.iterations += 1;
            stats.residual = residual;
            if residual < tolerance {
                break;
            }
        }
        v.pop();
        self.v = v;
        for (p, &key) in c.pair_key.iter().enumerate() {
            self.q[key as usize] = qs[p];
        }
        self.queue.clear();
        stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Experience;

    /// A two-state MDP solvable by hand:
    /// state 0: action 0 -> state 1, reward 1; action 1 -> state 0, reward 0.
    /// state 1: action 0 -> state 0, reward 2 w.p. 1/2, ends the trial (reward 0) w.p. 1/2;
    ///          action 1 -> state 1, reward 0.
    fn hand_model(gamma: f64) -> ForwardModel {
        let mut m = ForwardModel::new(2, 2);
        let e = |s, a, r, n| Experience { state: s, action: a, reward: r, next: n, tau: 1 };
        m.learn(&e(0, 0, 1.0, Some(1)), gamma);
        m.learn(&e(0, 1, 0.0, Some(0)), gamma);
        m.learn(&e(1, 0, 2.0, Some(0)), gamma);
        m.learn(&e(1, 0, 0.0, None), gamma);
        m.learn(&e(1, 1, 0.0, Some(1)), gamma);
        m
    }

    fn closed_form(g: f64) -> [[f64; 2]; 2] {
        // Optimal policy: 0 -> a0, 1 -> a0 (for g = 0.9).
        // V0 = 1 + g V1 ; V1 = 0.5 (2 + g V0) = 1 + 0.5 g V0
        // V0 = 1 + g (1 + 0.5 g V0)  =>  V0 = (1 + g) / (1 - 0.5 g^2)
        let v0 = (1.0 + g) / (1.0 - 0.5 * g * g);
        let v1 = 1.0 + 0.5 * g * v0;
        [[1.0 + g * v1, g * v0], [1.0 + 0.5 * g * v0, g * v1]]
    }

    #[test]
    fn value_iteration_matches_the_closed_form() {
        let g = 0.9;
        let m = hand_model(g);
        let mut p = Planner::new(2, 2, 0.0);
        let stats = p.solve(&m, 1e-12, 10_000);
        assert!(stats.residual < 1e-12);
        let want = closed_form(g);
        for s in 0..2 {
            for a in 0..2 {
                assert!((p.q(s, a) - want[s as usize][a as usize]).abs() < 1e-6, "Q({s},{a}) = {} want {}", p.q(s, a), want[s as usize][a as usize]);
            }
        }
    }

    #[test]
    fn incremental_sweeping_converges_to_the_same_values() {
        let g = 0.9;
        let m = hand_model(g);
        let mut p = Planner::new(2, 2, 0.0);
        for _ in 0..2000 {
            for key in 0..4 {
                p.update(&m, key, 8, 0.0);
            }
        }
        let want = closed_form(g);
        for s in 0..2 {
            for a in 0..2 {
                assert!((p.q(s, a) - want[s as usize][a as usize]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn semi_mdp_discounting_uses_gamma_to_the_tau() {
        // One macro action lasting 3 frames from state 0 to state 1, which ends with reward 1.
        let g = 0.5;
        let mut m = ForwardModel::new(2, 1);
        m.learn(&Experience { state: 0, action: 0, reward: 0.0, next: Some(1), tau: 3 }, g);
        m.learn(&Experience { state: 1, action: 0, reward: 1.0, next: None, tau: 1 }, g);
        let mut p = Planner::new(2, 1, 0.0);
        p.solve(&m, 1e-12, 100);
        assert!((p.q(0, 0) - 0.125).abs() < 1e-12);
    }
}
