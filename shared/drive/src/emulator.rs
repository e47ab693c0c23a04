//! A Dynamixel X-series servo bus, emulated on a pseudo-terminal: the host opens the
//! terminal's path as it would open `/dev/ttyUSB0`, and the emulator answers Protocol 2.0 as
//! the servos would (ping, read, write, sync write; torque, operating mode, goal and present
//! velocity; the firmware's bus watchdog at address 98, which stops a servo that hears no
//! packet in time and refuses motion until it is cleared). Faults on request: servos that do
//! not answer, status packets with a bad CRC. Every change it sees is an [`Event`], kept and
//! optionally written to a CSV log (`t_ns,id,event,value`).

use std::collections::BTreeMap;
use std::io::Write;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::DriveError;
use crate::protocol::{BROADCAST, FrameError, Instruction, PacketReader, instruction, status_packet};

/// Control-table addresses of an X-series servo the emulator implements.
pub mod address {
    /// Model number (u16).
    pub const MODEL_NUMBER: u16 = 0;
    /// Firmware version (u8).
    pub const FIRMWARE_VERSION: u16 = 6;
    /// Operating mode (u8; 1 = velocity).
    pub const OPERATING_MODE: u16 = 11;
    /// Velocity limit (u32, units of 0.229 rpm).
    pub const VELOCITY_LIMIT: u16 = 44;
    /// Torque enable (u8).
    pub const TORQUE_ENABLE: u16 = 64;
    /// Bus watchdog (u8; 1..=127 x 20 ms, 0 off, 0xFF tripped).
    pub const BUS_WATCHDOG: u16 = 98;
    /// Goal velocity (i32, units of 0.229 rpm).
    pub const GOAL_VELOCITY: u16 = 104;
    /// Present velocity (i32).
    pub const PRESENT_VELOCITY: u16 = 128;
}

/// The model number the emulator reports (XL430-W250, TurtleBot3's wheel servo).
pub const MODEL_XL430: u16 = 1060;
/// Velocity limit of an XL430 (units of 0.229 rpm).
pub const XL430_VELOCITY_LIMIT: u32 = 265;
/// Status error: data range error.
pub const ERROR_DATA_RANGE: u8 = 0x04;
/// Status error: access error (e.g. an EEPROM write with torque on).
pub const ERROR_ACCESS: u8 = 0x07;
/// Status error: CRC error in the instruction.
pub const ERROR_CRC: u8 = 0x03;

/// What the emulator saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// A goal velocity took effect (units of 0.229 rpm).
    GoalVelocity(i32),
    /// Torque was switched on or off.
    Torque(bool),
    /// The bus watchdog was set (value in 20 ms units; 0 clears it).
    BusWatchdog(u8),
    /// The bus watchdog stopped the servo after this many ms without a packet.
    WatchdogStop(u32),
    /// An instruction arrived with a bad CRC.
    BadPacket,
}

/// One thing the emulator saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    /// `CLOCK_MONOTONIC` ns.
    pub t_ns: u64,
    /// The servo.
    pub id: u8,
    /// What happened.
    pub kind: EventKind,
}

impl EventKind {
    fn name_value(self) -> (&'static str, i64) {
        match self {
            EventKind::GoalVelocity(v) => ("goal_velocity", v as i64),
            EventKind::Torque(on) => ("torque", on as i64),
            EventKind::BusWatchdog(v) => ("bus_watchdog", v as i64),
            EventKind::WatchdogStop(ms) => ("watchdog_stop", ms as i64),
            EventKind::BadPacket => ("bad_packet", 0),
        }
    }

    /// Parses a log line's event and value.
    pub fn parse(name: &str, value: i64) -> Option<EventKind> {
        Some(match name {
            "goal_velocity" => EventKind::GoalVelocity(value as i32),
            "torque" => EventKind::Torque(value != 0),
            "bus_watchdog" => EventKind::BusWatchdog(value as u8),
            "watchdog_stop" => EventKind::WatchdogStop(value as u32),
            "bad_packet" => EventKind::BadPacket,
            _ => return None,
        })
    }
}

/// How the emulated bus behaves.
#[derive(Debug, Clone, Default)]
pub struct EmulatorOptions {
    /// Servo ids on the bus.
    pub ids: Vec<u8>,
    /// Servos that never answer (as if unplugged).
    pub mute: Vec<u8>,
    /// Every status packet carries a wrong CRC.
    pub corrupt_crc: bool,
    /// Write every event to this CSV file.
    pub log: Option<PathBuf>,
}

