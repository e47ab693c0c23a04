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
    /// A stop that works without this value (from a panic hook), if the board has one.
    fn emergency_stop(&self) -> Option<EmergencyStop> {
        None
    }
}

/// A prepared "all wheels to zero" message on a duplicated descriptor: written with one
/// `write(2)` from a panic hook (or anywhere the board itself cannot be reached), so a crashing
/// driver still stops its robot.
#[derive(Debug)]
pub struct EmergencyStop {
    fd: std::os::fd::OwnedFd,
    bytes: Vec<u8>,
}

impl EmergencyStop {
    /// `bytes` written to a duplicate of `fd` stop every wheel.
    pub fn new(fd: std::os::fd::BorrowedFd<'_>, bytes: Vec<u8>) -> std::io::Result<EmergencyStop> {
        Ok(EmergencyStop { fd: fd.try_clone_to_owned()?, bytes })
    }

    /// Sends the stop; true if every byte went out.
    pub fn fire(&self) -> bool {
        use std::os::fd::AsRawFd;
        // SAFETY: write(2) from a buffer we own to a descriptor we own.
        let n = unsafe { libc::write(self.fd.as_raw_fd(), self.bytes.as_ptr().cast(), self.bytes.len()) };
        n == self.bytes.len() as isize
    }
}
