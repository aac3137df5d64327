//! `ogr train` and `ogr inspect`: the training loop with its progress and summary, and
//! the story of a run (told by `ogr_engine::run_story`).

use super::progress::Bars;
use super::Context;
use anyhow::Context as _;
use clap::Args;
use ogr_agents::prompts::Prompts;
use ogr_agents::Vlm;
use ogr_engine::bridge::SimulatorName;
use ogr_engine::executor::{self, JobBackend};
use ogr_engine::memory::Memory;
use ogr_engine::run_dir::RunDir;
use ogr_engine::stage_loop::{self, TrainOptions};
use ogr_engine::train_config::{ExecutorName, Overrides, Preset, Target, TrainConfig, UserFile};
use ogr_engine::vlm_backend::{self, backend, VlmKind};
use ogr_sandbox::ReviewStore;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// `ogr train` arguments.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  ogr train --preset quick                       the OGR loop on overtaking\n  ogr train --scenario merging --seed 3 --out runs/m3\n  ogr train --reward my_reward.rhai              every branch trains on your reward\n  ogr train --resume runs/m3                     continue after the last completed stage"
)]
pub struct TrainArgs {
    /// A TOML file of settings laid over the preset (any field of `config.toml`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// overtaking, merging, intersection-left, intersection-straight or intersection-right.
    #[arg(long, value_parser = Target::parse)]
    scenario: Option<Target>,
    /// Train on a scenario file (`docs/SCENARIOS.md`) instead of the built-in scenario:
    /// its family sets --scenario (an intersection file: the movement of its first
    /// target task), its `description` the agents' task text unless the config sets
    /// one; its text is kept in the run's config.toml.
    #[arg(long)]
    scenario_file: Option<PathBuf>,
    /// The VLM backend: heuristic (embedded, no network; the default), openai
    /// (OGR_VLM_* variables) or replay (answers from a recording, see --replay). With
    /// --resume, the run's own backend unless given.
    #[arg(long, value_enum)]
    vlm: Option<VlmKind>,
    /// The recording --vlm replay answers from.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Also append every VLM call and reply to this JSON-lines file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// tiny (seconds, for tests), quick (minutes) or paper (the paper's sizes).
    #[arg(long, value_enum, default_value_t = Preset::Quick)]
    preset: Preset,
    /// The master seed.
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Train every branch of every stage on this reward file (`.rhai`, `.wat` or
    /// `.wasm`, as `ogr reward check` reads it) instead of generated rewards: checked
    /// against the registry and audited first, kept in the run directory (the other
    /// agents work as usual).
    #[arg(long)]
    reward: Option<PathBuf>,
    /// The run directory (default: `runs/<scenario>-<preset>-s<seed>-<time>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this directory after its last completed stage (with the
    /// run's own configuration: --config, --preset, --seed, --scenario and --out are
    /// refused beside it).
    #[arg(long, conflicts_with_all = ["config", "preset", "seed", "scenario", "scenario_file", "out", "reward", "simulator"])]
    resume: Option<PathBuf>,
    /// Wait at each stage boundary while review requests are pending.
    #[arg(long)]
    pause_for_review: bool,
    /// A directory of prompt templates overriding the embedded ones.
    #[arg(long)]
    prompts: Option<PathBuf>,
    /// Where the branches train: local (this machine's threads) or ray (jobs on the
    /// Ray cluster at --ray-address; see docs/SCALING.md).
    #[arg(long, value_enum)]
    executor: Option<ExecutorName>,
    /// The Ray dashboard's address (default http://127.0.0.1:8265).
    #[arg(long)]
    ray_address: Option<String>,
    /// The simulator: ogr (the default, in-process), highway-env (its ContinuousAction
    /// driven by OGR's MPC), highway-env-meta (its DiscreteMetaAction) or metadrive (its
    /// Bullet vehicle driven by OGR's MPC); see docs/SIMULATORS.md. Recorded in config.toml (resume, branches and eval use it).
    #[arg(long, value_enum)]
    simulator: Option<SimulatorName>,
}

/// `ogr inspect` arguments.
#[derive(Args)]
pub struct InspectArgs {
    /// The run directory.
    run: PathBuf,
}

/// The preset, the file laid over it, then the flags; an error in the file names its
/// own line.
fn resolve(args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let text = match &args.config {
        Some(path) => Some(
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
        ),
        None => None,
    };
    let origin = args.config.as_ref().map(|p| p.display().to_string());
    let file = text
        .as_deref()
        .zip(origin.as_deref())
        .map(|(text, origin)| UserFile { origin, text });
    let mut over = Overrides {
        scenario: args.scenario,
        seed: args.seed,
        reward_file: args.reward.clone(),
        executor: args.executor,
        ray_address: args.ray_address.clone(),
        simulator: args.simulator,
        ..Overrides::default()
    };
    let scenario_file = match &args.scenario_file {
        Some(path) => Some(lay_scenario_file(&mut over, path)?),
        None => None,
    };
    let mut cfg = TrainConfig::resolve(args.preset, file, &over)?;
    if let (Some(spec), None) = (scenario_file, &cfg.task_text) {
        cfg.task_text = Some(spec.description);
    }
    Ok(cfg)
}

/// `--scenario-file`: its text and family target laid over the flags (a --scenario
/// given beside it must be of its family); the parsed file.
fn lay_scenario_file(
    over: &mut Overrides,
    path: &std::path::Path,
) -> anyhow::Result<ogr_sim::ScenarioSpec> {
    let spec = super::scenario::load_scenario_file(Some(path))?;
    let text = std::fs::read_to_string(path)?;
    let target = match over.scenario {
        Some(t) if t.scenario != spec.kind() => anyhow::bail!(
            "--scenario {} is not of the family of {} ({})",
            t.name(),
            path.display(),
            spec.kind()
        ),
        Some(t) => t,
        None => Target::parse(&super::scenario::file_target(&spec))?,
    };
    over.scenario = Some(target);
    over.scenario_file = Some(text);
    Ok(spec)
}

/// The configuration of `--resume DIR` with `--executor` and `--ray-address` laid
/// over it (for this process only: the run's `config.toml` is left as it is).
fn resumed(dir: &Path, args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let mut cfg = stage_loop::read_config(dir)?;
    let over = Overrides {
        executor: args.executor,
        ray_address: args.ray_address.clone(),
        ..Overrides::default()
    };
    over.lay_executor_over(&mut cfg)
        .context("the resumed configuration")?;
    Ok(cfg)
}

/// Runs `ogr train`.
pub fn train(ctx: &Context, args: TrainArgs) -> anyhow::Result<ExitCode> {
    super::interrupt::hold();
    let prompts = match &args.prompts {
        Some(dir) => Prompts::with_overrides(dir)?,
        None => Prompts::embedded(),
    };
    let bars = Bars::new();
    // The backend: the run's own on --resume (unless --vlm is given), recorded in
    // config.toml for a new run.
    let (cfg, vlm, vlm_kind) = match &args.resume {
        Some(dir) => {
            let cfg = resumed(dir, &args)?;
            let (vlm, kind, line) = vlm_backend::for_resume(
                cfg.vlm.backend.as_ref(),
                args.vlm,
                args.replay.as_deref(),
                args.record.as_deref(),
            )?;
            println!("{line}");
            (cfg, vlm, kind)
        }
        None => {
            let kind = args.vlm.unwrap_or_default();
            let vlm = backend(kind, args.replay.as_deref(), args.record.as_deref())?;
            let mut cfg = resolve(&args)?;
            cfg.vlm.backend = Some(vlm_backend::record(kind, args.replay.as_deref())?);
            (cfg, vlm, kind)
        }
    };
    let chosen = executor::for_config(
        &cfg,
        &JobBackend {
            vlm: vlm_kind,
            replay: args.replay.clone(),
            prompts: args.prompts.clone(),
        },
    )?;
    if let Some(note) = &chosen.note {
        eprintln!("{note}");
    }
    let opts = TrainOptions {
        registry: ctx.registry_source()?,
        reviews: ReviewStore::new(&ctx.reviews),
        vlm: vlm.as_ref(),
        prompts: &prompts,
        pause_for_review: args.pause_for_review,
        review_poll: Duration::from_secs(2),
        observer: &bars,
        executor: chosen.executor.as_ref(),
    };
    let outcome = match &args.resume {
        Some(dir) => {
            super::interrupt::watch(dir.clone());
            stage_loop::resume(dir, &opts)?
        }
        None => {
            let dir = match &args.out {
                Some(d) => d.clone(),
                None => PathBuf::from("runs").join(format!(
                    "{}-{}-s{}-{}",
                    cfg.scenario,
                    args.preset.name(),
                    cfg.seed,
                    ogr_sandbox::utc::utc_now()
                        .replace([':', '-'], "")
                        .trim_end_matches('Z')
                )),
            };
            println!(
                "run {}: {} stage(s) × {} branch(es) × {} episodes on {} ({} backend{})",
                dir.display(),
                cfg.schedule.stages(),
                cfg.branches,
                cfg.schedule.reward_every,
                cfg.scenario,
                vlm.name(),
                cfg.reward_file
                    .as_ref()
                    .map_or(String::new(), |r| format!("; reward file {}", r.source))
            );
            super::interrupt::watch(dir.clone());
            stage_loop::start(&dir, cfg, &opts)?
        }
    };
    println!(
        "\nfinal policy ({}):\n{}",
        outcome.final_eval.target,
        outcome.final_eval.markdown("density")
    );
    println!(
        "untrained policy (same episodes):\n{}",
        outcome.initial_eval.markdown("density")
    );
    let p = &outcome.phases;
    let ms = |d: Duration| d.as_secs_f64();
    println!(
        "time {:.1} s: simulation {:.1} s (MPC {:.1} s), reward evaluation {:.2} s, policy inference {:.1} s, policy updates {:.1} s, agents {:.2} s, tests {:.1} s, rendering clips {:.1} s ({} training steps; phases summed over threads)",
        outcome.seconds,
        ms(p.simulation),
        ms(p.mpc),
        ms(p.reward),
        ms(p.policy_inference),
        ms(p.policy_updates),
        ms(p.agents),
        ms(p.testing),
        ms(p.rendering),
        p.steps
    );
    println!(
        "branches: executor wall {:.1} s against {:.1} s of the longest branch per stage (the barrier's overhead {:.1} s); job files written and imported in {:.2} s",
        ms(p.executor_wall),
        ms(p.longest_branch),
        ms(p.executor_wall.saturating_sub(p.longest_branch)),
        ms(p.job_files)
    );
    print!("{}", summary(&outcome.dir)?);
    Ok(ExitCode::SUCCESS)
}

/// The last lines of a finished run: where its final policy and report are, and the
/// commands that evaluate it and tell its story.
fn summary(rd: &RunDir) -> anyhow::Result<String> {
    let memory = Memory::open(&rd.memory())?;
    let run = stage_loop::the_run(&memory, rd.root())?;
    let policy = stage_loop::best_policy_path(&memory, run, rd)?;
    let dir = super::interrupt::shell_word(&rd.root().display().to_string());
    let hardest = stage_loop::read_config(rd.root())?
        .target()?
        .tasks()
        .last()
        .map_or(String::new(), ToString::to_string);
    Ok(format!(
        "\nfinal policy: {}\nits table:    above, in {} § Evaluation and in memory.sqlite (table final_evaluations)\nreport:       {}\nevaluate it:  ogr eval {dir} [--task {hardest}]\nwatch it:     ogr sim render --policy {dir} --task {hardest} --out policy.gif\nits story:    ogr inspect {dir}\n",
        policy.display(),
        rd.report().display(),
        rd.report().display()
    ))
}

/// Runs `ogr inspect`.
pub fn inspect(args: InspectArgs) -> anyhow::Result<ExitCode> {
    print!("{}", ogr_engine::run_story::tell(&args.run)?);
    Ok(ExitCode::SUCCESS)
}
