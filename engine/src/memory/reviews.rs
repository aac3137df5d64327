//! The `review_requests` table: the variables a generated reward asked for, by branch,
//! with the review store's request id once filed.

use super::{Memory, MemoryError, RunId};
use ogr_agents::agents::ReviewDraft;
use rusqlite::params;

/// A review request a generator raised, as the memory keeps it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReviewRow {
    /// Stage.
    pub stage: u32,
    /// Branch.
    pub branch: u32,
    /// The variable asked for.
    pub variable: String,
    /// The review store's request id, once filed.
    pub request_id: Option<String>,
}

impl Memory {
    /// Records a review request a generator raised (`request_id` once filed in the
    /// review store).
    pub fn record_review(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        draft: &ReviewDraft,
        request_id: Option<&str>,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT OR REPLACE INTO review_requests (run_id, stage, branch, variable, proposal, compute, origin, request_id)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            params![
                run.0,
                stage,
                branch,
                draft.variable,
                serde_json::to_string(&draft.proposal).unwrap_or_default(),
                draft.compute,
                draft.origin,
                request_id
            ],
        )
    }

    /// The variables asked for in a run, by stage, branch and name.
    pub fn reviews(&self, run: RunId) -> Result<Vec<ReviewRow>, MemoryError> {
        self.rows(
            "SELECT stage, branch, variable, request_id FROM review_requests WHERE run_id = ?1 ORDER BY stage, branch, variable",
            params![run.0],
            |r| {
                Ok(ReviewRow {
                    stage: r.get(0)?,
                    branch: r.get(1)?,
                    variable: r.get(2)?,
                    request_id: r.get(3)?,
                })
            },
        )
    }
}
