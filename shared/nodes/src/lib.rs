//! The nodes of a Rivals run, as library types on [`rivals_node`]: each process of the
//! runtime is one of these built from its arguments and handed to the runner, and the
//! in-process [`pipeline`] wires the same types over memory. Nothing here knows of IPC.

pub mod agent;
pub mod agent_args;
mod boundary;
pub mod camera;
pub mod camera_args;
pub mod logger;
pub mod motors;
pub mod perception;
pub mod pipeline;
mod records;
pub mod referee;
pub mod render;
pub mod replay;
pub mod sim;

pub use agent::{AgentNode, AgentOptions};
pub use agent_args::AgentArgs;
pub use camera::{CameraInput, CameraNode, CameraOptions, CameraSetup, GeometrySpec};
pub use camera_args::CameraArgs;
pub use logger::{Compression, LoggerNode, LoggerOptions};
pub use motors::MotorsNode;
pub use perception::PerceptionNode;
pub use pipeline::{Pipeline, Trial};
pub use referee::{Referee, RefereeNode, RefereeRules};
pub use render::RenderNode;
pub use replay::{ReplayNode, ReplayOptions};
pub use sim::{SimNode, SimOptions};
