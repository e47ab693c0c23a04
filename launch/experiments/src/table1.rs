//! Table I: after simultaneous learning, both agents are frozen (no learning, no exploration)
//! and play with each combination of the modules they may use.

use std::fmt::Write as _;

use super::data::{module_experiences, outcomes, wilson};
use super::jobs::{AgentSpec, Job, checkpoint_of};
use super::{Context, ExperimentError, Section, Verdict, fig13};

/// Module sets of the table: label and `--use-modules` value.
const SETS: [(&str, &str); 3] = [("LM0", "0"), ("LM1", "1"), ("LM0+LM1", "0,1")];

/// The modules of `set` (a `--use-modules` value) that may act with these experience counts:
/// those with `threshold` experiences or more, or all of them if none has (as
/// `LearningSystem::act` decides).
fn acting(set: &str, counts: &[u64], threshold: u64) -> Vec<usize> {
    let members: Vec<usize> = set.split(',').filter_map(|m| m.parse().ok()).filter(|m| *m < counts.len()).collect();
    let mature: Vec<usize> = members.iter().copied().filter(|m| counts[*m] >= threshold).collect();
    if mature.is_empty() { members } else { mature }
}

/// Why a cell cannot measure what its label says, if it cannot: a set of two modules where only
/// one may act is that one module; a set whose only acting module never learnt is a random agent.
fn degenerate(agent: &str, label: &str, set: &str, counts: &[u64], threshold: u64) -> Option<String> {
    let members = set.split(',').count();
    let acts = acting(set, counts, threshold);
    if members > 1 && acts.len() == 1 {
        let m = acts[0];
        let others: Vec<String> =
            set.split(',').filter_map(|x| x.parse::<usize>().ok()).filter(|x| *x != m && *x < counts.len()).map(|x| format!("module {x} has {} < {threshold} experiences", counts[x])).collect();
        return Some(format!("{agent} {label} acts as LM{m} ({})", others.join(", ")));
    }
    if acts.iter().all(|m| counts[*m] == 0) {
        return Some(format!("{agent} {label} is an empty table (random actions)"));
    }
    None
}

/// One row of `table1.csv`.
#[derive(serde::Serialize)]
struct CellRow<'a> {
    passer_modules: &'a str,
    interceptor_modules: &'a str,
    /// Seeds in which the cell cannot measure what its label says (see `degenerate`).
    degenerate_seeds: usize,
    trials: usize,
    passer: usize,
    interceptor: usize,
    draw: usize,
}

/// One seed's cell (`table1_seeds.csv`), with the module experience counts beside it.
#[derive(serde::Serialize)]
struct SeedCellRow {
    seed: u32,
    passer_modules: &'static str,
    interceptor_modules: &'static str,
    degenerate: bool,
    trials: usize,
    passer: usize,
    interceptor: usize,
    draw: usize,
    passer_module_experiences: String,
    interceptor_module_experiences: String,
}

/// Pooled counts of one cell.
#[derive(Default, Clone, Copy)]
struct Cell {
    passer: usize,
    interceptor: usize,
    draw: usize,
    runs: usize,
    /// Seeds in which this cell is degenerate.
    degenerate: usize,
}

impl Cell {
    fn n(&self) -> usize {
        self.passer + self.interceptor + self.draw
    }
    fn rate(&self, k: usize) -> f64 {
        k as f64 / self.n().max(1) as f64
    }
    fn pct(&self, k: usize) -> String {
        let (lo, hi) = wilson(k, self.n());
        format!("{:.0}% [{:.0}, {:.0}]", 100.0 * self.rate(k), 100.0 * lo, 100.0 * hi)
    }
}

/// Every evaluation run: `(seed, passer set, interceptor set, job)` for each seed and cell,
/// from Fig. 13's trained checkpoints. A cell that needs a module training did not create (the
/// creation rule) is left out when the table is made.
pub fn eval_jobs(cx: &Context) -> Vec<(u32, usize, usize, Job)> {
    let eval_epsilon = format!("eval_epsilon={}", cx.eval_epsilon);
    let mut out = Vec::new();
    for train in fig13::jobs(cx) {
        for (pi, (_, pm)) in SETS.iter().enumerate() {
            for (ii, (_, im)) in SETS.iter().enumerate() {
                let job = Job {
                    run_id: cx.ws.run_id(&format!("t1-s{}-p{pi}-i{ii}", train.seed)),
                    trials: cx.eval_trials,
                    seed: 1000 + train.seed,
                    sim: Vec::new(),
                    passer: AgentSpec::new(&cx.learner(&[
                        "--policy",
                        "learn",
                        "--actions",
                        "macro",
                        "--resume",
                        &checkpoint_of(&train, "passer"),
                        "--eval",
                        "--use-modules",
                        pm,
                        "--learning",
                        &eval_epsilon,
                    ])),
                    interceptor: AgentSpec::new(&cx.learner(&[
                        "--policy",
                        "learn",
                        "--actions",
                        "macro",
                        "--resume",
                        &checkpoint_of(&train, "interceptor"),
                        "--eval",
                        "--use-modules",
                        im,
                        "--learning",
                        &eval_epsilon,
                    ])),
                };
                out.push((train.seed as u32, pi, ii, job));
            }
        }
    }
    out
}

