//! The layout of a run directory: everything one `ogr train` writes, in one place.
//!
//! ```text
//! RUN_DIR/
//!   config.toml              the resolved configuration (what --resume reads)
//!   memory.sqlite            the memory module
//!   rewards/stage2-branch1.rhai
//!   curricula/stage2-branch1-0.json
//!   checkpoints/initial/     the untrained policy (seeded)
//!   checkpoints/stage2/branch1/
//!   clips/stage2/branch1-clip0.gif, branch1-clip0-frame0.png, …
//!   jobs/stage2/branch1/     the branch's job: files in, and out/ (stage_loop::job)
//!   logs/stage2/branch1/     metrics.csv and events.out.tfevents.* (one row per update)
//!   report.md, plots/*.png   written at the end (and rewritten after each stage)
//!   plots/*.svg              the same plots as vector images
//! ```

use std::path::{Path, PathBuf};

/// Paths inside a run directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run directory at `root`.
    pub fn new(root: impl Into<PathBuf>) -> RunDir {
        RunDir { root: root.into() }
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }

    /// `memory.sqlite`.
    pub fn memory(&self) -> PathBuf {
        self.root.join("memory.sqlite")
    }

    /// A branch's reward script.
    pub fn reward(&self, stage: u32, branch: u32) -> PathBuf {
        self.root
            .join("rewards")
            .join(format!("stage{stage}-branch{branch}.rhai"))
    }

    /// A branch's `seq`-th curriculum of a stage.
    pub fn curriculum(&self, stage: u32, branch: u32, seq: u32) -> PathBuf {
        self.root
            .join("curricula")
            .join(format!("stage{stage}-branch{branch}-{seq}.json"))
    }

    /// The untrained policy.
    pub fn initial_policy(&self) -> PathBuf {
        self.root.join("checkpoints").join("initial")
    }

    /// A branch's trained policy.
    pub fn policy(&self, stage: u32, branch: u32) -> PathBuf {
        self.root
            .join("checkpoints")
            .join(format!("stage{stage}"))
            .join(format!("branch{branch}"))
    }

    /// Where a stage's clips go.
    pub fn clips(&self, stage: u32) -> PathBuf {
        self.root.join("clips").join(format!("stage{stage}"))
    }

    /// A branch's scalar logs (`metrics.csv`, TensorBoard events).
    pub fn logs(&self, stage: u32, branch: u32) -> PathBuf {
        self.root
            .join("logs")
            .join(format!("stage{stage}"))
            .join(format!("branch{branch}"))
    }

    /// `report.md`.
    pub fn report(&self) -> PathBuf {
        self.root.join("report.md")
    }

    /// `jobs/stage<s>/branch<b>/`: the branch's job directory.
    pub fn job(&self, stage: u32, branch: u32) -> PathBuf {
        self.root
            .join("jobs")
            .join(format!("stage{stage}"))
            .join(format!("branch{branch}"))
    }

    /// `plots/`.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }

    /// The path relative to the run directory, for the report's links.
    pub fn relative(&self, p: &Path) -> String {
        p.strip_prefix(&self.root)
            .unwrap_or(p)
            .display()
            .to_string()
    }
}
