//! The heuristic backend: every role answers parseably, every generated reward compiles
//! in the real sandbox against the shipped registry, and the answers adapt to the input.

use super::fixtures::*;
use crate::agents::{AcceptAll, AgentSettings, Agents, Call};
use crate::backend::Heuristic;
use crate::behaviour::BehaviourSummary;
use crate::context::*;
use crate::prompts::Prompts;
use crate::tasks::{TaskMetrics, TaskWeight};
use ogr_sandbox::Limits;
use ogr_sim::Scenario;

fn agents<'a>(prompts: &'a Prompts, temperature: f64) -> Agents<'a> {
    Agents {
        vlm: &Heuristic,
        prompts,
        settings: AgentSettings {
            temperature,
            ..AgentSettings::default()
        },
    }
}

fn analysis(a: &Agents<'_>, s: Scenario, m: Vec<TaskMetrics>) -> RewardAnalysis {
    a.analyse_reward(&reward_analyst(s, m), Call::text(2, 0, 1))
        .expect("analysis")
        .value
}

fn emphasis(a: &RewardAnalysis, term: &str) -> f64 {
    a.terms
        .iter()
        .find(|t| t.name == term)
        .map(|t| t.emphasis)
        .unwrap_or_else(|| panic!("no {term} in {a:?}"))
}

/// The value of `component` of `script` on a frame built by `set`.
fn component(script: &str, component: &str, set: &[(&str, f64)]) -> f64 {
    component_values(script, set)
        .into_iter()
        .find(|(c, _)| c == component)
        .unwrap_or_else(|| panic!("no {component}"))
        .1
}

#[test]
fn every_generated_reward_compiles_against_the_shipped_registry() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 1.0);
    let registry = registry();
    let cases = [
        vec![],
        vec![metrics("medium/mode1", 0.2, 0.7, 0.1)],
        vec![metrics("low/mode0", 0.3, 0.0, 0.7)],
        vec![metrics("high/mode2", 0.9, 0.05, 0.05)],
        vec![metrics("low/mode1", 0.2, 0.1, 0.1)],
    ];
    let mut n = 0;
    for s in Scenario::ALL {
        for m in &cases {
            let m: Vec<TaskMetrics> = m
                .iter()
                .map(|x| {
                    let mut x = x.clone();
                    if s == Scenario::Intersection {
                        x.task = x
                            .task
                            .to_string()
                            .replace("mode0", "left")
                            .replace("mode1", "straight")
                            .replace("mode2", "right")
                            .parse()
                            .unwrap();
                    }
                    x
                })
                .collect();
            let an = analysis(&a, s, m.clone());
            for seed in 0..6 {
                let ctx = reward_generator(s, an.clone(), m.clone());
                let r = a
                    .generate_reward(
                        &ctx,
                        &registry,
                        &Limits::default(),
                        &AcceptAll,
                        Call::text(2, seed as u32, seed),
                    )
                    .expect("reward");
                assert_eq!(
                    r.exchanges.len(),
                    1,
                    "the heuristic needs no repair: {:?}",
                    r.exchanges.last().map(|e| &e.problem)
                );
                assert!(r.value.components.len() >= 5, "{:?}", r.value.components);
                assert!(
                    r.value.components.iter().any(|c| c == "collision")
                        && r.value.components.iter().any(|c| c == "progress")
                );
                n += 1;
            }
        }
    }
    assert_eq!(n, 3 * 5 * 6);
}

