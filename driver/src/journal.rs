//! The job journal: what a run has done, rewritten (atomically) whenever a cut is done
//! and when the job stops, so that a fault, a crash or a pulled plug leaves a record to
//! resume from. JSON, one object.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "honeycut-journal/1";

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    Running,
    Completed,
    Stopped,
}

/// How the lines carried out were known while the job ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExecutedFrom {
    /// Each line sent with its number, the status reports naming the line that runs
    /// (`Ln:`): exact, even past a line a controller without an error latch refused.
    LineNumbers,
    /// The planner blocks still queued (`Bf:`) against those acknowledged: exact while
    /// every acknowledged line made the blocks the program says.
    PlannerBuffer,
}

impl std::fmt::Display for ExecutedFrom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ExecutedFrom::LineNumbers => "the line numbers the controller reports (Ln:)",
            ExecutedFrom::PlannerBuffer => "the controller's planner queue (Bf:)",
        })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Journal {
    pub format: String,
    /// The G-code file and its FNV-1a hash: a journal resumes only its own program.
    pub program: String,
    pub program_hash: String,
    /// The machine (port or "twin").
    pub machine: String,
    pub cuts_total: usize,
    /// Cuts whose plunge was carried out (the wall is severed), in program order: a
    /// resume starts at cut `cuts_done`.
    pub cuts_done: usize,
    /// Cuts whose plunge and retract the controller had acknowledged (≥ `cuts_done`;
    /// acknowledged is not yet done: the controller's buffer may hold them).
    pub cuts_acknowledged: usize,
    pub state: JobState,
    /// What stopped the job.
    pub fault: Option<String>,
    /// Whether the knife was seen at safe Z after the stop (None while running).
    pub knife_up: Option<bool>,
    /// The position last reported, X Y Z A, in work coordinates (the program's frame).
    pub position_mm: Option<[f64; 4]>,
    /// Cuts after `cuts_done` that were carried out all the same (a controller without an
    /// error latch, GRBL 1.1, runs on past a refused line): the resume skips them.
    #[serde(default)]
    pub cuts_done_beyond: Vec<usize>,
    /// How the cuts done were counted (None: the controller did not list `$10`).
    #[serde(default)]
    pub executed_from: Option<ExecutedFrom>,
    /// The controller's work offset when the job ran (machine = work + offset): a resume
    /// under another offset would cut the rest of the part somewhere else, so it refuses.
    #[serde(default)]
    pub work_offset_mm: Option<[f64; 4]>,
    /// The controller must be homed before resuming (its position was lost).
    pub needs_homing: bool,
    /// How many times this job has been started (1 = never resumed).
    pub starts: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: cannot read the journal: {why}")]
    Read { path: PathBuf, why: String },
    #[error("{path}: not a honeycut job journal: {why}")]
    Format { path: PathBuf, why: String },
    #[error("{path}: cannot write the journal: {why} (the job was stopped so that nothing is done unrecorded)")]
    Write { path: PathBuf, why: String },
    #[error("{path}: this journal belongs to {journal_program} (hash {journal_hash}), not to {program} (hash {hash}); give the G-code the journal was written for")]
    WrongProgram {
        path: PathBuf,
        journal_program: String,
        journal_hash: String,
        program: String,
        hash: String,
    },
}

impl Journal {
    pub fn load(path: &Path) -> Result<Journal, JournalError> {
        let text = std::fs::read_to_string(path).map_err(|e| JournalError::Read {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        let j: Journal = serde_json::from_str(&text).map_err(|e| JournalError::Format {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        if j.format != FORMAT {
            return Err(JournalError::Format {
                path: path.to_path_buf(),
                why: format!("format {:?}, this honeycut reads {FORMAT:?}", j.format),
            });
        }
        if j.cuts_done > j.cuts_total {
            return Err(JournalError::Format {
                path: path.to_path_buf(),
                why: format!("{} cuts done of {}", j.cuts_done, j.cuts_total),
            });
        }
        Ok(j)
    }

    /// Writes to a temporary file beside `path` and renames it over: a reader never sees
    /// half a journal.
    pub fn save(&self, path: &Path) -> Result<(), JournalError> {
        let err = |e: std::io::Error| JournalError::Write {
            path: path.to_path_buf(),
            why: e.to_string(),
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let text = serde_json::to_string_pretty(self).map_err(|e| JournalError::Write {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
        std::fs::write(&tmp, text + "\n").map_err(err)?;
        std::fs::rename(&tmp, path).map_err(err)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("honeycut-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("j.json");
        let j = Journal {
            format: FORMAT.into(),
            program: "part.nc".into(),
            program_hash: "00ff".into(),
            machine: "twin".into(),
            cuts_total: 10,
            cuts_done: 4,
            cuts_acknowledged: 6,
            state: JobState::Stopped,
            fault: Some("ALARM:1".into()),
            knife_up: Some(true),
            position_mm: Some([1.0, 2.0, 5.0, 0.0]),
            work_offset_mm: None,
            cuts_done_beyond: Vec::new(),
            executed_from: None,
            needs_homing: false,
            starts: 1,
        };
        j.save(&path).unwrap();
        assert_eq!(Journal::load(&path).unwrap(), j);
        std::fs::write(&path, "{\"format\":\"x\"}").unwrap();
        assert!(Journal::load(&path)
            .unwrap_err()
            .to_string()
            .contains("j.json"));
        let mut bad = j.clone();
        bad.cuts_done = 11;
        bad.save(&path).unwrap();
        assert!(matches!(
            Journal::load(&path),
            Err(JournalError::Format { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
