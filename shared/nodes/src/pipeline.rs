//! The whole lockstep pipeline in one process with no IPC: the same node types as the
//! multi-process main job (`launch/sim.toml`: the sim drawing the interceptor's cameras, a
//! renderer drawing the passer's, perception, passer, interceptor) wired over memory by
//! [`rivals_node::local::Local`]. A lockstep multi-process run and an in-process run of the same
//! config and seed give the same trials and the same agent digests (checked by
//! `tests/tests/pipeline.rs`); the benchmark `benches/benches/pipeline.rs` uses it as the floor.

use rivals_contract::{Agent, Outcome};
use rivals_node::local::Local;
use rivals_node::{NodeError, Settings};
use rivals_policy::{Brain, TrialRecord};
use rivals_vision::SceneConfig;

use crate::agent::AgentNode;
use crate::perception::PerceptionNode;
use crate::render::RenderNode;
use crate::sim::{SimNode, SimOptions};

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
    graph: Local,
    sim: usize,
    agents: [usize; 2],
}

impl Pipeline {
    /// A pipeline over `cfg` with the world seeded by `seed` (the run's seed, as the sim uses
    /// it), driven by the two brains, trials without end (run them with [`Pipeline::run_trial`]).
    pub fn new(cfg: SceneConfig, seed: u64, passer: Brain, interceptor: Brain) -> Result<Pipeline, NodeError> {
        Pipeline::with_trials(cfg, seed, u32::MAX, passer, interceptor)
    }

    /// A pipeline of a run of `trials` trials, as `rivals launch` with `run.trials = trials`:
    /// after the last one the sim ends the run instead of starting another trial.
    pub fn with_trials(cfg: SceneConfig, seed: u64, trials: u32, passer: Brain, interceptor: Brain) -> Result<Pipeline, NodeError> {
        Pipeline::with_command_delay(cfg, seed, trials, 0, passer, interceptor)
    }

    /// As [`Pipeline::with_trials`], with the commands coming `command_delay` frames late to the
    /// world (`run.command_delay`, see [`Settings::command_delay`]).
    pub fn with_command_delay(cfg: SceneConfig, seed: u64, trials: u32, command_delay: u32, passer: Brain, interceptor: Brain) -> Result<Pipeline, NodeError> {
        rivals_node::settings::check_command_delay(command_delay, &rivals_node::ClockMode::Lockstep).map_err(NodeError::logic)?;
        if passer.agent() != Agent::Passer || interceptor.agent() != Agent::Interceptor {
            return Err(NodeError::logic("the brains must be the passer's and the interceptor's, in that order"));
        }
        cfg.validate().map_err(NodeError::logic)?;
        let settings = Settings { run_id: "in-process".into(), seed, trials, command_delay, ..Settings::default() };
        let mut graph = Local::new(settings);
        let sim = graph.add(SimNode::new(cfg.clone(), SimOptions { render: vec![Agent::Interceptor], ..SimOptions::default() }))?;
        graph.add(RenderNode::new(cfg.clone(), &[Agent::Passer])?)?;
        graph.add(PerceptionNode::new(cfg))?;
        let agents = [graph.add(AgentNode::with_brain(passer))?, graph.add(AgentNode::with_brain(interceptor))?];
        Ok(Pipeline { graph, sim, agents })
    }

    fn agent(&self, i: usize) -> &AgentNode {
        self.graph.node::<AgentNode>(self.agents[i]).expect("the pipeline's agent nodes")
    }

    /// One agent's brain (0 passer, 1 interceptor).
    pub fn brain(&self, i: usize) -> &Brain {
        self.agent(i).brain().expect("built with a brain")
    }

    /// Both brains (passer, interceptor).
    pub fn brains(&self) -> [&Brain; 2] {
        [self.brain(0), self.brain(1)]
    }

    /// One brain, to change its modes.
    pub fn brain_mut(&mut self, i: usize) -> &mut Brain {
        self.graph.node_mut::<AgentNode>(self.agents[i]).and_then(AgentNode::brain_mut).expect("built with a brain")
    }

    fn sim(&self) -> &SimNode {
        self.graph.node::<SimNode>(self.sim).expect("the pipeline's sim node")
    }

    /// Frames run so far.
    pub fn frames(&self) -> u64 {
        self.sim().frames()
    }

    /// Each node's name and step time so far (sim, render, perception, passer, interceptor): the floor's
    /// compute per stage.
    pub fn step_times(&self) -> Vec<(String, rivals_node::local::StepTime)> {
        self.graph.step_times()
    }

    /// Runs one trial to its end.
    pub fn run_trial(&mut self) -> Result<Trial, NodeError> {
        let done = self.sim().trials_done();
        while self.sim().trials_done() == done {
            self.graph.run_steps(1)?;
        }
        let (outcome, frames) = self.sim().last_outcome().ok_or_else(|| NodeError::logic("a trial ended without an outcome"))?;
        let record = |i| self.brain(i).last_record().cloned().ok_or_else(|| NodeError::logic("an agent has no record of the trial"));
        let records = [record(0)?, record(1)?];
        Ok(Trial { outcome, frames, records })
    }
}
