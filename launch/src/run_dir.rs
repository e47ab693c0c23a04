//! The run directory `runs/<run-id>/`: manifest, per-process logs, summary. The manifest and
//! the summary are serde types, written and read through the same declaration.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::launch_file::{LaunchFile, Plan};
use crate::results::RunResults;

/// Reading or writing a file of the run directory failed.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not the TOML this version writes.
    #[error("{}: {message}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What the parser said, with the line.
        message: String,
    },
}

/// A created run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// `runs/<run-id>`.
    pub path: PathBuf,
}

/// Versions a run was made with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Versions {
    /// This crate's version.
    pub rivals: String,
    /// The pinned iceoryx2.
    pub iceoryx2: String,
    /// [`rivals_contract::LAYOUT_VERSION`].
    pub sample_layout: u32,
}

/// One process of the manifest: what was started and its resolved graph.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestProcess {
    /// Absolute executable path.
    pub exe: String,
    /// Topics it publishes.
    pub publishes: Vec<String>,
    /// Topics it subscribes to.
    pub subscribes: Vec<String>,
}

/// `manifest.toml`: everything needed to make the run again.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    /// The run id.
    pub run_id: String,
    /// The launch file as given.
    pub launch_file: String,
    /// The `--set` overrides in order.
    pub overrides: Vec<String>,
    /// The run's seed.
    pub seed: u64,
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// Start time, seconds since the Unix epoch.
    pub started_unix_s: i64,
    /// `git rev-parse HEAD` of the launch file's tree (`-dirty` with changes), or `unknown`.
    pub git_revision: String,
    /// Versions of the runtime.
    pub versions: Versions,
    /// The processes by name.
    pub processes: BTreeMap<String, ManifestProcess>,
    /// The launch file after overrides.
    pub launch: LaunchFile,
}

/// The end state of one process in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    /// Restarts made.
    pub restarts: u32,
    /// How it ended.
    pub status: String,
    /// Why it was restarted, one entry per restart (`killed by signal 9`, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub restart_causes: Vec<String>,
    /// What its last run measured (frames, rate, latency, deadline misses, samples received
    /// and lost per input), as its runtime reported it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stats: Option<rivals_node::stats::NodeReport>,
}

/// One rewind of a lockstep run to a trial boundary after a failure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rewind {
    /// The run restarted after this trial.
    pub after_trial: u32,
    /// The processes whose failure caused it.
    pub failed: Vec<String>,
    /// From the decision to rewind until every process was started again, ms.
    pub restart_ms: f64,
}

/// `summary.toml`: how the run ended and what it measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    /// The run id.
    pub run_id: String,
    /// `succeeded`, `failed: <why>` or `interrupted by signal <n>`.
    pub outcome: String,
    /// From the first process started to the last one stopped, seconds.
    #[serde(default)]
    pub wall_s: f64,
    /// The processes by name.
    pub processes: BTreeMap<String, ProcessSummary>,
    /// Rewinds to a trial boundary, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rewinds: Vec<Rewind>,
    /// The trial results, if the run had trials.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<RunResults>,
}

impl RunSummary {
    /// The text of a successful run's outcome.
    pub const SUCCEEDED: &str = "succeeded";

    /// True if the run succeeded.
    pub fn succeeded(&self) -> bool {
        self.outcome == Self::SUCCEEDED
    }

    /// Reads `dir/summary.toml`.
    pub fn read(dir: &Path) -> Result<RunSummary, RunDirError> {
        read_toml(&dir.join(RunDir::SUMMARY))
    }
}

impl Manifest {
    /// Reads `dir/manifest.toml`.
    pub fn read(dir: &Path) -> Result<Manifest, RunDirError> {
        read_toml(&dir.join(RunDir::MANIFEST))
    }
}

fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, RunDirError> {
    let text = fs::read_to_string(path).map_err(|source| RunDirError::Io { path: path.to_path_buf(), source })?;
    toml::from_str(&text).map_err(|e| RunDirError::Malformed { path: path.to_path_buf(), message: e.to_string() })
}

fn write_toml<T: Serialize>(path: &Path, value: &T) -> Result<(), RunDirError> {
    let text = toml::to_string(value).map_err(|e| RunDirError::Malformed { path: path.to_path_buf(), message: e.to_string() })?;
    fs::write(path, text).map_err(|source| RunDirError::Io { path: path.to_path_buf(), source })
}

impl RunDir {
    /// File name of the manifest.
    pub const MANIFEST: &str = "manifest.toml";
    /// File name of the summary.
    pub const SUMMARY: &str = "summary.toml";

