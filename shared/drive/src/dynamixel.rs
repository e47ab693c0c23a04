//! Dynamixel Protocol 2.0 servos (X series, e.g. the XL430 of TurtleBot3) in velocity mode, on
//! a serial line, through the `dynamixel2` crate. On open: every servo is pinged (one that does
//! not answer is an error naming it), switched to velocity mode, its bus watchdog cleared and
//! then armed, and its torque enabled. Wheel speeds go out as one sync write per command (no
//! answer to wait for); a stop is written to each servo and confirmed.
//!
//! A host that was silent for about its servos' bus-watchdog time (this process stalled: a
//! loaded machine, a swap) may have tripped them: a tripped servo holds zero and refuses every
//! goal until its watchdog is cleared, and a sync write gets no answer that would say so. So
//! before it drives again after such a silence the board clears and re-arms every servo's
//! watchdog, as a restarted driver does on open, and counts it ([`DynamixelBoard::rearms`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dynamixel2::Bus;
use dynamixel2::instructions::SyncWriteData;

use crate::board::EmergencyStop;
use crate::emulator::address;
use crate::{DriveError, MotorBoard};

/// Goal-velocity units per rad/s (one unit is 0.229 rpm).
pub const UNITS_PER_RAD_S: f64 = 60.0 / (2.0 * std::f64::consts::PI) / 0.229;

/// Wheel speed (rad/s) to goal-velocity units, rounded.
pub fn to_units(rad_s: f64) -> i32 {
    (rad_s * UNITS_PER_RAD_S).round() as i32
}

/// Goal-velocity units to rad/s.
pub fn from_units(units: i32) -> f64 {
    units as f64 / UNITS_PER_RAD_S
}

/// How to reach the servos.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamixelOptions {
    /// Serial port (e.g. `/dev/ttyUSB0`, or the emulator's terminal).
    pub port: PathBuf,
    /// Baud rate.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Servo id of each wheel, in wheel order.
    pub ids: Vec<u8>,
    /// Wheels mounted mirrored (their positive direction drives the robot backwards).
    #[serde(default)]
    pub reversed: Vec<bool>,
    /// The servos' own bus watchdog, ms (20 ms steps, 20..=2540; 0 leaves it off): a servo that
    /// hears no packet this long stops, even if this process or the USB link died.
    #[serde(default = "default_bus_watchdog")]
    pub bus_watchdog_ms: u32,
}

fn default_baud() -> u32 {
    57_600
}
fn default_bus_watchdog() -> u32 {
    100
}

/// The servos of one robot's wheels.
pub struct DynamixelBoard {
    bus: Bus<Vec<u8>, Vec<u8>>,
    options: DynamixelOptions,
    /// When the last packet went out.
    last_packet: Instant,
    /// Bus watchdogs re-armed after a silence of the host.
    rearms: u32,
}

impl std::fmt::Debug for DynamixelBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DynamixelBoard").field("options", &self.options).finish_non_exhaustive()
    }
}

impl DynamixelBoard {
    /// Opens the port and prepares every servo (see the module docs).
    pub fn open(options: DynamixelOptions) -> Result<DynamixelBoard, DriveError> {
        if options.ids.is_empty() {
            return Err(DriveError::Config { path: options.port.clone(), message: "ids: name the servo of every wheel".into() });
        }
        if !options.reversed.is_empty() && options.reversed.len() != options.ids.len() {
            return Err(DriveError::Config { path: options.port.clone(), message: format!("reversed: {} entries for {} servos", options.reversed.len(), options.ids.len()) });
        }
        if options.bus_watchdog_ms > 2540 {
            return Err(DriveError::Config { path: options.port.clone(), message: format!("bus_watchdog_ms {}: at most 2540", options.bus_watchdog_ms) });
        }
        let bus = Bus::open(&options.port, options.baud).map_err(|e| DriveError::Port { port: options.port.clone(), message: e.to_string() })?;
        let mut board = DynamixelBoard { bus, options, last_packet: Instant::now(), rearms: 0 };
        board.prepare()?;
        board.last_packet = Instant::now();
        Ok(board)
    }

    /// How often the servos' bus watchdogs were re-armed after a silence of this host.
    pub fn rearms(&self) -> u32 {
        self.rearms
    }

    /// The watchdog setting (20 ms steps).
    fn watchdog_steps(&self) -> u8 {
        self.options.bus_watchdog_ms.div_ceil(20) as u8
    }

    /// A silence after which the servos may have tripped: the watchdog time less one of its
    /// 20 ms steps (the servo counts from when the packet arrived), at least half of it.
    fn risky_silence(&self) -> Option<Duration> {
        let ms = self.options.bus_watchdog_ms;
        (ms > 0).then(|| Duration::from_millis(u64::from(ms.saturating_sub(20).max(ms / 2))))
    }

