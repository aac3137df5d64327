//! OpenAI-compatible servers on loopback that validate requests the way vLLM, Ollama,
//! llama.cpp's server and OpenAI do, and answer the way their models do (content as a
//! string or as parts, in `reasoning_content` with null content, after a
//! `<think>` block, cut off at the token limit). The answers come from another backend
//! (the heuristic expert, say), so a whole run can go through real HTTP. For tests and
//! demonstrations only (feature `loopback`).
//!
//! What each dialect refuses, as its server does:
//!
//! | check | OpenAI | vLLM | Ollama | llama.cpp |
//! |---|---|---|---|---|
//! | `seed` | integer ≤ 2^63−1 | int64 (pydantic `ge`/`le`) | Go `int` (JSON decode) | any (read as uint32) |
//! | `n` > 1 | ok | ok | ok | 400 "Only one completion choice is allowed" |
//! | unknown model | 404 `model_not_found` | 404 `NotFoundError` | 404 "try pulling it first" | served model only |
//! | bad key | 401 | 401 | — | 401 |
//! | reasoning model | `temperature` ≠ 1 and `max_tokens` refused | — | — | — |
//! | image without vision | 400 "image_url is only supported by certain models" | 400 "not a multimodal model" | 500 "missing data required for image input" | 500 "mmproj" |
//! | images a request (`max_images`) | — | 400 "At most k image(s) may be provided in one prompt." (`--limit-mm-per-prompt`) | — | — |
//! | body size (`max_body_bytes`) | a proxy in front of any of them: 413 "Request Entity Too Large" (nginx's `client_max_body_size`) ||||
//! | context length | — | 400 over `max_model_len` ("maximum context length") | silently cut | 400 over `n_ctx` ("exceeds the available context size") |
//! | context size reported | — | `GET /v1/models` `max_model_len` | `POST /api/show` (`num_ctx` in `parameters`, the model's `context_length`) | `GET /props` `default_generation_settings.n_ctx` |

use crate::prompts::REPAIR_TAG;
use crate::vlm::{CallKey, Message, Part, Role, Sampling, Speaker, Vlm, VlmRequest, MAX_WIRE_SEED};
use base64::Engine as _;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Which server's validations and error bodies to imitate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// api.openai.com.
    OpenAi,
    /// vLLM's OpenAI-compatible server.
    Vllm,
    /// Ollama's `/v1` layer.
    Ollama,
    /// llama.cpp's `llama-server`.
    LlamaCpp,
}

/// How the model's answer is put in the reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// `content` is the text.
    Text,
    /// `content` is a list of text parts.
    Parts,
    /// `content` is null and the text is in `reasoning_content` (vLLM, llama.cpp) or
    /// `reasoning` (Ollama).
    Reasoning,
    /// `content` is `<think>…</think>` followed by the text.
    Think,
    /// The answer as one tool call (vLLM with auto tool choice, Ollama's tool parsers):
    /// `content` null (vLLM) or empty (others), `finish_reason: "tool_calls"`, the JSON
    /// answer as the string `function.arguments` (a reward script and its proposals as
    /// `{"script": …, "new_variables": […]}`).
    ToolCalls,
}

/// Something a request gets instead of the model's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// This status with this body.
    Status(u16, String),
    /// The answer, after a delay.
    Slow(Duration),
    /// The answer's first `n` characters with `finish_reason: "length"`.
    CutOff(usize),
    /// This status, these headers and this body, sent as they are (a proxy's HTML
    /// page, a `Retry-After` date, a body with a byte-order mark or a lone surrogate).
    Raw {
        /// HTTP status.
        status: u16,
        /// Extra headers (`Content-Type` defaults to JSON).
        headers: Vec<(String, String)>,
        /// The body, verbatim.
        body: String,
    },
    /// A reply whose `content` is this text instead of the answer (an empty reply).
    Content(String),
}

