//! Issue 17 in the agents: the plan is the contract the analysts and generators follow
//! (and without it the two sides can pull apart), the scorer judges behaviour beyond
//! the outcome, and the reflection's rule lets the score break ties within the noise.

use super::fixtures::*;
use crate::agents::{AcceptAll, AgentSettings, Agents, Call};
use crate::backend::Heuristic;
use crate::behaviour::{BehaviourSummary, CollisionCause, LaneChange};
use crate::branch_choice;
use crate::context::*;
use crate::prompts::Prompts;
use crate::tasks::{TaskMetrics, TaskWeight};
use ogr_sandbox::Limits;
use ogr_sim::Scenario;

fn agents(prompts: &Prompts) -> Agents<'_> {
    Agents {
        vlm: &Heuristic,
        prompts,
        settings: AgentSettings {
            temperature: 0.0,
            ..AgentSettings::default()
        },
    }
}

fn plan(changes: &[(&str, f64)], pace: Verdict, focus: &[&str]) -> Plan {
    Plan {
        reward_objective: "r".into(),
        curriculum_objective: "c".into(),
        diagnosis: "a test diagnosis".into(),
        reward_changes: changes
            .iter()
            .map(|(t, f)| TermChange {
                term: (*t).into(),
                factor: *f,
            })
            .collect(),
        pace: Some(pace),
        focus_tasks: focus.iter().map(|t| (*t).to_string()).collect(),
    }
}

fn value(c: &[(String, f64)], name: &str) -> f64 {
    c.iter().find(|(n, _)| n == name).map_or(0.0, |(_, v)| *v)
}

#[test]
fn the_plan_changes_what_the_generators_write() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let registry = registry();
    let analysis = a
        .analyse_reward(
            &reward_analyst(
                Scenario::Overtaking,
                vec![metrics("low/mode1", 0.5, 0.3, 0.2)],
            ),
            Call::text(2, 0, 1),
        )
        .expect("analysis")
        .value;
    // Same context, two plans: one against tailgating, one against dawdling.
    let safety = plan(
        &[("leader_safety", 3.0), ("speed", 0.5)],
        Verdict::Hold,
        &[],
    );
    let pace = plan(
        &[("speed", 3.0), ("leader_safety", 0.5)],
        Verdict::Hold,
        &[],
    );
    let generate = |terms: &RewardAnalysis, p: &Plan| {
        let mut ctx = reward_generator(Scenario::Overtaking, terms.clone(), vec![]);
        ctx.plan = p.clone();
        a.generate_reward(
            &ctx,
            &registry,
            &Limits::default(),
            &AcceptAll,
            Call::text(2, 0, 5),
        )
        .expect("reward")
        .value
    };
    let script = |p: &Plan| generate(&analysis, p).script;
    let (s_safety, s_pace) = (script(&safety), script(&pace));
    assert_ne!(s_safety, s_pace);
    // Closing fast on the leader, well below the limit: both terms bite.
    let frame = [
        ("front_gap", 6.0),
        ("front_rel_speed", -6.0),
        ("leader_ttc", 1.0),
        ("speed_ratio", 0.3),
        ("ego_speed", 6.0),
    ];
    let (c_safety, c_pace) = (
        component_values(&s_safety, &frame),
        component_values(&s_pace, &frame),
    );
    let ratio = |c: &[(String, f64)]| value(c, "leader_safety") / value(c, "speed");
    assert!(
        ratio(&c_safety) > 4.0 * ratio(&c_pace),
        "safety plan {c_safety:?} / pace plan {c_pace:?}"
    );
    // A term the plan names that the blueprint lacks joins the reward.
    let lane = plan(&[("lane_change", 2.0)], Verdict::Hold, &[]);
    let mut thin = analysis.clone();
    thin.terms.retain(|t| t.name != "lane_change");
    let r = generate(&thin, &lane);
    assert!(
        r.components.iter().any(|c| c == "lane_change"),
        "{:?}",
        r.components
    );

    // Curricula: the plan's pace and focus tasks decide.
    let canalysis = CurriculumAnalysis {
        assessment: "a".into(),
        verdict: Verdict::Hold,
        focus_tasks: vec![],
        serves_plan: String::new(),
    };
    let curriculum = |p: &Plan| {
        let ctx = CurriculumGeneratorContext {
            scenario: scenario(Scenario::Overtaking),
            stage: 3,
            analysis: canalysis.clone(),
            plan: p.clone(),
            metrics: vec![metrics("low/mode1", 0.9, 0.05, 0.05)],
            target: vec![],
            previous_curriculum: vec![TaskWeight {
                task: "low/mode1".parse().unwrap(),
                weight: 1.0,
            }],
            dialogue: vec![],
        };
        a.generate_curriculum(&ctx, Scenario::Overtaking, Call::text(3, 0, 2))
            .expect("curriculum")
            .value
    };
    let weight = |c: &crate::tasks::Curriculum, t: &str| {
        c.tasks
            .iter()
            .find(|w| w.task.to_string() == t)
            .map_or(0.0, |w| w.weight)
    };
    let forward = curriculum(&plan(&[], Verdict::Advance, &["high/mode1", "high/mode2"]));
    let back = curriculum(&plan(&[], Verdict::Retreat, &["empty/mode0"]));
    assert_ne!(forward, back);
    assert!(weight(&forward, "high/mode1") >= 0.15, "{forward:?}");
    // A focus task two levels beyond the new level waits: one step at a time.
    assert_eq!(weight(&forward, "high/mode2"), 0.0, "{forward:?}");
    assert_eq!(weight(&back, "high/mode1"), 0.0, "{back:?}");
    assert!(weight(&back, "empty/mode0") >= 0.15, "{back:?}");
    let level = |c: &crate::tasks::Curriculum| {
        c.tasks
            .iter()
            .filter(|w| w.task.to_string() != "high/mode1" && w.task.to_string() != "empty/mode0")
            .map(|w| {
                let t: ogr_sim::Task = w.task;
                t.density.index() + t.mode.index()
            })
            .max()
            .unwrap_or(0)
    };
    assert!(level(&forward) > level(&back), "{forward:?} {back:?}");
}

