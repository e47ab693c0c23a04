//! The motor board behind a trait: the Dynamixel bus is the first, another board (a PWM
//! H-bridge, a CAN motor controller) is another implementation.

use crate::DriveError;

/// Something that spins wheels.
pub trait MotorBoard {
    /// Sets every wheel's angular speed (rad/s, positive drives the robot forward), in wheel order.
    fn set_wheel_speeds(&mut self, speeds: &[f64]) -> Result<(), DriveError>;
    /// Stops every wheel and confirms it where the board can (shutdown, e-stop).
    fn stop(&mut self) -> Result<(), DriveError>;
    /// For messages: the port and the motors.
    fn describe(&self) -> String;
}
