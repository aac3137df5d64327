//! Why a branch trained no policy: a kind a program can match on, and the text that
//! is recorded (memory's `branches.failure`, the `branch-failed` fault, report.md).

use crate::executor::JobFailureKind;
use serde::{Deserialize, Serialize};
use std::fmt;

/// What kind of thing stopped a branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// No reward to train on: the generator's answers failed their checks or the
    /// audit, and no earlier reward could stand in. Nothing was trained.
    NoReward,
    /// The reward program does not compile, or failed during training (an evaluation
    /// error, a limit).
    Reward,
    /// Training or testing failed for another reason: the simulator, the policy, a
    /// file, the memory.
    Training,
    /// The job that ran the branch left no usable output.
    Job(JobFailureKind),
}

/// Why a branch failed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BranchFailure {
    /// What kind of thing stopped it.
    pub kind: FailureKind,
    /// What happened, as recorded.
    pub message: String,
}

impl BranchFailure {
    /// A failure of `kind` that says `message`.
    pub fn new(kind: FailureKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            message: message.into(),
        }
    }
}

impl fmt::Display for BranchFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}
