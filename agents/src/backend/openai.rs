//! An OpenAI-compatible chat-completions client (OpenAI, vLLM, Ollama, llama.cpp's
//! server). One HTTP request per sample (`n` is never sent: llama.cpp rejects `n > 1`);
//! images go as `data:image/png;base64,…` `image_url` parts; temperature and seed are
//! always sent; a JSON schema goes as `response_format` when the request has one.
//! 429 and 5xx replies and transport failures are retried with exponential backoff
//! (honouring `Retry-After`); other 4xx replies, bad JSON and empty choices are errors
//! at once.

use crate::vlm::{Part, Speaker, Usage, Vlm, VlmError, VlmRequest, VlmResponse};
use base64::Engine as _;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Client settings.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenAiConfig {
    /// Base URL up to and including `/v1` (e.g. `https://api.openai.com/v1`).
    pub base_url: String,
    /// Model name.
    pub model: String,
    /// Bearer token; `None` sends no `Authorization` header (local servers).
    pub api_key: Option<String>,
    /// Whole-request timeout.
    pub timeout: Duration,
    /// Connect timeout.
    pub connect_timeout: Duration,
    /// Retries after the first try (on 429, 5xx, transport errors and timeouts).
    pub max_retries: u32,
    /// First backoff; doubled on every retry.
    pub backoff: Duration,
    /// Longest single wait (also caps `Retry-After`).
    pub max_backoff: Duration,
    /// Name of the reply-length field: `max_tokens` (vLLM, Ollama, llama.cpp, older
    /// OpenAI models) or `max_completion_tokens` (newer OpenAI models).
    pub max_tokens_field: String,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        Self {
            base_url: "https://api.openai.com/v1".into(),
            model: String::new(),
            api_key: None,
            timeout: Duration::from_secs(120),
            connect_timeout: Duration::from_secs(10),
            max_retries: 4,
            backoff: Duration::from_millis(500),
            max_backoff: Duration::from_secs(30),
            max_tokens_field: "max_tokens".into(),
        }
    }
}

impl OpenAiConfig {
    /// From `OGR_VLM_BASE_URL`, `OGR_VLM_MODEL` (required), `OGR_VLM_API_KEY` (falls back
    /// to `OPENAI_API_KEY`), `OGR_VLM_TIMEOUT_S`, `OGR_VLM_MAX_RETRIES` and
    /// `OGR_VLM_MAX_TOKENS_FIELD`.
    pub fn from_env() -> Result<Self, VlmError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// As [`from_env`](Self::from_env), reading variables through `get`.
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, VlmError> {
        let mut c = Self::default();
        let nonempty = |k: &str| get(k).filter(|v| !v.trim().is_empty());
        if let Some(url) = nonempty("OGR_VLM_BASE_URL") {
            c.base_url = url.trim().to_string();
        }
        c.model = nonempty("OGR_VLM_MODEL").ok_or_else(|| {
            VlmError::Config("OGR_VLM_MODEL is not set (the model name the server serves)".into())
        })?;
        c.api_key = nonempty("OGR_VLM_API_KEY").or_else(|| nonempty("OPENAI_API_KEY"));
        if let Some(t) = nonempty("OGR_VLM_TIMEOUT_S") {
            let s: f64 = t.trim().parse().map_err(|_| {
                VlmError::Config(format!(
                    "OGR_VLM_TIMEOUT_S = `{t}` is not a number of seconds"
                ))
            })?;
            if !(s.is_finite() && s > 0.0) {
                return Err(VlmError::Config(format!(
                    "OGR_VLM_TIMEOUT_S = `{t}` must be positive"
                )));
            }
            c.timeout = Duration::from_secs_f64(s);
        }
        if let Some(f) = nonempty("OGR_VLM_MAX_TOKENS_FIELD") {
            c.max_tokens_field = f.trim().to_string();
        }
        if let Some(r) = nonempty("OGR_VLM_MAX_RETRIES") {
            c.max_retries = r.trim().parse().map_err(|_| {
                VlmError::Config(format!("OGR_VLM_MAX_RETRIES = `{r}` is not a whole number"))
            })?;
        }
        if !(c.base_url.starts_with("http://") || c.base_url.starts_with("https://")) {
            return Err(VlmError::Config(format!(
                "OGR_VLM_BASE_URL = `{}` must start with http:// or https://",
                c.base_url
            )));
        }
        Ok(c)
    }
}

/// The client.
pub struct OpenAi {
    config: OpenAiConfig,
    agent: ureq::Agent,
    url: String,
}

impl std::fmt::Debug for OpenAi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenAi")
            .field("url", &self.url)
            .field("model", &self.config.model)
            .finish_non_exhaustive()
    }
}

enum Failure {
    /// Retrying may help.
    Transient(String, Option<Duration>),
    /// Timed out (retried, and reported as a timeout at the end).
    Timeout,
    /// Final.
    Fatal(VlmError),
}

impl OpenAi {
    /// A client for `config`.
    pub fn new(config: OpenAiConfig) -> Result<Self, VlmError> {
        if config.model.trim().is_empty() {
            return Err(VlmError::Config("no model name".into()));
        }
        let agent = ureq::AgentBuilder::new()
            .timeout_connect(config.connect_timeout)
            .timeout(config.timeout)
            .build();
        let url = format!("{}/chat/completions", config.base_url.trim_end_matches('/'));
        Ok(Self { config, agent, url })
    }

