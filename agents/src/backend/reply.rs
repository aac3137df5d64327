//! Reading a chat-completions reply the way the servers really send it: `content` as a
//! string or as a list of parts (OpenAI's and vLLM's newer shape), null `content` with
//! the answer in `reasoning_content` (vLLM, llama.cpp) or `reasoning` (Ollama), a
//! `<think>…</think>` preamble before the answer (stripped), and `finish_reason:
//! "length"` marking a reply cut off at the token limit.

use crate::vlm::{Usage, VlmError, VlmResponse};
use serde_json::Value;
use std::time::Duration;

/// Decodes a chat-completions body from `url` into its first choice's answer.
pub fn decode_completion(body: &str, url: &str) -> Result<VlmResponse, VlmError> {
    let bad = |message: String| VlmError::BadJson {
        url: url.to_string(),
        message,
    };
    let empty = |detail: String| VlmError::EmptyChoices {
        url: url.to_string(),
        detail,
    };
    // 1. The envelope: JSON with a non-empty `choices` array.
    let v: Value = serde_json::from_str(body).map_err(|e| {
        bad(format!(
            "{e} (body starts `{}`)",
            body.chars().take(80).collect::<String>()
        ))
    })?;
    let choices = v
        .get("choices")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("no `choices` array".into()))?;
    let first = choices
        .first()
        .ok_or_else(|| empty("`choices` is empty".into()))?;
    let finish = first.get("finish_reason").and_then(Value::as_str);
    let truncated = finish == Some("length");
    // 2. The answer: content (string or parts), else the reasoning fields.
    let message = first.get("message").unwrap_or(&Value::Null);
    let text = content_text(message.get("content"))
        .or_else(|| {
            ["reasoning_content", "reasoning"].iter().find_map(|k| {
                message
                    .get(*k)
                    .and_then(Value::as_str)
                    .filter(|t| !t.trim().is_empty())
                    .map(str::to_string)
            })
        })
        .map(|t| strip_think(&t).to_string());
    // 3. A cut-off reply may be empty (the limit was spent thinking); any other
    //    reply must say something.
    let text = match text {
        Some(t) if !t.trim().is_empty() || truncated => t,
        None if truncated => String::new(),
        _ => {
            return Err(empty(format!(
                "choice 0 has no text content (finish_reason {})",
                finish.unwrap_or("unknown")
            )))
        }
    };
    let tokens = |k: &str| {
        v.get("usage")
            .and_then(|u| u.get(k))
            .and_then(Value::as_u64)
    };
    Ok(VlmResponse {
        text,
        usage: Usage {
            prompt_tokens: tokens("prompt_tokens"),
            completion_tokens: tokens("completion_tokens"),
        },
        latency: Duration::ZERO,
        truncated,
    })
}

/// `content` as text: a string, or the text parts of a list joined (image or refusal
/// parts left out); `None` when null, absent or without text.
fn content_text(content: Option<&Value>) -> Option<String> {
    match content? {
        Value::String(s) if !s.trim().is_empty() => Some(s.clone()),
        Value::Array(parts) => {
            let texts: Vec<&str> = parts
                .iter()
                .filter(|p| {
                    matches!(
                        p.get("type").and_then(Value::as_str),
                        Some("text" | "output_text") | None
                    )
                })
                .filter_map(|p| p.get("text").and_then(Value::as_str))
                .collect();
            let joined = texts.join("");
            (!joined.trim().is_empty()).then_some(joined)
        }
        _ => None,
    }
}

/// The answer after a leading `<think>…</think>` block (reasoning models served
/// without a reasoning parser); a block never closed (cut off mid-thought) leaves
/// nothing. Text without a leading block is returned as is.
pub fn strip_think(text: &str) -> &str {
    let t = text.trim_start();
    let Some(rest) = t.strip_prefix("<think>") else {
        return text;
    };
    match rest.find("</think>") {
        Some(end) => rest[end + "</think>".len()..].trim_start(),
        None => "",
    }
}
