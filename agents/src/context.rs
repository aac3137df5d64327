//! What each role reads: plain, serialisable context shapes. Context builders (in the
//! training loop, from its memory) fill them; templates render them; the same JSON goes
//! into every prompt as its data block, so a VLM and the heuristic backend read the
//! same numbers.

use crate::behaviour::BehaviourSummary;
use crate::tasks::{TaskMetrics, TaskWeight};
use ogr_sandbox::Registry;
use ogr_sim::{Outcome, Scenario, Task};
use serde::{Deserialize, Serialize};

/// The scenario as the agents see it: its task text and the two-level task set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioInfo {
    /// Scenario name ("overtaking", "merging", "intersection").
    pub name: String,
    /// The task description (the only per-scenario text).
    pub task_text: String,
    /// Every task t_ij, easiest first (written as `density/second` names).
    #[serde(with = "crate::tasks::task_names")]
    pub tasks: Vec<Task>,
    /// Names of the first level (densities), easiest first.
    pub level1: Vec<String>,
    /// Names of the second level, easiest first.
    pub level2: Vec<String>,
}

impl ScenarioInfo {
    /// The task names, as a model reads them (`density/second`).
    pub fn task_names(&self) -> Vec<String> {
        self.tasks.iter().map(Task::to_string).collect()
    }

    /// The info for `scenario` with the given task text.
    pub fn new(scenario: Scenario, task_text: impl Into<String>) -> Self {
        let level2 = match scenario {
            Scenario::Intersection => vec!["left", "straight", "right"],
            _ => vec!["mode0", "mode1", "mode2"],
        };
        Self {
            name: scenario.name().to_string(),
            task_text: task_text.into(),
            tasks: scenario.tasks(),
            level1: ["empty", "low", "medium", "high"]
                .map(String::from)
                .to_vec(),
            level2: level2.into_iter().map(String::from).collect(),
        }
    }

    /// The info for `scenario` with its [default task text](ScenarioInfo::default_text).
    pub fn with_default_text(scenario: Scenario) -> Self {
        Self::new(scenario, Self::default_text(scenario))
    }

    /// The default task text for `scenario`: the `description` of its shipped
    /// scenario file (`sim/scenarios/*.toml`; empty only if that file were broken,
    /// which the simulator's tests rule out).
    pub fn default_text(scenario: Scenario) -> &'static str {
        ogr_sim::scenario::builtin::spec(scenario).map_or("", |s| s.description.as_str())
    }
}

/// One registry variable as the prompt lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariableInfo {
    /// Name, read as `obs.<name>`.
    pub name: String,
    /// "float", "int" or "bool".
    #[serde(rename = "type")]
    pub ty: String,
    /// Unit ("-" or "1" for none).
    pub unit: String,
    /// Value range, when the registry gives one.
    #[serde(default)]
    pub range: Option<[f64; 2]>,
    /// Meaning.
    pub description: String,
}

/// Every variable of `registry`, in registry order.
pub fn variables_of(registry: &Registry) -> Vec<VariableInfo> {
    registry
        .variables()
        .iter()
        .map(|v| VariableInfo {
            name: v.name.clone(),
            ty: v.ty.as_str().to_string(),
            unit: v.unit.clone(),
            range: v.range.map(|(a, b)| [a, b]),
            description: v.description.clone(),
        })
        .collect()
}

/// A reward component over recent episodes (Eureka-style reward reflection).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentTrajectory {
    /// Component name (a key of the reward's returned map).
    pub name: String,
    /// Mean per-episode sum.
    pub mean: f64,
    /// Smallest per-episode sum.
    pub min: f64,
    /// Largest per-episode sum.
    pub max: f64,
    /// Episodes counted.
    pub episodes: u32,
    /// Mean per-episode sum over consecutive windows of episodes, oldest first.
    #[serde(default)]
    pub trend: Vec<f64>,
}

/// One earlier exchange of a role (memory integration: the previous round's dialogue).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Turn {
    /// The prompt that was sent.
    pub prompt: String,
    /// The reply.
    pub reply: String,
}

/// One finished stage as the orchestrator reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Stage number.
    pub stage: u32,
    /// The branch whose policy the stage handed on (none when the stage kept the policy
    /// it started from, or every branch failed).
    pub chosen_branch: Option<u32>,
    /// The branch the reflection picked. It differs from `chosen_branch` (which is then
    /// none) when the policy the stage started from did better on the target test than
    /// the pick and was kept: the pick is still the stage's attempt, the one the record
    /// below describes and the next stage plans from.
    #[serde(default)]
    pub picked_branch: Option<u32>,
    /// The plan's reward objective.
    pub reward_objective: String,
    /// The plan's curriculum objective.
    pub curriculum_objective: String,
    /// The picked branch's curriculum.
    pub curriculum: Vec<TaskWeight>,
    /// The picked branch's test metrics: its curriculum test, then its target test
    /// (one row per target task) when the run has one.
    pub metrics: Vec<TaskMetrics>,
    /// The picked branch's mean behaviour score.
    pub mean_score: Option<f64>,
}

