//! The SQLite memory on a real file: writes, the context queries, reopening, and a
//! writer killed at random points.

use crate::memory::*;
use ogr_agents::agents::{Agents, Call};
use ogr_agents::backend::Heuristic;
use ogr_agents::prompts::Prompts;
use ogr_agents::tasks::{Curriculum, TaskWeight};
use ogr_agents::Role;
use ogr_sim::Scenario;
use std::time::Duration;

fn episode(
    stage: u32,
    branch: u32,
    i: u32,
    task: &str,
    outcome: &str,
    comps: &[(&str, f64)],
) -> EpisodeSummary {
    EpisodeSummary {
        stage,
        branch,
        episode: i,
        task: task.parse().unwrap(),
        outcome: outcome.into(),
        ret: comps.iter().map(|c| c.1).sum(),
        length: 100 + i,
        components: comps.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
    }
}

#[test]
fn writes_survive_reopening_and_feed_the_context_queries() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory.sqlite");
    let prompts = Prompts::embedded();
    let run;
    {
        let m = Memory::open(&path).unwrap();
        run = m.start_run("demo", "overtaking", 7, "{}").unwrap();
        m.record_plan(run, 1, "learn basics", "start easy").unwrap();
        for i in 0..10 {
            let (task, outcome) = if i % 2 == 0 {
                ("low/mode0", "success")
            } else {
                (
                    "low/mode1",
                    if i % 3 == 0 { "collision" } else { "timeout" },
                )
            };
            m.record_episode(
                run,
                &episode(
                    1,
                    0,
                    i,
                    task,
                    outcome,
                    &[("progress", i as f64), ("safety", -1.0)],
                ),
            )
            .unwrap();
        }
        m.record_episode(
            run,
            &episode(1, 1, 0, "low/mode0", "success", &[("progress", 100.0)]),
        )
        .unwrap();
        let cur = Curriculum {
            tasks: vec![TaskWeight {
                task: "low/mode0".parse().unwrap(),
                weight: 1.0,
            }],
        };
        m.record_curriculum(run, 1, 0, 0, &cur).unwrap();
        let metrics = m.task_metrics(run, 1, 0, None).unwrap();
        m.record_evaluation(run, 1, 0, &metrics[0], Some(6.5))
            .unwrap();
        m.record_clip(
            run,
            &ClipRecord {
                stage: 1,
                branch: 0,
                task: "low/mode0".parse().unwrap(),
                outcome: ogr_sim::Outcome::Success,
                path: "clips/a.gif".into(),
                frames: (0..8).map(|i| format!("clips/a/{i}.png")).collect(),
            },
        )
        .unwrap();
        m.record_choice(run, 1, 0).unwrap();

        let agents = Agents::new(&Heuristic, &prompts);
        let ctx = ogr_agents::context::OrchestratorContext {
            components: vec![],
            clips: vec![],
            scenario: ogr_agents::context::ScenarioInfo::with_default_text(Scenario::Overtaking),
            stage: 1,
            history: vec![],
            dialogue: vec![],
        };
        let ans = agents
            .orchestrate(&ctx, ogr_sim::Scenario::Overtaking, Call::text(1, 0, 0))
            .unwrap();
        m.record_exchanges(
            run,
            &ans.exchanges,
            Some(&serde_json::to_value(&ans.value).unwrap()),
        )
        .unwrap();
    }
    let m = Memory::open(&path).unwrap();
    assert_eq!(m.runs().unwrap().len(), 1);
    assert_eq!(m.episode_count(run, 1, 0).unwrap(), 10);

    let metrics = m.task_metrics(run, 1, 0, None).unwrap();
    assert_eq!(metrics.len(), 2);
    assert_eq!(
        (
            metrics[0].task.to_string().as_str(),
            metrics[0].episodes,
            metrics[0].success_rate
        ),
        ("low/mode0", 5, 1.0)
    );
    assert!(
        (metrics[1].collision_rate - 0.4).abs() < 1e-12
            && (metrics[1].timeout_rate - 0.6).abs() < 1e-12,
        "{metrics:?}"
    );
    let recent = m.task_metrics(run, 1, 0, Some(2)).unwrap();
    assert_eq!(recent.iter().map(|x| x.episodes).sum::<u32>(), 2);

    let traj = m.component_trajectories(run, 1, 0, 10, 2).unwrap();
    assert_eq!(traj[0].name, "progress");
    assert_eq!(
        (traj[0].mean, traj[0].min, traj[0].max, traj[0].episodes),
        (4.5, 0.0, 9.0, 10)
    );
    assert_eq!(traj[0].trend, vec![2.0, 7.0]);
    assert_eq!((traj[1].name.as_str(), traj[1].mean), ("safety", -1.0));
    assert_eq!(
        m.component_trajectories(run, 1, 0, 4, 1).unwrap()[0].mean,
        7.5,
        "the last four episodes"
    );

    let history = m.stage_history(run).unwrap();
    assert_eq!(history.len(), 1);
    assert_eq!(history[0].chosen_branch, Some(0));
    assert_eq!(history[0].mean_score, Some(6.5));
    assert_eq!(history[0].curriculum[0].task.to_string(), "low/mode0");
    assert_eq!(history[0].reward_objective, "learn basics");

    assert_eq!(
        m.sampled_frames(run, 1, 0, 3).unwrap(),
        ["clips/a/0.png", "clips/a/2.png", "clips/a/5.png"]
    );
    assert_eq!(m.call_count(run, Role::Orchestrator).unwrap(), 1);
    let dialogue = m.previous_dialogue(run, Role::Orchestrator, 2, 0).unwrap();
    assert_eq!(dialogue.len(), 1);
    assert!(
        dialogue[0].prompt.contains("first stage")
            && dialogue[0].reply.contains("reward_objective")
    );
    assert!(m
        .previous_dialogue(run, Role::Orchestrator, 1, 0)
        .unwrap()
        .is_empty());
    assert!(m.check_consistency().unwrap().is_empty());
}

