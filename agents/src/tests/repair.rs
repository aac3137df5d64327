//! The parse-and-repair loop, driven by a scripted test double.

use super::fixtures::*;
use crate::agents::{AcceptAll, AgentErrorKind, AgentSettings, Agents, Call};
use crate::context::{RewardAnalysis, TermSpec};
use crate::prompts::Prompts;
use crate::vlm::{Role, Speaker};
use ogr_sandbox::Limits;
use ogr_sim::Scenario;

fn ctx() -> crate::context::RewardGeneratorContext {
    let analysis = RewardAnalysis {
        serves_plan: String::new(),
        diagnosis: "start".into(),
        terms: vec![TermSpec {
            name: "progress".into(),
            meaning: "m".into(),
            kind: "dense".into(),
            range: [-1.0, 1.0],
            emphasis: 1.0,
        }],
    };
    reward_generator(Scenario::Overtaking, analysis, vec![])
}

const BROKEN: &str = "```rhai\nfn reward(obs) {\n    #{ progress: obs.progress_step * }\n}\n```";
const GOOD: &str =
    "```rhai\nfn reward(obs) {\n    #{ progress: obs.progress_step, time: -0.01 }\n}\n```";
const MISSING: &str = "```rhai\n// @var lateral_accel: float [m/s^2] lateral acceleration\nfn reward(obs) {\n    #{ progress: obs.progress_step, comfort: -abs(obs.lateral_accel) }\n}\n```";

#[test]
fn a_compile_error_goes_back_with_the_caret_excerpt_and_the_fix_is_used() {
    let prompts = Prompts::embedded();
    let vlm = Scripted::new(&[BROKEN, GOOD]);
    let a = Agents::new(&vlm, &prompts);
    let out = a
        .generate_reward(
            &ctx(),
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 2, 9),
        )
        .expect("repaired");
    assert_eq!(out.value.components, ["progress", "time"]);
    assert_eq!(out.exchanges.len(), 2);
    assert!(out.exchanges[0]
        .problem
        .as_deref()
        .unwrap()
        .contains("does not compile"));
    let seen = vlm.seen.lock().unwrap();
    assert_eq!(seen[1].key.attempt, 1);
    assert_eq!(seen[1].key.branch, 2);
    let last = seen[1].messages.last().unwrap();
    assert_eq!(last.role, Speaker::User);
    assert!(
        last.text().contains('^'),
        "the caret excerpt is sent back: {}",
        last.text()
    );
    assert_eq!(
        seen[1].messages[seen[1].messages.len() - 2].role,
        Speaker::Assistant
    );
}

#[test]
fn repair_rounds_are_bounded_and_the_failure_is_typed() {
    let prompts = Prompts::embedded();
    let vlm = Scripted::new(&[BROKEN, BROKEN, BROKEN, GOOD]);
    let a = Agents::new(&vlm, &prompts);
    let err = a
        .generate_reward(
            &ctx(),
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0),
        )
        .unwrap_err();
    assert_eq!(err.role, Role::RewardGenerator);
    assert!(
        matches!(err.kind, AgentErrorKind::Unusable { attempts: 3, .. }),
        "{err}"
    );
    assert_eq!(err.exchanges.len(), 3, "1 try + 2 repair rounds");

    let vlm = Scripted::new(&[BROKEN, GOOD]);
    let a = Agents {
        vlm: &vlm,
        prompts: &prompts,
        settings: AgentSettings {
            repair_rounds: 0,
            ..Default::default()
        },
    };
    assert!(a
        .generate_reward(
            &ctx(),
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0)
        )
        .is_err());
}

#[test]
fn missing_variables_become_review_drafts_and_one_request_to_do_without() {
    let prompts = Prompts::embedded();
    let vlm = Scripted::new(&[MISSING, GOOD]);
    let a = Agents::new(&vlm, &prompts);
    let out = a
        .generate_reward(
            &ctx(),
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0),
        )
        .expect("done without");
    assert_eq!(out.value.reviews.len(), 1);
    let d = &out.value.reviews[0];
    assert_eq!(d.variable, "lateral_accel");
    assert_eq!(d.proposal.unit.as_deref(), Some("m/s^2"));
    assert!(
        d.read.as_ref().is_some_and(|r| r.pos.line == 3),
        "{:?}",
        d.read
    );
    let text = vlm.seen.lock().unwrap()[1].last_user_text();
    assert!(
        text.contains("lateral_accel") && text.contains("without them"),
        "{text}"
    );

    // Asking for missing variables twice is not repaired again.
    let vlm = Scripted::new(&[MISSING, MISSING, GOOD]);
    let a = Agents::new(&vlm, &prompts);
    let err = a
        .generate_reward(
            &ctx(),
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0),
        )
        .unwrap_err();
    assert_eq!(err.exchanges.len(), 2);
}

