//! Drives every scenario with the built-in lane-keeping driver and prints outcomes.
//! `cargo run -p ogr-sim --release --example drive [episodes]`

use ogr_sim::env::{lane_keeping_driver, Env, EnvConfig};
use ogr_sim::observation::OBS_LEN;
use ogr_sim::scenario::Scenario;
use ogr_sim::signals::Signal;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let mut obs = vec![0.0f32; OBS_LEN];
    for sc in Scenario::ALL {
        for task in sc.tasks() {
            let mut env = Env::new(sc, EnvConfig::default())?;
            let mut counts = std::collections::BTreeMap::new();
            let mut fails = 0;
            let mut steps = 0;
            let mut svc = 0;
            let t0 = std::time::Instant::now();
            for seed in 0..episodes {
                let mut sig = env.reset(seed, task, &mut obs)?;
                loop {
                    let a = lane_keeping_driver(&sig);
                    let st = env.step(a, &mut obs)?;
                    sig = st.signals;
                    if let Some(o) = st.outcome {
                        *counts.entry(o.name()).or_insert(0) += 1;
                        break;
                    }
                }
                let s = env.stats();
                fails += s.mpc_failures;
                steps += s.steps;
                svc += usize::from(s.sv_collisions > 0);
                let _ = sig.get(Signal::Progress);
            }
            let el = t0.elapsed().as_secs_f64();
            println!(
                "{sc:12} {task:16} {counts:?} mpc_fail={fails} sv_coll_eps={svc} steps={steps} {:.0} steps/s",
                steps as f64 / el
            );
        }
    }
    Ok(())
}
