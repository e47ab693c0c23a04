//! `rivals experiment`: the paper's experiments, run on the real multi-process system through
//! the launcher (one `rivals launch` per condition and seed, several at once), with CSV data,
//! PNG plots and a markdown report that checks the paper's claims on the measured numbers.
//!
//! Runs go to `DIR/runs/<run-id>/`, their generated launch files to `DIR/launch/`. A run that
//! already succeeded in `DIR` with the same launch file is reused, so an interrupted experiment
//! continues where it stopped, and `all` trains once for Fig. 9 and Table I.

pub mod data;
mod fig13;
mod fig8;
mod fig9;
pub mod jobs;
pub mod plan;
mod table1;

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rivals::plot::{PlotError, Series};
use rivals::results::ResultsError;

use jobs::{Mode, Workspace};

/// Why an experiment stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The arguments are out of range.
    #[error("{0}")]
    Usage(String),
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A CSV file could not be read or written.
    #[error("{}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The cause, with its line.
        source: csv::Error,
    },
    /// A run left data this version cannot read.
    #[error("{}:{line}: {message}", path.display())]
    Data {
        /// The file.
        path: PathBuf,
        /// 1-based line (0: the whole file).
        line: usize,
        /// What is missing or wrong.
        message: String,
    },
    /// A run's results could not be read.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The `rivals` launcher is not installed next to this program.
    #[error("the rivals launcher was not found next to rivals-experiment or on $PATH; build it with `cargo build --release`")]
    NoLauncher,
    /// Reporting: runs of a part of the experiment are not in the directory.
    #[error("{what}: {} run(s) missing: {}", run_ids.len(), run_ids.join(", "))]
    Missing {
        /// The part.
        what: String,
        /// The runs not found.
        run_ids: Vec<String>,
    },
    /// A run directory does not hold the run the plan names (another plan's, another version's,
    /// or edited).
    #[error("{}: not the run of this plan: {message}", dir.display())]
    NotInPlan {
        /// The run directory.
        dir: PathBuf,
        /// What differs.
        message: String,
    },
    /// A run of the experiment failed.
    #[error("run {run_id} failed ({status}): {stderr} (logs: {})", logs.display())]
    RunFailed {
        /// The run.
        run_id: String,
        /// Its exit status.
        status: String,
        /// What the launcher printed.
        stderr: String,
        /// Its log directory.
        logs: PathBuf,
    },
}

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// Fig. 8: multi-module vs monolithic, with and without the schedule.
    Fig8,
    /// Fig. 9: the passer's module reliabilities while the opponent changes side.
    Fig9,
    /// Fig. 13: simultaneous learning of both agents.
    Fig13,
    /// Table I: frozen agents with restricted module sets.
    Table1,
    /// Everything above.
    All,
}

/// Arguments of `rivals experiment`.
#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "rivals experiment",
    version,
    about = "Run the paper's experiments on the multi-process system: CSV, PNG and a markdown report.",
    after_help = "Also: `rivals experiment plan <WHICH> [OPTIONS] --out DIR` writes the runs as command lines for a scheduler (GNU parallel, Slurm), `rivals experiment report DIR` builds the report from the runs in DIR/runs (docs/scheduling.md)."
)]
pub struct ExperimentArgs {
    /// The experiment.
    #[arg(value_enum)]
    which: Which,
    /// Seeds per condition.
    #[arg(long, default_value_t = 3)]
    seeds: u32,
    /// The first seed: seeds `first-seed .. first-seed + seeds - 1`. The configuration was
    /// chosen on seeds 1-5 (tuning seeds); report on others, e.g. `--first-seed 101`.
    #[arg(long, default_value_t = 1)]
    first_seed: u32,
    /// Seeds of Fig. 8 (default: `--seeds`). Its primitive-action runs have about three times
    /// the frames of the others, so a time budget may give it fewer; the report says how many.
    #[arg(long)]
    fig8_seeds: Option<u32>,
    /// Learning trials per run.
    #[arg(long, default_value_t = 1500)]
    trials: u32,
    /// Evaluation trials per seed and cell of Table I.
    #[arg(long, default_value_t = 300)]
    eval_trials: u32,
    /// Table I's evaluation: probability of a random action of the frozen agents (0 = greedy).
    #[arg(long, default_value_t = 0.1)]
    eval_epsilon: f64,
    /// A learning setting KEY=VALUE for every learner of every run (repeatable; as
    /// `rivals-agent --learning`), e.g. `initial_modules=2`.
    #[arg(long, value_name = "KEY=VALUE")]
    learning: Vec<String>,
    /// Output directory.
    #[arg(long, default_value = "experiments")]
    out: PathBuf,
    /// Runs at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Passer action set in Fig. 8 and 9: `primitive` (the paper's Sec. IV, 61952 x 27) or
    /// `macro` (the macro actions of Sec. V).
    #[arg(long, default_value = "primitive", value_parser = ["macro", "primitive"])]
    passer_actions: String,
    /// Passer success in Fig. 8 and 9 (`rivals-sim --pass-success`): `kick` (the paper's Fig. 8:
    /// kicked without interception) or `receiver` (the ball reaches a receiver).
    #[arg(long, default_value = "kick", value_parser = ["kick", "receiver"])]
    pass_success: String,
}