    /// Clears and re-arms every servo's bus watchdog if this host was silent long enough to
    /// have tripped it.
    fn rearm_after_silence(&mut self) -> Result<(), DriveError> {
        let Some(risky) = self.risky_silence() else { return Ok(()) };
        if self.last_packet.elapsed() < risky {
            return Ok(());
        }
        let watchdog = self.watchdog_steps();
        for id in self.options.ids.clone() {
            self.bus.write_u8(id, address::BUS_WATCHDOG, 0).map_err(|e| self.servo_error(id, "clear the bus watchdog after a silence", e))?;
            self.bus.write_u8(id, address::BUS_WATCHDOG, watchdog).map_err(|e| self.servo_error(id, "re-arm the bus watchdog after a silence", e))?;
        }
        self.rearms += 1;
        self.last_packet = Instant::now();
        Ok(())
    }

    fn servo_error(&self, id: u8, what: &str, e: impl std::fmt::Display) -> DriveError {
        DriveError::Servo { id, port: self.options.port.clone(), message: format!("{what}: {e}") }
    }

    fn prepare(&mut self) -> Result<(), DriveError> {
        let watchdog = self.watchdog_steps();
        for id in self.options.ids.clone() {
            self.bus.ping(id).map_err(|e| self.servo_error(id, "did not answer a ping", e))?;
            self.bus.write_u8(id, address::TORQUE_ENABLE, 0).map_err(|e| self.servo_error(id, "torque off", e))?;
            self.bus.write_u8(id, address::OPERATING_MODE, 1).map_err(|e| self.servo_error(id, "velocity mode", e))?;
            // A tripped watchdog refuses motion until cleared; clear it, then arm it.
            self.bus.write_u8(id, address::BUS_WATCHDOG, 0).map_err(|e| self.servo_error(id, "clear the bus watchdog", e))?;
            self.bus.write_u32(id, address::GOAL_VELOCITY, 0).map_err(|e| self.servo_error(id, "zero velocity", e))?;
            self.bus.write_u8(id, address::TORQUE_ENABLE, 1).map_err(|e| self.servo_error(id, "torque on", e))?;
            if watchdog > 0 {
                self.bus.write_u8(id, address::BUS_WATCHDOG, watchdog).map_err(|e| self.servo_error(id, "arm the bus watchdog", e))?;
            }
        }
        Ok(())
    }

    /// The port.
    pub fn port(&self) -> &Path {
        &self.options.port
    }

    fn units(&self, speeds: &[f64]) -> Vec<SyncWriteData<[u8; 4]>> {
        self.options
            .ids
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                let sign = if self.options.reversed.get(i).copied().unwrap_or(false) { -1.0 } else { 1.0 };
                let v = speeds.get(i).copied().unwrap_or(0.0) * sign;
                SyncWriteData { motor_id: id, data: to_units(v).to_le_bytes() }
            })
            .collect()
    }
}

impl MotorBoard for DynamixelBoard {
    fn set_wheel_speeds(&mut self, speeds: &[f64]) -> Result<(), DriveError> {
        self.rearm_after_silence()?;
        let data = self.units(speeds);
        self.bus.sync_write(address::GOAL_VELOCITY, 4, &data).map_err(|e| DriveError::Port { port: self.options.port.clone(), message: format!("sync write: {e}") })?;
        self.last_packet = Instant::now();
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DriveError> {
        let zero = vec![0.0; self.options.ids.len()];
        self.set_wheel_speeds(&zero)?;
        for id in self.options.ids.clone() {
            self.bus.write_u32(id, address::GOAL_VELOCITY, 0).map_err(|e| self.servo_error(id, "confirm zero velocity", e))?;
        }
        Ok(())
    }

    fn emergency_stop(&self) -> Option<EmergencyStop> {
        use std::os::fd::AsFd;
        // The same sync write of zeros `stop` sends, framed here once.
        let mut params = address::GOAL_VELOCITY.to_le_bytes().to_vec();
        params.extend_from_slice(&4u16.to_le_bytes());
        for &id in &self.options.ids {
            params.push(id);
            params.extend_from_slice(&0i32.to_le_bytes());
        }
        let packet = crate::protocol::instruction_packet(crate::protocol::BROADCAST, crate::protocol::instruction::SYNC_WRITE, &params);
        EmergencyStop::new(self.bus.serial_port().as_fd(), packet).ok()
    }

    fn describe(&self) -> String {
        let rearms = if self.rearms > 0 { format!(" (bus watchdogs re-armed {} times after a silence of this host)", self.rearms) } else { String::new() };
        format!("Dynamixel servos {:?} on {}{rearms}", self.options.ids, self.options.port.display())
    }
}