/// Orchestrator context: task, stage history, previous plan dialogue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrchestratorContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage being planned.
    pub stage: u32,
    /// Finished stages, oldest first.
    pub history: Vec<StageRecord>,
    /// Reward-component trajectories of the last chosen branch (empty on the first
    /// stage).
    #[serde(default)]
    pub components: Vec<ComponentTrajectory>,
    /// The last chosen branch's test clips, each with its behaviour summary.
    #[serde(default)]
    pub clips: Vec<ClipInfo>,
    /// Previous round's dialogue of this role.
    #[serde(default)]
    pub dialogue: Vec<Turn>,
}

/// Reward analyst context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardAnalystContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// The orchestrator's reward objective.
    pub objective: String,
    /// The stage's whole plan (without an orchestrator, the fixed plan: no directives).
    #[serde(default)]
    pub plan: Plan,
    /// The registry variables.
    pub variables: Vec<VariableInfo>,
    /// Reward-component trajectories of the chosen branch.
    pub trajectories: Vec<ComponentTrajectory>,
    /// Metrics of the chosen branch.
    pub metrics: Vec<TaskMetrics>,
    /// The reward used last stage.
    pub previous_script: Option<String>,
    /// Previous round's dialogue of this role.
    #[serde(default)]
    pub dialogue: Vec<Turn>,
}

/// Curriculum analyst context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurriculumAnalystContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// The orchestrator's curriculum objective.
    pub objective: String,
    /// The stage's whole plan (without an orchestrator, the fixed plan: no directives).
    #[serde(default)]
    pub plan: Plan,
    /// SR / CR / TOR per task of the chosen branch.
    pub metrics: Vec<TaskMetrics>,
    /// The curriculum used last stage.
    pub previous_curriculum: Vec<TaskWeight>,
    /// Previous round's dialogue of this role.
    #[serde(default)]
    pub dialogue: Vec<Turn>,
}

/// Reward generator context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardGeneratorContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// The registry variables (the only ones a script may read).
    pub variables: Vec<VariableInfo>,
    /// The reward analyst's blueprint.
    pub analysis: RewardAnalysis,
    /// The stage's plan, whose reward changes the reward must carry out.
    #[serde(default)]
    pub plan: Plan,
    /// Reward-component trajectories of the chosen branch.
    pub trajectories: Vec<ComponentTrajectory>,
    /// Metrics of the chosen branch.
    pub metrics: Vec<TaskMetrics>,
    /// The reward used last stage.
    pub previous_script: Option<String>,
    /// Previous round's dialogue of this role.
    #[serde(default)]
    pub dialogue: Vec<Turn>,
}

/// Curriculum generator context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurriculumGeneratorContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// The curriculum analyst's assessment.
    pub analysis: CurriculumAnalysis,
    /// The stage's plan, whose pace and focus tasks the curriculum must carry out.
    #[serde(default)]
    pub plan: Plan,
    /// SR / CR / TOR per task of the chosen branch.
    pub metrics: Vec<TaskMetrics>,
    /// The parent's target test, one row per target task (empty without one).
    #[serde(default)]
    pub target: Vec<TaskMetrics>,
    /// The curriculum used last stage.
    pub previous_curriculum: Vec<TaskWeight>,
    /// Previous round's dialogue of this role.
    #[serde(default)]
    pub dialogue: Vec<Turn>,
}

/// Summary numbers of one test clip (what the heuristic scorer reads instead of pixels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipInfo {
    /// Branch tested.
    pub branch: u32,
    /// Task tested (written by name).
    #[serde(with = "crate::tasks::task_name")]
    pub task: Task,
    /// How the episode ended (written by name: `success`, `collision`, `off_road`,
    /// `timeout`).
    #[serde(with = "crate::tasks::outcome_name")]
    pub outcome: Outcome,
    /// Episode length in steps.
    pub steps: u32,
    /// Mean speed over the limit (speed ratio).
    pub mean_speed_ratio: f64,
    /// Smallest time to collision seen, s.
    pub min_ttc: f64,
    /// Mean absolute jerk, m/s^3.
    pub mean_abs_jerk: f64,
    /// Lane changes made.
    pub lane_changes: u32,
    /// Fraction of the route completed.
    pub progress_ratio: f64,
    /// What the clip shows beyond the outcome (computed from its recorded steps).
    #[serde(default)]
    pub behaviour: BehaviourSummary,
}

/// Scorer context: one clip (its frames go as images).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScorerContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// The clip's summary numbers.
    pub clip: ClipInfo,
    /// The clip's behaviour summary as sentences (what the prompt shows).
    #[serde(default)]
    pub behaviour_text: String,
}

