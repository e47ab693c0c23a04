//! Vision: camera models, rendering of the world into RGB images (written straight into the
//! caller's buffer, e.g. a loaned shared-memory sample), colour segmentation, the paper's
//! features and their quantisation into its three state spaces. No IPC.

pub mod accuracy;
pub mod camera;
pub mod config;
pub mod features;
pub mod percept;
pub mod segment;
pub mod states;

pub use camera::{Class, Drawn, FrontCamera, OmniCamera, render_front, render_front_over, render_omni, render_omni_over, scene, scene_at};
pub use config::{SceneConfig, SceneError};
pub use features::{Cameras, Features, Perceiver, opponent};
pub use percept::to_percept;
pub use states::{INTERCEPTOR_MACRO, PASSER_MACRO, PRIMITIVE, StateSpace, interceptor_macro, passer_macro, passer_primitive};

/// The state indices of an agent's features: (primitive, macro). The interceptor has no
/// primitive space (`None`).
pub fn state_indices(agent: rivals_world::Robot, f: &Features) -> (Option<u32>, u32) {
    match agent {
        rivals_world::Robot::Interceptor => (None, interceptor_macro(f)),
        _ => (Some(passer_primitive(f)), passer_macro(f)),
    }
}

/// Renders both cameras of `agent` into caller-provided buffers and returns the perceived
/// features (the whole perception pipeline in one call; used by tests and the accuracy tool).
pub fn render_and_perceive(world: &rivals_world::World, agent: rivals_world::Robot, cams: &Cameras, front: &mut [u8], omni: &mut [u8]) -> Features {
    let seen = scene(world, agent);
    render_front(&cams.front, &seen, front);
    render_omni(&cams.omni, &seen, omni);
    Features::from_images(agent, cams, front, omni)
}

/// The robot of the world that an agent of the contract drives.
pub fn robot(agent: rivals_contract::Agent) -> rivals_world::Robot {
    match agent {
        rivals_contract::Agent::Passer => rivals_world::Robot::Passer,
        rivals_contract::Agent::Interceptor => rivals_world::Robot::Interceptor,
    }
}