/// A server's settings.
#[derive(Debug, Clone)]
pub struct ServerSpec {
    /// Whose validations.
    pub dialect: Dialect,
    /// Reply shape.
    pub shape: Shape,
    /// The model it serves.
    pub model: String,
    /// The bearer token it requires (None: any or none).
    pub api_key: Option<String>,
    /// Whether it accepts images.
    pub vision: bool,
    /// A reasoning model (OpenAI: refuses `temperature` ≠ 1 and `max_tokens`).
    pub reasoning_model: bool,
    /// Context window in tokens (4 characters a token), where the dialect enforces one.
    pub context_tokens: Option<usize>,
    /// Most images one request may hold (vLLM's `--limit-mm-per-prompt`).
    pub max_images: Option<usize>,
    /// Largest request body in bytes (a proxy's limit, answered before the server).
    pub max_body_bytes: Option<usize>,
    /// Faults by request index (0-based, over every request the server reads).
    pub faults: Vec<(usize, Fault)>,
    /// From this request index on, every request gets this fault.
    pub fail_from: Option<(usize, Fault)>,
}

impl ServerSpec {
    /// A well-behaved `dialect` server of `model`: plain text replies, images accepted,
    /// no key, no faults.
    pub fn new(dialect: Dialect, model: &str) -> Self {
        Self {
            dialect,
            shape: Shape::Text,
            model: model.into(),
            api_key: None,
            vision: true,
            reasoning_model: false,
            context_tokens: None,
            max_images: None,
            max_body_bytes: None,
            faults: Vec::new(),
            fail_from: None,
        }
    }
}

/// One request as the server read it.
#[derive(Debug, Clone)]
pub struct Seen {
    /// `POST /v1/chat/completions HTTP/1.1`.
    pub request_line: String,
    /// Headers, as sent.
    pub headers: Vec<(String, String)>,
    /// The body (Null when it was not JSON).
    pub body: Value,
    /// The status answered.
    pub status: u16,
}

/// A running server (it stops with the process).
pub struct LoopbackServer {
    /// Base URL up to `/v1`.
    pub url: String,
    seen: Arc<Mutex<Vec<Seen>>>,
    state: Arc<State>,
}

