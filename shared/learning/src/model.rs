//! The forward model of one module: sparse experience counts `N(s,a,s')` with reward and
//! discount sums, giving `P(s'|s,a) = N(s,a,s') / N(s,a)` and `R(s,a,s')` = mean reward.

use serde::{Deserialize, Serialize};

use crate::LearningError;
use crate::config::Prior;

/// Successor index meaning "the trial ended" (no future value).
pub const TERMINAL: u32 = u32::MAX;

const NO_PAIR: u32 = u32::MAX;

/// One observed successor of a state-action pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Successor state, or [`TERMINAL`].
    pub next: u32,
    /// `N(s,a,s')`.
    pub count: u32,
    /// Sum of the rewards observed on this transition.
    pub reward_sum: f64,
    /// Sum of `gamma^tau` over the observations (tau = frames the action lasted).
    pub discount_sum: f64,
}

/// All experience of one state-action pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pair {
    /// `s * n_actions + a`.
    pub key: u32,
    /// `N(s,a)`.
    pub total: u32,
    /// Observed successors.
    pub outcomes: Vec<Outcome>,
}

/// One experience: in `state` the agent took `action`, received `reward` (the semi-MDP's: the
/// reward of frame `k` of the action weighted `gamma^k`, summed over its `tau` frames) and,
/// `tau` frames later, reached `next` (`None`: the trial ended).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Experience {
    /// State before the action.
    pub state: u32,
    /// Action taken.
    pub action: u32,
    /// Reward received.
    pub reward: f64,
    /// State reached, `None` at the end of a trial.
    pub next: Option<u32>,
    /// Frames the action lasted (1 for primitive actions).
    pub tau: u32,
}

/// A sparse forward model over `n_states x n_actions`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForwardModel {
    n_states: u32,
    n_actions: u32,
    pairs: Vec<Pair>,
    /// `key -> index in pairs`, dense. Rebuilt after deserialisation.
    #[serde(skip)]
    index: Vec<u32>,
    /// `state -> keys of the pairs that reached it`, in discovery order (which fixes the sweep
    /// order, so it is saved rather than rebuilt).
    predecessors: Vec<Vec<u32>>,
    experiences: u64,
}

impl ForwardModel {
    /// An empty model.
    pub fn new(n_states: u32, n_actions: u32) -> Self {
        let mut m = ForwardModel { n_states, n_actions, pairs: Vec::new(), index: Vec::new(), predecessors: vec![Vec::new(); n_states as usize], experiences: 0 };
        m.rebuild_indices();
        m
    }

    /// Rebuilds the dense pair index (after deserialisation).
    pub fn rebuild_indices(&mut self) {
        self.index = vec![NO_PAIR; self.n_states as usize * self.n_actions as usize];
        for (i, p) in self.pairs.iter().enumerate() {
            self.index[p.key as usize] = i as u32;
        }
    }

    /// Checks the internal consistency of a deserialised model.
    pub fn validate(&self) -> Result<(), LearningError> {
        let n_keys = self.n_states as u64 * self.n_actions as u64;
        if self.predecessors.len() != self.n_states as usize {
            return Err(LearningError::Inconsistent("predecessor table does not match the state count".into()));
        }
        for p in &self.pairs {
            let outcomes: u64 = p.outcomes.iter().map(|o| o.count as u64).sum();
            if p.key as u64 >= n_keys || outcomes != p.total as u64 {
                return Err(LearningError::Inconsistent(format!("pair {}", p.key)));
            }
            if p.outcomes.iter().any(|o| o.next != TERMINAL && o.next >= self.n_states) {
                return Err(LearningError::Inconsistent(format!("pair {} has a successor out of range", p.key)));
            }
        }
        if self.predecessors.iter().flatten().any(|k| *k as u64 >= n_keys) {
            return Err(LearningError::Inconsistent("predecessor key out of range".into()));
        }
        Ok(())
    }

