//! Executors: who runs a stage's branch jobs. The stage loop writes each branch as a
//! job directory (files in, [`crate::branch::job`]), hands the directories to an
//! executor, and imports what each job wrote back (files out). The [`Local`] executor
//! runs the jobs on this process's threads; the [`Ray`] executor submits each as a Ray
//! job (`ogr branch run DIR`) to a cluster that sees the run directory.

use std::path::{Path, PathBuf};

mod choice;
mod local;
mod ray;

pub use choice::{choose, for_config, Chosen, ExecutorSetupError, JobBackend};
pub use local::Local;
pub use ray::{Ray, RayError, RaySettings};

/// What happened to a job that left no output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JobFailureKind {
    /// The job ran and ended with an error.
    Failed,
    /// Its node went away (also after the one retry).
    Lost,
    /// The cluster stopped it.
    Stopped,
    /// The cluster could not be asked.
    Unreachable,
    /// It ended well but its output file is missing or unreadable.
    NoOutput,
}

impl JobFailureKind {
    /// The name in messages and faults: `failed`, `lost`, `stopped`, `unreachable`,
    /// `no-output`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Failed => "failed",
            Self::Lost => "lost",
            Self::Stopped => "stopped",
            Self::Unreachable => "unreachable",
            Self::NoOutput => "no-output",
        }
    }
}

impl std::fmt::Display for JobFailureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a job left no output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFailure {
    /// What happened.
    pub kind: JobFailureKind,
    /// What happened, with the job's log tail where there is one.
    pub message: String,
}

impl std::fmt::Display for JobFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "job {}: {}", self.kind, self.message)
    }
}

/// Why a job run in this process ended with an error (the job's own error type; the
/// executor only reports it).
pub type JobRunError = Box<dyn std::error::Error + Send + Sync>;

/// Runs one job directory on the calling thread (what `crate::branch::job` provides;
/// any `Fn(&Path)` does, for tests).
pub trait JobRunner: Sync {
    /// Runs the job in `dir` to completion.
    fn run_job(&self, dir: &Path) -> Result<(), JobRunError>;
}

impl<F: Fn(&Path) -> Result<(), JobRunError> + Sync> JobRunner for F {
    fn run_job(&self, dir: &Path) -> Result<(), JobRunError> {
        self(dir)
    }
}

/// How to run a job in this process: the branch job's runner, and how many of them the
/// run allows at once (its `threads`).
pub struct InProcess<'a> {
    /// Worker threads the run asks for.
    pub threads: usize,
    /// Runs the job in a directory on the calling thread.
    pub run: &'a dyn JobRunner,
}

/// Runs a stage's branch jobs.
pub trait Executor: Sync {
    /// `local` or `ray`.
    fn name(&self) -> &'static str;

    /// Runs every job of `jobs` (directories prepared by the stage loop) to completion;
    /// one result per job, in order. `in_process` runs a job on the calling thread
    /// (the local executor's way; a remote executor ignores it).
    fn execute(&self, jobs: &[PathBuf], in_process: &InProcess<'_>) -> Vec<Result<(), JobFailure>>;
}