impl LoopbackServer {
    /// Starts a server on a free loopback port answering with `answerer`.
    pub fn start(spec: ServerSpec, answerer: Arc<dyn Vlm>) -> std::io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        let url = format!("http://{}/v1", listener.local_addr()?);
        let seen = Arc::new(Mutex::new(Vec::new()));
        let state = Arc::new(State {
            fail_from: Mutex::new(spec.fail_from.clone()),
            spec,
            answerer,
            next: AtomicUsize::new(0),
            seen: seen.clone(),
        });
        let shared = state.clone();
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(stream) = stream else { return };
                let state = state.clone();
                std::thread::spawn(move || state.serve(stream));
            }
        });
        Ok(Self {
            url,
            seen,
            state: shared,
        })
    }

    /// From now on, every request from index `from` on gets `fault` (`None`: the
    /// server recovers): a server that goes away, or comes back, while a run waits.
    pub fn set_fail_from(&self, fail_from: Option<(usize, Fault)>) {
        *self
            .state
            .fail_from
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = fail_from;
    }

    /// Every request read so far, in order.
    pub fn seen(&self) -> Vec<Seen> {
        self.seen.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

struct State {
    spec: ServerSpec,
    fail_from: Mutex<Option<(usize, Fault)>>,
    answerer: Arc<dyn Vlm>,
    next: AtomicUsize,
    seen: Arc<Mutex<Vec<Seen>>>,
}

/// A reply: status and JSON body.
type Answer = (u16, Value);

impl State {
    fn serve(&self, mut stream: TcpStream) {
        let Some((request_line, headers, raw)) = read_request(&stream) else {
            return;
        };
        let i = self.next.fetch_add(1, Ordering::SeqCst);
        let body: Value = serde_json::from_slice(&raw).unwrap_or(Value::Null);
        let too_large = self
            .spec
            .max_body_bytes
            .filter(|max| raw.len() > *max)
            .map(|_| Fault::Raw {
                status: 413,
                headers: vec![("Content-Type".into(), "text/html".into())],
                body: "<html>\r\n<head><title>413 Request Entity Too Large</title></head>\r\n<body>\r\n<center><h1>413 Request Entity Too Large</h1></center>\r\n<hr><center>nginx</center>\r\n</body>\r\n</html>\r\n".into(),
            });
        if let Some(Fault::Raw {
            status,
            headers: extra,
            body: text,
        }) = too_large.or_else(|| self.fault(i))
        {
            self.record(request_line, headers, body, status);
            let extra: Vec<(&str, &str)> = extra
                .iter()
                .map(|(k, v)| (k.as_str(), v.as_str()))
                .collect();
            write_response(&mut stream, status, &extra, &text);
            return;
        }
        let (status, reply) = self.answer(i, &request_line, &headers, &body);
        self.record(request_line, headers, body, status);
        write_response(&mut stream, status, &[], &reply.to_string());
    }

    fn record(
        &self,
        request_line: String,
        headers: Vec<(String, String)>,
        body: Value,
        status: u16,
    ) {
        self.seen
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(Seen {
                request_line,
                headers,
                body,
                status,
            });
    }

    /// The scripted fault of request `i`, if any.
    fn fault(&self, i: usize) -> Option<Fault> {
        let spec = &self.spec;
        spec.faults
            .iter()
            .find(|(k, _)| *k == i)
            .map(|(_, f)| f.clone())
            .or_else(|| {
                self.fail_from
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .as_ref()
                    .filter(|(from, _)| i >= *from)
                    .map(|(_, f)| f.clone())
            })
    }

    fn answer(&self, i: usize, line: &str, headers: &[(String, String)], body: &Value) -> Answer {
        let spec = &self.spec;
        // 1. Scripted faults first (a server that is down answers nothing else).
        let fault = self.fault(i);
        if let Some(Fault::Status(code, text)) = &fault {
            return (*code, serde_json::from_str(text).unwrap_or(json!(text)));
        }
        // 2. The endpoint, the key, the model.
        if let Some(info) = self.info(line, body) {
            return info;
        }
        if !line.starts_with("POST ") || !line.contains("/v1/chat/completions") {
            return self.error(404, "not_found", &format!("no route for `{line}`"));
        }
        if let Some(key) = &spec.api_key {
            let auth = headers
                .iter()
                .find(|(k, _)| k.eq_ignore_ascii_case("authorization"))
                .map(|(_, v)| v.as_str());
            if auth != Some(&format!("Bearer {key}")) {
                return self.error(401, "invalid_api_key", "Incorrect API key provided.");
            }
        }
        if body.is_null() {
            return self.error(400, "invalid_request_error", "the body is not JSON");
        }
        let model = body.get("model").and_then(Value::as_str).unwrap_or("");
        if model != spec.model && spec.dialect != Dialect::LlamaCpp {
            return self.model_not_found(model);
        }
        // 3. The fields each server validates.
        if let Err(e) = self.validate(body) {
            return e;
        }
        // 4. The answer, in the server's shape.
        let (req, prompt_chars) = to_request(body);
        if let Some(e) = self.over_context(body, prompt_chars) {
            return e;
        }
        // A request of no agent role (a connectivity check) gets a short answer, JSON
        // when a schema was sent.
        let req_role = req.as_ref().map(|r| r.role);
        let text = match req {
            None if ["response_format", "format", "json_schema"]
                .iter()
                .any(|f| body.get(*f).is_some()) =>
            {
                r#"{"ok": true}"#.to_string()
            }
            None => "ok".to_string(),
            Some(req) => match self.answerer.call(&req) {
                Ok(r) => r.text,
                Err(e) => return self.error(500, "api_error", &e.to_string()),
            },
        };
        let (text, finish) = match fault {
            Some(Fault::CutOff(n)) => (text.chars().take(n).collect(), "length"),
            Some(Fault::Slow(d)) => {
                std::thread::sleep(d);
                (text, "stop")
            }
            Some(Fault::Content(t)) => (t, "stop"),
            _ => (text, "stop"),
        };
        let finish = match (spec.shape, finish) {
            (Shape::ToolCalls, "stop") => "tool_calls",
            (_, f) => f,
        };
        let message = match spec.shape {
            Shape::Text => json!({"role": "assistant", "content": text}),
            Shape::Parts => {
                json!({"role": "assistant", "content": [{"type": "text", "text": text}]})
            }
            Shape::Reasoning => {
                let field = if spec.dialect == Dialect::Ollama {
                    "reasoning"
                } else {
                    "reasoning_content"
                };
                json!({"role": "assistant", "content": null, field: text})
            }
            Shape::Think => json!({"role": "assistant", "content": format!(
                "<think>\nThe user wants an answer in the stated format. Let me work it out.\n</think>\n\n{text}")}),
            Shape::ToolCalls => {
                let content = if spec.dialect == Dialect::Vllm {
                    Value::Null
                } else {
                    json!("")
                };
                let name = req_role.map_or("answer", Role::name).replace('-', "_");
                json!({"role": "assistant", "content": content, "tool_calls": [{
                    "id": format!("call_{i}"), "index": 0, "type": "function",
                    "function": {"name": name, "arguments": tool_arguments(&text)}}]})
            }
        };
        (
            200,
            json!({
                "id": format!("chatcmpl-{i}"),
                "object": "chat.completion",
                "model": spec.model,
                "choices": [{"index": 0, "message": message, "finish_reason": finish}],
                "usage": {"prompt_tokens": prompt_chars / 4, "completion_tokens": text.len() / 4,
                          "total_tokens": prompt_chars / 4 + text.len() / 4},
            }),
        )
    }

    /// What the dialect's informational endpoints say of the served model (its
    /// context size: `context_tokens`, else a size of the model's own): vLLM's
    /// `GET /v1/models` with `max_model_len`, every dialect's `/v1/models` without it,
    /// llama.cpp's `GET /props`, Ollama's `POST /api/show`. None: not such a request.
    fn info(&self, line: &str, body: &Value) -> Option<Answer> {
        let spec = &self.spec;
        let ctx = spec.context_tokens.unwrap_or(32_768);
        let path = line.split_whitespace().nth(1).unwrap_or("");
        let method = line.split_whitespace().next().unwrap_or("");
        Some(match (method, path, spec.dialect) {
            ("GET", "/v1/models", d) => {
                let mut m = json!({"id": spec.model, "object": "model", "created": 0, "owned_by": "loopback"});
                if d == Dialect::Vllm {
                    m["max_model_len"] = json!(ctx);
                }
                (200, json!({"object": "list", "data": [m]}))
            }
            ("GET", "/props", Dialect::LlamaCpp) => (
                200,
                json!({"default_generation_settings": {"n_ctx": ctx, "params": {}},
                       "total_slots": 1, "model_path": format!("{}.gguf", spec.model)}),
            ),
            ("POST", "/api/show", Dialect::Ollama) => {
                if body["model"] != spec.model.as_str() {
                    return Some((
                        404,
                        json!({"error": format!("model '{}' not found", body["model"])}),
                    ));
                }
                let parameters = spec.context_tokens.map_or(String::new(), |c| {
                    format!("num_ctx                        {c}")
                });
                (
                    200,
                    json!({"parameters": parameters, "details": {"family": "qwen25vl"},
                           "model_info": {"general.architecture": "qwen25vl", "qwen25vl.context_length": 128_000},
                           "capabilities": if spec.vision { json!(["completion", "vision"]) } else { json!(["completion"]) }}),
                )
            }
            ("GET", _, _) | ("POST", "/api/show", _) => {
                self.error(404, "not_found", &format!("no route for `{line}`"))
            }
            _ => return None,
        })
    }

    /// The dialect's refusal of a request over its context window: vLLM counts the
    /// prompt and the reply limit, llama.cpp the prompt against its slot's `n_ctx`.
    fn over_context(&self, body: &Value, prompt_chars: usize) -> Option<Answer> {
        let ctx = self.spec.context_tokens?;
        let prompt = prompt_chars / 4 + 256 * request_images(body);
        let completion = max_tokens(body);
        match self.spec.dialect {
            Dialect::Vllm if prompt + completion > ctx => Some(self.error(400, "BadRequestError", &format!(
                "This model's maximum context length is {ctx} tokens. However, you requested {} tokens ({prompt} in the messages, {completion} in the completion). Please reduce the length of the messages or completion.",
                prompt + completion))),
            Dialect::LlamaCpp if prompt > ctx => Some((400, json!({"error": {"code": 400,
                "message": format!("request ({prompt} tokens) exceeds the available context size ({ctx} tokens), try increasing it"),
                "type": "exceed_context_size_error", "n_prompt_tokens": prompt, "n_ctx": ctx}}))),
            _ => None,
        }
    }

    fn validate(&self, body: &Value) -> Result<(), Answer> {
        let spec = &self.spec;
        let bad = |m: String| self.error(400, "invalid_request_error", &m);
        if let Some(seed) = body.get("seed").filter(|s| !s.is_null()) {
            let fits_i64 = seed.as_i64().is_some();
            match spec.dialect {
                Dialect::Vllm if !fits_i64 => {
                    return Err(bad(format!(
                        "1 validation error for ChatCompletionRequest\nseed\n  Input should be less than or equal to 9223372036854775807 [type=less_than_equal, input_value={seed}]"
                    )))
                }
                Dialect::Ollama if !fits_i64 => {
                    return Err(bad(format!(
                        "json: cannot unmarshal number {seed} into Go struct field ChatCompletionRequest.seed of type int"
                    )))
                }
                Dialect::OpenAi if !fits_i64 => {
                    return Err(bad(format!("Invalid 'seed': integer above maximum value ({seed}).")))
                }
                _ => {}
            }
        }
        if spec.dialect == Dialect::LlamaCpp
            && body.get("n").and_then(Value::as_u64).unwrap_or(1) != 1
        {
            return Err(bad("Only one completion choice is allowed".into()));
        }
        if spec.reasoning_model && spec.dialect == Dialect::OpenAi {
            if let Some(t) = body.get("temperature").and_then(Value::as_f64) {
                if t != 1.0 {
                    return Err(bad(format!("Unsupported value: 'temperature' does not support {t} with this model. Only the default (1) value is supported.")));
                }
            }
            if body.get("max_tokens").is_some() {
                return Err(bad("Unsupported parameter: 'max_tokens' is not supported with this model. Use 'max_completion_tokens' instead.".into()));
            }
        }
        let messages = body
            .get("messages")
            .and_then(Value::as_array)
            .filter(|m| !m.is_empty())
            .ok_or_else(|| bad("'messages' is a required, non-empty array".into()))?;
        for (k, m) in messages.iter().enumerate() {
            match m.get("content") {
                Some(Value::String(_)) => {}
                Some(Value::Array(parts)) => {
                    for p in parts {
                        match p.get("type").and_then(Value::as_str) {
                            Some("text") if p.get("text").is_some_and(Value::is_string) => {}
                            Some("image_url") => {
                                let url = p.pointer("/image_url/url").and_then(Value::as_str);
                                if !url.is_some_and(|u| u.starts_with("data:image/")) {
                                    return Err(bad(format!(
                                        "messages[{k}]: image_url.url must be a data:image/… URL"
                                    )));
                                }
                                if !spec.vision {
                                    return Err(match spec.dialect {
                                        Dialect::LlamaCpp => self.error(500, "server_error", "image input is not supported - hint: if this is unexpected, you may need to provide the mmproj"),
                                        Dialect::Ollama => self.error(500, "api_error", "this model is missing data required for image input"),
                                        Dialect::OpenAi => bad("Invalid content type. image_url is only supported by certain models.".into()),
                                        Dialect::Vllm => bad(format!("{} is not a multimodal model", spec.model)),
                                    });
                                }
                            }
                            other => {
                                return Err(bad(format!(
                                    "messages[{k}]: unknown content part type {other:?}"
                                )))
                            }
                        }
                    }
                }
                _ => {
                    return Err(bad(format!(
                        "messages[{k}].content must be a string or a list of parts"
                    )))
                }
            }
        }
        if let Some(k) = spec.max_images.filter(|k| request_images(body) > *k) {
            return Err(self.error(
                400,
                "BadRequestError",
                &format!("At most {k} image(s) may be provided in one prompt."),
            ));
        }
        Ok(())
    }

    fn model_not_found(&self, model: &str) -> Answer {
        match self.spec.dialect {
            Dialect::Ollama => (
                404,
                json!({"error": {"message": format!("model \"{model}\" not found, try pulling it first"),
                                  "type": "api_error", "param": null, "code": null}}),
            ),
            Dialect::Vllm => (
                404,
                json!({"object": "error", "message": format!("The model `{model}` does not exist."),
                       "type": "NotFoundError", "param": null, "code": 404}),
            ),
            _ => (
                404,
                json!({"error": {"message": format!("The model `{model}` does not exist or you do not have access to it."),
                                  "type": "invalid_request_error", "param": null, "code": "model_not_found"}}),
            ),
        }
    }

    fn error(&self, status: u16, kind: &str, message: &str) -> Answer {
        let body = match self.spec.dialect {
            Dialect::Vllm => {
                json!({"object": "error", "message": message, "type": kind, "param": null, "code": status})
            }
            _ => json!({"error": {"message": message, "type": kind, "param": null, "code": null}}),
        };
        (status, body)
    }
}

/// An HTTP/1.1 request as read: request line, headers, body.
pub type RawRequest = (String, Vec<(String, String)>, Vec<u8>);

/// One HTTP/1.1 request read from `stream` (None when the connection closes early).
pub fn read_request(stream: &TcpStream) -> Option<RawRequest> {
    let mut reader = BufReader::new(stream.try_clone().ok()?);
    let mut request_line = String::new();
    reader.read_line(&mut request_line).ok()?;
    let mut headers = Vec::new();
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).ok()?;
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((k, v)) = line.split_once(':') {
            headers.push((k.trim().to_string(), v.trim().to_string()));
        }
    }
    let len: usize = headers
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case("content-length"))
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    let mut body = vec![0; len];
    reader.read_exact(&mut body).ok()?;
    Some((request_line.trim_end().to_string(), headers, body))
}

