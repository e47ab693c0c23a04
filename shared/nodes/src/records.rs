//! The agent's records in the run directory, for reports and plots:
//! `agents/<agent>.trials.csv` (one row per trial) and, with `--trace`,
//! `agents/<agent>.decisions.csv` (one row per decision of the learner).

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rivals_contract::{Agent, Command, Outcome, Percept};
use rivals_node::NodeError;
use rivals_policy::{Learner, TrialRecord};
use serde::{Deserialize, Serialize};

/// One CSV file being appended to, with the bytes written so far (its header is written with
/// the first row).
struct CsvFile {
    path: PathBuf,
    w: BufWriter<File>,
    written: u64,
}

impl CsvFile {
    /// Opens `path` keeping its first `keep` bytes (0: a new file).
    fn open(path: PathBuf, keep: u64) -> Result<CsvFile, NodeError> {
        let err = |e| NodeError::file(path.clone(), e);
        let mut f = OpenOptions::new().create(true).write(true).truncate(keep == 0).open(&path).map_err(err)?;
        let len = f.metadata().map_err(err)?.len();
        if len < keep {
            return Err(NodeError::logic(format!("{}: {len} bytes, the saved state expects at least {keep}", path.display())));
        }
        f.set_len(keep).map_err(err)?;
        f.seek(SeekFrom::End(0)).map_err(err)?;
        Ok(CsvFile { path, w: BufWriter::new(f), written: keep })
    }

    fn append(&mut self, line: &str) -> Result<(), NodeError> {
        self.w.write_all(line.as_bytes()).map_err(|e| NodeError::file(self.path.clone(), e))?;
        self.written += line.len() as u64;
        Ok(())
    }

    fn has_header(&self) -> bool {
        self.written > 0
    }
}

/// How far the records got: restoring it truncates the files back to this point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecordsMark {
    trials_bytes: u64,
    decisions_bytes: Option<u64>,
    last_decisions: u64,
}

/// Writers of the two CSV files.
pub struct Records {
    trials: CsvFile,
    decisions: Option<CsvFile>,
    last_decisions: u64,
}

fn outcome_name(o: u8) -> &'static str {
    Outcome::try_from(o).map_or("none", Outcome::name)
}

impl Records {
    /// Creates `dir/<agent>.trials.csv` (and the decisions file if `trace`).
    pub fn create(dir: &Path, agent: Agent, trace: bool) -> Result<Records, NodeError> {
        Records::resume(dir, agent, trace, RecordsMark::default())
    }

    /// Reopens the files of `dir` cut back to `mark` (a mark of nothing: new files).
    pub fn resume(dir: &Path, agent: Agent, trace: bool, mark: RecordsMark) -> Result<Records, NodeError> {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::file(dir, e))?;
        let trials = CsvFile::open(dir.join(format!("{}.trials.csv", agent.name())), mark.trials_bytes)?;
        let decisions = if trace { Some(CsvFile::open(dir.join(format!("{}.decisions.csv", agent.name())), mark.decisions_bytes.unwrap_or(0))?) } else { None };
        Ok(Records { trials, decisions, last_decisions: mark.last_decisions })
    }

    /// Flushes the files and returns how far they got.
    pub fn mark(&mut self) -> Result<RecordsMark, NodeError> {
        self.flush()?;
        Ok(RecordsMark { trials_bytes: self.trials.written, decisions_bytes: self.decisions.as_ref().map(|d| d.written), last_decisions: self.last_decisions })
    }

    /// One finished trial.
    pub fn trial(&mut self, r: &TrialRecord) -> Result<(), NodeError> {
        let mut line = String::new();
        if !self.trials.has_header() {
            line.push_str("trial,outcome,frames,blocked,decisions");
            for i in 0..r.module_frames.len() {
                line.push_str(&format!(",module{i}_frames"));
            }
            line.push('\n');
        }
        let blocked = match r.blocked_left {
            Some(true) => "left",
            Some(false) => "right",
            None => "",
        };
        line.push_str(&format!("{},{},{},{blocked},{}", r.trial, outcome_name(r.outcome), r.frames, r.decisions));
        for n in &r.module_frames {
            line.push_str(&format!(",{n}"));
        }
        line.push('\n');
        self.trials.append(&line)
    }

    /// The command of one frame; written if it started a new decision.
    pub fn decision(&mut self, frame: u64, p: &Percept, cmd: &Command, learner: &Learner) -> Result<(), NodeError> {
        let Some(file) = self.decisions.as_mut() else { return Ok(()) };
        if learner.decisions() == self.last_decisions {
            return Ok(());
        }
        self.last_decisions = learner.decisions();
        let mut line = String::new();
        if !file.has_header() {
            line.push_str("frame,trial,trial_frame,state,module,action");
            for i in 0..cmd.n_modules {
                line.push_str(&format!(",log_reliability{i}"));
            }
            line.push('\n');
        }
        let state = if learner.macro_actions() { p.state_macro } else { p.state_primitive };
        line.push_str(&format!("{frame},{},{},{state},{},{}", p.trial, p.trial_frame, cmd.module, cmd.action));
        for g in &cmd.reliability[..cmd.n_modules as usize] {
            line.push_str(&format!(",{g}"));
        }
        line.push('\n');
        file.append(&line)
    }

    /// Flushes both files.
    pub fn flush(&mut self) -> Result<(), NodeError> {
        for f in std::iter::once(&mut self.trials).chain(self.decisions.as_mut()) {
            f.w.flush().map_err(|e| NodeError::file(f.path.clone(), e))?;
        }
        Ok(())
    }
}