#[test]
fn collisions_strengthen_safety_and_timeouts_strengthen_progress() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let base = analysis(
        &a,
        Scenario::Overtaking,
        vec![metrics("low/mode1", 0.5, 0.05, 0.05)],
    );
    let crashy = analysis(
        &a,
        Scenario::Overtaking,
        vec![metrics("low/mode1", 0.2, 0.7, 0.05)],
    );
    let stally = analysis(
        &a,
        Scenario::Overtaking,
        vec![metrics("low/mode1", 0.2, 0.05, 0.7)],
    );
    assert!(emphasis(&crashy, "collision") > 2.0 * emphasis(&base, "collision"));
    assert!(emphasis(&crashy, "leader_safety") > 2.0 * emphasis(&base, "leader_safety"));
    assert!(emphasis(&stally, "progress") > 2.0 * emphasis(&base, "progress"));
    assert!((emphasis(&crashy, "progress") - emphasis(&base, "progress")).abs() < 0.2);
    assert!(crashy.diagnosis.contains("Collisions") && stally.diagnosis.contains("Timeouts"));

    let registry = registry();
    let script = |an: &RewardAnalysis| {
        let ctx = reward_generator(Scenario::Overtaking, an.clone(), vec![]);
        a.generate_reward(
            &ctx,
            &registry,
            &Limits::default(),
            &AcceptAll,
            Call::text(2, 0, 3),
        )
        .expect("reward")
        .value
        .script
    };
    let (sb, sc, st) = (script(&base), script(&crashy), script(&stally));
    // The leader's time to collision weighs more (the shaping budget bounds both), and a
    // collision costs half as much again.
    let near = [
        ("leader_ttc", 1.0),
        ("ego_speed", 10.0),
        ("front_gap", 50.0),
    ];
    assert!(
        component(&sc, "leader_safety", &near) < component(&sb, "leader_safety", &near),
        "{sc}\n---\n{sb}"
    );
    assert!(
        component(&sc, "collision", &[("collision", 1.0)])
            < 1.5 * component(&sb, "collision", &[("collision", 1.0)])
    );
    // Timeouts raise the progress weight (up to its cap of twice the nominal weight; the
    // base sample is itself jittered around the nominal).
    let moving = [("progress_step", 1.0), ("route_length", 100.0)];
    let (pt, pb) = (
        component(&st, "progress", &moving),
        component(&sb, "progress", &moving),
    );
    assert!(pt > 1.2 * pb, "{pt} vs {pb}\n{st}\n---\n{sb}");
    let timeout = [("timeout", 1.0)];
    assert!(component(&st, "terminal", &timeout) < component(&sb, "terminal", &timeout));
}

#[test]
fn the_safety_terms_ask_for_the_variables_of_the_lanes_that_matter() {
    // A registry without the leader's time to collision and the target lane's gaps: the
    // generator proposes each for review and writes the fallback forms meanwhile.
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
    )
    .unwrap();
    let wanted = [
        "leader_ttc",
        "target_lane_front_gap",
        "target_lane_rear_gap",
        "target_lane_rear_closing",
    ];
    let mut reduced = text.clone();
    for name in wanted {
        let start = reduced.find(&format!("name = \"{name}\"")).unwrap();
        let block_start = reduced[..start].rfind("[[variable]]").unwrap();
        let block_end = start + reduced[start..].find("[[variable]]").unwrap();
        reduced = format!("{}{}", &reduced[..block_start], &reduced[block_end..]);
    }
    let small =
        ogr_sandbox::Registry::parse(&reduced, "reduced.toml", &crate::glue::sim_catalogue())
            .unwrap();
    let full = registry();
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let an = analysis(
        &a,
        Scenario::Overtaking,
        vec![metrics("high/mode1", 0.5, 0.4, 0.1)],
    );
    let gen = |reg: &ogr_sandbox::Registry| {
        let mut ctx = reward_generator(Scenario::Overtaking, an.clone(), vec![]);
        ctx.variables = variables_of(reg);
        a.generate_reward(
            &ctx,
            reg,
            &Limits::default(),
            &AcceptAll,
            Call::text(2, 0, 5),
        )
        .expect("reward")
        .value
    };
    let without = gen(&small);
    let asked: Vec<&str> = without
        .reviews
        .iter()
        .map(|d| d.variable.as_str())
        .collect();
    for name in wanted {
        assert!(asked.contains(&name), "{name} proposed: {asked:?}");
        assert!(!without.reads.iter().any(|r| r == name));
    }
    assert!(without.components.contains(&"leader_safety".to_string()));
    assert!(
        without.reads.contains(&"front_rel_speed".to_string()),
        "{}",
        without.script
    );
    // Once a maintainer has added them (the shipped registry), the best forms are used
    // and nothing more is asked.
    let with = gen(&full);
    for name in wanted {
        assert!(
            with.reads.iter().any(|r| r == name),
            "{name}: {}",
            with.script
        );
        assert!(!with.reviews.iter().any(|d| d.variable == name));
    }
    assert!(with.components.contains(&"gap_acceptance".to_string()));
}

