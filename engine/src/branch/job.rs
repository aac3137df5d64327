//! A branch as a unit of work with files in and files out: the stage loop writes each
//! branch of a stage as a job directory, an executor (`crate::executor`) runs it, on
//! this machine's threads or as `ogr branch run DIR` on a Ray node, and the stage loop
//! imports what it wrote. Both executors go through these files, so they give the
//! same results by construction.
//!
//! ```text
//! JOB_DIR/                       (RUN_DIR/jobs/stage<s>/branch<b>/)
//!   job.json                     BranchJob: the branch's seed, reward, curriculum and
//!                                what its curriculum regenerations read of the run
//!   config.toml                  the run's configuration
//!   registry.toml                the registry the stage loaded
//!   parent/                      the checkpoint the branch trains from
//!   out/                         written by the job:
//!     memory.sqlite              its episodes (with component sums), agent calls,
//!                                regenerated curricula and faults
//!     policy/                    the trained checkpoint (removed once imported)
//!     clips/…, curricula/…       laid out as in the run directory (moved there on
//!                                import)
//!     output.json                BranchOutput, written last: the job finished
//! ```

use super::failure::BranchFailure;
pub use super::inputs::BranchJob;
use super::worker::{BranchRun, BranchWorker};
use crate::agent_calls::{self, CallLog};
use crate::driving_env::StepTimes;
use crate::executor::{JobRunError, JobRunner};
use crate::files::{io, read_json, write_json, FileError};
use crate::memory::{Memory, MemoryError};
use crate::observer::Observer;
use crate::run_dir::RunDir;
use crate::train_config::{ConfigError, TrainConfig};
use crate::trial::TrialEpisode;
use ogr_agents::context::ClipInfo;
use ogr_agents::glue::{RegistryLoadError, RegistrySource};
use ogr_agents::prompts::Prompts;
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_agents::Vlm;
use ogr_policy::{Learner, PolicyError};
use ogr_sim::Outcome;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Why a job could not run, or its files not be written or imported (a branch that
/// fails — its reward, its training — is an output with a failure, not this).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// A file of the job could not be read or written.
    #[error(transparent)]
    File(#[from] FileError),
    /// The job's memory failed.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The job's configuration is not usable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The parent or the trained policy could not be saved or loaded.
    #[error("policy: {0}")]
    Policy(#[from] PolicyError),
    /// The job's registry does not load.
    #[error("registry: {0}")]
    Registry(#[from] RegistryLoadError),
}

/// `job.json`.
pub const JOB_FILE: &str = "job.json";
/// The run's configuration in a job directory.
pub const CONFIG_FILE: &str = "config.toml";
/// The registry in a job directory.
pub const REGISTRY_FILE: &str = "registry.toml";
/// The parent checkpoint in a job directory.
pub const PARENT_DIR: &str = "parent";
/// What the job writes.
pub const OUT_DIR: &str = "out";
/// The job's memory, in `out/`.
pub const MEMORY_FILE: &str = "memory.sqlite";
/// The trained checkpoint, in `out/`.
pub const POLICY_DIR: &str = "policy";
/// `output.json`, in `out/`.
pub const OUTPUT_FILE: &str = "output.json";

/// One test episode as a job writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Task, `density/second`.
    pub task: String,
    /// Reset seed.
    pub seed: u64,
    /// "success", "collision", "off_road" or "timeout".
    pub outcome: String,
    /// What the scoring agent reads.
    pub info: ClipInfo,
}

/// One recorded clip: its episode and its files, relative to `out/` (and so to the
/// run directory once moved).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipOutput {
    /// The episode replayed with the recorder on.
    pub episode: EpisodeRecord,
    /// The GIF.
    pub gif: PathBuf,
    /// Its key frames (PNG).
    pub frames: Vec<PathBuf>,
}

/// A branch's outputs besides `out/memory.sqlite` and `out/policy/` (`output.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchOutput {
    /// The branch.
    pub branch: u32,
    /// Why it failed, if it did.
    pub failure: Option<BranchFailure>,
    /// Whether `out/policy/` holds its trained checkpoint.
    pub trained: bool,
    /// Training episodes played.
    pub episodes: u32,
    /// The in-training test.
    pub test: Vec<EpisodeRecord>,
    /// The task it was tested on.
    pub test_task: Scope,
    /// The test's mean return under the branch's reward.
    #[serde(default)]
    pub test_return: f64,
    /// The target test, one row per target task.
    pub target_test: Vec<TaskMetrics>,
    /// The target test's episodes (the clips are chosen among them).
    pub target_episodes: Vec<EpisodeRecord>,
    /// The clips.
    pub clips: Vec<ClipOutput>,
    /// Simulation and reward time.
    pub times: StepTimes,
    /// Policy time (inference and updates).
    pub policy_time: Duration,
    /// Of which updates.
    pub update_time: Duration,
    /// Agent time (curriculum regenerations).
    pub agent_time: Duration,
    /// Test time.
    pub test_time: Duration,
    /// Clip rendering time.
    pub render_time: Duration,
    /// The job's wall time, from reading its files in to writing this output.
    pub wall: Duration,
}

