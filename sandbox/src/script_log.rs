//! A bounded log for what untrusted code prints.
//!
//! `print` and `debug` in a reward script (and nothing else) write here. The log
//! keeps the first lines, truncated, and counts the rest, so a script that prints
//! in a loop cannot exhaust memory.

use std::sync::{Arc, Mutex};

/// Lines a script printed, bounded in count and length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScriptLog {
    lines: Vec<String>,
    dropped: u64,
    max_lines: usize,
    max_line_len: usize,
}

impl ScriptLog {
    /// An empty log keeping at most `max_lines` lines of at most `max_line_len` characters.
    pub fn new(max_lines: usize, max_line_len: usize) -> Self {
        Self {
            lines: Vec::new(),
            dropped: 0,
            max_lines,
            max_line_len,
        }
    }

    /// Appends a line (truncated), or counts it as dropped when the log is full.
    pub fn push(&mut self, line: &str) {
        if self.lines.len() >= self.max_lines {
            self.dropped += 1;
            return;
        }
        let mut kept: String = line.chars().take(self.max_line_len).collect();
        if kept.len() < line.len() {
            kept.push('…');
        }
        self.lines.push(kept);
    }

    /// The lines kept so far.
    pub fn lines(&self) -> &[String] {
        &self.lines
    }

    /// How many lines were not kept because the log was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Empties the log.
    pub fn clear(&mut self) {
        self.lines.clear();
        self.dropped = 0;
    }
}

/// A log shared between a runtime's callbacks and its owner.
pub(crate) type SharedLog = Arc<Mutex<ScriptLog>>;

/// Appends to a shared log; a poisoned lock (a panic elsewhere) loses the line, not the host.
pub(crate) fn log_line(log: &SharedLog, line: &str) {
    if let Ok(mut log) = log.lock() {
        log.push(line);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_first_lines_and_counts_the_rest() {
        let mut log = ScriptLog::new(2, 3);
        for line in ["a", "bcdef", "x", "y"] {
            log.push(line);
        }
        assert_eq!(log.lines(), ["a", "bcd…"]);
        assert_eq!(log.dropped(), 2);
    }
}