#[test]
fn parallel_samples_differ_by_seed_and_repeat_for_the_same_seed() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.7);
    let registry = registry();
    let an = analysis(
        &a,
        Scenario::Merging,
        vec![metrics("low/mode1", 0.5, 0.2, 0.2)],
    );
    let ctx = reward_generator(Scenario::Merging, an, vec![]);
    let gen = |seed| {
        a.generate_reward(
            &ctx,
            &registry,
            &Limits::default(),
            &AcceptAll,
            Call::text(2, 0, seed),
        )
        .expect("reward")
        .value
        .script
    };
    let scripts: Vec<String> = (0..5).map(gen).collect();
    let mut distinct = scripts.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 5, "N_G = 5 samples should all differ");
    assert_eq!(gen(2), scripts[2], "same seed, same reply");
}

#[test]
fn a_wanted_variable_the_registry_lacks_becomes_a_review_draft() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let registry = registry();
    // A policy that succeeds gets comfort terms, including lateral comfort, which needs
    // a variable the shipped registry does not have.
    let an = analysis(
        &a,
        Scenario::Overtaking,
        vec![metrics("high/mode2", 0.95, 0.0, 0.05)],
    );
    assert!(an.terms.iter().any(|t| t.name == "lateral_comfort"));
    let ctx = reward_generator(Scenario::Overtaking, an, vec![]);
    let r = a
        .generate_reward(
            &ctx,
            &registry,
            &Limits::default(),
            &AcceptAll,
            Call::text(3, 1, 0),
        )
        .expect("reward")
        .value;
    assert!(!r.components.contains(&"lateral_comfort".to_string()));
    assert_eq!(r.reviews.len(), 1, "{:?}", r.reviews);
    let d = &r.reviews[0];
    assert_eq!(d.variable, "lateral_accel");
    assert_eq!(d.proposal.ty.as_deref(), Some("float"));
    assert!(d.compute.as_deref().unwrap_or("").contains("yaw_rate"));

    let dir = tempfile::tempdir().unwrap();
    let store = ogr_sandbox::ReviewStore::new(dir.path());
    let filed =
        crate::agents::file_reviews(&store, &r.reviews, "runs/x/stage3-branch1.rhai").unwrap();
    assert_eq!(filed.len(), 1);
    assert!(filed[0].1, "new request");
    assert_eq!(store.pending().unwrap()[0].variable, "lateral_accel");
    assert!(
        !crate::agents::file_reviews(&store, &r.reviews, "runs/x/stage3-branch1.rhai").unwrap()[0]
            .1,
        "filed once"
    );
}

