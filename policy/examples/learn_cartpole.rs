//! Trains a learner on CartPole and prints its learning curve, for tuning.
//!
//! `cargo run --release -p ogr-policy --example learn_cartpole -- ALGO [seed] [envs] [JSON] [nostop]`
//! where ALGO is `ppo`, `dqn` or `sac` and JSON overrides fields of the learner's test
//! preset, e.g. `'{"lr": 0.001}'`. Stops at a mean return of 475 (PPO) or 195 over the
//! last 20 episodes (never with `nostop`), or after 200,000 steps.

use std::ops::ControlFlow;
use std::time::Instant;

use ogr_policy::agent::Progress;
use ogr_policy::{CartPole, Dqn, DqnConfig, Ppo, PpoConfig, Sac, SacConfig, VecEnv};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn merged<C: serde::Serialize + serde::de::DeserializeOwned>(
    base: C,
    overrides: Option<&String>,
) -> C {
    let mut value = serde_json::to_value(base).unwrap();
    if let Some(text) = overrides {
        let o: serde_json::Value = serde_json::from_str(text).expect("JSON overrides");
        for (k, v) in o.as_object().expect("a JSON object") {
            value[k] = v.clone();
        }
    }
    serde_json::from_value(value).expect("a valid config")
}

fn main() -> ogr_policy::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let algo = args
        .first()
        .map(String::as_str)
        .unwrap_or("ppo")
        .to_string();
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1);
    let n_envs: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(8);
    let target = if args.get(4).map(String::as_str) == Some("nostop") {
        f64::INFINITY
    } else if algo == "ppo" {
        475.0
    } else {
        195.0
    };
    let envs = (0..n_envs).map(|_| CartPole::new()).collect();
    let mut envs = VecEnv::new(envs, seed)?;
    let start = Instant::now();
    let mut last_print = 0;
    let mut cb = |p: &Progress<'_>| {
        if p.env_steps >= last_print + 10_000 {
            last_print = p.env_steps;
            println!(
                "steps {:>6} mean20 {:?} {:?}",
                p.env_steps,
                p.mean_return_last(20),
                p.stats
            );
        }
        match p.mean_return_last(20) {
            Some(m) if m >= target => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        }
    };
    let summary = match algo.as_str() {
        "ppo" => Ppo::new(merged(PpoConfig::cartpole(), args.get(3)), 4, &[2], seed)?
            .train(&mut envs, 200_000, &mut cb)?,
        "dqn" => Dqn::new(merged(DqnConfig::cartpole(), args.get(3)), 4, &[2], seed)?
            .train(&mut envs, 200_000, &mut cb)?,
        "sac" => Sac::new(merged(SacConfig::cartpole(), args.get(3)), 4, &[2], seed)?
            .train(&mut envs, 200_000, &mut cb)?,
        other => panic!("unknown algorithm {other}"),
    };
    println!(
        "{algo}: {summary:?} in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