/// Trains (or reuses Fig. 13's runs), evaluates every combination; returns the section.
pub fn run(cx: &Context) -> Result<Section, ExperimentError> {
    let trained = fig13::train(cx)?;
    let threshold = cx.learning_config()?.min_acting_experiences;
    let mut jobs = Vec::new();
    let mut cells = Vec::new();
    let mut missing = Vec::new();
    let mut counts = Vec::new();
    let mut degenerate_notes = Vec::new();
    let all_cells = eval_jobs(cx);
    for (dir, seed) in trained.iter().zip(cx.seed_list()) {
        let modules = [module_experiences(dir, "passer")?, module_experiences(dir, "interceptor")?];
        counts.push((seed, modules.clone()));
        for (_, pi, ii, job) in all_cells.iter().filter(|c| c.0 == seed) {
            let (pm, im) = (SETS[*pi].1, SETS[*ii].1);
            let exists = |have: &[u64], set: &str| set.split(',').all(|m| m.parse::<usize>().is_ok_and(|m| m < have.len()));
            if !exists(&modules[0], pm) || !exists(&modules[1], im) {
                missing.push(format!("seed {seed}: passer modules {:?}, interceptor modules {:?}", modules[0], modules[1]));
                continue;
            }
            jobs.push(job.clone());
            let why: Vec<String> = [degenerate("passer", SETS[*pi].0, pm, &modules[0], threshold), degenerate("interceptor", SETS[*ii].0, im, &modules[1], threshold)].into_iter().flatten().collect();
            if !why.is_empty() {
                degenerate_notes.push(format!("seed {seed}, {} vs {}: {}", SETS[*pi].0, SETS[*ii].0, why.join("; ")));
            }
            cells.push((seed, *pi, *ii, !why.is_empty()));
        }
    }
    missing.dedup();
    let dirs = cx.ws.run(&format!("table1: {} evaluation runs", jobs.len()), &jobs, &cx.bar)?;
    let mut table = [[Cell::default(); 3]; 3];
    let mut seed_rows = Vec::new();
    let mut per_seed = PerSeed::default();
    for (dir, (seed, pi, ii, is_degenerate)) in dirs.iter().zip(&cells) {
        let mut one = Cell { runs: 1, degenerate: *is_degenerate as usize, ..Cell::default() };
        for o in outcomes(dir)? {
            match o.as_str() {
                "passer" => one.passer += 1,
                "interceptor" => one.interceptor += 1,
                _ => one.draw += 1,
            }
        }
        if !*is_degenerate {
            per_seed.0.insert((*seed, *pi, *ii), [one.rate(one.passer), one.rate(one.interceptor), one.rate(one.draw)]);
        }
        let c = &mut table[*pi][*ii];
        (c.passer, c.interceptor, c.draw, c.runs, c.degenerate) = (c.passer + one.passer, c.interceptor + one.interceptor, c.draw + one.draw, c.runs + 1, c.degenerate + one.degenerate);
        let experiences = counts.iter().find(|(s, _)| s == seed).map(|(_, m)| m.clone()).unwrap_or_default();
        seed_rows.push(SeedCellRow {
            seed: *seed,
            passer_modules: SETS[*pi].0,
            interceptor_modules: SETS[*ii].0,
            degenerate: *is_degenerate,
            trials: one.n(),
            passer: one.passer,
            interceptor: one.interceptor,
            draw: one.draw,
            passer_module_experiences: format!("{:?}", experiences[0]),
            interceptor_module_experiences: format!("{:?}", experiences[1]),
        });
    }
    rivals::results::write_csv(&cx.out().join("table1_seeds.csv"), &seed_rows)?;
    let mut rows = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "After the {} trials of Fig. 13's simultaneous learning, both agents are frozen (`--eval`: no learning; a random action with probability {} instead of the greedy one, `eval_epsilon`) and restricted to a module set (`--use-modules`); {} evaluation trials per seed and cell, pooled over {} seed(s) (per-seed cells with the module experience counts in `table1_seeds.csv`). Each cell: passer / interceptor / draw rate over the pooled trials with its Wilson 95% interval. Pooled intervals leave out how far the trained agents differ from seed to seed, so the claims below are checked on per-seed differences instead.\n",
        cx.trials, cx.eval_epsilon, cx.eval_trials, cx.seeds
    );
    let _ = writeln!(md, "| passer \\ interceptor | {} | {} | {} |\n|---|---|---|---|", SETS[0].0, SETS[1].0, SETS[2].0);
    for (pi, (pl, _)) in SETS.iter().enumerate() {
        let _ = write!(md, "| **{pl}** |");
        for (ii, (il, _)) in SETS.iter().enumerate() {
            let c = table[pi][ii];
            rows.push(CellRow { passer_modules: pl, interceptor_modules: il, degenerate_seeds: c.degenerate, trials: c.n(), passer: c.passer, interceptor: c.interceptor, draw: c.draw });
            let mark = if c.degenerate > 0 { format!(" (degenerate in {} of {} seeds)", c.degenerate, c.runs) } else { String::new() };
            if c.n() == 0 {
                let _ = write!(md, " n/a |");
            } else {
                let _ = write!(md, " {} / {} / {}{mark} |", c.pct(c.passer), c.pct(c.interceptor), c.pct(c.draw));
            }
        }
        md.push('\n');
    }
    rivals::results::write_csv(&cx.out().join("table1.csv"), rows)?;
    for m in &missing {
        let _ = writeln!(md, "\nCells needing a module that was never created are left out ({m}).");
    }
    let rule = if threshold == 0 { "every module may act".to_string() } else { format!("a module acts once it has {threshold}; with fewer, a set containing it is the set without it") };
    let _ = writeln!(md, "\nExperiences per module after training ({rule}):\n");
    let _ = writeln!(md, "| seed | passer | interceptor |\n|---|---|---|");
    for (seed, [p, i]) in &counts {
        let _ = writeln!(md, "| {seed} | {p:?} | {i:?} |");
    }
    if !degenerate_notes.is_empty() {
        let _ = writeln!(md, "\nDegenerate cells (they cannot measure what their label says; comparisons that rest on them only are left out of the checks below):\n");
        for n in &degenerate_notes {
            let _ = writeln!(md, "- {n}");
        }
    }
    let _ = writeln!(md, "\nPaper's claims, checked on these numbers:\n");
    // Each comparison is decided on the per-seed differences between its two cells (paired by
    // seed: both agents' training is the seed's), not on the pooled counts, whose Wilson
    // intervals leave out how far the trained agents differ from seed to seed.
    let mut passer_better = Vec::new();
    let mut interceptor_better = Vec::new();
    for other in 0..3 {
        for single in 0..2 {
            let passer = per_seed.differences((2, other), (single, other), PASSER);
            if !passer.is_empty() {
                passer_better.push(comparison("interceptor", other, single, &passer));
            }
            let interceptor = per_seed.differences((other, 2), (other, single), INTERCEPTOR);
            if !interceptor.is_empty() {
                interceptor_better.push(comparison("passer", other, single, &interceptor));
            }
        }
    }
    for (v, claim) in [
        (&passer_better, "a passer switching between LM0 and LM1 beats the passer with one module, against the same interceptor"),
        (&interceptor_better, "an interceptor switching between LM0 and LM1 beats the interceptor with one module, against the same passer"),
    ] {
        if v.is_empty() {
            let _ = writeln!(md, "- **not measurable:** {claim}: every comparison rests on cells that are missing or degenerate in every seed");
        } else {
            let count = |w: Verdict| v.iter().filter(|x| x.0 == w).count();
            let verdict = Verdict::all_of(v.iter().map(|x| x.0));
            let details = v.iter().map(|x| x.1.clone()).collect::<Vec<_>>().join("; ");
            let _ = writeln!(
                md,
                "- {} {claim}: of {} comparisons, {} hold over the whole 95 % t-interval of their paired per-seed difference, {} fail over it, {} are undecided ({details})",
                verdict.label(),
                v.len(),
                count(Verdict::Reproduced),
                count(Verdict::NotReproduced),
                count(Verdict::Undecided)
            );
        }
    }
    let known: Vec<[f64; 3]> = per_seed.0.iter().filter(|((_, pi, ii), _)| (*pi, *ii) == (2, 0)).map(|(_, r)| *r).collect();
    if !known.is_empty() {
        let paper = [0.59, 0.23, 0.18];
        let each: Vec<(Verdict, f64, f64)> = (0..3).map(|k| Verdict::over_seeds(&known.iter().map(|r| r[k]).collect::<Vec<_>>(), (paper[k] - 0.10, paper[k] + 0.10))).collect();
        let verdict = Verdict::all_of(each.iter().map(|e| e.0));
        let measured: Vec<String> = each.iter().map(|(_, m, h)| format!("{:.0} +- {:.0}", 100.0 * m, 100.0 * h)).collect();
        let _ = writeln!(
            md,
            "- {} passer LM0+LM1 vs interceptor LM0 within 10 points of 59 / 23 / 18 % (per-seed means over {} seeds with their 95 % t-intervals: {} %)",
            verdict.label(),
            known.len(),
            measured.join(" / ")
        );
    }
    Ok(Section { title: "Table I: frozen agents with restricted module sets".into(), markdown: md })
}

