//! Action selection: greedy with random tie-breaking, epsilon-greedy or softmax.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::Exploration;

/// Picks an action from a row of Q values. `explore = false` is greedy (evaluation).
pub fn select_action(q: &[f64], rule: &Exploration, explore: bool, rng: &mut ChaCha8Rng) -> usize {
    if explore {
        match *rule {
            Exploration::EpsilonGreedy { epsilon } => {
                if rng.random::<f64>() < epsilon {
                    return rng.random_range(0..q.len());
                }
            }
            Exploration::Softmax { temperature } => {
                let max = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let weights: Vec<f64> = q.iter().map(|v| ((v - max) / temperature).exp()).collect();
                let total: f64 = weights.iter().sum();
                let mut x = rng.random::<f64>() * total;
                for (i, w) in weights.iter().enumerate() {
                    if x < *w {
                        return i;
                    }
                    x -= w;
                }
                return q.len() - 1;
            }
        }
    }
    greedy(q, rng)
}

/// An action of maximal Q; ties are broken uniformly at random (deterministic for the RNG state).
pub fn greedy(q: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let max = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ties = q.iter().filter(|v| **v == max).count();
    let mut pick = if ties > 1 { rng.random_range(0..ties) } else { 0 };
    for (i, v) in q.iter().enumerate() {
        if *v == max {
            if pick == 0 {
                return i;
            }
            pick -= 1;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn greedy_picks_the_best_and_spreads_ties() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(greedy(&[0.0, 2.0, 1.0], &mut rng), 1);
        let mut seen = [0; 3];
        for _ in 0..300 {
            seen[greedy(&[1.0, 1.0, 0.0], &mut rng)] += 1;
        }
        assert!(seen[0] > 100 && seen[1] > 100 && seen[2] == 0, "{seen:?}");
    }

    #[test]
    fn epsilon_zero_is_greedy_and_softmax_prefers_high_q() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let rule = Exploration::EpsilonGreedy { epsilon: 0.0 };
        assert!((0..100).all(|_| select_action(&[0.0, 1.0], &rule, true, &mut rng) == 1));
        let rule = Exploration::Softmax { temperature: 0.1 };
        let high = (0..1000).filter(|_| select_action(&[0.0, 1.0], &rule, true, &mut rng) == 1).count();
        assert!(high > 990, "{high}");
    }
}
