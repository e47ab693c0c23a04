//! The agent's records in the run directory, for reports and plots:
//! `agents/<agent>.trials.csv` (one row per trial) and, with `--trace`,
//! `agents/<agent>.decisions.csv` (one row per decision of the learner).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use rivals_contract::{Agent, Command, Outcome, Percept};
use rivals_node::NodeError;
use rivals_policy::{Learner, TrialRecord};

/// Writers of the two CSV files.
pub struct Records {
    trials: (PathBuf, BufWriter<File>, bool),
    decisions: Option<(PathBuf, BufWriter<File>, bool)>,
    last_decisions: u64,
}

fn create(path: PathBuf) -> Result<(PathBuf, BufWriter<File>, bool), NodeError> {
    let f = File::create(&path).map_err(|e| NodeError::file(path.clone(), e))?;
    Ok((path, BufWriter::new(f), false))
}

fn outcome_name(o: u8) -> &'static str {
    Outcome::try_from(o).map_or("none", Outcome::name)
}

impl Records {
    /// Creates `dir/<agent>.trials.csv` (and the decisions file if `trace`).
    pub fn create(dir: &Path, agent: Agent, trace: bool) -> Result<Records, NodeError> {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::file(dir, e))?;
        let trials = create(dir.join(format!("{}.trials.csv", agent.name())))?;
        let decisions = if trace { Some(create(dir.join(format!("{}.decisions.csv", agent.name())))?) } else { None };
        Ok(Records { trials, decisions, last_decisions: 0 })
    }

    /// One finished trial.
    pub fn trial(&mut self, r: &TrialRecord) -> Result<(), NodeError> {
        let (path, w, header) = &mut self.trials;
        let mut line = String::new();
        if !*header {
            line.push_str("trial,outcome,frames,blocked,decisions");
            for i in 0..r.module_frames.len() {
                line.push_str(&format!(",module{i}_frames"));
            }
            line.push('\n');
            *header = true;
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
        w.write_all(line.as_bytes()).map_err(|e| NodeError::file(path.clone(), e))
    }

    /// The command of one frame; written if it started a new decision.
    pub fn decision(&mut self, frame: u64, p: &Percept, cmd: &Command, learner: &Learner) -> Result<(), NodeError> {
        let Some((path, w, header)) = &mut self.decisions else { return Ok(()) };
        if learner.decisions() == self.last_decisions {
            return Ok(());
        }
        self.last_decisions = learner.decisions();
        let mut line = String::new();
        if !*header {
            line.push_str("frame,trial,trial_frame,state,module,action");
            for i in 0..cmd.n_modules {
                line.push_str(&format!(",log_reliability{i}"));
            }
            line.push('\n');
            *header = true;
        }
        let state = if learner.macro_actions() { p.state_macro } else { p.state_primitive };
        line.push_str(&format!("{frame},{},{},{state},{},{}", p.trial, p.trial_frame, cmd.module, cmd.action));
        for g in &cmd.reliability[..cmd.n_modules as usize] {
            line.push_str(&format!(",{g}"));
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(|e| NodeError::file(path.clone(), e))
    }

    /// Flushes both files.
    pub fn flush(&mut self) -> Result<(), NodeError> {
        for (path, w, _) in std::iter::once(&mut self.trials).chain(self.decisions.as_mut()) {
            w.flush().map_err(|e| NodeError::file(path.clone(), e))?;
        }
        Ok(())
    }
}