/// Shared by every experiment.
pub struct Context {
    ws: Workspace,
    seeds: u32,
    fig8_seeds: u32,
    first_seed: u32,
    trials: u32,
    eval_trials: u32,
    eval_epsilon: f64,
    learning: Vec<String>,
    passer_actions: &'static str,
    pass_success: &'static str,
    bar: ProgressBar,
}

impl Context {
    fn out(&self) -> &Path {
        &self.ws.out
    }

    /// The seeds of every condition, in order.
    fn seed_list(&self) -> impl Iterator<Item = u32> + '_ {
        self.first_seed..self.first_seed + self.seeds
    }

    /// The seeds of Fig. 8's conditions, in order.
    fn fig8_seed_list(&self) -> impl Iterator<Item = u32> + '_ {
        self.first_seed..self.first_seed + self.fig8_seeds
    }

    /// `rivals-agent` arguments of a learner: `base`, then every `--learning` setting.
    fn learner(&self, base: &[&str]) -> Vec<String> {
        base.iter().map(|s| s.to_string()).chain(self.learning.iter().flat_map(|l| ["--learning".to_string(), l.clone()])).collect()
    }

    /// The learning configuration every learner runs with.
    fn learning_config(&self) -> Result<rivals_learning::LearningConfig, ExperimentError> {
        rivals_learning::LearningConfig::default().with_overrides(&self.learning).map_err(|e| ExperimentError::Usage(format!("--learning: {e}")))
    }

    /// `rivals-sim` arguments of Sec. IV's runs (Fig. 8 and 9).
    fn sec4_sim(&self) -> Vec<String> {
        vec!["--pass-success".into(), self.pass_success.into()]
    }
}

/// A part of the report.
pub struct Section {
    title: String,
    markdown: String,
}

/// Appends a checked claim to a report section.
fn check(md: &mut String, holds: bool, claim: &str) {
    let _ = writeln!(md, "- {} {claim}", if holds { "**reproduced:**" } else { "**not reproduced:**" });
}

/// What the seeds say of a claim about a per-seed difference, given its 95 % t-interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// The whole interval is where the claim holds.
    Reproduced,
    /// The whole interval is where it does not.
    NotReproduced,
    /// The interval reaches both: these seeds do not decide the claim.
    Undecided,
}

impl Verdict {
    /// The verdict on an interval `[low, high]` of a difference, for a claim that holds where
    /// the difference lies in `[from, to]` (either end may be infinite).
    fn of(low: f64, high: f64, (from, to): (f64, f64)) -> Verdict {
        if low.is_nan() || high.is_nan() {
            Verdict::Undecided
        } else if from <= low && high <= to {
            Verdict::Reproduced
        } else if high < from || low > to {
            Verdict::NotReproduced
        } else {
            Verdict::Undecided
        }
    }

    /// The verdict on per-seed `values` (one per seed, e.g. paired differences) for a claim that
    /// holds where their mean lies in `holds_on`, with the mean and its 95 % t half-width.
    fn over_seeds(values: &[f64], holds_on: (f64, f64)) -> (Verdict, f64, f64) {
        let (mean, half) = data::t_interval(values);
        (Verdict::of(mean - half, mean + half, holds_on), mean, half)
    }

