//! When the PPO update may take a second core, and how it does.
//!
//! The engine trains the branches of a stage on their own threads, as many as there are
//! branches; while at least as many branches train as there are cores, every core is
//! busy and the update runs on its own thread. When fewer remain (the last branch of a
//! stage) and the machine has a core free, the update runs the actor's and the critic's
//! epochs on two threads. The two networks share no parameter and each thread does exactly the
//! arithmetic the single thread would, so the result is bit-identical either way.

use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

/// Threads of the PPO update ([`crate::PpoConfig::update_threads`]). The result is the
/// same whichever is chosen; only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpdateThreads {
    /// Two when a core is spare (see the module's documentation), else one.
    #[default]
    Auto,
    /// Always one.
    One,
    /// Always two: the actor's and the critic's epochs side by side.
    Two,
}

impl UpdateThreads {
    /// Whether the update runs on two threads now.
    pub(crate) fn parallel(self) -> bool {
        match self {
            UpdateThreads::Auto => core_to_spare(),
            UpdateThreads::One => false,
            UpdateThreads::Two => true,
        }
    }
}

/// Learners inside [`crate::Ppo::train`] in this process.
static TRAINING: AtomicUsize = AtomicUsize::new(0);

/// Counts one learner as training while it lives.
#[derive(Debug)]
pub(crate) struct Training(());

impl Training {
    /// Starts counting the caller.
    pub fn start() -> Training {
        TRAINING.fetch_add(1, Ordering::Relaxed);
        Training(())
    }
}

impl Drop for Training {
    fn drop(&mut self) {
        TRAINING.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Whether a core is spare: fewer learners train than the machine has cores (a learner
/// updating outside `train`, as the bench does, counts as none), and, on Linux, fewer
/// threads are runnable right now than there are cores (on a machine shared with other
/// work a second thread would wait for a core, and the update with it; measured 20 %
/// slower than one thread at a load of 5 on 2 cores).
pub(crate) fn core_to_spare() -> bool {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    TRAINING.load(Ordering::Relaxed) < cores && runnable().is_none_or(|r| r < cores)
}

/// Threads runnable now, this one included (`/proc/loadavg`'s fourth field), where the
/// system tells.
fn runnable() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let field = text.split_whitespace().nth(3)?;
    field.split('/').next()?.parse().ok()
}

/// Runs `a` on this thread and `b` on a second one when `parallel`, else `a` then `b`.
pub(crate) fn both<A: Send, B: Send>(
    parallel: bool,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if !parallel {
        let ra = a();
        return (ra, b());
    }
    std::thread::scope(|s| {
        let hb = s.spawn(b);
        let ra = a();
        let rb = hb
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (ra, rb)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_runs_both_closures_either_way_and_counts_learners() {
        for parallel in [false, true] {
            let (a, b) = both(parallel, || 2 + 2, || "b");
            assert_eq!((a, b), (4, "b"));
        }
        let guard = Training::start();
        assert!(TRAINING.load(Ordering::Relaxed) >= 1);
        drop(guard);
        #[cfg(target_os = "linux")]
        assert!(runnable().is_some_and(|r| r >= 1));
    }
}
