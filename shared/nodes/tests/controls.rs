//! The macro actions' controls, end to end in the in-process pipeline (rendering and
//! perception included): an aimed pass reaches the open receiver, a blocked one is intercepted.

use rivals_contract::{Agent, Outcome};
use rivals_nodes::Pipeline;
use rivals_policy::{Brain, Policy};
use rivals_vision::SceneConfig;

fn play(passer: Policy, interceptor: Policy, trials: u32) -> [u32; 4] {
    let p = Brain::new(Agent::Passer, passer, None, 1).unwrap();
    let i = Brain::new(Agent::Interceptor, interceptor, None, 2).unwrap();
    let mut pipe = Pipeline::new(SceneConfig::default(), 7, p, i).unwrap();
    let mut tally = [0; 4];
    for _ in 0..trials {
        tally[pipe.run_trial().unwrap().outcome as usize] += 1;
    }
    tally
}

#[test]
fn an_aimed_pass_reaches_the_open_receiver_and_a_blocked_one_is_intercepted() {
    let open = play(Policy::PassLeft, Policy::BlockRight, 20);
    assert!(open[Outcome::PasserSuccess as usize] >= 18, "pass left past a right block: {open:?}");
    let blocked = play(Policy::PassLeft, Policy::BlockLeft, 20);
    assert!(blocked[Outcome::InterceptorSuccess as usize] >= 18, "pass left into a left block: {blocked:?}");
    let other = play(Policy::PassRight, Policy::BlockLeft, 20);
    assert!(other[Outcome::PasserSuccess as usize] >= 18, "pass right past a left block: {other:?}");
}

#[test]
fn aiming_beats_kicking_whatever_is_in_front() {
    // `approach` aims only when a receiver happens to be in the centre sector behind the ball.
    let blind = play(Policy::Approach, Policy::Still, 20);
    let aimed = play(Policy::PassRandom, Policy::Still, 20);
    assert!(aimed[Outcome::PasserSuccess as usize] > blind[Outcome::PasserSuccess as usize] + 5, "aimed {aimed:?} vs blind {blind:?}");
}

#[test]
fn the_pipeline_is_a_pure_function_of_its_seed() {
    let run = |seed| {
        let p = Brain::new(Agent::Passer, Policy::PassRandom, None, seed).unwrap();
        let i = Brain::new(Agent::Interceptor, Policy::Random, None, seed + 1).unwrap();
        let mut pipe = Pipeline::new(SceneConfig::default(), seed, p, i).unwrap();
        let outcomes: Vec<_> = (0..6).map(|_| pipe.run_trial().unwrap().outcome).collect();
        (outcomes, pipe.brains().iter().map(|b| b.digest()).collect::<Vec<_>>())
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3).1, run(4).1);
}
