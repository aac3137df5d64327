//! A stage's branches, dispatched: each branch with a reward is written as a job
//! directory ([`crate::branch::job`]), the run's executor runs the jobs (worker threads
//! of this process, or Ray jobs), and what each wrote — its memory rows, its files, its
//! trained checkpoint — is imported into the run in branch order.

use super::{io, Loop, TrainError};
use crate::branch::job::{
    self, BranchJob, BranchOutput, MEMORY_FILE, OUTPUT_FILE, OUT_DIR, POLICY_DIR,
};
use crate::branch::{BranchFailure, BranchRun, FailureKind};
use crate::executor::{InProcess, JobFailure, JobFailureKind};
use crate::files::read_json;
use ogr_agents::context::Plan;
use ogr_agents::tasks::Curriculum;
use ogr_policy::Learner;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One branch's pair, ready to train.
pub(super) struct BranchPlan {
    pub(super) branch: u32,
    pub(super) seed: u64,
    pub(super) reward: Option<String>,
    pub(super) curriculum: Curriculum,
    pub(super) failure: Option<BranchFailure>,
    /// The stage's plan (the curricula regenerated within the stage follow it too).
    pub(super) stage_plan: Plan,
}

impl Loop<'_> {
    /// Trains and tests every branch of `plans` from `start`: each with a reward is
    /// written as a job ([`super::job`]), the run's executor runs the jobs, and what
    /// they wrote is imported in branch order. The results in branch order.
    pub(super) fn train(
        &self,
        s: u32,
        plans: &[BranchPlan],
        start: &Learner,
    ) -> Result<Vec<BranchRun>, TrainError> {
        // What a curriculum regeneration reads of the run, the same for every branch.
        let parent_target = match self.memory.parent_of(self.run, s)? {
            Some(p) => self.memory.target_test(self.run, p.stage, Some(p.branch))?,
            None => Vec::new(),
        };
        let t = Instant::now();
        let mut dirs = Vec::new();
        for p in plans {
            let Some(reward) = &p.reward else { continue };
            let job = BranchJob {
                stage: s,
                branch: p.branch,
                seed: p.seed,
                reward: reward.clone(),
                reward_language: self.reward_language(),
                curriculum: p.curriculum.clone(),
                failure: p.failure.clone(),
                parent_target: parent_target.clone(),
                stage_plan: p.stage_plan.clone(),
            };
            let dir = self.rd.job(s, p.branch);
            job::prepare(&dir, &job, &self.cfg, &self.opts.registry, start)?;
            dirs.push((p.branch, dir));
        }
        let paths: Vec<PathBuf> = dirs.iter().map(|(_, d)| d.clone()).collect();
        let opts = self.opts;
        let jobs = job::InProcessJobs {
            vlm: opts.vlm,
            prompts: opts.prompts,
            observer: opts.observer,
        };
        let in_process = InProcess {
            threads: self.cfg.worker_threads(),
            run: &jobs,
        };
        let mut files = t.elapsed();
        let t = Instant::now();
        let results = opts.executor.execute(&paths, &in_process);
        let executor_wall = t.elapsed();
        let t = Instant::now();
        let mut longest = Duration::ZERO;
        let mut results = dirs.into_iter().zip(results);
        let mut runs = Vec::new();
        for p in plans {
            if p.reward.is_none() {
                self.opts.observer.branch_finished(s, p.branch, "no reward");
                runs.push(BranchRun::untrained(p.branch, p.failure.clone()));
                continue;
            }
            let Some(((b, dir), result)) = results.next() else {
                break;
            };
            let (run, wall) = self.import(b, &dir, result)?;
            longest = longest.max(wall);
            runs.push(run);
        }
        files += t.elapsed();
        let mut ph = self.phases();
        ph.job_files += files;
        ph.executor_wall += executor_wall;
        ph.longest_branch += longest;
        Ok(runs)
    }

    /// Imports what the job in `dir` wrote (`result`: what its executor said): its
    /// memory rows into the run's memory and its files into the run directory. A job
    /// that left no usable output is a failed branch. With the run, the job's own wall
    /// time (zero without an output).
    pub(super) fn import(
        &self,
        branch: u32,
        dir: &Path,
        result: Result<(), JobFailure>,
    ) -> Result<(BranchRun, Duration), TrainError> {
        let out = dir.join(OUT_DIR);
        let output = result.and_then(|()| {
            read_json::<BranchOutput>(&out.join(OUTPUT_FILE)).map_err(|e| JobFailure {
                kind: JobFailureKind::NoOutput,
                message: e.to_string(),
            })
        });
        let output = match output {
            Ok(o) if o.branch == branch => o,
            Ok(o) => {
                let why = BranchFailure::new(
                    FailureKind::Job(JobFailureKind::NoOutput),
                    format!(
                        "{}: the job wrote branch {}'s output",
                        dir.display(),
                        o.branch
                    ),
                );
                return Ok((BranchRun::untrained(branch, Some(why)), Duration::ZERO));
            }
            Err(f) => {
                return Ok((
                    BranchRun::untrained(
                        branch,
                        Some(BranchFailure::new(FailureKind::Job(f.kind), f.to_string())),
                    ),
                    Duration::ZERO,
                ))
            }
        };
        let wall = output.wall;
        self.memory
            .import_branch(self.run, &out.join(MEMORY_FILE))?;
        job::move_files(&out, self.rd.root(), true)?;
        // The trained checkpoint is loaded and removed: the stage records the live
        // branches' checkpoints in the run directory (`checkpoints/`).
        let policy = if output.trained {
            let dir = out.join(POLICY_DIR);
            let policy = Learner::load(&dir)?;
            std::fs::remove_dir_all(&dir).map_err(|e| io(&dir, e))?;
            Some(policy)
        } else {
            None
        };
        let run = output
            .into_run(policy, self.rd.root())
            .unwrap_or_else(|why| {
                let why = format!("{}: {why}", dir.display());
                let kind = FailureKind::Job(JobFailureKind::NoOutput);
                BranchRun::untrained(branch, Some(BranchFailure::new(kind, why)))
            });
        Ok((run, wall))
    }
}
