//! What a branch is given besides its files ([`BranchJob`], the job's `job.json`): read
//! by the worker, written by the stage loop.

use super::failure::BranchFailure;
use crate::reward_file::RewardLanguage;
use ogr_agents::context::Plan;
use ogr_agents::tasks::{Curriculum, TaskMetrics};
use serde::{Deserialize, Serialize};

/// A branch's inputs besides the files: everything it reads of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchJob {
    /// The stage.
    pub stage: u32,
    /// The branch.
    pub branch: u32,
    /// The branch's seed (its policy's and environments').
    pub seed: u64,
    /// The reward script, in `reward_language`.
    pub reward: String,
    /// The reward's language (Rhai unless the run trains on a WebAssembly reward file).
    #[serde(default, skip_serializing_if = "RewardLanguage::is_rhai")]
    pub reward_language: RewardLanguage,
    /// The curriculum it starts on.
    pub curriculum: Curriculum,
    /// A failure already known when the pair was made (kept with the branch).
    pub failure: Option<BranchFailure>,
    /// The parent's target test (what a regeneration's generator is given).
    pub parent_target: Vec<TaskMetrics>,
    /// The stage's plan (the curricula regenerated within the stage follow it too).
    pub stage_plan: Plan,
}