/// The parent of the ablation test: it masters its curriculum's hardest task (so a
/// curriculum analyst on its own advances) while stalling elsewhere (so a reward analyst
/// on its own pushes speed and progress).
fn split_history() -> (Vec<TaskMetrics>, Vec<TaskWeight>) {
    (
        vec![
            metrics("low/mode1", 0.9, 0.05, 0.05),
            metrics("low/mode0", 0.35, 0.05, 0.6),
            metrics("medium/mode1", 0.3, 0.1, 0.6),
        ],
        vec![TaskWeight {
            task: "low/mode1".parse().unwrap(),
            weight: 1.0,
        }],
    )
}

/// The orchestrator's context for stage 2 after a stage 1 whose chosen branch had
/// `metrics`, trained on `curriculum` and showed `clips`.
fn after_stage_one(
    metrics: Vec<TaskMetrics>,
    curriculum: Vec<TaskWeight>,
    clips: Vec<ClipInfo>,
) -> OrchestratorContext {
    OrchestratorContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 2,
        history: vec![StageRecord {
            stage: 1,
            chosen_branch: Some(0),
            picked_branch: Some(0),
            reward_objective: "r".into(),
            curriculum_objective: "c".into(),
            curriculum,
            metrics,
            mean_score: Some(4.0),
        }],
        components: vec![],
        clips,
        dialogue: vec![],
    }
}

