//! Record → replay gives identical parsed outputs; a miss fails clearly.

use super::fixtures::*;
use crate::agents::{AcceptAll, Agents, Call};
use crate::backend::{Heuristic, Record, Replay};
use crate::prompts::Prompts;
use crate::vlm::{Role, VlmError};
use ogr_sandbox::Limits;
use ogr_sim::Scenario;

#[test]
fn record_then_replay_gives_the_same_parsed_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("calls.jsonl");
    let prompts = Prompts::embedded();
    let registry = registry();
    let run = |a: &Agents<'_>| {
        let an = a
            .analyse_reward(
                &reward_analyst(
                    Scenario::Overtaking,
                    vec![metrics("low/mode1", 0.4, 0.4, 0.1)],
                ),
                Call::text(2, 0, 5),
            )
            .unwrap()
            .value;
        let rewards: Vec<_> = (0..3)
            .map(|b| {
                a.generate_reward(
                    &reward_generator(Scenario::Overtaking, an.clone(), vec![]),
                    &registry,
                    &Limits::default(),
                    &AcceptAll,
                    Call::text(2, b, 100 + b as u64),
                )
                .unwrap()
                .value
            })
            .collect();
        (an, rewards)
    };
    let recorder = Record::new(Heuristic, &file).unwrap();
    let recorded = run(&Agents::new(&recorder, &prompts));
    drop(recorder);
    let replay = Replay::open(&file).unwrap();
    assert_eq!(replay.len(), 4);
    let replayed = run(&Agents::new(&replay, &prompts));
    assert_eq!(recorded, replayed);

    let miss = Agents::new(&replay, &prompts)
        .analyse_reward(
            &reward_analyst(Scenario::Overtaking, vec![]),
            Call::text(9, 0, 5),
        )
        .unwrap_err();
    match miss.kind {
        crate::agents::AgentErrorKind::Vlm(VlmError::ReplayMiss { role, key, .. }) => {
            assert_eq!(role, Role::RewardAnalyst);
            assert_eq!(key.stage, 9);
        }
        other => panic!("expected a replay miss, got {other}"),
    }
    std::fs::write(&file, "not json\n").unwrap();
    assert!(Replay::open(&file)
        .unwrap_err()
        .to_string()
        .contains("line 1"));
}

#[test]
fn scorer_calls_for_different_clips_replay_separately() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("scores.jsonl");
    let prompts = Prompts::embedded();
    let clip = |outcome: &str| crate::context::ScorerContext {
        behaviour_text: String::new(),
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        clip: crate::context::ClipInfo {
            branch: 0,
            task: "low/mode0".parse().unwrap(),
            outcome: ogr_sim::Outcome::from_name(outcome).unwrap(),
            steps: 10,
            mean_speed_ratio: 0.9,
            min_ttc: 5.0,
            mean_abs_jerk: 0.5,
            lane_changes: 1,
            progress_ratio: 0.5,
            behaviour: Default::default(),
        },
    };
    let call = |item| Call {
        key: crate::vlm::CallKey {
            stage: 1,
            branch: 0,
            attempt: 0,
            item,
        },
        seed: 0,
        images: &[],
    };
    let scores = |a: &Agents<'_>| -> Vec<f64> {
        ["success", "collision"]
            .iter()
            .enumerate()
            .map(|(i, o)| a.score(&clip(o), call(i as u32)).unwrap().value.score)
            .collect()
    };
    let rec = Record::new(Heuristic, &file).unwrap();
    let recorded = scores(&Agents::new(&rec, &prompts));
    assert!(recorded[0] > recorded[1]);
    assert_eq!(
        scores(&Agents::new(&Replay::open(&file).unwrap(), &prompts)),
        recorded
    );
}

#[test]
fn agents_run_the_parallel_branches_on_threads() {
    fn assert_sync<T: Sync>(_: &T) {}
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    assert_sync(&agents);
    let registry = registry();
    let an = agents
        .analyse_reward(
            &reward_analyst(Scenario::Merging, vec![]),
            Call::text(1, 0, 0),
        )
        .unwrap()
        .value;
    let ctx = reward_generator(Scenario::Merging, an, vec![]);
    let parallel: Vec<String> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..5u32)
            .map(|b| {
                let (agents, ctx, registry) = (&agents, &ctx, &registry);
                s.spawn(move || {
                    agents
                        .generate_reward(
                            ctx,
                            registry,
                            &Limits::default(),
                            &AcceptAll,
                            Call::text(1, b, b as u64),
                        )
                        .unwrap()
                        .value
                        .script
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let serial: Vec<String> = (0..5u32)
        .map(|b| {
            agents
                .generate_reward(
                    &ctx,
                    &registry,
                    &Limits::default(),
                    &AcceptAll,
                    Call::text(1, b, b as u64),
                )
                .unwrap()
                .value
                .script
        })
        .collect();
    assert_eq!(
        parallel, serial,
        "deterministic for a seed, whatever the thread"
    );
}

#[test]
fn a_recorded_failure_replays_as_a_failure_and_images_do_not_change_heuristic_replies() {
    use crate::vlm::{CallKey, Message, Part, Sampling, Speaker, Vlm, VlmRequest};
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("fail.jsonl");
    let rec = Record::new(Scripted::new(&[]), &file).unwrap();
    let req = |parts: Vec<Part>| VlmRequest {
        role: Role::Scorer,
        system: "s".into(),
        messages: vec![Message {
            role: Speaker::User,
            parts,
        }],
        sampling: Sampling::default(),
        response_schema: None,
        key: CallKey::default(),
    };
    assert!(rec.call(&req(vec![Part::Text("x".into())])).is_err());
    let e = Replay::open(&file).unwrap().call(&req(vec![])).unwrap_err();
    assert!(
        matches!(e, VlmError::Recording { .. }) && e.to_string().contains("recorded call failed"),
        "{e}"
    );

    // The heuristic reads numbers, not pixels.
    let prompts = Prompts::embedded();
    let ctx = crate::context::ScorerContext {
        behaviour_text: String::new(),
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        clip: crate::context::ClipInfo {
            branch: 0,
            task: "low/mode0".parse().unwrap(),
            outcome: ogr_sim::Outcome::from_name("success").unwrap(),
            steps: 10,
            mean_speed_ratio: 0.9,
            min_ttc: 5.0,
            mean_abs_jerk: 0.5,
            lane_changes: 1,
            progress_ratio: 1.0,
            behaviour: Default::default(),
        },
    };
    let user = prompts.render(Role::Scorer, &ctx).unwrap().user;
    let plain = Heuristic
        .call(&req(vec![Part::Text(user.clone())]))
        .unwrap()
        .text;
    let with_frames = Heuristic
        .call(&req(vec![
            Part::Text(user),
            Part::Png(vec![1, 2, 3]),
            Part::Png(vec![4, 5]),
        ]))
        .unwrap()
        .text;
    assert_eq!(plain, with_frames);
    let e = Heuristic
        .call(&req(vec![Part::Text("no data here".into())]))
        .unwrap_err();
    assert!(e.to_string().contains("no ```json context block"), "{e}");
}
