//! Templates: every role renders, overrides replace, broken overrides are reported.

use super::fixtures::*;
use crate::context::*;
use crate::parse::code_blocks;
use crate::prompts::Prompts;
use crate::vlm::Role;
use ogr_sim::Scenario;

#[test]
fn every_role_renders_with_its_context_block() {
    let p = Prompts::embedded();
    let ctx = reward_analyst(
        Scenario::Intersection,
        vec![metrics("low/left", 0.5, 0.2, 0.3)],
    );
    let r = p.render(Role::RewardAnalyst, &ctx).unwrap();
    assert!(r.system.contains("reward analysis agent"));
    assert!(r.user.contains("unsignalized"));
    assert!(
        r.user.contains("`min_ttc` (float, s, 0..10): "),
        "{}",
        r.user
    );
    assert!(r.user.contains("low/left: SR 0.5, CR 0.2, TOR 0.3"));
    let blocks = code_blocks(&r.user).unwrap();
    let data = blocks
        .iter()
        .find(|b| b.tag == "context")
        .expect("context block");
    let back: RewardAnalystContext = serde_json::from_str(&data.body).unwrap();
    assert_eq!(back, ctx);

    let plan = OrchestratorContext {
        components: vec![],

        clips: vec![],
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        history: vec![],
        dialogue: vec![],
    };
    assert!(p
        .render(Role::Orchestrator, &plan)
        .unwrap()
        .user
        .contains("first stage"));
}

#[test]
fn overrides_replace_and_broken_ones_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("scorer.j2"),
        "{% block system %}S{% endblock %}{% block user %}clip {{ clip.task }}{% endblock %}",
    )
    .unwrap();
    let p = Prompts::with_overrides(dir.path()).unwrap();
    let clip = ClipInfo {
        branch: 0,
        task: "low/mode0".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name("success").unwrap(),
        steps: 1,
        mean_speed_ratio: 1.0,
        min_ttc: 1.0,
        mean_abs_jerk: 0.0,
        lane_changes: 0,
        progress_ratio: 1.0,
        behaviour: Default::default(),
    };
    let r = p
        .render(
            Role::Scorer,
            &ScorerContext {
                behaviour_text: String::new(),
                scenario: scenario(Scenario::Overtaking),
                stage: 1,
                clip,
            },
        )
        .unwrap();
    assert_eq!(
        (r.system.as_str(), r.user.as_str()),
        ("S", "clip low/mode0\n")
    );

    std::fs::write(
        dir.path().join("reflector.j2"),
        "{% block system %}x{% endblock %}{% block user %}{{ nope.field }}{% endblock %}",
    )
    .unwrap();
    let p = Prompts::with_overrides(dir.path()).unwrap();
    let e = p
        .render(
            Role::Reflector,
            &ReflectorContext {
                scenario: scenario(Scenario::Overtaking),
                stage: 1,
                branches: vec![],
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("reflector.j2"), "{e}");

    std::fs::write(
        dir.path().join("reflector.j2"),
        "{% block system %}x{% endblock %}{% block user %}{% if %}{% endblock %}",
    )
    .unwrap();
    let e = Prompts::with_overrides(dir.path()).unwrap_err();
    assert!(e.to_string().contains("reflector.j2"), "{e}");
    std::fs::write(dir.path().join("reflector.j2"), "no blocks").unwrap();
    assert!(Prompts::with_overrides(dir.path())
        .unwrap_err()
        .to_string()
        .contains("block system"));
}
