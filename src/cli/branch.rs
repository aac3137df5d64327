//! `ogr branch run DIR`: one branch of one stage, from its job directory (files in) to
//! its outputs under `DIR/out/` (files out) — what the Ray executor runs on a node —
//! and the executor `ogr train` and `ogr experiment` hand their branches to.

use super::progress::Bars;
use super::run_backend::backend;
use anyhow::{anyhow, Context as _};
use clap::{Args, Subcommand};
use ogr_agents::prompts::Prompts;
use ogr_engine::executor::{Executor, Local, Ray, RaySettings};
use ogr_engine::stage_loop::job;
use ogr_engine::train_config::{ExecutorName, TrainConfig};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// `ogr branch` subcommands.
#[derive(Subcommand)]
pub enum BranchCommand {
    /// Train and test the branch of a job directory (written by the stage loop under
    /// RUN/jobs/), writing what it produces into DIR/out/.
    Run(RunArgs),
}

/// `ogr branch run` arguments.
#[derive(Args)]
pub struct RunArgs {
    /// The job directory.
    dir: PathBuf,
    /// The VLM backend of the curriculum regenerations (as for `ogr train`).
    #[arg(long, default_value = "heuristic")]
    vlm: String,
    /// The recording `--vlm replay` answers from.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// A directory of prompt templates overriding the embedded ones.
    #[arg(long)]
    prompts: Option<PathBuf>,
}

/// The VLM and prompt options a branch job is run with (`ogr branch run`'s).
#[derive(Debug, Clone, Default)]
pub struct JobBackend {
    /// `--vlm`.
    pub vlm: String,
    /// `--replay`.
    pub replay: Option<PathBuf>,
    /// `--prompts`.
    pub prompts: Option<PathBuf>,
}

impl JobBackend {
    /// The arguments after `DIR` (paths made absolute: a job runs in Ray's directory).
    fn args(&self) -> anyhow::Result<Vec<String>> {
        let abs = |p: &Path| -> anyhow::Result<String> {
            Ok(std::path::absolute(p)
                .with_context(|| format!("resolving {}", p.display()))?
                .display()
                .to_string())
        };
        let mut args = vec!["--vlm".to_string(), self.vlm.clone()];
        if let Some(p) = &self.replay {
            args.extend(["--replay".to_string(), abs(p)?]);
        }
        if let Some(p) = &self.prompts {
            args.extend(["--prompts".to_string(), abs(p)?]);
        }
        Ok(args)
    }
}

/// Runs `ogr branch`.
pub fn run(command: BranchCommand) -> anyhow::Result<ExitCode> {
    let BranchCommand::Run(args) = command;
    if !args.dir.join(job::JOB_FILE).is_file() {
        return Err(anyhow!(
            "{} holds no {}: not a branch job directory (on a Ray node: is the run directory on storage every node shares?)",
            args.dir.display(),
            job::JOB_FILE
        ));
    }
    let vlm = backend(&args.vlm, args.replay.as_ref(), None)?;
    let prompts = match &args.prompts {
        Some(dir) => Prompts::with_overrides(dir)?,
        None => Prompts::embedded(),
    };
    let out = job::run_job(&args.dir, vlm.as_ref(), &prompts, &Bars::new())
        .with_context(|| format!("running the branch job in {}", args.dir.display()))?;
    println!(
        "branch {}: {} training episode(s), {}",
        out.branch,
        out.episodes,
        out.failure
            .as_ref()
            .map_or("trained and tested".to_string(), |f| format!("failed: {f}"))
    );
    Ok(ExitCode::SUCCESS)
}

/// The executor `cfg` names (see [`executor_of`]).
pub fn executor(cfg: &TrainConfig, jobs: &JobBackend) -> anyhow::Result<Box<dyn Executor>> {
    executor_of(
        cfg.executor,
        &cfg.ray_address,
        (cfg.branch_cpus, cfg.branch_gpus),
        jobs,
    )
}

/// The executor `name`; a Ray executor (at `address`, reserving `(cpus, gpus)` per
/// job) runs its jobs with `jobs`' backend and is checked to answer first.
pub fn executor_of(
    name: ExecutorName,
    address: &str,
    (cpus, gpus): (f64, f64),
    jobs: &JobBackend,
) -> anyhow::Result<Box<dyn Executor>> {
    Ok(match name {
        ExecutorName::Local => Box::new(Local),
        ExecutorName::Ray => {
            let program = std::env::current_exe().context("locating the ogr binary")?;
            let ray = Ray::new(RaySettings {
                address: address.to_string(),
                program: vec![program.display().to_string(), "branch".into(), "run".into()],
                args: jobs.args()?,
                cpus,
                gpus,
                poll: Duration::from_millis(250),
                patience: Duration::from_secs(60),
            });
            let version = ray
                .version()
                .map_err(|e| anyhow!("no Ray dashboard answers at {address}: {e}"))?;
            eprintln!("executor: Ray {version} at {address}");
            Box::new(ray)
        }
    })
}
