//! What a run asks of its VLM backend, and the backend it was started with.

use crate::vlm_backend::VlmKind;
use ogr_agents::budget::{PerRole, DEFAULT_MAX_TOKENS, DEFAULT_PROMPT_CHARS};
use serde::{Deserialize, Serialize};

/// What the run asks of its VLM backend: reply tokens and prompt characters per role,
/// and how many calls in a row may fail for good before the run stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VlmConfig {
    /// Most reply tokens (`max_tokens`), by role: `[vlm.max_tokens]` with `default = …`
    /// and overrides by role name.
    pub max_tokens: PerRole<u32>,
    /// Most prompt characters (system, prompt, earlier dialogue), by role; the context
    /// is cut in `ogr_agents::budget::CUT_ORDER` to fit.
    pub prompt_chars: PerRole<usize>,
    /// Calls in a row that fail with an error retrying cannot fix (bad key, unknown
    /// model, no server) before the run stops at the stage in progress (0: never).
    pub stop_after_failures: u32,
    /// The backend the run was started with (`ogr train` records it; `--resume` uses
    /// it unless told otherwise). No key is recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backend: Option<BackendRecord>,
}

/// Which VLM backend a run talks to: `[vlm.backend]` of its `config.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackendRecord {
    /// Which backend.
    pub kind: VlmKind,
    /// The model (openai).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The base URL up to `/v1` (openai).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_url: Option<String>,
    /// The structured-output mode (`off`, `json_schema`, `ollama`, `llama.cpp`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured: Option<String>,
    /// The recording answered from (replay).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<String>,
}

impl Default for VlmConfig {
    fn default() -> Self {
        Self {
            max_tokens: PerRole::uniform(DEFAULT_MAX_TOKENS),
            prompt_chars: PerRole::uniform(DEFAULT_PROMPT_CHARS),
            stop_after_failures: 3,
            backend: None,
        }
    }
}
