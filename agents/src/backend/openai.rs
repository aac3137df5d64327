//! An OpenAI-compatible chat-completions client (OpenAI, vLLM, Ollama, llama.cpp's
//! server, LM Studio). One HTTP request per sample (`n` is never sent: llama.cpp
//! rejects `n > 1`); images go as `data:image/png;base64,…` `image_url` parts; the seed
//! is sent within 0..2^31−1 (every server's integer type holds it); temperature unless
//! [`OpenAiConfig::send_temperature`] is off (reasoning models refuse any but their
//! default); a request's JSON schema in the server's own field when
//! [`OpenAiConfig::structured`] names one. Replies are read by [`super::reply`].
//! 429 and 5xx replies and transport failures are retried with exponential backoff,
//! honouring `Retry-After` (seconds or an HTTP date), within a budget of waiting per
//! call ([`OpenAiConfig::retry_budget`]); a 429 that names a spent quota
//! ([`super::retry::NOT_RATE_LIMITS`]), other 4xx replies, bad JSON and empty choices
//! are errors at once. A refusal of a request's images ([`super::images`]: a text-only
//! model, too many images, too large a request) is not retried as it was: the client
//! keeps the limit it shows and sends the request again with fewer, smaller or no
//! frames, and every later request within that limit.

use super::images::{largest_side, ImageLimits};
use super::reply::decode_completion;
use super::retry::{is_quota_error, retry_after};
use crate::vlm::{ImageNeed, Part, Speaker, Vlm, VlmError, VlmRequest, VlmResponse};
use base64::Engine as _;
use serde_json::{json, Value};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime};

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
    /// Most time one call spends waiting between its tries, all waits together: a
    /// server that asks (by `Retry-After`) for a longer wait than is left fails the
    /// call at once.
    pub retry_budget: Duration,
    /// Name of the reply-length field: `max_tokens` (vLLM, Ollama, llama.cpp, older
    /// OpenAI models) or `max_completion_tokens` (newer OpenAI models).
    pub max_tokens_field: String,
    /// Whether to send `temperature` (off for reasoning models, which accept only
    /// their default).
    pub send_temperature: bool,
    /// How a request's JSON schema is sent (off: not at all).
    pub structured: Structured,
}

/// Where a server takes a JSON schema the reply must follow (structured output).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Structured {
    /// Not sent: the prompt's format instructions and the parser's repair rounds only.
    #[default]
    Off,
    /// `response_format: {"type": "json_schema", …}`: OpenAI, vLLM (guided decoding),
    /// LM Studio, Ollama's newer `/v1` layer.
    JsonSchema,
    /// Ollama's own `format: <schema>` field.
    OllamaFormat,
    /// llama.cpp's server's own `json_schema: <schema>` field.
    LlamaCpp,
}

impl std::str::FromStr for Structured {
    type Err = VlmError;
    fn from_str(s: &str) -> Result<Self, VlmError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "off" | "none" | "" => Ok(Structured::Off),
            "json_schema" | "openai" | "vllm" => Ok(Structured::JsonSchema),
            "ollama" => Ok(Structured::OllamaFormat),
            "llama.cpp" | "llamacpp" | "llama-cpp" => Ok(Structured::LlamaCpp),
            other => Err(VlmError::Config(format!(
                "OGR_VLM_STRUCTURED = `{other}`: expected off, json_schema (OpenAI, vLLM), ollama or llama.cpp"
            ))),
        }
    }
}

/// Seconds one call may spend waiting between tries by default: enough for a server
/// that asks for 30 s once, or for four backoffs and a 9 s `Retry-After`.
pub const DEFAULT_RETRY_BUDGET_S: u64 = 45;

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
            retry_budget: Duration::from_secs(DEFAULT_RETRY_BUDGET_S),
            max_tokens_field: "max_tokens".into(),
            send_temperature: true,
            structured: Structured::Off,
        }
    }
}

