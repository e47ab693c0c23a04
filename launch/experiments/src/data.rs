//! Reading what runs left behind (CSV files in the run directory) and the statistics of the
//! reports.

use std::path::{Path, PathBuf};

use rivals::results::read_trials;

use crate::ExperimentError;

/// A CSV file with a header, read with the `csv` crate, whose columns are looked up by name
/// (the agents' records have one column per module, so their width is not fixed).
pub struct Table {
    path: PathBuf,
    header: csv::StringRecord,
    rows: Vec<csv::StringRecord>,
}

impl Table {
    /// Reads `path`; every row must have the header's number of fields.
    pub fn read(path: &Path) -> Result<Table, ExperimentError> {
        let err = |source| ExperimentError::Csv { path: path.to_path_buf(), source };
        let mut reader = csv::Reader::from_path(path).map_err(err)?;
        let header = reader.headers().map_err(err)?.clone();
        let rows = reader.records().collect::<Result<Vec<_>, _>>().map_err(err)?;
        Ok(Table { path: path.to_path_buf(), header, rows })
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True if the file has no data rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// True if the file has a column `name`.
    pub fn has(&self, name: &str) -> bool {
        self.header.iter().any(|h| h == name)
    }

    fn data_error(&self, row: usize, message: String) -> ExperimentError {
        ExperimentError::Data { path: self.path.clone(), line: row + 2, message }
    }

    /// Field `name` of row `row` as text.
    pub fn text(&self, row: usize, name: &str) -> Result<&str, ExperimentError> {
        let column = self.header.iter().position(|h| h == name).ok_or_else(|| self.data_error(row, format!("no column {name:?}")))?;
        self.rows[row].get(column).ok_or_else(|| self.data_error(row, format!("no field {name:?}")))
    }

    /// Field `name` of row `row` as a number.
    pub fn number(&self, row: usize, name: &str) -> Result<f64, ExperimentError> {
        let v = self.text(row, name)?;
        v.parse().map_err(|_| self.data_error(row, format!("{name} = {v:?} is not a number")))
    }
}

/// Outcomes of a run's trials in order, from its `trials.csv`.
pub fn outcomes(run_dir: &Path) -> Result<Vec<String>, ExperimentError> {
    Ok(read_trials(run_dir)?.into_iter().map(|t| t.outcome).collect())
}

/// Rate of `what` over the last `window` trials, after every trial.
pub fn window_rate(outcomes: &[String], what: &str, window: usize) -> Vec<f64> {
    (1..=outcomes.len())
        .map(|end| {
            let slice = &outcomes[end.saturating_sub(window)..end];
            slice.iter().filter(|o| *o == what).count() as f64 / slice.len() as f64
        })
        .collect()
}

/// One trial's values over seeds: their mean, min and max, and the half-width of the mean's
/// 95 % t-interval (NaN with one seed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Mean over seeds.
    pub mean: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Half-width of the mean's 95 % t-interval ([`t_interval`]).
    pub half: f64,
}

/// The [`Spread`] over seeds, per trial (curves of equal length).
pub fn spread(curves: &[Vec<f64>]) -> Vec<Spread> {
    let n = curves.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|k| {
            let vals: Vec<f64> = curves.iter().map(|c| c[k]).collect();
            let (mean, half) = t_interval(&vals);
            let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            Spread { mean, min, max, half }
        })
        .collect()
}

/// Mean of `values[from..to]` (1-based trial numbers, inclusive), or NaN when empty.
pub fn mean_over(values: &[f64], from: usize, to: usize) -> f64 {
    let to = to.min(values.len());
    if from == 0 || from > to {
        return f64::NAN;
    }
    let s = &values[from - 1..to];
    s.iter().sum::<f64>() / s.len() as f64
}

/// Two-sided 95 % quantiles of Student's t for 1..=30 degrees of freedom.
const T95: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052,
    2.048, 2.045, 2.042,
];

/// Mean of `values` and the half-width of its 95 % t-interval (NaN with fewer than two values;
/// the normal quantile beyond 30 degrees of freedom). NaN values (a stage a run did not reach)
/// are left out.
pub fn t_interval(values: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, f64::NAN);
    }
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let t = T95.get(n - 2).copied().unwrap_or(1.96);
    (mean, t * sd / (n as f64).sqrt())
}

/// `mean +- half` of [`t_interval`], two decimals (`-` when there is no value).
pub fn fmt_interval(values: &[f64]) -> String {
    match t_interval(values) {
        (m, _) if m.is_nan() => "-".into(),
        (m, h) if h.is_nan() => format!("{m:.2}"),
        (m, h) => format!("{m:.2} +- {h:.2}"),
    }
}

/// The module that acted in most frames of each trial, from `agents/<agent>.trials.csv`:
/// `(trial, module)`, for trials in which a learner acted.
pub fn acting_modules(run_dir: &Path, agent: &str) -> Result<Vec<(u32, usize)>, ExperimentError> {
    let t = Table::read(&run_dir.join("agents").join(format!("{agent}.trials.csv")))?;
    let columns: Vec<String> = (0..8).map(|i| format!("module{i}_frames")).take_while(|c| t.has(c)).collect();
    let mut out = Vec::with_capacity(t.len());
    for row in 0..t.len() {
        let frames = columns.iter().map(|c| t.number(row, c)).collect::<Result<Vec<f64>, _>>()?;
        let best = (0..frames.len()).filter(|&i| frames[i] > 0.0).max_by(|&a, &b| frames[a].total_cmp(&frames[b]).then(b.cmp(&a)));
        if let Some(m) = best {
            out.push((t.number(row, "trial")? as u32, m));
        }
    }
    Ok(out)
}

