//! Checkpoints of a whole learning system (modules, counts, Q, gate state, RNG state) with
//! serde + postcard, framed by a magic, a format version, the payload length and a CRC-32.
//! A save writes a temporary file, syncs it and renames it over the target, so a crash never
//! leaves a half-written checkpoint in place.

use std::fs;
use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::system::LearningSystem;

/// First bytes of every checkpoint file.
pub const MAGIC: &[u8; 8] = b"RIVALSLS";
/// Format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 3;
const HEADER_LEN: usize = 8 + 4 + 8 + 4;

/// Why a checkpoint could not be saved or loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing failed.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// Not a checkpoint (wrong magic).
    #[error("{0}: not a rivals learning checkpoint (bad magic)")]
    NotACheckpoint(String),
    /// Written by another format version.
    #[error("{file}: checkpoint format version {found}, this build reads version {expected}")]
    WrongVersion {
        /// File.
        file: String,
        /// Version found.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// Shorter than its header says.
    #[error("{file}: truncated checkpoint: {found} of {expected} bytes")]
    Truncated {
        /// File.
        file: String,
        /// Bytes expected.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// Checksum mismatch or undecodable payload.
    #[error("{0}: corrupt checkpoint: {1}")]
    Corrupt(String, String),
}

/// Frames `value` as checkpoint bytes: `magic`, `version`, the payload length, its CRC-32, then
/// the postcard payload. Every state file of the project uses this framing.
pub fn encode<T: Serialize + ?Sized>(magic: &[u8; 8], version: u32, value: &T) -> Vec<u8> {
    let payload = postcard::to_allocvec(value).expect("plain serde data serialises");
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// Checks the framing of [`encode`] and decodes the payload; `file` names the source in errors.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], magic: &[u8; 8], version: u32, file: &str) -> Result<T, CheckpointError> {
    if bytes.len() < 8 || &bytes[..8] != magic {
        return Err(CheckpointError::NotACheckpoint(file.into()));
    }
    if bytes.len() < HEADER_LEN {
        return Err(CheckpointError::Truncated { file: file.into(), expected: HEADER_LEN as u64, found: bytes.len() as u64 });
    }
    let found = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if found != version {
        return Err(CheckpointError::WrongVersion { file: file.into(), found, expected: version });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let payload = &bytes[HEADER_LEN..];
    if (payload.len() as u64) < len {
        return Err(CheckpointError::Truncated { file: file.into(), expected: HEADER_LEN as u64 + len, found: bytes.len() as u64 });
    }
    if payload.len() as u64 > len {
        return Err(CheckpointError::Corrupt(file.into(), format!("{} bytes after the payload", payload.len() as u64 - len)));
    }
    if crc32fast::hash(payload) != crc {
        return Err(CheckpointError::Corrupt(file.into(), "checksum mismatch".into()));
    }
    postcard::from_bytes(payload).map_err(|e| CheckpointError::Corrupt(file.into(), format!("cannot decode: {e}")))
}

/// Serialises a system into checkpoint bytes.
pub fn to_bytes(system: &LearningSystem) -> Vec<u8> {
    encode(MAGIC, FORMAT_VERSION, system)
}

/// Parses checkpoint bytes; `file` names the source in errors.
pub fn from_bytes(bytes: &[u8], file: &str) -> Result<LearningSystem, CheckpointError> {
    let mut system: LearningSystem = decode(bytes, MAGIC, FORMAT_VERSION, file)?;
    system.rebuild().map_err(|e| CheckpointError::Corrupt(file.into(), e.to_string()))?;
    Ok(system)
}

/// Writes `bytes` to `path` atomically: `<path>.tmp`, then a rename over `path`, so a reader (or
/// a process restarted after a crash) sees the old file or the new one, never a torn one.
/// `durable` also syncs the data to disk first (survives a power cut, costs milliseconds).
pub fn write_atomic(path: &Path, bytes: &[u8], durable: bool) -> Result<(), CheckpointError> {
    let name = path.display().to_string();
    let tmp = path.with_extension("tmp");
    let io = |e| CheckpointError::Io(name.clone(), e);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(io)?;
    }
    let mut f = fs::File::create(&tmp).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    if durable {
        f.sync_all().map_err(io)?;
    }
    drop(f);
    fs::rename(&tmp, path).map_err(io)
}

/// Saves atomically and durably (write `<path>.tmp`, fsync, rename over `path`).
pub fn save(system: &LearningSystem, path: &Path) -> Result<(), CheckpointError> {
    write_atomic(path, &to_bytes(system), true)
}

/// Loads a checkpoint file.
pub fn load(path: &Path) -> Result<LearningSystem, CheckpointError> {
    let name = path.display().to_string();
    let bytes = fs::read(path).map_err(|e| CheckpointError::Io(name.clone(), e))?;
    from_bytes(&bytes, &name)
}
