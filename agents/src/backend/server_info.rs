//! What a server says of its context size, where it says it: vLLM's `/v1/models`
//! (`max_model_len` of the served model), llama.cpp's `/props`
//! (`default_generation_settings.n_ctx`, the slot's context), Ollama's `/api/show`
//! (`num_ctx` in the model's `parameters` when its Modelfile sets one, else the
//! model's own `<architecture>.context_length` in `model_info`). OpenAI says none.

use super::OpenAiConfig;
use serde_json::{json, Value};
use std::time::Duration;

/// A context size a server reported.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ContextSize {
    /// Tokens.
    pub tokens: u64,
    /// Where it was read (`vLLM /v1/models max_model_len`, …).
    pub source: &'static str,
    /// What else to know of it (Ollama serves less than the model's length unless
    /// told otherwise).
    pub note: Option<&'static str>,
}

/// The server root: the base URL without its trailing `/v1`.
fn root(base_url: &str) -> &str {
    let b = base_url.trim_end_matches('/');
    b.strip_suffix("/v1").unwrap_or(b)
}

/// The context size `cfg`'s server reports, asking vLLM's, llama.cpp's and Ollama's
/// endpoints in turn (each with a short timeout); None when none answers with one.
pub fn context_size(cfg: &OpenAiConfig) -> Option<ContextSize> {
    let agent = ureq::AgentBuilder::new()
        .timeout_connect(cfg.connect_timeout.min(Duration::from_secs(5)))
        .timeout(Duration::from_secs(5))
        .build();
    let auth = |r: ureq::Request| match &cfg.api_key {
        Some(k) => r.set("Authorization", &format!("Bearer {k}")),
        None => r,
    };
    let get =
        |url: String| -> Option<Value> { auth(agent.get(&url)).call().ok()?.into_json().ok() };
    let base = cfg.base_url.trim_end_matches('/');
    let root = root(base);
    if let Some(models) = get(format!("{base}/models")) {
        let served = models["data"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|m| m["id"] == cfg.model.as_str())
            .and_then(|m| m["max_model_len"].as_u64());
        if let Some(tokens) = served {
            return Some(ContextSize {
                tokens,
                source: "vLLM /v1/models max_model_len",
                note: None,
            });
        }
    }
    if let Some(tokens) = get(format!("{root}/props"))
        .and_then(|p| p["default_generation_settings"]["n_ctx"].as_u64())
    {
        return Some(ContextSize {
            tokens,
            source: "llama.cpp /props n_ctx",
            note: None,
        });
    }
    let show: Value = auth(agent.post(&format!("{root}/api/show")))
        .send_json(json!({"model": cfg.model}))
        .ok()?
        .into_json()
        .ok()?;
    ollama_context(&show)
}

/// Ollama's `/api/show` answer read for a context size.
fn ollama_context(show: &Value) -> Option<ContextSize> {
    let num_ctx = show["parameters"].as_str().and_then(|p| {
        p.lines().find_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some("num_ctx")).then(|| w.next()?.parse().ok())?
        })
    });
    if let Some(tokens) = num_ctx {
        return Some(ContextSize {
            tokens,
            source: "Ollama /api/show num_ctx",
            note: None,
        });
    }
    let tokens = show["model_info"]
        .as_object()?
        .iter()
        .find(|(k, _)| k.ends_with(".context_length"))?
        .1
        .as_u64()?;
    Some(ContextSize {
        tokens,
        source: "Ollama /api/show model_info context_length",
        note: Some("the model's length: Ollama serves OLLAMA_CONTEXT_LENGTH of it (4k by default on small GPUs) and cuts longer prompts silently"),
    })
}
