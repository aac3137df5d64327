//! `ogr eval`: the evaluation table of a trained policy (per density, or one task), and
//! [`Trained`], the policy a run directory or a checkpoint holds with what it was
//! trained with (`ogr sim render --policy` drives it too).

use anyhow::{anyhow, bail, Context as _};
use clap::Args;
use ogr_engine::memory::Memory;
use ogr_engine::run_dir::RunDir;
use ogr_engine::stage_loop;
use ogr_engine::train_config::{Target, TrainConfig};
use ogr_engine::trial;
use ogr_policy::Learner;
use ogr_sim::observation::Layout;
use ogr_sim::{EnvConfig, Task};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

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

/// A trained policy: a run's final one (the chosen branch of its last stage that chose
/// one) or a checkpoint directory, with the run's configuration when there is a run.
pub struct Trained {
    /// The checkpoint directory.
    pub path: PathBuf,
    /// The policy.
    pub policy: Learner,
    /// The run's configuration (none for a bare checkpoint).
    pub config: Option<TrainConfig>,
}

impl Trained {
    /// Opens a run directory (its final policy) or a checkpoint directory.
    pub fn open(path: &Path) -> anyhow::Result<Trained> {
        let rd = RunDir::new(path);
        let (policy_path, config) = if rd.config().exists() {
            let cfg = stage_loop::read_config(path)?;
            let memory = Memory::open(&rd.memory())?;
            let run = stage_loop::the_run(&memory, path)?;
            (stage_loop::best_policy_path(&memory, run, &rd)?, Some(cfg))
        } else {
            (path.to_path_buf(), None)
        };
        let policy = Learner::load(&policy_path)
            .map_err(|e| anyhow!("{e}"))
            .with_context(|| format!("loading the policy {}", policy_path.display()))?;
        Ok(Trained {
            path: policy_path,
            policy,
            config,
        })
    }

    /// The target: `scenario` when given, else the run's (overtaking for a bare
    /// checkpoint).
    pub fn target(&self, scenario: Option<&str>) -> anyhow::Result<Target> {
        let name = scenario
            .map(str::to_string)
            .or(self.config.as_ref().map(|c| c.scenario.clone()))
            .unwrap_or_else(|| "overtaking".into());
        Target::parse(&name).map_err(|e| anyhow!(e))
    }

    /// The simulator the policy was trained in: the run's executor and observation, or
    /// for a bare checkpoint the observation layout its input size belongs to.
    pub fn sim_config(&self) -> anyhow::Result<EnvConfig> {
        if let Some(c) = &self.config {
            return Ok(c.sim_config());
        }
        let n = self.policy.observation_len();
        let layout = Layout::for_len(n).ok_or_else(|| {
            anyhow!(
                "{}: the policy takes {n} observation values, which no observation layout has ({})",
                self.path.display(),
                Layout::ALL
                    .map(|l| format!("{} {}", l.name(), l.obs_len()))
                    .join(", ")
            )
        })?;
        Ok(EnvConfig {
            observation: layout,
            ..Default::default()
        })
    }

    /// The simulator the run drove (OGR's own for a bare checkpoint).
    pub fn simulator(&self) -> ogr_engine::bridge::SimulatorName {
        self.config
            .as_ref()
            .map(|c| c.simulator)
            .unwrap_or_default()
    }

    /// Simulation steps each decision is held for: `given`, else the run's (1 for a
    /// bare checkpoint).
    pub fn decision_interval(&self, given: Option<usize>) -> usize {
        given
            .or(self.config.as_ref().map(|c| c.decision_interval))
            .unwrap_or(1)
    }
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
    let table = table.map_err(|e| anyhow!(e))?;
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
