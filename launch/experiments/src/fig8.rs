//! Fig. 8: the passer learning against the scripted interceptor, multi-module vs monolithic,
//! with and without the schedule. Success rate over the last 50 trials, mean and spread over seeds.

use std::fmt::Write as _;

use super::data::{acting_modules, blocked_sides, fmt_interval, mean_over, module_experiences, outcomes, specialises, spread, t_interval, window_rate};
use super::jobs::{AgentSpec, Job};
use super::{Context, Section, Verdict, spread_series, write_spread_csv};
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
    cx.fig8_seed_list()
        .map(|seed| Job {
            run_id: cx.ws.run_id(&format!("f8-{name}-s{seed}")),
            trials: cx.trials,
            seed: seed as u64,
            sim: cx.sec4_sim(),
            passer: AgentSpec::new(&cx.learner(&["--policy", "learn", "--actions", cx.passer_actions, "--modules", modules])),
            interceptor: AgentSpec::new(&["--policy", policy]),
        })
        .collect()
}

/// Every job of Fig. 8.
pub fn all_jobs(cx: &Context) -> Vec<Job> {
    (0..CONDITIONS.len()).flat_map(|c| jobs(cx, c)).collect()
}

/// One seed's run of one condition, summarised.
#[derive(serde::Serialize)]
struct SeedRow {
    condition: &'static str,
    seed: u32,
    stage1: f64,
    stage2: f64,
    stage3: f64,
    all: f64,
    /// The passer's acting module differs by the blocked side in stage 3.
    specialised: bool,
    module_experiences: String,
}

