//! Record and replay: [`Record`] wraps any backend and appends every call and reply to
//! a JSON-lines file as it happens; [`Replay`] serves the replies back by (role, stage,
//! branch, attempt) and fails clearly on a miss. Replaying a run's recording through
//! the same parsers gives the same parsed outputs without any network.

use crate::vlm::{CallKey, Role, Vlm, VlmError, VlmRequest, VlmResponse};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// One line of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recorded {
    /// The role asked.
    pub role: Role,
    /// Where the call sat.
    pub key: CallKey,
    /// The sampling seed.
    pub seed: u64,
    /// The backend that answered.
    pub backend: String,
    /// The last user message's text (for a person reading the file).
    pub prompt: String,
    /// The reply, or the error's text.
    pub reply: Result<VlmResponse, String>,
}

/// Wraps a backend and records every call.
pub struct Record<B> {
    inner: B,
    path: PathBuf,
    file: Mutex<File>,
}

impl<B: Vlm> Record<B> {
    /// Records `inner`'s calls to `path` (appending).
    pub fn new(inner: B, path: impl Into<PathBuf>) -> Result<Self, VlmError> {
        let path = path.into();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| VlmError::Recording {
                file: path.display().to_string(),
                message: e.to_string(),
            })?;
        Ok(Self {
            inner,
            path,
            file: Mutex::new(file),
        })
    }

    /// The recording's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl<B: Vlm> Vlm for Record<B> {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        let reply = self.inner.call(req);
        let line = Recorded {
            role: req.role,
            key: req.key,
            seed: req.sampling.seed,
            backend: self.inner.name(),
            prompt: req.last_user_text(),
            reply: reply.clone().map_err(|e| e.to_string()),
        };
        let text = serde_json::to_string(&line).map_err(|e| VlmError::Recording {
            file: self.path.display().to_string(),
            message: e.to_string(),
        })?;
        let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        writeln!(f, "{text}")
            .and_then(|_| f.flush())
            .map_err(|e| VlmError::Recording {
                file: self.path.display().to_string(),
                message: e.to_string(),
            })?;
        reply
    }

    fn name(&self) -> String {
        self.inner.name()
    }
    fn preflight(&self, images: Option<crate::vlm::ImageNeed>) -> Result<Vec<String>, VlmError> {
        self.inner.preflight(images)
    }
    fn take_warnings(&self) -> Vec<String> {
        self.inner.take_warnings()
    }
}

/// Serves a recording back.
#[derive(Debug)]
pub struct Replay {
    file: String,
    replies: HashMap<(Role, CallKey), Result<VlmResponse, String>>,
    backend: String,
}

impl Replay {
    /// Loads a recording. A later line for the same (role, key) replaces an earlier one.
    pub fn open(path: &Path) -> Result<Self, VlmError> {
        let file = path.display().to_string();
        let f = File::open(path).map_err(|e| VlmError::Recording {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let mut replies = HashMap::new();
        let mut backend = String::from("replay");
        for (i, line) in BufReader::new(f).lines().enumerate() {
            let line = line.map_err(|e| VlmError::Recording {
                file: file.clone(),
                message: e.to_string(),
            })?;
            if line.trim().is_empty() {
                continue;
            }
            let r: Recorded = serde_json::from_str(&line).map_err(|e| VlmError::Recording {
                file: file.clone(),
                message: format!("line {}: {e}", i + 1),
            })?;
            backend = format!("replay:{}", r.backend);
            replies.insert((r.role, r.key), r.reply);
        }
        Ok(Self {
            file,
            replies,
            backend,
        })
    }

    /// Number of recorded replies.
    pub fn len(&self) -> usize {
        self.replies.len()
    }

    /// Whether the recording is empty.
    pub fn is_empty(&self) -> bool {
        self.replies.is_empty()
    }
}

impl Vlm for Replay {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        match self.replies.get(&(req.role, req.key)) {
            Some(Ok(r)) => Ok(r.clone()),
            Some(Err(e)) => Err(VlmError::Recording {
                file: self.file.clone(),
                message: format!("the recorded call failed: {e}"),
            }),
            None => Err(VlmError::ReplayMiss {
                file: self.file.clone(),
                role: req.role,
                key: req.key,
            }),
        }
    }

    fn name(&self) -> String {
        self.backend.clone()
    }
}
