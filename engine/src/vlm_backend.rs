//! The VLM backend of a run: which kind the command line names, what `ogr train`
//! records in `[vlm.backend]` of the run's `config.toml` (kind, model, base URL,
//! structured-output mode; never the key), and the backend `--resume` builds from that
//! record unless told otherwise.

use crate::train_config::BackendRecord;
use ogr_agents::backend::{Heuristic, OpenAi, OpenAiConfig, Record, Replay, Structured};
use ogr_agents::{Vlm, VlmError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which backend answers the agents.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum VlmKind {
    /// The embedded agents: no network, no key.
    #[default]
    Heuristic,
    /// An OpenAI-compatible server (`OGR_VLM_*` variables: GPT-4o, vLLM, Ollama,
    /// llama.cpp).
    #[value(name = "openai")]
    OpenAi,
    /// The answers of a recording (`--replay FILE`).
    Replay,
}

impl VlmKind {
    /// `heuristic`, `openai` or `replay` (as `--vlm` and `config.toml` write it).
    pub fn name(self) -> &'static str {
        match self {
            VlmKind::Heuristic => "heuristic",
            VlmKind::OpenAi => "openai",
            VlmKind::Replay => "replay",
        }
    }
}

impl std::fmt::Display for VlmKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A backend that cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum BackendSetupError {
    /// `--vlm replay` without the recording to answer from.
    #[error("--vlm replay needs --replay FILE")]
    NoRecording,
    /// A run answered by a recording, resumed without naming one.
    #[error("the run was answered by --vlm replay; pass --replay FILE to resume it")]
    ResumeNeedsRecording,
    /// The backend itself refused (configuration, recording file).
    #[error(transparent)]
    Vlm(#[from] VlmError),
}

/// The record of `kind` (with `replay`) as this process configures it.
pub fn record(kind: VlmKind, replay: Option<&Path>) -> Result<BackendRecord, VlmError> {
    let mut r = BackendRecord {
        kind,
        model: None,
        base_url: None,
        structured: None,
        replay: replay.map(|p| p.display().to_string()),
    };
    if kind == VlmKind::OpenAi {
        let c = OpenAiConfig::from_env()?;
        r.model = Some(c.model);
        r.base_url = Some(c.base_url);
        r.structured = Some(structured_name(c.structured).into());
    }
    Ok(r)
}

fn structured_name(s: Structured) -> &'static str {
    match s {
        Structured::Off => "off",
        Structured::JsonSchema => "json_schema",
        Structured::OllamaFormat => "ollama",
        Structured::LlamaCpp => "llama.cpp",
    }
}

/// The backend of a resumed run and the line that says which: `asked` when given,
/// else the run's recorded backend (its model, base URL and structured-output mode
/// over the environment's `OGR_VLM_*`, the key from the environment), else (a run
/// recorded before backends were) the heuristic.
pub fn for_resume(
    recorded: Option<&BackendRecord>,
    asked: Option<VlmKind>,
    replay: Option<&Path>,
    record_to: Option<&Path>,
) -> Result<(Box<dyn Vlm>, VlmKind, String), BackendSetupError> {
    if let Some(kind) = asked {
        let b = backend(kind, replay, record_to)?;
        let was = recorded.map_or("no recorded backend".to_string(), describe);
        let line = format!(
            "resuming with --vlm {kind} ({}), as asked; the run started with {was}",
            b.name()
        );
        return Ok((b, kind, line));
    }
    let Some(r) = recorded else {
        let b = backend(VlmKind::Heuristic, None, record_to)?;
        let line = "resuming with the heuristic backend: the run's config.toml records no backend (pass --vlm to choose one)".to_string();
        return Ok((b, VlmKind::Heuristic, line));
    };
    let b: Box<dyn Vlm> = match r.kind {
        VlmKind::OpenAi => {
            let lookup = |k: &str| match k {
                "OGR_VLM_MODEL" => r.model.clone(),
                "OGR_VLM_BASE_URL" => r.base_url.clone(),
                "OGR_VLM_STRUCTURED" => r.structured.clone(),
                _ => std::env::var(k).ok(),
            };
            let inner = Box::new(OpenAi::new(OpenAiConfig::from_lookup(lookup)?)?);
            recorded_to(inner, record_to)?
        }
        VlmKind::Replay => {
            let file = replay
                .map(Path::to_path_buf)
                .or_else(|| r.replay.as_ref().map(PathBuf::from))
                .ok_or(BackendSetupError::ResumeNeedsRecording)?;
            backend(VlmKind::Replay, Some(&file), record_to)?
        }
        VlmKind::Heuristic => backend(VlmKind::Heuristic, None, record_to)?,
    };
    let line = format!(
        "resuming with the run's backend {} (pass --vlm to use another)",
        describe(r)
    );
    Ok((b, r.kind, line))
}

/// `openai:MODEL at URL (structured output MODE)`, or the kind.
pub fn describe(r: &BackendRecord) -> String {
    match (&r.model, &r.base_url) {
        (Some(m), Some(u)) => format!(
            "{}:{m} at {u} (structured output {})",
            r.kind,
            r.structured.as_deref().unwrap_or("off")
        ),
        _ => r.kind.to_string(),
    }
}

/// The backend of `kind` (answering from `replay`; every call also appended to
/// `record` when given).
pub fn backend(
    kind: VlmKind,
    replay: Option<&Path>,
    record: Option<&Path>,
) -> Result<Box<dyn Vlm>, BackendSetupError> {
    let inner: Box<dyn Vlm> = match kind {
        VlmKind::Heuristic => Box::new(Heuristic),
        VlmKind::OpenAi => Box::new(OpenAi::new(OpenAiConfig::from_env()?)?),
        VlmKind::Replay => Box::new(Replay::open(replay.ok_or(BackendSetupError::NoRecording)?)?),
    };
    recorded_to(inner, record)
}

fn recorded_to(
    inner: Box<dyn Vlm>,
    record: Option<&Path>,
) -> Result<Box<dyn Vlm>, BackendSetupError> {
    Ok(match record {
        Some(path) => Box::new(Record::new(inner, path)?),
        None => inner,
    })
}
