//! Fig. 9: the reliability signals of the passer's modules over time while the interceptor
//! blocks left, then right. The passer is the one trained in Fig. 8's multi-module schedule
//! condition (its first seed), frozen; the interceptor alternates sides every few trials.

use std::fmt::Write as _;

use super::data::Table;
use super::jobs::{AgentSpec, Job, checkpoint_of};
use super::{Context, Section, check, fig8};
use rivals::plot::{Chart, Series, line_chart};

use crate::ExperimentError;

/// Trials per side of the evaluation.
const PERIOD: u32 = 5;
/// Evaluation trials (two changes of side and back).
const TRIALS: u32 = 20;
/// Frames per second of the run (time axis).
const FPS: f64 = 30.0;

/// The training run: Fig. 8's multi-module schedule run of the first seed.
pub fn train_job(cx: &Context) -> Result<Job, ExperimentError> {
    fig8::jobs(cx, 0).into_iter().next().ok_or_else(|| ExperimentError::Usage("fig9 needs at least one seed".into()))
}

/// The evaluation run: the trained passer, frozen, against the alternating interceptor.
pub fn eval_job(cx: &Context, train: &Job) -> Job {
    Job {
        run_id: cx.ws.run_id("f9-eval"),
        trials: TRIALS,
        seed: 2000,
        sim: cx.sec4_sim(),
        passer: AgentSpec::new(&cx.learner(&["--policy", "learn", "--actions", cx.passer_actions, "--resume", &checkpoint_of(train, "passer"), "--eval", "--trace"])),
        interceptor: AgentSpec::new(&["--policy", "alternate", "--period", &PERIOD.to_string()]),
    }
}

