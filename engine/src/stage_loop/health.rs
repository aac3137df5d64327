//! The backend's health over a run: how many agent calls in a row failed with an error
//! that retrying cannot fix (a bad key, an unknown model, a spent quota, no server, a
//! prompt over its budget), and how many of the stage's calls the backend did not
//! answer at all, so the loop can stop instead of training on fallbacks.

use ogr_agents::agents::{AgentError, AgentErrorKind};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// Consecutive unrecoverable failures, the stage's calls and unanswered calls, and
/// the last error of each kind.
#[derive(Debug, Default)]
pub(super) struct Health {
    consecutive: AtomicU32,
    last: Mutex<Option<String>>,
    calls: AtomicU32,
    unanswered: AtomicU32,
    last_unanswered: Mutex<Option<String>>,
}

fn set(slot: &Mutex<Option<String>>, text: String) {
    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(text);
}

fn get(slot: &Mutex<Option<String>>) -> String {
    slot.lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .unwrap_or_default()
}

impl Health {
    /// Counts one agent's outcome: an unrecoverable backend error (or a prompt over its
    /// budget, which every later call repeats) adds one to the failures in a row,
    /// anything that reached the model (an answer, or a reply that did not parse)
    /// resets them; a backend error of any kind counts as an unanswered call of the
    /// stage.
    pub(super) fn observe(&self, error: Option<&AgentError>) {
        self.calls.fetch_add(1, Ordering::SeqCst);
        let (unrecoverable, text) = match error.map(|e| &e.kind) {
            Some(AgentErrorKind::Vlm(v)) => (v.is_unrecoverable(), v.to_string()),
            Some(k @ AgentErrorKind::OverBudget { .. }) => (true, k.to_string()),
            Some(AgentErrorKind::Prompt(_)) => return,
            _ => {
                self.consecutive.store(0, Ordering::SeqCst);
                return;
            }
        };
        self.unanswered.fetch_add(1, Ordering::SeqCst);
        set(&self.last_unanswered, text.clone());
        if unrecoverable {
            self.consecutive.fetch_add(1, Ordering::SeqCst);
            set(&self.last, text);
        }
    }

    /// Starts counting a new stage's calls.
    pub(super) fn begin_stage(&self) {
        self.calls.store(0, Ordering::SeqCst);
        self.unanswered.store(0, Ordering::SeqCst);
    }

    /// The count and the last error, once `limit` (> 0) failures in a row are reached.
    pub(super) fn gone(&self, limit: u32) -> Option<(u32, String)> {
        let n = self.consecutive.load(Ordering::SeqCst);
        (limit > 0 && n >= limit).then(|| (n, get(&self.last)))
    }

    /// (unanswered, calls, last error) when most of the stage's agent calls (more than
    /// half, and at least two) got no answer from the backend: a stage that ran on
    /// fallbacks is no OGR stage.
    pub(super) fn mostly_unanswered(&self) -> Option<(u32, u32, String)> {
        let (n, calls) = (
            self.unanswered.load(Ordering::SeqCst),
            self.calls.load(Ordering::SeqCst),
        );
        (n >= 2 && 2 * n > calls).then(|| (n, calls, get(&self.last_unanswered)))
    }
}
