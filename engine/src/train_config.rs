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
use ogr_agents::budget::{PerRole, DEFAULT_MAX_TOKENS, DEFAULT_PROMPT_CHARS};
use ogr_agents::context::ScenarioInfo;
use ogr_agents::glue::RegistryRecord;
use ogr_agents::Role;
use ogr_policy::{Algorithm, Learner, PolicyError, Ppo, PpoConfig};
use ogr_sandbox::Limits;
use ogr_sim::env::Controller;
use ogr_sim::scenario::{Density, TaskMode, Turn};
use ogr_sim::{EnvConfig, Scenario, ScenarioSpec, Task, ACTION_DIMS};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

mod layers;
pub use layers::{merge, UserFile};

/// A configuration that does not parse or that a run cannot start with.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A target name [`Target::parse`] does not know.
    #[error("unknown scenario `{0}`; expected one of {names}", names = Target::NAMES.join(", "))]
    UnknownScenario(String),
    /// A preset name [`Preset::parse`] does not know.
    #[error("unknown preset `{0}`; expected tiny, quick or paper")]
    UnknownPreset(String),
    /// A method name that is not one of [`Method::ALL`].
    #[error("unknown method `{0}`; expected one of {names}", names = Method::ALL.map(Method::name).join(", "))]
    UnknownMethod(String),
    /// A value a run cannot start with (the message names the field and the bound).
    #[error("{0}")]
    Invalid(String),
    /// A configuration file that is not TOML of a [`TrainConfig`].
    #[error("{origin}{at}: {message}")]
    Parse {
        /// The file, as the caller named it.
        origin: String,
        /// `:line (`the line`)` where the parser points, else empty.
        at: String,
        /// The parser's message (with "did you mean …?" for a near-miss field name).
        message: String,
    },
    /// A configuration file whose values a run cannot start with.
    #[error("{origin}: {error}")]
    InFile {
        /// The file (and line, where known), as the caller named it.
        origin: String,
        /// What is wrong with it (not a `source`: the message says it once).
        error: Box<ConfigError>,
    },
    /// The configuration does not serialise as TOML.
    #[error(transparent)]
    Write(#[from] toml::ser::Error),
}

fn invalid(message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid(message.into())
}

/// What is trained: a scenario, and for the intersection one movement (the paper trains
/// left, straight and right separately).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// The scenario.
    pub scenario: Scenario,
    /// The intersection movement, when the target is one.
    pub turn: Option<Turn>,
    /// A scenario file's task list and target tasks, when the run trains on one
    /// ([`TrainConfig::target`]): the tasks are restricted to them.
    pub file: Option<(TaskSet, TaskSet)>,
}

/// A set of tasks of one family, one bit per task (density × second level).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskSet(u16);

impl TaskSet {
    /// The set holding `tasks`.
    pub fn of(tasks: &[Task]) -> TaskSet {
        TaskSet(tasks.iter().fold(0, |bits, t| bits | Self::bit(t)))
    }

    /// Whether `task` is in the set.
    pub fn contains(self, task: &Task) -> bool {
        self.0 & Self::bit(task) != 0
    }

    fn bit(task: &Task) -> u16 {
        1 << (task.density.index() * 3 + task.mode.index())
    }
}

impl Target {
    /// Every target name `parse` accepts.
    pub const NAMES: [&'static str; 5] = [
        "overtaking",
        "merging",
        "intersection-left",
        "intersection-straight",
        "intersection-right",
    ];

    /// Parses `overtaking`, `merging` or `intersection-<left|straight|right>`.
    pub fn parse(name: &str) -> Result<Target, ConfigError> {
        let n = name.trim().to_ascii_lowercase();
        let (scenario, turn) = match n.as_str() {
            "overtaking" => (Scenario::Overtaking, None),
            "merging" => (Scenario::Merging, None),
            "intersection-left" => (Scenario::Intersection, Some(Turn::Left)),
            "intersection-straight" => (Scenario::Intersection, Some(Turn::Straight)),
            "intersection-right" => (Scenario::Intersection, Some(Turn::Right)),
            _ => return Err(ConfigError::UnknownScenario(name.to_string())),
        };
        Ok(Target {
            scenario,
            turn,
            file: None,
        })
    }

