//! A backend that answers with fixed replies in order and keeps the requests it saw: a
//! test double for the parse-and-repair loop, for this crate's tests and other crates'
//! (feature `loopback`). It is not a model and says so in its name.

use crate::vlm::{Vlm, VlmError, VlmRequest, VlmResponse};
use std::sync::Mutex;

/// A backend that serves a fixed list of replies in order and keeps the requests it
/// saw: a test double for the repair loop (it is not a model and says so in its name).
pub struct Scripted {
    /// The replies still to give, last first.
    pub replies: Mutex<Vec<String>>,
    /// Every request received, in order.
    pub seen: Mutex<Vec<VlmRequest>>,
}

impl Scripted {
    /// A backend that gives `replies` in order, then an error.
    pub fn new(replies: &[&str]) -> Self {
        Self {
            replies: Mutex::new(replies.iter().rev().map(|s| s.to_string()).collect()),
            seen: Mutex::new(Vec::new()),
        }
    }
}

impl Vlm for Scripted {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        self.seen.lock().unwrap().push(req.clone());
        let text = self
            .replies
            .lock()
            .unwrap()
            .pop()
            .ok_or(VlmError::Config("scripted replies ran out".into()))?;
        Ok(VlmResponse {
            text,
            usage: Default::default(),
            latency: Default::default(),
            truncated: false,
        })
    }
    fn name(&self) -> String {
        "scripted-test-double".into()
    }
}
