//! The backend's health over a run: how many agent calls in a row failed with an error
//! that retrying cannot fix (a bad key, an unknown model, no server), so the loop can
//! stop instead of training on fallbacks.

use ogr_agents::agents::{AgentError, AgentErrorKind};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// Consecutive unrecoverable failures and the last one's text.
#[derive(Debug, Default)]
pub(super) struct Health {
    consecutive: AtomicU32,
    last: Mutex<Option<String>>,
}

impl Health {
    /// Counts one agent's outcome: an unrecoverable backend error adds one, anything
    /// that reached the model (an answer, or a reply that did not parse) resets.
    pub(super) fn observe(&self, error: Option<&AgentError>) {
        match error.map(|e| &e.kind) {
            Some(AgentErrorKind::Vlm(v)) if v.is_unrecoverable() => {
                self.consecutive.fetch_add(1, Ordering::SeqCst);
                *self.last.lock().unwrap_or_else(|e| e.into_inner()) = Some(v.to_string());
            }
            Some(AgentErrorKind::Vlm(_)) | Some(AgentErrorKind::Prompt(_)) => {}
            _ => self.consecutive.store(0, Ordering::SeqCst),
        }
    }

    /// The count and the last error, once `limit` (> 0) failures in a row are reached.
    pub(super) fn gone(&self, limit: u32) -> Option<(u32, String)> {
        let n = self.consecutive.load(Ordering::SeqCst);
        (limit > 0 && n >= limit).then(|| {
            let last = self.last.lock().unwrap_or_else(|e| e.into_inner());
            (n, last.clone().unwrap_or_default())
        })
    }
}
