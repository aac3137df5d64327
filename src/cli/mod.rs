//! The subcommands. Each module parses its own arguments and prints its own report;
//! the work itself lives in the library crates.

pub mod agents;
pub mod audit;
pub mod bench_train;
pub mod branch;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod interrupt;
pub mod progress;
pub mod registry;
pub mod review;
pub mod reward;
pub mod ros;
pub mod scenario;
pub mod script;
pub mod sim;
pub mod train;
pub mod vlm;

use ogr_engine::glue::RegistrySource;
use ogr_sandbox::Registry;
use std::path::{Path, PathBuf};

/// Options shared by every subcommand.
pub struct Context {
    /// The observation registry file named with `--registry`, if any.
    pub registry: Option<PathBuf>,
    /// The review-request directory.
    pub reviews: PathBuf,
}

impl Context {
    /// Where the registry comes from: `--registry FILE`, else
    /// `./observation_registry.toml`, else the one compiled into `ogr`.
    pub fn registry_source(&self) -> anyhow::Result<RegistrySource> {
        Ok(RegistrySource::resolve(
            self.registry.as_deref(),
            Path::new("."),
        )?)
    }

    /// Loads and validates the registry against the simulator's signals.
    pub fn load_registry(&self) -> anyhow::Result<Registry> {
        Ok(self.registry_source()?.load()?)
    }
}

/// An error and its causes as one line, each said once: a cause whose text the line
/// already holds (`… (os error 30): … (os error 30)`, a message that quotes its source)
/// is left out.
pub fn said_once(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        let text = text.trim();
        if text.is_empty() || line.contains(text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(text);
    }
    line
}

/// A count that must be at least 1 (`--episodes`): a clear message for 0, a negative
/// number or a word, instead of clap's.
pub fn at_least_one(s: &str) -> Result<u32, String> {
    match s.trim().parse::<i64>() {
        Ok(n) if n >= 1 => u32::try_from(n).map_err(|_| format!("{n} is more than {}", u32::MAX)),
        Ok(n) => Err(format!("{n} is not allowed: it must be at least 1")),
        Err(_) => Err(format!("`{s}` is not a whole number (at least 1)")),
    }
}

/// A seed (`--seed`): a whole number from 0 to 2^64 − 1, with a clear message for a
/// negative number or a word instead of clap's "unexpected argument".
pub fn seed(s: &str) -> Result<u64, String> {
    match s.trim().parse::<i128>() {
        Ok(n) if n < 0 => Err(format!(
            "{n} is not allowed: a seed is a whole number from 0"
        )),
        Ok(n) => u64::try_from(n).map_err(|_| format!("{n} is more than {}", u64::MAX)),
        Err(_) => Err(format!(
            "`{s}` is not a whole number (a seed is one from 0)"
        )),
    }
}

/// Simulation steps a decision is held for (`--decision-interval`): 1 to
/// [`MAX_DECISION_INTERVAL`](ogr_engine::train_config::MAX_DECISION_INTERVAL), as a
/// run's configuration allows.
pub fn decision_interval(s: &str) -> Result<usize, String> {
    let max = ogr_engine::train_config::MAX_DECISION_INTERVAL;
    match s.trim().parse::<i64>() {
        Ok(n) if (1..=max as i64).contains(&n) => Ok(n as usize),
        Ok(n) => Err(format!(
            "{n} is not allowed: it must be from 1 to {max} (5 s at 0.1 s per step)"
        )),
        Err(_) => Err(format!("`{s}` is not a whole number (from 1 to {max})")),
    }
}

/// Rows as text columns, each as wide as its widest cell (the last one unpadded), so
/// no long value pushes the rest of its row out of line.
pub fn columns(rows: &[Vec<String>]) -> String {
    let n = rows.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..n)
        .map(|c| {
            rows.iter()
                .filter_map(|r| r.get(c))
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for row in rows {
        let mut line = String::new();
        for (c, cell) in row.iter().enumerate() {
            if c + 1 == row.len() {
                line.push_str(cell);
            } else {
                line.push_str(cell);
                line.push_str(&" ".repeat(widths[c] - cell.chars().count() + 1));
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_starts_at_the_same_place_however_long_a_cell() {
        let rows = vec![
            vec!["id".to_string(), "status".into(), "by".into()],
            vec![
                "a-very-long-identifier".to_string(),
                "pending".into(),
                "x".into(),
            ],
        ];
        let text = columns(&rows);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0].find("status"), lines[1].find("pending"), "{text}");
        assert_eq!(
            lines[0].find("by"),
            lines[1].find(" x").map(|i| i + 1),
            "{text}"
        );
    }

    #[test]
    fn a_cause_the_message_already_says_is_left_out() {
        let os = std::io::Error::from_raw_os_error(30);
        let e = anyhow::Error::new(os).context(format!(
            "writing runs/x: {}",
            std::io::Error::from_raw_os_error(30)
        ));
        let line = said_once(&e);
        assert_eq!(line.matches("os error 30").count(), 1, "{line}");
        let e = anyhow::anyhow!("inner cause").context("reading a.toml");
        assert_eq!(said_once(&e), "reading a.toml: inner cause");
    }

    #[test]
    fn counts_below_one_are_refused_with_a_clear_message() {
        assert_eq!(at_least_one("5"), Ok(5));
        assert!(at_least_one("0").unwrap_err().contains("at least 1"));
        assert!(at_least_one("-5")
            .unwrap_err()
            .contains("-5 is not allowed"));
        assert!(at_least_one("many")
            .unwrap_err()
            .contains("not a whole number"));
    }
}
