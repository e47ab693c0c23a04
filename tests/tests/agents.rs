//! Learner processes across runs: checkpoints, `--resume`, evaluation mode, the results a run
//! leaves (trials, learning curve, agent records) and `rivals experiment`.

use std::path::Path;
use std::process::Command;

use rivals_tests::{Scratch, assert_nothing_left, bin, logged_pids, rivals, unique_run_id};

fn launch_file(name: &str) -> String {
    format!("{}/../launch/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs `sim.toml` with `sets`; returns (success, stdout + stderr, run dir).
fn run_sim(s: &Scratch, sets: &[String]) -> (bool, String, std::path::PathBuf) {
    let id = unique_run_id("agent");
    let file = launch_file("sim.toml");
    let mut args = vec!["launch", file.as_str(), "--run-id", id.as_str()];
    for set in sets {
        args.extend(["--set", set.as_str()]);
    }
    let out = rivals(s, &args);
    let dir = s.path.join("runs").join(&id);
    assert_nothing_left(&id, &logged_pids(&dir));
    let text = format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text, dir)
}

/// Total experiences the passer's final line reports.
fn passer_experiences(output: &str) -> u64 {
    let line = output.lines().find(|l| l.starts_with("[passer] ") && l.contains("experiences per module")).unwrap_or_else(|| panic!("no passer line in {output}"));
    let list = line.rsplit('[').next().unwrap().trim_end_matches(']');
    list.split(',').map(|v| v.trim().parse::<u64>().unwrap()).sum()
}

fn passer_args(extra: &[&str]) -> String {
    let mut args = vec!["--role", "passer", "--policy", "learn", "--actions", "macro", "--modules", "2"];
    args.extend(extra);
    format!("process.passer.args=[{}]", args.iter().map(|a| format!("{a:?}")).collect::<Vec<_>>().join(", "))
}

#[test]
fn a_run_leaves_results_and_resume_continues_from_the_checkpoint() {
    let s = Scratch::new("resume");
    let (ok, first, dir) = run_sim(&s, &["run.trials=4".into()]);
    assert!(ok, "{first}");
    // What the run leaves for people.
    let trials = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    assert_eq!(trials.lines().count(), 5, "header + 4 trials: {trials}");
    // A receiver is named exactly on the passer's successes.
    assert!(trials.starts_with("trial,outcome,frames,receiver\n"), "{trials}");
    for row in trials.lines().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f[1] == "passer", f[3] == "left" || f[3] == "right", "{row}");
    }
    assert!(dir.join("learning_curve.png").metadata().unwrap().len() > 1000);
    let summary = std::fs::read_to_string(dir.join("summary.toml")).unwrap();
    assert!(summary.contains("[results]") && summary.contains("trials = 4"), "{summary}");
    let records = std::fs::read_to_string(dir.join("agents").join("passer.trials.csv")).unwrap();
    assert!(records.starts_with("trial,outcome,frames,blocked,decisions,module0_frames,module1_frames"), "{records}");
    assert_eq!(records.lines().count(), 5);
    let learnt = passer_experiences(&first);
    assert!(learnt > 0);

    // Resuming continues from the saved system: the new run adds to its experiences.
    let ckpt = dir.join("checkpoints").join("passer.ckpt");
    let ckpt = ckpt.to_str().unwrap();
    let (ok, resumed, dir2) = run_sim(&s, &["run.trials=2".into(), passer_args(&["--resume", ckpt])]);
    assert!(ok, "{resumed}");
    assert!(passer_experiences(&resumed) > learnt, "resumed from {learnt}: {resumed}");

    // Evaluation: frozen, so the experiences stay as loaded and no checkpoint is written.
    let (ok, frozen, dir3) = run_sim(&s, &["run.trials=2".into(), passer_args(&["--resume", ckpt, "--eval", "--use-modules", "0"])]);
    assert!(ok, "{frozen}");
    assert_eq!(passer_experiences(&frozen), learnt, "{frozen}");
    assert!(!dir3.join("checkpoints").join("passer.ckpt").exists());
    assert!(dir2.join("checkpoints").join("passer.ckpt").exists());

    // A corrupt checkpoint stops the run with an error naming the file.
    let bad = s.write("bad.ckpt", "not a checkpoint at all");
    let bad = bad.to_str().unwrap();
    let (ok, failed, dir4) = run_sim(&s, &["run.trials=2".into(), passer_args(&["--resume", bad])]);
    assert!(!ok, "{failed}");
    let log = std::fs::read_to_string(dir4.join("logs").join("passer.log")).unwrap();
    assert!(log.contains("bad.ckpt"), "{log}");
    assert!(!log.contains('\x1b'), "no colour codes in a log file: {log:?}");
}

fn file_len(p: &Path) -> u64 {
    p.metadata().map(|m| m.len()).unwrap_or(0)
}

