//! A robot's drive, as a TOML file (or the motor process's arguments):
//!
//! ```toml
//! max_wheel_speed = 6.0      # rad/s
//! watchdog_ms = 100          # zero the wheels when no command came for this long
//! [kinematics]
//! type = "differential"      # differential | omni3 | mecanum4
//! wheel_radius = 0.033
//! track_width = 0.16
//! [dynamixel]
//! port = "/dev/ttyUSB0"
//! baud = 57600
//! ids = [1, 2]
//! reversed = [false, true]
//! bus_watchdog_ms = 100
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::dynamixel::DynamixelOptions;
use crate::{DriveError, InvalidSetting, Kinematics};

/// A robot's drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    /// Wheel speed limit, rad/s.
    pub max_wheel_speed: f64,
    /// Command watchdog, ms.
    #[serde(default = "default_watchdog")]
    pub watchdog_ms: u64,
    /// The drive's geometry.
    pub kinematics: Kinematics,
    /// The servos.
    pub dynamixel: DynamixelOptions,
}

fn default_watchdog() -> u64 {
    100
}

impl DriveConfig {
    /// Reads and checks a drive file; errors name the file, line and field.
    pub fn load(path: &Path) -> Result<DriveConfig, DriveError> {
        let text = std::fs::read_to_string(path).map_err(|e| DriveError::Config { path: path.to_path_buf(), message: e.to_string() })?;
        let config: DriveConfig = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0);
            DriveError::Config { path: path.to_path_buf(), message: format!("line {line}: {}", e.message()) }
        })?;
        config.validate().map_err(|m| DriveError::Config { path: path.to_path_buf(), message: m.0 })?;
        Ok(config)
    }

    /// Checks the values; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let invalid = |m: String| Err(InvalidSetting(m));
        if !(self.max_wheel_speed.is_finite() && self.max_wheel_speed > 0.0) {
            return invalid(format!("max_wheel_speed = {}: must be a positive speed in rad/s", self.max_wheel_speed));
        }
        if self.watchdog_ms == 0 {
            return invalid("watchdog_ms = 0: the command watchdog cannot be off".into());
        }
        self.kinematics.validate().map_err(|m| InvalidSetting(format!("kinematics.{m}")))?;
        if self.dynamixel.ids.len() != self.kinematics.wheels() {
            return invalid(format!("dynamixel.ids: {} servos for a drive with {} wheels", self.dynamixel.ids.len(), self.kinematics.wheels()));
        }
        Ok(())
    }
}