impl OpenAiConfig {
    /// From `OGR_VLM_BASE_URL` (falls back to `OPENAI_BASE_URL`), `OGR_VLM_MODEL`
    /// (required), `OGR_VLM_API_KEY` (falls back to `OPENAI_API_KEY`),
    /// `OGR_VLM_TIMEOUT_S`, `OGR_VLM_MAX_RETRIES`, `OGR_VLM_RETRY_BUDGET_S`,
    /// `OGR_VLM_MAX_TOKENS_FIELD`
    /// (`max_tokens` or `max_completion_tokens`), `OGR_VLM_TEMPERATURE` (`send` or
    /// `omit`) and `OGR_VLM_STRUCTURED` (`off`, `json_schema`, `ollama`, `llama.cpp`).
    pub fn from_env() -> Result<Self, VlmError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// As [`from_env`](Self::from_env), reading variables through `get`.
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, VlmError> {
        let mut c = Self::default();
        let nonempty = |k: &str| get(k).filter(|v| !v.trim().is_empty());
        if let Some(url) = nonempty("OGR_VLM_BASE_URL").or_else(|| nonempty("OPENAI_BASE_URL")) {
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
        if let Some(t) = nonempty("OGR_VLM_RETRY_BUDGET_S") {
            let s: f64 = t
                .trim()
                .parse()
                .ok()
                .filter(|s: &f64| s.is_finite() && *s >= 0.0)
                .ok_or_else(|| {
                    VlmError::Config(format!(
                        "OGR_VLM_RETRY_BUDGET_S = `{t}` is not a number of seconds (0 or more)"
                    ))
                })?;
            c.retry_budget = Duration::from_secs_f64(s.min(86_400.0));
        }
        if let Some(f) = nonempty("OGR_VLM_MAX_TOKENS_FIELD") {
            let f = f.trim();
            if !matches!(f, "max_tokens" | "max_completion_tokens") {
                return Err(VlmError::Config(format!(
                    "OGR_VLM_MAX_TOKENS_FIELD = `{f}`: expected max_tokens or max_completion_tokens"
                )));
            }
            c.max_tokens_field = f.to_string();
        }
        if let Some(t) = nonempty("OGR_VLM_TEMPERATURE") {
            c.send_temperature = match t.trim() {
                "send" => true,
                "omit" => false,
                other => {
                    return Err(VlmError::Config(format!(
                        "OGR_VLM_TEMPERATURE = `{other}`: expected send or omit"
                    )))
                }
            };
        }
        if let Some(s) = nonempty("OGR_VLM_STRUCTURED") {
            c.structured = s.parse()?;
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
    images: Mutex<ImageLimits>,
    warnings: Mutex<Vec<String>>,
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
    /// Nothing listens at the address (retried, and reported as unreachable).
    Unreachable(String),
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
        Ok(Self {
            config,
            agent,
            url,
            images: Mutex::new(ImageLimits::default()),
            warnings: Mutex::new(Vec::new()),
        })
    }

    /// What the server has shown it accepts of a request's images so far (learned from
    /// its refusals; none known at first).
    pub fn image_limits(&self) -> ImageLimits {
        self.images
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The endpoint called.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The settings it was built with.
    pub fn config(&self) -> &OpenAiConfig {
        &self.config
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
            "seed": req.sampling.wire_seed(),
        });
        if self.config.send_temperature {
            body["temperature"] = json!(req.sampling.temperature);
        }
        body[self.config.max_tokens_field.as_str()] = json!(req.sampling.max_tokens);
        if let Some(schema) = &req.response_schema {
            match self.config.structured {
                Structured::Off => {}
                Structured::JsonSchema => {
                    body["response_format"] = json!({"type": "json_schema", "json_schema": {
                        "name": req.role.name().replace('-', "_"), "schema": schema}});
                }
                Structured::OllamaFormat => body["format"] = schema.clone(),
                Structured::LlamaCpp => body["json_schema"] = schema.clone(),
            }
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
                    .and_then(|v| retry_after(v, SystemTime::now()));
                let body: String = resp
                    .into_string()
                    .unwrap_or_default()
                    .chars()
                    .take(500)
                    .collect();
                // A refusal of the images (llama.cpp's and Ollama's are 500s) is not
                // retried as it was: `call` sends fewer or smaller frames.
                let images = super::images::refusal(status, &body).is_some();
                if !images && ((status == 429 && !is_quota_error(&body)) || status >= 500) {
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
                } else if matches!(
                    t.kind(),
                    ureq::ErrorKind::ConnectionFailed | ureq::ErrorKind::Dns
                ) {
                    Err(Failure::Unreachable(t.to_string()))
                } else {
                    Err(Failure::Transient(t.to_string(), None))
                }
            }
        }
    }

