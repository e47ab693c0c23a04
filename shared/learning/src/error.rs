//! What the learning system refuses: bad settings, experiences outside its spaces, requests
//! it cannot serve, and deserialised state that does not hang together.

/// A learning system or one of its parts refused an input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearningError {
    /// A setting is out of range.
    #[error("learning.{field}: {rule}")]
    Config {
        /// The field of [`crate::LearningConfig`].
        field: &'static str,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// A `key=value` setting (e.g. `rivals-agent --learning` or `--task`) could not be applied.
    #[error("setting `{setting}`: {message}")]
    Setting {
        /// The setting as given.
        setting: String,
        /// Why it was refused (unknown key, wrong type, out of range).
        message: String,
    },
    /// The state-action space is empty or too large.
    #[error("state-action space {n_states} x {n_actions} is empty or too large")]
    Space {
        /// States.
        n_states: u32,
        /// Actions.
        n_actions: u32,
    },
    /// An experience, state or module index lies outside the system.
    #[error("{0}")]
    OutOfRange(String),
    /// The request cannot be served in the system's current state.
    #[error("{0}")]
    Unavailable(String),
    /// Deserialised state is inconsistent.
    #[error("inconsistent state: {0}")]
    Inconsistent(String),
}
