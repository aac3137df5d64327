//! The OpenAI-compatible client against a real HTTP server on loopback.

use crate::backend::{OpenAi, OpenAiConfig, Structured};
use crate::vlm::*;
use base64::Engine as _;
use std::net::TcpListener;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One scripted reply: status, extra headers, body, delay before answering.
#[derive(Clone)]
struct Reply {
    status: u16,
    headers: Vec<(&'static str, &'static str)>,
    body: String,
    delay: Duration,
}

fn ok(body: &str) -> Reply {
    Reply {
        status: 200,
        headers: vec![],
        body: body.into(),
        delay: Duration::ZERO,
    }
}

fn status(code: u16, body: &str) -> Reply {
    Reply {
        status: code,
        headers: vec![],
        body: body.into(),
        delay: Duration::ZERO,
    }
}

#[derive(Debug, Clone)]
struct Captured {
    request_line: String,
    headers: Vec<(String, String)>,
    body: serde_json::Value,
}

impl Captured {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// A loopback HTTP/1.1 server answering connections with `replies` in order (the last
/// one repeats), one thread per connection, closing each after one exchange.
struct Server {
    url: String,
    seen: Arc<Mutex<Vec<Captured>>>,
}

impl Server {
    fn start(replies: Vec<Reply>) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}/v1", listener.local_addr().unwrap());
        let seen = Arc::new(Mutex::new(Vec::new()));
        let next = Arc::new(AtomicUsize::new(0));
        let (seen2, replies) = (seen.clone(), Arc::new(replies));
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { return };
                let (seen, next, replies) = (seen2.clone(), next.clone(), replies.clone());
                std::thread::spawn(move || {
                    let Some((request_line, headers, body)) =
                        crate::loopback::read_request(&stream)
                    else {
                        return;
                    };
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    seen.lock().unwrap().push(Captured {
                        request_line,
                        headers,
                        body: serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null),
                    });
                    let r = replies[i.min(replies.len() - 1)].clone();
                    std::thread::sleep(r.delay);
                    crate::loopback::write_response(&mut stream, r.status, &r.headers, &r.body);
                });
            }
        });
        Self { url, seen }
    }

    fn client(&self, key: Option<&str>, timeout_ms: u64) -> OpenAi {
        OpenAi::new(OpenAiConfig {
            base_url: self.url.clone(),
            model: "test-model".into(),
            api_key: key.map(String::from),
            timeout: Duration::from_millis(timeout_ms),
            connect_timeout: Duration::from_secs(2),
            max_retries: 2,
            backoff: Duration::from_millis(20),
            max_backoff: Duration::from_millis(200),
            structured: Structured::JsonSchema,
            ..OpenAiConfig::default()
        })
        .unwrap()
    }

    fn seen(&self) -> Vec<Captured> {
        self.seen.lock().unwrap().clone()
    }
}

const COMPLETION: &str = r#"{"id": "x", "choices": [{"index": 0, "message": {"role": "assistant", "content": "```json\n{\"score\": 7, \"reasons\": []}\n```"}, "finish_reason": "stop"}], "usage": {"prompt_tokens": 120, "completion_tokens": 30}}"#;

fn request(schema: bool) -> VlmRequest {
    VlmRequest {
        role: Role::Scorer,
        system: "You are the scoring agent.".into(),
        messages: vec![
            Message::user("earlier prompt"),
            Message::assistant("earlier reply"),
            Message {
                role: Speaker::User,
                parts: vec![
                    Part::Text("score this clip".into()),
                    Part::Png(vec![0x89, b'P', b'N', b'G', 1, 2, 3]),
                ],
            },
        ],
        sampling: Sampling {
            temperature: 0.0,
            seed: 42,
            max_tokens: 256,
        },
        response_schema: schema.then(crate::parse::schema::score),
        key: CallKey {
            stage: 2,
            branch: 1,
            attempt: 0,
            item: 0,
        },
    }
}