/// One branch as the reflection agent reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchReport {
    /// Branch id (the number the reflection answers with).
    pub branch: u32,
    /// Test metrics (on the hardest task of its curriculum).
    pub metrics: TaskMetrics,
    /// Target-test metrics, one row per target task: the same episodes for every branch
    /// of the stage (empty when the run has no target test).
    #[serde(default)]
    pub target: Vec<TaskMetrics>,
    /// Mean behaviour score over its N_S clips.
    pub mean_score: Option<f64>,
    /// The target test's outcomes, one letter per episode in play order (`S` success,
    /// `C` collision, `O` off-road, `T` timeout; see `ogr_sim::Outcome::letter`): the
    /// same episodes for every branch of the stage, so two branches compare episode by
    /// episode. Empty when the run has no target test.
    #[serde(default)]
    pub target_outcomes: String,
    /// Each scored clip's outcome and behaviour score, in clip order.
    #[serde(default)]
    pub clip_scores: Vec<ClipScore>,
    /// The branch's reward components.
    pub components: Vec<String>,
    /// The branch's curriculum.
    pub curriculum: Vec<TaskWeight>,
}

/// One scored clip as the reflection weighs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipScore {
    /// How the clip's episode ended (written by name).
    #[serde(with = "crate::tasks::outcome_name")]
    pub outcome: Outcome,
    /// The scoring agent's behaviour score, 0–10.
    pub score: f64,
}

/// Reflection agent context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReflectorContext {
    /// The scenario.
    pub scenario: ScenarioInfo,
    /// The stage.
    pub stage: u32,
    /// Every branch of the stage.
    pub branches: Vec<BranchReport>,
}

// ---- parsed outputs (also read by later roles' contexts) ----

/// The orchestrator's plan: the contract of a stage. The objectives say it in words;
/// the diagnosis, the reward changes, the pace and the focus tasks are what the
/// analysts and generators act on. A plan without directives (the fixed plan of the
/// methods without an orchestrator) leaves each analyst to its own reading.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Plan {
    /// Reward generation objective g^(r).
    pub reward_objective: String,
    /// Curriculum generation objective g^(c).
    pub curriculum_objective: String,
    /// The failure the plan addresses (e.g. "collisions during lane changes in dense
    /// traffic").
    #[serde(default)]
    pub diagnosis: String,
    /// Reward terms to strengthen (factor > 1) or weaken (factor < 1).
    #[serde(default)]
    pub reward_changes: Vec<TermChange>,
    /// The curriculum's pace.
    #[serde(default)]
    pub pace: Option<Verdict>,
    /// Tasks the curriculum must give a share.
    #[serde(default)]
    pub focus_tasks: Vec<String>,
}

impl Plan {
    /// Whether the plan directs the analysts (any change, pace or focus task).
    pub fn directs(&self) -> bool {
        !self.reward_changes.is_empty() || self.pace.is_some() || !self.focus_tasks.is_empty()
    }

    /// The factor the plan sets on reward term `term`, if it names it.
    pub fn factor(&self, term: &str) -> Option<f64> {
        self.reward_changes
            .iter()
            .find(|c| c.term == term)
            .map(|c| c.factor)
    }
}

/// One reward change of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TermChange {
    /// The reward term (component name).
    pub term: String,
    /// Its emphasis relative to now: > 1 stronger, < 1 weaker (0.25..=4).
    pub factor: f64,
}

/// One reward term of the analyst's blueprint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TermSpec {
    /// Component name (identifier).
    pub name: String,
    /// What it rewards or penalises.
    pub meaning: String,
    /// "dense" (every step) or "terminal" (end of episode).
    pub kind: String,
    /// Intended per-step value range.
    pub range: [f64; 2],
    /// Relative emphasis (1 = as before; >1 stronger; <1 weaker).
    pub emphasis: f64,
}

/// The reward analyst's blueprint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardAnalysis {
    /// What the trajectories show.
    pub diagnosis: String,
    /// The terms the next reward should have.
    pub terms: Vec<TermSpec>,
    /// How the blueprint serves the plan (empty without plan directives).
    #[serde(default)]
    pub serves_plan: String,
}

/// The curriculum analyst's verdict on difficulty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Harder tasks next.
    Advance,
    /// Same difficulty.
    Hold,
    /// Easier tasks next.
    Retreat,
}

/// The curriculum analyst's assessment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurriculumAnalysis {
    /// What the metrics show.
    pub assessment: String,
    /// Harder, same or easier.
    pub verdict: Verdict,
    /// Tasks the next curriculum should weight most.
    pub focus_tasks: Vec<String>,
    /// How the verdict and focus serve the plan (empty without plan directives).
    #[serde(default)]
    pub serves_plan: String,
}