    /// The verdict on a claim made of several comparisons: not reproduced if any fails over its
    /// whole interval, reproduced if every one holds over its whole interval, undecided
    /// otherwise (and undecided for no comparison at all).
    fn all_of(parts: impl IntoIterator<Item = Verdict>) -> Verdict {
        let parts: Vec<Verdict> = parts.into_iter().collect();
        if parts.contains(&Verdict::NotReproduced) {
            Verdict::NotReproduced
        } else if !parts.is_empty() && parts.iter().all(|v| *v == Verdict::Reproduced) {
            Verdict::Reproduced
        } else {
            Verdict::Undecided
        }
    }

    /// How a report states the verdict.
    fn label(self) -> &'static str {
        match self {
            Verdict::Reproduced => "**reproduced:**",
            Verdict::NotReproduced => "**not reproduced:**",
            Verdict::Undecided => "**undecided by these seeds:**",
        }
    }
}

/// Appends a claim checked on the paired per-seed `differences` (e.g. one agent's rate minus
/// the other's in each seed), which holds where their mean lies in `holds_on`: reproduced only
/// if the whole 95 % t-interval of the mean lies there, not reproduced only if none of it does,
/// and otherwise stated as undecided by these seeds, so a verdict does not flip on the
/// seed-to-seed spread.
fn check_paired(md: &mut String, claim: &str, differences: &[f64], holds_on: (f64, f64)) -> Verdict {
    let (verdict, mean, half) = Verdict::over_seeds(differences, holds_on);
    let _ = writeln!(md, "- {} {claim}; the paired difference over {} seeds {mean:.2} +- {half:.2}", verdict.label(), differences.len());
    verdict
}

/// Writes curves of [`data::Spread`] per trial as CSV:
/// `trial,<name>_mean,<name>_min,<name>_max,<name>_ci95,...` (`_ci95`: the half-width of the
/// mean's 95 % t-interval over seeds, empty with one seed).
fn write_spread_csv(path: &Path, names: &[String], curves: &[Vec<data::Spread>]) -> Result<(), ExperimentError> {
    let err = |source| ExperimentError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    let header = std::iter::once("trial".to_string()).chain(names.iter().flat_map(|k| [format!("{k}_mean"), format!("{k}_min"), format!("{k}_max"), format!("{k}_ci95")]));
    w.write_record(header).map_err(err)?;
    let n = curves.iter().map(Vec::len).min().unwrap_or(0);
    let value = |v: f64| if v.is_nan() { String::new() } else { format!("{v:.4}") };
    for t in 0..n {
        let fields = curves.iter().flat_map(|c| [c[t].mean, c[t].min, c[t].max, c[t].half]).map(value);
        w.write_record(std::iter::once((t + 1).to_string()).chain(fields)).map_err(err)?;
    }
    w.flush().map_err(|e| err(e.into()))
}

/// What the bands of [`spread_series`] show, for the chart's legend.
const SPREAD_BANDS: (&str, &str) = ("min..max over seeds", "95 % CI of the mean");

/// A plotted mean curve over trials, with its min..max band and the 95 % interval of its mean
/// when there are several seeds (the claims are decided on the interval; the min..max band
/// shows how far single seeds go).
fn spread_series(label: String, curve: &[data::Spread], band: bool) -> Series {
    let at = |t: usize| (t + 1) as f64;
    Series {
        label,
        points: curve.iter().enumerate().map(|(t, v)| (at(t), v.mean)).collect(),
        band: if band { curve.iter().enumerate().map(|(t, v)| (at(t), v.min, v.max)).collect() } else { Vec::new() },
        inner_band: if band { curve.iter().enumerate().map(|(t, v)| (at(t), v.mean - v.half, v.mean + v.half)).collect() } else { Vec::new() },
    }
}

pub(crate) fn tag_of(out: &Path) -> String {
    let key = std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
    let mut h: u32 = 0x811c9dc5;
    for b in key.display().to_string().bytes() {
        h = (h ^ b as u32).wrapping_mul(0x01000193);
    }
    format!("{:06x}", h & 0xff_ffff)
}