#[derive(Debug)]
struct Servo {
    table: [u8; 256],
    last_packet: Instant,
}

impl Servo {
    fn new() -> Servo {
        let mut table = [0u8; 256];
        table[0..2].copy_from_slice(&MODEL_XL430.to_le_bytes());
        table[address::FIRMWARE_VERSION as usize] = 46;
        table[address::OPERATING_MODE as usize] = 1;
        table[address::VELOCITY_LIMIT as usize..][..4].copy_from_slice(&XL430_VELOCITY_LIMIT.to_le_bytes());
        Servo { table, last_packet: Instant::now() }
    }
    fn u8(&self, a: u16) -> u8 {
        self.table[a as usize]
    }
    fn i32(&self, a: u16) -> i32 {
        i32::from_le_bytes(self.table[a as usize..][..4].try_into().unwrap_or([0; 4]))
    }
    fn set_i32(&mut self, a: u16, v: i32) {
        self.table[a as usize..][..4].copy_from_slice(&v.to_le_bytes());
    }
}

/// The emulated bus on its pseudo-terminal.
pub struct Emulator {
    master: std::fs::File,
    _slave: OwnedFd,
    path: PathBuf,
    servos: BTreeMap<u8, Servo>,
    options: EmulatorOptions,
    reader: PacketReader,
    events: Vec<Event>,
    log: Option<csv::Writer<std::fs::File>>,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator").field("path", &self.path).field("ids", &self.options.ids).finish_non_exhaustive()
    }
}

fn port_error(path: &Path, message: impl Into<String>) -> DriveError {
    DriveError::Port { port: path.to_path_buf(), message: message.into() }
}

impl Emulator {
    /// Opens a pseudo-terminal pair and puts the servos of `options` on it.
    pub fn open(options: EmulatorOptions) -> Result<Emulator, DriveError> {
        let (mut master, mut slave) = (-1, -1);
        // SAFETY: openpty writes two descriptors into the ints we own; no name buffer, no
        // termios or window size are passed.
        let rc = unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
        if rc != 0 {
            return Err(port_error(Path::new("/dev/ptmx"), format!("openpty: {}", std::io::Error::last_os_error())));
        }
        // SAFETY: both descriptors were just returned by openpty and are owned by nobody else.
        let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
        let path = tty_name(&slave)?;
        raw_mode(&slave).map_err(|e| port_error(&path, format!("cannot set raw mode: {e}")))?;
        raw_mode(&master).map_err(|e| port_error(&path, format!("cannot set raw mode: {e}")))?;
        let log = match &options.log {
            Some(p) => Some(csv::Writer::from_path(p).map_err(|e| port_error(p, format!("cannot create the log: {e}")))?),
            None => None,
        };
        let mut log = log;
        if let Some(w) = log.as_mut() {
            w.write_record(["t_ns", "id", "event", "value"]).map_err(|e| port_error(&path, e.to_string()))?;
            w.flush().ok();
        }
        let servos = options.ids.iter().map(|&id| (id, Servo::new())).collect();
        Ok(Emulator { master: std::fs::File::from(master), _slave: slave, path, servos, options, reader: PacketReader::default(), events: Vec::new(), log })
    }

    /// The terminal the host opens (`/dev/pts/N`).
    pub fn port_path(&self) -> &Path {
        &self.path
    }

    /// Everything seen so far.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The goal velocity servo `id` holds now (units of 0.229 rpm).
    pub fn goal_velocity(&self, id: u8) -> Option<i32> {
        self.servos.get(&id).map(|s| s.i32(address::GOAL_VELOCITY))
    }