    /// The name `parse` reads back.
    pub fn name(&self) -> String {
        match self.turn {
            None => self.scenario.name().to_string(),
            Some(t) => format!("intersection-{}", t.name()),
        }
    }

    /// The task set t_ij of this target, easiest first (an intersection movement keeps
    /// only its own second level).
    pub fn tasks(&self) -> Vec<Task> {
        self.scenario
            .tasks()
            .into_iter()
            .filter(|t| match (self.turn, t.mode) {
                (Some(turn), TaskMode::Turn(m)) => m == turn,
                _ => true,
            })
            .filter(|t| self.file.is_none_or(|(tasks, _)| tasks.contains(t)))
            .collect()
    }

    /// The tasks of one density (the evaluation table's rows average over them).
    pub fn tasks_at(&self, density: Density) -> Vec<Task> {
        self.tasks()
            .into_iter()
            .filter(|t| t.density == density)
            .collect()
    }

    /// Every task, in the order the target test deals its episodes: the first task of
    /// each density, then the second of each, and so on, so that even a few episodes
    /// cover every density.
    pub fn test_tasks(&self) -> Vec<Task> {
        let mut tasks = self.tasks();
        tasks.sort_by_key(|t| (t.mode.index(), t.density.index()));
        tasks
    }

    /// The target task distribution of the baselines without a curriculum: the hardest
    /// density's tasks, equally weighted.
    pub fn target_tasks(&self) -> Vec<(Task, f64)> {
        let mut tasks = self.tasks_at(Density::High);
        if let Some((_, target)) = self.file {
            // A scenario file's own target tasks (those of this target's movement).
            let own: Vec<Task> = self
                .tasks()
                .into_iter()
                .filter(|t| target.contains(t))
                .collect();
            if !own.is_empty() {
                tasks = own;
            }
        }
        let w = 1.0 / tasks.len() as f64;
        tasks.into_iter().map(|t| (t, w)).collect()
    }

    /// The paper's expert curriculum: densities empty : low : medium : high = 1:2:2:5,
    /// second level (speed modes) 1:1:3; an intersection movement by density only.
    pub fn expert_curriculum(&self) -> Vec<(Task, f64)> {
        let density = [1.0, 2.0, 2.0, 5.0];
        let second = [1.0, 1.0, 3.0];
        let weights: Vec<(Task, f64)> = self
            .tasks()
            .into_iter()
            .map(|t| {
                let m = if self.turn.is_some() {
                    1.0
                } else {
                    second[t.mode.index()]
                };
                (t, density[t.density.index()] * m)
            })
            .collect();
        let total: f64 = weights.iter().map(|w| w.1).sum();
        weights.into_iter().map(|(t, w)| (t, w / total)).collect()
    }

    /// The scenario as the agents see it, restricted to this target's task set.
    pub fn info(&self, task_text: Option<&str>) -> ScenarioInfo {
        let text = match (task_text, self.turn) {
            (Some(t), _) => t.to_string(),
            (None, None) => ScenarioInfo::default_text(self.scenario).to_string(),
            (None, Some(turn)) => format!(
                "{} The movement to learn is: {}.",
                ScenarioInfo::default_text(self.scenario),
                turn.name()
            ),
        };
        let mut info = ScenarioInfo::new(self.scenario, text);
        info.tasks = self.tasks().iter().map(Task::to_string).collect();
        if let Some(turn) = self.turn {
            info.level2 = vec![turn.name().to_string()];
        }
        info
    }
}

/// The paper's cadence, in training episodes per branch.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Training episodes of each branch over the whole run (paper: 5,000).
    pub total_episodes: u32,
    /// The orchestrator plans every this many episodes (paper: 1,000).
    pub orchestrate_every: u32,
    /// Rewards are regenerated every this many episodes: one stage (paper: 1,000).
    pub reward_every: u32,
    /// Curricula are regenerated every this many episodes within a stage (paper: 100).
    pub curriculum_every: u32,
}

