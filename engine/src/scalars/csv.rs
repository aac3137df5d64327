//! `metrics.csv`: one row per learner update, one column per scalar, in
//! Stable-Baselines3's `progress.csv` convention (a header of `group/name` keys, an
//! empty cell for a scalar a row has no value of; a key first seen late widens the
//! header and the file is rewritten, as SB3's CSV writer does).

use std::io::Write;
use std::path::{Path, PathBuf};

/// Appends rows of named scalars to a CSV file.
#[derive(Debug)]
pub struct MetricsCsv {
    path: PathBuf,
    header: Vec<String>,
    rows: Vec<Vec<(String, Option<f64>)>>,
    file: std::io::BufWriter<std::fs::File>,
}

impl MetricsCsv {
    /// Creates (or truncates) the file at `path`.
    pub fn create(path: &Path) -> std::io::Result<MetricsCsv> {
        Ok(MetricsCsv {
            path: path.to_path_buf(),
            header: Vec::new(),
            rows: Vec::new(),
            file: std::io::BufWriter::new(std::fs::File::create(path)?),
        })
    }

    /// Writes one row (`None`: an empty cell) and flushes it.
    pub fn row(&mut self, row: &[(String, Option<f64>)]) -> std::io::Result<()> {
        let widened = row.iter().any(|(k, _)| !self.header.contains(k));
        self.rows.push(row.to_vec());
        if widened {
            for (k, _) in row {
                if !self.header.contains(k) {
                    self.header.push(k.clone());
                }
            }
            self.file = std::io::BufWriter::new(std::fs::File::create(&self.path)?);
            writeln!(self.file, "{}", self.header.join(","))?;
            for r in &self.rows {
                writeln!(self.file, "{}", line(&self.header, r))?;
            }
        } else {
            writeln!(self.file, "{}", line(&self.header, row))?;
        }
        self.file.flush()
    }
}

fn line(header: &[String], row: &[(String, Option<f64>)]) -> String {
    header
        .iter()
        .map(|k| {
            row.iter()
                .find(|(n, _)| n == k)
                .and_then(|(_, v)| *v)
                .map_or(String::new(), |v| v.to_string())
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// A `metrics.csv` read back: its header and, per row, the value of each column
/// (`None` for an empty or unreadable cell).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricsTable {
    /// The column names.
    pub header: Vec<String>,
    /// The rows, each as long as the header.
    pub rows: Vec<Vec<Option<f64>>>,
}

impl MetricsTable {
    /// Parses CSV text as [`MetricsCsv`] writes it (no quoting: keys hold no commas).
    pub fn parse(text: &str) -> MetricsTable {
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .map(|h| h.split(',').map(str::to_string).collect())
            .unwrap_or_default();
        let rows = lines
            .filter(|l| !l.is_empty())
            .map(|l| {
                let mut cells: Vec<Option<f64>> =
                    l.split(',').map(|c| c.parse::<f64>().ok()).collect();
                cells.resize(header.len(), None);
                cells
            })
            .collect();
        MetricsTable { header, rows }
    }

    /// The column called `name`, one entry per row.
    pub fn column(&self, name: &str) -> Option<Vec<Option<f64>>> {
        let i = self.header.iter().position(|h| h == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(pairs: &[(&str, f64)]) -> Vec<(String, Option<f64>)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), Some(*v)))
            .collect()
    }

    #[test]
    fn a_late_key_widens_the_header_and_earlier_rows_get_empty_cells() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let mut csv = MetricsCsv::create(&path).unwrap();
        csv.row(&row(&[
            ("time/total_timesteps", 128.0),
            ("train/entropy", 1.5),
        ]))
        .unwrap();
        csv.row(&row(&[
            ("time/total_timesteps", 256.0),
            ("train/entropy", 1.25),
        ]))
        .unwrap();
        csv.row(&row(&[
            ("time/total_timesteps", 384.0),
            ("rollout/ep_rew_mean", -2.5),
        ]))
        .unwrap();
        csv.row(&[
            ("time/total_timesteps".into(), Some(512.0)),
            ("train/entropy".into(), None),
        ])
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            "time/total_timesteps,train/entropy,rollout/ep_rew_mean\n128,1.5,\n256,1.25,\n384,,-2.5\n512,,\n"
        );
        let t = MetricsTable::parse(&text);
        assert_eq!(
            t.column("train/entropy").unwrap(),
            vec![Some(1.5), Some(1.25), None, None]
        );
        assert_eq!(t.column("nope"), None);
    }
}