#[test]
fn without_the_orchestrator_the_analysts_pull_apart_and_with_it_they_follow_one_plan() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let (rows, curriculum) = split_history();
    let analyse = |p: Plan| {
        let mut rctx = reward_analyst(Scenario::Overtaking, rows.clone());
        rctx.plan = p.clone();
        let ra = a
            .analyse_reward(&rctx, Call::text(2, 0, 1))
            .expect("ra")
            .value;
        let cctx = CurriculumAnalystContext {
            scenario: scenario(Scenario::Overtaking),
            stage: 2,
            objective: p.curriculum_objective.clone(),
            plan: p,
            metrics: rows.clone(),
            previous_curriculum: curriculum.clone(),
            dialogue: vec![],
        };
        let ca = a
            .analyse_curriculum(&cctx, Scenario::Overtaking, Call::text(2, 0, 2))
            .expect("ca")
            .value;
        (ra, ca)
    };
    let emphasis = |ra: &RewardAnalysis, t: &str| {
        ra.terms
            .iter()
            .find(|x| x.name == t)
            .map_or(1.0, |x| x.emphasis)
    };
    // The ablation: a plan without directives. The reward side pushes speed while the
    // curriculum side advances into denser traffic.
    let (ra, ca) = analyse(Plan {
        reward_objective: "Reach the goal safely.".into(),
        curriculum_objective: "Advance as the success rate allows.".into(),
        ..Plan::default()
    });
    assert!(emphasis(&ra, "speed") > 1.3, "{ra:?}");
    assert_eq!(ca.verdict, Verdict::Advance, "{ca:?}");
    assert!(ra.serves_plan.is_empty() && ca.serves_plan.is_empty());
    // With the orchestrator: its plan from the same history, which both follow.
    let octx = after_stage_one(rows.clone(), curriculum.clone(), vec![]);
    let p = a
        .orchestrate(&octx, Scenario::Overtaking, Call::text(2, 0, 0))
        .expect("plan")
        .value;
    assert!(p.diagnosis.contains("stalling"), "{p:?}");
    // The stalling is on tasks the curriculum did not train; its own task is mastered,
    // so the plan advances.
    assert_eq!(p.pace, Some(Verdict::Advance));
    let (ra, ca) = analyse(p.clone());
    assert_eq!(Some(ca.verdict), p.pace);
    for c in &p.reward_changes {
        assert_eq!(emphasis(&ra, &c.term), c.factor, "{c:?} in {ra:?}");
    }
    for t in &p.focus_tasks {
        assert!(ca.focus_tasks.contains(t), "{t} in {ca:?}");
    }
    assert!(!ra.serves_plan.is_empty() && !ca.serves_plan.is_empty());
}

#[test]
fn the_orchestrator_reads_who_caused_the_collisions_in_the_clips() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let clip = |cause: CollisionCause| ClipInfo {
        branch: 0,
        task: "high/mode1".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name("collision").unwrap(),
        steps: 120,
        mean_speed_ratio: 0.7,
        min_ttc: 0.0,
        mean_abs_jerk: 1.0,
        lane_changes: 1,
        progress_ratio: 0.3,
        behaviour: BehaviourSummary {
            collision_cause: Some(cause),
            ..BehaviourSummary::default()
        },
    };
    let plan_for = |cause: CollisionCause| {
        let ctx = after_stage_one(
            vec![metrics("high/mode1", 0.4, 0.4, 0.2)],
            vec![],
            vec![clip(cause), clip(cause)],
        );
        a.orchestrate(&ctx, Scenario::Overtaking, Call::text(2, 0, 0))
            .expect("plan")
            .value
    };
    let cut_in = plan_for(CollisionCause::DuringLaneChange);
    let rear = plan_for(CollisionCause::RearEndedKeepingLane);
    assert!(
        cut_in.diagnosis.contains("lane changes in high traffic"),
        "{cut_in:?}"
    );
    assert_eq!(cut_in.reward_changes[0].term, "gap_acceptance");
    assert!(
        rear.reward_changes
            .iter()
            .any(|c| c.term == "speed" && c.factor > 1.0),
        "{rear:?}"
    );
    assert_eq!(cut_in.focus_tasks, vec!["high/mode1".to_string()]);
    assert_eq!(cut_in.pace, Some(Verdict::Hold));
}

