//! The layout of a run directory: everything one `ogr train` writes, in one place.
//!
//! ```text
//! RUN_DIR/
//!   lock                     the writer's advisory lock and PID (RunDir::lock)
//!   config.toml              the resolved configuration (what --resume reads)
//!   memory.sqlite            the memory module
//!   own_reward.rhai          the user's reward file (`ogr train --reward`), or .wat
//!   rewards/stage2-branch1.rhai  each branch's reward (.wat for a WebAssembly one)
//!   rewards/stage2-branch1-asked-1a2b3c4d.rhai  a script that asked for a variable
//!                            (a review request's script_path), when not the final one
//!   curricula/stage2-branch1-0.json
//!   checkpoints/initial/     the untrained policy (seeded)
//!   checkpoints/stage2/branch1/
//!   clips/stage2/branch1-clip0.gif, branch1-clip0-frame0.png, …
//!   jobs/stage2/branch1/     the branch's job: files in, and out/ (branch::job); read
//!                            only while its stage runs (deletable once the run ends)
//!   logs/stage2/branch1/     metrics.csv and events.out.tfevents.* (one row per update);
//!                            `branch1-chosen/` once stage 2 chose branch 1
//!   report.md, plots/*.png   written at the end (and rewritten after each stage)
//!   plots/*.svg              the same plots as vector images
//! ```

use crate::files::{io, FileError};
use crate::memory::{Memory, MemoryError, RunId};
use crate::reward_file::RewardLanguage;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The suffix that marks the log directory of a stage's chosen branch.
const CHOSEN: &str = "-chosen";

/// `dir` with the chosen branch's mark.
fn chosen_mark(dir: &Path) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(CHOSEN);
    dir.with_file_name(name)
}

/// Why a run directory could not be locked for writing.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process writes the run.
    #[error("{} is being written by another ogr process ({}); wait for it to end, or stop it first (a stopped run resumes with --resume)", .dir.display(), .pid.map_or("PID unknown".to_string(), |p| format!("PID {p}")))]
    Held {
        /// The run directory.
        dir: PathBuf,
        /// The holder's PID, as it wrote it into the lock file.
        pid: Option<u32>,
    },
    /// The lock file could not be opened or locked.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
}

