//! Discrete SAC learns CartPole: mean return ≥ 195 over the last 20 episodes within 200,000
//! environment steps (fixed seed).

use std::ops::ControlFlow;
use std::time::Instant;

use ogr_policy::{CartPole, Sac, SacConfig, VecEnv};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[test]
fn sac_reaches_195_on_cartpole_within_200k_steps() {
    // Small networks train fastest on one thread; this binary holds a single test.
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let seed = 1;
    let mut envs = VecEnv::new(vec![CartPole::new()], seed).unwrap();
    let mut sac = Sac::new(SacConfig::cartpole(), 4, &[2], seed).unwrap();
    let start = Instant::now();
    let mut reached = None;
    let summary = sac
        .train(&mut envs, 200_000, &mut |p| match p.mean_return_last(20) {
            Some(m) if m >= 195.0 => {
                reached = Some((p.env_steps, m));
                ControlFlow::Break(())
            }
            _ => ControlFlow::Continue(()),
        })
        .unwrap();
    eprintln!(
        "SAC CartPole: reached {reached:?}, {} updates, {:.1} s, {summary:?}",
        sac.updates(),
        start.elapsed().as_secs_f64()
    );
    let (steps, mean) =
        reached.expect("SAC did not reach a mean return of 195 within 200,000 steps");
    assert!(steps <= 200_000 && mean >= 195.0);
}
