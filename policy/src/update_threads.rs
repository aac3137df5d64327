//! When the PPO update may take a second core, and how it does.
//!
//! The engine trains the branches of a stage on their own threads, as many as there are
//! branches; while at least as many branches train as there are cores, every core is
//! busy and the update runs on its own thread. When fewer remain (the last branch of a
//! stage), the update runs the actor's and the critic's share of each minibatch on two
//! threads. The two networks share no parameter and each thread does exactly the
//! arithmetic the single thread would, so the result is bit-identical either way.

use std::sync::atomic::{AtomicUsize, Ordering};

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

/// Whether fewer learners train than the machine has cores (a learner updating outside
/// `train`, as the bench does, counts as none).
pub(crate) fn core_to_spare() -> bool {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    TRAINING.load(Ordering::Relaxed) < cores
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
        let rb = hb.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (ra, rb)
    })
}
