//! Context builders over a real memory file, and one heuristic stage on top of them.

use super::fixtures::registry;
use crate::memory::{BranchId, ClipRecord, EpisodeSummary, Memory};
use crate::run_view::{load_frames, RunView};
use ogr_agents::agents::{AcceptAll, Agents, Call};
use ogr_agents::backend::Heuristic;
use ogr_agents::context::{variables_of, ScenarioInfo};
use ogr_agents::prompts::Prompts;
use ogr_sandbox::Limits;
use ogr_sim::Scenario;

#[test]
fn a_stage_built_from_memory_reads_the_parent_branch() {
    let dir = tempfile::tempdir().unwrap();
    let m = Memory::open(&dir.path().join("run.db")).unwrap();
    let run = m.start_run("t", "overtaking", 3, "{}").unwrap();
    let registry = registry();
    let view = RunView::new(
        &m,
        run,
        ScenarioInfo::with_default_text(Scenario::Overtaking),
        variables_of(&registry),
    );
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);

    // Stage 1: nothing known yet.
    assert_eq!(view.parent(1).unwrap(), None);
    let ctx = view.orchestrator(1).unwrap();
    assert!(ctx.history.is_empty() && ctx.dialogue.is_empty());
    let plan = agents
        .orchestrate(&ctx, ogr_sim::Scenario::Overtaking, Call::text(1, 0, 0))
        .unwrap();
    m.record_exchanges(run, &plan.exchanges, None).unwrap();
    m.record_plan(
        run,
        1,
        &plan.value.reward_objective,
        &plan.value.curriculum_objective,
    )
    .unwrap();
    let ra = view.reward_analyst(1, &plan.value).unwrap();
    assert!(ra.trajectories.is_empty() && ra.previous_script.is_none());
    let analysis = agents
        .analyse_reward(&ra, Call::text(1, 0, 0))
        .unwrap()
        .value;
    for b in 0..2 {
        let r = agents
            .generate_reward(
                &view.reward_generator(1, b, &analysis, &plan.value).unwrap(),
                &registry,
                &Limits::default(),
                &AcceptAll,
                Call::text(1, b, b as u64),
            )
            .unwrap();
        m.record_reward(run, 1, b, &r.value).unwrap();
        let ca = agents
            .analyse_curriculum(
                &view.curriculum_analyst(1, &plan.value).unwrap(),
                Scenario::Overtaking,
                Call::text(1, b, 0),
            )
            .unwrap()
            .value;
        let c = agents
            .generate_curriculum(
                &view.curriculum_generator(1, b, &ca, &plan.value).unwrap(),
                Scenario::Overtaking,
                Call::text(1, b, b as u64),
            )
            .unwrap()
            .value;
        m.record_curriculum(run, 1, b, 0, &c).unwrap();
        // Branch 1 crashes a lot; branch 0 does fine.
        for i in 0..20 {
            let outcome = if b == 1 && i % 2 == 0 {
                "collision"
            } else {
                "success"
            };
            let comps: Vec<(String, f64)> = r
                .value
                .components
                .iter()
                .map(|n| {
                    (
                        n.clone(),
                        if n == "leader_safety" && outcome == "collision" {
                            -20.0
                        } else {
                            1.0
                        },
                    )
                })
                .collect();
            let e = EpisodeSummary {
                stage: 1,
                branch: b,
                episode: i,
                task: "empty/mode0".into(),
                outcome: outcome.into(),
                ret: 0.0,
                length: 50,
                components: comps,
            };
            m.record_episode(run, &e).unwrap();
        }
        let metrics = m.task_metrics(run, 1, b, None).unwrap().remove(0);
        m.record_evaluation(run, 1, b, &metrics, Some(if b == 0 { 7.0 } else { 3.0 }))
            .unwrap();
    }
    let frame = dir.path().join("f0.png");
    std::fs::write(&frame, [0x89, b'P', b'N', b'G']).unwrap();
    let frames = vec![
        frame.display().to_string(),
        dir.path().join("gone.png").display().to_string(),
    ];
    m.record_clip(
        run,
        &ClipRecord {
            stage: 1,
            branch: 1,
            task: "empty/mode0".parse().unwrap(),
            outcome: ogr_sim::Outcome::Collision,
            path: "c.gif".into(),
            frames,
        },
    )
    .unwrap();

    let refl = view.reflector(1, &[0, 1]).unwrap();
    assert_eq!(refl.branches[1].metrics.collision_rate, 0.5);
    assert_eq!(refl.branches[0].mean_score, Some(7.0));
    assert!(refl.branches[0]
        .components
        .contains(&"leader_safety".to_string()));
    let choice = agents.reflect(&refl, Call::text(1, 0, 0)).unwrap().value;
    assert_eq!(choice.chosen, 0, "the safe branch");
    // Pretend the reflection preferred the crashing branch, to see the next stage read it.
    m.record_choice(run, 1, 1).unwrap();

    // Stage 2 reads branch 1 of stage 1.
    assert_eq!(
        view.parent(2).unwrap(),
        Some(BranchId {
            stage: 1,
            branch: 1
        })
    );
    let o = view.orchestrator(2).unwrap();
    assert_eq!(o.history.len(), 1);
    assert_eq!(o.history[0].mean_score, Some(3.0));
    assert_eq!(o.dialogue.len(), 1, "the previous plan's exchange");
    let ra = view.reward_analyst(2, &Default::default()).unwrap();
    let safety = ra
        .trajectories
        .iter()
        .find(|t| t.name == "leader_safety")
        .unwrap();
    assert_eq!((safety.min, safety.max, safety.mean), (-20.0, 1.0, -9.5));
    assert_eq!(ra.previous_script, m.reward_script(run, 1, 1).unwrap());
    assert_eq!(ra.metrics[0].collision_rate, 0.5);
    let ca = view.curriculum_analyst(2, &Default::default()).unwrap();
    assert_eq!(ca.previous_curriculum, m.curriculum(run, 1, 1).unwrap());
    let paths = view.attempt_frames(2, 4).unwrap();
    assert_eq!(paths.len(), 2);
    let (images, missing) = load_frames(&paths);
    assert_eq!((images.len(), missing.len()), (1, 1));
    assert!(missing[0].contains("gone.png"));

    // The reward analyst now sees the collisions and asks for more safety.
    let a2 = agents
        .analyse_reward(&ra, Call::text(2, 0, 0))
        .unwrap()
        .value;
    let e = |a: &ogr_agents::context::RewardAnalysis, n: &str| {
        a.terms.iter().find(|t| t.name == n).unwrap().emphasis
    };
    assert!(
        e(&a2, "leader_safety") > 1.5 * e(&analysis, "leader_safety"),
        "{a2:?}"
    );
}

