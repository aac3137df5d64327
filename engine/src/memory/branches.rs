//! The `branches` table: each branch's sampling seed, the branch it starts from and its
//! policy checkpoint (its failure is lifecycle's).

use super::{BranchId, Memory, MemoryError, RunId};
use rusqlite::params;

impl Memory {
    /// Records a branch: its sampling seed, the branch it starts from, and (once
    /// trained) its policy checkpoint.
    pub fn record_branch(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        seed: u64,
        parent: Option<BranchId>,
        policy_path: Option<&str>,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO branches (run_id, stage, branch, seed, parent_stage, parent_branch, policy_path) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)
             ON CONFLICT(run_id, stage, branch) DO UPDATE SET seed = excluded.seed, parent_stage = excluded.parent_stage,
               parent_branch = excluded.parent_branch, policy_path = COALESCE(excluded.policy_path, policy_path)",
            params![run.0, stage, branch, seed as i64, parent.map(|p| p.stage), parent.map(|p| p.branch), policy_path],
        )
    }

    /// A branch's policy checkpoint path, when recorded.
    pub fn policy_path(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Option<String>, MemoryError> {
        self.branch_text(run, stage, branch, "policy_path")
    }

    /// One nullable text column of a branch's row (None when the row or value is absent).
    pub(super) fn branch_text(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        column: &'static str,
    ) -> Result<Option<String>, MemoryError> {
        Ok(self
            .branch_value::<Option<String>>(
                run,
                BranchId { stage, branch },
                &format!(
                    "SELECT {column} FROM branches WHERE run_id = ?1 AND stage = ?2 AND branch = ?3"
                ),
            )?
            .flatten())
    }
}
