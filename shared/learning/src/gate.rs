//! The reliability gate.
//!
//! * **Execution time**: `g_exec_i = prod_{t=-T+1..0} exp(lambda p_i(t))` over the last T steps;
//!   the argmax module acts and is then held for H steps before another may take over.
//! * **Update time**: `g_update_i = prod_{t'=t-T..t+T} exp(lambda p_i(t'))`; because it looks T
//!   steps ahead, the experience of step t waits in a delay buffer and is assigned at step t+T.
//!
//! Windows are cut at trial boundaries: at a trial's start the past part holds fewer than T
//! steps, at its end ([`DelayBuffer::flush`]) the future part does; the product runs over the
//! steps that exist. Reliabilities are kept as logs (`lambda * sum p`), which orders modules
//! exactly like the products and cannot overflow. Ties go to the lowest module index or to a
//! random one among the tied ([`crate::config::Ties`]).
//!
//! A module created while steps are in a window joins those steps with the score an empty
//! module gives every transition (the prior's `unseen`), through `add_module`.

use std::collections::VecDeque;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::Ties;
use crate::model::Experience;

/// Execution-time gate: who acts, with hysteresis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExecutionGate {
    window: usize,
    hold: usize,
    lambda: f64,
    history: VecDeque<Vec<f64>>,
    selected: Option<usize>,
    hold_left: usize,
}

impl ExecutionGate {
    /// A gate over windows of `window` steps, holding a choice for `hold` steps.
    pub fn new(window: usize, hold: usize, lambda: f64) -> Self {
        ExecutionGate { window, hold, lambda, history: VecDeque::new(), selected: None, hold_left: 0 }
    }

    /// Records `p_i(t)`, the probability each module gave to the transition just observed.
    pub fn record(&mut self, p: &[f64]) {
        self.history.push_back(p.to_vec());
        while self.history.len() > self.window {
            self.history.pop_front();
        }
    }

    /// A module was created: the steps in the window get `score` for it (what it would have
    /// predicted then, empty).
    pub fn add_module(&mut self, score: f64) {
        for p in &mut self.history {
            p.push(score);
        }
    }

    /// `log g_exec_i = lambda * sum p_i(t)` over the window, for `n` modules.
    pub fn log_reliabilities(&self, n: usize) -> Vec<f64> {
        let mut g = vec![0.0; n];
        for p in &self.history {
            for (i, gi) in g.iter_mut().enumerate() {
                *gi += self.lambda * p.get(i).copied().unwrap_or(0.0);
            }
        }
        g
    }

    /// The module that acts this step, among `usable` (at least one must be true).
    ///
    /// With an empty window (trial start, before the first transition), the module selected last
    /// keeps acting, without a hold; with no earlier choice, the lowest usable index acts.
    pub fn select(&mut self, usable: &[bool]) -> usize {
        self.select_by(usable, argmax_masked)
    }

    /// As [`ExecutionGate::select`], with `pick(log_reliabilities, usable)` choosing among the
    /// modules when the window decides (e.g. [`argmax_ties`] with random tie-breaking).
    pub fn select_by(&mut self, usable: &[bool], pick: impl FnOnce(&[f64], &[bool]) -> usize) -> usize {
        if self.history.is_empty() {
            return match self.selected {
                Some(s) if usable.get(s).copied().unwrap_or(false) => s,
                _ => usable.iter().position(|u| *u).unwrap_or(0),
            };
        }
        if let Some(s) = self.selected
            && self.hold_left > 0
            && usable.get(s).copied().unwrap_or(false)
        {
            self.hold_left -= 1;
            return s;
        }
        let g = self.log_reliabilities(usable.len());
        let best = pick(&g, usable);
        if self.selected != Some(best) {
            self.selected = Some(best);
            // This step is the first of the H steps the new choice is held.
            self.hold_left = self.hold.saturating_sub(1);
        }
        best
    }

    /// The module currently selected.
    pub fn selected(&self) -> Option<usize> {
        self.selected
    }

    /// Starts a new trial: the window restarts empty and the hold ends; the last choice is kept
    /// as the default until the first transition of the trial.
    pub fn reset(&mut self) {
        self.history.clear();
        self.hold_left = 0;
    }
}

/// Index of the largest value among those allowed; ties go to the lowest index.
pub fn argmax_masked(values: &[f64], allowed: &[bool]) -> usize {
    let mut best = None;
    for (i, &v) in values.iter().enumerate() {
        if !allowed.get(i).copied().unwrap_or(false) {
            continue;
        }
        match best {
            Some((_, bv)) if v <= bv => {}
            _ => best = Some((i, v)),
        }
    }
    best.map(|(i, _)| i).unwrap_or(0)
}