impl EpisodeRecord {
    fn of(e: &TrialEpisode) -> EpisodeRecord {
        EpisodeRecord {
            task: e.task.to_string(),
            seed: e.seed,
            outcome: e.outcome.name().into(),
            info: e.info.clone(),
        }
    }

    fn episode(&self) -> Result<TrialEpisode, String> {
        Ok(TrialEpisode {
            task: self
                .task
                .parse()
                .map_err(|e| format!("test episode task `{}`: {e}", self.task))?,
            seed: self.seed,
            outcome: Outcome::from_name(&self.outcome)
                .ok_or_else(|| format!("test episode outcome `{}` is unknown", self.outcome))?,
            info: self.info.clone(),
        })
    }
}

/// `path` relative to `root` (a job's `out/`).
fn relative(root: &Path, path: &Path) -> PathBuf {
    path.strip_prefix(root).unwrap_or(path).to_path_buf()
}

impl BranchOutput {
    /// The output of a branch run whose files lie under `out`, `wall` after its start.
    pub(crate) fn of(r: &BranchRun, out: &Path, wall: Duration) -> BranchOutput {
        BranchOutput {
            branch: r.branch,
            failure: r.failure.clone(),
            trained: r.policy.is_some(),
            episodes: r.episodes,
            test: r.test.iter().map(EpisodeRecord::of).collect(),
            test_task: r.test_task,
            test_return: r.test_return,
            target_test: r.target_test.clone(),
            target_episodes: r.target_episodes.iter().map(EpisodeRecord::of).collect(),
            clips: r
                .clips
                .iter()
                .map(|(ep, gif, frames)| ClipOutput {
                    episode: EpisodeRecord::of(ep),
                    gif: relative(out, gif),
                    frames: frames.iter().map(|f| relative(out, f)).collect(),
                })
                .collect(),
            times: r.times,
            policy_time: r.policy_time,
            update_time: r.update_time,
            agent_time: r.agent_time,
            test_time: r.test_time,
            render_time: r.render_time,
            wall,
        }
    }

    /// The branch run it describes, its files in `root` and its policy `policy`.
    pub(crate) fn into_run(
        self,
        policy: Option<Learner>,
        root: &Path,
    ) -> Result<BranchRun, String> {
        let episodes = |records: &[EpisodeRecord]| {
            records
                .iter()
                .map(EpisodeRecord::episode)
                .collect::<Result<Vec<_>, _>>()
        };
        let test = episodes(&self.test)?;
        let target_episodes = episodes(&self.target_episodes)?;
        let clips = self
            .clips
            .iter()
            .map(|c| {
                Ok((
                    c.episode.episode()?,
                    root.join(&c.gif),
                    c.frames.iter().map(|f| root.join(f)).collect(),
                ))
            })
            .collect::<Result<_, String>>()?;
        Ok(BranchRun {
            branch: self.branch,
            policy,
            failure: self.failure,
            episodes: self.episodes,
            test,
            test_task: self.test_task,
            test_return: self.test_return,
            target_test: self.target_test,
            target_episodes,
            clips,
            times: self.times,
            policy_time: self.policy_time,
            update_time: self.update_time,
            agent_time: self.agent_time,
            test_time: self.test_time,
            render_time: self.render_time,
        })
    }
}

