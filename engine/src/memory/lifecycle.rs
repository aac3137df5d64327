//! The stage loop's bookkeeping in the memory: which stages are complete (what resume
//! continues after), which branches failed and why, the faults a run met (agent
//! fallbacks, reward errors), and discarding the rows of a stage that a killed process
//! left half done.

use super::{Memory, MemoryError, RunId};
use rusqlite::params;

/// Something that went wrong and was handled, as the memory keeps it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fault {
    /// Stage.
    pub stage: u32,
    /// Branch, when the fault concerns one.
    pub branch: Option<u32>,
    /// Kind, e.g. `orchestrator-fallback`, `reward-error`, `reflection-fallback`.
    pub kind: String,
    /// What happened and what was done about it.
    pub message: String,
}

/// A stage's lifecycle state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageStatus {
    /// Stage.
    pub stage: u32,
    /// The chosen branch, once reflected.
    pub chosen_branch: Option<u32>,
    /// How the choice was made (the reflection's reasons or the fallback).
    pub choice_note: Option<String>,
    /// When the stage was completed (its checkpoints written).
    pub completed: Option<String>,
}

impl Memory {
    /// Records a fault.
    pub fn record_fault(&self, run: RunId, f: &Fault) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO faults (run_id, stage, branch, kind, message, created) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![run.0, f.stage, f.branch, f.kind, f.message, super::now()],
        )
    }

    /// The run's faults, in the order they happened.
    pub fn faults(&self, run: RunId) -> Result<Vec<Fault>, MemoryError> {
        self.rows(
            "SELECT stage, branch, kind, message FROM faults WHERE run_id = ?1 ORDER BY id",
            params![run.0],
            |r| {
                Ok(Fault {
                    stage: r.get(0)?,
                    branch: r.get(1)?,
                    kind: r.get(2)?,
                    message: r.get(3)?,
                })
            },
        )
    }

    /// Marks a branch failed (it cannot be chosen).
    pub fn record_branch_failure(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        why: &str,
    ) -> Result<(), MemoryError> {
        self.execute(
            "UPDATE branches SET failure = ?4 WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
            params![run.0, stage, branch, why],
        )
    }

    /// A branch's failure, if it failed.
    pub fn branch_failure(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Option<String>, MemoryError> {
        self.branch_text(run, stage, branch, "failure")
    }

    /// Records how the stage's branch was chosen.
    pub fn record_choice_note(
        &self,
        run: RunId,
        stage: u32,
        note: &str,
    ) -> Result<(), MemoryError> {
        self.execute(
            "UPDATE stages SET choice_note = ?3 WHERE run_id = ?1 AND stage = ?2",
            params![run.0, stage, note],
        )
    }

    /// Marks a stage complete: its choice and checkpoints are final.
    pub fn complete_stage(&self, run: RunId, stage: u32) -> Result<(), MemoryError> {
        self.execute(
            "UPDATE stages SET completed = ?3 WHERE run_id = ?1 AND stage = ?2",
            params![run.0, stage, super::now()],
        )
    }

    /// Every stage's lifecycle state, in stage order.
    pub fn stage_statuses(&self, run: RunId) -> Result<Vec<StageStatus>, MemoryError> {
        self.rows(
            "SELECT stage, chosen_branch, choice_note, completed FROM stages WHERE run_id = ?1 ORDER BY stage",
            params![run.0],
            |r| {
                Ok(StageStatus {
                    stage: r.get(0)?,
                    chosen_branch: r.get(1)?,
                    choice_note: r.get(2)?,
                    completed: r.get(3)?,
                })
            },
        )
    }

    /// The last completed stage (0 when none).
    pub fn last_completed_stage(&self, run: RunId) -> Result<u32, MemoryError> {
        Ok(self
            .stage_statuses(run)?
            .iter()
            .filter(|s| s.completed.is_some())
            .map(|s| s.stage)
            .max()
            .unwrap_or(0))
    }

    /// Deletes every row of stages after `keep_through` (what a killed process left of a
    /// stage in progress), so resuming redoes that stage from a clean slate. Returns the
    /// number of episodes removed.
    pub fn discard_stages_after(&self, run: RunId, keep_through: u32) -> Result<u64, MemoryError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(|x| self.err(x))?;
        let p = params![run.0, keep_through];
        tx.execute(
            "DELETE FROM episode_components WHERE episode_id IN (SELECT id FROM episodes WHERE run_id = ?1 AND stage > ?2)",
            p,
        )
        .map_err(|x| self.err(x))?;
        let episodes = tx
            .execute("DELETE FROM episodes WHERE run_id = ?1 AND stage > ?2", p)
            .map_err(|x| self.err(x))?;
        for table in [
            "agent_calls",
            "reward_scripts",
            "curricula",
            "evaluations",
            "target_tests",
            "clips",
            "review_requests",
            "faults",
            "branches",
            "stages",
        ] {
            tx.execute(
                &format!("DELETE FROM {table} WHERE run_id = ?1 AND stage > ?2"),
                p,
            )
            .map_err(|x| self.err(x))?;
        }
        tx.commit().map_err(|x| self.err(x))?;
        Ok(episodes as u64)
    }
}
