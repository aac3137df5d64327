//! The one interface every VLM backend sits behind: a request of role, system text,
//! text and PNG messages and sampling settings, answered by text, usage and latency.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use std::time::Duration;

/// The seven agent roles of the paper's section IV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Plans the stage: a reward objective and a curriculum objective.
    Orchestrator,
    /// Turns the reward objective and component trajectories into a reward blueprint.
    RewardAnalyst,
    /// Judges the last curriculum from SR / CR / TOR per task.
    CurriculumAnalyst,
    /// Writes the reward as a Rhai script.
    RewardGenerator,
    /// Picks task weights over the two-level task set.
    CurriculumGenerator,
    /// Scores one test clip 0–10.
    Scorer,
    /// Picks the best branch of the stage.
    Reflector,
}

impl Role {
    /// Every role, in the order a stage calls them.
    pub const ALL: [Role; 7] = [
        Role::Orchestrator,
        Role::RewardAnalyst,
        Role::CurriculumAnalyst,
        Role::RewardGenerator,
        Role::CurriculumGenerator,
        Role::Scorer,
        Role::Reflector,
    ];

    /// Kebab-case name ("reward-generator"), also the prompt template's file stem.
    pub fn name(self) -> &'static str {
        match self {
            Role::Orchestrator => "orchestrator",
            Role::RewardAnalyst => "reward-analyst",
            Role::CurriculumAnalyst => "curriculum-analyst",
            Role::RewardGenerator => "reward-generator",
            Role::CurriculumGenerator => "curriculum-generator",
            Role::Scorer => "scorer",
            Role::Reflector => "reflector",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A role name that is not one of the seven.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown role `{0}`: expected one of orchestrator, reward-analyst, curriculum-analyst, reward-generator, curriculum-generator, scorer, reflector")]
pub struct UnknownRole(pub String);

impl FromStr for Role {
    type Err = UnknownRole;
    fn from_str(s: &str) -> Result<Self, UnknownRole> {
        let norm = s.trim().to_ascii_lowercase().replace('_', "-");
        Role::ALL
            .into_iter()
            .find(|r| r.name() == norm)
            .ok_or_else(|| UnknownRole(s.to_string()))
    }
}

/// Who speaks a message of the dialogue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Speaker {
    /// The framework (the prompt).
    User,
    /// The model (an earlier reply, kept for repair rounds and memory).
    Assistant,
}

/// One part of a message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    /// Text.
    Text(String),
    /// A PNG image (a sampled clip frame), as its file bytes.
    Png(Vec<u8>),
}

/// One message of the dialogue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Message {
    /// Who speaks it.
    pub role: Speaker,
    /// Its text and image parts, in order.
    pub parts: Vec<Part>,
}

impl Message {
    /// A user message of one text part.
    pub fn user(text: impl Into<String>) -> Self {
        Self {
            role: Speaker::User,
            parts: vec![Part::Text(text.into())],
        }
    }

    /// An assistant message of one text part.
    pub fn assistant(text: impl Into<String>) -> Self {
        Self {
            role: Speaker::Assistant,
            parts: vec![Part::Text(text.into())],
        }
    }

    /// The message's text parts joined by blank lines.
    pub fn text(&self) -> String {
        let texts: Vec<&str> = self
            .parts
            .iter()
            .filter_map(|p| match p {
                Part::Text(t) => Some(t.as_str()),
                Part::Png(_) => None,
            })
            .collect();
        texts.join("\n\n")
    }

    /// Number of image parts.
    pub fn image_count(&self) -> usize {
        self.parts
            .iter()
            .filter(|p| matches!(p, Part::Png(_)))
            .count()
    }
}

/// Sampling settings of one call.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sampling {
    /// Sampling temperature (always sent to HTTP servers).
    pub temperature: f64,
    /// Seed; the N_G parallel samples of a stage differ by it.
    pub seed: u64,
    /// Most tokens in the reply.
    pub max_tokens: u32,
}

/// The largest seed sent to a server: 2^31 − 1 fits vLLM's int64, Ollama's Go `int`,
/// llama.cpp's `uint32` and OpenAI's integer alike.
pub const MAX_WIRE_SEED: u64 = (1 << 31) - 1;

impl Sampling {
    /// The seed as sent to a server: itself when it is at most [`MAX_WIRE_SEED`], else
    /// its bits folded into that range (the same seed always gives the same value).
    pub fn wire_seed(&self) -> u64 {
        let s = self.seed;
        if s <= MAX_WIRE_SEED {
            s
        } else {
            (s ^ (s >> 31) ^ (s >> 62)) & MAX_WIRE_SEED
        }
    }
}