/// Trains (or reuses Fig. 8's run), evaluates with the alternating interceptor; returns the section.
pub fn run(cx: &Context) -> Result<Section, ExperimentError> {
    let train = train_job(cx)?;
    cx.ws.run("fig9: training", std::slice::from_ref(&train), &cx.bar)?;
    let eval = eval_job(cx, &train);
    let dir = cx.ws.run("fig9: evaluation", std::slice::from_ref(&eval), &cx.bar)?.remove(0);
    let decisions = Table::read(&dir.join("agents").join("passer.decisions.csv"))?;
    let sides = Table::read(&dir.join("agents").join("interceptor.trials.csv"))?;
    let passer_trials = Table::read(&dir.join("agents").join("passer.trials.csv"))?;
    let side_of = |trial: f64| -> Result<String, ExperimentError> {
        for r in 0..sides.len() {
            if sides.number(r, "trial")? == trial {
                return Ok(sides.text(r, "blocked")?.to_string());
            }
        }
        Ok(String::new())
    };
    let n_modules = (0..8).take_while(|i| decisions.has(&format!("log_reliability{i}"))).count();
    let mut lines: Vec<Vec<(f64, f64)>> = vec![Vec::new(); n_modules];
    let mut acting: Vec<(f64, usize, f64)> = Vec::new(); // (time, module, trial)
    let mut markers = Vec::new();
    let mut last_side = String::new();
    let mut t0 = None;
    let path = cx.out().join("fig9.csv");
    let csv_error = |source| ExperimentError::Csv { path: path.clone(), source };
    let mut csv = csv::Writer::from_path(&path).map_err(csv_error)?;
    let header = ["time_s", "trial", "blocked", "module"].map(String::from).into_iter().chain((0..n_modules).map(|i| format!("log_reliability{i}")));
    csv.write_record(header).map_err(csv_error)?;
    for r in 0..decisions.len() {
        let frame = decisions.number(r, "frame")?;
        let trial = decisions.number(r, "trial")?;
        let t = (frame - *t0.get_or_insert(frame)) / FPS;
        let side = side_of(trial)?;
        if side != last_side && !last_side.is_empty() {
            markers.push(t);
        }
        last_side = side.clone();
        let module = decisions.number(r, "module")? as usize;
        acting.push((t, module, trial));
        let mut record = vec![format!("{t:.3}"), trial.to_string(), side.clone(), module.to_string()];
        for (i, line) in lines.iter_mut().enumerate() {
            let g = decisions.number(r, &format!("log_reliability{i}"))?;
            line.push((t, g));
            record.push(format!("{g:.3}"));
        }
        csv.write_record(&record).map_err(csv_error)?;
    }
    csv.flush().map_err(|e| csv_error(e.into()))?;
    let series: Vec<Series> = lines.into_iter().enumerate().map(|(i, l)| Series::line(format!("LM{i}: log g_exec"), l)).collect();
    line_chart(
        &cx.out().join("fig9.png"),
        &Chart {
            title: "Fig. 9: reliabilities of the passer's modules (dashed: the interceptor changes side)",
            x_label: "time [s]",
            y_label: "module reliability (log g)",
            y_range: None,
            markers: markers.clone(),
            band_legend: None,
        },
        &series,
    )?;

    // Which module acts in each stretch of one side, and how soon the leader changes after a change.
    let mut md = String::new();
    let _ = writeln!(
        md,
        "The passer trained in Fig. 8's multi-module schedule run (seed {}, {} trials) is frozen and plays {TRIALS} trials against an interceptor that blocks left for {PERIOD} trials, then right, and so on. The passer has {n_modules} module(s).\n",
        cx.first_seed, cx.trials
    );
    let _ = writeln!(md, "| trials | interceptor blocks | frames acted by each module |\n|---|---|---|");
    let mut leaders = Vec::new();
    let mut k = 0;
    while k < passer_trials.len() {
        let first = passer_trials.number(k, "trial")?;
        let side = side_of(first)?;
        let mut frames = vec![0.0; n_modules];
        let mut last = first;
        while k < passer_trials.len() && side_of(passer_trials.number(k, "trial")?)? == side {
            for (i, f) in frames.iter_mut().enumerate() {
                *f += passer_trials.number(k, &format!("module{i}_frames")).unwrap_or(0.0);
            }
            last = passer_trials.number(k, "trial")?;
            k += 1;
        }
        let leader = frames.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i);
        leaders.push((side.clone(), leader));
        let _ = writeln!(md, "| {first}-{last} | {side} | {} |", frames.iter().enumerate().map(|(i, f)| format!("LM{i} {f}")).collect::<Vec<_>>().join(", "));
    }
    let mut delays = Vec::new();
    for (c, &m) in markers.iter().enumerate() {
        let new_leader = leaders.get(c + 1).map(|l| l.1);
        let delay = new_leader.and_then(|nl| acting.iter().find(|a| a.0 >= m && a.1 == nl).map(|a| a.0 - m));
        delays.push((new_leader, delay));
    }
    let _ = writeln!(md, "\n![fig9](fig9.png)\n");
    for (c, (nl, d)) in delays.iter().enumerate() {
        let _ = writeln!(
            md,
            "- change {} at {:.1} s: the stretch's leading module LM{} first acts {}",
            c + 1,
            markers[c],
            nl.unwrap_or(0),
            d.map_or("never".into(), |d| format!("{d:.1} s after the change"))
        );
    }
    let _ = writeln!(md, "\nPaper's claim, checked on these numbers:\n");
    let distinct = leaders.iter().filter(|l| l.0 == "left").map(|l| l.1).collect::<Vec<_>>();
    let other = leaders.iter().filter(|l| l.0 == "right").map(|l| l.1).collect::<Vec<_>>();
    let specialised = !distinct.is_empty() && !other.is_empty() && distinct.iter().all(|m| *m == distinct[0]) && other.iter().all(|m| *m == other[0]) && distinct[0] != other[0];
    let quick = delays.iter().all(|(_, d)| d.is_some_and(|d| d <= 3.0));
    check(
        &mut md,
        specialised && quick,
        &format!(
            "a different module leads for each side of the interceptor ({}), and it takes over within 3 s of each change ({})",
            if specialised { "yes" } else { "no" },
            if quick { "yes" } else { "no" }
        ),
    );
    Ok(Section { title: "Fig. 9: reliability signals".into(), markdown: md })
}
