//! Executors: who runs a stage's branch jobs. The stage loop writes each branch as a
//! job directory (files in, [`crate::branch::job`]), hands the directories to an
//! executor, and imports what each job wrote back (files out). The [`Local`] executor
//! runs the jobs on this process's threads; the [`Ray`] executor submits each as a Ray
//! job (`ogr branch run DIR`) to a cluster that sees the run directory.

use std::path::{Path, PathBuf};

mod local;
mod ray;

pub use local::Local;
pub use ray::{Ray, RayError, RaySettings};

/// Why a job left no output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFailure {
    /// The executor's name for what happened: `failed` (the job ran and exited with an
    /// error), `lost` (its node went away, also after the retry), `stopped` or
    /// `unreachable` (the cluster could not be asked).
    pub kind: &'static str,
    /// What happened, with the job's log tail where there is one.
    pub message: String,
}

impl std::fmt::Display for JobFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "job {}: {}", self.kind, self.message)
    }
}

/// How to run a job in this process: the stage loop's worker, and how many of them
/// the run allows at once (its `threads`).
pub struct InProcess<'a> {
    /// Worker threads the run asks for.
    pub threads: usize,
    /// Runs the job in a directory on the calling thread.
    pub run: &'a (dyn Fn(&Path) -> Result<(), String> + Sync),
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
