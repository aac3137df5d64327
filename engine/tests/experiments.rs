//! A tiny version of every experiment (the full ones are `ogr experiment` commands):
//! each method behaves as its definition says, and the tables come out shaped like
//! the paper's.

use ogr_agents::backend::Heuristic;
use ogr_agents::glue::RegistrySource;
use ogr_agents::prompts::Prompts;
use ogr_agents::Role;
use ogr_engine::experiment::{self, Experiment, ExperimentSettings};
use ogr_engine::memory::Memory;
use ogr_engine::stage_loop::{self, Quiet, TrainOptions};
use ogr_engine::train_config::{Method, Preset, Target};
use ogr_engine::trial::{self, DecisionTimes, Driver};
use ogr_policy::Learner;
use ogr_sandbox::ReviewStore;
use ogr_sim::{EnvConfig, Task};
use std::path::Path;
use std::time::Duration;

fn settings(out: &Path) -> ExperimentSettings {
    ExperimentSettings {
        preset: Preset::Tiny,
        seeds: 1,
        seed: 5,
        eval_episodes: 1,
        scenario: ogr_engine::train_config::Target::parse("overtaking").unwrap(),
        out: out.to_path_buf(),
        command: "test".into(),
        methods: Vec::new(),
    }
}

fn with_options<T>(out: &Path, f: impl FnOnce(&TrainOptions<'_>) -> T) -> T {
    let prompts = Prompts::embedded();
    let opts = TrainOptions {
        registry: RegistrySource::File(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
        ),
        reviews: ReviewStore::new(out.join("reviews")),
        vlm: &Heuristic,
        prompts: &prompts,
        pause_for_review: false,
        review_poll: Duration::from_millis(50),
        observer: &Quiet,
        executor: &ogr_engine::executor::Local,
    };
    f(&opts)
}

fn memory(dir: &Path) -> (Memory, ogr_engine::memory::RunId) {
    let m = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&m, dir).unwrap();
    (m, run)
}

/// The environment steps behind branch 0's policy at the end of `stage` (every branch
/// of a stage starts from the same policy).
fn env_steps(dir: &Path, stage: u32) -> u64 {
    let (m, run) = memory(dir);
    let p = m.policy_path(run, stage, 0).unwrap().unwrap();
    Learner::load(&dir.join(p)).unwrap().env_steps()
}

