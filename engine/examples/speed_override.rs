//! Where a trained overtaking policy's failures come from: its greedy actions as they
//! are, with the lane-change head held at "keep", with the speed head taken from the
//! simulator's lane-keeping rule, and the rule alone, on the high-density tasks.
//!
//! `cargo run --release -p ogr-engine --example speed_override -- POLICY_DIR [k] [episodes]`
//! (`k`: simulation steps each decision is held for; the MPC executor throughout).

use ogr_policy::{ActMode, Learner};
use ogr_sim::env::{lane_keeping_driver, Env, EnvConfig};
use ogr_sim::scenario::Scenario;
use ogr_sim::{Action, Outcome, Task};
use std::error::Error;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: speed_override POLICY_DIR [k] [episodes]")?;
    let k: usize = args.get(2).map_or(Ok(1), |a| a.parse())?.max(1);
    let n: u64 = args.get(3).map_or(Ok(30), |a| a.parse())?;
    let mut policy = Learner::load(std::path::Path::new(path))?;
    let layout = ogr_sim::observation::Layout::for_len(policy.observation_len())
        .ok_or("the policy's input size matches no observation layout")?;
    let cfg = EnvConfig {
        observation: layout,
        ..EnvConfig::default()
    };
    let mut env = Env::new(Scenario::Overtaking, cfg)?;
    let mut obs = vec![0.0f32; env.observation_len()];
    println!("| driver | task | SR | CR | TOR |\n|---|---|---:|---:|---:|");
    for mode in [
        "policy",
        "policy, lane kept",
        "policy, rule's speed",
        "rule",
    ] {
        for name in ["high/mode0", "high/mode1", "high/mode2"] {
            let task: Task = name.parse()?;
            let (mut success, mut crash, mut timeout) = (0, 0, 0);
            for seed in 0..n {
                let mut signals = env.reset(1000 + seed, task, &mut obs)?;
                let mut action = Action::CRUISE;
                for step in 0.. {
                    if step % k == 0 {
                        let p = policy.act(&obs, ActMode::Greedy)?;
                        let learned = Action::from_indices([p[0], p[1], p[2]])?;
                        let rule = lane_keeping_driver(&signals);
                        action = match mode {
                            "policy" => learned,
                            "policy, lane kept" => Action {
                                lane_change: 1,
                                ..learned
                            },
                            "policy, rule's speed" => Action {
                                speed: rule.speed,
                                ..learned
                            },
                            _ => rule,
                        };
                    }
                    let out = env.step(action, &mut obs)?;
                    signals = out.signals;
                    match out.outcome {
                        Some(Outcome::Success) => success += 1,
                        Some(Outcome::Timeout) => timeout += 1,
                        Some(_) => crash += 1,
                        None => continue,
                    }
                    break;
                }
            }
            println!("| {mode} | {name} | {success}/{n} | {crash} | {timeout} |");
        }
    }
    Ok(())
}
