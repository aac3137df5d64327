//! A branch of a stage as a unit of work, with no stage loop in it: [`job`] is the
//! boundary — a job directory of files in (`BranchJob`, the run's configuration, the
//! registry, the parent checkpoint) and files out (`BranchOutput`, the one serialisable
//! record, beside the job's memory and checkpoint) — and [`BranchWorker`] is what a
//! job runs: train, regenerate the curriculum, test, record clips. The stage loop
//! writes jobs and imports their outputs (`stage_loop::dispatch`); an executor runs
//! them (`crate::executor`): this process's threads, or `ogr branch run DIR` on a Ray
//! node.

mod failure;
mod inputs;
pub mod job;
mod worker;

pub use failure::{BranchFailure, FailureKind};
pub use job::{run_job, BranchJob, BranchOutput, JobError};
pub use worker::{restrict, target_test, BranchError, BranchRun, BranchWorker};
