//! The VLM backend of a run: what `ogr train` records in `[vlm.backend]` of the run's
//! `config.toml` (kind, model, base URL, structured-output mode; never the key), and
//! the backend `--resume` builds from that record unless `--vlm` says otherwise.

use anyhow::{anyhow, bail};
use ogr_agents::backend::{Heuristic, OpenAi, OpenAiConfig, Record, Replay, Structured};
use ogr_agents::Vlm;
use ogr_engine::train_config::BackendRecord;
use std::path::PathBuf;

/// The record of `--vlm kind` (with `--replay`) as this process configures it.
pub fn record(kind: &str, replay: Option<&PathBuf>) -> anyhow::Result<BackendRecord> {
    let mut r = BackendRecord {
        kind: kind.to_string(),
        model: None,
        base_url: None,
        structured: None,
        replay: replay.map(|p| p.display().to_string()),
    };
    if kind == "openai" {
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

/// The backend a resumed run talks to, and the line that says which: `--vlm` when
/// given, else the run's recorded backend (its model, base URL and structured-output
/// mode over the environment's `OGR_VLM_*`, the key from the environment), else (a run
/// recorded before backends were) the heuristic.
pub fn for_resume(
    recorded: Option<&BackendRecord>,
    vlm: Option<&str>,
    replay: Option<&PathBuf>,
    record_to: Option<&PathBuf>,
) -> anyhow::Result<(Box<dyn Vlm>, String, String)> {
    if let Some(kind) = vlm {
        let b = backend(kind, replay, record_to)?;
        let was = recorded.map_or("no recorded backend".to_string(), describe);
        let line = format!(
            "resuming with --vlm {kind} ({}), as asked; the run started with {was}",
            b.name()
        );
        return Ok((b, kind.to_string(), line));
    }
    let Some(r) = recorded else {
        let b = backend("heuristic", None, record_to)?;
        let line = "resuming with the heuristic backend: the run's config.toml records no backend (pass --vlm to choose one)".to_string();
        return Ok((b, "heuristic".into(), line));
    };
    let b: Box<dyn Vlm> = match r.kind.as_str() {
        "openai" => {
            let lookup = |k: &str| match k {
                "OGR_VLM_MODEL" => r.model.clone(),
                "OGR_VLM_BASE_URL" => r.base_url.clone(),
                "OGR_VLM_STRUCTURED" => r.structured.clone(),
                _ => std::env::var(k).ok(),
            };
            let c = OpenAiConfig::from_lookup(lookup)?;
            let inner = Box::new(ogr_agents::backend::OpenAi::new(c)?);
            match record_to {
                Some(p) => Box::new(ogr_agents::backend::Record::new(inner, p.clone())?),
                None => inner,
            }
        }
        "replay" => {
            let file = replay.cloned().or_else(|| r.replay.as_ref().map(PathBuf::from));
            let file = file.ok_or_else(|| {
                anyhow!("the run was answered by --vlm replay; pass --replay FILE to resume it")
            })?;
            backend("replay", Some(&file), record_to)?
        }
        "heuristic" => backend("heuristic", None, record_to)?,
        other => bail!("the run's config.toml records the backend kind `{other}`, which this ogr does not know; pass --vlm"),
    };
    let line = format!(
        "resuming with the run's backend {} (pass --vlm to use another)",
        describe(r)
    );
    Ok((b, r.kind.clone(), line))
}

/// `openai:MODEL at URL (structured output MODE)`, or the kind.
pub fn describe(r: &BackendRecord) -> String {
    match (&r.model, &r.base_url) {
        (Some(m), Some(u)) => format!(
            "{}:{m} at {u} (structured output {})",
            r.kind,
            r.structured.as_deref().unwrap_or("off")
        ),
        _ => r.kind.clone(),
    }
}

/// The backend named by `--vlm` (with `--replay` / `--record`).
pub fn backend(
    vlm: &str,
    replay: Option<&PathBuf>,
    record: Option<&PathBuf>,
) -> anyhow::Result<Box<dyn Vlm>> {
    let inner: Box<dyn Vlm> = match vlm {
        "heuristic" => Box::new(Heuristic),
        "openai" => Box::new(OpenAi::new(OpenAiConfig::from_env()?)?),
        "replay" => {
            let path = replay.ok_or_else(|| anyhow!("--vlm replay needs --replay FILE"))?;
            Box::new(Replay::open(path)?)
        }
        other => bail!("unknown --vlm `{other}`; expected heuristic, openai or replay"),
    };
    Ok(match record {
        Some(path) => Box::new(Record::new(inner, path.clone())?),
        None => inner,
    })
}
