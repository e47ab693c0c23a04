//! The multi-module learning system (Takahashi et al., IROS 2005, Sec. III), as a pure library.
//!
//! Each agent keeps several [`Module`]s, each a [`ForwardModel`] (experience counts
//! `N(s,a,s')`, reward and discount sums) and a [`Planner`] (value iteration, warm-started, plus
//! prioritised sweeping after every experience; semi-MDP discounting for macro actions).
//! The [`ExecutionGate`] picks the module whose model best predicted the last T transitions and
//! holds it H steps; the [`DelayBuffer`] assigns each experience, T steps later, to the module
//! that best explains the window around it, creating a new module when none does.
//!
//! ```
//! use rivals_learning::{Experience, LearningConfig, LearningSystem};
//! let mut agent = LearningSystem::new(LearningConfig::default(), 10, 3, 42).unwrap();
//! let d = agent.act(0).unwrap();
//! agent.observe(Experience { state: 0, action: d.action, reward: 1.0, next: Some(4), tau: 1 }).unwrap();
//! agent.end_trial();
//! ```

pub mod checkpoint;
mod config;
pub mod error;
mod explore;
mod gate;
mod model;
mod planner;
pub mod settings;
mod system;

pub use checkpoint::CheckpointError;
pub use config::{Exploration, LearningConfig, Prior, Ties};
pub use error::LearningError;
pub use explore::{greedy, select_action};
pub use gate::{Assignable, DelayBuffer, ExecutionGate, Pending, argmax_masked, argmax_ties};
pub use model::{Experience, ForwardModel, Outcome, Pair, TERMINAL};
pub use planner::{Planner, SolveStats};
pub use system::{Decision, LearningSystem, Module};