/// Writes the files in of `job` into `dir` (emptied first: a resumed stage runs
/// again): the job, the run's configuration, the registry file and the parent.
pub fn prepare(
    dir: &Path,
    job: &BranchJob,
    cfg: &TrainConfig,
    registry: &RegistrySource,
    parent: &Learner,
) -> Result<(), JobError> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| io(dir, e))?;
    }
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    write_json(&dir.join(JOB_FILE), job)?;
    let config = dir.join(CONFIG_FILE);
    std::fs::write(&config, cfg.to_toml()?).map_err(|e| io(&config, e))?;
    let reg = dir.join(REGISTRY_FILE);
    let text = registry.text()?;
    std::fs::write(&reg, text.as_bytes()).map_err(|e| io(&reg, e))?;
    parent.save(&dir.join(PARENT_DIR))?;
    Ok(())
}

/// Runs job directories in this process (the local executor's [`JobRunner`]) with the
/// run's backend, prompts and progress reports.
pub struct InProcessJobs<'a> {
    /// The backend of the curriculum regenerations.
    pub vlm: &'a dyn Vlm,
    /// The prompt templates.
    pub prompts: &'a Prompts,
    /// Where progress goes.
    pub observer: &'a dyn Observer,
}

impl JobRunner for InProcessJobs<'_> {
    fn run_job(&self, dir: &Path) -> Result<(), JobRunError> {
        run_job(dir, self.vlm, self.prompts, self.observer)?;
        Ok(())
    }
}

/// Runs the job in `dir` (`ogr branch run DIR`): trains and tests its branch, writes
/// everything it produces under `dir/out/`, and returns its output. A branch that
/// fails (its reward, its training) is an output with a failure; an error here means
/// the job itself could not run (its files are missing or malformed).
pub fn run_job(
    dir: &Path,
    vlm: &dyn Vlm,
    prompts: &Prompts,
    observer: &dyn Observer,
) -> Result<BranchOutput, JobError> {
    let t0 = Instant::now();
    let job: BranchJob = read_json(&dir.join(JOB_FILE))?;
    let config = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&config).map_err(|e| io(&config, e))?;
    let cfg = TrainConfig::from_toml(&text, &config.display().to_string())?;
    let parent = Learner::load(&dir.join(PARENT_DIR))?;
    let out = dir.join(OUT_DIR);
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| io(&out, e))?;
    }
    std::fs::create_dir_all(&out).map_err(|e| io(&out, e))?;
    let registry = RegistrySource::File(dir.join(REGISTRY_FILE)).load()?;
    let rd = RunDir::new(&out);
    let output = {
        let memory = Memory::open(&out.join(MEMORY_FILE))?;
        let run = memory.start_run("branch-job", &cfg.scenario, cfg.seed, &text)?;
        let log = CallLog {
            memory: &memory,
            run,
            observer,
            vlm,
        };
        let worker = BranchWorker::new(&cfg, &rd, log, agent_calls::agents(&cfg, vlm, prompts))?;
        let r = worker.run(&job, &registry, &parent);
        if let Some(p) = &r.policy {
            p.save(&out.join(POLICY_DIR))?;
        }
        BranchOutput::of(&r, &out, t0.elapsed())
        // The job's memory closes here, before output.json says the job is done.
    };
    write_json(&out.join(OUTPUT_FILE), &output)?;
    Ok(output)
}

/// Moves every file under `from` into `to` at the same relative path, except the
/// job's own records (its memory, output and checkpoint).
pub(crate) fn move_files(from: &Path, to: &Path, top: bool) -> Result<(), JobError> {
    let entries = std::fs::read_dir(from).map_err(|e| io(from, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| io(from, e))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if top && (name.starts_with(MEMORY_FILE) || name == OUTPUT_FILE || name == POLICY_DIR) {
            continue;
        }
        let (src, dst) = (entry.path(), to.join(&*name));
        if src.is_dir() {
            std::fs::create_dir_all(&dst).map_err(|e| io(&dst, e))?;
            move_files(&src, &dst, false)?;
            // Emptied: what it held is in the run directory now.
            std::fs::remove_dir(&src).map_err(|e| io(&src, e))?;
        } else if std::fs::rename(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).map_err(|e| io(&dst, e))?;
        }
    }
    Ok(())
}
