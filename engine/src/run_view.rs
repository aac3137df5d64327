//! Context builders: each role's context assembled from the memory store, as the stage
//! loop needs it before calling the role. The "parent" of a stage is the branch whose
//! policy it trains: the one chosen in the latest earlier stage that handed one on. The
//! "attempt" is the branch the reflection picked in the latest earlier stage — the
//! parent's stage, or a later one that kept the policy it started from because the
//! pick did worse on the target test. The attempt's metrics, component trajectories,
//! reward, curriculum and clips are what the next round reads, so a stage that keeps
//! its policy still moves the plan on from what it tried (otherwise the next stage
//! would read the same parent, write the same plan and repeat the same advance).
//!
//! Memory carries summaries: a role's previous exchange comes back with its answer (the
//! reply's fenced blocks), but an earlier prompt that held a whole context is replaced
//! by one line ([`remembered`]): what it carried that still matters (the reward used,
//! its metrics and trajectories, the analysts' conclusions) is in the new prompt's own
//! context, so prompts never nest inside each other.

use crate::memory::{BranchId, ClipRecord, Memory, MemoryError, RunId};
use crate::seeds::CallItem;
use ogr_agents::context::*;
use ogr_agents::parse::Score;
use ogr_agents::prompts::CONTEXT_TAG;
use ogr_agents::tasks::{Scope, TaskMetrics, TaskWeight};
use ogr_agents::Role;

/// A read-only view of one run for building contexts.
#[derive(Debug)]
pub struct RunView<'a> {
    /// The store.
    pub memory: &'a Memory,
    /// The run.
    pub run: RunId,
    /// The scenario as the agents see it.
    pub scenario: ScenarioInfo,
    /// The registry variables (from [`variables_of`]).
    pub variables: Vec<VariableInfo>,
    /// Episodes counted for trajectories and training metrics (latest first).
    pub recent_episodes: u32,
    /// Windows of the component trend.
    pub trend_windows: usize,
}

/// What the next round reads of the latest attempt.
#[derive(Debug, Default)]
struct AttemptData {
    trajectories: Vec<ComponentTrajectory>,
    metrics: Vec<TaskMetrics>,
    target: Vec<TaskMetrics>,
    script: Option<String>,
    curriculum: Vec<TaskWeight>,
}

impl<'a> RunView<'a> {
    /// A view with 200 recent episodes and a 5-window trend.
    pub fn new(
        memory: &'a Memory,
        run: RunId,
        scenario: ScenarioInfo,
        variables: Vec<VariableInfo>,
    ) -> Self {
        Self {
            memory,
            run,
            scenario,
            variables,
            recent_episodes: 200,
            trend_windows: 5,
        }
    }

    /// The chosen branch of the latest stage before `stage`.
    pub fn parent(&self, stage: u32) -> Result<Option<BranchId>, MemoryError> {
        self.memory.parent_of(self.run, stage)
    }

    /// The branch picked in the latest earlier stage (see the module doc).
    pub fn attempt(&self, stage: u32) -> Result<Option<BranchId>, MemoryError> {
        self.memory.attempt_before(self.run, stage)
    }

    fn attempt_data(&self, stage: u32) -> Result<AttemptData, MemoryError> {
        let Some(p) = self.attempt(stage)? else {
            return Ok(AttemptData::default());
        };
        let m = self.memory;
        Ok(AttemptData {
            trajectories: m.component_trajectories(
                self.run,
                p.stage,
                p.branch,
                self.recent_episodes,
                self.trend_windows,
            )?,
            metrics: m.task_metrics(self.run, p.stage, p.branch, Some(self.recent_episodes))?,
            target: m.target_test(self.run, p.stage, Some(p.branch))?,
            script: m.reward_script(self.run, p.stage, p.branch)?,
            curriculum: m.curriculum(self.run, p.stage, p.branch)?,
        })
    }

    /// The orchestrator's context for `stage`: every earlier stage that picked a branch,
    /// the latest attempt's reward components and clips (with their behaviour summaries), and its
    /// previous dialogue.
    pub fn orchestrator(&self, stage: u32) -> Result<OrchestratorContext, MemoryError> {
        let history = self
            .memory
            .stage_history(self.run)?
            .into_iter()
            .filter(|s| s.stage < stage && s.picked_branch.is_some())
            .collect();
        let AttemptData { trajectories, .. } = self.attempt_data(stage)?;
        Ok(OrchestratorContext {
            scenario: self.scenario.clone(),
            stage,
            history,
            components: trajectories,
            clips: self.attempt_clips(stage)?,
            dialogue: remembered(self.memory.previous_dialogue(
                self.run,
                Role::Orchestrator,
                stage,
                0,
            )?),
        })
    }