#[test]
fn an_experiment_runs_the_launcher_and_writes_data_plots_and_a_report() {
    let s = Scratch::new("exp");
    let out = s.path.join("exp");
    let out_s = out.to_str().unwrap();
    let r = rivals(&s, &["experiment", "fig13", "--seeds", "2", "--trials", "3", "--out", out_s, "--jobs", "2"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(out.join("fig13.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "header + 3 trials: {csv}");
    assert!(file_len(&out.join("fig13.png")) > 1000);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Fig. 13") && report.contains("reproduced"), "{report}");
    let runs: Vec<_> = std::fs::read_dir(out.join("runs")).unwrap().flatten().collect();
    assert_eq!(runs.len(), 2, "one run per seed");
    for run in &runs {
        let id = run.file_name().to_string_lossy().to_string();
        assert_nothing_left(&id, &logged_pids(&run.path()));
    }
    // A second invocation over the same directory reuses the finished runs.
    let before = std::fs::read_to_string(runs[0].path().join("manifest.toml")).unwrap();
    let r = rivals(&s, &["experiment", "fig13", "--seeds", "2", "--trials", "3", "--out", out_s]);
    assert!(r.status.success());
    assert_eq!(std::fs::read_to_string(runs[0].path().join("manifest.toml")).unwrap(), before, "the run was reused, not made again");
    // Bad arguments are refused before anything runs.
    let r = rivals(&s, &["experiment", "fig13", "--seeds", "0", "--out", out_s]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--seeds"));
}

/// Runs each line of `file` (in `dir`) two at a time with GNU parallel, or with `xargs -P 2`
/// where GNU parallel is not installed (both run the plan's command lines as they are).
fn run_stage(dir: &Path, file: &str, bin_dir: &Path) -> String {
    let path = format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap_or_default());
    let gnu = Command::new("parallel").arg("--version").output().is_ok_and(|o| o.status.success());
    let script = if gnu { format!("parallel -j2 --halt now,fail=1 < {file}") } else { format!("xargs -P 2 -I CMD sh -c CMD < {file}") };
    let out = Command::new("sh").arg("-c").arg(&script).current_dir(dir).env("PATH", path).output().unwrap();
    assert!(out.status.success(), "{script}: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    if gnu { "GNU parallel" } else { "xargs -P 2" }.to_string()
}

/// The report of `dir` without its first lines (how and how fast it was made).
fn report_body(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("report.md")).unwrap().lines().skip(3).collect::<Vec<_>>().join("\n")
}

#[test]
fn a_plan_run_by_a_scheduler_gives_the_same_report_and_its_report_names_missing_and_foreign_runs() {
    let s = Scratch::new("plan");
    let args = ["table1", "--seeds", "1", "--trials", "4", "--eval-trials", "2"];
    let (direct, planned) = (s.path.join("direct"), s.path.join("planned"));
    let experiment = |first: &[&str], dir: &Path| {
        let all: Vec<&str> = first.iter().copied().chain(args).chain(["--out", dir.to_str().unwrap()]).collect();
        rivals(&s, &all)
    };
    let r = experiment(&["experiment"], &direct);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = experiment(&["experiment", "plan"], &planned);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stage1 = std::fs::read_to_string(planned.join("stage-1.txt")).unwrap();
    let stage2 = std::fs::read_to_string(planned.join("stage-2.txt")).unwrap();
    assert_eq!((stage1.lines().count(), stage2.lines().count()), (1, 9), "one training, then nine evaluations");
    assert!(stage2.lines().all(|l| l.starts_with("rivals launch launch/t1-s1-")), "{stage2}");

    // Nothing ran yet: the report names every missing run and still writes.
    let report = |dir: &Path| rivals(&s, &["experiment", "report", dir.to_str().unwrap()]);
    let r = report(&planned);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(std::fs::read_to_string(planned.join("report.md")).unwrap().contains("not made"));

    let bin_dir = bin("rivals").parent().unwrap().to_path_buf();
    let how = run_stage(&planned, "stage-1.txt", &bin_dir);
    run_stage(&planned, "stage-2.txt", &bin_dir);
    eprintln!("the plan ran with {how}");
    let r = report(&planned);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for csv in ["table1.csv", "table1_seeds.csv"] {
        assert_eq!(std::fs::read_to_string(planned.join(csv)).unwrap(), std::fs::read_to_string(direct.join(csv)).unwrap(), "{csv}");
    }
    assert_eq!(report_body(&planned), report_body(&direct));

    // One evaluation missing: the report says which and leaves Table I out.
    let runs = planned.join("runs");
    let gone = runs.join(stage2.lines().next().unwrap().split(' ').nth(4).unwrap());
    let kept = s.path.join("kept-run");
    std::fs::rename(&gone, &kept).unwrap();
    let r = report(&planned);
    assert!(r.status.success());
    let text = std::fs::read_to_string(planned.join("report.md")).unwrap();
    let id = gone.file_name().unwrap().to_str().unwrap();
    assert!(text.contains("not made") && text.contains(id), "{text}");
    // A directory holding another run under the plan's id is refused, naming it.
    std::fs::rename(&kept, &gone).unwrap();
    let manifest = gone.join("manifest.toml");
    let edited = std::fs::read_to_string(&manifest).unwrap().replacen("trials = 2", "trials = 3", 1);
    std::fs::write(&manifest, edited).unwrap();
    let r = report(&planned);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains(id) && err.contains("not the run of this plan") && err.contains("trials = 3"), "{err}");
}
