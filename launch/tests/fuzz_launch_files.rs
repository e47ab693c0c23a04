//! Property-based fuzzing of launch files and `--set` values: whatever the text and the
//! overrides, loading gives a plan or an error that names the file, never a panic.

use std::path::PathBuf;

use proptest::prelude::*;
use rivals::launch_file::load;

/// A valid launch file whose processes declare their ports (no `--ports` calls while fuzzing).
const BASE: &str = r#"
[run]
mode = "lockstep"
seed = 3
trials = 20
recovery_every = 5

[[process]]
name = "sim"
exe = "/bin/true"
ends_run = true
publishes = ["camera/passer/front", "world/trial_events"]
subscribes = ["command/passer"]

[[process]]
name = "passer"
exe = "/bin/true"
args = ["--role", "passer"]
restart = "on-failure"
max_restarts = 2
restart_window_s = 30.0
restart_group = "agents"
health_timeout_s = 5.0
env = { RUST_LOG = "info" }
publishes = ["command/passer"]
subscribes = ["camera/passer/front", "world/trial_events"]
"#;

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rivals-fuzz-launch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{:?}.toml", std::thread::current().id()).replace(['(', ')'], ""))
}

/// Loads `text` with `overrides`; an error must name the file.
fn check(text: &[u8], overrides: &[String]) -> Result<(), TestCaseError> {
    let path = scratch();
    std::fs::write(&path, text).unwrap();
    let loaded = load(&path, overrides);
    let _ = std::fs::remove_file(&path);
    if let Err(e) = loaded {
        let shown = e.to_string();
        prop_assert!(shown.contains(&path.display().to_string()), "{}", shown);
        prop_assert!(shown.len() > path.display().to_string().len() + 2, "the error says what is wrong: {}", shown);
    }
    Ok(())
}

/// Tokens that make mutated text likely to stay TOML-shaped.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("[[process]]\n".to_string()),
        Just("[run]\n".to_string()),
        Just("name = \"sim\"\n".to_string()),
        Just("exe = \"\"\n".to_string()),
        Just("= ".to_string()),
        Just("\"".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just("{".to_string()),
        Just("-1".to_string()),
        Just("1e999".to_string()),
        Just("nan".to_string()),
        Just("\n".to_string()),
        "[a-z_.]{1,12} = [0-9a-z\"\\[\\]{}., -]{0,16}\n",
        any::<String>(),
    ]
}

/// One edit of the text.
#[derive(Debug, Clone)]
enum Edit {
    Insert(usize, String),
    Remove(usize, usize),
    Flip(usize, u8),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), token()).prop_map(|(at, t)| Edit::Insert(at, t)),
        (any::<usize>(), 1..40usize).prop_map(|(at, n)| Edit::Remove(at, n)),
        (any::<usize>(), 1..=255u8).prop_map(|(at, b)| Edit::Flip(at, b)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut bytes = text.as_bytes().to_vec();
    for e in edits {
        let len = bytes.len().max(1);
        match e {
            Edit::Insert(at, t) => {
                let at = at % (bytes.len() + 1);
                bytes.splice(at..at, t.bytes());
            }
            Edit::Remove(at, n) => {
                let at = at % len;
                let end = (at + n).min(bytes.len());
                if at < end {
                    bytes.drain(at..end);
                }
            }
            Edit::Flip(at, b) => {
                if !bytes.is_empty() {
                    bytes[at % len] ^= b;
                }
            }
        }
    }
    bytes
}

/// `--set` values: known keys and random ones, TOML values and garbage.
fn override_() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("run.mode".to_string()),
        Just("run.rate_hz".to_string()),
        Just("run.seed".to_string()),
        Just("run.trials".to_string()),
        Just("run.recovery_every".to_string()),
        Just("process.sim.args".to_string()),
        Just("process.passer.restart".to_string()),
        Just("process.passer.max_restarts".to_string()),
        Just("process.passer.health_timeout_s".to_string()),
        Just("process.passer.restart_group".to_string()),
        Just("process.passer.env".to_string()),
        Just("process.passer.name".to_string()),
        Just("process.nobody.args".to_string()),
        Just("process".to_string()),
        Just("process.".to_string()),
        Just(".".to_string()),
        Just("run.mode.x".to_string()),
        "[a-z.]{0,20}",
    ];
    let value = prop_oneof![
        Just("\"realtime\"".to_string()),
        Just("-5".to_string()),
        Just("1e400".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("[\"--role\", 3]".to_string()),
        Just("{ A = 1 }".to_string()),
        Just("1979-05-27T07:32:00Z".to_string()),
        Just("\"\"".to_string()),
        any::<String>(),
    ];
    prop_oneof![(key, value).prop_map(|(k, v)| format!("{k}={v}")), any::<String>(),]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn a_mutated_launch_file_loads_or_names_what_is_wrong(edits in prop::collection::vec(edit(), 1..5)) {
        check(&apply(BASE, &edits), &[])?;
    }

    #[test]
    fn any_set_values_load_or_name_what_is_wrong(overrides in prop::collection::vec(override_(), 1..4)) {
        check(BASE.as_bytes(), &overrides)?;
    }
}

#[test]
fn the_base_file_is_valid() {
    let path = scratch();
    std::fs::write(&path, BASE).unwrap();
    let plan = load(&path, &[]);
    let _ = std::fs::remove_file(&path);
    assert!(plan.is_ok(), "{:?}", plan.err());
}