#[test]
fn table1_and_evolution_run_every_method_as_defined() {
    let tmp = tempfile::tempdir().unwrap();
    let s = settings(tmp.path());
    let (path, table) =
        with_options(tmp.path(), |o| experiment::run(Experiment::Table1, &s, o)).unwrap();
    assert!(path.is_file());
    for label in [
        "vanilla-ppo",
        "curriculum-ppo",
        "auto-reward (iteration 0)",
        "auto-reward (iteration 1)",
        "learning-flow",
        "ogr-no-orchestrator",
        "ogr-no-clip-scores",
        "| ogr |",
        "OGR minus each method",
        experiment::RULE_ROW,
    ] {
        assert!(table.contains(label), "{label} missing:\n{table}");
    }
    assert!(table.contains("high SR %"));
    let dir = |m: Method| tmp.path().join("table1").join(format!("{}-s5", m.name()));

    // The baselines call no agent at all and train one branch with the expert reward.
    for m in [Method::VanillaPpo, Method::CurriculumPpo] {
        let (mem, run) = memory(&dir(m));
        for role in Role::ALL {
            assert_eq!(mem.call_count(run, role).unwrap(), 0, "{m:?} {role:?}");
        }
        let script = mem.reward_script(run, 1, 0).unwrap().unwrap();
        assert_eq!(script, ogr_engine::baselines::EXPERT_REWARD);
        assert!(mem.reward_script(run, 1, 1).unwrap().is_none());
    }
    let (mem, run) = memory(&dir(Method::VanillaPpo));
    let c = mem.curriculum(run, 1, 0).unwrap();
    assert!(
        c.iter().all(|t| t.task.to_string().starts_with("high/")),
        "{c:?}"
    );
    let (mem, run) = memory(&dir(Method::CurriculumPpo));
    assert_eq!(mem.curriculum(run, 1, 0).unwrap().len(), 12);

    // Without an orchestrator there is no plan call; LearningFlow also has no clips.
    for (m, clips) in [
        (Method::OgrNoOrchestrator, true),
        (Method::LearningFlow, false),
    ] {
        let (mem, run) = memory(&dir(m));
        assert_eq!(mem.call_count(run, Role::Orchestrator).unwrap(), 0, "{m:?}");
        assert!(
            mem.call_count(run, Role::RewardGenerator).unwrap() > 0,
            "{m:?}"
        );
        assert_eq!(
            mem.call_count(run, Role::Scorer).unwrap() > 0,
            clips,
            "{m:?}"
        );
        assert_eq!(mem.clips(run, 1, 0).unwrap().is_empty(), !clips, "{m:?}");
    }
    let (mem, run) = memory(&dir(Method::Ogr));
    assert!(mem.call_count(run, Role::Orchestrator).unwrap() > 0);
    // Without clip scores: the orchestrator plans, clips are recorded, none is scored.
    let (mem, run) = memory(&dir(Method::OgrNoClipScores));
    assert!(mem.call_count(run, Role::Orchestrator).unwrap() > 0);
    assert_eq!(mem.call_count(run, Role::Scorer).unwrap(), 0);
    assert!(!mem.clips(run, 1, 0).unwrap().is_empty());

    // The orchestrator's plan changes what the generators write: OGR and its ablation
    // start from the same seed and policy, yet their rewards and curricula differ.
    let artefacts = |m: Method| {
        let (mem, run) = memory(&dir(m));
        (
            mem.reward_script(run, 1, 0).unwrap(),
            mem.curriculum(run, 1, 0).unwrap(),
        )
    };
    let (ogr, ablation) = (artefacts(Method::Ogr), artefacts(Method::OgrNoOrchestrator));
    assert_ne!(
        ogr.0, ablation.0,
        "the same reward with and without the plan"
    );
    // OGR's report shows every clip's score and reasons, and the scores' spread.
    let report = std::fs::read_to_string(dir(Method::Ogr).join("report.md")).unwrap();
    assert!(
        report.contains("#### Clips") && report.contains("Behaviour scores over"),
        "{report}"
    );

    // AutoReward trains from scratch each stage; OGR continues from the best policy.
    let (a1, a2) = (
        env_steps(&dir(Method::AutoReward), 1),
        env_steps(&dir(Method::AutoReward), 2),
    );
    assert!(
        a2 < a1 + a1 / 2,
        "auto-reward stage 2 restarted: {a1} then {a2}"
    );
    let (o1, o2) = (
        env_steps(&dir(Method::Ogr), 1),
        env_steps(&dir(Method::Ogr), 2),
    );
    // Stage 2 starts from the policy stage 1 handed on: its chosen branch, or, when the
    // policy it started from did better on the target test (`keep_parent`), that one.
    let (mem, run) = memory(&dir(Method::Ogr));
    let handed_on = mem
        .stage_statuses(run)
        .unwrap()
        .into_iter()
        .find(|st| st.stage == 1)
        .and_then(|st| st.chosen_branch);
    if handed_on.is_some() {
        assert!(o2 > o1 + o1 / 2, "ogr stage 2 continued: {o1} then {o2}");
    } else {
        assert!(
            o2 < o1 + o1 / 2,
            "stage 1 kept the untrained policy, so stage 2 starts from it: {o1} then {o2}"
        );
    }

    // A second run of the table trains nothing and evaluates no final policy again:
    // each run's final evaluation, recorded in its memory, gives the same table ...
    let (_, again) =
        with_options(tmp.path(), |o| experiment::run(Experiment::Table1, &s, o)).unwrap();
    assert_eq!(again, table);
    // ... and what the run recorded is what evaluating its final checkpoint gives.
    let ogr = dir(Method::Ogr);
    let cfg = stage_loop::read_config(&ogr).unwrap();
    let target = cfg.target().unwrap();
    let policy = experiment::TrainedRun::open(&ogr)
        .unwrap()
        .final_policy()
        .unwrap();
    let mut p = Learner::load(&policy).unwrap();
    let mut sim =
        ogr_engine::bridge::Simulation::new(cfg.simulator, target.scenario, cfg.sim_config())
            .unwrap();
    let evaluated = trial::evaluate(
        &mut Driver::Policy(&mut p),
        &mut sim,
        &target,
        s.eval_episodes,
        cfg.seed,
        cfg.decision_interval,
    )
    .unwrap();
    let (mem, run) = memory(&ogr);
    let (_, recorded) = mem.final_evaluation(run, "final").unwrap().unwrap();
    let rates = |rows: &[ogr_agents::tasks::TaskMetrics]| -> Vec<_> {
        rows.iter()
            .map(|m| {
                let r = [
                    m.success_rate,
                    m.collision_rate,
                    m.timeout_rate,
                    m.off_road_rate,
                ];
                (m.task, m.episodes, r)
            })
            .collect()
    };
    assert_eq!(rates(&evaluated.rows), rates(&recorded));

    // Evolution evaluates the OGR run of table1 after every stage without retraining.
    let (_, table) = with_options(tmp.path(), |o| {
        experiment::run(Experiment::Evolution, &s, o)
    })
    .unwrap();
    assert!(
        table.contains("| stage 1") && table.contains("| stage 2"),
        "{table}"
    );
}