#[test]
fn rewards_curricula_and_reviews_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let m = Memory::open(&dir.path().join("m.db")).unwrap();
    let run = m.start_run("r", "merging", 1, "{}").unwrap();
    let reward = ogr_agents::agents::GeneratedReward {
        script: "fn reward(obs) { #{ a: 1.0 } }\n".into(),
        origin: "stage1-branch0.rhai".into(),
        hash: "abc".into(),
        components: vec!["a".into()],
        reads: vec![],
        reviews: vec![],
    };
    m.record_reward(run, 1, 0, &reward).unwrap();
    assert_eq!(
        m.reward_script(run, 1, 0).unwrap().as_deref(),
        Some(reward.script.as_str())
    );
    assert_eq!(m.reward_components(run, 1, 0).unwrap(), ["a"]);
    assert_eq!(m.reward_script(run, 1, 1).unwrap(), None);
    m.record_branch(run, 1, 0, 42, None, None).unwrap();
    assert_eq!(m.policy_path(run, 1, 0).unwrap(), None);
    m.record_branch(run, 1, 0, 42, None, Some("ckpt/s1b0.safetensors"))
        .unwrap();
    m.record_branch(run, 1, 0, 42, None, None).unwrap();
    assert_eq!(
        m.policy_path(run, 1, 0).unwrap().as_deref(),
        Some("ckpt/s1b0.safetensors"),
        "kept once set"
    );
    let c = |t: &str| Curriculum {
        tasks: vec![TaskWeight {
            task: t.parse().unwrap(),
            weight: 1.0,
        }],
    };
    m.record_curriculum(run, 1, 0, 0, &c("low/mode0")).unwrap();
    m.record_curriculum(run, 1, 0, 1, &c("low/mode1")).unwrap();
    assert_eq!(
        m.curriculum(run, 1, 0).unwrap()[0].task.to_string(),
        "low/mode1",
        "the latest regeneration"
    );
    let draft = ogr_agents::agents::ReviewDraft {
        variable: "gap_left".into(),
        proposal: Default::default(),
        compute: Some("distance".into()),
        script: reward.script.clone(),
        origin: reward.origin.clone(),
        read: None,
    };
    m.record_review(run, 1, 0, &draft, Some("gap_left-1234abcd"))
        .unwrap();
    assert_eq!(
        m.reviews(run).unwrap(),
        vec![ReviewRow {
            stage: 1,
            branch: 0,
            variable: "gap_left".into(),
            request_id: Some("gap_left-1234abcd".into())
        }]
    );
}