/// The plan moves what decides outcomes, not only shaping: after a stage whose pick
/// collided in 40 % of its tests the collision cost in the generated reward grows with
/// that rate, after timeouts the timeout cost does; a clean stage leaves both alone.
#[test]
fn the_plan_scales_the_outcome_terms_by_the_rates_it_reads() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let registry = registry();
    let plan_after = |sr: f64, cr: f64| {
        let ctx = after_stage_one(
            vec![metrics("high/mode1", sr, cr, 1.0 - sr - cr)],
            vec![],
            vec![],
        );
        a.orchestrate(&ctx, Scenario::Overtaking, Call::text(2, 0, 0))
            .expect("plan")
            .value
    };
    let factor = |p: &Plan, t: &str| p.factor(t).unwrap_or(1.0);
    let crashing = plan_after(0.4, 0.4);
    let stalling = plan_after(0.6, 0.05);
    let clean = plan_after(1.0, 0.0);
    assert!(
        (factor(&crashing, "collision") - 1.8).abs() < 1e-9,
        "{crashing:?}"
    );
    assert!(
        (factor(&stalling, "terminal") - 1.35).abs() < 1e-9,
        "{stalling:?}"
    );
    assert!(factor(&stalling, "progress") >= 1.35, "{stalling:?}");
    assert_eq!(factor(&clean, "collision"), 1.0, "{clean:?}");
    // Carried through the analyst and the generator into the script's constants.
    let cost = |p: &Plan, frame: &[(&str, f64)], term: &str| {
        let mut rctx = reward_analyst(
            Scenario::Overtaking,
            vec![metrics("high/mode1", 0.5, 0.3, 0.2)],
        );
        rctx.plan = p.clone();
        let analysis = a
            .analyse_reward(&rctx, Call::text(2, 0, 1))
            .expect("ra")
            .value;
        let mut ctx = reward_generator(Scenario::Overtaking, analysis, vec![]);
        ctx.plan = p.clone();
        let script = a
            .generate_reward(
                &ctx,
                &registry,
                &Limits::default(),
                &AcceptAll,
                Call::text(2, 0, 5),
            )
            .expect("reward")
            .value
            .script;
        -value(&component_values(&script, frame), term)
    };
    let crash = [("collision", 1.0)];
    let timeout = [("timeout", 1.0)];
    assert!(
        cost(&crashing, &crash, "collision") >= 1.7 * cost(&clean, &crash, "collision"),
        "{} against {}",
        cost(&crashing, &crash, "collision"),
        cost(&clean, &crash, "collision")
    );
    let (t_stall, t_clean) = (
        cost(&stalling, &timeout, "terminal"),
        cost(&clean, &timeout, "terminal"),
    );
    assert!(
        t_stall > 1.3 * t_clean,
        "{t_stall} against {t_clean}: {stalling:?}"
    );
}

fn scored(a: &Agents<'_>, outcome: &str, progress: f64, b: BehaviourSummary) -> (f64, Vec<String>) {
    let clip = ClipInfo {
        branch: 0,
        task: "medium/mode1".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name(outcome).unwrap(),
        steps: 300,
        mean_speed_ratio: 0.8,
        min_ttc: if b.near_miss_seconds > 0.0 { 1.0 } else { 5.0 },
        mean_abs_jerk: 1.0,
        lane_changes: b.lane_changes.len() as u32,
        progress_ratio: progress,
        behaviour: b,
    };
    let ctx = ScorerContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 2,
        behaviour_text: clip.behaviour.describe(),
        clip,
    };
    let s = a.score(&ctx, Call::text(2, 0, 3)).expect("score").value;
    (s.score, s.reasons)
}

#[test]
fn the_scorer_judges_who_caused_a_collision_and_how_a_success_was_driven() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let change = |rear_gap: f64, reversal: bool| LaneChange {
        t: 5.0,
        rear_gap,
        rear_closing: 2.0,
        front_gap: 40.0,
        reversal,
    };
    let clean = scored(&a, "success", 1.0, BehaviourSummary::default());
    let near = scored(
        &a,
        "success",
        1.0,
        BehaviourSummary {
            near_miss_seconds: 1.5,
            ..BehaviourSummary::default()
        },
    );
    let zigzag = scored(
        &a,
        "success",
        1.0,
        BehaviourSummary {
            lane_changes: vec![change(30.0, false), change(30.0, true), change(30.0, true)],
            ..BehaviourSummary::default()
        },
    );
    let hesitant = scored(
        &a,
        "timeout",
        0.6,
        BehaviourSummary {
            hesitation_seconds: 12.0,
            ..BehaviourSummary::default()
        },
    );
    let crash = |cause: CollisionCause, gap: f64| {
        scored(
            &a,
            "collision",
            0.5,
            BehaviourSummary {
                collision_cause: Some(cause),
                lane_changes: vec![change(gap, false)],
                ..BehaviourSummary::default()
            },
        )
    };
    let rear_ended = crash(CollisionCause::RearEndedKeepingLane, 40.0);
    let cut_in = crash(CollisionCause::DuringLaneChange, 3.0);
    assert!(
        clean.0 > near.0 && near.0 > rear_ended.0,
        "{clean:?} {near:?} {rear_ended:?}"
    );
    assert!(clean.0 > zigzag.0, "{zigzag:?}");
    assert!(
        rear_ended.0 > cut_in.0 && cut_in.0 >= 0.0,
        "{rear_ended:?} {cut_in:?}"
    );
    assert!(
        cut_in.0 > 0.0,
        "a collision clip is no longer clamped to 0: {cut_in:?}"
    );
    assert!(near.1.iter().any(|r| r.contains("near misses")), "{near:?}");
    assert!(cut_in.1.iter().any(|r| r.contains("cut in")), "{cut_in:?}");
    assert!(
        hesitant.1.iter().any(|r| r.contains("held back")),
        "{hesitant:?}"
    );
    // A judge, not a dice roll: the same clip at another seed scores the same.
    assert_eq!(
        clean,
        scored(&a, "success", 1.0, BehaviourSummary::default())
    );
}