impl Schedule {
    /// Number of stages (reward rounds).
    pub fn stages(&self) -> u32 {
        self.total_episodes / self.reward_every.max(1)
    }

    /// Whether the orchestrator plans at the start of `stage` (1-based).
    pub fn orchestrates_at(&self, stage: u32) -> bool {
        let start = (stage - 1) * self.reward_every;
        start.is_multiple_of(self.orchestrate_every)
    }

    fn check(&self) -> Result<(), ConfigError> {
        let s = self;
        if s.reward_every == 0 || s.curriculum_every == 0 || s.orchestrate_every == 0 {
            return Err(invalid("schedule: every `*_every` must be at least 1"));
        }
        if s.total_episodes == 0 || !s.total_episodes.is_multiple_of(s.reward_every) {
            return Err(invalid(format!(
                "schedule.total_episodes = {} must be a positive multiple of reward_every = {}",
                s.total_episodes, s.reward_every
            )));
        }
        if !s.orchestrate_every.is_multiple_of(s.reward_every) {
            return Err(invalid(format!(
                "schedule.orchestrate_every = {} must be a multiple of reward_every = {} (the orchestrator plans at stage boundaries)",
                s.orchestrate_every, s.reward_every
            )));
        }
        if !s.reward_every.is_multiple_of(s.curriculum_every) {
            return Err(invalid(format!(
                "schedule.reward_every = {} must be a multiple of curriculum_every = {}",
                s.reward_every, s.curriculum_every
            )));
        }
        Ok(())
    }
}

/// The named presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Seconds: for tests (two short stages, two branches, the pure-pursuit controller).
    Tiny,
    /// Minutes: the README's run (four stages, three branches).
    Quick,
    /// The paper: 5 stages × 5 branches × 1,000 episodes, its PPO, 100-episode curricula;
    /// the policy decides at 2 Hz (every 5 MPC steps), the controller runs at 10 Hz.
    Paper,
}

impl Preset {
    /// Parses `tiny`, `quick` or `paper`.
    pub fn parse(name: &str) -> Result<Preset, ConfigError> {
        match name.trim().to_ascii_lowercase().as_str() {
            "tiny" => Ok(Preset::Tiny),
            "quick" => Ok(Preset::Quick),
            "paper" => Ok(Preset::Paper),
            _ => Err(ConfigError::UnknownPreset(name.to_string())),
        }
    }

    /// The name [`Preset::parse`] reads: `tiny`, `quick` or `paper`.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Quick => "quick",
            Preset::Paper => "paper",
        }
    }
}

/// Which low-level controller executes the policy's decisions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerName {
    /// The clarabel MPC (the paper's RL-MPC executor).
    Mpc,
    /// Pure pursuit (cheaper; tests only).
    PurePursuit,
}

/// Which vehicles the policy observes ([`ogr_sim::observation::Layout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationName {
    /// Leader and follower in the ego's lane and in each lane beside it, plus the nearest
    /// others, with a presence flag and the inverse time to collision.
    Lanes,
    /// The six nearest vehicles, zeros when missing (the first layout).
    Nearest,
}

impl ObservationName {
    /// The simulator's layout.
    pub fn layout(self) -> ogr_sim::observation::Layout {
        match self {
            ObservationName::Lanes => ogr_sim::observation::Layout::Lanes,
            ObservationName::Nearest => ogr_sim::observation::Layout::Nearest,
        }
    }
}

/// Configurations written before `observation` existed observed the nearest vehicles.
fn nearest_layout() -> ObservationName {
    ObservationName::Nearest
}

