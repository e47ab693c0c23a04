//! Per-run isolation: a run id gives a unique iceoryx2 prefix and root path, and the run's
//! shared-memory segments and files can be removed at the end (or after a crash).

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

/// Environment variable overriding the base directory of the runs' iceoryx2 root paths.
pub const ENV_IPC_BASE: &str = "RIVALS_IPC_BASE";
/// Default base directory of the runs' iceoryx2 root paths.
pub const DEFAULT_IPC_BASE: &str = "/tmp/rivals";
/// Name of the file, in a run's root path, holding the pid of the process that owns the run.
pub const OWNER_FILE: &str = "owner.pid";
/// Where POSIX shared memory lives: the run's iceoryx2 segments and its doorbell page.
pub(crate) const SHM_DIR: &str = "/dev/shm";
/// File in a run's root path holding its run directory (for `rivals ps`).
pub const RUN_DIR_FILE: &str = "run_dir";

/// The longest root path (IPC base + run id) iceoryx2 0.10 can create its sockets under (found
/// by trying: 47 works, 52 fails; the default base with a 32-character id is 44).
pub const MAX_ROOT_PATH: usize = 48;

/// Errors about a run's identity.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The run id has characters other than `[a-z0-9-]` or is empty / longer than 32.
    #[error("invalid run id {0:?}: use 1 to 32 characters of a-z, 0-9 and '-'")]
    InvalidRunId(String),
    /// The run's root path is too long for iceoryx2's socket paths (`RIVALS_IPC_BASE` too deep).
    #[error("the run's iceoryx2 root {0} is longer than {MAX_ROOT_PATH} characters (iceoryx2 puts socket paths under it, and those are short): set {ENV_IPC_BASE} to a shorter directory")]
    RootTooLong(String),
    /// `RIVALS_RUN_ID` is not set.
    #[error("{} is not set: start this process through `rivals launch`, or pass --run-id", rivals_node::Settings::RUN_ID)]
    MissingRunId,
    /// Another live launcher owns the run.
    #[error("run {id} is live: its launcher (pid {pid}) is still running; pick another --run-id, or `rivals stop` it first")]
    Live {
        /// The run id.
        id: String,
        /// The live launcher's pid.
        pid: u32,
    },
    /// A file system operation failed.
    #[error("{path}: {source}", path = .0.display(), source = .1)]
    Io(PathBuf, io::Error),
}

/// The identity of one run: everything that keeps it apart from every other run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunContext {
    run_id: String,
    ipc_base: PathBuf,
}