/// Index of the largest value among those allowed, ties broken by `ties` (a random one draws
/// from `rng`, and only when there is a tie).
pub fn argmax_ties(values: &[f64], allowed: &[bool], ties: Ties, rng: &mut impl Rng) -> usize {
    let best = argmax_masked(values, allowed);
    if ties == Ties::Lowest {
        return best;
    }
    let tied: Vec<usize> = (0..values.len()).filter(|&i| allowed.get(i).copied().unwrap_or(false) && values[i] == values[best]).collect();
    if tied.len() > 1 { tied[rng.random_range(0..tied.len())] } else { best }
}

/// An experience waiting for its update-time window to complete.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    /// The experience of step t.
    pub experience: Experience,
    /// `p_i(t)` per module at the time it was observed.
    pub p: Vec<f64>,
    /// Step number (for tests and diagnostics).
    pub step: u64,
}

/// An experience whose window is complete, with the window's sums.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignable {
    /// The experience.
    pub experience: Experience,
    /// Its step number.
    pub step: u64,
    /// `sum p_i(t')` over the (possibly shortened) window, per module.
    pub p_sum: Vec<f64>,
    /// Steps in the window.
    pub window_len: usize,
}

/// The T-step delay buffer of the update-time reliability.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DelayBuffer {
    window: usize,
    past: VecDeque<Vec<f64>>,
    pending: VecDeque<Pending>,
}

impl DelayBuffer {
    /// A buffer for windows `t-T..t+T`.
    pub fn new(window: usize) -> Self {
        DelayBuffer { window, past: VecDeque::new(), pending: VecDeque::new() }
    }

    /// Adds the experience of `step`; returns the experience whose window just completed
    /// (that of `step - T`), if any.
    pub fn push(&mut self, pending: Pending) -> Option<Assignable> {
        self.pending.push_back(pending);
        if self.pending.len() > self.window { Some(self.pop_oldest()) } else { None }
    }

    fn pop_oldest(&mut self) -> Assignable {
        let n = self.past.iter().chain(self.pending.iter().map(|x| &x.p)).map(Vec::len).max().unwrap_or(0);
        let mut p_sum = vec![0.0; n];
        let mut window_len = 0;
        let future = self.pending.iter().take(self.window + 1);
        for p in self.past.iter().chain(future.map(|x| &x.p)) {
            for (i, s) in p_sum.iter_mut().enumerate() {
                *s += p.get(i).copied().unwrap_or(0.0);
            }
            window_len += 1;
        }
        let oldest = self.pending.pop_front().expect("pop_oldest on a non-empty buffer");
        self.past.push_back(oldest.p.clone());
        while self.past.len() > self.window {
            self.past.pop_front();
        }
        Assignable { experience: oldest.experience, step: oldest.step, p_sum, window_len }
    }

    /// A module was created: every step in the buffer (past and waiting) gets `score` for it,
    /// what it would have predicted then, empty.
    pub fn add_module(&mut self, score: f64) {
        for p in self.past.iter_mut().chain(self.pending.iter_mut().map(|x| &mut x.p)) {
            p.push(score);
        }
    }

    /// Ends a trial: assigns every waiting experience with the future that exists, then empties.
    pub fn flush(&mut self) -> Vec<Assignable> {
        let mut out = Vec::with_capacity(self.pending.len());
        while !self.pending.is_empty() {
            out.push(self.pop_oldest());
        }
        self.past.clear();
        out
    }