/// The training method: OGR, its ablation, or one of the paper's baselines (Table I),
/// all run by the same loop with the same executor and episode budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The full framework: orchestrator, generators, clips, scoring, reflection.
    Ogr,
    /// OGR without the orchestrator (the paper's ablation): a fixed plan.
    OgrNoOrchestrator,
    /// OGR without clip scores: clips are recorded and their behaviour summaries reach
    /// the orchestrator, but no scorer is called and the reflection decides on the
    /// metrics alone (separates the scores' effect from the orchestrator's).
    OgrNoClipScores,
    /// LearningFlow-style: reward and curriculum generated each stage from numbers and
    /// text only — no orchestrator, no clips, no scoring.
    LearningFlow,
    /// AutoReward-style: a generated reward on the target task, no curriculum; every
    /// stage is a complete training from scratch, and the next reward is generated
    /// after reflecting on its result.
    AutoReward,
    /// PPO with the expert reward on the target task.
    VanillaPpo,
    /// PPO with the expert reward and the paper's expert curriculum (densities
    /// 1:2:2:5, speed modes 1:1:3).
    CurriculumPpo,
}

impl Method {
    /// Every method, in Table I's order.
    pub const ALL: [Method; 7] = [
        Method::VanillaPpo,
        Method::CurriculumPpo,
        Method::AutoReward,
        Method::LearningFlow,
        Method::OgrNoOrchestrator,
        Method::OgrNoClipScores,
        Method::Ogr,
    ];

    /// The method named `name` (its kebab-case name), or the names there are.
    pub fn parse(name: &str) -> Result<Method, ConfigError> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| ConfigError::UnknownMethod(name.to_string()))
    }

    /// The kebab-case name (as in `config.toml`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Ogr => "ogr",
            Method::OgrNoOrchestrator => "ogr-no-orchestrator",
            Method::OgrNoClipScores => "ogr-no-clip-scores",
            Method::LearningFlow => "learning-flow",
            Method::AutoReward => "auto-reward",
            Method::VanillaPpo => "vanilla-ppo",
            Method::CurriculumPpo => "curriculum-ppo",
        }
    }

    /// Whether the orchestrator plans the stages.
    pub fn orchestrates(self) -> bool {
        matches!(self, Method::Ogr | Method::OgrNoClipScores)
    }

    /// Whether agents generate the rewards (else the expert reward is used and no agent
    /// is called at all).
    pub fn generates_rewards(self) -> bool {
        !matches!(self, Method::VanillaPpo | Method::CurriculumPpo)
    }

    /// Whether agents generate the curricula (else a fixed task distribution).
    pub fn generates_curricula(self) -> bool {
        matches!(
            self,
            Method::Ogr
                | Method::OgrNoOrchestrator
                | Method::OgrNoClipScores
                | Method::LearningFlow
        )
    }

    /// Whether test clips are rendered (with their behaviour summaries).
    pub fn uses_clips(self) -> bool {
        matches!(
            self,
            Method::Ogr | Method::OgrNoOrchestrator | Method::OgrNoClipScores
        )
    }

    /// Whether the rendered clips are scored by the scoring agent.
    pub fn uses_clip_scores(self) -> bool {
        matches!(self, Method::Ogr | Method::OgrNoOrchestrator)
    }

    /// Whether every stage trains from the untrained policy (a complete training).
    pub fn restarts_each_stage(self) -> bool {
        self == Method::AutoReward
    }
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

/// What the run asks of its VLM backend: reply tokens and prompt characters per role,
/// and how many calls in a row may fail for good before the run stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VlmConfig {
    /// Most reply tokens (`max_tokens`), by role: `[vlm.max_tokens]` with `default = …`
    /// and overrides by role name.
    pub max_tokens: PerRole<u32>,
    /// Most prompt characters (system, prompt, earlier dialogue), by role; the context
    /// is cut in `ogr_agents::budget::CUT_ORDER` to fit.
    pub prompt_chars: PerRole<usize>,
    /// Calls in a row that fail with an error retrying cannot fix (bad key, unknown
    /// model, no server) before the run stops at the stage in progress (0: never).
    pub stop_after_failures: u32,
    /// The backend the run was started with (`ogr train` records it; `--resume` uses
    /// it unless told otherwise). No key is recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backend: Option<BackendRecord>,
}

