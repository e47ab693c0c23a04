//! The scene configuration shared by the simulator and perception: world constants and camera
//! models, read from one TOML file (`[world]`, `[cameras.front]`, `[cameras.omni]`).

use serde::{Deserialize, Serialize};

use crate::features::Cameras;
use rivals_world::WorldConfig;

/// World + cameras.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// World constants.
    pub world: WorldConfig,
    /// Camera models.
    pub cameras: Cameras,
}

impl SceneConfig {
    /// Reads and validates a scene file; `None` gives the defaults. Errors name file, line, key.
    pub fn load(path: Option<&std::path::Path>) -> Result<SceneConfig, String> {
        let config = match path {
            None => SceneConfig::default(),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
                toml::from_str(&text).map_err(|e| {
                    let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0);
                    format!("{}:{line}: {}", p.display(), e.message())
                })?
            }
        };
        config.validate().map_err(|e| match path {
            Some(p) => format!("{}: {e}", p.display()),
            None => e,
        })?;
        Ok(config)
    }

    /// Checks world values and that the images fit a camera frame sample.
    pub fn validate(&self) -> Result<(), String> {
        self.world.validate()?;
        let f = &self.cameras.front;
        if f.width == 0 || f.height == 0 || f.width > 640 || f.height > 480 {
            return Err(format!("cameras.front: {}x{} must be within 1x1..640x480", f.width, f.height));
        }
        if self.cameras.omni.size == 0 || self.cameras.omni.size > 480 {
            return Err(format!("cameras.omni.size: {} must be within 1..=480", self.cameras.omni.size));
        }
        if !(f.hfov > 0.1 && f.hfov < 3.0) {
            return Err("cameras.front.hfov: must be in (0.1, 3.0) rad".into());
        }
        if !(self.cameras.omni.half_radius_distance > 0.0) {
            return Err("cameras.omni.half_radius_distance: must be > 0".into());
        }
        Ok(())
    }
}
