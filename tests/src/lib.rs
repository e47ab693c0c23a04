//! Helpers for the cross-process integration tests: locating the built binaries, isolated run
//! directories, and checks that a run left nothing behind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The directory holding the workspace's built binaries (`target/<profile>`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let mut dir = exe.parent().expect("exe dir").to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir
}

/// Builds every binary of the workspace once per test process (a no-op when up to date), so
/// the tests never run stale process binaries: `cargo test` only builds the binaries of the
/// package under test.
fn ensure_built() {
    static BUILD: std::sync::Once = std::sync::Once::new();
    BUILD.call_once(|| {
        let dir = bin_dir();
        let target_dir = dir.parent().expect("target dir");
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins", "--quiet", "--manifest-path"]).arg(&manifest).arg("--target-dir").arg(target_dir);
        if dir.ends_with("release") {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build --workspace --bins failed");
    });
}

/// Path of a workspace binary, built if needed.
pub fn bin(name: &str) -> PathBuf {
    ensure_built();
    let p = bin_dir().join(name);
    assert!(p.exists(), "{} was not built", p.display());
    p
}

/// A scratch directory for one test, removed on drop.
pub struct Scratch {
    /// The directory.
    pub path: PathBuf,
}

impl Scratch {
    /// Creates a fresh directory under the system temp dir.
    pub fn new(tag: &str) -> Scratch {
        let ctx = rivals_bus::RunContext::unique(tag);
        let path = std::env::temp_dir().join(format!("rivals-test-{}", ctx.run_id()));
        std::fs::create_dir_all(&path).expect("scratch dir");
        Scratch { path }
    }

    /// Writes a file in the scratch dir and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path.join(name);
        std::fs::write(&p, text).expect("write scratch file");
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// A loopback TCP port nobody listens on now (a bridge listens on it next).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free loopback port")
}

/// `graph` (the text of `launch/sim.toml`) with its per-robot perception processes replaced by
/// one process whose entry, after `[[process]]`, is `entry` (a stand-in perceiving both robots).
pub fn one_perception(graph: &str, entry: &str) -> String {
    let blocks: Vec<&str> = graph.split("[[process]]\n").collect();
    let mut out = String::from(blocks[0]);
    let mut replaced = false;
    for block in &blocks[1..] {
        if block.starts_with("name = \"perception-") {
            if !replaced {
                out.push_str("[[process]]\n");
                out.push_str(entry);
                out.push('\n');
                replaced = true;
            }
        } else {
            out.push_str("[[process]]\n");
            out.push_str(block);
        }
    }
    assert!(replaced, "no perception process in the graph:\n{graph}");
    out
}

/// A fresh, unique run id for one test.
pub fn unique_run_id(tag: &str) -> String {
    rivals_bus::RunContext::unique(tag).run_id().to_string()
}

/// `rivals <args>` with the scratch dir as working directory; waits for it.
pub fn rivals(scratch: &Scratch, args: &[&str]) -> Output {
    Command::new(bin("rivals")).args(args).current_dir(&scratch.path).output().expect("run rivals")
}

/// Waits until `cond` holds or `timeout` passes; returns whether it held. Polls a condition
/// (a file's content, a pid's existence): it never stands in for synchronisation by itself.
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        if cond() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Child pids the launcher recorded in a run's process logs (`start <name> (pid N, ...)`).
pub fn logged_pids(run_dir: &Path) -> Vec<u32> {
    let mut pids = Vec::new();
    let Ok(dir) = std::fs::read_dir(run_dir.join("logs")) else { return pids };
    for e in dir.flatten() {
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        for line in text.lines() {
            if let Some(rest) = line.split("(pid ").nth(1)
                && let Some(pid) = rest.split(',').next().and_then(|p| p.trim().parse().ok())
            {
                pids.push(pid);
            }
        }
    }
    pids
}

/// Asserts the run left no shared-memory segment, no root-path file and no live process.
pub fn assert_nothing_left(run_id: &str, pids: &[u32]) {
    let ctx = rivals_bus::RunContext::new(run_id).expect("run id");
    let shm = ctx.shm_entries();
    assert!(shm.is_empty(), "run {run_id} left shared memory: {shm:?}");
    assert!(!ctx.root_path().exists(), "run {run_id} left its root path {}", ctx.root_path().display());
    let alive: Vec<_> = pids.iter().filter(|p| rivals_bus::process_alive(**p)).collect();
    assert!(alive.is_empty(), "run {run_id} left processes {alive:?}");
}

/// The runtime tests' and benchmarks' own sample and topics (not part of the production contract).
pub mod fixtures {
    use rivals_contract::{Qos, Topic};

    /// A clock tick: the minimal sample of the runtime tests and the bus benchmark.
    #[derive(Debug, Default, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
    #[repr(C)]
    pub struct Tick {
        /// Free value chosen by the sender (e.g. the frame number being acknowledged).
        pub value: u64,
        /// Pads the sample to 64 bytes (a typical small message).
        pub pad: [u64; 7],
    }

    impl rivals_contract::Layout for Tick {
        fn describe(prefix: &str, base: usize, out: &mut Vec<rivals_contract::layout::Field>) {
            <u64 as rivals_contract::Layout>::describe(&rivals_contract::layout::join(prefix, "value"), base, out);
            <[u64; 7] as rivals_contract::Layout>::describe(&rivals_contract::layout::join(prefix, "pad"), base + 8, out);
        }
    }

    rivals_contract::sample!(Tick, "rivals-test/Tick/v1");

    /// Clock ticks of the runtime tests and benchmarks.
    pub const TEST_TICK: Topic<Tick> = Topic::new("test/tick", Qos::STATE);
    /// Acknowledgements of the runtime tests and benchmarks (every follower sends its own).
    pub const TEST_ACK: Topic<Tick> = Topic::new("test/ack", Qos::ACKS);
}
