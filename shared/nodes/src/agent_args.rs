//! The agent process's arguments ([`AgentArgs`]): which robot, what drives it, and the learner's
//! settings. `rivals-agent` parses them and hands the node to the runner.

use std::path::PathBuf;

use clap::builder::PossibleValuesParser;
use rivals_contract::Agent;
use rivals_node::{Chain, NodeError};
use rivals_policy::{ActionSet, Policy};
use rivals_vision::SceneConfig;

use crate::agent::{AgentNode, AgentOptions};
use crate::perception::PerceptionNode;
use crate::render::RenderNode;

/// Everything `rivals-agent` takes besides the runner's arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct AgentArgs {
    /// Which robot this process drives: passer or interceptor.
    #[arg(long)]
    pub role: Agent,
    /// What drives it (`schedule`: right for trials 1-250, left for 251-500, random after;
    /// `alternate`: left for `--period` trials, then right, ...).
    #[arg(long, default_value = "learn", value_parser = PossibleValuesParser::new(Policy::NAMES))]
    pub policy: String,
    /// Action set of the learner (macro: ball-gazing macro actions; primitive: 27 velocities, passer only).
    #[arg(long, default_value = "macro", value_parser = PossibleValuesParser::new(ActionSet::NAMES))]
    pub actions: String,
    /// Largest number of learning modules (1 = monolithic).
    #[arg(long, default_value_t = 2)]
    pub modules: usize,
    /// Evaluation: freeze learning and exploration.
    #[arg(long)]
    pub eval: bool,
    /// Trials per side of `--policy alternate` (left first).
    #[arg(long, default_value_t = 10)]
    pub period: u32,
    /// Modules allowed to act, e.g. `0` or `0,1` (default: all).
    #[arg(long, value_delimiter = ',')]
    pub use_modules: Vec<usize>,
    /// Continue from this checkpoint.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Save a checkpoint every N trials (and always at the end), 0 = only at the end.
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u32,
    /// Longest a macro action lasts before it is re-chosen, frames.
    #[arg(long, default_value_t = 60)]
    pub max_macro_frames: u32,
    /// A learning setting KEY=VALUE over the defaults (repeatable), e.g.
    /// `min_acting_experiences=300`, `initial_modules=2`, `ties=random`, `prior.unseen=0.02`.
    #[arg(long, value_name = "KEY=VALUE")]
    pub learning: Vec<String>,
    /// A task setting KEY=VALUE (repeatable): `passer_draw_reward=-0.5`, `aimed_approach=false`.
    #[arg(long, value_name = "KEY=VALUE")]
    pub task: Vec<String>,
    /// Also write every decision to `$RIVALS_RUN_DIR/agents/<agent>.decisions.csv`.
    #[arg(long)]
    pub trace: bool,
    /// Also run this robot's perception in this process, before the agent at every step (a
    /// lane, [`rivals_node::Chain`]): its camera frames become percepts and commands with no
    /// switch to another process. The percepts are still published (recordable); the results
    /// are those of a separate `rivals-perception --agent <role>`.
    #[arg(long)]
    pub perceive: bool,
    /// With `--perceive`, in simulation: also draw this robot's simulated cameras from the
    /// ground truth in this process, before its perception (the robot's whole lane in one
    /// process: ground truth in, commands out; the frames are still published). Leave it out
    /// with real cameras or when the sim or a `rivals-render` draws them.
    #[arg(long, requires = "perceive")]
    pub render: bool,
    /// With `--perceive`: the scene file (the camera models must match the simulator's or the
    /// real cameras').
    #[arg(long, requires = "perceive")]
    pub scene: Option<PathBuf>,
}

/// A robot's perception and its agent in one process (`rivals-agent --perceive`).
pub type Lane = Chain<PerceptionNode, AgentNode>;

/// A robot's simulated cameras, perception and agent in one process (`rivals-agent --perceive
/// --render`).
pub type DrawnLane = Chain<RenderNode, Lane>;

impl AgentArgs {
    /// The lane these arguments describe (`--perceive`): this robot's perception, then its
    /// agent, as one node.
    pub fn lane(self) -> Result<Lane, NodeError> {
        let cfg = self.scene()?;
        self.lane_in(cfg)
    }