/// The context of `args` over `out` (its run ids tagged `tag`), its runs made (`Mode::Run`) or
/// only read (`Mode::Report`).
pub(crate) fn context(args: &ExperimentArgs, tag: String, mode: Mode) -> Result<Context, ExperimentError> {
    if args.seeds == 0 || args.trials == 0 || args.eval_trials == 0 || args.first_seed == 0 {
        return Err(ExperimentError::Usage("--seeds, --first-seed, --trials and --eval-trials must be at least 1".into()));
    }
    if !(0.0..=1.0).contains(&args.eval_epsilon) {
        return Err(ExperimentError::Usage(format!("--eval-epsilon {} is not in [0, 1]", args.eval_epsilon)));
    }
    std::fs::create_dir_all(&args.out).map_err(|source| ExperimentError::Io { path: args.out.clone(), source })?;
    let parallel = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())).max(1);
    let visible = std::io::stderr().is_terminal() && mode == Mode::Run;
    let bar = ProgressBar::with_draw_target(Some(0), if visible { ProgressDrawTarget::stderr_with_hz(4) } else { ProgressDrawTarget::hidden() });
    bar.set_style(ProgressStyle::with_template("[rivals] {bar:30.cyan/blue} {pos}/{len} runs  {msg}  ({elapsed})").unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "));
    let cx = Context {
        ws: Workspace { out: args.out.clone(), parallel, tag, mode, tally: Default::default() },
        seeds: args.seeds,
        fig8_seeds: args.fig8_seeds.unwrap_or(args.seeds).max(1),
        first_seed: args.first_seed,
        trials: args.trials,
        eval_trials: args.eval_trials,
        eval_epsilon: args.eval_epsilon,
        learning: args.learning.clone(),
        passer_actions: if args.passer_actions == "primitive" { "primitive" } else { "macro" },
        pass_success: if args.pass_success == "kick" { "kick" } else { "receiver" },
        bar,
    };
    cx.learning_config()?;
    Ok(cx)
}

/// The experiments `which` stands for, in the order they run.
pub(crate) fn selection(which: Which) -> Vec<Which> {
    match which {
        Which::All => vec![Which::Fig8, Which::Fig13, Which::Fig9, Which::Table1],
        w => vec![w],
    }
}

/// Runs the experiments and writes `report.md` into the output directory; returns its path.
pub fn run(args: &ExperimentArgs) -> Result<PathBuf, ExperimentError> {
    let cx = context(args, tag_of(&args.out), Mode::Run)?;
    write_report(&cx, args)
}

