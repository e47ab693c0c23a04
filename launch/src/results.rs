//! What a run leaves in its directory for people: `trials.csv` (every trial),
//! `learning_curve.csv` and `learning_curve.png` (success rates over the last
//! [`WINDOW`] trials), and the `[results]` table of `summary.toml`. The rows and the table are
//! serde types; the experiments read them with the same declarations.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::monitor::{TrialLog, WINDOW};
use crate::plot::{Chart, PlotError, Series, line_chart};

/// Writing or reading a run's results failed.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// A CSV file could not be written or read, or a row does not fit its type.
    #[error("{}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The cause, with the line where there is one.
        source: csv::Error,
    },
    /// The learning curve could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// One row of `trials.csv`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrialRow {
    /// Trial number (1-based).
    pub trial: u32,
    /// `passer`, `interceptor` or `draw` ([`rivals_contract::Outcome::name`]).
    pub outcome: String,
    /// Frames the trial lasted.
    pub frames: u32,
    /// On a passer success, the receiver that got the ball (`left` or `right`), else empty.
    /// (Absent in runs made before 2026-12-15.)
    #[serde(default)]
    pub receiver: String,
}

/// One row of `learning_curve.csv`: rates over the last [`WINDOW`] trials after `trial`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Trial number (1-based).
    pub trial: u32,
    /// Passer success rate.
    pub passer: f64,
    /// Interceptor success rate.
    pub interceptor: f64,
    /// Draw rate.
    pub draw: f64,
}

/// Outcome rates over a window of trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// Passer successes / trials.
    pub passer: f64,
    /// Interceptor successes / trials.
    pub interceptor: f64,
    /// Draws / trials.
    pub draw: f64,
}

/// The `[results]` table of `summary.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResults {
    /// Trials finished.
    pub trials: usize,
    /// Trials the passer won.
    pub passer_successes: usize,
    /// Trials the interceptor won.
    pub interceptor_successes: usize,
    /// Draws.
    pub draws: usize,
    /// Trial events the monitor lost (0 unless it fell behind).
    pub lost_trial_events: u64,
    /// Trials in the last window: [`WINDOW`], or fewer if the run had fewer.
    pub last_window: usize,
    /// Rates over the last `last_window` trials.
    pub last: Rates,
}

/// Writes a CSV file of serde rows.
pub fn write_csv<R: Serialize>(path: &Path, rows: impl IntoIterator<Item = R>) -> Result<(), ResultsError> {
    let err = |source| ResultsError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    w.flush().map_err(|e| err(e.into()))
}

/// Reads a CSV file of serde rows; a row that does not fit names its line.
pub fn read_csv<R: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<R>, ResultsError> {
    let err = |source| ResultsError::Csv { path: path.to_path_buf(), source };
    csv::Reader::from_path(path).map_err(err)?.deserialize().map(|r| r.map_err(err)).collect()
}

/// The trials of a run directory, from its `trials.csv`.
pub fn read_trials(run_dir: &Path) -> Result<Vec<TrialRow>, ResultsError> {
    read_csv(&run_dir.join("trials.csv"))
}

fn rates((passer, interceptor, draw): (f64, f64, f64)) -> Rates {
    let r = |v| rivals_node::stats::round(v, 4);
    Rates { passer: r(passer), interceptor: r(interceptor), draw: r(draw) }
}

/// Writes the CSV files and the plot into `dir`; returns the `[results]` table.
pub fn write(dir: &Path, log: &TrialLog, title: &str) -> Result<RunResults, ResultsError> {
    write_csv(&dir.join("trials.csv"), log.rows())?;
    let curve: Vec<CurveRow> = (0..log.trials.len())
        .map(|k| {
            let r = rates(log.window_rates(k + 1));
            CurveRow { trial: log.trials[k].trial, passer: r.passer, interceptor: r.interceptor, draw: r.draw }
        })
        .collect();
    write_csv(&dir.join("learning_curve.csv"), &curve)?;
    if !curve.is_empty() {
        let series = |label: &str, y: fn(&CurveRow) -> f64| Series::line(label, curve.iter().map(|c| (c.trial as f64, y(c))).collect());
        let window = if curve.len() < WINDOW { format!("all trials so far (the window is {WINDOW}; this run has {})", curve.len()) } else { format!("the last {WINDOW} trials") };
        let caption = format!("{title}: success rates over {window}");
        let chart = Chart { title: &caption, x_label: "trial", y_label: "success rate", y_range: Some((0.0, 1.0)), markers: Vec::new(), band_legend: None };
        line_chart(&dir.join("learning_curve.png"), &chart, &[series("passer", |c| c.passer), series("interceptor", |c| c.interceptor), series("draw", |c| c.draw)])?;
    }
    let n = log.trials.len();
    let count = |o| log.trials.iter().filter(|t| t.outcome == o).count();
    use rivals_contract::Outcome;
    Ok(RunResults {
        trials: n,
        passer_successes: count(Outcome::PasserSuccess),
        interceptor_successes: count(Outcome::InterceptorSuccess),
        draws: count(Outcome::Draw),
        lost_trial_events: log.lost_events,
        last_window: n.min(WINDOW),
        last: rates(log.window_rates(n)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::monitor::TrialResult;
    use rivals_contract::Outcome;

    #[test]
    fn trials_read_back_as_written_and_a_bad_row_names_its_line() {
        let dir = std::env::temp_dir().join(format!("rivals-results-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let outcomes = [Outcome::PasserSuccess, Outcome::Draw, Outcome::InterceptorSuccess];
        let log =
            TrialLog { trials: outcomes.iter().enumerate().map(|(i, &o)| TrialResult { trial: i as u32 + 1, outcome: o, frames: 10 * i as u32, receiver: None }).collect(), ..Default::default() };
        let results = write(&dir, &log, "test").unwrap();
        assert_eq!((results.trials, results.passer_successes, results.draws, results.last_window), (3, 1, 1, 3));
        let rows = read_trials(&dir).unwrap();
        assert_eq!(rows.iter().map(|r| r.outcome.as_str()).collect::<Vec<_>>(), ["passer", "draw", "interceptor"]);
        let curve: Vec<CurveRow> = read_csv(&dir.join("learning_curve.csv")).unwrap();
        assert_eq!(curve[1].passer, 0.5);
        std::fs::write(dir.join("trials.csv"), "trial,outcome,frames\n1,passer,10\nx,draw,3\n").unwrap();
        let err = read_trials(&dir).unwrap_err().to_string();
        assert!(err.contains("trials.csv") && err.contains("line: 3"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