impl RunContext {
    /// A run with an explicit id (`[a-z0-9-]{1,32}`), under the IPC base of `RIVALS_IPC_BASE`
    /// (default [`DEFAULT_IPC_BASE`]).
    pub fn new(run_id: &str) -> Result<Self, RunError> {
        let ipc_base = std::env::var_os(ENV_IPC_BASE).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(DEFAULT_IPC_BASE));
        RunContext::with_base(run_id, ipc_base)
    }

    /// A run with an explicit id under the IPC base `ipc_base`.
    pub fn with_base(run_id: &str, ipc_base: PathBuf) -> Result<Self, RunError> {
        let valid = !run_id.is_empty() && run_id.len() <= 32 && run_id.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if !valid {
            return Err(RunError::InvalidRunId(run_id.to_string()));
        }
        let ctx = RunContext { run_id: run_id.to_string(), ipc_base };
        let root = ctx.root_path().display().to_string();
        if root.len() > MAX_ROOT_PATH {
            return Err(RunError::RootTooLong(root));
        }
        Ok(ctx)
    }

    /// A fresh run with a unique id (time + pid + counter), for tests and tools.
    pub fn unique(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = rivals_contract::monotonic_ns();
        let tag: String = tag.chars().filter(|c| c.is_ascii_lowercase() || c.is_ascii_digit()).take(8).collect();
        let id = format!("{tag}-{:x}-{:x}{:02x}", std::process::id(), nanos & 0xffffff, n & 0xff);
        RunContext::new(&id).expect("generated run ids are valid")
    }

    /// The run of this process, from `RIVALS_RUN_ID` (tools and fixtures that do not run a node).
    pub fn from_env() -> Result<Self, RunError> {
        match std::env::var(rivals_node::Settings::RUN_ID) {
            Ok(id) => RunContext::new(&id),
            Err(_) => Err(RunError::MissingRunId),
        }
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// The iceoryx2 prefix of every shared-memory segment of this run (`rv_<run-id>_`).
    pub fn prefix(&self) -> String {
        format!("rv_{}_", self.run_id)
    }

    /// The iceoryx2 root path of this run (`/tmp/rivals/<run-id>/`).
    pub fn root_path(&self) -> PathBuf {
        self.ipc_base.join(&self.run_id)
    }

    /// The iceoryx2 configuration that isolates this run.
    pub fn iceoryx_config(&self) -> Config {
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.prefix().as_bytes()).expect("run ids only hold file-name characters");
        let root = format!("{}/", self.root_path().display());
        config.global.set_root_path(&iceoryx2::prelude::Path::new(root.as_bytes()).expect("root path is a valid path"));
        // A node going away does not clean up after dead ones: iceoryx2 0.10 can wait forever
        // there on a service whose creator was killed half-way (seen: a launcher hung in its
        // monitor's drop after SIGTERM reached a child still creating its services). The
        // launcher removes every resource of the run when it ends; new nodes and opened
        // services still clean up dead predecessors, which a restarted process needs.
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config
    }

    /// Records `pid` as the owner of this run, so a later [`clean_stale_runs`] can tell whether
    /// the run is still alive. Refused with [`RunError::Live`] while another live process owns
    /// it (the owner file is created exclusively, so two launchers cannot both take a run).
    pub fn claim(&self, pid: u32) -> Result<(), RunError> {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        let root = self.root_path();
        fs::DirBuilder::new().recursive(true).mode(0o700).create(&root).map_err(|e| RunError::Io(root.clone(), e))?;
        fs::set_permissions(&root, fs::Permissions::from_mode(0o700)).map_err(|e| RunError::Io(root.clone(), e))?;
        let file = root.join(OWNER_FILE);
        loop {
            match fs::OpenOptions::new().write(true).create_new(true).open(&file) {
                Ok(mut f) => {
                    use std::io::Write as _;
                    return f.write_all(pid.to_string().as_bytes()).map_err(|e| RunError::Io(file, e));
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => match read_owner(&root) {
                    Some(owner) if owner != pid && process_alive(owner) => return Err(RunError::Live { id: self.run_id.clone(), pid: owner }),
                    // A dead owner (or this very process): the claim is free.
                    _ => fs::remove_file(&file).map_err(|e| RunError::Io(file.clone(), e))?,
                },
                Err(e) => return Err(RunError::Io(file, e)),
            }
        }
    }

    /// Removes what dead processes of this run left in iceoryx2 (their nodes' ports and
    /// segments), waiting up to `timeout` for each. Returns how many dead nodes were removed.
    ///
    /// A restarted process cleans up dead predecessors when it joins, but the processes of a
    /// rewound run start together: one that subscribes while another is still removing a dead
    /// publisher cannot connect to it, and iceoryx2 then reports no samples at all on that
    /// subscriber. The launcher calls this between stopping and starting the run's processes.
    pub fn remove_dead_nodes(&self, timeout: std::time::Duration) -> usize {
        use iceoryx2::node::{Node, NodeState};
        use iceoryx2::prelude::{CallbackProgression, ipc};
        let config = self.iceoryx_config();
        let mut dead = Vec::new();
        let _ = Node::<ipc::Service>::list(&config, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        });
        dead.into_iter().filter(|view| view.clone().blocking_remove_stale_resources(timeout).is_ok()).count()
    }

    /// The pid of the process that claimed this run (its launcher), if any.
    pub fn owner(&self) -> Option<u32> {
        read_owner(&self.root_path())
    }

    /// True while the run's launcher is alive.
    pub fn is_live(&self) -> bool {
        self.owner().is_some_and(process_alive)
    }

    /// Notes where the run writes its results (read back by [`RunContext::run_dir`]).
    pub fn note_run_dir(&self, dir: &Path) -> Result<(), RunError> {
        let file = self.root_path().join(RUN_DIR_FILE);
        let abs = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        fs::write(&file, abs.display().to_string()).map_err(|e| RunError::Io(file, e))
    }

    /// The run directory its launcher noted, if any.
    pub fn run_dir(&self) -> Option<PathBuf> {
        fs::read_to_string(self.root_path().join(RUN_DIR_FILE)).ok().map(|s| PathBuf::from(s.trim()))
    }

    /// When the run was claimed (its owner file's time).
    pub fn claimed_at(&self) -> Option<std::time::SystemTime> {
        fs::metadata(self.root_path().join(OWNER_FILE)).and_then(|m| m.modified()).ok()
    }

    /// Takes group and other permissions off the run's shared-memory segments. iceoryx2 0.10
    /// creates its global management segment world-writable whatever the umask; every other
    /// segment is already `0600`, and the root path is a `0700` directory.
    pub fn make_private(&self) {
        use std::os::unix::fs::PermissionsExt;
        for entry in self.shm_entries() {
            if let Ok(m) = fs::metadata(&entry)
                && m.permissions().mode() & 0o077 != 0
            {
                let _ = fs::set_permissions(&entry, fs::Permissions::from_mode(0o600));
            }
        }
    }

    /// The `/dev/shm` entries of this run.
    pub fn shm_entries(&self) -> Vec<PathBuf> {
        shm_entries_with_prefix(&self.prefix())
    }

    /// Removes every shared-memory segment and file of this run. Returns how many entries were
    /// removed. Safe to call when nothing is left.
    pub fn remove_resources(&self) -> usize {
        let mut removed = 0;
        for entry in self.shm_entries() {
            if fs::remove_file(&entry).is_ok() {
                removed += 1;
            }
        }
        let root = self.root_path();
        if root.exists() && fs::remove_dir_all(&root).is_ok() {
            removed += 1;
        }
        removed
    }
}

