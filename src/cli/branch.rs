//! `ogr branch run DIR`: one branch of one stage, from its job directory (files in) to
//! its outputs under `DIR/out/` (files out) — what the Ray executor runs on a node.

use super::progress::Bars;
use anyhow::{anyhow, Context as _};
use clap::{Args, Subcommand};
use ogr_agents::prompts::Prompts;
use ogr_engine::stage_loop::job;
use ogr_engine::vlm_backend::{backend, VlmKind};
use std::path::PathBuf;
use std::process::ExitCode;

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
    #[arg(long, value_enum, default_value_t)]
    vlm: VlmKind,
    /// The recording `--vlm replay` answers from.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// A directory of prompt templates overriding the embedded ones.
    #[arg(long)]
    prompts: Option<PathBuf>,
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
    let vlm = backend(args.vlm, args.replay.as_deref(), None)?;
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
