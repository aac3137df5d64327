//! The local executor: the jobs on worker threads of this process, as many at once as
//! the run's `threads` asks (`TrainConfig::worker_threads`).

use super::{Executor, InProcess, JobFailure, JobFailureKind};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Runs jobs on worker threads of this process.
#[derive(Debug, Clone, Copy, Default)]
pub struct Local;

impl Executor for Local {
    fn name(&self) -> &'static str {
        "local"
    }

    fn execute(&self, jobs: &[PathBuf], in_process: &InProcess<'_>) -> Vec<Result<(), JobFailure>> {
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<(usize, Result<(), JobFailure>)>> = Mutex::new(Vec::new());
        let threads = in_process.threads.min(jobs.len()).max(1);
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(dir) = jobs.get(i) else { break };
                    let r = in_process.run.run_job(dir).map_err(|e| JobFailure {
                        kind: JobFailureKind::Failed,
                        message: e.to_string(),
                    });
                    results
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((i, r));
                });
            }
        });
        let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
        results.sort_by_key(|(i, _)| *i);
        results.into_iter().map(|(_, r)| r).collect()
    }
}