#[test]
fn target_tests_round_trip_feed_the_history_and_are_discarded_with_their_stage() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.db");
    // A file written by the schema before target tests (v2) gains the table (and its
    // outcomes column, v5) on open.
    {
        let c = rusqlite::Connection::open(&path).unwrap();
        for m in &crate::memory::migrations()[..2] {
            c.execute_batch(m).unwrap();
        }
        c.pragma_update(None, "user_version", 2).unwrap();
    }
    let m = Memory::open(&path).unwrap();
    let run = m.start_run("r", "overtaking", 7, "{}").unwrap();
    let row = |task: &str, sr: f64, cr: f64| ogr_agents::tasks::TaskMetrics {
        task: task.parse().unwrap(),
        episodes: 10,
        success_rate: sr,
        collision_rate: cr,
        timeout_rate: 1.0 - sr - cr,
        off_road_rate: 0.0,
        mean_return: 0.0,
    };
    let branch = vec![row("high/mode0", 0.9, 0.1), row("high/mode2", 0.3, 0.6)];
    let parent = vec![row("high/mode0", 0.8, 0.2), row("high/mode2", 0.5, 0.5)];
    for s in 1..=2 {
        m.record_target_test(run, s, Some(0), &branch, &[]).unwrap();
        m.record_target_test(run, s, None, &parent, &[]).unwrap();
    }
    assert_eq!(m.target_test(run, 1, Some(0)).unwrap(), branch);
    assert_eq!(
        m.target_test(run, 1, None).unwrap(),
        parent,
        "NULL: the parent"
    );
    assert!(m.target_test(run, 1, Some(1)).unwrap().is_empty());
    assert_eq!(
        m.target_outcomes(run, 1, Some(0)).unwrap(),
        "",
        "none recorded"
    );
    // With its episodes, a target test keeps their outcomes, task by task in play order.
    use ogr_sim::Outcome::{Collision, Success, Timeout};
    let played = [
        super::fixtures::episode("high/mode0", Success, 1),
        super::fixtures::episode("high/mode2", Collision, 2),
        super::fixtures::episode("high/mode0", Timeout, 3),
        super::fixtures::episode("high/mode2", Success, 4),
    ];
    m.record_target_test(run, 3, Some(0), &branch, &played)
        .unwrap();
    assert_eq!(m.target_outcomes(run, 3, Some(0)).unwrap(), "STCS");
    assert_eq!(m.target_test(run, 3, Some(0)).unwrap(), branch);
    // The chosen branch's history carries its curriculum test, then its target test.
    m.record_evaluation(run, 1, 0, &row("low/mode0", 1.0, 0.0), Some(6.0))
        .unwrap();
    m.record_choice(run, 1, 0).unwrap();
    m.complete_stage(run, 1).unwrap();
    let history = m.stage_history(run).unwrap();
    let tasks: Vec<String> = history[0]
        .metrics
        .iter()
        .map(|t| t.task.to_string())
        .collect();
    assert_eq!(tasks, ["low/mode0", "high/mode0", "high/mode2"]);
    // Resuming after stage 1 forgets stage 2's target tests only.
    m.discard_stages_after(run, 1).unwrap();
    assert!(m.target_test(run, 2, Some(0)).unwrap().is_empty());
    assert!(m.target_test(run, 2, None).unwrap().is_empty());
    assert_eq!(m.target_test(run, 1, None).unwrap(), parent);
}

#[test]
fn a_newer_schema_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.db");
    drop(Memory::open(&path).unwrap());
    let c = rusqlite::Connection::open(&path).unwrap();
    c.pragma_update(None, "user_version", SCHEMA_VERSION + 1)
        .unwrap();
    drop(c);
    assert!(matches!(
        Memory::open(&path),
        Err(MemoryError::TooNew { .. })
    ));
}

/// The writer half of the kill test: run only as a child process by the test below.
#[test]
#[ignore = "child process of killed_writers_leave_a_consistent_file"]
fn child_writer() {
    let Ok(path) = std::env::var("OGR_MEMORY_CHILD") else {
        return;
    };
    let m = Memory::open(std::path::Path::new(&path)).unwrap();
    let run = m.start_run("child", "overtaking", 0, "{}").unwrap();
    let comps: Vec<(String, f64)> = (0..12).map(|i| (format!("c{i}"), i as f64)).collect();
    for i in 0.. {
        let e = EpisodeSummary {
            stage: 1,
            branch: 0,
            episode: i,
            task: "low/mode0".into(),
            outcome: "success".into(),
            ret: 1.0,
            length: 1,
            components: comps.clone(),
        };
        m.record_episode(run, &e).unwrap();
    }
}