    /// The reward analyst's context: the stage's plan and the attempt's data.
    pub fn reward_analyst(
        &self,
        stage: u32,
        plan: &Plan,
    ) -> Result<RewardAnalystContext, MemoryError> {
        let AttemptData {
            trajectories,
            metrics,
            script: previous_script,
            ..
        } = self.attempt_data(stage)?;
        Ok(RewardAnalystContext {
            scenario: self.scenario.clone(),
            stage,
            objective: plan.reward_objective.clone(),
            plan: plan.clone(),
            variables: self.variables.clone(),
            trajectories,
            metrics,
            previous_script,
            dialogue: remembered(self.memory.previous_dialogue(
                self.run,
                Role::RewardAnalyst,
                stage,
                0,
            )?),
        })
    }

    /// The curriculum analyst's context: the stage's plan and the attempt's data.
    pub fn curriculum_analyst(
        &self,
        stage: u32,
        plan: &Plan,
    ) -> Result<CurriculumAnalystContext, MemoryError> {
        let AttemptData {
            metrics,
            curriculum: previous_curriculum,
            ..
        } = self.attempt_data(stage)?;
        Ok(CurriculumAnalystContext {
            scenario: self.scenario.clone(),
            stage,
            objective: plan.curriculum_objective.clone(),
            plan: plan.clone(),
            metrics,
            previous_curriculum,
            dialogue: remembered(self.memory.previous_dialogue(
                self.run,
                Role::CurriculumAnalyst,
                stage,
                0,
            )?),
        })
    }

    /// The reward generator's context for one branch: the analysis and the plan it
    /// carries out.
    pub fn reward_generator(
        &self,
        stage: u32,
        branch: u32,
        analysis: &RewardAnalysis,
        plan: &Plan,
    ) -> Result<RewardGeneratorContext, MemoryError> {
        let AttemptData {
            trajectories,
            metrics,
            script: previous_script,
            ..
        } = self.attempt_data(stage)?;
        Ok(RewardGeneratorContext {
            scenario: self.scenario.clone(),
            stage,
            variables: self.variables.clone(),
            analysis: analysis.clone(),
            plan: plan.clone(),
            trajectories,
            metrics,
            previous_script,
            dialogue: remembered(self.memory.previous_dialogue(
                self.run,
                Role::RewardGenerator,
                stage,
                branch,
            )?),
        })
    }

    /// The curriculum generator's context for one branch: the analysis and the plan it
    /// carries out.
    pub fn curriculum_generator(
        &self,
        stage: u32,
        branch: u32,
        analysis: &CurriculumAnalysis,
        plan: &Plan,
    ) -> Result<CurriculumGeneratorContext, MemoryError> {
        let AttemptData {
            metrics,
            target,
            curriculum: previous_curriculum,
            ..
        } = self.attempt_data(stage)?;
        Ok(CurriculumGeneratorContext {
            scenario: self.scenario.clone(),
            stage,
            analysis: analysis.clone(),
            plan: plan.clone(),
            metrics,
            target,
            previous_curriculum,
            dialogue: remembered(self.memory.previous_dialogue(
                self.run,
                Role::CurriculumGenerator,
                stage,
                branch,
            )?),
        })
    }

    /// The reflection agent's context: each branch's latest test result, target test
    /// (with its outcomes episode by episode), mean score and scored clips, reward
    /// components and curriculum.
    pub fn reflector(&self, stage: u32, branches: &[u32]) -> Result<ReflectorContext, MemoryError> {
        let m = self.memory;
        let mut reports = Vec::new();
        for &b in branches {
            let (metrics, mean_score) = m.evaluations(self.run, stage, b)?.pop().unwrap_or((
                TaskMetrics {
                    task: Scope::Untested,
                    episodes: 0,
                    success_rate: 0.0,
                    collision_rate: 0.0,
                    timeout_rate: 0.0,
                    off_road_rate: 0.0,
                    mean_return: 0.0,
                },
                None,
            ));
            let clip_scores = scored_clips(m, self.run, stage, b)?
                .into_iter()
                .filter_map(|(c, s)| {
                    Some(ClipScore {
                        outcome: c.outcome,
                        score: s?.score,
                    })
                })
                .collect();
            reports.push(BranchReport {
                branch: b,
                metrics,
                mean_score,
                target_outcomes: m.target_outcomes(self.run, stage, Some(b))?,
                clip_scores,
                target: m.target_test(self.run, stage, Some(b))?,
                components: m.reward_components(self.run, stage, b)?,
                curriculum: m.curriculum(self.run, stage, b)?,
            });
        }
        Ok(ReflectorContext {
            scenario: self.scenario.clone(),
            stage,
            branches: reports,
        })
    }

