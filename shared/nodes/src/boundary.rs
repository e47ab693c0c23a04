//! A stateful node's trial-boundary states ([`rivals_node::recovery`]): framed, checksummed
//! files written atomically, the last few kept.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use rivals_learning::checkpoint;
use rivals_node::{NodeError, Settings, recovery};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Where and how often one node saves its state.
#[derive(Debug, Clone)]
pub struct Boundaries {
    run_dir: PathBuf,
    process: String,
    every: u32,
    magic: &'static [u8; 8],
    version: u32,
    saved: u32,
    spent: Duration,
}

impl Boundaries {
    /// The boundaries of the node `name` (the process name if the launcher gave one), or
    /// `None` when the run has no directory or recovery is off. `magic` and `version` frame
    /// the node's state type.
    pub fn of(settings: &Settings, name: &str, magic: &'static [u8; 8], version: u32) -> Option<Boundaries> {
        let run_dir = settings.run_dir.clone().filter(|_| settings.recovery_every > 0)?;
        let process = if settings.process.is_empty() { name.to_string() } else { settings.process.clone() };
        Some(Boundaries { run_dir, process, every: settings.recovery_every, magic, version, saved: 0, spent: Duration::ZERO })
    }

    /// True if the node saves at the end of `trial`.
    pub fn due(&self, trial: u32) -> bool {
        recovery::is_boundary(trial, self.every)
    }

    /// Saves `state` as this node's state at boundary `trial`, then prunes older ones.
    pub fn save<T: Serialize + ?Sized>(&mut self, trial: u32, state: &T) -> Result<(), NodeError> {
        let started = Instant::now();
        let path = recovery::boundary_path(&self.run_dir, &self.process, trial);
        // Atomic against a crash of this process (rename), not synced to disk: a boundary
        // protects a run against process faults, and an fsync per boundary would cost more
        // than the state's serialisation.
        checkpoint::write_atomic(&path, &checkpoint::encode(self.magic, self.version, state), false).map_err(NodeError::logic)?;
        recovery::prune(&self.run_dir, &self.process);
        self.saved += 1;
        self.spent += started.elapsed();
        Ok(())
    }

    /// For the node's summary line: how many states were saved and the time it took.
    pub fn report(&self) -> String {
        format!("{} states saved in {:.1} ms", self.saved, self.spent.as_secs_f64() * 1e3)
    }

    /// The state saved at boundary `trial`. Boundary 0 is the start of the run: a node without
    /// a state there (it died before it wrote one) starts fresh (`None`). Any other missing or
    /// damaged state is an error naming the file.
    pub fn load<T: DeserializeOwned>(&self, trial: u32) -> Result<Option<T>, NodeError> {
        let path = recovery::boundary_path(&self.run_dir, &self.process, trial);
        if trial == 0 && !path.exists() {
            return Ok(None);
        }
        let bytes = std::fs::read(&path).map_err(|e| NodeError::file(path.clone(), e))?;
        checkpoint::decode(&bytes, self.magic, self.version, &path.display().to_string()).map(Some).map_err(NodeError::logic)
    }
}
