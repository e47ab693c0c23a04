//! Recovery at trial boundaries: where the stateful nodes of a run keep their state, and the
//! trial a run restarts from after a crash.
//!
//! Boundary `k` means "trials 1..=k are complete". Every stateful node writes its state at
//! boundary 0 when it starts and then at every `recovery_every`-th boundary, to
//! `<run_dir>/checkpoints/boundaries/<process>-<k>.state` (atomically; the last [`KEEP`] are
//! kept). When a process of a lockstep run dies, the launcher stops the others and starts them
//! all again from the [`resume_point`]: the newest boundary every stateful process has reached.
//! A run is a pure function of its seed, so the restarted run repeats the lost trials exactly.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Directory of the boundary states inside a run directory.
pub const DIR: &str = "checkpoints/boundaries";

/// Boundaries kept per process (processes are at most one boundary apart in lockstep).
pub const KEEP: usize = 2;

const SUFFIX: &str = ".state";

/// The state file of `process` at boundary `trial`.
pub fn boundary_path(run_dir: &Path, process: &str, trial: u32) -> PathBuf {
    run_dir.join(DIR).join(format!("{process}-{trial:06}{SUFFIX}"))
}

/// Every process's boundaries on disk, oldest first.
pub fn boundaries(run_dir: &Path) -> BTreeMap<String, Vec<u32>> {
    let mut found: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(run_dir.join(DIR)) else { return found };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(stem) = name.strip_suffix(SUFFIX) else { continue };
        let Some((process, trial)) = stem.rsplit_once('-') else { continue };
        if let Ok(k) = trial.parse::<u32>() {
            found.entry(process.to_string()).or_default().push(k);
        }
    }
    for ks in found.values_mut() {
        ks.sort_unstable();
    }
    found
}

/// The boundary a restarted run resumes from: the newest one that every stateful process has
/// written. `None` if there is none (no process keeps state, or they share no boundary): the
/// run then starts again from its beginning.
pub fn resume_point(run_dir: &Path) -> Option<u32> {
    let all = boundaries(run_dir);
    let mut sets = all.values();
    let first = sets.next()?;
    let rest: Vec<&Vec<u32>> = sets.collect();
    first.iter().rev().copied().find(|k| rest.iter().all(|ks| ks.contains(k)))
}

/// Removes `process`'s boundaries but the newest [`KEEP`].
pub fn prune(run_dir: &Path, process: &str) {
    if let Some(ks) = boundaries(run_dir).get(process) {
        for k in ks.iter().rev().skip(KEEP) {
            let _ = std::fs::remove_file(boundary_path(run_dir, process, *k));
        }
    }
}

/// Removes every boundary after `trial` (states of trials the restarted run will repeat).
pub fn forget_after(run_dir: &Path, trial: u32) {
    for (process, ks) in boundaries(run_dir) {
        for k in ks.into_iter().filter(|k| *k > trial) {
            let _ = std::fs::remove_file(boundary_path(run_dir, &process, k));
        }
    }
}

/// True if boundary `trial` is one the nodes save at, for `every` (0: recovery off).
pub fn is_boundary(trial: u32, every: u32) -> bool {
    every > 0 && trial.is_multiple_of(every)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_resume_point_is_the_newest_boundary_every_process_has() {
        let dir = std::env::temp_dir().join(format!("rivals-recovery-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(resume_point(&dir), None, "no stateful process");
        let touch = |p: &str, k: u32| {
            let path = boundary_path(&dir, p, k);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, b"x").unwrap();
        };
        for k in [0, 10, 20, 30] {
            touch("sim", k);
        }
        touch("passer", 0);
        touch("passer", 10);
        touch("interceptor", 0);
        touch("interceptor", 10);
        touch("interceptor", 20);
        assert_eq!(resume_point(&dir), Some(10));
        prune(&dir, "sim");
        assert_eq!(boundaries(&dir)["sim"], vec![20, 30]);
        assert_eq!(resume_point(&dir), None, "no boundary is common to all");
        touch("sim", 10);
        forget_after(&dir, 10);
        assert_eq!(boundaries(&dir)["interceptor"], vec![0, 10]);
        assert_eq!(boundaries(&dir)["sim"], vec![10], "the sim's later boundaries are gone");
        assert_eq!(resume_point(&dir), Some(10));
        assert!(is_boundary(20, 10) && !is_boundary(25, 10) && !is_boundary(20, 0));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
