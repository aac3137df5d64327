//! A sample context for each role and one heuristic round on it: what
//! `ogr agents demo --role <role>` shows (the rendered prompt and the reply).

use crate::agents::{AcceptAll, Agents, Call};
use crate::backend::heuristic::core_names;
use crate::behaviour::{BehaviourSummary, LaneChange};
use crate::context::*;
use crate::prompts::{PromptError, Prompts};
use crate::tasks::{Scope, TaskMetrics, TaskWeight};
use crate::vlm::{Role, Vlm};
use ogr_sandbox::{Limits, Registry};
use ogr_sim::scenario::{Density, SpeedMode, TaskMode};
use ogr_sim::{Outcome, Scenario, Task};

/// What a demo round produced.
#[derive(Debug, Clone)]
pub struct DemoRound {
    /// System text sent.
    pub system: String,
    /// User prompt sent.
    pub user: String,
    /// The backend's raw reply (last attempt).
    pub reply: String,
    /// The parsed output as pretty JSON, or the error.
    pub parsed: Result<String, String>,
}

/// The task of `density` at speed mode `mode`.
fn speed(density: Density, mode: SpeedMode) -> Scope {
    Scope::Task(ogr_sim::Task {
        density,
        mode: TaskMode::Speed(mode),
    })
}

fn sample_metrics() -> Vec<TaskMetrics> {
    vec![
        TaskMetrics {
            task: speed(Density::Low, SpeedMode::Mode0),
            episodes: 60,
            success_rate: 0.72,
            collision_rate: 0.18,
            timeout_rate: 0.07,
            off_road_rate: 0.03,
            mean_return: 14.2,
        },
        TaskMetrics {
            task: speed(Density::Low, SpeedMode::Mode1),
            episodes: 40,
            success_rate: 0.45,
            collision_rate: 0.35,
            timeout_rate: 0.15,
            off_road_rate: 0.05,
            mean_return: 6.1,
        },
    ]
}

fn sample_trajectories() -> Vec<ComponentTrajectory> {
    let c = |name: &str, mean: f64, min: f64, max: f64| ComponentTrajectory {
        name: name.into(),
        mean,
        min,
        max,
        episodes: 100,
        trend: vec![mean * 0.6, mean * 0.9, mean],
    };
    vec![
        c("progress", 48.0, 5.0, 80.0),
        c("speed", 21.0, 2.0, 35.0),
        c("safety", -14.0, -42.0, -1.5),
        c("lane_keeping", -3.1, -9.0, -0.4),
        c("terminal", 1.9, -10.0, 10.0),
    ]
}

fn sample_curriculum() -> Vec<TaskWeight> {
    vec![
        TaskWeight {
            task: Task {
                density: Density::Low,
                mode: TaskMode::Speed(SpeedMode::Mode0),
            },
            weight: 0.6,
        },
        TaskWeight {
            task: Task {
                density: Density::Low,
                mode: TaskMode::Speed(SpeedMode::Mode1),
            },
            weight: 0.4,
        },
    ]
}