#[test]
fn killed_writers_leave_a_consistent_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.db");
    let exe = std::env::current_exe().unwrap();
    let count = |m: &Memory| -> u32 {
        m.runs()
            .unwrap()
            .iter()
            .map(|(r, ..)| m.episode_count(*r, 1, 0).unwrap())
            .sum()
    };
    let mut before = 0;
    // Each child is killed a few ms after it is seen writing, so kills land mid-stream
    // (most of a writer's time is inside an episode's transaction).
    for extra_ms in [0u64, 3, 7, 13, 29] {
        let mut child = std::process::Command::new(&exe)
            .args([
                "--exact",
                "tests::memory::child_writer",
                "--ignored",
                "--nocapture",
                "--test-threads=1",
            ])
            .env("OGR_MEMORY_CHILD", &path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        loop {
            let seen = Memory::open(&path).map(|m| count(&m)).unwrap_or(before);
            if seen > before || std::time::Instant::now() > deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(extra_ms));
        child.kill().unwrap();
        child.wait().unwrap();
        let m = Memory::open(&path).unwrap();
        assert_eq!(m.check_consistency().unwrap(), Vec::<String>::new());
        let after = count(&m);
        assert!(
            after > before,
            "child wrote episodes before it was killed ({before} -> {after})"
        );
        before = after;
    }
}

#[test]
fn concurrent_first_opens_migrate_once() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("race.db");
    std::thread::scope(|s| {
        let hs: Vec<_> = (0..4)
            .map(|_| s.spawn(|| Memory::open(&path).map(|_| ())))
            .collect();
        for h in hs {
            h.join().unwrap().expect("every opener succeeds");
        }
    });
    let m = Memory::open(&path).unwrap();
    assert!(m.check_consistency().unwrap().is_empty());
}

#[test]
fn a_final_evaluation_round_trips_replaces_an_earlier_one_and_reaches_an_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.db");
    // A file of the schema before final evaluations (v5) gains the table on open.
    {
        let c = rusqlite::Connection::open(&path).unwrap();
        for m in &crate::memory::migrations()[..5] {
            c.execute_batch(m).unwrap();
        }
        c.pragma_update(None, "user_version", 5).unwrap();
    }
    let m = Memory::open(&path).unwrap();
    let run = m.start_run("r", "overtaking", 7, "{}").unwrap();
    assert_eq!(m.final_evaluation(run, "final").unwrap(), None);
    let row = |density: &str, sr: f64| ogr_agents::tasks::TaskMetrics {
        task: density.parse().unwrap(),
        episodes: 40,
        success_rate: sr,
        collision_rate: 1.0 - sr,
        timeout_rate: 0.0,
        off_road_rate: 0.25 * (1.0 - sr),
        mean_return: 0.0,
    };
    let first = vec![row("empty", 1.0), row("high", 0.5)];
    let untrained = vec![row("empty", 0.1), row("high", 0.0)];
    m.record_final_evaluation(
        run,
        &[
            ("final", "checkpoints/stage2/branch1", &first),
            ("untrained", "checkpoints/initial", &untrained),
        ],
    )
    .unwrap();
    assert_eq!(
        m.final_evaluation(run, "final").unwrap(),
        Some(("checkpoints/stage2/branch1".to_string(), first))
    );
    assert_eq!(
        m.final_evaluation(run, "untrained").unwrap(),
        Some(("checkpoints/initial".to_string(), untrained.clone()))
    );
    // Evaluated again, the run keeps the last evaluation only.
    let again = vec![row("empty", 0.9)];
    m.record_final_evaluation(run, &[("final", "checkpoints/stage4/branch0", &again)])
        .unwrap();
    assert_eq!(
        m.final_evaluation(run, "final").unwrap(),
        Some(("checkpoints/stage4/branch0".to_string(), again))
    );
    assert_eq!(m.final_evaluation(run, "untrained").unwrap(), None);
}