/// A stage that keeps the policy it started from (its pick did worse on the target
/// test) still hands its attempt on: the next stage trains the kept policy but plans
/// from what the stage tried, so the curriculum moves on instead of repeating.
#[test]
fn a_stage_that_kept_its_policy_hands_its_attempt_to_the_next_plan() {
    let dir = tempfile::tempdir().unwrap();
    let m = Memory::open(&dir.path().join("run.db")).unwrap();
    let run = m.start_run("t", "overtaking", 3, "{}").unwrap();
    let view = RunView::new(
        &m,
        run,
        ScenarioInfo::with_default_text(Scenario::Overtaking),
        variables_of(&registry()),
    );
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    let curriculum = |tasks: &[&str]| ogr_agents::tasks::Curriculum {
        tasks: tasks
            .iter()
            .map(|t| ogr_agents::tasks::TaskWeight {
                task: t.parse().unwrap(),
                weight: 1.0 / tasks.len() as f64,
            })
            .collect(),
    };
    let mastered = |task: &str| ogr_agents::tasks::TaskMetrics {
        task: task.parse().unwrap(),
        episodes: 20,
        success_rate: 0.95,
        collision_rate: 0.05,
        timeout_rate: 0.0,
        off_road_rate: 0.0,
        mean_return: 10.0,
    };
    // Stage 1 trained on the empty road and handed its branch 0 on. Only the choice is
    // recorded, as in a file from before picks were: the chosen branch is the attempt.
    m.record_plan(run, 1, "r1", "c1").unwrap();
    m.record_curriculum(run, 1, 0, 0, &curriculum(&["empty/mode0"]))
        .unwrap();
    m.record_evaluation(run, 1, 0, &mastered("empty/mode0"), Some(5.0))
        .unwrap();
    m.record_choice(run, 1, 0).unwrap();
    // Stage 2 advanced to low density; the reflection picked branch 1, but the policy
    // stage 2 started from did better on the target test and was kept.
    m.record_plan(run, 2, "r2", "c2").unwrap();
    for b in 0..2 {
        m.record_curriculum(run, 2, b, 0, &curriculum(&["empty/mode0", "low/mode0"]))
            .unwrap();
        m.record_evaluation(run, 2, b, &mastered("low/mode0"), Some(4.0))
            .unwrap();
    }
    m.record_pick(run, 2, 1).unwrap();

    let stage1 = BranchId {
        stage: 1,
        branch: 0,
    };
    let stage2 = BranchId {
        stage: 2,
        branch: 1,
    };
    assert_eq!(view.parent(3).unwrap(), Some(stage1), "the policy trained");
    assert_eq!(
        view.attempt(3).unwrap(),
        Some(stage2),
        "what is planned from"
    );
    assert_eq!(
        view.attempt(2).unwrap(),
        Some(stage1),
        "no pick: the choice"
    );

    let o = view.orchestrator(3).unwrap();
    assert_eq!(o.history.len(), 2, "the kept stage is in the history");
    let last = &o.history[1];
    assert_eq!((last.chosen_branch, last.picked_branch), (None, Some(1)));
    assert_eq!(last.curriculum, m.curriculum(run, 2, 1).unwrap());
    let plan = agents
        .orchestrate(&o, Scenario::Overtaking, Call::text(3, 0, 0))
        .unwrap();
    assert_eq!(
        plan.value.pace,
        Some(ogr_agents::context::Verdict::Advance),
        "the attempt mastered its own tasks: {:?}",
        plan.value
    );
    assert!(
        plan.exchanges[0]
            .reply
            .as_ref()
            .is_ok_and(|r| r.text.contains("was kept")),
        "the plan says the stage kept its policy"
    );

    let ca = view.curriculum_analyst(3, &plan.value).unwrap();
    assert_eq!(ca.previous_curriculum, m.curriculum(run, 2, 1).unwrap());
    let analysis = agents
        .analyse_curriculum(&ca, Scenario::Overtaking, Call::text(3, 0, 0))
        .unwrap()
        .value;
    let next = agents
        .generate_curriculum(
            &view
                .curriculum_generator(3, 0, &analysis, &plan.value)
                .unwrap(),
            Scenario::Overtaking,
            Call::text(3, 0, 0),
        )
        .unwrap()
        .value;
    assert!(
        next.tasks
            .iter()
            .any(|w| !w.task.to_string().starts_with("empty")
                && !w.task.to_string().starts_with("low")),
        "the curriculum moves past what stage 2 tried: {next:?}"
    );
    // The reward analyst refines the attempt's reward (none recorded here) and reads
    // its metrics, not the kept stage-1 policy's.
    let ra = view.reward_analyst(3, &plan.value).unwrap();
    assert_eq!(ra.metrics, m.task_metrics(run, 2, 1, None).unwrap());
}