/// Which VLM backend a run talks to: `[vlm.backend]` of its `config.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackendRecord {
    /// `heuristic`, `openai` or `replay`.
    pub kind: String,
    /// The model (openai).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The base URL up to `/v1` (openai).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_url: Option<String>,
    /// The structured-output mode (`off`, `json_schema`, `ollama`, `llama.cpp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured: Option<String>,
    /// The recording answered from (replay).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<String>,
}

impl Default for VlmConfig {
    fn default() -> Self {
        Self {
            max_tokens: PerRole::uniform(DEFAULT_MAX_TOKENS),
            prompt_chars: PerRole::uniform(DEFAULT_PROMPT_CHARS),
            stop_after_failures: 3,
            backend: None,
        }
    }
}

/// Which executor trains the branches.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExecutorName {
    /// Worker threads in this process (`threads` of them).
    #[default]
    Local,
    /// One Ray job per branch, through the cluster's Job Submission API.
    Ray,
}

impl ExecutorName {
    /// `local` or `ray`.
    pub fn parse(s: &str) -> Result<ExecutorName, ConfigError> {
        match s {
            "local" => Ok(ExecutorName::Local),
            "ray" => Ok(ExecutorName::Ray),
            other => Err(invalid(format!(
                "unknown executor `{other}`; expected local or ray"
            ))),
        }
    }

    fn is_local(&self) -> bool {
        *self == ExecutorName::Local
    }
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
    /// A preset's configuration on overtaking with seed 7.
    pub fn preset(p: Preset) -> TrainConfig {
        let base = TrainConfig {
            method: Method::Ogr,
            scenario: "overtaking".into(),
            task_text: None,
            scenario_file: None,
            seed: 7,
            schedule: Schedule {
                total_episodes: 5000,
                orchestrate_every: 1000,
                reward_every: 1000,
                curriculum_every: 100,
            },
            branches: 5,
            envs_per_branch: 8,
            threads: 0,
            test_episodes: 20,
            target_test_episodes: 60,
            keep_parent: true,
            clips_per_branch: 3,
            frames_per_clip: 4,
            clip_stride: 4,
            eval_episodes: 100,
            controller: ControllerName::Mpc,
            observation: ObservationName::Lanes,
            lane_change_gap_check: false,
            simulator: SimulatorName::Ogr,
            reward_audit: true,
            decision_interval: 5,
            algorithm: Algorithm::Ppo,
            // The paper's stated PPO settings (256×128 networks, learning rates 5e-4 and
            // 1e-3, γ 0.99, clip 0.2, 50 epochs) and three it does not state: running
            // observation and return normalisation (saved with the checkpoint) and no
            // value clipping (clipping the value to ±0.2 around the old one only slows
            // the critic). Measured on the quick preset, vanilla PPO, five seeds:
            // high-density SR 73.6 ± 5.9 % against 59.2 ± 10.8 % without them
            // (docs/RESULTS.md, "What made the driver learn"). And a fourth: the 50
            // epochs stop once an epoch's mean approximate KL passes 0.02. Without it
            // every update moved the policy by an approximate KL of 0.13–1.4 with 80–95 %
            // of the samples clipped, entropy climbed and the critic explained nothing;
            // OGR at paper scale, three seeds, high-density SR 56.7 ± 3.8 % without it,
            // 89.7 ± 1.7 % with it (docs/RESULTS.md, "Paper scale").
            ppo: PpoConfig {
                num_steps: 128,
                num_minibatches: 8,
                clip_vloss: false,
                norm_obs: true,
                norm_reward: true,
                target_kl: Some(0.02),
                ..PpoConfig::paper()
            },
            limits: Limits::default(),
            repair_rounds: 2,
            temperature: 0.7,
            executor: ExecutorName::Local,
            ray_address: default_ray_address(),
            branch_cpus: 1.0,
            branch_gpus: 0.0,
            registry: None,
            reward_file: None,
            vlm: VlmConfig::default(),
        };
        match p {
            Preset::Paper => base,
            Preset::Quick => TrainConfig {
                // The paper's ratios: a plan every stage (orchestrating every other
                // stage held stage 2 on the first plan's empty road: high-density SR
                // 56.6 ± 16.9 % against 70.2 ± 5.1 % planning every stage, five seeds,
                // docs/RESULTS.md).
                schedule: Schedule {
                    total_episodes: 480,
                    orchestrate_every: 120,
                    reward_every: 120,
                    curriculum_every: 40,
                },
                branches: 3,
                envs_per_branch: 4,
                test_episodes: 10,
                target_test_episodes: 36,
                clips_per_branch: 2,
                eval_episodes: 40,
                // Its small networks and 8 epochs learn per gradient step: deciding at
                // 10 Hz gives them five times the updates of 2 Hz within the same
                // episodes (high-density SR 67.5 % against 35–47.5 % at 2 Hz, measured).
                decision_interval: 1,
                ppo: PpoConfig {
                    actor_hidden: vec![64, 64],
                    critic_hidden: vec![64, 64],
                    num_steps: 64,
                    update_epochs: 8,
                    num_minibatches: 4,
                    // Eight epochs stay near an approximate KL of 0.02–0.04 per update
                    // on their own; stopping at 0.02 measured 74.4 ± 2.9 % against
                    // 71.4 ± 3.4 % (OGR, five seeds): within the noise, so left off.
                    target_kl: None,
                    ..base.ppo.clone()
                },
                ..base.clone()
            },
            Preset::Tiny => TrainConfig {
                schedule: Schedule {
                    total_episodes: 16,
                    orchestrate_every: 16,
                    reward_every: 8,
                    curriculum_every: 4,
                },
                branches: 2,
                envs_per_branch: 2,
                threads: 2,
                test_episodes: 3,
                target_test_episodes: 4,
                clips_per_branch: 1,
                frames_per_clip: 2,
                clip_stride: 10,
                eval_episodes: 2,
                controller: ControllerName::PurePursuit,
                decision_interval: 1,
                ppo: PpoConfig {
                    actor_hidden: vec![16],
                    critic_hidden: vec![16],
                    num_steps: 32,
                    update_epochs: 2,
                    num_minibatches: 2,
                    target_kl: None,
                    ..base.ppo.clone()
                },
                ..base.clone()
            },
        }
    }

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

