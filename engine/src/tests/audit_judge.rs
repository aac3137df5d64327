//! The outcome-ordering audit as the reward generator's judge: the embedded generator's
//! rewards pass it over a spread of stage histories, and a reward where crashing pays
//! goes back to the model with the numbers until the rounds run out.

use super::fixtures::registry;
use crate::audit::{AuditJudge, Library};
use crate::baselines::EXPERT_REWARD;
use crate::train_config::Target;
use ogr_agents::agents::{AcceptAll, AgentErrorKind, Agents, Call, RewardJudge};
use ogr_agents::backend::Heuristic;
use ogr_agents::context::{
    variables_of, ComponentTrajectory, RewardAnalystContext, RewardGeneratorContext, ScenarioInfo,
};
use ogr_agents::prompts::Prompts;
use ogr_agents::scripted::Scripted;
use ogr_agents::tasks::TaskMetrics;
use ogr_sandbox::{Limits, RewardProgram, ScriptSource};
use ogr_sim::env::Controller;

fn metrics(task: &str, sr: f64, cr: f64, tor: f64) -> TaskMetrics {
    TaskMetrics {
        task: task.parse().unwrap(),
        episodes: 50,
        success_rate: sr,
        collision_rate: cr,
        timeout_rate: tor,
        off_road_rate: (1.0 - sr - cr - tor).max(0.0),
        mean_return: 0.0,
    }
}

/// Stage histories that pull the analyst in different directions: crashing, stalling,
/// leaving the road, doing well, and a first stage with nothing known.
fn histories() -> Vec<Vec<TaskMetrics>> {
    vec![
        vec![],
        vec![metrics("high/mode0", 0.3, 0.65, 0.05)],
        vec![metrics("high/mode0", 0.2, 0.05, 0.75)],
        vec![metrics("medium/mode0", 0.5, 0.05, 0.05)],
        vec![
            metrics("low/mode0", 0.95, 0.05, 0.0),
            metrics("high/mode0", 0.7, 0.2, 0.1),
        ],
    ]
}

#[test]
fn every_embedded_reward_passes_the_audit() {
    let registry = registry();
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    for name in ["overtaking", "merging", "intersection-left"] {
        let target = Target::parse(name).unwrap();
        let library = Library::cached(&target, Controller::PurePursuit).unwrap();
        let scenario = ScenarioInfo::with_default_text(target.scenario);
        for (h, history) in histories().into_iter().enumerate() {
            let trajectories = if history.is_empty() {
                vec![]
            } else {
                vec![ComponentTrajectory {
                    name: "collision".into(),
                    mean: -20.0,
                    min: -45.0,
                    max: 0.0,
                    episodes: 50,
                    trend: vec![-25.0, -15.0],
                }]
            };
            let ra = RewardAnalystContext {
                plan: Default::default(),
                scenario: scenario.clone(),
                stage: 1 + h as u32,
                objective: "drive safely to the goal".into(),
                variables: variables_of(&registry),
                trajectories: trajectories.clone(),
                metrics: history.clone(),
                previous_script: None,
                dialogue: vec![],
            };
            let analysis = agents
                .analyse_reward(&ra, Call::text(1 + h as u32, 0, h as u64))
                .unwrap()
                .value;
            for sample in 0..4u32 {
                let ctx = RewardGeneratorContext {
                    plan: Default::default(),
                    scenario: scenario.clone(),
                    stage: 1 + h as u32,
                    variables: variables_of(&registry),
                    analysis: analysis.clone(),
                    trajectories: trajectories.clone(),
                    metrics: history.clone(),
                    previous_script: None,
                    dialogue: vec![],
                };
                let r = agents
                    .generate_reward(
                        &ctx,
                        &registry,
                        &Limits::default(),
                        &AcceptAll,
                        Call::text(1 + h as u32, sample, 31 * sample as u64 + 7),
                    )
                    .unwrap();
                let mut p = RewardProgram::compile(
                    &ScriptSource::rhai("generated.rhai", &r.value.script),
                    &registry,
                    &Limits::default(),
                )
                .unwrap();
                let judge = AuditJudge::new(&registry, library.clone()).unwrap();
                if let Err(rejection) = judge.judge(&mut p) {
                    panic!(
                        "{name}, history {h}, sample {sample}:\n{}\n{}",
                        rejection.problem, r.value.script
                    );
                }
            }
        }
    }
}

