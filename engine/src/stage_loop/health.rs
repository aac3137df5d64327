//! The backend's health over a run: how many agent calls in a row failed with an error
//! that retrying cannot fix (a bad key, an unknown model, a spent quota, no server, a
//! prompt over its budget), and how many of the stage's calls the backend did not
//! answer at all, so the loop can stop instead of training on fallbacks.

use ogr_agents::agents::{AgentError, AgentErrorKind};
use ogr_agents::VlmError;
use std::fmt;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// What an agent call that the backend did not answer failed with: the backend's own
/// error, or a prompt over its budget (nothing was sent).
#[derive(Debug, Clone, PartialEq)]
pub enum BackendFault {
    /// The backend gave no reply.
    Vlm(VlmError),
    /// The smallest prompt the role can send is over its budget.
    OverBudget {
        /// Characters of the smallest prompt.
        needed: usize,
        /// The role's budget.
        budget: usize,
    },
}

impl fmt::Display for BackendFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BackendFault::Vlm(e) => e.fmt(f),
            &BackendFault::OverBudget { needed, budget } => {
                AgentErrorKind::OverBudget { needed, budget }.fmt(f)
            }
        }
    }
}

impl std::error::Error for BackendFault {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BackendFault::Vlm(e) => Some(e),
            BackendFault::OverBudget { .. } => None,
        }
    }
}

/// Consecutive unrecoverable failures, the stage's calls and unanswered calls, and
/// the last error of each kind.
#[derive(Debug, Default)]
pub(super) struct Health {
    consecutive: AtomicU32,
    last: Mutex<Option<BackendFault>>,
    calls: AtomicU32,
    unanswered: AtomicU32,
    last_unanswered: Mutex<Option<BackendFault>>,
}

fn set(slot: &Mutex<Option<BackendFault>>, fault: BackendFault) {
    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(fault);
}

fn get(slot: &Mutex<Option<BackendFault>>) -> Option<BackendFault> {
    slot.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

impl Health {
    /// Counts one agent's outcome: an unrecoverable backend error (or a prompt over its
    /// budget, which every later call repeats) adds one to the failures in a row,
    /// anything that reached the model (an answer, or a reply that did not parse)
    /// resets them; a backend error of any kind counts as an unanswered call of the
    /// stage.
    pub(super) fn observe(&self, error: Option<&AgentError>) {
        self.calls.fetch_add(1, Ordering::SeqCst);
        let (unrecoverable, fault) = match error.map(|e| &e.kind) {
            Some(AgentErrorKind::Vlm(v)) => (v.is_unrecoverable(), BackendFault::Vlm(v.clone())),
            Some(&AgentErrorKind::OverBudget { needed, budget }) => {
                (true, BackendFault::OverBudget { needed, budget })
            }
            Some(AgentErrorKind::Prompt(_)) => return,
            _ => {
                self.consecutive.store(0, Ordering::SeqCst);
                return;
            }
        };
        self.unanswered.fetch_add(1, Ordering::SeqCst);
        set(&self.last_unanswered, fault.clone());
        if unrecoverable {
            self.consecutive.fetch_add(1, Ordering::SeqCst);
            set(&self.last, fault);
        }
    }

    /// Starts counting a new stage's calls.
    pub(super) fn begin_stage(&self) {
        self.calls.store(0, Ordering::SeqCst);
        self.unanswered.store(0, Ordering::SeqCst);
    }

    /// The count and the last error, once `limit` (> 0) failures in a row are reached.
    pub(super) fn gone(&self, limit: u32) -> Option<(u32, BackendFault)> {
        let n = self.consecutive.load(Ordering::SeqCst);
        if limit == 0 || n < limit {
            return None;
        }
        get(&self.last).map(|last| (n, last))
    }

    /// (unanswered, calls, last error) when most of the stage's agent calls (more than
    /// half, and at least two) got no answer from the backend: a stage that ran on
    /// fallbacks is no OGR stage.
    pub(super) fn mostly_unanswered(&self) -> Option<(u32, u32, BackendFault)> {
        let (n, calls) = (
            self.unanswered.load(Ordering::SeqCst),
            self.calls.load(Ordering::SeqCst),
        );
        if n < 2 || 2 * n <= calls {
            return None;
        }
        get(&self.last_unanswered).map(|last| (n, calls, last))
    }
}
