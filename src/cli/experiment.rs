//! `ogr experiment table1|evolution|generalization|compat|timing`: the paper's tables as
//! runs of the training loop, written as markdown under a results directory.

use super::progress::Bars;
use super::Context;
use clap::Args;
use ogr_agents::prompts::Prompts;
use ogr_engine::executor::{self, JobBackend};
use ogr_engine::experiment::{self, Experiment, ExperimentSettings};
use ogr_engine::stage_loop::TrainOptions;
use ogr_engine::train_config::{ExecutorName, Method, Preset, Target, DEFAULT_RAY_ADDRESS};
use ogr_engine::vlm_backend::{backend, VlmKind};
use ogr_sandbox::ReviewStore;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// `ogr experiment` arguments.
#[derive(Args)]
pub struct ExperimentArgs {
    /// Which table.
    #[arg(value_enum)]
    name: Experiment,
    /// Seeds per configuration (at least 1).
    #[arg(long, default_value_t = 1, value_parser = super::at_least_one, allow_negative_numbers = true)]
    seeds: u32,
    /// The first seed.
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 7)]
    seed: u64,
    /// Evaluation episodes per density (at least 1).
    #[arg(long, default_value_t = 100, value_parser = super::at_least_one, allow_negative_numbers = true)]
    eval_episodes: u32,
    /// The size of every run.
    #[arg(long, value_enum, default_value_t = Preset::Quick)]
    preset: Preset,
    /// The scenario of table1, evolution and compat (overtaking, merging,
    /// intersection-left, intersection-straight or intersection-right).
    #[arg(long, value_parser = Target::parse, default_value = "overtaking")]
    scenario: Target,
    /// The VLM backend (as for `ogr train`).
    #[arg(long, value_enum, default_value_t)]
    vlm: VlmKind,
    /// The recording `--vlm replay` answers from.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// The results directory.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Table I's methods, comma-separated (e.g. `ogr,ogr-no-orchestrator`); all when
    /// absent.
    #[arg(long, value_enum, value_delimiter = ',')]
    methods: Vec<Method>,
    /// Where each run's branches train (see docs/SCALING.md).
    #[arg(long, value_enum, default_value_t)]
    executor: ExecutorName,
    /// The Ray dashboard's address.
    #[arg(long, default_value = DEFAULT_RAY_ADDRESS)]
    ray_address: String,
}

/// Runs `ogr experiment`.
pub fn run(ctx: &Context, args: ExperimentArgs) -> anyhow::Result<ExitCode> {
    let vlm = backend(args.vlm, args.replay.as_deref(), None)?;
    let prompts = Prompts::embedded();
    let bars = Bars::new();
    let chosen = executor::choose(
        args.executor,
        &args.ray_address,
        (1.0, 0.0),
        &JobBackend {
            vlm: args.vlm,
            replay: args.replay.clone(),
            prompts: None,
        },
    )?;
    if let Some(note) = &chosen.note {
        eprintln!("{note}");
    }
    // Experiments file their review requests beside their runs, not in the project's.
    let opts = TrainOptions {
        registry: ctx.registry_source()?,
        reviews: ReviewStore::new(args.out.join("reviews")),
        vlm: vlm.as_ref(),
        prompts: &prompts,
        pause_for_review: false,
        review_poll: Duration::from_secs(2),
        observer: &bars,
        executor: chosen.executor.as_ref(),
    };
    let settings = ExperimentSettings {
        preset: args.preset,
        seeds: args.seeds.max(1),
        seed: args.seed,
        eval_episodes: args.eval_episodes.max(1),
        scenario: args.scenario,
        out: args.out.clone(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        methods: args.methods,
    };
    let t0 = Instant::now();
    let (path, table) = experiment::run(args.name, &settings, &opts)?;
    println!("\n{table}");
    println!(
        "{} written in {:.1} min",
        path.display(),
        t0.elapsed().as_secs_f64() / 60.0
    );
    Ok(ExitCode::SUCCESS)
}
