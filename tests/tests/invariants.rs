//! The architecture's invariants that the dependency graph and the sources show
//! (ARCHITECTURE.md, "Invariants"): the pure crates do not depend on iceoryx2, node logic does
//! not depend on the bus, and library functions return typed errors.

use std::process::Command;

/// The normal (non-dev) dependencies of `package`, one crate name per line.
fn dependencies(package: &str) -> Vec<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO")).args(["tree", "--offline", "-e", "normal", "--prefix", "none", "-p", package]).current_dir(root).output().expect("run cargo tree");
    assert!(out.status.success(), "cargo tree -p {package}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect()
}

#[test]
fn pure_crates_do_not_depend_on_iceoryx2() {
    for package in ["rivals-contract", "rivals-world", "rivals-vision", "rivals-learning", "rivals-policy", "rivals-recording", "rivals-node", "rivals-nodes", "rivals-bridge"] {
        let deps = dependencies(package);
        assert!(deps.iter().any(|d| d == package), "{package}: cargo tree listed {deps:?}");
        let ipc: Vec<&String> = deps.iter().filter(|d| d.starts_with("iceoryx2")).collect();
        assert!(ipc.is_empty(), "{package} depends on {ipc:?}");
    }
}

#[test]
fn node_logic_does_not_depend_on_the_bus() {
    for package in ["rivals-node", "rivals-nodes", "rivals-bridge"] {
        let deps = dependencies(package);
        assert!(!deps.iter().any(|d| d == "rivals-bus"), "{package} depends on rivals-bus");
    }
}

#[test]
fn the_bus_is_what_brings_iceoryx2() {
    assert!(dependencies("rivals-bus").iter().any(|d| d == "iceoryx2"), "the check above would pass vacuously");
}

/// Every `.rs` file below `dir`, recursively.
fn rust_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The public functions of the libraries return typed errors: no `pub fn` whose signature
/// says `Result<_, String>`. The `rivals` binary's own modules (`launch/src/commands`,
/// `main.rs` files) are not library API.
#[test]
fn library_functions_return_typed_errors() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut files = Vec::new();
    for dir in ["shared", "launch/src", "launch/experiments/src"] {
        rust_files(&root.join(dir), &mut files);
    }
    let library = |p: &std::path::Path| !p.ends_with("main.rs") && !p.components().any(|c| c.as_os_str() == "commands" || c.as_os_str() == "examples");
    let mut offenders = Vec::new();
    for file in files.iter().filter(|p| library(p)) {
        let text = std::fs::read_to_string(file).expect("a source file");
        for (i, line) in text.lines().enumerate() {
            let returned = line.split_once("->").map(|(_, r)| r.replace(' ', "")).unwrap_or_default();
            let string_error = returned.starts_with("Result<") && (returned.contains(",String>{") || returned.ends_with(",String>") || returned.contains(",String>where"));
            if line.trim_start().starts_with("pub fn") && string_error {
                offenders.push(format!("{}:{}: {}", file.strip_prefix(root).unwrap_or(file).display(), i + 1, line.trim()));
            }
        }
    }
    assert!(files.len() > 50, "only {} files found: the scan looks in the wrong place", files.len());
    assert!(offenders.is_empty(), "public functions with String errors:\n{}", offenders.join("\n"));
}

/// The tests install nothing themselves: their prerequisites are the README's and `.ci/run`'s.
#[test]
fn tests_install_no_packages() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR")));
    let mut files = Vec::new();
    rust_files(root, &mut files);
    let installs: Vec<String> = files
        .iter()
        .filter(|p| !p.ends_with("invariants.rs"))
        .filter(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(r#""pip", "install""#) || t.contains(r#""apt-get""#) || t.contains(r#""cargo", "install""#)))
        .map(|p| p.display().to_string())
        .collect();
    assert!(files.len() > 5, "the scan found {} files", files.len());
    assert!(installs.is_empty(), "tests that install packages: {installs:?}");
}
