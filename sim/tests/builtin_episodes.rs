//! The three built-in scenarios are pinned bit for bit: every task of each, for several
//! seeds and both ego-lane options, runs an episode under a fixed action sequence and
//! hashes every position, heading and speed (the ego's and each vehicle's, as f64 bit
//! patterns), each vehicle's lane, and the outcome. The hashes were recorded from the
//! Rust-coded builders before the scenarios became files (`sim/scenarios/*.toml`), so
//! a file that drifts from today's episodes by one bit fails here.
//!
//! The hashes include libm's sin, cos and atan2, so they hold where they were recorded
//! (x86-64 Linux, glibc), as `mpc_golden.rs`'s do.

#![cfg(all(target_arch = "x86_64", target_os = "linux"))]

use ogr_sim::action::{Action, ACTION_DIMS};
use ogr_sim::env::{Controller, Env, EnvConfig};
use ogr_sim::scenario::{Scenario, ScenarioOptions};

#[path = "common/fnv.rs"]
mod fnv;
use fnv::Fnv;

/// Steps per episode at most (enough for lane changes, merges and crossings to start).
const STEPS: usize = 120;

/// Hashes one episode of `env` (already configured) for `task` and `seed`.
fn episode(env: &mut Env, task: ogr_sim::Task, seed: u64, h: &mut Fnv) {
    let mut obs = vec![0.0f32; env.observation_len()];
    env.reset(seed, task, &mut obs).expect("reset");
    // A fixed pseudo-random action sequence, the same for every episode of a seed.
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    for _ in 0..STEPS {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let idx = [
            (state % ACTION_DIMS[0] as u64) as usize,
            ((state >> 8) % ACTION_DIMS[1] as u64) as usize,
            // Mostly keep the lane: a change every few steps at most.
            if (state >> 16).is_multiple_of(8) {
                ((state >> 24) % 3) as usize
            } else {
                1
            },
        ];
        let step = env
            .step(Action::from_indices(idx).expect("action"), &mut obs)
            .expect("step");
        let w = env.world().expect("world");
        h.f(w.ego.x);
        h.f(w.ego.y);
        h.f(w.ego.psi);
        h.f(w.ego.v);
        for (v, p) in w.traffic.vehicles.iter().zip(&w.traffic.poses) {
            h.word(v.lane as u64);
            h.word(v.active as u64);
            h.f(v.s);
            h.f(v.v);
            h.f(p.pos.x);
            h.f(p.pos.y);
            h.f(p.psi);
        }
        if let Some(o) = step.outcome {
            h.word(o.letter() as u64);
            break;
        }
    }
    for x in &obs {
        h.word(x.to_bits() as u64);
    }
}

/// The hash of every task of `scenario` for seeds 0..3 (both ego-lane options).
fn scenario_hash(scenario: Scenario) -> u64 {
    let mut h = Fnv::new();
    for random_ego_lane in [false, true] {
        let cfg = EnvConfig {
            controller: Controller::PurePursuit,
            options: ScenarioOptions { random_ego_lane },
            ..EnvConfig::default()
        };
        let mut env = Env::new(scenario, cfg).expect("env");
        for task in scenario.tasks() {
            for seed in 0..3u64 {
                episode(&mut env, task, seed, &mut h);
            }
        }
    }
    h.0
}

#[test]
fn builtin_episodes_are_unchanged() {
    let got: Vec<(Scenario, u64)> = Scenario::ALL
        .iter()
        .map(|&s| (s, scenario_hash(s)))
        .collect();
    let pinned = [
        (Scenario::Overtaking, 0x49d9_ad5e_a0c3_313f),
        (Scenario::Merging, 0xb3eb_c53c_a2e6_3869),
        (Scenario::Intersection, 0x9a98_e89b_3bc8_4445),
    ];
    let changed: Vec<String> = got
        .iter()
        .zip(pinned)
        .filter(|((_, g), (_, p))| g != p)
        .map(|((s, g), _)| format!("{s} (got {g:#018x})"))
        .collect();
    assert!(
        changed.is_empty(),
        "episodes changed: {}",
        changed.join(", ")
    );
}