/// The advisory lock of a run directory, held while the value lives. The operating
/// system releases it when the process ends however it ends (`flock` on Unix), so a
/// killed run can be resumed at once.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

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

    /// `lock`: the file [`RunDir::lock`] locks.
    pub fn lock_file(&self) -> PathBuf {
        self.root.join("lock")
    }

    /// Locks the run directory (which must exist) for this process, and writes the
    /// process's PID into the lock file; refused at once while another process (or
    /// another open of the file) holds it.
    pub fn lock(&self) -> Result<RunLock, LockError> {
        let path = self.lock_file();
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        // Not truncated on open: the holder's PID stays readable for the refusal.
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(LockError::Held {
                    dir: self.root.clone(),
                    pid: text.trim().parse().ok(),
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        Ok(RunLock { _file: file })
    }

    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }

    /// `memory.sqlite`.
    pub fn memory(&self) -> PathBuf {
        self.root.join("memory.sqlite")
    }

    /// A branch's reward script, named for its language.
    pub fn reward(&self, stage: u32, branch: u32, language: RewardLanguage) -> PathBuf {
        self.root.join("rewards").join(format!(
            "stage{stage}-branch{branch}.{}",
            language.extension()
        ))
    }

    /// The copy of the user's reward file a run trains on (`ogr train --reward`).
    pub fn own_reward(&self, language: RewardLanguage) -> PathBuf {
        self.root
            .join(format!("own_reward.{}", language.extension()))
    }

    /// A script of a branch's reward generator that asked for a variable the registry
    /// lacks, by the first 8 hex digits of its hash: what a review request points at
    /// when the asking script is not the branch's final reward.
    pub fn asking_script(&self, stage: u32, branch: u32, hash: &str) -> PathBuf {
        let short: String = hash.chars().take(8).collect();
        self.root
            .join("rewards")
            .join(format!("stage{stage}-branch{branch}-asked-{short}.rhai"))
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

    /// Where a branch writes its scalar logs (`metrics.csv`, TensorBoard events).
    pub fn logs(&self, stage: u32, branch: u32) -> PathBuf {
        self.root
            .join("logs")
            .join(format!("stage{stage}"))
            .join(format!("branch{branch}"))
    }

    /// Where a branch's scalar logs are read: [`RunDir::logs`], or with the mark of
    /// the branch its stage chose ([`RunDir::mark_chosen_logs`]).
    pub fn branch_logs(&self, stage: u32, branch: u32) -> PathBuf {
        let marked = chosen_mark(&self.logs(stage, branch));
        if marked.is_dir() {
            marked
        } else {
            self.logs(stage, branch)
        }
    }

    /// Renames the log directory of the branch stage `stage` chose to
    /// `branch<b>-chosen`, so that TensorBoard's run names (their directories) mark it,
    /// and takes the mark off any other (left by an attempt of the stage a killed run
    /// made: a fresh `branch<b>` replaces a stale marked one).
    pub fn mark_chosen_logs(&self, stage: u32, chosen: Option<u32>) -> Result<(), FileError> {
        let dir = self.root.join("logs").join(format!("stage{stage}"));
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(b) = name
                .strip_prefix("branch")
                .and_then(|n| n.strip_suffix(CHOSEN))
                .and_then(|n| n.parse::<u32>().ok())
            else {
                continue;
            };
            let plain = self.logs(stage, b);
            if plain.exists() {
                std::fs::remove_dir_all(e.path()).map_err(|err| io(&e.path(), err))?;
            } else if chosen != Some(b) {
                std::fs::rename(e.path(), &plain).map_err(|err| io(&e.path(), err))?;
            }
        }
        if let Some(b) = chosen {
            let plain = self.logs(stage, b);
            if plain.is_dir() {
                std::fs::rename(&plain, chosen_mark(&plain)).map_err(|err| io(&plain, err))?;
            }
        }
        Ok(())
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

    /// The policy the run ended its last completed, choosing stage with: that stage's
    /// chosen checkpoint, or the initial policy when no stage chose one.
    pub fn best_policy(&self, memory: &Memory, run: RunId) -> Result<PathBuf, MemoryError> {
        for s in memory.stage_statuses(run)?.iter().rev() {
            if let (Some(_), Some(b)) = (&s.completed, s.chosen_branch) {
                if let Some(p) = memory.policy_path(run, s.stage, b)? {
                    return Ok(self.root().join(p));
                }
            }
        }
        Ok(self.initial_policy())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chosen_branchs_logs_are_marked_and_a_stale_mark_gives_way() {
        let tmp = tempfile::tempdir().unwrap();
        let rd = RunDir::new(tmp.path());
        for b in 0..3 {
            std::fs::create_dir_all(rd.logs(1, b)).unwrap();
            std::fs::write(rd.logs(1, b).join("metrics.csv"), format!("{b}")).unwrap();
        }
        rd.mark_chosen_logs(1, Some(2)).unwrap();
        assert!(rd.logs(1, 1).is_dir() && !rd.logs(1, 2).exists());
        assert!(rd.branch_logs(1, 2).ends_with("stage1/branch2-chosen"));
        assert_eq!(
            std::fs::read_to_string(rd.branch_logs(1, 2).join("metrics.csv")).unwrap(),
            "2"
        );
        // The stage run again (after a kill) writes branch2 afresh and chooses branch 0:
        // the fresh logs replace the stale marked ones, and only branch 0 is marked.
        std::fs::create_dir_all(rd.logs(1, 2)).unwrap();
        std::fs::write(rd.logs(1, 2).join("metrics.csv"), "fresh").unwrap();
        rd.mark_chosen_logs(1, Some(0)).unwrap();
        let mut names: Vec<String> = std::fs::read_dir(tmp.path().join("logs/stage1"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["branch0-chosen", "branch1", "branch2"]);
        assert_eq!(
            std::fs::read_to_string(rd.branch_logs(1, 2).join("metrics.csv")).unwrap(),
            "fresh"
        );
        // A stage that kept its parent marks none; a stage with no logs is no error.
        rd.mark_chosen_logs(1, None).unwrap();
        assert!(rd.branch_logs(1, 0).ends_with("stage1/branch0"));
        rd.mark_chosen_logs(7, Some(0)).unwrap();
    }

    #[test]
    fn a_second_lock_is_refused_with_the_holders_pid_until_the_first_is_dropped() {
        let tmp = tempfile::tempdir().unwrap();
        let rd = RunDir::new(tmp.path());
        let first = rd.lock().unwrap();
        // A second open of the file is a second open file description: flock refuses it
        // as it refuses another process.
        match rd.lock() {
            Err(LockError::Held { pid, dir }) => {
                assert_eq!(pid, Some(std::process::id()));
                assert_eq!(dir, tmp.path());
            }
            other => panic!("a second writer was not refused: {other:?}"),
        }
        let message = rd.lock().unwrap_err().to_string();
        assert!(
            message.contains(&format!("PID {}", std::process::id())),
            "{message}"
        );
        drop(first);
        let again = rd.lock().unwrap();
        drop(again);
        assert_eq!(
            std::fs::read_to_string(rd.lock_file()).unwrap().trim(),
            std::process::id().to_string()
        );
    }

    #[test]
    fn a_directory_that_does_not_exist_is_an_io_error_naming_the_lock_file() {
        let tmp = tempfile::tempdir().unwrap();
        let rd = RunDir::new(tmp.path().join("missing"));
        let e = rd.lock().unwrap_err();
        assert!(matches!(e, LockError::Io { .. }), "{e:?}");
        assert!(e.to_string().contains("missing/lock"), "{e}");
    }
}
