//! Reading a chat-completions reply the way the servers really send it: `content` as a
//! string or as a list of parts (OpenAI's and vLLM's newer shape), null `content` with
//! the answer in `reasoning_content` (vLLM, llama.cpp) or `reasoning` (Ollama), a
//! `<think>…</think>` preamble before the answer (stripped), the answer as the
//! arguments of `message.tool_calls` (vLLM with auto tool choice, Ollama's tool
//! parsers: empty or null `content`, `finish_reason: "tool_calls"`, JSON in
//! `function.arguments` as a string or an object), and `finish_reason: "length"`
//! marking a reply cut off at the token limit.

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
    // 1. The envelope: JSON with a non-empty `choices` array. A byte-order mark is
    //    dropped (it is no part of JSON) and a lone surrogate escape (which no UTF-8
    //    string can hold) read as U+FFFD; any other fault is named with the body's
    //    start, invisible characters escaped.
    let body = body.strip_prefix('\u{feff}').unwrap_or(body);
    let v: Value = serde_json::from_str(body)
        .or_else(|e| {
            let fixed = replace_lone_surrogates(body);
            match fixed != body {
                true => serde_json::from_str(&fixed).map_err(|_| e),
                false => Err(e),
            }
        })
        .map_err(|e| {
            bad(format!(
                "{e} (body starts `{}`)",
                visible(&body.chars().take(80).collect::<String>())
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
    // 2. The answer: content (string or parts), else the tool calls' arguments, else
    //    the reasoning fields.
    let message = first.get("message").unwrap_or(&Value::Null);
    let text = content_text(message.get("content"))
        .or_else(|| tool_call_text(message.get("tool_calls")))
        .or_else(|| {
            ["reasoning_content", "reasoning"].iter().find_map(|k| {
                message
                    .get(*k)
                    .and_then(Value::as_str)
                    .filter(|t| !t.trim().is_empty())
                    .map(str::to_string)
            })
        })
        .map(|t| strip_think(t.trim_start_matches('\u{feff}')).to_string());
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

/// `text` with control, format and byte-order-mark characters written as `\u{…}`
/// escapes (a BOM or a zero-width character is named, not hidden).
pub fn visible(text: &str) -> String {
    text.chars()
        .map(|c| match c {
            '\u{feff}' => "<BOM U+FEFF>".to_string(),
            c if c.is_control() || ('\u{200b}'..='\u{200f}').contains(&c) => {
                format!("\\u{{{:04x}}}", c as u32)
            }
            c => c.to_string(),
        })
        .collect()
}

/// `body` with every `\uD800`–`\uDFFF` escape that is not half of a surrogate pair
/// replaced by `\uFFFD` (a lone surrogate, which JSON's grammar allows and UTF-8
/// cannot hold).
fn replace_lone_surrogates(body: &str) -> String {
    let b = body.as_bytes();
    let unit = |i: usize| -> Option<u16> {
        let hex = body.get(i + 2..i + 6)?;
        (b.get(i) == Some(&b'\\') && b.get(i + 1) == Some(&b'u'))
            .then(|| u16::from_str_radix(hex, 16).ok())
            .flatten()
    };
    let mut out = String::with_capacity(body.len());
    let (mut i, mut backslashes) = (0, 0usize);
    while i < b.len() {
        if b[i] == b'\\' && backslashes % 2 == 0 {
            if let Some(u) = unit(i) {
                let high = (0xD800..0xDC00).contains(&u);
                let low = (0xDC00..0xE000).contains(&u);
                let paired = high && unit(i + 6).is_some_and(|v| (0xDC00..0xE000).contains(&v));
                if paired {
                    out.push_str(&body[i..i + 12]);
                    i += 12;
                    continue;
                }
                out.push_str(if high || low {
                    "\\ufffd"
                } else {
                    &body[i..i + 6]
                });
                i += 6;
                backslashes = 0;
                continue;
            }
        }
        backslashes = if b[i] == b'\\' { backslashes + 1 } else { 0 };
        let ch = body[i..].chars().next().unwrap_or('?');
        out.push(ch);
        i += ch.len_utf8();
    }
    out
}

/// The answer a model gave as tool calls: each call's `function.arguments` (a JSON
/// string, or an object as Ollama's native layer sends), joined by blank lines; an
/// object whose string field holds a reward script (`fn reward`) becomes a ```rhai
/// block, with its other fields (a `new_variables` list) as a ```json block, so the
/// generator's parser reads it as it reads a content answer. `None` without calls.
fn tool_call_text(calls: Option<&Value>) -> Option<String> {
    let calls = calls?.as_array()?;
    let texts: Vec<String> = calls
        .iter()
        .filter_map(|c| c.pointer("/function/arguments"))
        .filter_map(|a| match a {
            Value::String(s) => Some(
                serde_json::from_str::<Value>(s)
                    .ok()
                    .and_then(|v| script_blocks(&v))
                    .unwrap_or_else(|| s.clone()),
            ),
            Value::Null => None,
            v => Some(script_blocks(v).unwrap_or_else(|| v.to_string())),
        })
        .filter(|t| !t.trim().is_empty())
        .collect();
    (!texts.is_empty()).then(|| texts.join("\n\n"))
}

/// A tool call's arguments that carry a reward script, as the fenced blocks a
/// content answer would hold; `None` when no string field defines `fn reward`.
fn script_blocks(args: &Value) -> Option<String> {
    let obj = args.as_object()?;
    let (key, script) = obj.iter().find_map(|(k, v)| {
        v.as_str()
            .filter(|s| s.contains("fn reward"))
            .map(|s| (k, s))
    })?;
    let mut out = format!("```rhai\n{}\n```\n", script.trim_end());
    let rest: serde_json::Map<String, Value> = obj
        .iter()
        .filter(|(k, _)| *k != key)
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    if !rest.is_empty() {
        out.push_str(&format!("\n```json\n{}\n```\n", Value::Object(rest)));
    }
    Some(out)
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
