//! The architecture's invariants that the dependency graph shows (ARCHITECTURE.md,
//! "Invariants"): the pure crates do not depend on iceoryx2, and node logic does not depend on
//! the bus.

use std::process::Command;

/// The normal (non-dev) dependencies of `package`, one crate name per line.
fn dependencies(package: &str) -> Vec<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--offline", "-e", "normal", "--prefix", "none", "-p", package])
        .current_dir(root)
        .output()
        .expect("run cargo tree");
    assert!(out.status.success(), "cargo tree -p {package}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect()
}

#[test]
fn pure_crates_do_not_depend_on_iceoryx2() {
    for package in ["rivals-contract", "rivals-world", "rivals-vision", "rivals-learning", "rivals-policy", "rivals-recording", "rivals-node", "rivals-nodes"] {
        let deps = dependencies(package);
        assert!(deps.iter().any(|d| d == package), "{package}: cargo tree listed {deps:?}");
        let ipc: Vec<&String> = deps.iter().filter(|d| d.starts_with("iceoryx2")).collect();
        assert!(ipc.is_empty(), "{package} depends on {ipc:?}");
    }
}

#[test]
fn node_logic_does_not_depend_on_the_bus() {
    for package in ["rivals-node", "rivals-nodes"] {
        let deps = dependencies(package);
        assert!(!deps.iter().any(|d| d == "rivals-bus"), "{package} depends on rivals-bus");
    }
}

#[test]
fn the_bus_is_what_brings_iceoryx2() {
    assert!(dependencies("rivals-bus").iter().any(|d| d == "iceoryx2"), "the check above would pass vacuously");
}