    /// Creates `<runs>/<run_id>/logs/`.
    pub fn create(runs: &Path, run_id: &str) -> Result<RunDir, RunDirError> {
        let path = runs.join(run_id);
        let logs = path.join("logs");
        fs::create_dir_all(&logs).map_err(|source| RunDirError::Io { path: logs, source })?;
        Ok(RunDir { path })
    }

    /// The log file of a process.
    pub fn log_path(&self, process: &str) -> PathBuf {
        self.path.join("logs").join(format!("{process}.log"))
    }

    /// Writes `manifest.toml`: run id, seed, git revision, versions, command line and the
    /// resolved launch file.
    pub fn write_manifest(&self, run_id: &str, plan: &Plan, overrides: &[String]) -> Result<(), RunDirError> {
        let manifest = Manifest {
            run_id: run_id.to_string(),
            launch_file: plan.file.display().to_string(),
            overrides: overrides.to_vec(),
            seed: plan.run.seed,
            mode: plan.run.mode.clone(),
            started_unix_s: jiff::Timestamp::now().as_second(),
            git_revision: git_revision(plan.file.parent().unwrap_or(Path::new("."))),
            versions: Versions { rivals: env!("CARGO_PKG_VERSION").to_string(), iceoryx2: "0.10.0".to_string(), sample_layout: rivals_contract::LAYOUT_VERSION },
            processes: plan
                .processes
                .iter()
                .map(|p| {
                    let entry = ManifestProcess { exe: p.exe.display().to_string(), publishes: p.publishes.clone(), subscribes: p.subscribes.clone() };
                    (p.spec.name.get_ref().clone(), entry)
                })
                .collect(),
            launch: plan.resolved.clone(),
        };
        write_toml(&self.path.join(Self::MANIFEST), &manifest)
    }

    /// Writes `summary.toml`.
    pub fn write_summary(&self, summary: &RunSummary) -> Result<(), RunDirError> {
        write_toml(&self.path.join(Self::SUMMARY), summary)
    }
}

/// `git rev-parse HEAD` of the directory (with `-dirty` if the tree has changes), or `unknown`.
pub fn git_revision(dir: &Path) -> String {
    let run = |args: &[&str]| std::process::Command::new("git").args(args).current_dir(dir).output().ok().filter(|o| o.status.success()).map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match run(&["rev-parse", "HEAD"]) {
        Some(rev) => {
            let dirty = run(&["status", "--porcelain"]).map(|s| !s.is_empty()).unwrap_or(false);
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        None => "unknown".into(),
    }
}

/// A new run id: `YYYYMMDD-HHMMSS-xxxx` (UTC time, then 4 hex digits from pid and clock).
pub fn new_run_id() -> String {
    let now = jiff::Timestamp::now();
    let salt = (now.subsec_nanosecond() as u32 ^ std::process::id().rotate_left(16)) & 0xffff;
    format!("{}-{salt:04x}", now.strftime("%Y%m%d-%H%M%S"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_valid_run_contexts_and_start_with_the_utc_date() {
        let id = new_run_id();
        assert!(rivals_bus::RunContext::new(&id).is_ok(), "{id}");
        assert_eq!(id.len(), 20, "{id}");
        let stamp = jiff::civil::DateTime::strptime("%Y%m%d-%H%M%S", &id[..15]).expect("a date and time");
        assert!(stamp.year() >= 2025, "{id}");
    }

    #[test]
    fn a_summary_reads_back_what_was_written() {
        let dir = std::env::temp_dir().join(format!("rivals-summary-{}", std::process::id()));
        let run = RunDir::create(&dir, "s1").unwrap();
        let mut processes = BTreeMap::new();
        processes.insert("sim".to_string(), ProcessSummary { restarts: 1, status: "exited with code 0".into(), restart_causes: vec!["killed by signal 9".into()], stats: None });
        let rewinds = vec![Rewind { after_trial: 10, failed: vec!["sim".into()], restart_ms: 150.0 }];
        let summary = RunSummary { run_id: "s1".into(), outcome: RunSummary::SUCCEEDED.into(), wall_s: 1.5, processes, rewinds: rewinds.clone(), results: None };
        run.write_summary(&summary).unwrap();
        let back = RunSummary::read(&run.path).unwrap();
        assert!(back.succeeded());
        assert_eq!(back.processes, summary.processes);
        assert_eq!(back.rewinds, rewinds);
        std::fs::write(run.path.join(RunDir::SUMMARY), "outcome = 3\n").unwrap();
        let err = RunSummary::read(&run.path).unwrap_err().to_string();
        assert!(err.contains("summary.toml") && err.contains("line 1"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
