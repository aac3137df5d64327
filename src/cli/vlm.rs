//! `ogr vlm check`: the server's context size where it reports one, one text request
//! and one request with a run's frames (and one with a JSON schema when structured
//! output is on) to the backend `--vlm openai` would use, with the model, the latency,
//! what it accepts of the frames and the server's exact words otherwise.

use clap::Subcommand;
use ogr_agents::backend::probe::{probe, ProbeResult};
use ogr_agents::backend::server_info::context_size;
use ogr_agents::backend::{OpenAi, OpenAiConfig, Structured};
use ogr_agents::ImageNeed;
use std::process::ExitCode;

/// VLM backend subcommands.
#[derive(Subcommand)]
pub enum VlmCommand {
    /// Check the OpenAI-compatible server named by OGR_VLM_BASE_URL (or
    /// OPENAI_BASE_URL), OGR_VLM_MODEL and OGR_VLM_API_KEY (or OPENAI_API_KEY) before a
    /// long run (one retry at most; a closed port answers at once).
    Check {
        /// Skip the image request (a text-only model, or a run without clips).
        #[arg(long)]
        no_image: bool,
        /// Frames in the image request: the most one request of the run sends (the
        /// orchestrator's two clips of `frames_per_clip`, 4 by default).
        #[arg(long, default_value_t = 8)]
        frames: usize,
    },
}

/// Runs a vlm subcommand.
pub fn run(cmd: VlmCommand) -> anyhow::Result<ExitCode> {
    let VlmCommand::Check { no_image, frames } = cmd;
    // A check answers in seconds: one retry at most (a refused connection is not
    // worth the run's four backoffs), and once no server answers, nothing more is sent.
    let mut config = OpenAiConfig::from_env()?;
    config.max_retries = config.max_retries.min(1);
    let client = OpenAi::new(config)?;
    let cfg = client.config();
    let structured = cfg.structured != Structured::Off;
    println!(
        "backend     {} at {}",
        ogr_agents::Vlm::name(&client),
        client.url()
    );
    match context_size(cfg) {
        Some(c) => {
            print!("context     {} tokens ({})", c.tokens, c.source);
            match c.note {
                Some(n) => println!(": {n}"),
                None => println!(),
            }
        }
        None => println!("context     unknown (the server reports no context size)"),
    }
    let need = ImageNeed {
        count: frames,
        width: ogr_sim::render::WIDTH as u32,
        height: ogr_sim::render::HEIGHT as u32,
    };
    let report = probe(&client, (!no_image).then_some(need), structured);
    line("text", &report.text);
    match &report.image {
        Some(r) => {
            line("image", r);
            let limits = client.image_limits();
            if r.is_ok() {
                println!(
                    "            {} frame(s) of {}x{} px: {}",
                    need.count,
                    need.width,
                    need.height,
                    limits.describe()
                );
            }
        }
        None if report.no_server => println!("image       not checked (no server)"),
        None => println!("image       not checked (--no-image)"),
    }
    match &report.structured {
        Some(r) => line("structured", r),
        None if report.no_server && structured => {
            println!("structured  not checked (no server)")
        }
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
