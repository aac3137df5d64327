//! `ogr sim render …` and `ogr bench sim`: watch a scenario, measure the world.

use super::eval::{task_of, Trained};
use super::scenario::{file_target, load_scenario_file};
use clap::{Args, Subcommand};
use ogr_engine::train_config::Target;
use ogr_engine::trial::{self, Capture, DecisionTimes};
use ogr_sim::render::ClipRecorder;
use ogr_sim::scenario::{TaskMode, Turn};
use ogr_sim::{Outcome, Scenario, Task};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Simulator subcommands.
#[derive(Subcommand)]
pub enum SimCommand {
    /// Render a scenario driven by the built-in lane-keeping driver, or by a trained
    /// policy (--policy), to a GIF (or a PNG).
    Render(RenderArgs),
}

/// Arguments of `ogr sim render`.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  ogr sim render --scenario overtaking --task high/mode2 --out demo.gif\n  ogr sim render --policy runs/my-run --task high/mode2 --out policy.gif\n  ogr sim render --policy runs/my-run/checkpoints/stage2/branch1 --scenario merging --task low/mode0 --out last.png"
)]
pub struct RenderArgs {
    /// A scenario as `ogr train` names it (`overtaking`, `merging`,
    /// `intersection-left`, `-straight`, `-right`), or `intersection` (default with
    /// --policy: the run's; overtaking for a bare checkpoint).
    #[arg(long, value_parser = scenario_name, required_unless_present_any = ["policy", "scenario_file"])]
    scenario: Option<(Scenario, Option<Turn>)>,
    /// A scenario file instead of a built-in scenario (`docs/SCENARIOS.md`).
    #[arg(long, conflicts_with = "scenario")]
    scenario_file: Option<PathBuf>,
    /// Drive with a trained policy instead of the lane keeper: a run directory (its
    /// final policy) or a checkpoint directory. The policy decides greedily, with the
    /// run's executor and decision interval, and the episode is played to its end.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// A task such as `high/mode2` (overtaking, merging) or `medium/left` (intersection).
    #[arg(long)]
    task: Task,
    /// The episode seed.
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 0)]
    seed: u64,
    /// Steps to simulate at most (the lane keeper; a --policy episode is played to its
    /// end).
    #[arg(long, default_value_t = 300, conflicts_with = "policy", value_parser = super::at_least_one, allow_negative_numbers = true)]
    steps: u32,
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
        SimCommand::Render(a) if a.policy.is_some() => render_policy(&a),
        SimCommand::Render(a) if a.scenario_file.is_some() => {
            let spec = load_scenario_file(a.scenario_file.as_deref())?;
            let summary = ogr_sim::render::render_spec_clip(
                std::sync::Arc::new(spec),
                a.task,
                a.seed,
                a.steps as usize,
                &a.out,
            )?;
            print_clip(&summary);
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Render(a) => {
            let Some((scenario, turn)) = a.scenario else {
                anyhow::bail!("--scenario is required without --policy");
            };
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
            let summary = ogr_sim::render::render_demo_clip(
                scenario,
                a.task,
                a.seed,
                a.steps as usize,
                &a.out,
            )?;
            print_clip(&summary);
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The one line a rendered clip's summary prints.
fn print_clip(summary: &ogr_sim::render::ClipSummary) {
    println!(
        "{}: {} {} seed {}: {} over {}, {}",
        summary.path.display(),
        summary.name,
        summary.task,
        summary.seed,
        count(summary.frames, "frame"),
        count(summary.steps, "step"),
        ended(summary.outcome)
    );
}

/// `ogr sim render --policy`: one greedy episode of the trained policy, recorded every
/// step and written as the lane keeper's clip is.
fn render_policy(a: &RenderArgs) -> anyhow::Result<ExitCode> {
    let path = a.policy.as_deref().unwrap_or(Path::new("."));
    let mut trained = Trained::open(path)?;
    let mut cfg = trained.sim_config()?;
    let target = match (a.scenario, &a.scenario_file) {
        (Some((scenario, turn)), _) => Target {
            scenario,
            turn,
            file: None,
        },
        (None, Some(path)) => {
            let spec = load_scenario_file(Some(path))?;
            let target = Target::parse(&file_target(&spec))?;
            cfg.scenario = Some(std::sync::Arc::new(spec));
            target
        }
        (None, None) => trained.target(None)?,
    };
    let task = task_of(&target, a.task)?;
    let mut sim = ogr_engine::bridge::Simulation::new(trained.simulator(), target.scenario, cfg)?;
    let interval = trained.decision_interval(None);
    let mut recorder = ClipRecorder::new(1);
    let capture = Capture {
        recorder: &mut recorder,
        key_frames: 1,
    };
    let episode = trial::play(
        &mut trial::Driver::Policy(&mut trained.policy),
        &mut sim,
        task,
        a.seed,
        interval,
        Some(capture),
        &mut DecisionTimes::default(),
    )?;
    let frames = recorder.save(&a.out)?;
    println!(
        "{}: {} {} seed {} driven by {} (a decision every {}): {} over {}, {}",
        a.out.display(),
        target.name(),
        task,
        a.seed,
        trained.path.display(),
        count(interval, "step"),
        count(frames, "frame"),
        count(episode.info.steps as usize, "step"),
        ended(Some(episode.outcome))
    );
    Ok(ExitCode::SUCCESS)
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