/// Index of the passer's success rate in a cell's rates `[passer, interceptor, draw]`.
const PASSER: usize = 0;
/// Index of the interceptor's success rate in a cell's rates.
const INTERCEPTOR: usize = 1;

/// Each seed's rates `[passer, interceptor, draw]` by `(seed, passer set, interceptor set)`, for
/// the cells that are not degenerate in that seed.
#[derive(Default)]
struct PerSeed(std::collections::BTreeMap<(u32, usize, usize), [f64; 3]>);

impl PerSeed {
    /// Per seed, rate `k` of cell `a` minus that of cell `b` (each `(passer set, interceptor
    /// set)`), over the seeds that have both cells.
    fn differences(&self, a: (usize, usize), b: (usize, usize), k: usize) -> Vec<f64> {
        let seeds: std::collections::BTreeSet<u32> = self.0.keys().map(|(s, _, _)| *s).collect();
        seeds.into_iter().filter_map(|seed| Some(self.0.get(&(seed, a.0, a.1))?[k] - self.0.get(&(seed, b.0, b.1))?[k])).collect()
    }
}

/// One comparison of a claim: against `opponent`'s module set `other`, the side with both
/// modules against the same side with module set `single`, decided on the per-seed
/// `differences` (both modules' rate minus one module's): the verdict and how it reads.
fn comparison(opponent: &str, other: usize, single: usize, differences: &[f64]) -> (Verdict, String) {
    let (verdict, mean, half) = Verdict::over_seeds(differences, (0.0, f64::INFINITY));
    let word = match verdict {
        Verdict::Reproduced => "holds",
        Verdict::NotReproduced => "fails",
        Verdict::Undecided => "undecided",
    };
    (verdict, format!("against {opponent} {}: {} minus {} {mean:+.2} +- {half:.2} over {} seeds, {word}", SETS[other].0, SETS[2].0, SETS[single].0, differences.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_comparison_is_decided_on_the_paired_per_seed_differences() {
        let (v, text) = comparison("interceptor", 0, 0, &[0.10, 0.12, 0.08, 0.11]);
        assert_eq!(v, Verdict::Reproduced);
        assert_eq!(text, "against interceptor LM0: LM0+LM1 minus LM0 +0.10 +- 0.03 over 4 seeds, holds");
        let (v, text) = comparison("passer", 1, 1, &[-0.3, 0.4, -0.2, 0.3]);
        assert_eq!(v, Verdict::Undecided, "{text}");
        assert_eq!(comparison("passer", 2, 0, &[-0.10, -0.12, -0.08, -0.11]).0, Verdict::NotReproduced);
    }

    #[test]
    fn per_seed_differences_pair_the_cells_of_each_seed() {
        let mut p = PerSeed::default();
        p.0.insert((1, 2, 0), [0.5, 0.2, 0.3]);
        p.0.insert((1, 0, 0), [0.4, 0.3, 0.3]);
        p.0.insert((2, 2, 0), [0.6, 0.1, 0.3]);
        // Seed 2 has no LM0 cell (degenerate there): it is left out, not paired with seed 1's.
        let d = p.differences((2, 0), (0, 0), PASSER);
        assert_eq!(d.len(), 1);
        assert!((d[0] - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_module_below_the_acting_threshold_makes_its_set_degenerate() {
        // The interceptor of the audit: module 1 with 542 experiences never acts.
        assert_eq!(acting("0,1", &[9000, 542], 2000), vec![0]);
        assert_eq!(degenerate("interceptor", "LM0+LM1", "0,1", &[9000, 542], 2000).unwrap(), "interceptor LM0+LM1 acts as LM0 (module 1 has 542 < 2000 experiences)");
        assert_eq!(degenerate("interceptor", "LM0+LM1", "0,1", &[9000, 2500], 2000), None, "both may act");
        // Alone, an immature module acts (nothing else may): it is a real, if weak, agent ...
        assert_eq!(acting("1", &[9000, 542], 2000), vec![1]);
        assert_eq!(degenerate("interceptor", "LM1", "1", &[9000, 542], 2000), None);
        // ... unless it never learnt anything.
        assert_eq!(degenerate("passer", "LM1", "1", &[9000, 0], 2000).unwrap(), "passer LM1 is an empty table (random actions)");
        assert_eq!(degenerate("passer", "LM0", "0", &[9000, 0], 2000), None);
    }
}
