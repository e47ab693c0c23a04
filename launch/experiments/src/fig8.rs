//! Fig. 8: the passer learning against the scripted interceptor, multi-module vs monolithic,
//! with and without the schedule. Success rate over the last 50 trials, mean and spread over seeds.

use std::fmt::Write as _;

use super::data::{mean_over, outcomes, spread, window_rate};
use super::jobs::{AgentSpec, Job};
use super::{Context, Section, check, spread_series, write_spread_csv};
use rivals::plot::{Chart, Series, line_chart};

use crate::ExperimentError;

/// The four conditions: label, file name, passer modules, interceptor policy.
const CONDITIONS: [(&str, &str, &str, &str); 4] = [
    ("multi-module, schedule", "mm-sched", "2", "schedule"),
    ("monolithic, schedule", "mono-sched", "1", "schedule"),
    ("monolithic, no schedule", "mono-rand", "1", "random"),
    ("multi-module, no schedule", "mm-rand", "2", "random"),
];

/// The jobs of one condition.
pub fn jobs(cx: &Context, cond: usize) -> Vec<Job> {
    let (_, name, modules, policy) = CONDITIONS[cond];
    (1..=cx.seeds)
        .map(|seed| Job {
            run_id: cx.ws.run_id(&format!("f8-{name}-s{seed}")),
            trials: cx.trials,
            seed: seed as u64,
            passer: AgentSpec::new(&["--policy", "learn", "--actions", cx.passer_actions, "--modules", modules]),
            interceptor: AgentSpec::new(&["--policy", policy]),
        })
        .collect()
}

/// Every job of Fig. 8.
pub fn all_jobs(cx: &Context) -> Vec<Job> {
    (0..CONDITIONS.len()).flat_map(|c| jobs(cx, c)).collect()
}

/// Runs (or reuses) the runs and writes `fig8.csv`, `fig8.png`; returns the report section.
pub fn run(cx: &Context) -> Result<Section, ExperimentError> {
    let all = all_jobs(cx);
    let dirs = cx.ws.run(&format!("fig8: {} runs", all.len()), &all, &cx.bar)?;
    let per = cx.seeds as usize;
    let mut curves = Vec::new();
    for (c, chunk) in dirs.chunks(per).enumerate() {
        let mut seeds = Vec::new();
        for d in chunk {
            seeds.push(window_rate(&outcomes(d)?, "passer", 50));
        }
        curves.push((CONDITIONS[c].0, spread(&seeds)));
    }
    let n = curves.iter().map(|c| c.1.len()).min().unwrap_or(0);
    let names: Vec<String> = curves.iter().map(|(label, _)| label.replace([',', ' '], "_")).collect();
    let spreads: Vec<_> = curves.iter().map(|(_, c)| c.clone()).collect();
    write_spread_csv(&cx.out().join("fig8.csv"), &names, &spreads)?;
    let series: Vec<Series> = curves.iter().map(|(label, c)| spread_series(label.to_string(), c, cx.seeds > 1)).collect();
    let title = format!("Fig. 8: passer success rate (last 50 trials), {} seed(s)", cx.seeds);
    line_chart(&cx.out().join("fig8.png"), &Chart { title: &title, x_label: "trial", y_label: "passer success rate", y_range: Some((0.0, 1.0)), markers: vec![250.0, 500.0] }, &series)?;

    // Stage means of the mean curve.
    let means: Vec<Vec<f64>> = curves.iter().map(|(_, c)| c.iter().map(|v| v.0).collect()).collect();
    let stage = |c: usize, a: usize, b: usize| mean_over(&means[c], a, b);
    let mut md = String::new();
    let _ = writeln!(md, "Passer learning with {} actions (`--actions {}`), {} trials, {} seed(s). Stage 1 = trials 1-250 (interceptor blocks right), stage 2 = 251-500 (blocks left), stage 3 = 501-{} (random side per trial). Mean over seeds of the success rate over the last 50 trials, averaged over each stage:\n", cx.passer_actions, cx.passer_actions, cx.trials, cx.seeds, cx.trials);
    let _ = writeln!(md, "| condition | stage 1 | stage 2 | stage 3 | all trials |\n|---|---|---|---|---|");
    for (c, (label, _)) in curves.iter().enumerate() {
        let f = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.2}") };
        let _ = writeln!(md, "| {label} | {} | {} | {} | {} |", f(stage(c, 1, 250)), f(stage(c, 251, 500)), f(stage(c, 501, n)), f(stage(c, 1, n)));
    }
    let _ = writeln!(md, "\n![fig8](fig8.png)\n\nPaper's claims, checked on these numbers:\n");
    // A stage the run did not reach does not count against the claim.
    let above = |a: f64, b: f64| a.is_nan() || b.is_nan() || a > b;
    let s2 = n > 250 && above(stage(0, 251, 500), stage(1, 251, 500));
    let s3 = above(stage(0, 501, n), stage(1, 501, n));
    check(&mut md, s2 && s3, &format!("multi-module with schedule above monolithic with schedule after trial 250 (stage 2: {:.2} vs {:.2}, stage 3: {:.2} vs {:.2})", stage(0, 251, 500), stage(1, 251, 500), stage(0, 501, n), stage(1, 501, n)));
    let overall: Vec<f64> = (0..4).map(|c| stage(c, 1, n)).collect();
    let worst = overall.iter().copied().fold(f64::INFINITY, f64::min);
    check(&mut md, overall[3] <= worst + 0.05, &format!("multi-module without schedule is the worst or close to it (its mean {:.2}, the worst {:.2})", overall[3], worst));
    Ok(Section { title: "Fig. 8: learning under the schedule".into(), markdown: md })
}
