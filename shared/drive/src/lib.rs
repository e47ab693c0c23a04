//! Motors, without IPC: what turns a velocity command into wheel speeds on a board, safely.
//!
//! ```text
//!  (vx, vy, w) ──► SafetyGate (non-finite rejected, e-stop latched, watchdog) ──► Kinematics
//!      (differential │ 3-wheel omni │ 4-wheel mecanum; limits clamp and count) ──► MotorBoard
//!      (Dynamixel Protocol 2.0 on a serial line, velocity mode, the servos' bus watchdog armed)
//! ```
//! [`emulator`] answers the Dynamixel protocol on a pseudo-terminal as the servos would, so the
//! whole path down to the bytes on the line is tested without hardware.

pub mod board;
pub mod config;
pub mod dynamixel;
pub mod emulator;
mod error;
pub mod kinematics;
pub mod protocol;
pub mod safety;

pub use board::{EmergencyStop, MotorBoard};
pub use config::DriveConfig;
pub use error::{DriveError, InvalidSetting};
pub use kinematics::{Kinematics, WheelSpeeds};
pub use safety::{Decision, SafetyGate};
