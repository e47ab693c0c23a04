//! Fig. 13: simultaneous learning of both agents (two modules each, macro actions, no
//! schedule): both success rates and the draws over the trials, mean and spread over seeds.

use std::fmt::Write as _;
use std::path::PathBuf;

use super::data::{acting_modules, fmt_interval, mean_over, module_experiences, outcomes, pass_receivers, specialises, spread, t_interval, window_rate};
use super::jobs::{AgentSpec, Job};
use super::{Context, Section, check, check_paired, spread_series, write_spread_csv};
use rivals::plot::{Chart, Series, line_chart};

use crate::ExperimentError;

/// The training runs (also the starting point of Table I).
pub fn jobs(cx: &Context) -> Vec<Job> {
    cx.seed_list()
        .map(|seed| Job {
            run_id: cx.ws.run_id(&format!("f13-s{seed}")),
            trials: cx.trials,
            seed: seed as u64,
            sim: Vec::new(),
            passer: AgentSpec::new(&cx.learner(&["--policy", "learn", "--actions", "macro", "--modules", "2"])),
            interceptor: AgentSpec::new(&cx.learner(&["--policy", "learn", "--actions", "macro", "--modules", "2"])),
        })
        .collect()
}

/// One seed's training run, summarised (`fig13_seeds.csv`).
#[derive(serde::Serialize)]
struct SeedRow {
    seed: u32,
    passer_first200: f64,
    interceptor_first200: f64,
    passer_last100: f64,
    interceptor_last100: f64,
    draw_last100: f64,
    passer_specialised: bool,
    interceptor_specialised: bool,
    passer_module_experiences: String,
    interceptor_module_experiences: String,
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
    line_chart(
        &cx.out().join("fig13.png"),
        &Chart { title: &title, x_label: "trial", y_label: "rate", y_range: Some((0.0, 1.0)), markers: Vec::new(), band_legend: Some(super::SPREAD_BANDS) },
        &series,
    )?;

    let mean = |c: usize, a: usize, b: usize| mean_over(&curves[c].iter().map(|v| v.mean).collect::<Vec<_>>(), a, b);
    let tail = n.saturating_sub(99).max(1);
    let head = 200.min(n);
    // Per seed: the rates over the first 200 and the last 100 trials, and whether each agent's
    // second module specialises (its most acting module differs by the receiver the passer
    // passes to, over the last 500 trials).
    let mut seed_rows = Vec::new();
    for (d, seed) in dirs.iter().zip(cx.seed_list()) {
        let o = outcomes(d)?;
        let rate = |k: &str, a: usize, b: usize| mean_over(&o.iter().map(|x| (x == k) as u8 as f64).collect::<Vec<_>>(), a, b);
        let receivers = pass_receivers(d)?;
        let last = (o.len().saturating_sub(499).max(1) as u32)..=o.len() as u32;
        seed_rows.push(SeedRow {
            seed,
            passer_first200: rate("passer", 1, head),
            interceptor_first200: rate("interceptor", 1, head),
            passer_last100: rate("passer", tail, n),
            interceptor_last100: rate("interceptor", tail, n),
            draw_last100: rate("draw", tail, n),
            passer_specialised: specialises(&acting_modules(d, "passer")?, last.clone(), &receivers, 5),
            interceptor_specialised: specialises(&acting_modules(d, "interceptor")?, last, &receivers, 5),
            passer_module_experiences: format!("{:?}", module_experiences(d, "passer")?),
            interceptor_module_experiences: format!("{:?}", module_experiences(d, "interceptor")?),
        });
    }
    rivals::results::write_csv(&cx.out().join("fig13_seeds.csv"), &seed_rows)?;
    let col = |f: fn(&SeedRow) -> f64| seed_rows.iter().map(f).collect::<Vec<f64>>();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Both agents learn from scratch with two modules and macro actions, {} trials, {} seed(s). Per seed, the outcome rates over the trials named; mean over seeds with its 95 % t-interval:\n",
        cx.trials, cx.seeds
    );
    let _ = writeln!(md, "| trials | passer | interceptor | draw |\n|---|---|---|---|");
    let _ = writeln!(
        md,
        "| 1-{head} | {} | {} | {} |",
        fmt_interval(&col(|r| r.passer_first200)),
        fmt_interval(&col(|r| r.interceptor_first200)),
        fmt_interval(&col(|r| 1.0 - r.passer_first200 - r.interceptor_first200))
    );
    let _ = writeln!(md, "| the last 100 | {} | {} | {} |", fmt_interval(&col(|r| r.passer_last100)), fmt_interval(&col(|r| r.interceptor_last100)), fmt_interval(&col(|r| r.draw_last100)));
    let spec = |f: fn(&SeedRow) -> bool| seed_rows.iter().filter(|r| f(r)).count();
    let _ = writeln!(
        md,
        "\nA second module specialises (the module acting most differs by the receiver the passer passes to, last 500 trials) in {} of {} seeds for the passer and {} of {} for the interceptor; per-seed values in `fig13_seeds.csv`.",
        spec(|r| r.passer_specialised),
        seed_rows.len(),
        spec(|r| r.interceptor_specialised),
        seed_rows.len()
    );
    let _ = writeln!(md, "\n![fig13](fig13.png)\n\nPaper's claims, checked on these numbers (means over seeds):\n");
    let avg = |f: fn(&SeedRow) -> f64| t_interval(&col(f)).0;
    let (p0, i0) = (avg(|r| r.passer_first200), avg(|r| r.interceptor_first200));
    let leads = col(|r| r.interceptor_first200 - r.passer_first200);
    check_paired(&mut md, &format!("the interceptor leads at first (trials 1-{head}: interceptor {i0:.2}, passer {p0:.2})"), &leads, (0.0, f64::INFINITY));
    let (p, i) = (avg(|r| r.passer_last100), avg(|r| r.interceptor_last100));
    let apart = col(|r| r.passer_last100 - r.interceptor_last100);
    check_paired(&mut md, &format!("both success rates end about equal, within 10 points (last 100 trials: passer {p:.2}, interceptor {i:.2})"), &apart, (-0.10, 0.10));
    let max_sum = (50.min(n)..n).map(|t| curves[0][t].mean + curves[1][t].mean).fold(0.0, f64::max);
    check(
        &mut md,
        max_sum < 1.0 && mean(2, tail, n) > 0.0,
        &format!("their sum stays below 1 (largest sum of the mean curves after trial 50: {max_sum:.2}; draws in the last 100 trials: {:.2})", mean(2, tail, n)),
    );
    Ok(Section { title: "Fig. 13: simultaneous learning".into(), markdown: md })
}