fn shm_entries_with_prefix(prefix: &str) -> Vec<PathBuf> {
    let Ok(dir) = fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).map(|e| e.path()).collect()
}

/// Every run under the IPC base whose launcher is alive, newest first.
pub fn live_runs() -> Vec<RunContext> {
    let base = std::env::var_os(ENV_IPC_BASE).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(DEFAULT_IPC_BASE));
    let Ok(dir) = fs::read_dir(&base) else { return Vec::new() };
    let mut runs: Vec<RunContext> = dir.flatten().filter_map(|e| RunContext::new(&e.file_name().to_string_lossy()).ok()).filter(RunContext::is_live).collect();
    runs.sort_by_key(|r| std::cmp::Reverse(r.claimed_at()));
    runs
}

/// Removes the resources of every run under the IPC base whose owner process is gone
/// (a crashed or SIGKILLed launcher). Returns the ids of the runs cleaned.
pub fn clean_stale_runs() -> Vec<String> {
    let base = std::env::var_os(ENV_IPC_BASE).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(DEFAULT_IPC_BASE));
    let Ok(dir) = fs::read_dir(&base) else {
        return Vec::new();
    };
    let mut cleaned = Vec::new();
    for entry in dir.filter_map(|e| e.ok()) {
        let id = entry.file_name().to_string_lossy().to_string();
        let Ok(ctx) = RunContext::new(&id) else { continue };
        match read_owner(&entry.path()) {
            Some(pid) if process_alive(pid) => continue,
            // No owner yet: a run being set up right now (its launcher writes the owner first
            // thing), unless it has been like that for a while.
            None if young(&entry.path()) => continue,
            _ => {}
        }
        ctx.remove_resources();
        cleaned.push(id);
    }
    cleaned
}

/// Grace for a run root without an owner file before it counts as stale.
const OWNERLESS_GRACE: std::time::Duration = std::time::Duration::from_secs(60);

fn young(root: &Path) -> bool {
    fs::metadata(root).and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_none_or(|age| age < OWNERLESS_GRACE)
}

fn read_owner(root: &Path) -> Option<u32> {
    fs::read_to_string(root.join(OWNER_FILE)).ok()?.trim().parse().ok()
}

/// True if a process with this pid exists (and is not a zombie).
pub fn process_alive(pid: u32) -> bool {
    match fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state is the field after the parenthesised command name.
        Ok(stat) => stat.rsplit_once(')').map(|(_, rest)| !rest.trim_start().starts_with('Z')).unwrap_or(false),
        Err(_) => false,
    }
}

/// Removes a run's resources when dropped: for tests and tools that create a run without the
/// launcher.
#[derive(Debug)]
pub struct RunGuard(pub RunContext);

impl Drop for RunGuard {
    fn drop(&mut self) {
        self.0.remove_resources();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_run_id_cannot_name_a_path_outside_the_runs() {
        for bad in ["../x", "a/b", "..", ".", "x.y", "A", "", &"x".repeat(33)] {
            assert!(matches!(super::RunContext::new(bad), Err(super::RunError::InvalidRunId(_))), "{bad:?}");
        }
        assert!(super::RunContext::new("run-1").is_ok());
    }

    #[test]
    fn an_ipc_base_too_deep_for_iceoryx2_is_refused_with_the_reason() {
        let id = "x".repeat(32);
        assert!(super::RunContext::with_base(&id, super::DEFAULT_IPC_BASE.into()).is_ok(), "the default base takes the longest id");
        let e = super::RunContext::with_base(&id, "/tmp/a/much/deeper/directory".into()).unwrap_err().to_string();
        assert!(e.contains("RIVALS_IPC_BASE") && e.contains("longer than 48"), "{e}");
    }

    use super::*;

    #[test]
    fn run_ids_are_validated() {
        assert!(RunContext::new("abc-123").is_ok());
        assert!(RunContext::new("").is_err());
        assert!(RunContext::new("Upper").is_err());
        assert!(RunContext::new("a/b").is_err());
        assert!(RunContext::new(&"x".repeat(33)).is_err());
    }

    #[test]
    fn unique_runs_differ_in_prefix_and_root() {
        let a = RunContext::unique("t");
        let b = RunContext::unique("t");
        assert_ne!(a.prefix(), b.prefix());
        assert_ne!(a.root_path(), b.root_path());
    }

    #[test]
    fn own_pid_is_alive_and_a_free_pid_is_not() {
        assert!(process_alive(std::process::id()));
        assert!(!process_alive(u32::MAX - 1));
    }
}