    /// Serves the bus for up to `timeout`: answers what arrives, runs the watchdogs.
    pub fn serve_for(&mut self, timeout: Duration) -> Result<(), DriveError> {
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            self.serve_once(left.min(Duration::from_millis(5)))?;
            if left.is_zero() {
                return Ok(());
            }
        }
    }

    /// Waits up to `timeout` for bytes, handles every complete packet, runs the watchdogs.
    pub fn serve_once(&mut self, timeout: Duration) -> Result<(), DriveError> {
        let mut fd = libc::pollfd { fd: self.master.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one pollfd we own, for the duration of the call.
        let ready = unsafe { libc::poll(&mut fd, 1, timeout.as_millis().min(1000) as i32) };
        if ready > 0 && fd.revents & libc::POLLIN != 0 {
            let mut buf = [0u8; 512];
            match std::io::Read::read(&mut self.master, &mut buf) {
                Ok(n) => self.reader.push(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted || e.raw_os_error() == Some(libc::EIO) => {}
                Err(e) => return Err(port_error(&self.path, format!("read: {e}"))),
            }
        }
        while let Some(packet) = self.reader.next_packet() {
            match packet {
                Ok(p) => self.handle(p)?,
                Err(FrameError::Checksum { .. }) | Err(FrameError::Length(_)) => self.event(0, EventKind::BadPacket),
            }
        }
        self.run_watchdogs();
        Ok(())
    }

    fn event(&mut self, id: u8, kind: EventKind) {
        let e = Event { t_ns: now_ns(), id, kind };
        self.events.push(e);
        if let Some(w) = self.log.as_mut() {
            let (name, value) = kind.name_value();
            let _ = w.write_record([e.t_ns.to_string(), id.to_string(), name.to_string(), value.to_string()]);
            let _ = w.flush();
        }
    }

    fn run_watchdogs(&mut self) {
        let now = Instant::now();
        let mut stops = Vec::new();
        for (&id, s) in self.servos.iter_mut() {
            let w = s.u8(address::BUS_WATCHDOG);
            if (1..=127).contains(&w) {
                let silence = now.saturating_duration_since(s.last_packet);
                if silence > Duration::from_millis(20 * w as u64) {
                    let moving = s.i32(address::GOAL_VELOCITY) != 0;
                    s.table[address::BUS_WATCHDOG as usize] = 0xFF;
                    s.set_i32(address::GOAL_VELOCITY, 0);
                    s.set_i32(address::PRESENT_VELOCITY, 0);
                    stops.push((id, silence.as_millis() as u32, moving));
                }
            }
        }
        // The stop is a change of the goal too: the log's last goal is what the servo holds.
        for (id, ms, moving) in stops {
            self.event(id, EventKind::WatchdogStop(ms));
            if moving {
                self.event(id, EventKind::GoalVelocity(0));
            }
        }
    }

    fn answer(&mut self, id: u8, error: u8, params: &[u8]) -> Result<(), DriveError> {
        if self.options.mute.contains(&id) {
            return Ok(());
        }
        let packet = status_packet(id, error, params, self.options.corrupt_crc);
        self.master.write_all(&packet).map_err(|e| port_error(&self.path, format!("write: {e}")))
    }

    fn handle(&mut self, p: Instruction) -> Result<(), DriveError> {
        let now = Instant::now();
        let targets: Vec<u8> = match (p.id, p.instruction) {
            (BROADCAST, instruction::SYNC_WRITE) => p
                .params
                .get(4..)
                .map(|rest| {
                    let count = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                    rest.chunks(count + 1).filter(|c| c.len() == count + 1).map(|c| c[0]).collect()
                })
                .unwrap_or_default(),
            (BROADCAST, _) => self.servos.keys().copied().collect(),
            (id, _) => vec![id],
        };
        for id in &targets {
            if let Some(s) = self.servos.get_mut(id) {
                s.last_packet = now;
            }
        }
        let targets: Vec<u8> = targets.into_iter().filter(|id| self.servos.contains_key(id)).collect();
        match p.instruction {
            instruction::PING => {
                for id in targets.iter().copied() {
                    let s = &self.servos[&id];
                    let params = [s.table[0], s.table[1], s.u8(address::FIRMWARE_VERSION)];
                    self.answer(id, 0, &params)?;
                }
            }
            instruction::READ if p.params.len() == 4 && self.servos.contains_key(&p.id) => {
                let addr = u16::from_le_bytes([p.params[0], p.params[1]]) as usize;
                let len = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                if addr + len > 256 {
                    return self.answer(p.id, ERROR_DATA_RANGE, &[]);
                }
                let data = self.servos[&p.id].table[addr..addr + len].to_vec();
                self.answer(p.id, 0, &data)?;
            }
            instruction::WRITE if p.params.len() > 2 => {
                let addr = u16::from_le_bytes([p.params[0], p.params[1]]);
                let data = p.params[2..].to_vec();
                for id in targets.iter().copied() {
                    let error = self.write(id, addr, &data);
                    if p.id != BROADCAST {
                        self.answer(id, error, &[])?;
                    }
                }
            }
            instruction::SYNC_WRITE if p.params.len() >= 4 => {
                let addr = u16::from_le_bytes([p.params[0], p.params[1]]);
                let count = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                let entries: Vec<Vec<u8>> = p.params[4..].chunks(count + 1).filter(|c| c.len() == count + 1).map(|c| c.to_vec()).collect();
                for entry in entries {
                    if self.servos.contains_key(&entry[0]) {
                        self.write(entry[0], addr, &entry[1..]);
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Applies a write to servo `id`; returns the status error byte.
    fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> u8 {
        let Some(s) = self.servos.get_mut(&id) else { return 0 };
        let (start, end) = (addr as usize, addr as usize + data.len());
        if end > 256 {
            return ERROR_DATA_RANGE;
        }
        let torque_on = s.u8(address::TORQUE_ENABLE) == 1;
        if start < address::TORQUE_ENABLE as usize && torque_on {
            return ERROR_ACCESS;
        }
        let touches = |a: u16| (start..end).contains(&(a as usize));
        let tripped = s.u8(address::BUS_WATCHDOG) == 0xFF;
        if touches(address::GOAL_VELOCITY) && tripped {
            return ERROR_DATA_RANGE;
        }
        if touches(address::GOAL_VELOCITY) {
            let limit = s.i32(address::VELOCITY_LIMIT);
            let mut staged = s.table;
            staged[start..end].copy_from_slice(data);
            let v = i32::from_le_bytes(staged[address::GOAL_VELOCITY as usize..][..4].try_into().unwrap_or([0; 4]));
            if v.abs() > limit {
                return ERROR_DATA_RANGE;
            }
        }
        let before_goal = s.i32(address::GOAL_VELOCITY);
        let before_torque = torque_on;
        s.table[start..end].copy_from_slice(data);
        let mut events = Vec::new();
        if touches(address::TORQUE_ENABLE) && (s.u8(address::TORQUE_ENABLE) == 1) != before_torque {
            events.push(EventKind::Torque(s.u8(address::TORQUE_ENABLE) == 1));
        }
        if touches(address::BUS_WATCHDOG) {
            events.push(EventKind::BusWatchdog(s.u8(address::BUS_WATCHDOG)));
        }
        if touches(address::GOAL_VELOCITY) {
            let goal = s.i32(address::GOAL_VELOCITY);
            let present = if s.u8(address::TORQUE_ENABLE) == 1 { goal } else { 0 };
            s.set_i32(address::PRESENT_VELOCITY, present);
            if goal != before_goal {
                events.push(EventKind::GoalVelocity(goal));
            }
        }
        for e in events {
            self.event(id, e);
        }
        0
    }
}

/// Reads an emulator's CSV log back into events (for tests and tools).
pub fn read_log(path: &Path) -> Result<Vec<Event>, DriveError> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| port_error(path, format!("cannot read the log: {e}")))?;
    let mut events = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| port_error(path, format!("line {}: {e}", i + 2)))?;
        let bad = || port_error(path, format!("line {}: malformed event {:?}", i + 2, record.iter().collect::<Vec<_>>()));
        let (t, id, name, value) = (record.get(0).ok_or_else(bad)?, record.get(1).ok_or_else(bad)?, record.get(2).ok_or_else(bad)?, record.get(3).ok_or_else(bad)?);
        let kind = EventKind::parse(name, value.parse().map_err(|_| bad())?).ok_or_else(bad)?;
        events.push(Event { t_ns: t.parse().map_err(|_| bad())?, id: id.parse().map_err(|_| bad())?, kind });
    }
    Ok(events)
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn tty_name(fd: &OwnedFd) -> Result<PathBuf, DriveError> {
    let mut buf = [0 as libc::c_char; 128];
    // SAFETY: ttyname_r writes a NUL-terminated name into the buffer we own, within its length.
    let rc = unsafe { libc::ttyname_r(fd.as_raw_fd(), buf.as_mut_ptr(), buf.len()) };
    if rc != 0 {
        return Err(port_error(Path::new("/dev/ptmx"), format!("ttyname: {}", std::io::Error::from_raw_os_error(rc))));
    }
    // SAFETY: on success the buffer holds a NUL-terminated string.
    let name = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) };
    Ok(PathBuf::from(name.to_string_lossy().into_owned()))
}

fn raw_mode(fd: &OwnedFd) -> std::io::Result<()> {
    // SAFETY: tcgetattr / cfmakeraw / tcsetattr on a terminal descriptor we own, with a termios we own.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd.as_raw_fd(), &mut t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut t);
        if libc::tcsetattr(fd.as_raw_fd(), libc::TCSANOW, &t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}