#[test]
fn request_shape_images_headers_and_usage() {
    let server = Server::start(vec![ok(COMPLETION)]);
    let reply = server
        .client(Some("sk-test"), 5000)
        .call(&request(true))
        .unwrap();
    assert!(reply.text.contains("\"score\": 7"));
    assert_eq!(
        reply.usage,
        Usage {
            prompt_tokens: Some(120),
            completion_tokens: Some(30)
        }
    );
    assert_eq!(crate::parse::parse_score(&reply.text).unwrap().score, 7.0);

    let seen = server.seen();
    assert_eq!(seen.len(), 1);
    let c = &seen[0];
    assert_eq!(c.request_line, "POST /v1/chat/completions HTTP/1.1");
    assert_eq!(c.header("authorization"), Some("Bearer sk-test"));
    assert_eq!(c.header("content-type"), Some("application/json"));
    let b = &c.body;
    assert_eq!(b["model"], "test-model");
    assert_eq!(b["temperature"], 0.0, "temperature is sent even when 0");
    assert_eq!(b["seed"], 42);
    assert_eq!(b["max_tokens"], 256);
    assert!(b.get("n").is_none(), "one request per sample");
    let msgs = b["messages"].as_array().unwrap();
    assert_eq!(msgs.len(), 4);
    assert_eq!(
        (msgs[0]["role"].as_str(), msgs[0]["content"].as_str()),
        (Some("system"), Some("You are the scoring agent."))
    );
    assert_eq!(
        (msgs[2]["role"].as_str(), msgs[2]["content"].as_str()),
        (Some("assistant"), Some("earlier reply"))
    );
    let parts = msgs[3]["content"].as_array().unwrap();
    assert_eq!(
        parts[0],
        serde_json::json!({"type": "text", "text": "score this clip"})
    );
    let png_b64 =
        base64::engine::general_purpose::STANDARD.encode([0x89, b'P', b'N', b'G', 1, 2, 3]);
    assert_eq!(parts[1]["type"], "image_url");
    assert_eq!(
        parts[1]["image_url"]["url"],
        format!("data:image/png;base64,{png_b64}")
    );
    assert_eq!(b["response_format"]["type"], "json_schema");
    assert_eq!(b["response_format"]["json_schema"]["name"], "scorer");
    assert_eq!(
        b["response_format"]["json_schema"]["schema"]["required"][0],
        "score"
    );

    let server = Server::start(vec![ok(COMPLETION)]);
    server.client(None, 5000).call(&request(false)).unwrap();
    let c = &server.seen()[0];
    assert_eq!(c.header("authorization"), None, "no key, no header");
    assert!(c.body.get("response_format").is_none());
}

