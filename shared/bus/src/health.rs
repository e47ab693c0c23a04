//! Heartbeats: how the launcher tells a process that stopped making progress (frozen with
//! SIGSTOP, stuck in a loop, deadlocked) from one that waits for its inputs.
//!
//! A running process keeps a counter in a one-page file, `<run dir>/health/<process>`, mapped
//! into its memory. Every pass of a wait (at least every [`crate::wait::RECHECK`], also while
//! idle) and every step bumps it: one atomic add, no system call. The launcher reads the file and
//! kills a process whose counter has not moved for its `health_timeout_s`. A process that waits
//! for an input that never comes keeps beating: waiting is not its fault, the stall timeout of
//! the lockstep source names what is missing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use memmap2::MmapMut;

/// The heartbeat file of `process` in `run_dir`.
pub fn path(run_dir: &Path, process: &str) -> PathBuf {
    run_dir.join("health").join(process)
}

/// This process's heartbeat, once [`install`]ed.
static HEARTBEAT: OnceLock<Heartbeat> = OnceLock::new();

/// A mapped heartbeat counter.
pub struct Heartbeat {
    map: MmapMut,
}

impl Heartbeat {
    /// Creates (or truncates) the heartbeat file at `path` and maps it.
    pub fn create(path: &Path) -> std::io::Result<Heartbeat> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true).open(path)?;
        file.set_len(8)?;
        // SAFETY: the file is ours (the run directory is private to the user); the launcher only
        // reads it, and a torn read of the counter cannot happen (aligned 8-byte atomic).
        let map = unsafe { MmapMut::map_mut(&file)? };
        Ok(Heartbeat { map })
    }

    fn counter(&self) -> &AtomicU64 {
        // SAFETY: the mapping is page-aligned and 8 bytes long, and lives as long as `self`.
        unsafe { &*(self.map.as_ptr() as *const AtomicU64) }
    }

    /// Bumps the counter.
    pub fn beat(&self) {
        self.counter().fetch_add(1, Ordering::Relaxed);
    }
}

/// Makes `heartbeat` this process's heartbeat (the first call wins).
pub fn install(heartbeat: Heartbeat) {
    let _ = HEARTBEAT.set(heartbeat);
}

/// Bumps this process's heartbeat, if it has one.
pub fn beat() {
    if let Some(h) = HEARTBEAT.get() {
        h.beat();
    }
}

/// The counter in the heartbeat file at `path`; `None` while the process has not created it.
pub fn read(path: &Path) -> Option<u64> {
    let bytes = std::fs::read(path).ok()?;
    Some(u64::from_ne_bytes(bytes.get(..8)?.try_into().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beats_are_seen_by_a_reader_of_the_file() {
        let dir = std::env::temp_dir().join(format!("rivals-health-{}", std::process::id()));
        let p = path(&dir, "sim");
        assert_eq!(read(&p), None);
        let h = Heartbeat::create(&p).unwrap();
        assert_eq!(read(&p), Some(0));
        h.beat();
        h.beat();
        assert_eq!(read(&p), Some(2));
        // A new incarnation starts from zero.
        let h2 = Heartbeat::create(&p).unwrap();
        assert_eq!(read(&p), Some(0));
        h2.beat();
        assert_eq!(read(&p), Some(1));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