    /// Checks the values a run cannot start with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let target = self.target()?;
        if let Some(text) = &self.scenario_file {
            let spec = ogr_sim::scenario::file::parse(text, "scenario_file")
                .map_err(|e| invalid(e.to_string().trim_end().to_string()))?;
            if spec.kind() != target.scenario {
                return Err(invalid(format!(
                    "scenario_file `{}` is of the {} family, but scenario = \"{}\"",
                    spec.name,
                    spec.kind(),
                    self.scenario
                )));
            }
            if target.tasks().is_empty() {
                return Err(invalid(format!(
                    "scenario_file `{}` lists no task of scenario = \"{}\"",
                    spec.name, self.scenario
                )));
            }
        }
        self.schedule.check()?;
        let positive = [
            ("branches", self.branches as usize),
            ("envs_per_branch", self.envs_per_branch),
            ("test_episodes", self.test_episodes as usize),
            ("frames_per_clip", self.frames_per_clip),
            ("clip_stride", self.clip_stride),
            ("eval_episodes", self.eval_episodes as usize),
            ("decision_interval", self.decision_interval),
        ];
        for (field, v) in positive {
            if v == 0 {
                return Err(invalid(format!("{field} must be at least 1")));
            }
        }
        if self.decision_interval > MAX_DECISION_INTERVAL {
            return Err(invalid(format!(
                "decision_interval = {} exceeds {MAX_DECISION_INTERVAL} simulation steps",
                self.decision_interval
            )));
        }
        if self.target_test_episodes > MAX_TEST_EPISODES {
            return Err(invalid(format!(
                "target_test_episodes = {} exceeds {MAX_TEST_EPISODES}",
                self.target_test_episodes
            )));
        }
        if self.keep_parent && self.target_test_episodes == 0 {
            return Err(invalid(
                "keep_parent = true needs a target test: set target_test_episodes to at least 1",
            ));
        }
        if self.clips_per_branch > self.test_episodes {
            return Err(invalid(format!(
                "clips_per_branch = {} exceeds test_episodes = {}",
                self.clips_per_branch, self.test_episodes
            )));
        }
        let roles = std::iter::once(None).chain(Role::ALL.map(Some));
        for role in roles {
            let (tokens, chars) = match role {
                Some(r) => (self.vlm.max_tokens.get(r), self.vlm.prompt_chars.get(r)),
                None => (self.vlm.max_tokens.default, self.vlm.prompt_chars.default),
            };
            let name = role.map_or("default", Role::name);
            if tokens == 0 {
                return Err(invalid(format!("vlm.max_tokens.{name} must be at least 1")));
            }
            if chars == 0 {
                return Err(invalid(format!(
                    "vlm.prompt_chars.{name} must be at least 1"
                )));
            }
        }
        for (field, v) in [
            ("branch_cpus", self.branch_cpus),
            ("branch_gpus", self.branch_gpus),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(format!(
                    "{field} = {v} is not a non-negative number"
                )));
            }
        }
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return Err(invalid(format!(
                "temperature = {} is not a non-negative number",
                self.temperature
            )));
        }
        Ok(())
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
            controller: match self.controller {
                ControllerName::Mpc => Controller::Mpc,
                ControllerName::PurePursuit => Controller::PurePursuit,
            },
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_round_trip() {
        for p in [Preset::Tiny, Preset::Quick, Preset::Paper] {
            let c = TrainConfig::preset(p);
            c.validate().unwrap();
            let back = TrainConfig::from_toml(&c.to_toml().unwrap(), "x.toml").unwrap();
            assert_eq!(back, c);
        }
        let paper = TrainConfig::preset(Preset::Paper);
        assert_eq!(paper.schedule.stages(), 5);
        assert_eq!(paper.branches, 5);
        assert_eq!(paper.ppo.update_epochs, 50);
        assert_eq!(paper.ppo.actor_hidden, vec![256, 128]);
    }

    #[test]
    fn the_vlm_section_is_optional_and_takes_values_by_role() {
        let cfg = TrainConfig::preset(Preset::Tiny);
        let mut table: toml::Table = toml::from_str(&cfg.to_toml().unwrap()).unwrap();
        table.remove("vlm");
        let old = toml::to_string(&table).unwrap();
        assert_eq!(
            TrainConfig::from_toml(&old, "old.toml").unwrap(),
            cfg,
            "defaults"
        );
        let text = format!("{old}\n[vlm]\nstop_after_failures = 5\n\n[vlm.max_tokens]\ndefault = 1024\nscorer = 256\n");
        let c = TrainConfig::from_toml(&text, "new.toml").unwrap();
        assert_eq!(
            (
                c.vlm.max_tokens.get(Role::Scorer),
                c.vlm.max_tokens.get(Role::Reflector)
            ),
            (256, 1024)
        );
        assert_eq!(c.vlm.stop_after_failures, 5);
        let bad = format!("{old}\n[vlm.max_tokens]\ndefault = 1024\nscorr = 256\n");
        let e = TrainConfig::from_toml(&bad, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml") && e.contains("scorr"), "{e}");
        let zero = format!("{old}\n[vlm.prompt_chars]\ndefault = 0\n");
        let e = TrainConfig::from_toml(&zero, "zero.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("vlm.prompt_chars.default"), "{e}");
    }

    #[test]
    fn bad_files_name_the_line_and_field() {
        let mut text = TrainConfig::preset(Preset::Tiny).to_toml().unwrap();
        text = text.replace("branches = 2", "branches = \"two\"");
        let e = TrainConfig::from_toml(&text, "run.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("run.toml:"), "{e}");
        assert!(
            e.contains("branches = \"two\"") && e.contains("expected u32"),
            "{e}"
        );
        let c = TrainConfig {
            schedule: Schedule {
                total_episodes: 10,
                orchestrate_every: 10,
                reward_every: 4,
                curriculum_every: 2,
            },
            ..TrainConfig::preset(Preset::Tiny)
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("total_episodes"), "{e}");
        let mut text = TrainConfig::preset(Preset::Tiny).to_toml().unwrap();
        text = text.replace("scenario = \"overtaking\"", "scenario = \"roundabout\"");
        let e = TrainConfig::from_toml(&text, "run.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("roundabout") && e.contains("intersection-left"),
            "{e}"
        );
        for (held, why) in [(0, "at least 1"), (51, "exceeds 50")] {
            let c = TrainConfig {
                decision_interval: held,
                ..TrainConfig::preset(Preset::Tiny)
            };
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains("decision_interval") && e.contains(why), "{e}");
        }
        // A configuration written before the field existed decided every step.
        let old = TrainConfig::preset(Preset::Paper)
            .to_toml()
            .unwrap()
            .replace("decision_interval = 5\n", "");
        assert_eq!(
            TrainConfig::from_toml(&old, "old.toml")
                .unwrap()
                .decision_interval,
            1
        );
    }

    #[test]
    fn intersection_targets_keep_their_movement() {
        let t = Target::parse("intersection-left").unwrap();
        assert_eq!(t.tasks().len(), 4);
        assert!(t.tasks().iter().all(|t| t.to_string().ends_with("/left")));
        assert_eq!(t.info(None).tasks.len(), 4);
        assert_eq!(Target::parse("overtaking").unwrap().tasks().len(), 12);
        for n in Target::NAMES {
            assert_eq!(Target::parse(n).unwrap().name(), n);
        }
    }

    #[test]
    fn test_tasks_deal_every_density_before_a_second_mode() {
        let t = Target::parse("overtaking").unwrap();
        let names: Vec<String> = t.test_tasks().iter().map(|t| t.to_string()).collect();
        assert_eq!(names.len(), t.tasks().len());
        assert_eq!(
            names[..5],
            [
                "empty/mode0",
                "low/mode0",
                "medium/mode0",
                "high/mode0",
                "empty/mode1"
            ]
        );
        assert_eq!(
            Target::parse("intersection-left")
                .unwrap()
                .test_tasks()
                .len(),
            4
        );
    }

    #[test]
    fn expert_curriculum_has_the_paper_ratios() {
        let t = Target::parse("overtaking").unwrap();
        let c = t.expert_curriculum();
        let w = |name: &str| c.iter().find(|(t, _)| t.to_string() == name).unwrap().1;
        assert!((c.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((w("high/mode2") / w("empty/mode0") - 15.0).abs() < 1e-9);
        assert!((w("low/mode1") / w("low/mode0") - 1.0).abs() < 1e-9);
        assert!((w("medium/mode0") / w("low/mode0") - 1.0).abs() < 1e-9);
        let left = Target::parse("intersection-left")
            .unwrap()
            .expert_curriculum();
        assert_eq!(left.len(), 4);
        assert!((left[3].1 - 0.5).abs() < 1e-12);
        assert_eq!(t.target_tasks().len(), 3);
        assert!(t
            .target_tasks()
            .iter()
            .all(|(t, _)| t.density == Density::High));
    }

    #[test]
    fn orchestration_falls_on_stage_boundaries() {
        let at =
            |s: Schedule| -> Vec<bool> { (1..=s.stages()).map(|k| s.orchestrates_at(k)).collect() };
        assert_eq!(at(TrainConfig::preset(Preset::Quick).schedule), [true; 4]);
        assert_eq!(at(TrainConfig::preset(Preset::Paper).schedule), [true; 5]);
        let every_other = Schedule {
            orchestrate_every: 240,
            ..TrainConfig::preset(Preset::Quick).schedule
        };
        assert_eq!(at(every_other), [true, false, true, false]);
    }
}
