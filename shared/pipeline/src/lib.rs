//! The pipeline of a lockstep run called in one process, in the order the processes run it:
//! the world renders each agent's front and omni frame, perception turns them into percepts,
//! each agent's [`Brain`] answers with a command, the world steps on both commands.
//!
//! Nothing is shared with the runtime but the libraries, so a lockstep multi-process run and
//! an in-process run of the same config and seed give the same trials and the same agent
//! digests (checked by `tests/tests/pipeline.rs`). The benchmark `benches/benches/pipeline.rs`
//! uses it as the speed floor.

use rivals_contract::{Agent, Command, Outcome};
use rivals_policy::{Brain, TrialRecord};
use rivals_vision::{Features, SceneConfig, render_front, render_omni, scene, to_percept};
use rivals_world::{Robot, World};

/// One finished trial: its outcome and both agents' records.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Wire outcome.
    pub outcome: Outcome,
    /// Frames the trial lasted.
    pub frames: u32,
    /// Passer's and interceptor's records.
    pub records: [TrialRecord; 2],
}

/// The in-process pipeline.
pub struct Pipeline {
    cfg: SceneConfig,
    world: World,
    brains: [Brain; 2],
    front: Vec<u8>,
    omni: Vec<u8>,
    frames: u64,
}

fn robot(a: Agent) -> Robot {
    match a {
        Agent::Passer => Robot::Passer,
        Agent::Interceptor => Robot::Interceptor,
    }
}

fn velocity(c: &Command) -> [f64; 3] {
    [c.vx as f64, c.vy as f64, c.w as f64]
}

impl Pipeline {
    /// A pipeline over `cfg` with the world seeded by `seed` (the run's seed, as the sim uses it).
    pub fn new(cfg: SceneConfig, seed: u64, passer: Brain, interceptor: Brain) -> Result<Pipeline, String> {
        if passer.agent() != Agent::Passer || interceptor.agent() != Agent::Interceptor {
            return Err("the brains must be the passer's and the interceptor's, in that order".into());
        }
        let world = World::new(cfg.world.clone(), seed)?;
        let front = vec![0; cfg.cameras.front.width as usize * cfg.cameras.front.height as usize * 3];
        let omni = vec![0; cfg.cameras.omni.size as usize * cfg.cameras.omni.size as usize * 3];
        Ok(Pipeline { cfg, world, brains: [passer, interceptor], front, omni, frames: 0 })
    }

    /// Both brains (passer, interceptor).
    pub fn brains(&self) -> &[Brain; 2] {
        &self.brains
    }

    /// Both brains, to change their modes.
    pub fn brains_mut(&mut self) -> &mut [Brain; 2] {
        &mut self.brains
    }

    /// Frames run so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// One agent's command for the current frame: render, perceive, decide.
    fn command(&mut self, i: usize) -> Result<Command, String> {
        let agent = Agent::ALL[i];
        let seen = scene(&self.world, robot(agent));
        render_front(&self.cfg.cameras.front, &seen, &mut self.front);
        render_omni(&self.cfg.cameras.omni, &seen, &mut self.omni);
        let features = Features::from_images(robot(agent), &self.cfg.cameras, &self.front, &self.omni);
        let percept = to_percept(agent, self.world.trial(), self.world.frame(), &features);
        self.brains[i].command(&percept)
    }

    /// Runs one trial to its end.
    pub fn run_trial(&mut self) -> Result<Trial, String> {
        self.world.start_trial();
        let trial = self.world.trial();
        for b in &mut self.brains {
            b.start_trial(trial);
        }
        loop {
            let passer = self.command(0)?;
            let interceptor = self.command(1)?;
            let result = self.world.step(velocity(&passer), velocity(&interceptor));
            self.frames += 1;
            if let Some(o) = result.outcome {
                let outcome = match o {
                    rivals_world::Outcome::PasserSuccess { .. } => Outcome::PasserSuccess,
                    rivals_world::Outcome::InterceptorSuccess => Outcome::InterceptorSuccess,
                    rivals_world::Outcome::Draw => Outcome::Draw,
                };
                let records = [self.brains[0].end_trial(outcome as u8)?, self.brains[1].end_trial(outcome as u8)?];
                return Ok(Trial { outcome, frames: self.world.frame(), records });
            }
        }
    }
}
