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

/// Mean, min and max over seeds, per trial (curves of equal length).
pub fn spread(curves: &[Vec<f64>]) -> Vec<(f64, f64, f64)> {
    let n = curves.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|k| {
            let vals: Vec<f64> = curves.iter().map(|c| c[k]).collect();
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (mean, min, max)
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
    fn window_rates_and_spread() {
        let o: Vec<String> = ["passer", "draw", "passer", "interceptor"].iter().map(|s| s.to_string()).collect();
        assert_eq!(window_rate(&o, "passer", 2), vec![1.0, 0.5, 0.5, 0.5]);
        let s = spread(&[vec![0.0, 1.0], vec![1.0, 1.0]]);
        assert_eq!(s, vec![(0.5, 0.0, 1.0), (1.0, 1.0, 1.0)]);
        assert_eq!(mean_over(&[1.0, 2.0, 3.0], 2, 3), 2.5);
        assert!(mean_over(&[1.0], 2, 3).is_nan());
    }
}
