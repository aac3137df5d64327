//! What one `ogr train` run is: the target (scenario and task family), the stage
//! cadence of the paper, the branch count, the test and evaluation sizes and the
//! learner's hyperparameters — one TOML file, with three named presets.
//!
//! ```
//! use ogr_engine::train_config::{Preset, TrainConfig};
//!
//! let quick = TrainConfig::preset(Preset::Quick);
//! assert_eq!(quick.schedule.stages(), 4);
//! let text = quick.to_toml().unwrap();
//! assert_eq!(TrainConfig::from_toml(&text, "quick.toml").unwrap(), quick);
//! ```

use crate::bridge::SimulatorName;
use crate::reward_file::RewardFileRecord;
use ogr_agents::glue::RegistryRecord;
use ogr_policy::{Algorithm, Learner, PolicyError, Ppo, PpoConfig};
use ogr_sandbox::Limits;
use ogr_sim::{EnvConfig, ScenarioSpec, ACTION_DIMS};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

mod error;
mod layers;
mod method;
mod names;
mod overrides;
mod preset;
mod schedule;
mod target;
#[cfg(test)]
mod tests;
mod validate;
mod vlm;

pub use error::ConfigError;
pub use layers::{merge, UserFile};
pub use method::Method;
pub use names::{ControllerName, ExecutorName, ObservationName};
pub use overrides::Overrides;
pub use preset::Preset;
pub use schedule::Schedule;
pub use target::{Target, TaskSet};
pub use vlm::{BackendRecord, VlmConfig};

/// Configurations written before `observation` existed observed the nearest vehicles.
fn nearest_layout() -> ObservationName {
    ObservationName::Nearest
}

fn default_method() -> Method {
    Method::Ogr
}

/// Configurations written before `decision_interval` existed decided every step.
fn one() -> usize {
    1
}

/// The longest a decision may be held for (5 s at 0.1 s per step).
pub const MAX_DECISION_INTERVAL: usize = 50;

/// The most target-test episodes a branch may play per stage.
pub const MAX_TEST_EPISODES: u32 = 10_000;

/// Everything one run needs (serialised as the run directory's `config.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The method (OGR unless a baseline is asked for).
    #[serde(default = "default_method")]
    pub method: Method,
    /// Target name (see [`Target::NAMES`]).
    pub scenario: String,
    /// The task text the agents read; the scenario's default when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_text: Option<String>,
    /// A scenario file's text (`docs/SCENARIOS.md`, `ogr train --scenario-file`) built
    /// instead of the built-in scenario of `scenario`'s family; kept in the run's
    /// configuration, so a resume, an evaluation and every branch build the same roads.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_file: Option<String>,
    /// Master seed: every branch, episode and agent call derives from it.
    pub seed: u64,
    /// Stage cadence.
    pub schedule: Schedule,
    /// N_G: parallel reward-curriculum branches per stage (paper: 5).
    pub branches: u32,
    /// Environments stepped together in each branch.
    pub envs_per_branch: usize,
    /// Worker threads training branches at once (0: one per branch).
    pub threads: usize,
    /// M: in-training test episodes per branch, on its curriculum's hardest task.
    pub test_episodes: u32,
    /// Target-test episodes per branch: greedy episodes dealt in turn over every task of
    /// the target ([`Target::test_tasks`], the tasks the final evaluation covers), from
    /// seeds that depend on the stage only, so every branch of a stage (and the policy
    /// it started from) plays the same episodes and the reflection compares them on one
    /// scale. 0: no target test (the paper's loop, which tests each branch on its own
    /// curriculum's hardest task only).
    #[serde(default)]
    pub target_test_episodes: u32,
    /// Keep the policy a stage started from when it does better on the target test than
    /// the branch the reflection chose (needs a target test; ignored by methods that
    /// restart every stage). The paper's loop always hands on the chosen branch.
    #[serde(default)]
    pub keep_parent: bool,
    /// N_S: clips per branch shown to the scoring agent (failures first).
    pub clips_per_branch: u32,
    /// Frames sent to the agents per clip.
    pub frames_per_clip: usize,
    /// Record every n-th simulation step into a clip.
    pub clip_stride: usize,
    /// Evaluation episodes per density for the final table (the paper: 100).
    pub eval_episodes: u32,
    /// Low-level controller.
    pub controller: ControllerName,
    /// Which vehicles the policy observes.
    #[serde(default = "nearest_layout")]
    pub observation: ObservationName,
    /// The executor refuses a lane change into a gap that is too short
    /// (`ogr_sim::env::gap_accepted`). Not the paper's executor: off in every preset, and
    /// reported as its own row where it is on.
    #[serde(default)]
    pub lane_change_gap_check: bool,
    /// The simulator the run drives (`ogr train --simulator`, `crate::bridge`): OGR's
    /// own unless named; resume, branches and evaluation use the same one.
    #[serde(default, skip_serializing_if = "is_own_simulator")]
    pub simulator: SimulatorName,
    /// Audit every generated reward's outcome order on reference episodes before it
    /// trains (`ogr_engine::audit`): a reward that pays crashing or waiting goes back to
    /// the generator, and fails its branch if the repairs do not fix it. Configurations
    /// written before the field existed ran without it.
    #[serde(default)]
    pub reward_audit: bool,
    /// Simulation steps (of the MPC's `dt`, 0.1 s) each policy decision is held for:
    /// the policy decides at 10 Hz / `decision_interval`, the controller still runs every
    /// step (highway-env's `policy_frequency` against its `simulation_frequency`).
    #[serde(default = "one")]
    pub decision_interval: usize,
    /// Learning algorithm.
    pub algorithm: Algorithm,
    /// PPO hyperparameters (used when `algorithm = "ppo"`).
    pub ppo: PpoConfig,
    /// Sandbox limits of every reward program.
    #[serde(default)]
    pub limits: Limits,
    /// Repair rounds of the agents' parse-and-repair loop.
    pub repair_rounds: u32,
    /// Sampling temperature of the agents.
    pub temperature: f64,
    /// Where the branches train: on this machine's threads, or as jobs on a Ray
    /// cluster (`ogr_engine::executor`). Not part of what a run computes: both give the
    /// same results.
    #[serde(default, skip_serializing_if = "ExecutorName::is_local")]
    pub executor: ExecutorName,
    /// The Ray cluster's dashboard address (its Job Submission API), for
    /// `executor = "ray"`.
    #[serde(
        default = "default_ray_address",
        skip_serializing_if = "is_default_ray_address"
    )]
    pub ray_address: String,
    /// CPUs Ray reserves for each branch job.
    #[serde(default = "one_cpu", skip_serializing_if = "is_one_cpu")]
    pub branch_cpus: f64,
    /// GPUs Ray reserves for each branch job (a simulator on a GPU needs one).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub branch_gpus: f64,
    /// The observation registry the run started with (`ogr train` records it;
    /// configurations written by hand leave it out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub registry: Option<RegistryRecord>,
    /// The reward file every branch trains on instead of a generated reward
    /// (`ogr train --reward FILE`; `crate::own_reward`): checked and audited before the
    /// run starts, kept in the run directory, recorded here with its SHA-256.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_file: Option<RewardFileRecord>,
    /// The agents' reply and prompt budgets and the run's patience with a backend that
    /// is gone. Configurations written before the section existed get its defaults.
    #[serde(default)]
    pub vlm: VlmConfig,
}

