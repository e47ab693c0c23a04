//! Fig. 13: simultaneous learning of both agents (two modules each, macro actions, no
//! schedule): both success rates and the draws over the trials, mean and spread over seeds.

use std::fmt::Write as _;
use std::path::PathBuf;

use super::data::{mean_over, outcomes, spread, window_rate};
use super::jobs::{AgentSpec, Job};
use super::{Context, Section, check, spread_series, write_spread_csv};
use rivals::plot::{Chart, Series, line_chart};

use crate::ExperimentError;

/// The training runs (also the starting point of Table I).
pub fn jobs(cx: &Context) -> Vec<Job> {
    (1..=cx.seeds)
        .map(|seed| Job {
            run_id: cx.ws.run_id(&format!("f13-s{seed}")),
            trials: cx.trials,
            seed: seed as u64,
            passer: AgentSpec::new(&["--policy", "learn", "--actions", "macro", "--modules", "2"]),
            interceptor: AgentSpec::new(&["--policy", "learn", "--actions", "macro", "--modules", "2"]),
        })
        .collect()
}

/// Runs (or reuses) the training runs; returns their directories.
pub fn train(cx: &Context) -> Result<Vec<PathBuf>, ExperimentError> {
    let jobs = jobs(cx);
    cx.ws.run(&format!("fig13: {} runs", jobs.len()), &jobs, &cx.bar)
}

/// Writes `fig13.csv`, `fig13.png`; returns the report section.
pub fn run(cx: &Context) -> Result<Section, ExperimentError> {
    let dirs = train(cx)?;
    let kinds = ["passer", "interceptor", "draw"];
    let mut curves = Vec::new();
    for k in kinds {
        let mut seeds = Vec::new();
        for d in &dirs {
            seeds.push(window_rate(&outcomes(d)?, k, 50));
        }
        curves.push(spread(&seeds));
    }
    let n = curves.iter().map(Vec::len).min().unwrap_or(0);
    write_spread_csv(&cx.out().join("fig13.csv"), &kinds.map(String::from), &curves)?;
    let series: Vec<Series> = kinds.iter().zip(&curves).map(|(k, c)| spread_series(format!("{k} success").replace("draw success", "draw"), c, cx.seeds > 1)).collect();
    let title = format!("Fig. 13: simultaneous learning, rates over the last 50 trials, {} seed(s)", cx.seeds);
    line_chart(&cx.out().join("fig13.png"), &Chart { title: &title, x_label: "trial", y_label: "rate", y_range: Some((0.0, 1.0)), markers: Vec::new() }, &series)?;

    let mean = |c: usize, a: usize, b: usize| mean_over(&curves[c].iter().map(|v| v.0).collect::<Vec<_>>(), a, b);
    let tail = n.saturating_sub(99).max(1);
    let head = 200.min(n);
    let mut md = String::new();
    let _ = writeln!(md, "Both agents learn from scratch with two modules and macro actions, {} trials, {} seed(s) (mean over seeds of the rate over the last 50 trials):\n", cx.trials, cx.seeds);
    let _ = writeln!(md, "| trials | passer | interceptor | draw |\n|---|---|---|---|");
    for (label, a, b) in [("1-200", 1, head), ("the last 100", tail, n), ("all", 1, n)] {
        let _ = writeln!(md, "| {label} | {:.2} | {:.2} | {:.2} |", mean(0, a, b), mean(1, a, b), mean(2, a, b));
    }
    let _ = writeln!(md, "\n![fig13](fig13.png)\n\nPaper's claims, checked on these numbers:\n");
    check(&mut md, mean(1, 1, head) > mean(0, 1, head), &format!("the interceptor leads at first (trials 1-200: interceptor {:.2}, passer {:.2})", mean(1, 1, head), mean(0, 1, head)));
    let (p, i) = (mean(0, tail, n), mean(1, tail, n));
    check(&mut md, (p - i).abs() <= 0.10, &format!("both success rates end about equal, within 10 points (last 100 trials: passer {p:.2}, interceptor {i:.2})"));
    let max_sum = (50.min(n)..n).map(|t| curves[0][t].0 + curves[1][t].0).fold(0.0, f64::max);
    check(&mut md, max_sum < 1.0 && mean(2, tail, n) > 0.0, &format!("their sum stays below 1 (largest sum of the mean curves after trial 50: {max_sum:.2}; draws in the last 100 trials: {:.2})", mean(2, tail, n)));
    Ok(Section { title: "Fig. 13: simultaneous learning".into(), markdown: md })
}
