//! `ogr agents demo --role ROLE`: one round of an agent role, shown in full.

use super::Context;
use clap::Subcommand;
use ogr_agents::backend::Heuristic;
use ogr_agents::prompts::Prompts;
use ogr_agents::Role;
use std::path::PathBuf;
use std::process::ExitCode;

/// Agent subcommands.
#[derive(Subcommand)]
pub enum AgentsCommand {
    /// Render a role's prompt on a sample context, answer it with the embedded
    /// heuristic expert, and parse the answer as the training loop would.
    Demo {
        /// orchestrator, reward-analyst, curriculum-analyst, reward-generator,
        /// curriculum-generator, scorer or reflector.
        #[arg(long)]
        role: String,
        /// The sampling seed (different seeds give the parallel answers).
        #[arg(long, value_parser = crate::cli::seed, allow_negative_numbers = true, default_value_t = 0)]
        seed: u64,
        /// A directory of prompt templates overriding the embedded ones.
        #[arg(long)]
        prompts: Option<PathBuf>,
    },
}

/// Runs an agents subcommand.
pub fn run(ctx: &Context, cmd: AgentsCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        AgentsCommand::Demo {
            role,
            seed,
            prompts,
        } => {
            let role: Role = role.parse()?;
            let registry = ctx.load_registry()?;
            let prompts = match prompts {
                Some(dir) => Prompts::with_overrides(&dir)?,
                None => Prompts::embedded(),
            };
            let round = ogr_agents::demo::run(role, &Heuristic, &prompts, &registry, seed)?;
            println!(
                "== system\n{}\n\n== user\n{}\n\n== reply\n{}\n",
                round.system, round.user, round.reply
            );
            match round.parsed {
                Ok(parsed) => {
                    println!("== parsed\n{parsed}");
                    Ok(ExitCode::SUCCESS)
                }
                Err(e) => {
                    println!("== unusable\n{e}");
                    Ok(ExitCode::FAILURE)
                }
            }
        }
    }
}