    fn decode(&self, text: &str) -> Result<VlmResponse, VlmError> {
        decode_completion(text, &self.url)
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

impl OpenAi {
    /// One request, with its retries.
    fn send(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        let start = Instant::now();
        let body = self.body(req).to_string();
        let mut wait = self.config.backoff;
        let mut waited = Duration::ZERO;
        let mut last = Failure::Transient(String::new(), None);
        let mut attempts = 0;
        for attempt in 0..=self.config.max_retries {
            if attempt > 0 {
                let left = self.config.retry_budget.saturating_sub(waited);
                let this = wait.min(self.config.max_backoff);
                if this > left {
                    if let Failure::Transient(msg, _) = &mut last {
                        msg.push_str(&format!(
                            " (the next try would wait {:.1} s, past the retry budget of {:.0} s a call: OGR_VLM_RETRY_BUDGET_S)",
                            this.as_secs_f64(),
                            self.config.retry_budget.as_secs_f64()
                        ));
                    }
                    break;
                }
                std::thread::sleep(this);
                waited += this;
                wait = wait.saturating_mul(2);
            }
            attempts += 1;
            match self.once(&body) {
                Ok(mut r) => {
                    r.latency = start.elapsed();
                    return Ok(r);
                }
                Err(Failure::Fatal(e)) => return Err(e),
                Err(Failure::Transient(msg, Some(ra))) => {
                    // The server's own wait, up to the longest single wait.
                    wait = wait.max(ra.min(self.config.max_backoff));
                    last = Failure::Transient(msg, None);
                }
                Err(f) => last = f,
            }
        }
        let url = self.url.clone();
        Err(match last {
            Failure::Timeout => VlmError::Timeout {
                url,
                seconds: self.config.timeout.as_secs_f64(),
                attempts,
                total_seconds: start.elapsed().as_secs_f64(),
            },
            Failure::Unreachable(last) => VlmError::Unreachable {
                url,
                attempts,
                last,
            },
            Failure::Transient(last, _) => VlmError::Exhausted {
                url,
                attempts,
                last,
            },
            Failure::Fatal(e) => e,
        })
    }
}

impl Vlm for OpenAi {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        let start = Instant::now();
        let mut tightened = false;
        let result = loop {
            let cut = self.image_limits().apply(req);
            let sent = cut.as_ref().unwrap_or(req);
            match self.send(sent) {
                Ok(mut r) => {
                    r.latency = start.elapsed();
                    break Ok(r);
                }
                Err(e) => {
                    let smaller = e.image_refusal().is_some_and(|refusal| {
                        let words = match &e {
                            VlmError::Status { body, .. } => body.as_str(),
                            _ => "",
                        };
                        self.images
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .tighten(
                                refusal,
                                sent.image_count(),
                                largest_side(&sent.messages),
                                words,
                            )
                    });
                    if !smaller {
                        break Err(e);
                    }
                    tightened = true;
                }
            }
        };
        if tightened {
            let warning = format!(
                "{} refused a request's frames: {}",
                self.name(),
                self.image_limits().describe()
            );
            self.warnings
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .push(warning);
        }
        result
    }

    fn name(&self) -> String {
        format!("openai:{}", self.config.model)
    }

    fn take_warnings(&self) -> Vec<String> {
        std::mem::take(&mut *self.warnings.lock().unwrap_or_else(|p| p.into_inner()))
    }

    fn preflight(&self, images: Option<ImageNeed>) -> Result<Vec<String>, VlmError> {
        let report = super::probe::probe(self, images, false);
        // What the probe taught is said once, below.
        self.take_warnings();
        report.text.map(|_| ())?;
        if let Some(image) = report.image {
            image.map(|_| ())?;
        }
        let limits = self.image_limits();
        Ok(if limits.is_none() {
            Vec::new()
        } else {
            vec![format!(
                "{} does not take the run's frames as rendered: {}",
                self.name(),
                limits.describe()
            )]
        })
    }
}
