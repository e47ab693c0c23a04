//! The run directory `runs/<run-id>/`: manifest, per-process logs, summary.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::launch_file::Plan;

/// A created run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// `runs/<run-id>`.
    pub path: PathBuf,
}

impl RunDir {
    /// Creates `<runs>/<run_id>/logs/`.
    pub fn create(runs: &Path, run_id: &str) -> std::io::Result<RunDir> {
        let path = runs.join(run_id);
        fs::create_dir_all(path.join("logs"))?;
        Ok(RunDir { path })
    }

    /// The log file of a process.
    pub fn log_path(&self, process: &str) -> PathBuf {
        self.path.join("logs").join(format!("{process}.log"))
    }

    /// Writes `manifest.toml`: run id, seed, git revision, versions, command line and the
    /// resolved launch file.
    pub fn write_manifest(&self, run_id: &str, plan: &Plan, overrides: &[String]) -> std::io::Result<()> {
        let mut m = toml::Table::new();
        m.insert("run_id".into(), run_id.into());
        m.insert("launch_file".into(), plan.file.display().to_string().into());
        m.insert("overrides".into(), toml::Value::Array(overrides.iter().map(|o| o.as_str().into()).collect()));
        m.insert("seed".into(), (plan.run.seed as i64).into());
        m.insert("mode".into(), plan.run.mode.as_str().into());
        m.insert("started_unix_s".into(), (unix_now() as i64).into());
        m.insert("git_revision".into(), git_revision(plan.file.parent().unwrap_or(Path::new("."))).into());
        let mut versions = toml::Table::new();
        versions.insert("rivals".into(), env!("CARGO_PKG_VERSION").into());
        versions.insert("iceoryx2".into(), "0.10.0".into());
        versions.insert("sample_layout".into(), (rivals_contract::LAYOUT_VERSION as i64).into());
        m.insert("versions".into(), toml::Value::Table(versions));
        let mut procs = toml::Table::new();
        for p in &plan.processes {
            let mut t = toml::Table::new();
            t.insert("exe".into(), p.exe.display().to_string().into());
            t.insert("publishes".into(), toml::Value::Array(p.publishes.iter().map(|s| s.as_str().into()).collect()));
            t.insert("subscribes".into(), toml::Value::Array(p.subscribes.iter().map(|s| s.as_str().into()).collect()));
            procs.insert(p.spec.name.get_ref().clone(), toml::Value::Table(t));
        }
        m.insert("processes".into(), toml::Value::Table(procs));
        let launch: toml::Table = toml::from_str(&plan.resolved_toml).unwrap_or_default();
        m.insert("launch".into(), toml::Value::Table(launch));
        fs::write(self.path.join("manifest.toml"), toml::to_string(&m).expect("manifest serialises"))
    }

    /// Writes `summary.toml` with the outcome of every process.
    pub fn write_summary(&self, summary: &toml::Table) -> std::io::Result<()> {
        fs::write(self.path.join("summary.toml"), toml::to_string(summary).expect("summary serialises"))
    }
}

fn unix_now() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// `git rev-parse HEAD` of the directory (with `-dirty` if the tree has changes), or `unknown`.
pub fn git_revision(dir: &Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(dir)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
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
    let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    let secs = now.as_secs();
    let (y, mo, d) = civil_from_days((secs / 86_400) as i64);
    let s = secs % 86_400;
    let salt = (now.subsec_nanos() ^ std::process::id().rotate_left(16)) & 0xffff;
    format!("{y:04}{mo:02}{d:02}-{:02}{:02}{:02}-{salt:04x}", s / 3600, s / 60 % 60, s % 60)
}

/// Days since 1970-01-01 to (year, month, day), after Howard Hinnant's algorithm.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_801), (2026, 12, 14));
    }

    #[test]
    fn run_ids_are_valid_run_contexts() {
        let id = new_run_id();
        assert!(rivals_bus::RunContext::new(&id).is_ok(), "{id}");
    }
}