/// Makes (or, reporting, reads) every section and writes `report.md`.
pub(crate) fn write_report(cx: &Context, args: &ExperimentArgs) -> Result<PathBuf, ExperimentError> {
    let which = selection(args.which);
    // Progress total: every run the selection makes (cached ones count as done at once).
    let total: u64 = which
        .iter()
        .map(|w| match w {
            Which::Fig8 => 4 * cx.fig8_seeds as u64,
            Which::Fig9 => 2,
            Which::Fig13 => cx.seeds as u64,
            Which::Table1 => 10 * cx.seeds as u64,
            Which::All => 0,
        })
        .sum();
    cx.bar.set_length(total);
    let started = std::time::Instant::now();
    let mut sections = Vec::new();
    let mut missing = Vec::new();
    for w in &which {
        let r = match w {
            Which::Fig8 => fig8::run(cx),
            Which::Fig9 => fig9::run(cx),
            Which::Fig13 => fig13::run(cx),
            Which::Table1 => table1::run(cx),
            Which::All => unreachable!("expanded above"),
        };
        match r {
            Ok(s) => {
                if cx.ws.mode == Mode::Run {
                    eprintln!("[rivals] {} done", s.title);
                }
                sections.push(s);
            }
            // Reporting: a part whose runs are not all there is named, and the others are made.
            Err(ExperimentError::Missing { what, run_ids }) if cx.ws.mode == Mode::Report => {
                sections.push(Section { title: format!("{what}: not made"), markdown: format!("{} of its runs are missing from `runs/`: {}.\n", run_ids.len(), run_ids.join(", ")) });
                missing.push((what, run_ids));
            }
            Err(e) => {
                cx.bar.finish_and_clear();
                return Err(e);
            }
        }
    }
    cx.bar.finish_and_clear();
    let mut report = String::from("# Rivals: reproduction of the paper's experiments\n\n");
    let made = match cx.ws.mode {
        Mode::Run => {
            let (made, reused) = cx.ws.tally();
            format!("in {:.0} s, making {made} run(s) and reusing {reused} finished by earlier invocations over the same directory", started.elapsed().as_secs_f64())
        }
        Mode::Report => "from the runs found in the directory (`rivals experiment report`)".to_string(),
    };
    let _ = writeln!(
        report,
        "Generated by `rivals experiment {}` ({} seed(s): {}-{}, {} trials, {} evaluation trials, {} runs at once{}) {made}. Every number comes from real multi-process runs (the sim and each robot's lane of renderer, perception and learner in its own process, on iceoryx2; `launch/lanes.toml`'s layout) under `runs/`; CSV data next to each plot, per-seed values in the `*_seeds.csv` files. Means over seeds are given with their 95 % t-interval (`mean +- half-width`). See docs/reproduction.md for the open choices.\n",
        format!("{:?}", args.which).to_lowercase(),
        cx.seeds,
        cx.first_seed,
        cx.first_seed + cx.seeds - 1,
        cx.trials,
        cx.eval_trials,
        cx.ws.parallel,
        if cx.learning.is_empty() { String::new() } else { format!(", learning settings `{}`", cx.learning.join(" ")) },
    );
    for (what, ids) in &missing {
        eprintln!("[rivals] {what}: {} run(s) missing: {}", ids.len(), ids.join(" "));
    }
    for s in &sections {
        let _ = writeln!(report, "## {}\n\n{}", s.title, s.markdown);
    }
    let path = args.out.join("report.md");
    std::fs::write(&path, report).map_err(|source| ExperimentError::Io { path: path.clone(), source })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paired_claim_is_decided_only_by_the_whole_interval() {
        let within = (-0.10, 0.10);
        assert_eq!(Verdict::of(-0.05, 0.08, within), Verdict::Reproduced);
        assert_eq!(Verdict::of(0.15, 0.40, within), Verdict::NotReproduced);
        assert_eq!(Verdict::of(-0.40, -0.12, within), Verdict::NotReproduced);
        assert_eq!(Verdict::of(0.02, 0.30, within), Verdict::Undecided, "one end in, one out");
        assert_eq!(Verdict::of(-0.20, 0.60, within), Verdict::Undecided, "the interval spans the whole band");
        assert_eq!(Verdict::of(f64::NAN, f64::NAN, within), Verdict::Undecided, "one seed has no interval");
        let leads = (0.0, f64::INFINITY);
        assert_eq!(Verdict::of(0.01, 0.2, leads), Verdict::Reproduced);
        assert_eq!(Verdict::of(-0.2, -0.05, leads), Verdict::NotReproduced);
    }

    #[test]
    fn a_claim_of_several_comparisons_fails_on_one_and_holds_only_on_all() {
        use Verdict::*;
        assert_eq!(Verdict::all_of([Reproduced, Reproduced]), Reproduced);
        assert_eq!(Verdict::all_of([Reproduced, Undecided]), Undecided);
        assert_eq!(Verdict::all_of([Undecided, NotReproduced, Reproduced]), NotReproduced);
        assert_eq!(Verdict::all_of([]), Undecided);
    }

    #[test]
    fn a_paired_claim_states_its_difference_and_the_seeds() {
        let mut md = String::new();
        // Differences of 0.5 and -0.5 in alternate seeds: mean 0, but far too spread to say
        // "within 10 points".
        let spread: Vec<f64> = (0..20).map(|k| if k % 2 == 0 { 0.5 } else { -0.5 }).collect();
        assert_eq!(check_paired(&mut md, "equal", &spread, (-0.1, 0.1)), Verdict::Undecided);
        assert!(md.starts_with("- **undecided by these seeds:** equal; the paired difference over 20 seeds 0.00 +- 0.2"), "{md}");
        let mut md = String::new();
        assert_eq!(check_paired(&mut md, "equal", &[0.02, 0.0, 0.02, 0.0], (-0.1, 0.1)), Verdict::Reproduced);
        assert!(md.starts_with("- **reproduced:** equal; the paired difference over 4 seeds 0.01 +- 0.02"), "{md}");
    }
}