/// Runs `role` once on a sample overtaking context (stage 2, after a stage with some
/// collisions) through `vlm`.
pub fn run(
    role: Role,
    vlm: &dyn Vlm,
    prompts: &Prompts,
    registry: &Registry,
    seed: u64,
) -> Result<DemoRound, PromptError> {
    let agents = Agents::new(vlm, prompts);
    let s = Scenario::Overtaking;
    let call = Call::text(2, 0, seed);
    let variables = variables_of(registry);
    let analysis = RewardAnalysis {
        diagnosis: "Collisions are the main failure: safety and headway get more weight.".into(),
        terms: core_names()
            .map(|n| TermSpec {
                name: n.to_string(),
                meaning: String::new(),
                kind: "dense".into(),
                range: [-1.0, 1.0],
                emphasis: if n == "safety" { 2.0 } else { 1.0 },
            })
            .collect(),
        serves_plan: String::new(),
    };
    let plan = sample_plan();
    macro_rules! round {
        ($ctx:expr, $answer:expr) => {{
            let ctx = $ctx;
            let rendered = prompts.render(role, &ctx)?;
            let (reply, parsed) = match $answer(&ctx) {
                Ok(a) => {
                    let a: crate::agents::Answer<_> = a;
                    let reply = a
                        .exchanges
                        .last()
                        .and_then(|x| x.reply.as_ref().ok())
                        .map(|r| r.text.clone())
                        .unwrap_or_default();
                    (reply, Ok(format!("{:#?}", a.value)))
                }
                Err(e) => {
                    let e: crate::agents::AgentError = e;
                    let reply = e
                        .exchanges
                        .last()
                        .and_then(|x| x.reply.as_ref().ok())
                        .map(|r| r.text.clone())
                        .unwrap_or_default();
                    (reply, Err(e.to_string()))
                }
            };
            Ok(DemoRound {
                system: rendered.system,
                user: rendered.user,
                reply,
                parsed,
            })
        }};
    }
    match role {
        Role::Orchestrator => round!(
            OrchestratorContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                history: vec![StageRecord {
                    stage: 1,
                    chosen_branch: Some(0),
                    picked_branch: Some(0),
                    reward_objective: "Learn basic driving.".into(),
                    curriculum_objective: "Start on the easiest tasks.".into(),
                    curriculum: sample_curriculum(),
                    metrics: sample_metrics(),
                    mean_score: Some(5.5),
                }],
                components: sample_trajectories(),
                clips: vec![sample_clip()],
                dialogue: vec![],
            },
            |c| agents.orchestrate(c, s, call)
        ),
        Role::RewardAnalyst => round!(
            RewardAnalystContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                objective: plan.reward_objective.clone(),
                plan: plan.clone(),
                variables,
                trajectories: sample_trajectories(),
                metrics: sample_metrics(),
                previous_script: None,
                dialogue: vec![]
            },
            |c| agents.analyse_reward(c, call)
        ),
        Role::CurriculumAnalyst => round!(
            CurriculumAnalystContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                objective: plan.curriculum_objective.clone(),
                plan: plan.clone(),
                metrics: sample_metrics(),
                previous_curriculum: sample_curriculum(),
                dialogue: vec![]
            },
            |c| agents.analyse_curriculum(c, s, call)
        ),
        Role::RewardGenerator => round!(
            RewardGeneratorContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                variables,
                analysis,
                plan: plan.clone(),
                trajectories: sample_trajectories(),
                metrics: sample_metrics(),
                previous_script: None,
                dialogue: vec![]
            },
            |c| agents.generate_reward(c, registry, &Limits::default(), &AcceptAll, call)
        ),
        Role::CurriculumGenerator => round!(
            CurriculumGeneratorContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                analysis: CurriculumAnalysis {
                    assessment: "Still learning low density.".into(),
                    verdict: Verdict::Hold,
                    focus_tasks: vec!["low/mode1".into()],
                    serves_plan: String::new(),
                },
                plan: plan.clone(),
                metrics: sample_metrics(),
                target: vec![],
                previous_curriculum: sample_curriculum(),
                dialogue: vec![]
            },
            |c| agents.generate_curriculum(c, s, call)
        ),
        Role::Scorer => round!(
            ScorerContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                behaviour_text: sample_clip().behaviour.describe(),
                clip: sample_clip(),
            },
            |c| agents.score(c, call)
        ),
        Role::Reflector => round!(
            ReflectorContext {
                scenario: ScenarioInfo::with_default_text(s),
                stage: 2,
                branches: (0..3)
                    .map(|b| BranchReport {
                        branch: b,
                        metrics: TaskMetrics {
                            task: speed(Density::Low, SpeedMode::Mode1),
                            episodes: 20,
                            success_rate: 0.5 + 0.1 * b as f64,
                            collision_rate: 0.3 - 0.05 * b as f64 * b as f64,
                            timeout_rate: 0.1,
                            off_road_rate: 0.0,
                            mean_return: 10.0
                        },
                        target: SpeedMode::ALL
                            .iter()
                            .enumerate()
                            .map(|(k, &m)| TaskMetrics {
                                task: speed(Density::High, m),
                                episodes: 10,
                                success_rate: 0.6 - 0.2 * k as f64 + 0.1 * b as f64,
                                collision_rate: 0.3 + 0.1 * k as f64 - 0.05 * b as f64,
                                timeout_rate: 0.1,
                                off_road_rate: 0.0,
                                mean_return: 0.0
                            })
                            .collect(),
                        mean_score: Some(4.0 + b as f64 * 0.5),
                        // Ten episodes per target task, as the rates above say.
                        target_outcomes: (0..3)
                            .map(|k| {
                                let sr = ((0.6 - 0.2 * k as f64 + 0.1 * b as f64) * 10.0).round()
                                    as usize;
                                let cr = ((0.3 + 0.1 * k as f64 - 0.05 * b as f64) * 10.0).round()
                                    as usize;
                                format!(
                                    "{}{}{}",
                                    "S".repeat(sr),
                                    "C".repeat(cr),
                                    "T".repeat(10 - sr - cr)
                                )
                            })
                            .collect(),
                        clip_scores: vec![
                            ClipScore {
                                outcome: Outcome::Collision,
                                score: 1.0 + 0.5 * b as f64
                            },
                            ClipScore {
                                outcome: Outcome::Success,
                                score: 7.0 + 0.5 * b as f64
                            },
                        ],
                        components: vec!["progress".into(), "safety".into()],
                        curriculum: sample_curriculum()
                    })
                    .collect()
            },
            |c| agents.reflect(c, call)
        ),
    }
}

/// A plan of the kind the orchestrator writes after collisions in lane changes.
fn sample_plan() -> Plan {
    Plan {
        reward_objective: "Address collisions during lane changes: strengthen gap_acceptance ×2."
            .into(),
        curriculum_objective: "Hold the difficulty and give low/mode1 its share.".into(),
        diagnosis: "collisions during lane changes in low traffic".into(),
        reward_changes: vec![TermChange {
            term: "gap_acceptance".into(),
            factor: 2.0,
        }],
        pace: Some(Verdict::Hold),
        focus_tasks: vec!["low/mode1".into()],
    }
}

/// A successful clip with one lane change and a short near miss.
fn sample_clip() -> ClipInfo {
    ClipInfo {
        branch: 0,
        task: Task {
            density: Density::Low,
            mode: TaskMode::Speed(SpeedMode::Mode1),
        },
        outcome: Outcome::Success,
        steps: 412,
        mean_speed_ratio: 0.83,
        min_ttc: 1.2,
        mean_abs_jerk: 1.7,
        lane_changes: 1,
        progress_ratio: 1.0,
        behaviour: BehaviourSummary {
            duration: 41.2,
            near_miss_seconds: 0.8,
            min_front_gap: 6.5,
            mean_speed_vs_leader: 1.9,
            hesitation_seconds: 0.0,
            lane_changes: vec![LaneChange {
                t: 12.3,
                rear_gap: 14.0,
                rear_closing: 1.2,
                front_gap: 35.0,
                reversal: false,
            }],
            collision_cause: None,
            frames: Vec::new(),
        },
    }
}