    /// The lane with its cameras drawn in it (`--perceive --render`): this robot's renderer,
    /// then its perception, then its agent, as one node.
    pub fn drawn_lane(self) -> Result<DrawnLane, NodeError> {
        let cfg = self.scene()?;
        let render = RenderNode::new(cfg.clone(), &[self.role])?;
        Chain::new(self.lane_name(), render, self.lane_in(cfg)?)
    }

    /// The scene `--scene` names (the default scene without it).
    fn scene(&self) -> Result<SceneConfig, NodeError> {
        SceneConfig::load(self.scene.as_deref()).map_err(NodeError::logic)
    }

    /// A lane's node name (`<role>-lane`).
    fn lane_name(&self) -> String {
        format!("{}-lane", self.role.name())
    }

    fn lane_in(self, cfg: SceneConfig) -> Result<Lane, NodeError> {
        let perception = PerceptionNode::for_agents(cfg, &[self.role]);
        Chain::new(self.lane_name(), perception, self.node()?)
    }

    /// The agent these arguments describe.
    pub fn node(self) -> Result<AgentNode, NodeError> {
        // The parsers above admit only known names; a library caller may pass others.
        let policy = Policy::from_name(&self.policy, self.period).ok_or_else(|| NodeError::logic(format!("--policy {:?}: use one of {:?}", self.policy, Policy::NAMES)))?;
        let actions = ActionSet::from_name(&self.actions).ok_or_else(|| NodeError::logic(format!("--actions {:?}: use one of {:?}", self.actions, ActionSet::NAMES)))?;
        let a = self;
        let options = AgentOptions {
            actions,
            modules: a.modules,
            eval: a.eval,
            use_modules: a.use_modules,
            resume: a.resume,
            checkpoint_every: a.checkpoint_every,
            max_macro_frames: a.max_macro_frames,
            trace: a.trace,
            learning: a.learning,
            task: a.task,
            ..AgentOptions::new(a.role, policy)
        };
        Ok(AgentNode::new(options))
    }
}

#[cfg(test)]
mod tests {
    use super::AgentArgs;
    use clap::Parser;
    use rivals_node::{Node, Role};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        agent: AgentArgs,
    }

    fn parse(args: &[&str]) -> Result<AgentArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("rivals-agent").chain(args.iter().copied())).map(|c| c.agent)
    }

    fn waking_and_published(node: &impl Node) -> (Vec<String>, Vec<String>) {
        let decl = node.ports().decl();
        let mut waking: Vec<String> = decl.inputs.iter().filter(|p| p.role == Some(Role::Wake)).map(|p| p.topic.clone()).collect();
        waking.dedup();
        (waking, decl.outputs.iter().map(|p| p.topic.clone()).collect())
    }

    #[test]
    fn a_lane_wakes_on_its_cameras_and_a_drawn_lane_on_the_ground_truth_and_both_publish_every_sample_between() {
        let lane = parse(&["--role", "passer", "--perceive"]).unwrap().lane().unwrap();
        let (waking, published) = waking_and_published(&lane);
        assert_eq!(waking, ["camera/passer/front", "camera/passer/omni", "world/trial_events"]);
        assert_eq!(published, ["percept/passer", "command/passer"]);
        assert_eq!(lane.name(), "passer-lane");

        let drawn = parse(&["--role", "interceptor", "--perceive", "--render"]).unwrap().drawn_lane().unwrap();
        let (waking, published) = waking_and_published(&drawn);
        assert_eq!(waking, ["world/ground_truth", "world/trial_events"], "the frames and percepts it makes itself do not wake it");
        assert_eq!(published, ["camera/interceptor/front", "camera/interceptor/omni", "percept/interceptor", "command/interceptor"]);
    }

    #[test]
    fn render_and_scene_need_perceive() {
        for flag in [&["--render"][..], &["--scene", "s.toml"]] {
            let mut args = vec!["--role", "passer"];
            args.extend_from_slice(flag);
            let e = parse(&args).expect_err("refused").to_string();
            assert!(e.contains("--perceive"), "{e}");
        }
    }
}