    /// Number of states.
    pub fn n_states(&self) -> u32 {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> u32 {
        self.n_actions
    }

    /// Experiences learnt so far.
    pub fn experiences(&self) -> u64 {
        self.experiences
    }

    /// Every pair tried so far.
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// Key of `(state, action)`.
    pub fn key(&self, state: u32, action: u32) -> u32 {
        state * self.n_actions + action
    }

    /// The pair `(state, action)` if it was tried.
    pub fn pair(&self, state: u32, action: u32) -> Option<&Pair> {
        self.pair_by_key(self.key(state, action))
    }

    /// The pair with this key, if tried.
    pub fn pair_by_key(&self, key: u32) -> Option<&Pair> {
        match self.index[key as usize] {
            NO_PAIR => None,
            i => Some(&self.pairs[i as usize]),
        }
    }

    /// Keys of the pairs that have led to `state`.
    pub fn predecessors(&self, state: u32) -> &[u32] {
        &self.predecessors[state as usize]
    }

    /// Checks that an experience fits the model's spaces.
    pub fn check(&self, e: &Experience) -> Result<(), LearningError> {
        if e.state >= self.n_states || e.next.is_some_and(|n| n >= self.n_states) {
            return Err(LearningError::OutOfRange(format!("state out of range 0..{}: {e:?}", self.n_states)));
        }
        if e.action >= self.n_actions {
            return Err(LearningError::OutOfRange(format!("action out of range 0..{}: {e:?}", self.n_actions)));
        }
        if e.tau == 0 {
            return Err(LearningError::OutOfRange(format!("tau must be >= 1: {e:?}")));
        }
        Ok(())
    }

    /// Adds one experience. Returns the key of the updated pair.
    pub fn learn(&mut self, e: &Experience, gamma: f64) -> u32 {
        debug_assert!(self.check(e).is_ok());
        let key = self.key(e.state, e.action);
        let next = e.next.unwrap_or(TERMINAL);
        let idx = match self.index[key as usize] {
            NO_PAIR => {
                self.index[key as usize] = self.pairs.len() as u32;
                self.pairs.push(Pair { key, total: 0, outcomes: Vec::with_capacity(2) });
                self.pairs.len() - 1
            }
            i => i as usize,
        };
        let pair = &mut self.pairs[idx];
        pair.total += 1;
        let discount = gamma.powi(e.tau as i32);
        match pair.outcomes.iter_mut().find(|o| o.next == next) {
            Some(o) => {
                o.count += 1;
                o.reward_sum += e.reward;
                o.discount_sum += discount;
            }
            None => {
                pair.outcomes.push(Outcome { next, count: 1, reward_sum: e.reward, discount_sum: discount });
                if next != TERMINAL {
                    self.predecessors[next as usize].push(key);
                }
            }
        }
        self.experiences += 1;
        key
    }

    /// `P(s'|s,a)` from the counts (0 for an untried pair or unseen successor).
    pub fn probability(&self, state: u32, action: u32, next: Option<u32>) -> f64 {
        let next = next.unwrap_or(TERMINAL);
        match self.pair(state, action) {
            None => 0.0,
            Some(p) => p.outcomes.iter().find(|o| o.next == next).map_or(0.0, |o| o.count as f64 / p.total as f64),
        }
    }

    /// `R(s,a,s')`: the mean reward observed on the transition (0 if never observed).
    pub fn reward(&self, state: u32, action: u32, next: Option<u32>) -> f64 {
        let next = next.unwrap_or(TERMINAL);
        self.pair(state, action).and_then(|p| p.outcomes.iter().find(|o| o.next == next)).map_or(0.0, |o| o.reward_sum / o.count as f64)
    }

    /// The probability this model gives to an observed transition, for the reliability gate:
    /// the counts smoothed by the [`Prior`] (see its fields), so an unseen transition gets a
    /// small, non-zero probability.
    pub fn prediction(&self, state: u32, action: u32, next: Option<u32>, prior: &Prior) -> f64 {
        let next = next.unwrap_or(TERMINAL);
        match self.pair(state, action) {
            None => prior.unseen,
            Some(p) => {
                let c = prior.pseudo_count;
                let n = p.outcomes.iter().find(|o| o.next == next).map_or(0.0, |o| o.count as f64);
                let prior_mass = if n == 0.0 { c * prior.unseen } else { 0.0 };
                (n + prior_mass) / (p.total as f64 + c)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp(s: u32, a: u32, r: f64, n: Option<u32>) -> Experience {
        Experience { state: s, action: a, reward: r, next: n, tau: 1 }
    }

    #[test]
    fn rows_sum_to_one_and_rewards_are_means() {
        let mut m = ForwardModel::new(4, 2);
        let data = [(0, 1, 1.0, Some(1)), (0, 1, 3.0, Some(1)), (0, 1, -2.0, Some(2)), (0, 1, 0.5, None), (3, 0, 1.0, Some(0))];
        for (s, a, r, n) in data {
            m.learn(&exp(s, a, r, n), 0.9);
        }
        let row: f64 = [Some(0), Some(1), Some(2), Some(3), None].iter().map(|n| m.probability(0, 1, *n)).sum();
        assert!((row - 1.0).abs() < 1e-12);
        for p in m.pairs() {
            let sum: f64 = p.outcomes.iter().map(|o| o.count as f64 / p.total as f64).sum();
            assert!((sum - 1.0).abs() < 1e-12);
        }
        assert_eq!(m.probability(0, 1, Some(1)), 0.5);
        assert_eq!(m.reward(0, 1, Some(1)), 2.0);
        assert_eq!(m.reward(0, 1, Some(2)), -2.0);
        assert_eq!(m.reward(0, 1, None), 0.5);
        assert_eq!(m.probability(2, 0, Some(1)), 0.0);
        assert_eq!(m.predecessors(1), &[m.key(0, 1)]);
        assert_eq!(m.experiences(), 5);
    }

    #[test]
    fn prediction_uses_the_prior() {
        let prior = Prior { unseen: 0.1, pseudo_count: 1.0 };
        let mut m = ForwardModel::new(3, 1);
        assert_eq!(m.prediction(0, 0, Some(1), &prior), 0.1);
        for _ in 0..3 {
            m.learn(&exp(0, 0, 0.0, Some(1)), 0.9);
        }
        assert!((m.prediction(0, 0, Some(1), &prior) - 3.0 / 4.0).abs() < 1e-12);
        assert!((m.prediction(0, 0, Some(2), &prior) - 0.1 / 4.0).abs() < 1e-12);
    }

    #[test]
    fn macro_discount_is_accumulated() {
        let mut m = ForwardModel::new(2, 1);
        m.learn(&Experience { state: 0, action: 0, reward: 1.0, next: Some(1), tau: 3 }, 0.5);
        assert_eq!(m.pair(0, 0).unwrap().outcomes[0].discount_sum, 0.125);
    }

    #[test]
    fn indices_rebuild_after_serde() {
        let mut m = ForwardModel::new(5, 3);
        m.learn(&exp(4, 2, 1.0, Some(3)), 0.9);
        let bytes = postcard::to_allocvec(&m).unwrap();
        let mut back: ForwardModel = postcard::from_bytes(&bytes).unwrap();
        back.rebuild_indices();
        assert_eq!(back, m);
        assert_eq!(back.probability(4, 2, Some(3)), 1.0);
    }
}
