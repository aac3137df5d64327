//! How often a hazard is missing from the policy's observation, per layout.
//!
//! A *hazard* is a vehicle in a lane next to the ego's (by the lane graph), within 60 m
//! of it, closing at a time to collision under 4 s along the lane. Over dense-traffic
//! overtaking episodes driven by the lane-keeping rule, by a random driver (an untrained
//! policy's behaviour) and by a rule that changes lanes every few seconds, it counts the
//! steps with a hazard and how many hazards no row of the observation shows.
//!
//! ```sh
//! cargo run --release -p ogr-sim --example hazard_coverage -- [EPISODES_PER_MODE]
//! ```

use ogr_sim::action::Action;
use ogr_sim::env::{lane_keeping_driver, Controller, Env, EnvConfig};
use ogr_sim::observation::{slots, Layout};
use ogr_sim::scenario::{Scenario, Task};
use ogr_sim::signals::Signals;
use ogr_sim::vehicle::CAR_LENGTH;
use ogr_sim::world::{World, EGO_LENGTH};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Hazard radius (m) and time-to-collision threshold (s).
const RADIUS: f64 = 60.0;
const TTC: f64 = 4.0;

#[derive(Clone, Copy)]
enum Driver {
    Rule,
    Random,
    LaneChanger,
}

impl Driver {
    fn name(self) -> &'static str {
        match self {
            Driver::Rule => "lane-keeping rule",
            Driver::Random => "random actions",
            Driver::LaneChanger => "rule + lane change every 3 s",
        }
    }

    fn act(self, sig: &Signals, step: usize, rng: &mut ChaCha8Rng) -> Action {
        match self {
            Driver::Rule => lane_keeping_driver(sig),
            Driver::Random => Action {
                waypoint: rng.random_range(0..5),
                speed: rng.random_range(0..5),
                lane_change: rng.random_range(0..3),
            },
            Driver::LaneChanger => {
                let mut a = lane_keeping_driver(sig);
                if step.is_multiple_of(30) {
                    a.lane_change = if rng.random_bool(0.5) { 0 } else { 2 };
                }
                a
            }
        }
    }
}

/// Indices of the hazards of this step.
fn hazards(w: &World, out: &mut Vec<usize>) {
    out.clear();
    let Some((lane, pr)) = w.ego_lane() else {
        return;
    };
    let l = &w.net.lanes[lane];
    let ego = w.ego_pose();
    let dir = ogr_sim::geometry::heading_vec(pr.heading);
    let ego_v = w.ego.v * (ego.psi - pr.heading).cos();
    for (i, (sv, p)) in w.traffic.vehicles.iter().zip(&w.traffic.poses).enumerate() {
        let beside = [l.left, l.right].iter().flatten().any(|&n| sv.occupies(n));
        if !beside || (p.pos - ego.pos).norm() > RADIUS {
            continue;
        }
        let x = (p.pos - ego.pos).dot(&dir);
        let sv_v = sv.v * (p.psi - pr.heading).cos();
        let closing = if x > 0.0 { ego_v - sv_v } else { sv_v - ego_v };
        let gap = (x.abs() - 0.5 * (EGO_LENGTH + CAR_LENGTH)).max(0.1);
        if closing > 0.0 && gap / closing < TTC {
            out.push(i);
        }
    }
}

fn main() {
    let episodes: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    println!("dense-traffic overtaking, {episodes} episodes per speed mode and driver; a hazard: a vehicle in a neighbouring lane within {RADIUS} m, time to collision < {TTC} s\n");
    println!("| driver | layout | steps | steps with a hazard | hazards | missing from the observation |");
    println!("|---|---|---:|---:|---:|---:|");
    let mut found = Vec::new();
    for driver in [Driver::Rule, Driver::Random, Driver::LaneChanger] {
        for layout in [Layout::Nearest, Layout::Lanes] {
            let cfg = EnvConfig {
                controller: Controller::PurePursuit,
                observation: layout,
                ..EnvConfig::default()
            };
            let mut env = Env::new(Scenario::Overtaking, cfg).expect("env");
            let mut obs = vec![0.0f32; env.observation_len()];
            let (mut steps, mut hazard_steps, mut total, mut missing) = (0u64, 0u64, 0u64, 0u64);
            for mode in ["mode0", "mode1", "mode2"] {
                let task: Task = format!("high/{mode}").parse().expect("task");
                for seed in 0..episodes {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
                    let mut sig = env.reset(seed, task, &mut obs).expect("reset");
                    for k in 0.. {
                        let a = driver.act(&sig, k, &mut rng);
                        let st = env.step(a, &mut obs).expect("step");
                        sig = st.signals;
                        steps += 1;
                        let w = env.world().expect("world");
                        hazards(w, &mut found);
                        if !found.is_empty() {
                            hazard_steps += 1;
                            let shown = slots(w, layout);
                            total += found.len() as u64;
                            missing +=
                                found.iter().filter(|i| !shown.contains(&Some(**i))).count() as u64;
                        }
                        if st.outcome.is_some() {
                            break;
                        }
                    }
                }
            }
            println!(
                "| {} | {} | {steps} | {hazard_steps} | {total} | {missing} ({:.1} %) |",
                driver.name(),
                layout.name(),
                100.0 * missing as f64 / total.max(1) as f64
            );
        }
    }
}