#[test]
fn retries_429_and_5xx_with_backoff_then_succeeds() {
    let mut busy = status(429, "{\"error\": \"rate limited\"}");
    busy.headers.push(("Retry-After", "0"));
    let server = Server::start(vec![busy, status(503, "overloaded"), ok(COMPLETION)]);
    let t = Instant::now();
    let r = server.client(None, 5000).call(&request(false)).unwrap();
    assert!(r.text.contains("score"));
    assert_eq!(server.seen().len(), 3);
    assert!(
        t.elapsed() >= Duration::from_millis(20 + 40),
        "backoff doubles: waited {:?}",
        t.elapsed()
    );
    assert!(r.latency >= Duration::from_millis(60));

    let server = Server::start(vec![status(500, "boom")]);
    match server.client(None, 5000).call(&request(false)) {
        Err(VlmError::Exhausted {
            attempts: 3, last, ..
        }) => assert!(last.contains("500") && last.contains("boom"), "{last}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(server.seen().len(), 3);
}

#[test]
fn client_errors_bad_json_and_empty_choices_are_not_retried() {
    let server = Server::start(vec![status(
        401,
        "{\"error\": {\"message\": \"invalid api key\"}}",
    )]);
    match server.client(Some("bad"), 5000).call(&request(false)) {
        Err(VlmError::Status {
            status: 401, body, ..
        }) => assert!(body.contains("invalid api key")),
        other => panic!("{other:?}"),
    }
    assert_eq!(server.seen().len(), 1);

    let server = Server::start(vec![status(400, "{\"error\": \"n must be 1\"}")]);
    assert!(matches!(
        server.client(None, 5000).call(&request(false)),
        Err(VlmError::Status { status: 400, .. })
    ));

    for (body, want_bad_json) in [
        ("<html>proxy error</html>", true),
        ("{\"object\": \"list\"}", true),
        ("{\"choices\": []}", false),
        ("{\"choices\": [{\"message\": {\"content\": null}, \"finish_reason\": \"content_filter\"}]}", false),
    ] {
        let server = Server::start(vec![ok(body)]);
        let e = server.client(None, 5000).call(&request(false)).unwrap_err();
        if want_bad_json {
            assert!(matches!(e, VlmError::BadJson { .. }), "{body}: {e:?}");
        } else {
            assert!(matches!(e, VlmError::EmptyChoices { .. }), "{body}: {e:?}");
        }
        assert_eq!(server.seen().len(), 1);
        assert!(e.to_string().contains("/v1/chat/completions"), "errors name the endpoint: {e}");
    }
    let e = Server::start(vec![ok("{\"choices\": [{\"message\": {\"content\": null}, \"finish_reason\": \"content_filter\"}]}")])
        .client(None, 5000)
        .call(&request(false))
        .unwrap_err();
    assert!(e.to_string().contains("content_filter"), "{e}");
}

#[test]
fn timeouts_are_retried_then_reported() {
    let slow = |body: &str| Reply {
        delay: Duration::from_millis(800),
        ..ok(body)
    };
    let server = Server::start(vec![slow(COMPLETION), ok(COMPLETION)]);
    assert!(server.client(None, 300).call(&request(false)).is_ok());
    // Two tries; a third only if the machine is so loaded the fast reply also timed out.
    assert!((2..=3).contains(&server.seen().len()));

    let server = Server::start(vec![slow(COMPLETION)]);
    let t = Instant::now();
    match server.client(None, 300).call(&request(false)) {
        Err(e @ VlmError::Timeout { .. }) => {
            let VlmError::Timeout {
                seconds,
                attempts,
                total_seconds,
                ..
            } = e
            else {
                unreachable!()
            };
            assert!((seconds - 0.3).abs() < 1e-9);
            assert_eq!(attempts, 3);
            assert!(
                total_seconds >= 0.9,
                "three tries of 0.3 s: {total_seconds}"
            );
            let text = e.to_string();
            assert!(
                text.contains("3 tries") && text.contains("in all"),
                "{text}"
            );
            assert!(!e.is_unrecoverable());
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(server.seen().len(), 3);
    assert!(
        t.elapsed() < Duration::from_secs(3),
        "each try gives up at the timeout: {:?}",
        t.elapsed()
    );
}

#[test]
fn nothing_listening_is_a_transport_failure() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let client = OpenAi::new(OpenAiConfig {
        base_url: format!("http://127.0.0.1:{port}/v1/"),
        model: "m".into(),
        max_retries: 1,
        backoff: Duration::from_millis(1),
        ..OpenAiConfig::default()
    })
    .unwrap();
    assert_eq!(
        client.url(),
        format!("http://127.0.0.1:{port}/v1/chat/completions")
    );
    let e = client.call(&request(false)).unwrap_err();
    assert!(
        matches!(e, VlmError::Unreachable { attempts: 2, .. }),
        "{e:?}"
    );
    assert!(
        e.is_unrecoverable() && e.to_string().contains("no server answers"),
        "{e}"
    );
}

#[test]
fn configuration_from_environment_variables() {
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    let c = OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_BASE_URL", "http://localhost:11434/v1"),
        ("OGR_VLM_MODEL", "qwen2.5vl"),
        ("OGR_VLM_TIMEOUT_S", "30"),
    ]))
    .unwrap();
    assert_eq!(
        (
            c.base_url.as_str(),
            c.model.as_str(),
            c.api_key.as_deref(),
            c.timeout
        ),
        (
            "http://localhost:11434/v1",
            "qwen2.5vl",
            None,
            Duration::from_secs(30)
        )
    );
    let c = OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "gpt-4o"),
        ("OPENAI_API_KEY", "sk-1"),
    ]))
    .unwrap();
    assert_eq!(
        (c.base_url.as_str(), c.api_key.as_deref()),
        ("https://api.openai.com/v1", Some("sk-1"))
    );
    assert_eq!(c.max_tokens_field, "max_tokens");
    let c2 = OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "gpt-5"),
        ("OGR_VLM_MAX_TOKENS_FIELD", "max_completion_tokens"),
    ]))
    .unwrap();
    let body = OpenAi::new(c2).unwrap().body(&request(false));
    assert_eq!(
        (
            body["max_completion_tokens"].as_u64(),
            body.get("max_tokens")
        ),
        (Some(256), None)
    );
    let c = OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "gpt-4o"),
        ("OPENAI_API_KEY", "sk-1"),
        ("OGR_VLM_API_KEY", "sk-2"),
    ]))
    .unwrap();
    assert_eq!(c.api_key.as_deref(), Some("sk-2"));
    // The ecosystem's base URL, reasoning-model settings, structured output.
    let c = OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "o4-mini"),
        ("OPENAI_BASE_URL", "http://localhost:1234/v1"),
        ("OGR_VLM_TEMPERATURE", "omit"),
        ("OGR_VLM_STRUCTURED", "llama.cpp"),
    ]))
    .unwrap();
    assert_eq!(
        (c.base_url.as_str(), c.send_temperature, c.structured),
        ("http://localhost:1234/v1", false, Structured::LlamaCpp)
    );
    for (k, v) in [
        ("OGR_VLM_TEMPERATURE", "maybe"),
        ("OGR_VLM_STRUCTURED", "xml"),
        ("OGR_VLM_MAX_TOKENS_FIELD", "max_new_tokens"),
    ] {
        let e = OpenAiConfig::from_lookup(|name: &str| match name {
            "OGR_VLM_MODEL" => Some("m".into()),
            n if n == k => Some(v.into()),
            _ => None,
        })
        .unwrap_err();
        assert!(
            matches!(&e, VlmError::Config(m) if m.contains(k) && m.contains(v)),
            "{e}"
        );
    }
    assert!(OpenAiConfig::from_lookup(env(&[]))
        .unwrap_err()
        .to_string()
        .contains("OGR_VLM_MODEL"));
    assert!(OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "m"),
        ("OGR_VLM_TIMEOUT_S", "soon")
    ]))
    .is_err());
    assert!(OpenAiConfig::from_lookup(env(&[
        ("OGR_VLM_MODEL", "m"),
        ("OGR_VLM_BASE_URL", "localhost:8080")
    ]))
    .is_err());
}
