//! `ogr bench train`: a fixed slice of the paper preset, timed, so a change to the
//! training path can be measured in minutes instead of a half-hour paper run.
//!
//! The slice is one stage of the paper preset (its networks, PPO settings, MPC controller,
//! 5 branches on their own threads, tests and target tests) with 200 training episodes
//! per branch and the embedded heuristic agents; the run directory is a temporary one.
//! It prints training episodes per second of wall time and where the thread time went.

use clap::Args;
use ogr_agents::backend::Heuristic;
use ogr_agents::prompts::Prompts;
use ogr_engine::stage_loop::{self, PhaseTimes, Quiet, RunOutcome, TrainOptions};
use ogr_engine::train_config::{Preset, Schedule, TrainConfig};
use ogr_sandbox::ReviewStore;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use super::Context;

/// `ogr bench train` arguments.
#[derive(Args)]
pub struct BenchTrainArgs {
    /// A smoke-test slice (2 branches × 10 episodes, few tests) instead of the full one.
    #[arg(long)]
    quick: bool,
    /// The master seed.
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 7)]
    seed: u64,
    /// Keep the run in this directory (by default a temporary one, removed afterwards).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The slice: one stage of the paper preset, `quick` a much smaller one.
pub fn slice(quick: bool, seed: u64) -> TrainConfig {
    let paper = TrainConfig::preset(Preset::Paper);
    let (episodes, branches) = if quick {
        (10, 2)
    } else {
        (200, paper.branches)
    };
    let mut cfg = TrainConfig {
        seed,
        schedule: Schedule {
            total_episodes: episodes,
            orchestrate_every: episodes,
            reward_every: episodes,
            curriculum_every: episodes / 2,
        },
        branches,
        // The evaluation tables before and after the run are not training: the fewest
        // episodes they take.
        eval_episodes: 1,
        ..paper
    };
    if quick {
        cfg.test_episodes = 2;
        cfg.target_test_episodes = 2;
        cfg.clips_per_branch = 1;
    }
    cfg
}

/// Runs `ogr bench train`.
pub fn run(ctx: &Context, args: BenchTrainArgs) -> anyhow::Result<ExitCode> {
    let cfg = slice(args.quick, args.seed);
    let dir = match &args.out {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!(
            "ogr-bench-train-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        )),
    };
    let (branches, episodes) = (cfg.branches, cfg.schedule.reward_every);
    println!(
        "bench train: 1 stage × {branches} branch(es) × {episodes} episodes of the paper preset on {} (seed {}, {} core(s), load {})",
        cfg.scenario,
        cfg.seed,
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        load_average()
    );
    let prompts = Prompts::embedded();
    let opts = TrainOptions {
        registry: ctx.registry_source()?,
        reviews: ReviewStore::new(dir.join("reviews")),
        vlm: &Heuristic,
        prompts: &prompts,
        pause_for_review: false,
        review_poll: Duration::from_secs(2),
        observer: &Quiet,
        executor: &ogr_engine::executor::Local,
    };
    let t = Instant::now();
    let outcome = stage_loop::start(&dir, cfg, &opts);
    let wall = t.elapsed().as_secs_f64();
    if args.out.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let outcome = outcome?;
    print!("{}", report(&outcome, wall));
    Ok(ExitCode::SUCCESS)
}

/// The figures: episodes per second, then the phases.
fn report(outcome: &RunOutcome, wall: f64) -> String {
    let stage: f64 = outcome.stages.iter().map(|s| s.seconds).sum();
    // Branches train whole rollouts, so each trains at least the stage's episodes.
    let episodes: u32 = outcome
        .stages
        .iter()
        .flat_map(|s| &s.branches)
        .map(|b| b.episodes)
        .sum();
    let p: &PhaseTimes = &outcome.phases;
    let s = |d: Duration| d.as_secs_f64();
    let threads = s(p.simulation) + s(p.reward) + s(p.policy_inference) + s(p.policy_updates);
    let share = |d: Duration| 100.0 * s(d) / threads.max(f64::MIN_POSITIVE);
    let mut out = format!(
        "{episodes} training episodes in a {stage:.1} s stage: {:.2} episodes/s ({wall:.1} s wall with the evaluations before and after; load {})\n",
        f64::from(episodes) / stage.max(f64::MIN_POSITIVE),
        load_average()
    );
    out += &format!(
        "training thread time {threads:.1} s over {} steps:\n",
        p.steps
    );
    for (name, d) in [
        ("MPC", p.mpc),
        ("simulation without MPC", p.simulation.saturating_sub(p.mpc)),
        ("reward", p.reward),
        ("policy forward (rollouts)", p.policy_inference),
        ("PPO updates", p.policy_updates),
    ] {
        out += &format!("  {name:<27} {:>8.1} s {:>5.1} %\n", s(d), share(d));
    }
    out += &format!(
        "besides training: tests {:.1} s, agents {:.2} s, clips {:.1} s\n",
        s(p.testing),
        s(p.agents),
        s(p.rendering)
    );
    out
}

/// The 1-, 5- and 15-minute load averages, or "unknown" off Linux.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slices_are_valid_one_stage_paper_runs() {
        for quick in [false, true] {
            let cfg = slice(quick, 3);
            cfg.validate().unwrap();
            assert_eq!(cfg.schedule.stages(), 1);
            let paper = TrainConfig::preset(Preset::Paper);
            assert_eq!(
                (cfg.ppo.clone(), cfg.controller),
                (paper.ppo, paper.controller)
            );
        }
        assert_eq!(slice(false, 3).branches, 5);
    }
}
