//! A trial episode scored by a reward program: the return is the sum of the reward over
//! every simulation step the episode took (as in training), the driver's episode is the
//! same with and without scoring, and a reward that fails on a step scores nothing.

use super::fixtures::registry;
use crate::trial::{self, mean_return, DecisionTimes, Driver, TrialReward};
use ogr_sandbox::{Limits, RewardProgram, ScriptSource};
use ogr_sim::env::{Controller, EnvConfig};
use ogr_sim::{Env as SimEnv, Scenario, Task};

fn sim() -> crate::bridge::Simulation {
    let cfg = EnvConfig {
        controller: Controller::PurePursuit,
        ..EnvConfig::default()
    };
    SimEnv::new(Scenario::Overtaking, cfg).unwrap().into()
}

fn scorer(script: &str) -> TrialReward {
    let r = registry();
    let program =
        RewardProgram::compile(&ScriptSource::rhai("t", script), &r, &Limits::default()).unwrap();
    TrialReward::new(&r, program).unwrap()
}

#[test]
fn a_scored_trial_episode_returns_its_reward_summed_over_every_step() {
    let task: Task = "low/mode1".parse().unwrap();
    let mut times = DecisionTimes::default();
    let plain = trial::play(
        &mut Driver::LaneKeepingRule,
        &mut sim(),
        task,
        11,
        2,
        None,
        &mut times,
    )
    .unwrap();
    // One per step: the return counts the steps, decisions held or not.
    let mut count = scorer("fn reward(obs) { #{ step: 1.0 } }");
    let (episode, ret) = count
        .play(
            &mut Driver::LaneKeepingRule,
            &mut sim(),
            task,
            11,
            2,
            &mut times,
        )
        .unwrap();
    assert_eq!(episode, plain, "scoring does not change the episode");
    assert_eq!(ret, Some(f64::from(plain.info.steps)));
    // The same scorer scores its next episode from zero.
    let (_, again) = count
        .play(
            &mut Driver::LaneKeepingRule,
            &mut sim(),
            task,
            11,
            2,
            &mut times,
        )
        .unwrap();
    assert_eq!(again, ret);
    // A reward of the speed: the return is the speed summed, not a count.
    let (_, speed) = scorer("fn reward(obs) { #{ speed: obs.ego_speed } }")
        .play(
            &mut Driver::LaneKeepingRule,
            &mut sim(),
            task,
            11,
            2,
            &mut times,
        )
        .unwrap();
    let speed = speed.unwrap();
    assert!(
        speed > 0.0 && speed != f64::from(plain.info.steps),
        "{speed}"
    );
    // A reward that fails on a step scores nothing; the episode is still played out.
    let (failed, none) =
        scorer("fn reward(obs) { #{ bad: 1.0 / (obs.ego_speed - obs.ego_speed) } }")
            .play(
                &mut Driver::LaneKeepingRule,
                &mut sim(),
                task,
                11,
                2,
                &mut times,
            )
            .unwrap();
    assert_eq!(none, None);
    assert_eq!(failed, plain);
    assert_eq!(mean_return(&[Some(2.0), None, Some(4.0)]), 3.0);
    assert_eq!(mean_return(&[None]), 0.0);
}