    /// The endpoint called.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The JSON body sent for `req`.
    pub fn body(&self, req: &VlmRequest) -> Value {
        let mut messages = vec![json!({"role": "system", "content": req.system})];
        for m in &req.messages {
            let role = match m.role {
                Speaker::User => "user",
                Speaker::Assistant => "assistant",
            };
            let content = if m.image_count() == 0 {
                Value::String(m.text())
            } else {
                Value::Array(
                    m.parts
                        .iter()
                        .map(|p| match p {
                            Part::Text(t) => json!({"type": "text", "text": t}),
                            Part::Png(bytes) => json!({"type": "image_url", "image_url": {
                                "url": format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes))}}),
                        })
                        .collect(),
                )
            };
            messages.push(json!({"role": role, "content": content}));
        }
        let mut body = json!({
            "model": self.config.model,
            "messages": messages,
            "temperature": req.sampling.temperature,
            "seed": req.sampling.seed,
        });
        body[self.config.max_tokens_field.as_str()] = json!(req.sampling.max_tokens);
        if let Some(schema) = &req.response_schema {
            body["response_format"] = json!({"type": "json_schema", "json_schema": {
                "name": req.role.name().replace('-', "_"), "schema": schema}});
        }
        body
    }

    fn once(&self, body: &str) -> Result<VlmResponse, Failure> {
        let mut r = self
            .agent
            .post(&self.url)
            .set("Content-Type", "application/json")
            .set("Accept", "application/json");
        if let Some(key) = &self.config.api_key {
            r = r.set("Authorization", &format!("Bearer {key}"));
        }
        match r.send_string(body) {
            Ok(resp) => {
                let text = resp.into_string().map_err(|e| {
                    if is_timeout(&e) {
                        Failure::Timeout
                    } else {
                        Failure::Transient(format!("reading the body: {e}"), None)
                    }
                })?;
                self.decode(&text).map_err(Failure::Fatal)
            }
            Err(ureq::Error::Status(status, resp)) => {
                let retry_after = resp
                    .header("retry-after")
                    .and_then(|v| v.trim().parse::<f64>().ok())
                    .map(Duration::from_secs_f64);
                let body: String = resp
                    .into_string()
                    .unwrap_or_default()
                    .chars()
                    .take(500)
                    .collect();
                if status == 429 || status >= 500 {
                    Err(Failure::Transient(
                        format!("HTTP {status}: {body}"),
                        retry_after,
                    ))
                } else {
                    Err(Failure::Fatal(VlmError::Status {
                        url: self.url.clone(),
                        status,
                        body,
                    }))
                }
            }
            Err(ureq::Error::Transport(t)) => {
                if is_timeout(&t) {
                    Err(Failure::Timeout)
                } else {
                    Err(Failure::Transient(t.to_string(), None))
                }
            }
        }
    }

    fn decode(&self, text: &str) -> Result<VlmResponse, VlmError> {
        let bad = |message: String| VlmError::BadJson {
            url: self.url.clone(),
            message,
        };
        let v: Value = serde_json::from_str(text).map_err(|e| {
            bad(format!(
                "{e} (body starts `{}`)",
                text.chars().take(80).collect::<String>()
            ))
        })?;
        let choices = v
            .get("choices")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("no `choices` array".into()))?;
        let first = choices.first().ok_or_else(|| VlmError::EmptyChoices {
            url: self.url.clone(),
            detail: "`choices` is empty".into(),
        })?;
        let content = first
            .pointer("/message/content")
            .and_then(Value::as_str)
            .ok_or_else(|| VlmError::EmptyChoices {
                url: self.url.clone(),
                detail: format!(
                    "choice 0 has no text content (finish_reason {})",
                    first
                        .get("finish_reason")
                        .map_or("unknown".to_string(), |f| f.to_string())
                ),
            })?;
        let tokens = |k: &str| {
            v.get("usage")
                .and_then(|u| u.get(k))
                .and_then(Value::as_u64)
        };
        Ok(VlmResponse {
            text: content.to_string(),
            usage: Usage {
                prompt_tokens: tokens("prompt_tokens"),
                completion_tokens: tokens("completion_tokens"),
            },
            latency: Duration::ZERO,
        })
    }
}

fn is_timeout(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(err) = cur {
        if let Some(io) = err.downcast_ref::<std::io::Error>() {
            if matches!(
                io.kind(),
                std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
            ) {
                return true;
            }
        }
        if err.to_string().contains("timed out") {
            return true;
        }
        cur = err.source();
    }
    false
}

impl Vlm for OpenAi {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        let start = Instant::now();
        let body = self.body(req).to_string();
        let mut wait = self.config.backoff;
        let mut last = String::new();
        let mut timed_out = false;
        for attempt in 0..=self.config.max_retries {
            if attempt > 0 {
                std::thread::sleep(wait.min(self.config.max_backoff));
                wait = wait.saturating_mul(2);
            }
            match self.once(&body) {
                Ok(mut r) => {
                    r.latency = start.elapsed();
                    return Ok(r);
                }
                Err(Failure::Fatal(e)) => return Err(e),
                Err(Failure::Timeout) => {
                    timed_out = true;
                    last = format!("timed out after {:.1} s", self.config.timeout.as_secs_f64());
                }
                Err(Failure::Transient(msg, retry_after)) => {
                    timed_out = false;
                    last = msg;
                    if let Some(ra) = retry_after {
                        wait = wait.max(ra);
                    }
                }
            }
        }
        if timed_out {
            return Err(VlmError::Timeout {
                url: self.url.clone(),
                seconds: self.config.timeout.as_secs_f64(),
            });
        }
        Err(VlmError::Exhausted {
            url: self.url.clone(),
            attempts: self.config.max_retries + 1,
            last,
        })
    }

    fn name(&self) -> String {
        format!("openai:{}", self.config.model)
    }
}
