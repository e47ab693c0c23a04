//! The scene configuration shared by the simulator and perception: world constants and camera
//! models, read from one TOML file (`[world]`, `[cameras.front]`, `[cameras.omni]`).

use std::path::{Path, PathBuf};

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

/// A scene file or value is wrong; the error names the file, the line and the key.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The scene file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not valid TOML for a scene.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The scene file.
        path: PathBuf,
        /// 1-based line (0 if unknown).
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// A world value is out of range.
    #[error("{file}{error}", file = .1.as_ref().map_or(String::new(), |p| format!("{}: ", p.display())), error = .0)]
    World(rivals_world::ConfigError, Option<PathBuf>),
    /// A camera value is out of range.
    #[error("{}{key}: {message}", file.as_ref().map_or(String::new(), |p| format!("{}: ", p.display())))]
    Camera {
        /// The scene file, if the value came from one.
        file: Option<PathBuf>,
        /// The key, e.g. `cameras.front.hfov`.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
}

impl SceneError {
    fn in_file(self, path: &Path) -> SceneError {
        match self {
            SceneError::World(e, None) => SceneError::World(e, Some(path.to_path_buf())),
            SceneError::Camera { file: None, key, message } => SceneError::Camera { file: Some(path.to_path_buf()), key, message },
            other => other,
        }
    }
}

fn camera(key: &'static str, message: String) -> SceneError {
    SceneError::Camera { file: None, key, message }
}

impl SceneConfig {
    /// Reads and validates a scene file; `None` gives the defaults. Errors name file, line, key.
    pub fn load(path: Option<&Path>) -> Result<SceneConfig, SceneError> {
        let Some(p) = path else {
            let config = SceneConfig::default();
            config.validate()?;
            return Ok(config);
        };
        let text = std::fs::read_to_string(p).map_err(|source| SceneError::Io { path: p.to_path_buf(), source })?;
        let config: SceneConfig = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0);
            SceneError::Parse { path: p.to_path_buf(), line, message: e.message().to_string() }
        })?;
        config.validate().map_err(|e| e.in_file(p))?;
        Ok(config)
    }

    /// Checks world values and that the images fit a camera frame sample.
    pub fn validate(&self) -> Result<(), SceneError> {
        self.world.validate().map_err(|e| SceneError::World(e, None))?;
        let f = &self.cameras.front;
        if f.width == 0 || f.height == 0 || f.width > 640 || f.height > 480 {
            return Err(camera("cameras.front", format!("{}x{} must be within 1x1..640x480", f.width, f.height)));
        }
        if self.cameras.omni.size == 0 || self.cameras.omni.size > 480 {
            return Err(camera("cameras.omni.size", format!("{} must be within 1..=480", self.cameras.omni.size)));
        }
        if !(f.hfov > 0.1 && f.hfov < 3.0) {
            return Err(camera("cameras.front.hfov", "must be in (0.1, 3.0) rad".into()));
        }
        if self.cameras.omni.half_radius_distance.is_nan() || self.cameras.omni.half_radius_distance <= 0.0 {
            return Err(camera("cameras.omni.half_radius_distance", "must be > 0".into()));
        }
        Ok(())
    }
}
