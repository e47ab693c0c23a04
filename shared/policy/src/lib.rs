//! What an agent does with what it sees. A [`Brain`] takes trial starts, trial ends and
//! percepts and answers each percept with a [`Command`](rivals_contract::Command). It is
//! the same code in the agent process (`rivals-agent`) and in the in-process pipeline
//! (`rivals_nodes::Pipeline`), so both produce the same commands from the same percepts.
//!
//! * [`control`]: ball-gazing controls behind the macro actions and the scripted opponents;
//! * [`learner`]: the multi-module learning system driven by macro (semi-MDP) or primitive steps;
//! * [`brain`]: policies (learn or scripted), the per-trial record and the run digest.

pub mod brain;
pub mod control;
pub mod error;
pub mod learner;

pub use brain::{ActionSet, Brain, Policy, TrialRecord, agent_seed};
pub use error::PolicyError;
pub use learner::{Learner, Task, fresh_learner, fresh_learner_with, terminal_reward};
