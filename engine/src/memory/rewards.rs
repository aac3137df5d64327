//! The `reward_scripts` table: each branch's reward, its hash and its components.

use super::{BranchId, Memory, MemoryError, RunId};
use ogr_agents::agents::GeneratedReward;
use rusqlite::params;

impl Memory {
    /// Records a branch's reward script.
    pub fn record_reward(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        reward: &GeneratedReward,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT OR REPLACE INTO reward_scripts (run_id, stage, branch, origin, hash, script, components) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![run.0, stage, branch, reward.origin, reward.hash, reward.script, serde_json::to_string(&reward.components).unwrap_or_default()],
        )
    }

    /// The reward script of a branch.
    pub fn reward_script(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Option<String>, MemoryError> {
        self.branch_value(
            run,
            BranchId { stage, branch },
            "SELECT script FROM reward_scripts WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
        )
    }

    /// The reward components of a branch's script.
    pub fn reward_components(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<String>, MemoryError> {
        self.branch_json(
            run,
            BranchId { stage, branch },
            "SELECT components FROM reward_scripts WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
            "reward components",
        )
    }
}
