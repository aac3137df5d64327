//! `ogr sim render …` and `ogr bench sim`: watch a scenario, measure the world.

use clap::{Args, Subcommand};
use ogr_sim::{Scenario, Task};
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulator subcommands.
#[derive(Subcommand)]
pub enum SimCommand {
    /// Render a scenario driven by the built-in lane-keeping driver to a GIF (or a PNG).
    Render(RenderArgs),
}

/// Arguments of `ogr sim render`.
#[derive(Args)]
pub struct RenderArgs {
    /// `overtaking`, `merging` or `intersection`.
    #[arg(long)]
    scenario: Scenario,
    /// A task such as `high/mode2` (overtaking, merging) or `medium/left` (intersection).
    #[arg(long)]
    task: Task,
    /// The episode seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Steps to simulate at most.
    #[arg(long, default_value_t = 300)]
    steps: usize,
    /// The output file: `.gif` for a clip, `.png` for the last frame.
    #[arg(long)]
    out: PathBuf,
}

/// Runs a simulator subcommand.
pub fn run(cmd: SimCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        SimCommand::Render(a) => {
            let summary =
                ogr_sim::render::render_demo_clip(a.scenario, a.task, a.seed, a.steps, &a.out)?;
            println!(
                "{}: {} {} seed {}: {} frames over {} steps, outcome {:?}",
                summary.path.display(),
                summary.scenario,
                summary.task,
                summary.seed,
                summary.frames,
                summary.steps,
                summary.outcome
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `ogr bench sim [--quick]`: the world-step, MPC (counters: solves, QP iterations, the
/// condensing / QP split; both QP methods at 5, 10 and 20 moves) and closed-loop figures.
pub fn bench(quick: bool) -> anyhow::Result<ExitCode> {
    let cfg = if quick {
        ogr_sim::bench::BenchConfig::quick()
    } else {
        ogr_sim::bench::BenchConfig::default()
    };
    print!("{}", ogr_sim::bench::run(&cfg)?);
    Ok(ExitCode::SUCCESS)
}
