//! Dynamixel Protocol 2.0 framing, the servo side: instruction packets parsed from a byte
//! stream (header search, length, CRC-16, byte un-stuffing) and status packets built. The host
//! side is the `dynamixel2` crate; the emulator speaks this, so the two implementations check
//! each other on every test.

use dynamixel2::checksum::calculate_checksum;

/// Every packet starts with this.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast id.
pub const BROADCAST: u8 = 0xFE;

/// Instruction codes.
pub mod instruction {
    /// Ping.
    pub const PING: u8 = 0x01;
    /// Read.
    pub const READ: u8 = 0x02;
    /// Write.
    pub const WRITE: u8 = 0x03;
    /// Sync write.
    pub const SYNC_WRITE: u8 = 0x83;
    /// A status packet (the servo's answer).
    pub const STATUS: u8 = 0x55;
}

/// One parsed instruction packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instruction {
    /// Target id (or [`BROADCAST`]).
    pub id: u8,
    /// Instruction code.
    pub instruction: u8,
    /// Parameters, un-stuffed.
    pub params: Vec<u8>,
}

/// A packet that arrived broken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The CRC does not match.
    #[error("checksum mismatch: packet says 0x{got:04x}, bytes give 0x{expected:04x}")]
    Checksum {
        /// In the packet.
        got: u16,
        /// Computed.
        expected: u16,
    },
    /// The length field is impossible.
    #[error("length field {0} is too small")]
    Length(u16),
}

/// Assembles instruction packets from bytes as they arrive.
#[derive(Debug, Default)]
pub struct PacketReader {
    buffer: Vec<u8>,
}

impl PacketReader {
    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// The next complete packet, if one is buffered (garbage before a header is skipped).
    pub fn next_packet(&mut self) -> Option<Result<Instruction, FrameError>> {
        let Some(start) = self.buffer.windows(4).position(|w| w == HEADER) else {
            // Keep a possible header prefix that the next bytes may complete.
            let keep = self.buffer.len().min(3);
            self.buffer.drain(..self.buffer.len() - keep);
            return None;
        };
        self.buffer.drain(..start);
        if self.buffer.len() < 7 {
            return None;
        }
        let len = u16::from_le_bytes([self.buffer[5], self.buffer[6]]);
        if len < 3 {
            self.buffer.drain(..4);
            return Some(Err(FrameError::Length(len)));
        }
        let total = 7 + len as usize;
        if self.buffer.len() < total {
            return None;
        }
        let packet: Vec<u8> = self.buffer.drain(..total).collect();
        let expected = calculate_checksum(0, &packet[..total - 2]);
        let got = u16::from_le_bytes([packet[total - 2], packet[total - 1]]);
        if got != expected {
            return Some(Err(FrameError::Checksum { got, expected }));
        }
        Some(Ok(Instruction { id: packet[4], instruction: packet[7], params: unstuff(&packet[8..total - 2]) }))
    }
}

/// Removes the 0xFD inserted after every `FF FF FD` in a packet body.
pub fn unstuff(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        out.push(bytes[i]);
        if out.ends_with(&[0xFF, 0xFF, 0xFD]) && bytes.get(i + 1) == Some(&0xFD) {
            i += 1;
        }
        i += 1;
    }
    out
}

/// Inserts 0xFD after every `FF FF FD`.
pub fn stuff(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len() + 2);
    for &b in bytes {
        out.push(b);
        if out.ends_with(&[0xFF, 0xFF, 0xFD]) {
            out.push(0xFD);
        }
    }
    out
}

/// A status packet from servo `id` with `error` and `params`; `corrupt` flips its CRC (fault
/// injection).
pub fn status_packet(id: u8, error: u8, params: &[u8], corrupt: bool) -> Vec<u8> {
    let body = stuff(params);
    let len = (body.len() + 4) as u16;
    let mut p = HEADER.to_vec();
    p.push(id);
    p.extend_from_slice(&len.to_le_bytes());
    p.push(instruction::STATUS);
    p.push(error);
    p.extend_from_slice(&body);
    let crc = calculate_checksum(0, &p) ^ if corrupt { 0xFFFF } else { 0 };
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

/// An instruction packet (for tests and the emulator's own checks).
pub fn instruction_packet(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    let body = stuff(params);
    let len = (body.len() + 3) as u16;
    let mut p = HEADER.to_vec();
    p.push(id);
    p.extend_from_slice(&len.to_le_bytes());
    p.push(instruction);
    p.extend_from_slice(&body);
    let crc = calculate_checksum(0, &p);
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_survive_a_byte_stream_split_anywhere_with_garbage_between() {
        let a = instruction_packet(1, instruction::WRITE, &[104, 0, 0xFF, 0xFF, 0xFD, 0x01]);
        let b = instruction_packet(BROADCAST, instruction::SYNC_WRITE, &[104, 0, 4, 0, 1, 9, 0, 0, 0]);
        let mut stream = vec![0x00, 0x13];
        stream.extend_from_slice(&a);
        stream.extend_from_slice(&[0xFF, 0x42]);
        stream.extend_from_slice(&b);
        for split in 0..stream.len() {
            let mut r = PacketReader::default();
            let mut got = Vec::new();
            for part in [&stream[..split], &stream[split..]] {
                r.push(part);
                while let Some(p) = r.next_packet() {
                    got.push(p.unwrap());
                }
            }
            assert_eq!(got.len(), 2, "split at {split}");
            assert_eq!(got[0].params, [104, 0, 0xFF, 0xFF, 0xFD, 0x01], "un-stuffed");
            assert_eq!(got[1].id, BROADCAST);
        }
    }

    #[test]
    fn a_bad_checksum_is_reported() {
        let mut p = instruction_packet(1, instruction::PING, &[]);
        let n = p.len();
        p[n - 1] ^= 0x55;
        let mut r = PacketReader::default();
        r.push(&p);
        assert!(matches!(r.next_packet(), Some(Err(FrameError::Checksum { .. }))));
    }
}
