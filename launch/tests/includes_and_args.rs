//! Launch files that include others and take arguments with defaults.

use std::path::{Path, PathBuf};

use rivals::launch_file::load;

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rivals-include-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const BASE: &str = r#"
[run]
mode = "lockstep"
trials = 1500

[[process]]
name = "sim"
exe = "/bin/true"
ends_run = true
publishes = ["percept/passer"]
subscribes = ["command/passer"]

[[process]]
name = "passer"
exe = "/bin/true"
args = ["--role", "passer"]
publishes = ["command/passer"]
subscribes = ["percept/passer"]
"#;

#[test]
fn an_included_file_is_merged_and_arguments_fill_in_with_their_types() {
    let d = dir("merge");
    write(&d, "base.toml", BASE);
    let top = write(
        &d,
        "short.toml",
        r#"
include = ["base.toml"]

[args]
trials = 20
modules = 2
role = "passer"

[run]
trials = "${trials}"

[[process]]
name = "passer"
args = ["--role", "${role}", "--modules", "${modules}", "--tag=${role}-${modules}"]
"#,
    );
    let plan = load(&top, &[]).unwrap();
    assert_eq!(plan.run.trials, 20, "typed: an integer");
    assert_eq!(plan.processes.len(), 2, "the passer entry overrides the included one");
    assert_eq!(plan.processes[1].spec.args, ["--role", "passer", "--modules", "2", "--tag=passer-2"]);
    assert!(plan.processes[0].spec.ends_run, "included keys stay");
    let plan = load(&top, &["args.trials=7".into(), "run.seed=9".into()]).unwrap();
    assert_eq!((plan.run.trials, plan.run.seed), (7, 9));
    // The resolved file (the manifest's) is plain: it loads again without the includes.
    let resolved = write(&d, "resolved.toml", &plan.resolved.to_toml());
    assert_eq!(load(&resolved, &[]).unwrap().run.trials, 7);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_includes_and_arguments_are_named() {
    let d = dir("bad");
    let a = write(&d, "a.toml", "include = [\"b.toml\"]\n");
    write(&d, "b.toml", "include = [\"a.toml\"]\n");
    let e = load(&a, &[]).unwrap_err().to_string();
    assert!(e.contains("include cycle") && e.contains("a.toml") && e.contains("b.toml"), "{e}");

    let missing = write(&d, "missing.toml", "include = [\"nowhere.toml\"]\n");
    let e = load(&missing, &[]).unwrap_err().to_string();
    assert!(e.contains("missing.toml") && e.contains("nowhere.toml"), "{e}");

    write(&d, "broken.toml", "[run]\nmode = \n");
    let inc = write(&d, "inc.toml", "include = [\"broken.toml\"]\n");
    let e = load(&inc, &[]).unwrap_err().to_string();
    assert!(e.contains("broken.toml:2:"), "the included file and its line: {e}");

    write(&d, "base.toml", BASE);
    let unknown = write(&d, "unknown.toml", "include = [\"base.toml\"]\n[args]\nn = 1\n[run]\nseed = \"${nope}\"\n");
    let e = load(&unknown, &[]).unwrap_err().to_string();
    assert!(e.contains("run.seed: unknown argument ${nope}") && e.contains("declared in [args]: n"), "{e}");
    let e = load(&unknown, &["args.x=3".into()]).unwrap_err().to_string();
    assert!(e.contains("declares no argument \"x\""), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Every key a launch file can hold is documented in docs/launch-files.md.
#[test]
fn every_launch_file_key_is_in_the_reference() {
    use rivals::launch_file::{LaunchFile, ProcessSpec, RunSettings};
    let mut p = ProcessSpec::new("a", "b").args(&["x"]).ends_run();
    p.env.insert("K".into(), "v".into());
    p.restart_window_s = Some(1.0);
    p.restart_group = Some("g".into());
    p.publishes = Some(Vec::new());
    p.subscribes = Some(Vec::new());
    let run = RunSettings { external: vec!["world/trial_events".into()], ..RunSettings::default() };
    let file = LaunchFile { args: Some(toml::Table::new()), run, process: vec![p], host: Vec::new() };
    let table: toml::Table = toml::from_str(&file.to_toml()).unwrap();
    let mut keys: Vec<String> = table.keys().cloned().collect();
    keys.extend(table["run"].as_table().unwrap().keys().cloned());
    keys.extend(table["process"].as_array().unwrap()[0].as_table().unwrap().keys().cloned());
    keys.push("include".into());
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/launch-files.md")).unwrap();
    let missing: Vec<&String> = keys.iter().filter(|k| !doc.contains(&format!("`{k}`")) && !doc.contains(&format!("[{k}]")) && !doc.contains(&format!("{k} ="))).collect();
    assert!(missing.is_empty(), "keys missing from docs/launch-files.md: {missing:?}");
}