#[test]
fn the_curriculum_moves_along_the_task_set_by_success_rate() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let sc = Scenario::Overtaking;
    let run = |prev: Vec<TaskWeight>, m: Vec<TaskMetrics>| {
        let actx = CurriculumAnalystContext {
            plan: Plan::default(),
            scenario: scenario(sc),
            stage: 2,
            objective: "x".into(),
            metrics: m.clone(),
            previous_curriculum: prev.clone(),
            dialogue: vec![],
        };
        let an = a
            .analyse_curriculum(&actx, sc, Call::text(2, 0, 0))
            .expect("analysis")
            .value;
        let gctx = CurriculumGeneratorContext {
            plan: Plan::default(),
            scenario: scenario(sc),
            stage: 2,
            analysis: an.clone(),
            metrics: m,
            target: vec![],
            previous_curriculum: prev,
            dialogue: vec![],
        };
        (
            an.verdict,
            a.generate_curriculum(&gctx, sc, Call::text(2, 0, 0))
                .expect("curriculum")
                .value,
        )
    };
    let level = |t: ogr_sim::Task| t.density.index() + t.mode.index();
    let (v, first) = run(vec![], vec![]);
    assert_eq!(v, Verdict::Hold);
    assert_eq!(level(first.hardest().unwrap()), 0, "{first:?}");

    let prev = vec![
        TaskWeight {
            task: "low/mode1".parse().unwrap(),
            weight: 0.7,
        },
        TaskWeight {
            task: "low/mode0".parse().unwrap(),
            weight: 0.3,
        },
    ];
    let (v, up) = run(
        prev.clone(),
        vec![
            metrics("low/mode1", 0.9, 0.02, 0.08),
            metrics("low/mode0", 0.95, 0.0, 0.05),
        ],
    );
    assert_eq!(v, Verdict::Advance);
    assert_eq!(level(up.hardest().unwrap()), 3, "{up:?}");
    let (v, down) = run(
        prev.clone(),
        vec![
            metrics("low/mode1", 0.1, 0.6, 0.3),
            metrics("low/mode0", 0.2, 0.5, 0.3),
        ],
    );
    assert_eq!(v, Verdict::Retreat);
    assert_eq!(level(down.hardest().unwrap()), 1, "{down:?}");
    let (v, same) = run(
        prev,
        vec![
            metrics("low/mode1", 0.5, 0.2, 0.3),
            metrics("low/mode0", 0.7, 0.1, 0.2),
        ],
    );
    assert_eq!(v, Verdict::Hold);
    assert_eq!(level(same.hardest().unwrap()), 2, "{same:?}");
    assert!((same.tasks.iter().map(|t| t.weight).sum::<f64>() - 1.0).abs() < 1e-9);
    // Moving goes one way from the last hardest task (low/mode1); holding stays on it.
    assert!(
        ["medium/mode1", "low/mode2"].contains(&up.hardest().unwrap().to_string().as_str()),
        "{up:?}"
    );
    assert!(
        ["low/mode0", "empty/mode1"].contains(&down.hardest().unwrap().to_string().as_str()),
        "{down:?}"
    );
    assert_eq!(same.hardest().unwrap().to_string(), "low/mode1");
    assert!(
        same.tasks
            .iter()
            .all(|t| !t.task.to_string().starts_with("medium")),
        "{same:?}"
    );
    // Every lighter density is rehearsed a little (its easiest task), however far on
    // the curriculum is: here the empty road, below low and medium traffic.
    for c in [&up, &same] {
        let empty: f64 = c
            .tasks
            .iter()
            .filter(|t| t.task.to_string().starts_with("empty"))
            .map(|t| t.weight)
            .sum();
        assert!(empty > 0.0 && empty < 0.1, "{c:?}");
    }
    assert!(
        up.tasks.iter().any(|t| t.task.to_string() == "empty/mode0"),
        "{up:?}"
    );
}

