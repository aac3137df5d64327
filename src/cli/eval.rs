//! `ogr eval`: the evaluation table of a trained policy (per density, or one task), and
//! [`Trained`] (in `ogr_engine::trained`), the policy a run directory or a checkpoint
//! holds with what it was trained with (`ogr sim render --policy` drives it too).

use anyhow::bail;
use clap::Args;
use ogr_engine::train_config::Target;
use ogr_engine::trial;
use ogr_sim::Task;
use std::path::PathBuf;
use std::process::ExitCode;

pub use ogr_engine::trained::Trained;

/// `ogr eval` arguments.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  ogr eval runs/my-run                      SR / CR / TOR per density\n  ogr eval runs/my-run --task high/mode2    one task only\n  ogr eval runs/my-run/checkpoints/stage2/branch1 --episodes 20"
)]
pub struct EvalArgs {
    /// A run directory (its final policy) or a checkpoint directory.
    path: PathBuf,
    /// Episodes per density, or of the one --task (at least 1).
    #[arg(long, default_value_t = 100, value_parser = super::at_least_one, allow_negative_numbers = true)]
    episodes: u32,
    /// One task of the scenario (e.g. `high/mode2`, `medium/left`) instead of the
    /// per-density table.
    #[arg(long)]
    task: Option<Task>,
    /// The scenario (default: the run's; overtaking for a bare checkpoint).
    #[arg(long)]
    scenario: Option<String>,
    /// Evaluate on a scenario file (`docs/SCENARIOS.md`) instead of the built-in
    /// scenario; --scenario, if given, must be of its family.
    #[arg(long)]
    scenario_file: Option<PathBuf>,
    /// Seed of the evaluation episodes.
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 7)]
    seed: u64,
    /// Simulation steps each decision is held for (default: the run's; 1 for a bare
    /// checkpoint).
    #[arg(long, value_parser = super::decision_interval, allow_negative_numbers = true)]
    decision_interval: Option<usize>,
}

/// `task` when it is one of `target`'s tasks; else an error that lists them.
pub fn task_of(target: &Target, task: Task) -> anyhow::Result<Task> {
    let tasks = target.tasks();
    if !tasks.contains(&task) {
        let names: Vec<String> = tasks.iter().map(Task::to_string).collect();
        bail!(
            "--task {task} is not a task of {}; its tasks are {}",
            target.name(),
            names.join(", ")
        );
    }
    Ok(task)
}

/// Runs `ogr eval`.
pub fn eval(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let mut trained = Trained::open(&args.path)?;
    let mut cfg = trained.sim_config()?;
    let spec = match &args.scenario_file {
        Some(path) => Some(super::scenario::load_scenario_file(Some(path))?),
        None => None,
    };
    let name = match (&args.scenario, &spec) {
        (None, Some(spec)) => Some(super::scenario::file_target(spec)),
        (given, _) => given.clone(),
    };
    let target = trained.target(name.as_deref())?;
    if let Some(spec) = spec {
        cfg.scenario = Some(std::sync::Arc::new(spec));
    }
    let task = args.task.map(|t| task_of(&target, t)).transpose()?;
    let shown = match &cfg.scenario {
        Some(spec) => format!("{} (scenario file `{}`)", target.name(), spec.name),
        None => target.name(),
    };
    let mut sim = ogr_engine::bridge::Simulation::new(trained.simulator(), target.scenario, cfg)?;
    let interval = trained.decision_interval(args.decision_interval);
    let mut driver = trial::Driver::Policy(&mut trained.policy);
    let (table, title) = match task {
        Some(task) => (
            trial::evaluate_task(
                &mut driver,
                &mut sim,
                &target,
                task,
                args.episodes,
                args.seed,
                interval,
            ),
            "task",
        ),
        None => (
            trial::evaluate(
                &mut driver,
                &mut sim,
                &target,
                args.episodes,
                args.seed,
                interval,
            ),
            "density",
        ),
    };
    let table = table?;
    println!("{shown} — {}\n", trained.path.display());
    println!("{}", table.markdown(title));
    let t = &table.times;
    println!(
        "executor time per control step (MPC step, plus policy inference when it decides): mean {:.3} ms, max {:.3} ms, min {:.3} ms over {} steps",
        t.mean().as_secs_f64() * 1e3,
        t.max.as_secs_f64() * 1e3,
        t.min.unwrap_or_default().as_secs_f64() * 1e3,
        t.count
    );
    Ok(ExitCode::SUCCESS)
}