/// The first expert reward: a collision's -10 against ~150 of progress.
const CRASH_PAYS: &str = "```rhai\nfn reward(obs) {\n    #{\n        progress: clamp(obs.progress_step / 2.0, -1.0, 1.0),\n        collision: if obs.collision { -10.0 } else { 0.0 },\n        terminal: if obs.success { 10.0 } else if obs.timeout { -5.0 } else { 0.0 },\n    }\n}\n```";

fn generator_context() -> RewardGeneratorContext {
    let registry = registry();
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    let ra = RewardAnalystContext {
        plan: Default::default(),
        scenario: ScenarioInfo::with_default_text(ogr_sim::Scenario::Overtaking),
        stage: 1,
        objective: "drive safely".into(),
        variables: variables_of(&registry),
        trajectories: vec![],
        metrics: vec![],
        previous_script: None,
        dialogue: vec![],
    };
    let analysis = agents
        .analyse_reward(&ra, Call::text(1, 0, 0))
        .unwrap()
        .value;
    RewardGeneratorContext {
        plan: Default::default(),
        scenario: ra.scenario,
        stage: 1,
        variables: ra.variables,
        analysis,
        trajectories: vec![],
        metrics: vec![],
        previous_script: None,
        dialogue: vec![],
    }
}

/// The reward generator behind `vlm`, judged by the audit on overtaking.
fn generate_audited(
    vlm: &Scripted,
) -> Result<
    ogr_agents::agents::Answer<ogr_agents::agents::GeneratedReward>,
    ogr_agents::agents::AgentError,
> {
    let registry = registry();
    let library = Library::cached(
        &Target::parse("overtaking").unwrap(),
        Controller::PurePursuit,
    )
    .unwrap();
    let judge = AuditJudge::new(&registry, library).unwrap();
    let prompts = Prompts::embedded();
    Agents::new(vlm, &prompts).generate_reward(
        &generator_context(),
        &registry,
        &Limits::default(),
        &judge,
        Call::text(1, 0, 0),
    )
}

#[test]
fn a_reward_where_crashing_pays_goes_back_with_the_numbers_and_its_fix_is_used() {
    let expert = format!("```rhai\n{EXPERT_REWARD}\n```");
    let vlm = Scripted::new(&[CRASH_PAYS, &expert]);
    let out = generate_audited(&vlm).expect("the second reply passes");
    assert_eq!(out.exchanges.len(), 2);
    assert!(
        out.value.script.contains("route_length"),
        "the expert reward is kept"
    );
    let problem = out.exchanges[0].problem.as_deref().unwrap();
    assert!(problem.contains("order: WRONG"), "{problem}");
    let seen = vlm.seen.lock().unwrap();
    let repair = seen[1].messages.last().unwrap().text();
    assert!(
        repair.contains("reference episodes") && repair.contains("collision"),
        "the repair message carries the audit: {repair}"
    );
}

#[test]
fn a_reward_that_stays_wrong_is_rejected_after_the_rounds() {
    let vlm = Scripted::new(&[CRASH_PAYS; 8]);
    let rounds = ogr_agents::agents::AgentSettings::default().repair_rounds;
    let e = generate_audited(&vlm).expect_err("never ordered");
    match &e.kind {
        AgentErrorKind::Rejected { attempts, problem } => {
            assert_eq!(*attempts as usize, rounds as usize + 1);
            assert!(problem.contains("order: WRONG"), "{problem}");
        }
        other => panic!("expected a rejection, got {other:?}"),
    }
    assert_eq!(
        e.exchanges.len(),
        rounds as usize + 1,
        "every round is kept for memory"
    );
}