#[test]
fn parallel_curricula_differ_by_seed() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.7);
    let sc = Scenario::Intersection;
    let analysis = CurriculumAnalysis {
        serves_plan: String::new(),
        assessment: "mastered".into(),
        verdict: Verdict::Advance,
        focus_tasks: vec![],
    };
    let ctx = CurriculumGeneratorContext {
        plan: Plan::default(),
        scenario: scenario(sc),
        stage: 3,
        analysis,
        metrics: vec![metrics("low/straight", 0.9, 0.0, 0.1)],
        target: vec![],
        previous_curriculum: vec![TaskWeight {
            task: "low/straight".parse().unwrap(),
            weight: 1.0,
        }],
        dialogue: vec![],
    };
    let all: Vec<_> = (0..5)
        .map(|seed| {
            a.generate_curriculum(&ctx, sc, Call::text(3, seed as u32, seed))
                .expect("curriculum")
                .value
        })
        .collect();
    let mut leads: Vec<String> = all
        .iter()
        .map(|c| c.hardest().unwrap().to_string())
        .collect();
    leads.sort();
    leads.dedup();
    assert!(
        leads
            .iter()
            .all(|t| t == "medium/straight" || t == "low/right"),
        "{leads:?}"
    );
    let mut distinct: Vec<String> = all.iter().map(|c| format!("{:?}", c.tasks)).collect();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() >= 4, "{distinct:?}");
}

#[test]
fn orchestrator_scorer_and_reflector_read_the_numbers() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let record = |m: TaskMetrics| StageRecord {
        stage: 1,
        chosen_branch: Some(0),
        picked_branch: Some(0),
        reward_objective: "r".into(),
        curriculum_objective: "c".into(),
        curriculum: vec![],
        metrics: vec![m],
        mean_score: Some(5.0),
    };
    let plan = |h: Vec<StageRecord>| {
        let ctx = OrchestratorContext {
            components: vec![],
            clips: vec![],
            scenario: scenario(Scenario::Overtaking),
            stage: 2,
            history: h,
            dialogue: vec![],
        };
        a.orchestrate(&ctx, Scenario::Overtaking, Call::text(2, 0, 0))
            .expect("plan")
            .value
    };
    let first = plan(vec![]);
    let crash = plan(vec![record(metrics("low/mode0", 0.2, 0.6, 0.1))]);
    let stall = plan(vec![record(metrics("low/mode0", 0.2, 0.1, 0.6))]);
    let good = plan(vec![record(metrics("low/mode0", 0.9, 0.05, 0.05))]);
    assert!(crash.reward_objective.contains("collisions"));
    assert!(stall.reward_objective.contains("stalling"));
    assert!(good.curriculum_objective.contains("Advance"));
    assert_ne!(first, crash);

    let clip = |outcome: &str, ttc: f64| ClipInfo {
        branch: 0,
        task: "low/mode1".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name(outcome).unwrap(),
        steps: 300,
        mean_speed_ratio: 0.8,
        min_ttc: ttc,
        mean_abs_jerk: 1.0,
        lane_changes: 2,
        progress_ratio: if outcome == "success" { 1.0 } else { 0.4 },
        behaviour: BehaviourSummary {
            near_miss_seconds: if ttc < 1.5 { 1.0 } else { 0.0 },
            ..BehaviourSummary::default()
        },
    };
    let score = |c: ClipInfo| {
        a.score(
            &ScorerContext {
                scenario: scenario(Scenario::Overtaking),
                stage: 2,
                behaviour_text: c.behaviour.describe(),
                clip: c,
            },
            Call::text(2, 0, 0),
        )
        .expect("score")
        .value
        .score
    };
    let (ok, near, crashed) = (
        score(clip("success", 5.0)),
        score(clip("success", 1.0)),
        score(clip("collision", 0.0)),
    );
    assert!(ok > near && near > crashed, "{ok} {near} {crashed}");

    let branch = |b: u32, m: TaskMetrics, s: f64| BranchReport {
        branch: b,
        metrics: m,
        target: vec![],
        mean_score: Some(s),
        target_outcomes: String::new(),
        clip_scores: vec![],
        components: vec![],
        curriculum: vec![],
    };
    let ctx = ReflectorContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 2,
        branches: vec![
            branch(0, metrics("low/mode1", 0.6, 0.3, 0.1), 6.0),
            branch(1, metrics("low/mode1", 0.8, 0.05, 0.15), 7.0),
            branch(2, metrics("low/mode1", 0.85, 0.15, 0.0), 6.5),
        ],
    };
    assert_eq!(
        a.reflect(&ctx, Call::text(2, 0, 0))
            .expect("reflection")
            .value
            .chosen,
        1
    );
    // With a target test, the branches are compared on it first: branch 0 tested
    // itself on an easy task (100 %) but does worst on the target's own tasks.
    let tested = |b: u32, own: TaskMetrics, target: [(f64, f64); 3]| BranchReport {
        target: ["high/mode0", "high/mode1", "high/mode2"]
            .iter()
            .zip(target)
            .map(|(t, (sr, cr))| metrics(t, sr, cr, 1.0 - sr - cr))
            .collect(),
        ..branch(b, own, 6.0)
    };
    let ctx = ReflectorContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 3,
        branches: vec![
            tested(
                0,
                metrics("high/mode0", 1.0, 0.0, 0.0),
                [(0.9, 0.1), (0.6, 0.4), (0.0, 1.0)],
            ),
            tested(
                1,
                metrics("high/mode2", 0.5, 0.5, 0.0),
                [(0.9, 0.1), (0.7, 0.3), (0.5, 0.5)],
            ),
        ],
    };
    assert_eq!(
        a.reflect(&ctx, Call::text(3, 0, 0))
            .expect("reflection")
            .value
            .chosen,
        1
    );
}

