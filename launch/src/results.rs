//! What a run leaves in its directory for people: `trials.csv` (every trial),
//! `learning_curve.csv` and `learning_curve.png` (success rates over the last 50 trials), and the
//! `[results]` table of `summary.toml`.

use std::fmt::Write as _;
use std::path::Path;

use rivals_contract::Outcome;

use crate::monitor::{TrialLog, WINDOW};
use crate::plot::{Chart, Series, line_chart};

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::PasserSuccess => "passer",
        Outcome::InterceptorSuccess => "interceptor",
        Outcome::Draw => "draw",
        Outcome::None => "none",
    }
}

/// Writes the CSV files and the plot into `dir`; returns the `[results]` table.
pub fn write(dir: &Path, log: &TrialLog) -> Result<toml::Table, String> {
    let io = |p: &Path, e: std::io::Error| format!("{}: {e}", p.display());
    let mut trials = String::from("trial,outcome,frames\n");
    let mut curve = String::from("trial,passer,interceptor,draw\n");
    let (mut p, mut i, mut d) = (Vec::new(), Vec::new(), Vec::new());
    for (k, t) in log.trials.iter().enumerate() {
        let _ = writeln!(trials, "{},{},{}", t.trial, outcome_name(t.outcome), t.frames);
        let (rp, ri, rd) = log.window_rates(k + 1);
        let _ = writeln!(curve, "{},{rp:.4},{ri:.4},{rd:.4}", t.trial);
        let x = t.trial as f64;
        p.push((x, rp));
        i.push((x, ri));
        d.push((x, rd));
    }
    let path = dir.join("trials.csv");
    std::fs::write(&path, trials).map_err(|e| io(&path, e))?;
    let path = dir.join("learning_curve.csv");
    std::fs::write(&path, curve).map_err(|e| io(&path, e))?;
    if !log.trials.is_empty() {
        let title = format!("Success rates over the last {WINDOW} trials");
        let chart = Chart { title: &title, x_label: "trial", y_label: "rate", y_range: Some((0.0, 1.0)), markers: Vec::new() };
        line_chart(&dir.join("learning_curve.png"), &chart, &[Series::line("passer", p), Series::line("interceptor", i), Series::line("draw", d)])?;
    }
    let mut t = toml::Table::new();
    let n = log.trials.len();
    let count = |o: Outcome| log.trials.iter().filter(|t| t.outcome == o).count() as i64;
    t.insert("trials".into(), (n as i64).into());
    t.insert("passer_successes".into(), count(Outcome::PasserSuccess).into());
    t.insert("interceptor_successes".into(), count(Outcome::InterceptorSuccess).into());
    t.insert("draws".into(), count(Outcome::Draw).into());
    let (rp, ri, rd) = log.window_rates(n);
    t.insert(format!("last{WINDOW}_passer"), rp.into());
    t.insert(format!("last{WINDOW}_interceptor"), ri.into());
    t.insert(format!("last{WINDOW}_draw"), rd.into());
    t.insert("lost_trial_events".into(), (log.lost_events as i64).into());
    Ok(t)
}