/// The side the scripted interceptor blocked in each trial (`left`/`right`, from its records'
/// `blocked` column), by trial number.
pub fn blocked_sides(run_dir: &Path) -> Result<std::collections::HashMap<u32, String>, ExperimentError> {
    let t = Table::read(&run_dir.join("agents").join("interceptor.trials.csv"))?;
    let mut out = std::collections::HashMap::new();
    for row in 0..t.len() {
        let side = t.text(row, "blocked")?;
        if !side.is_empty() {
            out.insert(t.number(row, "trial")? as u32, side.to_string());
        }
    }
    Ok(out)
}

/// The receiver of each passer success (`left`/`right`, from `trials.csv`), by trial number.
pub fn pass_receivers(run_dir: &Path) -> Result<std::collections::HashMap<u32, String>, ExperimentError> {
    Ok(read_trials(run_dir)?.into_iter().filter(|t| !t.receiver.is_empty()).map(|t| (t.trial, t.receiver)).collect())
}

/// True if an agent's second module specialises: among `acting` (trial, module) pairs in
/// `trials`, the module acting most often differs between the two situations (`situation` of a
/// trial: `left` or `right`), each seen in at least `min_trials` trials.
pub fn specialises(acting: &[(u32, usize)], trials: std::ops::RangeInclusive<u32>, situation: &std::collections::HashMap<u32, String>, min_trials: usize) -> bool {
    let mut counts: std::collections::BTreeMap<&str, [usize; 8]> = std::collections::BTreeMap::new();
    for (trial, module) in acting.iter().filter(|(t, _)| trials.contains(t)) {
        if let Some(side) = situation.get(trial) {
            counts.entry(side.as_str()).or_default()[(*module).min(7)] += 1;
        }
    }
    if counts.len() < 2 || counts.values().any(|c| c.iter().sum::<usize>() < min_trials) {
        return false;
    }
    let top: std::collections::BTreeSet<usize> = counts.values().map(|c| (0..8).max_by_key(|&m| (c[m], std::cmp::Reverse(m))).unwrap_or(0)).collect();
    top.len() > 1
}

/// Wilson 95% interval of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z) = (n as f64, k as f64 / n as f64, 1.96f64);
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / (1.0 + z * z / n);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Experiences per module the agent reported in its log (`experiences per module [a, b]`).
pub fn module_experiences(run_dir: &Path, agent: &str) -> Result<Vec<u64>, ExperimentError> {
    let path = run_dir.join("logs").join(format!("{agent}.log"));
    let text = std::fs::read_to_string(&path).map_err(|source| ExperimentError::Io { path: path.clone(), source })?;
    let found = text.lines().enumerate().filter(|(_, l)| l.contains("experiences per module")).last();
    let (index, line) = found.ok_or_else(|| ExperimentError::Data { path: path.clone(), line: 0, message: "no final summary line".into() })?;
    let list = line.rsplit('[').next().unwrap_or("").trim_end_matches(']');
    let bad = || ExperimentError::Data { path: path.clone(), line: index + 1, message: format!("cannot read {line:?}") };
    list.split(',').map(|v| v.trim().parse::<u64>().map_err(|_| bad())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_contains_the_rate_and_shrinks_with_n() {
        let (lo, hi) = wilson(59, 100);
        assert!(lo < 0.59 && 0.59 < hi);
        assert!((hi - lo - 0.19).abs() < 0.01, "about +-9.6 points at n = 100: {lo} {hi}");
        let (lo2, hi2) = wilson(590, 1000);
        assert!(hi2 - lo2 < hi - lo);
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn t_intervals_and_specialisation() {
        let (m, h) = t_interval(&[0.2, 0.4, 0.6]);
        assert!((m - 0.4).abs() < 1e-12 && (h - 4.303 * 0.2 / 3f64.sqrt()).abs() < 1e-9, "{m} {h}");
        assert!(t_interval(&[0.5]).1.is_nan());
        assert_eq!(t_interval(&[f64::NAN, 0.5, 0.5]), (0.5, 0.0), "NaN values are left out");
        let sides: std::collections::HashMap<u32, String> = (1..=40).map(|t| (t, if t % 2 == 0 { "left" } else { "right" }.to_string())).collect();
        let by_side: Vec<(u32, usize)> = (1..=40).map(|t| (t, (t % 2) as usize)).collect();
        assert!(specialises(&by_side, 1..=40, &sides, 10));
        assert!(!specialises(&by_side, 1..=40, &sides, 30), "too few trials per side");
        let one: Vec<(u32, usize)> = (1..=40).map(|t| (t, 0)).collect();
        assert!(!specialises(&one, 1..=40, &sides, 5), "one module for both sides");
    }

    #[test]
    fn window_rates_and_spread() {
        let o: Vec<String> = ["passer", "draw", "passer", "interceptor"].iter().map(|s| s.to_string()).collect();
        assert_eq!(window_rate(&o, "passer", 2), vec![1.0, 0.5, 0.5, 0.5]);
        let s = spread(&[vec![0.0, 1.0], vec![1.0, 1.0]]);
        assert_eq!((s[0].mean, s[0].min, s[0].max), (0.5, 0.0, 1.0));
        // Two seeds: t(1) = 12.706 times the standard error 0.5.
        assert!((s[0].half - 12.706 * 0.5).abs() < 1e-9, "{:?}", s[0]);
        assert_eq!(s[1], Spread { mean: 1.0, min: 1.0, max: 1.0, half: 0.0 });
        assert!(spread(&[vec![0.3]])[0].half.is_nan(), "one seed has no interval");
        assert_eq!(mean_over(&[1.0, 2.0, 3.0], 2, 3), 2.5);
        assert!(mean_over(&[1.0], 2, 3).is_nan());
    }
}