impl Default for Sampling {
    fn default() -> Self {
        Self {
            temperature: 0.7,
            seed: 0,
            max_tokens: 2048,
        }
    }
}

/// Where a call sits in a run: replay looks replies up by (role, key).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
pub struct CallKey {
    /// Training stage (1-based in the paper; any numbering the caller keeps).
    pub stage: u32,
    /// Parallel branch (0..N_G).
    pub branch: u32,
    /// Attempt within a repair loop (0 = first ask).
    pub attempt: u32,
    /// Which of several calls of the role for the same branch (the scorer's clip index;
    /// 0 otherwise).
    #[serde(default)]
    pub item: u32,
}

impl fmt::Display for CallKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "stage {} branch {}", self.stage, self.branch)?;
        if self.item != 0 {
            write!(f, " item {}", self.item)?;
        }
        write!(f, " attempt {}", self.attempt)
    }
}

/// One VLM call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VlmRequest {
    /// The agent asking.
    pub role: Role,
    /// System text (role assignment).
    pub system: String,
    /// The dialogue: prompt, and in repair rounds earlier replies and error reports.
    pub messages: Vec<Message>,
    /// Sampling settings.
    pub sampling: Sampling,
    /// JSON schema the reply must follow, for roles with structured output.
    pub response_schema: Option<serde_json::Value>,
    /// Where the call sits in the run.
    pub key: CallKey,
}

impl VlmRequest {
    /// Text of the last user message (the current prompt or repair request).
    pub fn last_user_text(&self) -> String {
        self.messages
            .iter()
            .rev()
            .find(|m| m.role == Speaker::User)
            .map(Message::text)
            .unwrap_or_default()
    }

    /// Number of image parts over all messages.
    pub fn image_count(&self) -> usize {
        self.messages.iter().map(Message::image_count).sum()
    }
}

/// Token counts, where the backend knows them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Usage {
    /// Tokens of the prompt.
    pub prompt_tokens: Option<u64>,
    /// Tokens of the reply.
    pub completion_tokens: Option<u64>,
}

/// A VLM's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VlmResponse {
    /// The reply text.
    pub text: String,
    /// Token counts.
    pub usage: Usage,
    /// Wall time of the call (including retries).
    #[serde(with = "duration_ms")]
    pub latency: Duration,
    /// The server stopped at the token limit (`finish_reason: "length"`): the text is
    /// cut off.
    #[serde(default)]
    pub truncated: bool,
}

mod duration_ms {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::time::Duration;
    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64() * 1000.0)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        let ms = f64::deserialize(d)?;
        Ok(Duration::from_secs_f64(ms.max(0.0) / 1000.0))
    }
}

/// Why a call produced no reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VlmError {
    /// The server answered with an error status that retrying will not fix (4xx).
    #[error("{url}: HTTP {status}: {body}")]
    Status {
        /// The endpoint.
        url: String,
        /// HTTP status.
        status: u16,
        /// The start of the body (the server's explanation).
        body: String,
    },
    /// Still failing after every retry (429, 5xx or transport trouble).
    #[error("{url}: gave up after {attempts} attempt(s): {last}")]
    Exhausted {
        /// The endpoint.
        url: String,
        /// Attempts made.
        attempts: u32,
        /// The last failure.
        last: String,
    },
    /// The server took longer than the timeout on the last try (reported after
    /// retries).
    #[error("{url}: timed out: {attempts} tries of up to {seconds:.1} s each, {total_seconds:.1} s in all")]
    Timeout {
        /// The endpoint.
        url: String,
        /// The timeout of one try.
        seconds: f64,
        /// Tries made.
        attempts: u32,
        /// Wall time of every try and wait together.
        total_seconds: f64,
    },
    /// Nothing answered at the address (connection refused, unknown host), after every
    /// retry.
    #[error("{url}: no server answers ({attempts} tries): {last}")]
    Unreachable {
        /// The endpoint.
        url: String,
        /// Tries made.
        attempts: u32,
        /// The last transport error.
        last: String,
    },
    /// The body was not the JSON an OpenAI-compatible server sends.
    #[error("{url}: bad response JSON: {message}")]
    BadJson {
        /// The endpoint.
        url: String,
        /// What was wrong.
        message: String,
    },
    /// The response had no choices, or a choice without text.
    #[error("{url}: the response has no usable choice ({detail})")]
    EmptyChoices {
        /// The endpoint.
        url: String,
        /// What was missing.
        detail: String,
    },
    /// Replay has no recorded reply for this call.
    #[error("replay {file}: no recorded reply for {role} at {key}")]
    ReplayMiss {
        /// The recording.
        file: String,
        /// The role asked.
        role: Role,
        /// The call's key.
        key: CallKey,
    },
    /// Reading or writing a recording failed.
    #[error("recording {file}: {message}")]
    Recording {
        /// The recording.
        file: String,
        /// What went wrong.
        message: String,
    },
    /// Bad backend configuration.
    #[error("VLM configuration: {0}")]
    Config(String),
    /// The request cannot be answered by this backend (e.g. the heuristic cannot find
    /// its data block).
    #[error("{backend} cannot answer this {role} request: {message}")]
    Unanswerable {
        /// Backend name.
        backend: &'static str,
        /// The role asked.
        role: Role,
        /// Why.
        message: String,
    },
}

