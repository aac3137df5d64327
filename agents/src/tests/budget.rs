//! The prompt budget: cuts in their stated order, each one shrinking the context, and
//! a prompt that fits whenever the cuts can make it fit.

use super::fixtures::{metrics, reward_generator, trajectories};
use crate::agents::Agents;
use crate::backend::Heuristic;
use crate::budget::{Budgeted, Cut, PerRole, CUT_ORDER, SHORT_REPLY};
use crate::context::{RewardAnalysis, StageRecord, Turn};
use crate::prompts::Prompts;
use crate::vlm::Role;
use ogr_sim::Scenario;

fn analysis() -> RewardAnalysis {
    RewardAnalysis {
        diagnosis: "Progress is slow.".into(),
        terms: vec![],
        serves_plan: String::new(),
    }
}

fn turn(n: usize) -> Turn {
    Turn {
        prompt: format!("earlier prompt {n}"),
        reply: "x".repeat(5000),
    }
}

#[test]
fn cuts_come_in_the_stated_order_and_each_one_shrinks_the_context() {
    let mut ctx = reward_generator(Scenario::Overtaking, analysis(), vec![]);
    ctx.dialogue = vec![turn(1), turn(2), turn(3)];
    ctx.trajectories = trajectories();
    let size = |c: &crate::context::RewardGeneratorContext| serde_json::to_string(c).unwrap().len();
    let mut made = Vec::new();
    let mut last = size(&ctx);
    while let Some(cut) = ctx.cut_next() {
        assert!(size(&ctx) < last, "{cut:?} shrank nothing");
        last = size(&ctx);
        made.push(cut);
        assert!(made.len() < 20, "the cuts end: {made:?}");
    }
    assert_eq!(
        made,
        [
            Cut::OlderTurns,
            Cut::OlderTurns,
            Cut::ShortenLastReply,
            Cut::LastTurn,
            Cut::Trends
        ]
    );
    assert!(ctx.dialogue.is_empty() && ctx.trajectories.iter().all(|t| t.trend.is_empty()));
    assert_eq!(CUT_ORDER[0], Cut::OlderTurns);
    // The orchestrator's history goes oldest first and keeps the latest stage.
    let mut o = crate::context::OrchestratorContext {
        scenario: super::fixtures::scenario(Scenario::Overtaking),
        stage: 4,
        history: (1..=3)
            .map(|stage| StageRecord {
                stage,
                chosen_branch: Some(0),
                picked_branch: Some(0),
                reward_objective: String::new(),
                curriculum_objective: String::new(),
                curriculum: vec![],
                metrics: vec![metrics("low/mode1", 0.5, 0.2, 0.3)],
                mean_score: None,
            })
            .collect(),
        components: vec![],
        clips: vec![],
        dialogue: vec![],
    };
    assert_eq!(o.cut_next(), Some(Cut::OldestHistory));
    assert_eq!(o.cut_next(), Some(Cut::OldestHistory));
    assert_eq!(o.cut_next(), None);
    assert_eq!(o.history[0].stage, 3);
}

#[test]
fn a_prompt_is_cut_to_its_roles_budget_and_left_whole_under_it() {
    let prompts = Prompts::embedded();
    let mut agents = Agents::new(&Heuristic, &prompts);
    let mut ctx = reward_generator(Scenario::Overtaking, analysis(), vec![]);
    ctx.dialogue = vec![turn(1), turn(2)];
    let (_, whole) = agents.fit(Role::RewardGenerator, &ctx).unwrap();
    assert_eq!(
        whole.dialogue.len(),
        2,
        "under the default budget nothing is cut"
    );
    let (bare, _) = agents
        .fit(
            Role::RewardGenerator,
            &reward_generator(Scenario::Overtaking, analysis(), vec![]),
        )
        .unwrap();
    let floor = bare.system.len() + bare.user.len();
    agents.settings.prompt_chars = PerRole {
        default: usize::MAX,
        roles: [(Role::RewardGenerator, floor + SHORT_REPLY + 200)].into(),
    };
    let (rendered, cut) = agents.fit(Role::RewardGenerator, &ctx).unwrap();
    assert_eq!(cut.dialogue.len(), 1, "the older exchange went first");
    assert!(cut.dialogue[0].reply.contains("left out"));
    let size =
        rendered.system.len() + rendered.user.len() + crate::budget::dialogue_chars(&cut.dialogue);
    assert!(size <= floor + SHORT_REPLY + 200, "{size}");
    assert!(
        !rendered.user.contains("earlier prompt"),
        "the dialogue is not in the data block"
    );
}

#[test]
fn what_the_prompt_shows_whole_is_not_repeated_in_its_data_block() {
    let prompts = Prompts::embedded();
    let mut ctx = reward_generator(Scenario::Overtaking, analysis(), vec![]);
    ctx.previous_script = Some("fn reward(obs) {\n    #{ progress: obs.progress_step }\n}".into());
    ctx.dialogue = vec![turn(1)];
    let user = prompts.render(Role::RewardGenerator, &ctx).unwrap().user;
    assert_eq!(
        user.matches("progress: obs.progress_step").count(),
        1,
        "{user}"
    );
    let data = user.split("```json context").nth(1).unwrap();
    assert!(!data.contains("previous_script") && !data.contains("dialogue"));
    // The heuristic still reads the context it needs from the block.
    let back: crate::context::RewardGeneratorContext =
        serde_json::from_str(data.trim().trim_end_matches('`').trim()).unwrap();
    assert_eq!(back.variables, ctx.variables);
}