#[test]
fn structured_roles_repair_bad_json_and_reject_out_of_range_choices() {
    let prompts = Prompts::embedded();
    let ctx = crate::context::ReflectorContext {
        scenario: scenario(Scenario::Merging),
        stage: 1,
        branches: vec![],
    };
    let vlm = Scripted::new(&[
        "{\"chosen\": 5, \"reasons\": []}",
        "```json\n{\"chosen\": 0, \"reasons\": [\"ok\"]}\n```",
        "{\"chosen\": 0, \"reasons\": []}",
    ]);
    let a = Agents::new(&vlm, &prompts);
    // With no branches even 0 is not offered: every answer fails.
    let err = a.reflect(&ctx, Call::text(1, 0, 0)).unwrap_err();
    assert!(err.to_string().contains("was not offered"), "{err}");

    // Branch 1 failed: the survivors are 0 and 2. An answer with the position of branch
    // 2 among them (1) names a branch not offered: the repair round lists the valid ids,
    // and the id then given is the branch chosen.
    let report = |b: u32| crate::context::BranchReport {
        branch: b,
        metrics: metrics("low/mode0", 0.5, 0.2, 0.3),
        target: vec![],
        mean_score: None,
        target_outcomes: String::new(),
        clip_scores: vec![],
        components: vec![],
        curriculum: vec![],
    };
    let ctx = crate::context::ReflectorContext {
        scenario: scenario(Scenario::Merging),
        stage: 1,
        branches: vec![report(0), report(2)],
    };
    let vlm = Scripted::new(&[
        "{\"chosen\": 1, \"reasons\": []}",
        "{\"chosen\": 2, \"reasons\": [\"ok\"], \"why\": \"it is safest\"}",
    ]);
    let a = Agents::new(&vlm, &prompts);
    let r = a.reflect(&ctx, Call::text(1, 0, 0)).expect("repaired");
    assert_eq!(r.value.chosen, 2);
    assert_eq!(r.value.why, "it is safest");
    assert_eq!(r.exchanges.len(), 2);
    let repair = vlm.seen.lock().unwrap()[1].last_user_text();
    assert!(
        repair.contains("branch 1 was not offered") && repair.contains("ids 0, 2"),
        "{repair}"
    );
    let prompt = &vlm.seen.lock().unwrap()[0].last_user_text();
    assert!(
        prompt.contains("branch 0") && prompt.contains("branch 2"),
        "{prompt}"
    );

    let vlm = Scripted::new(&[
        "{\"score\": \"great\"}",
        "{\"score\": 8, \"reasons\": [\"fine\"]}",
    ]);
    let a = Agents::new(&vlm, &prompts);
    let clip = crate::context::ClipInfo {
        branch: 0,
        task: "low/mode0".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name("success").unwrap(),
        steps: 10,
        mean_speed_ratio: 1.0,
        min_ttc: 9.0,
        mean_abs_jerk: 0.0,
        lane_changes: 0,
        progress_ratio: 1.0,
        behaviour: Default::default(),
    };
    let sctx = crate::context::ScorerContext {
        behaviour_text: String::new(),
        scenario: scenario(Scenario::Merging),
        stage: 1,
        clip,
    };
    let png = vec![vec![0x89, b'P', b'N', b'G']];
    let out = a
        .score(
            &sctx,
            Call {
                key: crate::vlm::CallKey {
                    stage: 1,
                    branch: 0,
                    attempt: 0,
                    item: 0,
                },
                seed: 0,
                images: &png,
            },
        )
        .unwrap();
    assert_eq!(out.value.score, 8.0);
    let seen = vlm.seen.lock().unwrap();
    assert_eq!(
        seen[0].image_count(),
        1,
        "the clip frame goes as an image part"
    );
    assert!(
        seen[1].last_user_text().contains("expected shape"),
        "{}",
        seen[1].last_user_text()
    );
}

#[test]
fn the_heuristic_does_without_a_variable_the_registry_turns_out_to_lack() {
    // The prompt lists min_ttc, but the registry the sandbox checks against has lost it:
    // the first script reads it, the generator is told, and it writes one without.
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
    )
    .unwrap();
    let start = text.find("name = \"min_ttc\"").unwrap();
    let block_start = text[..start].rfind("[[variable]]").unwrap();
    let block_end = start + text[start..].find("[[variable]]").unwrap();
    let reduced = format!("{}{}", &text[..block_start], &text[block_end..]);
    let small =
        ogr_sandbox::Registry::parse(&reduced, "reduced.toml", &crate::glue::sim_catalogue())
            .unwrap();
    assert!(small.index_of("min_ttc").is_none());

    let prompts = Prompts::embedded();
    let a = Agents::new(&crate::backend::Heuristic, &prompts);
    let analysis = a
        .analyse_reward(
            &reward_analyst(Scenario::Intersection, vec![]),
            Call::text(1, 0, 0),
        )
        .unwrap()
        .value;
    let ctx = reward_generator(Scenario::Intersection, analysis, vec![]);
    let out = a
        .generate_reward(
            &ctx,
            &small,
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 4),
        )
        .expect("done without");
    assert_eq!(out.exchanges.len(), 2, "one do-without round");
    assert!(out.exchanges[0]
        .problem
        .as_deref()
        .unwrap()
        .contains("min_ttc"));
    assert!(!out.value.reads.contains(&"min_ttc".to_string()));
    assert!(
        !out.value.components.contains(&"yielding".to_string()),
        "yielding needs min_ttc"
    );
    assert!(
        out.value.components.contains(&"leader_safety".to_string()),
        "the leader's time to collision does not need min_ttc: {}",
        out.value.script
    );
    assert_eq!(
        out.value
            .reviews
            .iter()
            .map(|d| d.variable.as_str())
            .collect::<Vec<_>>(),
        ["min_ttc"]
    );
}