#[test]
fn the_lane_keeping_rule_is_a_deterministic_reference_driver() {
    // The real simulator with its MPC: the rule clears the empty road every time and
    // plays the same target-test episodes twice over.
    let target = Target::parse("overtaking").unwrap();
    let tasks: Vec<Task> = ["empty/mode0", "high/mode0"]
        .iter()
        .map(|t| t.parse().unwrap())
        .collect();
    let test = || {
        let mut sim: ogr_engine::bridge::Simulation =
            ogr_sim::Env::new(target.scenario, EnvConfig::default())
                .unwrap()
                .into();
        trial::target_test(
            &mut Driver::LaneKeepingRule,
            &mut sim,
            &tasks,
            4,
            |i| 900 + u64::from(i),
            1,
            &mut DecisionTimes::default(),
        )
        .unwrap()
    };
    let played = test();
    assert_eq!(played.episodes.len(), 4);
    let rows = played.rows.clone();
    assert_eq!(rows.len(), 2);
    assert_eq!(
        (rows[0].task.to_string().as_str(), rows[0].episodes),
        ("empty/mode0", 2)
    );
    assert_eq!(rows[0].success_rate, 1.0, "{rows:?}");
    assert_eq!(played, test());
}

#[test]
fn generalization_compat_and_timing_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let s = settings(tmp.path());
    let (_, table) = with_options(tmp.path(), |o| {
        experiment::run(Experiment::Generalization, &s, o)
    })
    .unwrap();
    for row in [
        "| merging |",
        "| intersection-left |",
        "| intersection-straight |",
        "| intersection-right |",
    ] {
        assert!(table.contains(row), "{row}:\n{table}");
    }
    let (_, table) =
        with_options(tmp.path(), |o| experiment::run(Experiment::Compat, &s, o)).unwrap();
    for row in [
        "vanilla dqn",
        "OGR dqn",
        "vanilla sac",
        "OGR sac",
        "vanilla ppo",
        "OGR ppo",
    ] {
        assert!(table.contains(row), "{row}:\n{table}");
    }
    let initial = tmp.path().join("compat/ogr-sac-s5/checkpoints/initial");
    assert_eq!(
        Learner::load(&initial).unwrap().algorithm().to_string(),
        "sac"
    );
    let (path, table) =
        with_options(tmp.path(), |o| experiment::run(Experiment::Timing, &s, o)).unwrap();
    for name in ogr_engine::train_config::Target::NAMES {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("{name}:\n{table}"));
        let mean: f64 = line.split('|').nth(3).unwrap().trim().parse().unwrap();
        assert!(mean > 0.0 && mean < 25.0, "{line}");
    }
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains("Command: `test`"));
}