/// Ray's dashboard on this machine.
pub const DEFAULT_RAY_ADDRESS: &str = "http://127.0.0.1:8265";

fn default_ray_address() -> String {
    DEFAULT_RAY_ADDRESS.into()
}

fn is_default_ray_address(a: &str) -> bool {
    a == DEFAULT_RAY_ADDRESS
}

fn one_cpu() -> f64 {
    1.0
}

fn is_one_cpu(v: &f64) -> bool {
    *v == 1.0
}

fn is_own_simulator(s: &SimulatorName) -> bool {
    s.is_own()
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl TrainConfig {
    /// The target this run trains: with a scenario file, restricted to its tasks.
    pub fn target(&self) -> Result<Target, ConfigError> {
        let mut target = Target::parse(&self.scenario)?;
        if let Some(spec) = self.scenario_spec() {
            target.file = Some((TaskSet::of(&spec.tasks), TaskSet::of(&spec.target_tasks)));
        }
        Ok(target)
    }

    /// The scenario file's scenario, when the run has one (None also when its text does
    /// not parse, which [`TrainConfig::validate`] refuses).
    pub fn scenario_spec(&self) -> Option<Arc<ScenarioSpec>> {
        let text = self.scenario_file.as_deref()?;
        ogr_sim::scenario::file::parse(text, "scenario_file")
            .ok()
            .map(Arc::new)
    }

    /// Parses a config file's text (`origin` names it in errors) and validates it.
    pub fn from_toml(text: &str, origin: &str) -> Result<TrainConfig, ConfigError> {
        let file = UserFile { origin, text };
        let cfg: TrainConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            at: e.span().map(|s| file.at(s.start)).unwrap_or_default(),
            message: layers::with_suggestion(e.message().trim()),
        })?;
        cfg.validate().map_err(|e| ConfigError::InFile {
            origin: origin.to_string(),
            error: Box::new(e),
        })?;
        Ok(cfg)
    }

    /// The TOML text of this configuration.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        Ok(toml::to_string_pretty(self)?)
    }

    /// A fresh policy of this run's algorithm (PPO with the configured hyperparameters,
    /// DQN and SAC with their defaults), seeded by the run seed.
    pub fn new_policy(&self) -> Result<Learner, PolicyError> {
        let obs_len = self.observation.layout().obs_len();
        Ok(match self.algorithm {
            Algorithm::Ppo => Learner::Ppo(Box::new(Ppo::new(
                self.ppo.clone(),
                obs_len,
                &ACTION_DIMS,
                self.seed,
            )?)),
            a => Learner::with_defaults(a, obs_len, &ACTION_DIMS, self.seed)?,
        })
    }

    /// The simulator configuration of this run (its low-level controller).
    pub fn sim_config(&self) -> EnvConfig {
        EnvConfig {
            controller: self.controller.controller(),
            observation: self.observation.layout(),
            lane_change_gap_check: self.lane_change_gap_check,
            scenario: self.scenario_spec(),
            ..EnvConfig::default()
        }
    }

    /// Worker threads to use: `threads`, or with 0 one per branch, whatever the core
    /// count. A queue of N_G branches over fewer threads leaves cores idle at the end
    /// of every stage when they do not divide evenly (5 branches on 2 cores: the fifth
    /// trains alone, 3 rounds of work where 2.5 would do); the operating system
    /// sharing the cores between all of them does not.
    pub fn worker_threads(&self) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            self.branches.max(1) as usize
        }
    }
}
