//! `ogr sim render …` and `ogr bench sim`: watch a scenario, measure the world.

use clap::{Args, Subcommand};
use ogr_engine::train_config::Target;
use ogr_sim::scenario::{TaskMode, Turn};
use ogr_sim::{Outcome, Scenario, Task};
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
    /// A scenario as `ogr train` names it (`overtaking`, `merging`,
    /// `intersection-left`, `-straight`, `-right`), or `intersection`.
    #[arg(long, value_parser = scenario_name)]
    scenario: (Scenario, Option<Turn>),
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

/// `--scenario`: a target name of `ogr train`, or a bare scenario name.
fn scenario_name(s: &str) -> Result<(Scenario, Option<Turn>), String> {
    if let Ok(t) = Target::parse(s) {
        return Ok((t.scenario, t.turn));
    }
    s.parse::<Scenario>().map(|sc| (sc, None)).map_err(|_| {
        format!(
            "unknown scenario `{s}`; expected one of {}, intersection",
            Target::NAMES.join(", ")
        )
    })
}

/// How a rendered episode ended, in words.
fn ended(outcome: Option<Outcome>) -> String {
    match outcome {
        Some(o) => format!("ended in {o}"),
        None => "still running at the step limit".to_string(),
    }
}

/// `n` and the noun, singular for one.
pub fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// Runs a simulator subcommand.
pub fn run(cmd: SimCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        SimCommand::Render(a) => {
            let (scenario, turn) = a.scenario;
            if let (Some(want), TaskMode::Turn(got)) = (turn, a.task.mode) {
                if want != got {
                    anyhow::bail!(
                        "--task {} is a {} movement, but --scenario names intersection-{}",
                        a.task,
                        got.name(),
                        want.name()
                    );
                }
            }
            let summary =
                ogr_sim::render::render_demo_clip(scenario, a.task, a.seed, a.steps, &a.out)?;
            println!(
                "{}: {} {} seed {}: {} over {}, {}",
                summary.path.display(),
                summary.scenario,
                summary.task,
                summary.seed,
                count(summary.frames, "frame"),
                count(summary.steps, "step"),
                ended(summary.outcome)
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