    /// Experiences waiting.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// True if nothing waits.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exec_reliability_is_the_product_formula() {
        let lambda = 2.0;
        let mut g = ExecutionGate::new(3, 1, lambda);
        let ps = [[0.1, 0.9], [0.5, 0.2], [0.3, 0.3], [0.7, 0.0]];
        for p in &ps {
            g.record(p);
        }
        let log = g.log_reliabilities(2);
        for i in 0..2 {
            let product: f64 = ps[1..].iter().map(|p| (lambda * p[i]).exp()).product();
            assert!((log[i].exp() - product).abs() < 1e-12, "module {i}");
        }
    }

    #[test]
    fn a_choice_is_held_exactly_h_steps() {
        let h = 4;
        let mut g = ExecutionGate::new(1, h, 1.0);
        let usable = [true, true];
        g.record(&[1.0, 0.0]);
        assert_eq!(g.select(&usable), 0);
        // Module 1 becomes far better at once; module 0 must still act for the rest of its H steps.
        let mut chosen = Vec::new();
        for _ in 0..10 {
            g.record(&[0.0, 1.0]);
            chosen.push(g.select(&usable));
        }
        assert_eq!(chosen, vec![0, 0, 0, 1, 1, 1, 1, 1, 1, 1], "0 held for steps 0..H, then 1");
        // After the switch, module 1 is held H steps even if 0 gets better again.
        let mut after = Vec::new();
        for _ in 0..6 {
            g.record(&[1.0, 0.0]);
            after.push(g.select(&usable));
        }
        assert_eq!(after, vec![0, 0, 0, 0, 0, 0], "1 was selected long ago; hold expired");
    }

    #[test]
    fn the_hold_counts_from_the_switch() {
        let h = 3;
        let mut g = ExecutionGate::new(1, h, 1.0);
        let usable = [true, true];
        g.record(&[0.0, 1.0]);
        assert_eq!(g.select(&usable), 1); // step 0: switch to 1, held steps 0, 1, 2
        let mut seq = Vec::new();
        for _ in 0..4 {
            g.record(&[1.0, 0.0]);
            seq.push(g.select(&usable));
        }
        assert_eq!(seq, vec![1, 1, 0, 0]);
    }

    #[test]
    fn unusable_modules_are_never_selected() {
        let mut g = ExecutionGate::new(2, 1, 1.0);
        g.record(&[0.0, 1.0]);
        assert_eq!(g.select(&[true, false]), 0);
    }

    fn pending(step: u64, p: Vec<f64>) -> Pending {
        Pending { experience: Experience { state: 0, action: 0, reward: 0.0, next: Some(0), tau: 1 }, p, step }
    }

    #[test]
    fn the_delay_buffer_assigns_step_t_only_after_t_plus_t() {
        let t = 3;
        let mut b = DelayBuffer::new(t);
        let mut assigned = Vec::new();
        for step in 0..10u64 {
            if let Some(a) = b.push(pending(step, vec![step as f64])) {
                assigned.push((step, a.step, a.window_len, a.p_sum[0]));
            }
        }
        // Step s is assigned when step s + T arrives.
        for &(now, s, _, _) in &assigned {
            assert_eq!(now, s + t as u64);
        }
        // Step 0: window 0..=3 (no past) -> 4 steps, sum 0+1+2+3.
        assert_eq!(assigned[0], (3, 0, 4, 6.0));
        // Step 4: window 1..=7 -> 7 steps, sum 28.
        assert_eq!(assigned[4], (7, 4, 7, 28.0));
        // Trial end: the rest are assigned with a shortened future.
        let rest = b.flush();
        assert_eq!(rest.iter().map(|a| a.step).collect::<Vec<_>>(), vec![7, 8, 9]);
        assert_eq!(rest[2].window_len, 4, "step 9: past 6, 7, 8 plus itself");
        assert!(b.is_empty());
    }

    #[test]
    fn ties_go_to_the_lowest_index_or_to_any_tied_module_at_random() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (values, allowed) = ([0.5, 0.5, 0.1, 0.5], [true, true, true, false]);
        assert_eq!(argmax_ties(&values, &allowed, Ties::Lowest, &mut rng), 0);
        let mut seen = [0; 4];
        for _ in 0..200 {
            seen[argmax_ties(&values, &allowed, Ties::Random, &mut rng)] += 1;
        }
        assert!(seen[0] > 50 && seen[1] > 50, "both tied modules win sometimes: {seen:?}");
        assert_eq!((seen[2], seen[3]), (0, 0), "a lower value and a masked module never win");
        // Without a tie the random rule is the plain argmax.
        assert_eq!(argmax_ties(&[0.1, 0.7], &[true, true], Ties::Random, &mut rng), 1);
    }

    #[test]
    fn a_module_created_mid_window_scores_the_earlier_steps_as_an_empty_module() {
        let mut b = DelayBuffer::new(2);
        for step in 0..3 {
            b.push(pending(step, vec![0.9]));
        }
        b.add_module(0.05);
        let a = b.push(pending(3, vec![0.9, 0.4])).expect("step 1's window is complete");
        assert_eq!(a.step, 1);
        // Window 0..=3: steps 0-2 scored 0.05 for the new module, step 3 0.4.
        assert_eq!(a.window_len, 4);
        assert!((a.p_sum[1] - (3.0 * 0.05 + 0.4)).abs() < 1e-12, "{:?}", a.p_sum);
        let mut g = ExecutionGate::new(3, 1, 1.0);
        g.record(&[0.9]);
        g.add_module(0.05);
        g.record(&[0.9, 0.4]);
        assert!((g.log_reliabilities(2)[1] - 0.45).abs() < 1e-12);
    }
}