impl VlmError {
    /// Whether later calls to the same backend cannot succeed either: a bad key (401,
    /// 403), an unknown model or endpoint (404), a spent quota or billing limit (402, or
    /// a 429 naming one of [`crate::backend::retry::NOT_RATE_LIMITS`]), no server at the
    /// address, or a bad configuration. A run counts these to stop when the backend is
    /// gone.
    pub fn is_unrecoverable(&self) -> bool {
        match self {
            VlmError::Status {
                status: 429, body, ..
            } => crate::backend::retry::is_quota_error(body),
            VlmError::Status { status, .. } => matches!(status, 401..=404),
            VlmError::Unreachable { .. } | VlmError::Config(_) => true,
            _ => false,
        }
    }
}

/// What servers say when a request does not fit the model's context: llama.cpp's
/// "exceeds the available context size", vLLM's and OpenAI's "maximum context
/// length", OpenAI's `context_length_exceeded`, and kin.
pub const CONTEXT_LIMIT_WORDS: [&str; 5] = [
    "exceeds the available context size",
    "maximum context length",
    "context_length_exceeded",
    "exceed_context_size_error",
    "longer than the maximum model length",
];

impl VlmError {
    /// Whether the server refused the request as too long for its context (a 400 or
    /// 413 with one of [`CONTEXT_LIMIT_WORDS`]): a smaller request may succeed.
    pub fn is_context_limit(&self) -> bool {
        match self {
            VlmError::Status {
                status: 400 | 413,
                body,
                ..
            } => {
                let b = body.to_ascii_lowercase();
                CONTEXT_LIMIT_WORDS.iter().any(|w| b.contains(w))
            }
            _ => false,
        }
    }
}

/// The images the largest request of a run sends: how many, and of what size (what
/// a preflight probes, so that a server's limits are known before the first stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageNeed {
    /// Frames in one request.
    pub count: usize,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
}

/// A vision-language model (or anything that answers like one).
pub trait Vlm: Send + Sync {
    /// Answers one request.
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError>;

    /// A short name recorded with every call ("heuristic", "openai:gpt-4o", "replay").
    fn name(&self) -> String;

    /// Checks, before a run, that the backend answers at all, and what it accepts of
    /// the run's largest image request when `images` says one (fewer, smaller or no
    /// frames, learned from the server's refusals and kept for the run's requests).
    /// Returns warnings of what the run will do differently; backends without a server
    /// to reach have nothing to check.
    fn preflight(&self, _images: Option<ImageNeed>) -> Result<Vec<String>, VlmError> {
        Ok(Vec::new())
    }

    /// Warnings of what the backend changed in the run's requests since it was last
    /// asked (a limit on images a refusal showed mid-run), each once.
    fn take_warnings(&self) -> Vec<String> {
        Vec::new()
    }
}

impl<T: Vlm + ?Sized> Vlm for Box<T> {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        (**self).call(req)
    }
    fn name(&self) -> String {
        (**self).name()
    }
    fn preflight(&self, images: Option<ImageNeed>) -> Result<Vec<String>, VlmError> {
        (**self).preflight(images)
    }
    fn take_warnings(&self) -> Vec<String> {
        (**self).take_warnings()
    }
}

impl<T: Vlm + ?Sized> Vlm for std::sync::Arc<T> {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        (**self).call(req)
    }
    fn name(&self) -> String {
        (**self).name()
    }
    fn preflight(&self, images: Option<ImageNeed>) -> Result<Vec<String>, VlmError> {
        (**self).preflight(images)
    }
    fn take_warnings(&self) -> Vec<String> {
        (**self).take_warnings()
    }
}
