//! PPO learns CartPole: mean return ≥ 475 over the last 20 episodes within 200,000 steps.

use std::ops::ControlFlow;
use std::time::Instant;

use ogr_policy::{ActMode, CartPole, Ppo, PpoConfig, VecEnv};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[test]
fn ppo_solves_cartpole_within_200k_steps() {
    // Small networks train fastest on one thread (candle's gemm otherwise spreads every
    // small matmul over rayon). This binary holds a single test, so nothing races the call.
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let seed = 1;
    let envs = (0..8).map(|_| CartPole::new()).collect();
    let mut envs = VecEnv::new(envs, seed).unwrap();
    let mut ppo = Ppo::new(PpoConfig::cartpole(), 4, &[2], seed).unwrap();
    let start = Instant::now();
    let mut reached = None;
    let summary = ppo
        .train(&mut envs, 200_000, &mut |p| {
            if p.updates % 2000 == 0 {
                eprintln!(
                    "steps {:>6} mean20 {:?} stats {:?}",
                    p.env_steps,
                    p.mean_return_last(20),
                    p.stats
                );
            }
            match p.mean_return_last(20) {
                Some(m) if m >= 475.0 => {
                    reached = Some((p.env_steps, m));
                    ControlFlow::Break(())
                }
                _ => ControlFlow::Continue(()),
            }
        })
        .unwrap();
    eprintln!(
        "PPO CartPole: reached {reached:?} after {} steps, {} updates, {:.1} s, {summary:?}",
        ppo.env_steps(),
        ppo.updates(),
        start.elapsed().as_secs_f64()
    );
    let (steps, mean) =
        reached.expect("PPO did not reach a mean return of 475 within 200,000 steps");
    assert!(steps <= 200_000 && mean >= 475.0);
    // The trained policy balances the pole greedily too.
    let mut learner = ogr_policy::Learner::Ppo(Box::new(ppo));
    let mut eval_envs = VecEnv::new(vec![CartPole::new()], 12345).unwrap();
    let episodes = learner
        .evaluate(&mut eval_envs, 5, ActMode::Greedy)
        .unwrap();
    let total = episodes.iter().map(|e| e.episode_return).sum::<f64>() / episodes.len() as f64;
    eprintln!("greedy mean return over 5 episodes {total}");
    assert!(total >= 195.0, "greedy return {total}");
}
