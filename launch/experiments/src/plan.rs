//! `rivals experiment plan` and `rivals experiment report`: an experiment as self-contained
//! command lines for an existing scheduler (GNU parallel, a Slurm job array, ...), and its
//! report from whatever run directories came back.
//!
//! A plan directory holds `launch/<run-id>.toml` (one launch file per run), `stage-1.txt` (the
//! training runs) and `stage-2.txt` (the evaluations, which read stage 1's checkpoints through
//! `${launch_dir}/../runs/...`), one `rivals launch` command per line, run from the plan
//! directory; and `plan.toml` (the experiment's arguments and run ids), which `report` reads.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Parser;
use serde::{Deserialize, Serialize};

use crate::jobs::{Job, Mode};
use crate::{Context, ExperimentArgs, ExperimentError, Which, context, fig8, fig9, fig13, selection, table1, tag_of, write_report};

/// `plan.toml`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    /// The experiment's arguments, as given after `rivals experiment plan` (`--out` left out).
    pub args: Vec<String>,
    /// The tag of the run ids.
    pub tag: String,
    /// Run ids per stage; a stage starts when the one before it has finished.
    pub stages: Vec<Vec<String>>,
}

/// The plan's file name.
pub const PLAN_FILE: &str = "plan.toml";

/// The runs of the selection by stage: trainings first, then the evaluations that read their
/// checkpoints. A run needed twice (Fig. 9 trains on Fig. 8's first run) is listed once.
fn stages(cx: &Context, which: Which) -> Result<[Vec<Job>; 2], ExperimentError> {
    let (mut first, mut second) = (Vec::new(), Vec::new());
    for w in selection(which) {
        match w {
            Which::Fig8 => first.extend(fig8::all_jobs(cx)),
            Which::Fig13 => first.extend(fig13::jobs(cx)),
            Which::Fig9 => {
                let train = fig9::train_job(cx)?;
                second.push(fig9::eval_job(cx, &train));
                first.push(train);
            }
            Which::Table1 => {
                first.extend(fig13::jobs(cx));
                second.extend(table1::eval_jobs(cx).into_iter().map(|(_, _, _, job)| job));
            }
            Which::All => unreachable!("selection expands all"),
        }
    }
    let dedup = |jobs: &mut Vec<Job>| {
        let mut seen = std::collections::HashSet::new();
        jobs.retain(|j| seen.insert(j.run_id.clone()));
    };
    dedup(&mut first);
    dedup(&mut second);
    Ok([first, second])
}

fn write(path: &Path, text: &str) -> Result<(), ExperimentError> {
    std::fs::write(path, text).map_err(|source| ExperimentError::Io { path: path.to_path_buf(), source })
}

/// Writes the plan of `args` into `args.out`; `given` are the arguments as typed (kept in
/// `plan.toml` for the report). Returns the plan directory.
pub fn plan(args: &ExperimentArgs, given: &[String]) -> Result<PathBuf, ExperimentError> {
    let tag = tag_of(&args.out);
    let cx = context(args, tag.clone(), Mode::Report)?;
    let launch_dir = args.out.join("launch");
    std::fs::create_dir_all(&launch_dir).map_err(|source| ExperimentError::Io { path: launch_dir.clone(), source })?;
    let stages = stages(&cx, args.which)?;
    for (n, jobs) in stages.iter().enumerate() {
        let mut lines = String::new();
        for job in jobs {
            write(&launch_dir.join(format!("{}.toml", job.run_id)), &job.launch_text())?;
            let _ = writeln!(lines, "rivals launch launch/{id}.toml --run-id {id} --runs-dir runs --quiet", id = job.run_id);
        }
        write(&args.out.join(format!("stage-{}.txt", n + 1)), &lines)?;
    }
    let kept: Vec<String> = without_out(given);
    let file = PlanFile { args: kept, tag, stages: stages.iter().map(|s| s.iter().map(|j| j.run_id.clone()).collect()).collect() };
    write(&args.out.join(PLAN_FILE), &toml::to_string(&file).expect("a plan serialises"))?;
    Ok(args.out.clone())
}

/// `given` without `--out DIR` / `--out=DIR` (the report names its directory itself).
fn without_out(given: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    let mut skip = false;
    for a in given {
        if skip {
            skip = false;
        } else if a == "--out" {
            skip = true;
        } else if !a.starts_with("--out=") {
            out.push(a.clone());
        }
    }
    out
}

/// Builds the report of the plan in `dir` from the run directories in `dir/runs` (copied back
/// from any host): parts whose runs are all there are made, the others are named with their
/// missing runs; a run directory that is not the plan's run is refused.
pub fn report(dir: &Path) -> Result<PathBuf, ExperimentError> {
    let path = dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| ExperimentError::Io { path: path.clone(), source })?;
    let file: PlanFile = toml::from_str(&text).map_err(|e| ExperimentError::Data { path: path.clone(), line: 0, message: e.message().to_string() })?;
    let argv = std::iter::once("rivals experiment".to_string()).chain(file.args.iter().cloned()).chain(["--out".to_string(), dir.display().to_string()]);
    let args = ExperimentArgs::try_parse_from(argv).map_err(|e| ExperimentError::Data { path: path.clone(), line: 0, message: format!("args: {}", e.to_string().trim()) })?;
    let cx = context(&args, file.tag, Mode::Report)?;
    write_report(&cx, &args)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_output_directory_is_left_out_of_the_kept_arguments() {
        let given: Vec<String> = ["table1", "--out", "x", "--seeds", "2", "--out=y"].map(String::from).to_vec();
        assert_eq!(without_out(&given), ["table1", "--seeds", "2"]);
    }
}