#[test]
fn the_demo_runs_every_role() {
    let prompts = Prompts::embedded();
    let registry = registry();
    for role in crate::vlm::Role::ALL {
        let round = crate::demo::run(role, &Heuristic, &prompts, &registry, 1).expect("renders");
        assert!(
            round.parsed.is_ok(),
            "{role}: {:?}\n{}",
            round.parsed,
            round.reply
        );
        assert!(round.user.contains("```json context"));
        if std::env::var_os("OGR_SHOW_DEMO").is_some() {
            println!(
                "===== {role}\n--- system\n{}\n--- user\n{}\n--- reply\n{}\n--- parsed\n{}",
                round.system,
                round.user,
                round.reply,
                round.parsed.unwrap()
            );
        }
    }
}

#[test]
fn a_dominating_or_constant_component_is_turned_down() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let m = vec![metrics("low/mode1", 0.5, 0.1, 0.1)];
    let balanced = analysis(&a, Scenario::Overtaking, m.clone());
    let mut ctx = reward_analyst(Scenario::Overtaking, m);
    for t in &mut ctx.trajectories {
        match t.name.as_str() {
            "progress" => (t.mean, t.min, t.max) = (500.0, 400.0, 600.0),
            "comfort" => (t.mean, t.min, t.max) = (-2.0, -2.0, -2.0),
            _ => {}
        }
    }
    let skewed = a.analyse_reward(&ctx, Call::text(2, 0, 1)).unwrap().value;
    assert!(
        (emphasis(&skewed, "progress") - 0.5 * emphasis(&balanced, "progress")).abs() < 0.02,
        "{skewed:?}"
    );
    assert!(emphasis(&skewed, "comfort") < emphasis(&balanced, "comfort"));
    assert!(
        skewed.diagnosis.contains("`progress` dominates")
            && skewed.diagnosis.contains("`comfort` never varies"),
        "{}",
        skewed.diagnosis
    );
    assert_eq!(
        emphasis(&skewed, "leader_safety"),
        emphasis(&balanced, "leader_safety")
    );
}

