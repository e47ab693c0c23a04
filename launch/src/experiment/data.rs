//! Reading what runs left behind (CSV files in the run directory) and the statistics of the
//! reports.

use std::path::Path;

/// A CSV file as rows of named fields.
pub struct Csv {
    path: String,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads `path`; every row must have the header's number of fields.
    pub fn read(path: &Path) -> Result<Csv, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().ok_or_else(|| format!("{}: empty file", path.display()))?.split(',').map(str::to_string).collect();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let row: Vec<String> = line.split(',').map(str::to_string).collect();
            if row.len() != header.len() {
                return Err(format!("{}:{}: {} fields, the header has {}", path.display(), i + 2, row.len(), header.len()));
            }
            rows.push(row);
        }
        Ok(Csv { path: path.display().to_string(), header, rows })
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    fn column(&self, name: &str) -> Result<usize, String> {
        self.header.iter().position(|h| h == name).ok_or_else(|| format!("{}: no column {name:?}", self.path))
    }

    /// Field `name` of row `row` as text.
    pub fn text(&self, row: usize, name: &str) -> Result<&str, String> {
        Ok(&self.rows[row][self.column(name)?])
    }

    /// Field `name` of row `row` as a number.
    pub fn number(&self, row: usize, name: &str) -> Result<f64, String> {
        let v = self.text(row, name)?;
        v.parse().map_err(|_| format!("{}:{}: {name} = {v:?} is not a number", self.path, row + 2))
    }
}

/// Outcomes of a run's trials in order, from its `trials.csv`.
pub fn outcomes(run_dir: &Path) -> Result<Vec<String>, String> {
    let csv = Csv::read(&run_dir.join("trials.csv"))?;
    (0..csv.len()).map(|r| csv.text(r, "outcome").map(str::to_string)).collect()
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
pub fn module_experiences(run_dir: &Path, agent: &str) -> Result<Vec<u64>, String> {
    let path = run_dir.join("logs").join(format!("{agent}.log"));
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let line = text.lines().rev().find(|l| l.contains("experiences per module")).ok_or_else(|| format!("{}: no final summary line", path.display()))?;
    let list = line.rsplit('[').next().unwrap_or("").trim_end_matches(']');
    list.split(',').map(|v| v.trim().parse::<u64>().map_err(|_| format!("{}: cannot read {line:?}", path.display()))).collect()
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