fn report(b: u32, sr: f64, cr: f64, n: u32, clips: &[(&str, f64)]) -> BranchReport {
    let mut m = metrics("high/mode1", sr, cr, 1.0 - sr - cr);
    m.episodes = n;
    let scores: Vec<f64> = clips.iter().map(|c| c.1).collect();
    BranchReport {
        branch: b,
        metrics: metrics("low/mode0", 1.0, 0.0, 0.0),
        target: vec![m],
        mean_score: (!clips.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64),
        target_outcomes: String::new(),
        clip_scores: clips
            .iter()
            .map(|(o, s)| ClipScore {
                outcome: ogr_sim::Outcome::from_name(o).unwrap(),
                score: *s,
            })
            .collect(),
        components: vec![],
        curriculum: vec![],
    }
}

#[test]
fn the_reflection_breaks_ties_within_the_noise_by_behaviour_within_the_same_outcomes() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let reflect = |branches: Vec<BranchReport>| {
        let ctx = ReflectorContext {
            scenario: scenario(Scenario::Overtaking),
            stage: 2,
            branches,
        };
        a.reflect(&ctx, Call::text(2, 0, 0))
            .expect("reflection")
            .value
    };
    // 20 episodes: SR 55 % against 50 % is within one standard error (about 0.16 on
    // the difference). Branch 3 drove better in the same outcomes (its collision and
    // its success each 1.5 above branch 0's): it wins.
    let better = [("collision", 2.5), ("success", 8.5)];
    let worse = [("collision", 1.0), ("success", 7.0)];
    let r = reflect(vec![
        report(0, 0.55, 0.2, 20, &worse),
        report(3, 0.5, 0.2, 20, &better),
    ]);
    assert_eq!(r.chosen, 3, "{r:?}");
    assert!(r.why.contains("within the same outcomes"), "{r:?}");
    // 400 episodes: the same rates are beyond the noise; merit decides.
    let r = reflect(vec![
        report(0, 0.75, 0.1, 400, &worse),
        report(3, 0.6, 0.1, 400, &better),
    ]);
    assert_eq!(r.chosen, 0, "{r:?}");
    assert!(r.why.contains("beyond the noise"), "{r:?}");
    // Scores that only echo outcomes decide nothing: branch 3's clips happen to be
    // successes and branch 0's collisions (mean 7.1 against 1.1), but within each
    // outcome neither drove better.
    let c = branch_choice::choose(&[
        report(0, 0.55, 0.2, 20, &[("collision", 1.0), ("collision", 1.2)]),
        report(3, 0.5, 0.2, 20, &[("success", 7.0), ("success", 7.2)]),
    ])
    .unwrap();
    assert_eq!((c.chosen, c.by_score), (0, false), "{c:?}");
    assert!(c.why.contains("drove no better"), "{c:?}");
    // An edge within the scores' own noise decides nothing either: 4.8 against 4.6 on
    // clips of the same outcome whose scores spread by ±1.
    let c = branch_choice::choose(&[
        report(0, 0.55, 0.2, 20, &[("success", 3.6), ("success", 5.6)]),
        report(3, 0.5, 0.2, 20, &[("success", 3.8), ("success", 5.8)]),
    ])
    .unwrap();
    assert_eq!((c.chosen, c.by_score), (0, false), "{c:?}");
    // Without scores the tie goes to the merit.
    let c = branch_choice::choose(&[report(0, 0.55, 0.2, 20, &[]), report(3, 0.5, 0.2, 20, &[])])
        .unwrap();
    assert_eq!((c.chosen, c.by_score), (0, false));
    assert_eq!(c.tied, vec![0, 3]);
    // Equal scores leave it to the merit too.
    let same = [("success", 5.0)];
    let c = branch_choice::choose(&[
        report(3, 0.5, 0.2, 20, &same),
        report(0, 0.55, 0.2, 20, &same),
    ])
    .unwrap();
    assert_eq!((c.chosen, c.by_score), (0, false));
    assert!(c.why.contains("drove no better"), "{c:?}");
}