#[test]
fn the_weakest_target_task_of_dense_traffic_joins_a_dense_curriculum() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let sc = Scenario::Overtaking;
    let target = vec![
        metrics("empty/mode0", 1.0, 0.0, 0.0),
        metrics("high/mode0", 0.9, 0.1, 0.0),
        metrics("high/mode1", 0.7, 0.3, 0.0),
        metrics("high/mode2", 0.1, 0.8, 0.1),
    ];
    let curriculum = |previous: &str| {
        let ctx = CurriculumGeneratorContext {
            plan: Plan::default(),
            scenario: scenario(sc),
            stage: 4,
            analysis: CurriculumAnalysis {
                serves_plan: String::new(),
                assessment: "still learning".into(),
                verdict: Verdict::Hold,
                focus_tasks: vec![],
            },
            metrics: vec![metrics(previous, 0.6, 0.4, 0.0)],
            target: target.clone(),
            previous_curriculum: vec![TaskWeight {
                task: previous.parse().unwrap(),
                weight: 1.0,
            }],
            dialogue: vec![],
        };
        a.generate_curriculum(&ctx, sc, Call::text(4, 0, 0))
            .expect("curriculum")
            .value
    };
    // Holding at high/mode1, the curriculum also trains high/mode2, a level beyond,
    // because the target test fails there.
    let dense = curriculum("high/mode1");
    let w = |c: &crate::tasks::Curriculum, t: &str| {
        c.tasks
            .iter()
            .find(|x| x.task.to_string() == t)
            .map(|x| x.weight)
    };
    assert!(
        w(&dense, "high/mode2").is_some_and(|w| w > 0.1),
        "{dense:?}"
    );
    // Still in medium traffic, it does not jump to high density.
    let medium = curriculum("medium/mode1");
    assert!(
        medium
            .tasks
            .iter()
            .all(|t| !t.task.to_string().starts_with("high")),
        "{medium:?}"
    );
}

/// What the curriculum analyst and the orchestrator write agrees with the numbers they
/// read: "mastered" only at a mastered success rate, a pace that is not its own reading
/// says whose it is, no advance from the task set's hardest level, no empty clauses.
#[test]
fn the_analysts_words_agree_with_their_numbers() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let sc = Scenario::Overtaking;
    let top = scenario(sc).tasks.last().expect("tasks").to_string();
    for hardest in ["low/mode1", top.as_str()] {
        for sr in [0.2, 0.48, 0.7, 0.85, 0.97] {
            for pace in [None, Some(Verdict::Advance), Some(Verdict::Hold)] {
                let plan = Plan {
                    pace,
                    diagnosis: "d".into(),
                    ..Plan::default()
                };
                let actx = CurriculumAnalystContext {
                    plan,
                    scenario: scenario(sc),
                    stage: 2,
                    objective: "x".into(),
                    metrics: vec![metrics(hardest, sr, (1.0 - sr) / 2.0, (1.0 - sr) / 2.0)],
                    previous_curriculum: vec![TaskWeight {
                        task: hardest.parse().unwrap(),
                        weight: 1.0,
                    }],
                    dialogue: vec![],
                };
                let an = a
                    .analyse_curriculum(&actx, sc, Call::text(2, 0, 0))
                    .expect("analysis")
                    .value;
                let case = format!("{hardest} SR {sr} pace {pace:?}: {}", an.assessment);
                assert_eq!(
                    an.assessment.contains("it has mastered this difficulty")
                        || an.assessment.contains("It has mastered this difficulty"),
                    sr >= 0.8 && (1.0 - sr) / 2.0 < 0.15,
                    "{case}"
                );
                if hardest == top {
                    assert_ne!(an.verdict, Verdict::Advance, "{case}");
                }
                if pace.is_some_and(|p| p != an.verdict) {
                    assert!(
                        an.serves_plan.contains("hardest tasks")
                            || an.serves_plan.contains("until the difficulty is mastered"),
                        "{case}"
                    );
                }
                // A holding plan holds only until mastery.
                if pace == Some(Verdict::Hold) && sr >= 0.85 && hardest != top {
                    assert_eq!(an.verdict, Verdict::Advance, "{case}");
                }
            }
        }
    }
    // The orchestrator: a plan's texts have no empty clauses, and it never advances a
    // curriculum already on the hardest level.
    for curriculum in ["low/mode0", top.as_str()] {
        for sr in [0.3, 0.9, 1.0] {
            let ctx = OrchestratorContext {
                components: vec![],
                clips: vec![],
                scenario: scenario(sc),
                stage: 2,
                history: vec![StageRecord {
                    stage: 1,
                    chosen_branch: Some(0),
                    picked_branch: Some(0),
                    reward_objective: "r".into(),
                    curriculum_objective: "c".into(),
                    curriculum: vec![TaskWeight {
                        task: curriculum.parse().unwrap(),
                        weight: 1.0,
                    }],
                    metrics: vec![metrics(curriculum, sr, 1.0 - sr, 0.0)],
                    mean_score: Some(5.0),
                }],
                dialogue: vec![],
            };
            let plan = a
                .orchestrate(&ctx, sc, Call::text(2, 0, 0))
                .expect("plan")
                .value;
            let case = format!("{curriculum} SR {sr}: {plan:?}");
            assert!(!plan.curriculum_objective.contains("(none)"), "{case}");
            assert!(
                !plan.reward_objective.contains("Address the current"),
                "{case}"
            );
            if curriculum == top {
                assert_ne!(plan.pace, Some(Verdict::Advance), "{case}");
            } else if sr >= 0.9 {
                assert_eq!(plan.pace, Some(Verdict::Advance), "{case}");
            }
        }
    }
}

