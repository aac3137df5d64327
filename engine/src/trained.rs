//! A trained policy as `ogr eval`, `ogr sim render --policy` and the Python package
//! load it: a run directory's final policy or a checkpoint directory, with the run's
//! configuration (its simulator, target and decision interval) when there is a run.

use crate::memory::Memory;
use crate::run_dir::RunDir;
use crate::stage_loop;
use crate::train_config::{Target, TrainConfig};
use ogr_policy::Learner;
use ogr_sim::observation::Layout;
use ogr_sim::EnvConfig;
use std::path::{Path, PathBuf};

/// Why a trained policy cannot be opened, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum TrainedError {
    /// The run directory's configuration or memory could not be read.
    #[error(transparent)]
    Run(#[from] stage_loop::TrainError),
    /// The run's memory could not be read.
    #[error(transparent)]
    Memory(#[from] crate::memory::MemoryError),
    /// A scenario name that is not one.
    #[error(transparent)]
    Config(#[from] crate::train_config::ConfigError),
    /// The checkpoint did not load.
    #[error("loading the policy {}: {source}", path.display())]
    Policy {
        /// The checkpoint directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: ogr_policy::PolicyError,
    },
    /// A bare checkpoint whose input size no observation layout has.
    #[error("{}: the policy takes {len} observation values, which no observation layout has ({known})", path.display())]
    Layout {
        /// The checkpoint directory.
        path: PathBuf,
        /// Its observation length.
        len: usize,
        /// The layouts and their lengths.
        known: String,
    },
}

/// A trained policy: a run's final one (the chosen branch of its last stage that chose
/// one) or a checkpoint directory, with the run's configuration when there is a run.
pub struct Trained {
    /// The checkpoint directory.
    pub path: PathBuf,
    /// The policy.
    pub policy: Learner,
    /// The run's configuration (none for a bare checkpoint).
    pub config: Option<TrainConfig>,
}

impl Trained {
    /// Opens a run directory (its final policy) or a checkpoint directory.
    pub fn open(path: &Path) -> Result<Trained, TrainedError> {
        let rd = RunDir::new(path);
        let (policy_path, config) = if rd.config().exists() {
            let cfg = stage_loop::read_config(path)?;
            let memory = Memory::open(&rd.memory())?;
            let run = stage_loop::the_run(&memory, path)?;
            (stage_loop::best_policy_path(&memory, run, &rd)?, Some(cfg))
        } else {
            (path.to_path_buf(), None)
        };
        let policy = Learner::load(&policy_path).map_err(|source| TrainedError::Policy {
            path: policy_path.clone(),
            source,
        })?;
        Ok(Trained {
            path: policy_path,
            policy,
            config,
        })
    }

    /// The target: `scenario` when given, else the run's (overtaking for a bare
    /// checkpoint).
    pub fn target(&self, scenario: Option<&str>) -> Result<Target, TrainedError> {
        let name = scenario
            .map(str::to_string)
            .or(self.config.as_ref().map(|c| c.scenario.clone()))
            .unwrap_or_else(|| "overtaking".into());
        Ok(Target::parse(&name)?)
    }

    /// The simulator the policy was trained in: the run's executor and observation, or
    /// for a bare checkpoint the observation layout its input size belongs to.
    pub fn sim_config(&self) -> Result<EnvConfig, TrainedError> {
        if let Some(c) = &self.config {
            return Ok(c.sim_config());
        }
        let n = self.policy.observation_len();
        let layout = Layout::for_len(n).ok_or_else(|| TrainedError::Layout {
            path: self.path.clone(),
            len: n,
            known: Layout::ALL
                .map(|l| format!("{} {}", l.name(), l.obs_len()))
                .join(", "),
        })?;
        Ok(EnvConfig {
            observation: layout,
            ..Default::default()
        })
    }

    /// The simulator the run drove (OGR's own for a bare checkpoint).
    pub fn simulator(&self) -> crate::bridge::SimulatorName {
        self.config
            .as_ref()
            .map(|c| c.simulator)
            .unwrap_or_default()
    }

    /// Simulation steps each decision is held for: `given`, else the run's (1 for a
    /// bare checkpoint).
    pub fn decision_interval(&self, given: Option<usize>) -> usize {
        given
            .or(self.config.as_ref().map(|c| c.decision_interval))
            .unwrap_or(1)
    }
}
