//! The `curricula` table: every curriculum a branch trained on, in the order it was
//! regenerated within the stage.

use super::{BranchId, Memory, MemoryError, RunId};
use ogr_agents::tasks::{Curriculum, TaskWeight};
use rusqlite::params;

impl Memory {
    /// Records the `seq`-th curriculum of a branch (regenerated every
    /// `curriculum_every` episodes).
    pub fn record_curriculum(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        seq: u32,
        curriculum: &Curriculum,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT OR REPLACE INTO curricula (run_id, stage, branch, seq, tasks) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![run.0, stage, branch, seq, serde_json::to_string(&curriculum.tasks).unwrap_or_default()],
        )
    }

    /// The latest curriculum of a branch (empty if none).
    pub fn curriculum(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<TaskWeight>, MemoryError> {
        self.branch_json(
            run,
            BranchId { stage, branch },
            "SELECT tasks FROM curricula WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY seq DESC LIMIT 1",
            "curriculum",
        )
    }
}