/// The curriculum a holding plan gets is the one its analyst concludes: once the last
/// curriculum's own numbers say its difficulty is mastered, the regenerated curriculum
/// moves on (the plan's pace alone would keep the first stage on the empty road);
/// while it is being learned, it stays.
#[test]
fn a_holding_plan_moves_on_once_its_curriculum_is_mastered() {
    let prompts = Prompts::embedded();
    let a = agents(&prompts, 0.0);
    let sc = Scenario::Overtaking;
    let level = |t: &str| {
        let t: ogr_sim::Task = t.parse().unwrap();
        t.density.index() + t.mode.index()
    };
    let first_two: Vec<String> = scenario(sc).task_names().into_iter().take(2).collect();
    for (sr, moves_on) in [(1.0, true), (0.5, false)] {
        let plan = Plan {
            pace: Some(Verdict::Hold),
            diagnosis: "no policy has been trained yet".into(),
            focus_tasks: first_two.clone(),
            ..Plan::default()
        };
        let previous: Vec<TaskWeight> = first_two
            .iter()
            .map(|t| TaskWeight {
                task: t.parse().unwrap(),
                weight: 0.5,
            })
            .collect();
        let rows: Vec<TaskMetrics> = first_two
            .iter()
            .map(|t| metrics(t, sr, 0.0, 1.0 - sr))
            .collect();
        let actx = CurriculumAnalystContext {
            plan: plan.clone(),
            scenario: scenario(sc),
            stage: 1,
            objective: "x".into(),
            metrics: rows.clone(),
            previous_curriculum: previous.clone(),
            dialogue: vec![],
        };
        let analysis = a
            .analyse_curriculum(&actx, sc, Call::text(1, 0, 0))
            .expect("analysis")
            .value;
        let gctx = CurriculumGeneratorContext {
            plan,
            scenario: scenario(sc),
            stage: 1,
            analysis: analysis.clone(),
            metrics: rows,
            target: vec![],
            previous_curriculum: previous.clone(),
            dialogue: vec![],
        };
        let c = a
            .generate_curriculum(&gctx, sc, Call::text(1, 0, 1))
            .expect("curriculum")
            .value;
        let hardest = |ws: &[TaskWeight]| {
            ws.iter()
                .filter(|w| w.weight > 0.0)
                .map(|w| level(&w.task.to_string()))
                .max()
                .unwrap()
        };
        let case = format!("SR {sr}: {analysis:?} → {c:?}");
        assert_eq!(analysis.verdict == Verdict::Advance, moves_on, "{case}");
        assert_eq!(hardest(&c.tasks) > hardest(&previous), moves_on, "{case}");
    }
}