/// Writes one HTTP/1.1 response and closes the exchange: the status line, a JSON
/// content type unless `headers` give one, the extra `headers`, the body's length and
/// `Connection: close`. A client that already hung up is not an error of the server.
pub fn write_response(stream: &mut impl Write, status: u16, headers: &[(&str, &str)], body: &str) {
    let mut head = format!("HTTP/1.1 {status} X\r\n");
    if !headers
        .iter()
        .any(|(k, _)| k.eq_ignore_ascii_case("content-type"))
    {
        head.push_str("Content-Type: application/json\r\n");
    }
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    let out = format!(
        "{head}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = stream.write_all(out.as_bytes());
}

/// The role whose system text this is (each template's first sentence names it).
pub fn role_of_system(system: &str) -> Option<Role> {
    let s = system.to_ascii_lowercase();
    [
        ("orchestrator", Role::Orchestrator),
        ("reward analysis agent", Role::RewardAnalyst),
        ("curriculum analysis agent", Role::CurriculumAnalyst),
        ("reward generation agent", Role::RewardGenerator),
        ("curriculum generation agent", Role::CurriculumGenerator),
        ("scoring agent", Role::Scorer),
        ("reflection agent", Role::Reflector),
    ]
    .into_iter()
    .find(|(k, _)| s.contains(k))
    .map(|(_, r)| r)
}

/// The agent request a chat-completions body stands for (None when its system text
/// names no agent role), as the answering backend reads it.
pub fn request_of(body: &Value) -> Option<VlmRequest> {
    to_request(body).0
}

/// Image parts over every message of a chat-completions body.
fn request_images(body: &Value) -> usize {
    body["messages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|m| m["content"].as_array())
        .flatten()
        .filter(|p| p["type"] == "image_url")
        .count()
}

/// The `function.arguments` a tool-calling model sends for `answer`: a reward
/// script (and its proposal block) as `{"script", "new_variables"}`, else the
/// answer's JSON object, else `{"answer": …}`; always a JSON string.
fn tool_arguments(answer: &str) -> String {
    if let Ok(script) = crate::parse::extract_rhai(answer) {
        let proposals = crate::parse::code_blocks(answer)
            .ok()
            .and_then(|b| b.into_iter().find(|b| b.lang == "json"))
            .and_then(|b| serde_json::from_str::<Value>(&b.body).ok())
            .and_then(|v| v.get("new_variables").cloned());
        let mut args = json!({"script": script});
        if let Some(p) = proposals {
            args["new_variables"] = p;
        }
        return args.to_string();
    }
    match crate::parse::extract_json(answer) {
        Ok(v) => v.to_string(),
        Err(_) => json!({"answer": answer}).to_string(),
    }
}

fn max_tokens(body: &Value) -> usize {
    ["max_tokens", "max_completion_tokens"]
        .iter()
        .find_map(|k| body[*k].as_u64())
        .unwrap_or(2048) as usize
}

/// The request a chat-completions body stands for, as the answering backend reads it
/// (None when the system text names no agent role: the role from the system text, the
/// attempt from the repair blocks in the dialogue), and the characters of its text.
fn to_request(body: &Value) -> (Option<VlmRequest>, usize) {
    let messages = body["messages"].as_array().cloned().unwrap_or_default();
    let mut system = String::new();
    let mut out = Vec::new();
    for m in &messages {
        let parts: Vec<Part> = match &m["content"] {
            Value::String(s) => vec![Part::Text(s.clone())],
            Value::Array(ps) => ps
                .iter()
                .filter_map(|p| match p["type"].as_str() {
                    Some("text") => p["text"].as_str().map(|t| Part::Text(t.into())),
                    Some("image_url") => p["image_url"]["url"]
                        .as_str()
                        .and_then(|u| u.split_once("base64,"))
                        .and_then(|(_, b)| base64::engine::general_purpose::STANDARD.decode(b).ok())
                        .map(Part::Png),
                    _ => None,
                })
                .collect(),
            _ => Vec::new(),
        };
        match m["role"].as_str() {
            Some("system") => {
                system = Message {
                    role: Speaker::User,
                    parts,
                }
                .text()
            }
            Some("assistant") => out.push(Message {
                role: Speaker::Assistant,
                parts,
            }),
            _ => out.push(Message {
                role: Speaker::User,
                parts,
            }),
        }
    }
    let chars = system.len() + out.iter().map(|m| m.text().len()).sum::<usize>();
    let Some(role) = role_of_system(&system) else {
        return (None, chars);
    };
    let tag = format!("```json {REPAIR_TAG}");
    let attempt = out
        .iter()
        .filter(|m| m.role == Speaker::User && m.text().contains(&tag))
        .count() as u32;
    let seed = body["seed"].as_u64().unwrap_or(0).min(MAX_WIRE_SEED);
    let request = VlmRequest {
        role,
        system,
        messages: out,
        sampling: Sampling {
            temperature: body["temperature"].as_f64().unwrap_or(1.0),
            seed,
            max_tokens: max_tokens(body) as u32,
        },
        response_schema: None,
        key: CallKey {
            attempt,
            ..CallKey::default()
        },
    };
    (Some(request), chars)
}
