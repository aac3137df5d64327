//! `ogr vlm check`: one text request and one image request (and one with a JSON schema
//! when structured output is on) to the backend `--vlm openai` would use, with the
//! model, the latency, what it accepts and the server's exact words otherwise.

use clap::Subcommand;
use ogr_agents::backend::probe::{probe, ProbeResult};
use ogr_agents::backend::{OpenAi, OpenAiConfig, Structured};
use std::process::ExitCode;

/// VLM backend subcommands.
#[derive(Subcommand)]
pub enum VlmCommand {
    /// Check the OpenAI-compatible server named by OGR_VLM_BASE_URL (or
    /// OPENAI_BASE_URL), OGR_VLM_MODEL and OGR_VLM_API_KEY (or OPENAI_API_KEY) before a
    /// long run.
    Check {
        /// Skip the image request (a text-only model, or a run without clips).
        #[arg(long)]
        no_image: bool,
    },
}

/// Runs a vlm subcommand.
pub fn run(cmd: VlmCommand) -> anyhow::Result<ExitCode> {
    let VlmCommand::Check { no_image } = cmd;
    let client = OpenAi::new(OpenAiConfig::from_env()?)?;
    let cfg = client.config();
    let structured = cfg.structured != Structured::Off;
    println!(
        "backend     {} at {}",
        ogr_agents::Vlm::name(&client),
        client.url()
    );
    let report = probe(&client, !no_image, structured);
    line("text", &report.text);
    match &report.image {
        Some(r) => line("image", r),
        None => println!("image       not checked (--no-image)"),
    }
    match &report.structured {
        Some(r) => line("structured", r),
        None => println!(
            "structured  off (set OGR_VLM_STRUCTURED to json_schema, ollama or llama.cpp to check it)"
        ),
    }
    Ok(match report.first_error() {
        None => ExitCode::SUCCESS,
        Some(_) => ExitCode::FAILURE,
    })
}

fn line(what: &str, r: &ProbeResult) {
    match r {
        Ok((latency, text)) => {
            let reply: String = text.trim().chars().take(60).collect();
            println!(
                "{what:<11} accepted in {:.2} s: {reply:?}",
                latency.as_secs_f64()
            )
        }
        Err(e) => println!("{what:<11} FAILED: {e}"),
    }
}