#[test]
fn the_tie_band_is_paired_by_episode_when_the_outcomes_are_known() {
    // 36 target episodes. Branch 1 loses two episodes branch 0 wins and no other:
    // SR 100 % against 94 %. Rates alone put that beyond one standard error; episode by
    // episode, two differences in 36 are within the sampling error.
    let with = |b: u32, letters: &str| {
        let n = letters.len() as f64;
        let count = |c: char| letters.chars().filter(|&x| x == c).count() as f64 / n;
        let mut r = report(b, count('S'), count('C'), 36, &[]);
        r.target_outcomes = letters.into();
        r
    };
    let all = "S".repeat(36);
    let two_lost = format!("CC{}", "S".repeat(34));
    let c = branch_choice::choose(&[with(0, &all), with(1, &two_lost)]).unwrap();
    assert_eq!(c.tied, vec![0, 1], "{c:?}");
    assert!(c.why.contains("paired by episode"), "{c:?}");
    let mut unpaired = [with(0, &all), with(1, &two_lost)];
    for r in &mut unpaired {
        r.target_outcomes.clear();
    }
    assert_eq!(branch_choice::choose(&unpaired).unwrap().tied, vec![0]);
    // Ten episodes lost and none won back is beyond it.
    let ten_lost = format!("{}{}", "C".repeat(10), "S".repeat(26));
    let c = branch_choice::choose(&[with(0, &all), with(1, &ten_lost)]).unwrap();
    assert_eq!(c.tied, vec![0], "{c:?}");
    // Outcomes of other episodes (another length) are not paired: the rates decide.
    let c = branch_choice::choose(&[with(0, &all), with(1, "CS")]).unwrap();
    assert!(!c.why.contains("paired"), "{c:?}");
}

#[test]
fn a_curriculum_that_masters_its_own_tasks_advances_whatever_the_target_test_shows() {
    // What held every OGR lineage on the empty road for four stages: the chosen branch
    // masters its curriculum (the empty road) while the target test collides in traffic;
    // the collision rule alone says "hold", which would never reach that traffic.
    let prompts = Prompts::embedded();
    let a = agents(&prompts);
    let rows = vec![
        metrics("empty/mode1", 1.0, 0.0, 0.0),
        metrics("empty/mode0", 1.0, 0.0, 0.0),
        metrics("medium/mode1", 0.4, 0.6, 0.0),
        metrics("high/mode1", 0.3, 0.7, 0.0),
    ];
    let curriculum = ["empty/mode1", "empty/mode0"]
        .iter()
        .map(|t| TaskWeight {
            task: t.parse().unwrap(),
            weight: 0.5,
        })
        .collect();
    let p = a
        .orchestrate(
            &after_stage_one(rows.clone(), curriculum, vec![]),
            Scenario::Overtaking,
            Call::text(2, 0, 0),
        )
        .expect("plan")
        .value;
    assert_eq!(p.pace, Some(Verdict::Advance), "{p:?}");
    // Failing on its own tasks, the same collisions hold (or retreat).
    let own = vec![TaskWeight {
        task: "high/mode1".parse().unwrap(),
        weight: 1.0,
    }];
    let p = a
        .orchestrate(
            &after_stage_one(rows, own, vec![]),
            Scenario::Overtaking,
            Call::text(2, 0, 0),
        )
        .expect("plan")
        .value;
    assert_ne!(p.pace, Some(Verdict::Advance), "{p:?}");
}