    /// The attempt's test clips with their behaviour summaries (read from beside each
    /// clip's GIF; a clip whose summary file is missing or unreadable is left out).
    pub fn attempt_clips(&self, stage: u32) -> Result<Vec<ClipInfo>, MemoryError> {
        let Some(p) = self.attempt(stage)? else {
            return Ok(Vec::new());
        };
        Ok(self
            .memory
            .clips(self.run, p.stage, p.branch)?
            .iter()
            .filter_map(|c| read_clip_summary(std::path::Path::new(&c.path)))
            .collect())
    }

    /// Up to `max` sampled frame paths of the attempt's test clips (empty on the first
    /// stage: text only until the first feedback loop).
    pub fn attempt_frames(&self, stage: u32, max: usize) -> Result<Vec<String>, MemoryError> {
        match self.attempt(stage)? {
            Some(p) => self.memory.sampled_frames(self.run, p.stage, p.branch, max),
            None => Ok(Vec::new()),
        }
    }
}

/// The previous round's dialogue as memory: each prompt that carried a whole context
/// block (the round's first prompt) becomes one line, and each reply keeps its answer —
/// its fenced blocks (the script, the JSON) — without the prose around it. Repair
/// requests stay as they were.
pub fn remembered(turns: Vec<Turn>) -> Vec<Turn> {
    let block = format!("```json {CONTEXT_TAG}");
    turns
        .into_iter()
        .map(|t| Turn {
            prompt: if t.prompt.contains(&block) {
                format!(
                    "(The previous round's request, {} characters, is not repeated: what it carried that still matters — the reward used, its metrics and component trajectories, the analysts' conclusions — is in this round's prompt.)",
                    t.prompt.len()
                )
            } else {
                t.prompt
            },
            reply: answer_blocks(&t.reply).unwrap_or(t.reply),
        })
        .collect()
}

/// A reply's fenced blocks alone, when it has any and prose besides.
fn answer_blocks(reply: &str) -> Option<String> {
    let blocks = ogr_agents::parse::code_blocks(reply).ok()?;
    if blocks.is_empty() {
        return None;
    }
    let mut out = String::from("(My answer's blocks; the reasoning around them is left out.)\n");
    for b in &blocks {
        let info = format!("{} {}", b.lang, b.tag);
        out.push_str(&format!("```{}\n{}\n```\n", info.trim(), b.body.trim_end()));
    }
    (out.len() < reply.len()).then_some(out)
}

/// Reads PNG frames from disk for a call's images; a frame that cannot be read is
/// left out and named in the second list.
pub fn load_frames(paths: &[String]) -> (Vec<Vec<u8>>, Vec<String>) {
    let mut ok = Vec::new();
    let mut missing = Vec::new();
    for p in paths {
        match std::fs::read(p) {
            Ok(bytes) => ok.push(bytes),
            Err(e) => missing.push(format!("{p}: {e}")),
        }
    }
    (ok, missing)
}

/// Where a clip's summary numbers and behaviour summary are kept: beside its GIF, with
/// the extension `json`.
pub fn clip_summary_path(gif: &std::path::Path) -> std::path::PathBuf {
    gif.with_extension("json")
}

/// The summary kept beside the clip `gif`, if it is there and reads.
pub fn read_clip_summary(gif: &std::path::Path) -> Option<ClipInfo> {
    let text = std::fs::read_to_string(clip_summary_path(gif)).ok()?;
    serde_json::from_str(&text).ok()
}

/// A branch's clips of `stage`, in recording order, each with the scoring agent's
/// score (None: not scored, or the answer did not parse).
pub fn scored_clips(
    memory: &Memory,
    run: RunId,
    stage: u32,
    branch: u32,
) -> Result<Vec<(ClipRecord, Option<Score>)>, MemoryError> {
    let answers = memory.parsed_answers(run, stage, Role::Scorer)?;
    Ok(memory
        .clips(run, stage, branch)?
        .into_iter()
        .enumerate()
        .map(|(k, c)| {
            let item = CallItem::Score(k as u32).number();
            let score = answers
                .iter()
                .rev()
                .find(|(b, i, _)| *b == branch && *i == item)
                .and_then(|(_, _, v)| serde_json::from_value(v.clone()).ok());
            (c, score)
        })
        .collect())
}
