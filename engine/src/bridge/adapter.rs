//! The adapter process: a child spoken to in JSON lines over its stdin and stdout. A
//! reader thread hands each stdout line over (so a silent adapter is a timeout, not a
//! hang); another keeps the last lines of its stderr for the error that names it. Every
//! failure — it cannot start, it died, it answered garbage, it answered `ok: false` —
//! is a [`SimError::External`] naming the simulator and the message.

use ogr_sim::SimError;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::VecDeque;
use std::ffi::OsString;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Stderr lines kept for an error message.
const STDERR_TAIL: usize = 8;
/// Characters of a garbled reply quoted in its error.
const QUOTE: usize = 200;

/// A running adapter.
pub struct Adapter {
    simulator: String,
    child: Child,
    stdin: Option<ChildStdin>,
    replies: Receiver<String>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    timeout: Duration,
    out: Vec<u8>,
}

impl std::fmt::Debug for Adapter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adapter")
            .field("simulator", &self.simulator)
            .field("pid", &self.child.id())
            .finish_non_exhaustive()
    }
}

/// The error of `simulator` saying `message`.
pub fn error(simulator: &str, message: impl Into<String>) -> SimError {
    SimError::External {
        simulator: simulator.to_string(),
        message: message.into(),
    }
}

impl Adapter {
    /// Starts `program args…` as `simulator`'s adapter; each reply must come within
    /// `timeout`.
    pub fn spawn(
        simulator: &str,
        program: &Path,
        args: &[OsString],
        timeout: Duration,
    ) -> Result<Adapter, SimError> {
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                error(
                    simulator,
                    format!("cannot start its adapter `{}`: {e}", program.display()),
                )
            })?;
        let (stdin, stdout, stderr) =
            match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
                (Some(i), Some(o), Some(e)) => (i, o, e),
                _ => return Err(error(simulator, "its adapter's pipes could not be opened")),
            };
        let (tx, replies) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let keep = tail.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if let Ok(mut t) = keep.lock() {
                    if t.len() == STDERR_TAIL {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        });
        Ok(Adapter {
            simulator: simulator.to_string(),
            child,
            stdin: Some(stdin),
            replies,
            stderr: tail,
            timeout,
            out: Vec::with_capacity(256),
        })
    }

    /// The simulator's name.
    pub fn simulator(&self) -> &str {
        &self.simulator
    }

    fn fail(&self, message: impl Into<String>) -> SimError {
        error(&self.simulator, message)
    }

    /// What the adapter last wrote to stderr, for an error message.
    fn stderr_tail(&self) -> String {
        // Give the stderr thread a moment to read what a dying adapter wrote.
        std::thread::sleep(Duration::from_millis(50));
        let lines: Vec<String> = self
            .stderr
            .lock()
            .map(|t| t.iter().cloned().collect())
            .unwrap_or_default();
        if lines.is_empty() {
            String::new()
        } else {
            format!("; its stderr ends: {}", lines.join(" | "))
        }
    }

    /// Sends `request` and reads its reply as a `T` (after checking `ok`).
    pub fn request<T: DeserializeOwned>(
        &mut self,
        request: &impl Serialize,
    ) -> Result<T, SimError> {
        self.out.clear();
        serde_json::to_writer(&mut self.out, request)
            .map_err(|e| self.fail(format!("cannot encode a request: {e}")))?;
        self.out.push(b'\n');
        let sent = match self.stdin.as_mut() {
            Some(w) => w.write_all(&self.out).and_then(|()| w.flush()),
            None => Err(std::io::Error::other("closed")),
        };
        if let Err(e) = sent {
            return Err(self.died(&format!("cannot write to its adapter ({e})")));
        }
        let line = match self.replies.recv_timeout(self.timeout) {
            Ok(line) => line,
            Err(RecvTimeoutError::Timeout) => {
                return Err(self.fail(format!(
                    "its adapter gave no reply within {} s{}",
                    self.timeout.as_secs_f64(),
                    self.stderr_tail()
                )))
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(self.died("its adapter closed its output"))
            }
        };
        parse_reply(&line).map_err(|m| self.fail(m))
    }

    fn died(&mut self, what: &str) -> SimError {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => format!(" ({s})"),
            _ => String::new(),
        };
        let tail = self.stderr_tail();
        self.fail(format!("{what}{status}{tail}"))
    }

    /// Sends `close` and waits briefly for the adapter to exit (it is killed if not).
    pub fn close(&mut self) {
        if self.stdin.is_some() {
            let _ = self.request::<serde_json::Value>(&serde_json::json!({"op": "close"}));
        }
        self.stdin = None;
        for _ in 0..20 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Adapter {
    fn drop(&mut self) {
        self.close();
    }
}

/// A reply line as a `T`: it must be a JSON object with `"ok": true` (with `false`,
/// its `error` is the message).
pub fn parse_reply<T: DeserializeOwned>(line: &str) -> Result<T, String> {
    let quote = || {
        let q: String = line.chars().take(QUOTE).collect();
        if q.len() < line.len() {
            format!("`{q}…`")
        } else {
            format!("`{q}`")
        }
    };
    let value: serde_json::Value = serde_json::from_str(line).map_err(|e| {
        format!(
            "its adapter sent a line that is not JSON ({e}): {}",
            quote()
        )
    })?;
    match value.get("ok") {
        Some(serde_json::Value::Bool(true)) => {}
        Some(serde_json::Value::Bool(false)) => {
            let why = value
                .get("error")
                .and_then(|e| e.as_str())
                .unwrap_or("(no error message)");
            return Err(format!("its adapter refused: {why}"));
        }
        _ => return Err(format!("its adapter's reply has no `ok`: {}", quote())),
    }
    serde_json::from_value(value)
        .map_err(|e| format!("its adapter's reply does not fit ({e}): {}", quote()))
}