/// Runs (or reuses) the runs and writes `fig8.csv`, `fig8_seeds.csv`, `fig8.png`; returns the
/// report section.
pub fn run(cx: &Context) -> Result<Section, ExperimentError> {
    let all = all_jobs(cx);
    let dirs = cx.ws.run(&format!("fig8: {} runs", all.len()), &all, &cx.bar)?;
    let per = cx.fig8_seeds as usize;
    let mut curves = Vec::new();
    let mut seed_rows = Vec::new();
    for (c, chunk) in dirs.chunks(per).enumerate() {
        let mut seeds = Vec::new();
        for (d, seed) in chunk.iter().zip(cx.fig8_seed_list()) {
            let curve = window_rate(&outcomes(d)?, "passer", 50);
            let n = curve.len();
            let specialised = CONDITIONS[c].2 != "1" && specialises(&acting_modules(d, "passer")?, 501..=n as u32, &blocked_sides(d)?, 10);
            let experiences = module_experiences(d, "passer")?;
            seed_rows.push(SeedRow {
                condition: CONDITIONS[c].0,
                seed,
                stage1: mean_over(&curve, 1, 250),
                stage2: mean_over(&curve, 251, 500),
                stage3: mean_over(&curve, 501, n),
                all: mean_over(&curve, 1, n),
                specialised,
                module_experiences: format!("{experiences:?}"),
            });
            seeds.push(curve);
        }
        curves.push((CONDITIONS[c].0, spread(&seeds)));
    }
    let names: Vec<String> = curves.iter().map(|(label, _)| label.replace([',', ' '], "_")).collect();
    let spreads: Vec<_> = curves.iter().map(|(_, c)| c.clone()).collect();
    write_spread_csv(&cx.out().join("fig8.csv"), &names, &spreads)?;
    let series: Vec<Series> = curves.iter().map(|(label, c)| spread_series(label.to_string(), c, cx.fig8_seeds > 1)).collect();
    let title = format!("Fig. 8: passer success rate (last 50 trials), {} seed(s)", cx.fig8_seeds);
    line_chart(
        &cx.out().join("fig8.png"),
        &Chart { title: &title, x_label: "trial", y_label: "passer success rate", y_range: Some((0.0, 1.0)), markers: vec![250.0, 500.0], band_legend: Some(super::SPREAD_BANDS) },
        &series,
    )?;

    // Per condition and stage: the per-seed stage means.
    let of = |c: usize, f: fn(&SeedRow) -> f64| seed_rows.iter().filter(|r| r.condition == CONDITIONS[c].0).map(f).collect::<Vec<f64>>();
    const STAGES: [fn(&SeedRow) -> f64; 4] = [|r| r.stage1, |r| r.stage2, |r| r.stage3, |r| r.all];
    let stage = |c: usize, k: usize| t_interval(&of(c, STAGES[k])).0;
    let mut md = String::new();
    let success = if cx.pass_success == "kick" {
        "kicked the ball without interception (`--pass-success kick`, the paper's definition)"
    } else {
        "the ball reached a receiver without interception (`--pass-success receiver`)"
    };
    let _ = writeln!(
        md,
        "Passer learning with {} actions (`--actions {}`), {} trials, {} seed(s) ({}-{}); success = {success}. Stage 1 = trials 1-250 (interceptor blocks right), stage 2 = 251-500 (blocks left), stage 3 = 501-{} (random side per trial). Per seed, the success rate over the last 50 trials averaged over each stage; the table gives the mean over seeds with its 95 % t-interval, and the seeds in which the passer's second module specialises (the module acting most in stage 3 differs by the blocked side):\n",
        cx.passer_actions,
        cx.passer_actions,
        cx.trials,
        cx.fig8_seeds,
        cx.first_seed,
        cx.first_seed + cx.fig8_seeds - 1,
        cx.trials
    );
    let _ = writeln!(md, "| condition | stage 1 | stage 2 | stage 3 | all trials | second module specialises |\n|---|---|---|---|---|---|");
    for (c, (label, _)) in curves.iter().enumerate() {
        let rows: Vec<&SeedRow> = seed_rows.iter().filter(|r| r.condition == CONDITIONS[c].0).collect();
        let spec = if CONDITIONS[c].2 == "1" { "-".to_string() } else { format!("{} of {}", rows.iter().filter(|r| r.specialised).count(), rows.len()) };
        let _ = writeln!(
            md,
            "| {label} | {} | {} | {} | {} | {spec} |",
            fmt_interval(&of(c, |r| r.stage1)),
            fmt_interval(&of(c, |r| r.stage2)),
            fmt_interval(&of(c, |r| r.stage3)),
            fmt_interval(&of(c, |r| r.all))
        );
    }
    rivals::results::write_csv(&cx.out().join("fig8_seeds.csv"), &seed_rows)?;
    let _ = writeln!(md, "\n![fig8](fig8.png)\n\nPaper's claims, checked on the per-seed differences between conditions (paired by seed):\n");
    // Each claim compares conditions on the same seeds: it is decided on the per-seed
    // differences (paired by seed) and their 95 % t-intervals. A stage the runs did not reach
    // does not count.
    let paired = |a: usize, b: usize, k: usize| -> Vec<f64> {
        let value = |c: usize, seed: u32| seed_rows.iter().find(|r| r.condition == CONDITIONS[c].0 && r.seed == seed).map(STAGES[k]);
        cx.fig8_seed_list().filter_map(|seed| Some(value(a, seed)? - value(b, seed)?)).filter(|d| !d.is_nan()).collect()
    };
    let mut above = Vec::new();
    for (k, name) in [(1, "stage 2"), (2, "stage 3")] {
        let d = paired(0, 1, k);
        if !d.is_empty() {
            let (v, m, h) = Verdict::over_seeds(&d, (0.0, f64::INFINITY));
            above.push((v, format!("{name}: {:.2} vs {:.2}, paired difference {m:+.2} +- {h:.2}", stage(0, k), stage(1, k))));
        }
    }
    claim(&mut md, "multi-module with schedule above monolithic with schedule after trial 250", &above);
    let overall: Vec<f64> = (0..4).map(|c| stage(c, 3)).collect();
    let mut worst = Vec::new();
    for c in 0..3 {
        let d = paired(3, c, 3);
        if !d.is_empty() {
            let (v, m, h) = Verdict::over_seeds(&d, (f64::NEG_INFINITY, 0.05));
            worst.push((v, format!("against {}: {:.2} vs {:.2}, paired difference {m:+.2} +- {h:.2}", CONDITIONS[c].0, overall[3], overall[c])));
        }
    }
    claim(&mut md, &format!("multi-module without schedule is the worst or close to it, within 0.05 of every other condition over all trials (its mean {:.2})", overall[3]), &worst);
    Ok(Section { title: "Fig. 8: learning under the schedule".into(), markdown: md })
}

/// Appends a claim made of several comparisons, each with its verdict ([`Verdict::all_of`]).
fn claim(md: &mut String, claim: &str, parts: &[(Verdict, String)]) {
    if parts.is_empty() {
        let _ = writeln!(md, "- **not measurable:** {claim}: no seed has both conditions");
        return;
    }
    let verdict = Verdict::all_of(parts.iter().map(|p| p.0));
    let _ = writeln!(md, "- {} {claim} ({})", verdict.label(), parts.iter().map(|p| p.1.as_str()).collect::<Vec<_>>().join("; "));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claim_of_several_comparisons_needs_all_to_hold_and_fails_on_one() {
        let part = |v: Verdict| (v, "x".to_string());
        let verdict_of = |parts: &[(Verdict, String)]| {
            let mut md = String::new();
            claim(&mut md, "c", parts);
            md
        };
        assert!(verdict_of(&[part(Verdict::Reproduced), part(Verdict::Reproduced)]).starts_with("- **reproduced:** c (x; x)"));
        assert!(verdict_of(&[part(Verdict::Reproduced), part(Verdict::Undecided)]).starts_with("- **undecided by these seeds:** c"));
        assert!(verdict_of(&[part(Verdict::Undecided), part(Verdict::NotReproduced)]).starts_with("- **not reproduced:** c"));
        assert!(verdict_of(&[]).starts_with("- **not measurable:** c"));
    }
}
