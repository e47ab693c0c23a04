//! What a brain refuses: a policy for the wrong agent, an action space that does not exist,
//! and the learner's own errors.

use rivals_contract::Agent;
use rivals_learning::LearningError;

/// A brain or learner could not be built or could not answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The agent has no such action space.
    #[error("the {} has no {actions} action space", agent.name())]
    NoActionSpace {
        /// The agent.
        agent: Agent,
        /// `macro` or `primitive`.
        actions: &'static str,
    },
    /// The policy belongs to the other agent.
    #[error("policy {policy} is {owner} behaviour")]
    WrongAgent {
        /// The policy.
        policy: String,
        /// `a passer` or `an interceptor`.
        owner: &'static str,
    },
    /// `learn` without a learning system.
    #[error("policy learn needs a learning system")]
    NoLearner,
    /// The learner asked for a decision it did not make.
    #[error("the learner made no decision")]
    NoDecision,
    /// A saved state does not belong to this agent.
    #[error("{0}")]
    Mismatch(String),
    /// The learning system refused.
    #[error(transparent)]
    Learning(#[from] LearningError),
}
