//! The client and the agents against loopback servers that validate like vLLM, Ollama,
//! llama.cpp and OpenAI and answer like their models (the heuristic expert behind them).

use super::fixtures::{metrics, reward_analyst, scenario};
use crate::agents::{Agents, Call};
use crate::backend::reply::{decode_completion, strip_think};
use crate::backend::{Heuristic, OpenAi, OpenAiConfig, Structured};
use crate::context::OrchestratorContext;
use crate::loopback::{Dialect, Fault, LoopbackServer, ServerSpec, Shape};
use crate::prompts::Prompts;
use crate::vlm::*;
use ogr_sim::Scenario;
use std::sync::Arc;
use std::time::Duration;

fn server(spec: ServerSpec) -> LoopbackServer {
    LoopbackServer::start(spec, Arc::new(Heuristic)).unwrap()
}

fn client(url: &str, model: &str, tweak: impl FnOnce(&mut OpenAiConfig)) -> OpenAi {
    let mut c = OpenAiConfig {
        base_url: url.into(),
        model: model.into(),
        timeout: Duration::from_secs(20),
        max_retries: 2,
        backoff: Duration::from_millis(10),
        max_backoff: Duration::from_millis(50),
        ..OpenAiConfig::default()
    };
    tweak(&mut c);
    OpenAi::new(c).unwrap()
}

fn orchestrator_ctx() -> OrchestratorContext {
    OrchestratorContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        history: vec![],
        components: vec![],
        clips: vec![],
        dialogue: vec![],
    }
}

/// A raw POST with `body`, as another client might send it: (status, body).
fn post(url: &str, body: serde_json::Value) -> (u16, String) {
    match ureq::post(&format!("{url}/chat/completions")).send_json(body) {
        Ok(r) => (r.status(), r.into_string().unwrap()),
        Err(ureq::Error::Status(s, r)) => (s, r.into_string().unwrap()),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn servers_refuse_seeds_their_integer_type_cannot_hold_and_the_client_never_sends_one() {
    for (dialect, words) in [
        (Dialect::Vllm, "less than or equal to 9223372036854775807"),
        (Dialect::Ollama, "of type int"),
        (Dialect::OpenAi, "Invalid 'seed'"),
    ] {
        let s = server(ServerSpec::new(dialect, "m"));
        // The server really validates: a full 64-bit seed is a 400 with its words.
        let (status, body) = post(
            &s.url,
            serde_json::json!({"model": "m", "seed": u64::MAX,
                "messages": [{"role": "user", "content": "hi"}]}),
        );
        assert_eq!(status, 400, "{dialect:?}");
        assert!(body.contains(words), "{dialect:?}: {body}");
        // Through the agents, with the largest seeds a caller could pass.
        let prompts = Prompts::embedded();
        let c = client(&s.url, "m", |_| {});
        let agents = Agents::new(&c, &prompts);
        for seed in [u64::MAX, 1 << 63, (1 << 31) - 1] {
            let plan = agents.orchestrate(
                &orchestrator_ctx(),
                Scenario::Overtaking,
                Call::text(1, 0, seed),
            );
            assert!(plan.is_ok(), "{dialect:?} seed {seed}: {:?}", plan.err());
        }
        for seen in s.seen().iter().skip(1) {
            let sent = seen.body["seed"].as_u64().unwrap();
            assert!(sent <= MAX_WIRE_SEED, "{dialect:?} sent {sent}");
        }
    }
    assert_eq!(
        Sampling {
            seed: u64::MAX,
            ..Sampling::default()
        }
        .wire_seed(),
        Sampling {
            seed: u64::MAX,
            ..Sampling::default()
        }
        .wire_seed(),
        "folding is deterministic"
    );
}

#[test]
fn every_reply_shape_gives_the_answer_the_model_wrote() {
    let prompts = Prompts::embedded();
    let ctx = reward_analyst(
        Scenario::Overtaking,
        vec![metrics("low/mode1", 0.4, 0.3, 0.3)],
    );
    let direct = Agents::new(&Heuristic, &prompts)
        .analyse_reward(&ctx, Call::text(2, 0, 5))
        .unwrap()
        .value;
    for (dialect, shape) in [
        (Dialect::OpenAi, Shape::Parts),
        (Dialect::Vllm, Shape::Parts),
        (Dialect::Vllm, Shape::Reasoning),
        (Dialect::Ollama, Shape::Reasoning),
        (Dialect::LlamaCpp, Shape::Think),
        (Dialect::Ollama, Shape::Text),
    ] {
        let s = server(ServerSpec {
            shape,
            ..ServerSpec::new(dialect, "m")
        });
        let c = client(&s.url, "m", |_| {});
        let got = Agents::new(&c, &prompts)
            .analyse_reward(&ctx, Call::text(2, 0, 5))
            .unwrap_or_else(|e| panic!("{dialect:?} {shape:?}: {e}"));
        assert_eq!(got.value, direct, "{dialect:?} {shape:?}");
        assert_eq!(got.exchanges.len(), 1, "no repair round needed");
    }
}

#[test]
fn decoding_edge_cases() {
    let url = "http://x/v1/chat/completions";
    let body = |message: &str, finish: &str| {
        format!(r#"{{"choices": [{{"message": {message}, "finish_reason": "{finish}"}}]}}"#)
    };
    // Parts, with an image part left out.
    let r = decode_completion(
        &body(r#"{"content": [{"type": "text", "text": "a"}, {"type": "image_url", "image_url": {}}, {"type": "text", "text": "b"}]}"#, "stop"),
        url,
    )
    .unwrap();
    assert_eq!((r.text.as_str(), r.truncated), ("ab", false));
    // A cut-off reply that spent its tokens thinking: empty, truncated, not an error.
    let r = decode_completion(
        &body(r#"{"content": "<think>still thinking"}"#, "length"),
        url,
    )
    .unwrap();
    assert_eq!((r.text.as_str(), r.truncated), ("", true));
    // Null content without reasoning and a normal finish is an error naming the cause.
    let e = decode_completion(&body(r#"{"content": null}"#, "stop"), url).unwrap_err();
    assert!(
        matches!(e, VlmError::EmptyChoices { .. }) && e.to_string().contains("stop"),
        "{e}"
    );
    assert_eq!(strip_think("  <think>x</think>\n\nanswer"), "answer");
    assert_eq!(
        strip_think("answer <think>kept</think>"),
        "answer <think>kept</think>"
    );
}

#[test]
fn a_cut_off_reply_is_repaired_with_a_request_for_a_shorter_answer() {
    let s = server(ServerSpec {
        faults: vec![(0, Fault::CutOff(60))],
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let prompts = Prompts::embedded();
    let c = client(&s.url, "m", |_| {});
    let mut agents = Agents::new(&c, &prompts);
    agents
        .settings
        .max_tokens
        .roles
        .insert(Role::Orchestrator, 300);
    let a = agents
        .orchestrate(
            &orchestrator_ctx(),
            Scenario::Overtaking,
            Call::text(1, 0, 3),
        )
        .unwrap();
    assert_eq!(a.exchanges.len(), 2, "one repair round");
    let first = &a.exchanges[0];
    assert!(first.reply.as_ref().unwrap().truncated);
    let problem = first.problem.as_deref().unwrap();
    assert!(
        problem.contains("cut off at the limit of 300 tokens") && problem.contains("shorter"),
        "{problem}"
    );
    let repair = a.exchanges[1].request.last_user_text();
    assert!(repair.contains("cut off"), "{repair}");
    assert_eq!(s.seen()[0].body["max_tokens"], 300, "max_tokens per role");
}

#[test]
fn errors_that_retrying_cannot_fix_are_named_and_not_retried() {
    // A bad key.
    let s = server(ServerSpec {
        api_key: Some("sk-right".into()),
        ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
    });
    let e = client(&s.url, "gpt-4o", |c| c.api_key = Some("sk-wrong".into()))
        .call(&probe_request())
        .unwrap_err();
    assert!(
        matches!(e, VlmError::Status { status: 401, .. }) && e.is_unrecoverable(),
        "{e:?}"
    );
    assert_eq!(s.seen().len(), 1, "a 401 is not retried");
    // A model Ollama has not pulled.
    let s = server(ServerSpec::new(Dialect::Ollama, "llava:13b"));
    let e = client(&s.url, "llava", |_| {})
        .call(&probe_request())
        .unwrap_err();
    assert!(
        matches!(e, VlmError::Status { status: 404, .. }) && e.is_unrecoverable(),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("try pulling it first"),
        "the server's words: {e}"
    );
    // 429 then 500 are retried; a 500 that lasts is reported after every try and is
    // not counted as unrecoverable.
    let s = server(ServerSpec {
        faults: vec![
            (0, Fault::Status(429, "{}".into())),
            (1, Fault::Status(500, "{}".into())),
        ],
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let c = client(&s.url, "m", |_| {});
    let plan = Agents::new(&c, &Prompts::embedded()).orchestrate(
        &orchestrator_ctx(),
        Scenario::Overtaking,
        Call::text(1, 0, 0),
    );
    assert!(plan.is_ok() && s.seen().len() == 3, "{:?}", plan.err());
    let s = server(ServerSpec {
        fail_from: Some((0, Fault::Status(500, r#"{"error": "boom"}"#.into()))),
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let e = client(&s.url, "m", |_| {})
        .call(&probe_request())
        .unwrap_err();
    assert!(
        matches!(e, VlmError::Exhausted { attempts: 3, .. }) && !e.is_unrecoverable(),
        "{e:?}"
    );
}

#[test]
fn a_slow_reply_times_out_with_the_tries_and_the_time_they_took() {
    let s = server(ServerSpec {
        fail_from: Some((0, Fault::Slow(Duration::from_millis(700)))),
        ..ServerSpec::new(Dialect::LlamaCpp, "m")
    });
    let c = client(&s.url, "m", |c| {
        c.timeout = Duration::from_millis(200);
        c.max_retries = 1;
    });
    let e = c.call(&probe_request()).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, VlmError::Timeout { attempts: 2, .. }), "{e:?}");
    assert!(text.contains("2 tries of up to 0.2 s each"), "{text}");
}

#[test]
fn a_reasoning_model_needs_its_default_temperature_and_max_completion_tokens() {
    let s = server(ServerSpec {
        reasoning_model: true,
        ..ServerSpec::new(Dialect::OpenAi, "o4-mini")
    });
    let e = client(&s.url, "o4-mini", |_| {})
        .call(&probe_request())
        .unwrap_err();
    assert!(
        e.to_string().contains("'temperature' does not support"),
        "{e}"
    );
    let e = client(&s.url, "o4-mini", |c| c.send_temperature = false)
        .call(&probe_request())
        .unwrap_err();
    assert!(e.to_string().contains("Use 'max_completion_tokens'"), "{e}");
    let ok = client(&s.url, "o4-mini", |c| {
        c.send_temperature = false;
        c.max_tokens_field = "max_completion_tokens".into();
    })
    .call(&probe_request());
    assert!(ok.is_ok(), "{ok:?}");
    let last = s.seen().pop().unwrap().body;
    assert!(last.get("temperature").is_none() && last["max_completion_tokens"] == 64);
}

#[test]
fn structured_output_goes_in_each_servers_own_field_and_only_when_asked() {
    let s = server(ServerSpec::new(Dialect::LlamaCpp, "m"));
    let mut req = probe_request();
    req.response_schema = Some(crate::parse::schema::score());
    for (mode, field) in [
        (Structured::Off, None),
        (Structured::JsonSchema, Some("response_format")),
        (Structured::OllamaFormat, Some("format")),
        (Structured::LlamaCpp, Some("json_schema")),
    ] {
        let body = client(&s.url, "m", |c| c.structured = mode).body(&req);
        for f in ["response_format", "format", "json_schema"] {
            assert_eq!(body.get(f).is_some(), Some(f) == field, "{mode:?}: {f}");
        }
    }
    assert!(matches!(
        "vllm".parse::<Structured>(),
        Ok(Structured::JsonSchema)
    ));
    assert!(matches!(
        "yes".parse::<Structured>(),
        Err(VlmError::Config(_))
    ));
}

/// A one-message request of no agent's prompt (the server answers "ok").
fn probe_request() -> VlmRequest {
    VlmRequest {
        role: Role::Scorer,
        system: "You check a connection.".into(),
        messages: vec![Message::user("Reply with ok.")],
        sampling: Sampling {
            temperature: 0.7,
            seed: 1,
            max_tokens: 64,
        },
        response_schema: None,
        key: CallKey::default(),
    }
}

#[test]
fn each_server_reports_its_context_size_where_it_can_and_openai_does_not() {
    use crate::backend::server_info::context_size;
    for (dialect, ctx, tokens, source) in [
        (
            Dialect::Vllm,
            Some(8192),
            Some(8192),
            "vLLM /v1/models max_model_len",
        ),
        (
            Dialect::LlamaCpp,
            Some(4096),
            Some(4096),
            "llama.cpp /props n_ctx",
        ),
        (
            Dialect::Ollama,
            Some(8192),
            Some(8192),
            "Ollama /api/show num_ctx",
        ),
        (
            Dialect::Ollama,
            None,
            Some(128_000),
            "Ollama /api/show model_info context_length",
        ),
        (Dialect::OpenAi, Some(8192), None, ""),
    ] {
        let s = server(ServerSpec {
            context_tokens: ctx,
            ..ServerSpec::new(dialect, "m")
        });
        let c = client(&s.url, "m", |_| {});
        let got = context_size(c.config());
        assert_eq!(
            got.as_ref().map(|c| c.tokens),
            tokens,
            "{dialect:?} {ctx:?}"
        );
        assert_eq!(got.as_ref().map_or("", |c| c.source), source, "{dialect:?}");
        // Only Ollama's model length (not what it serves) comes with a warning.
        assert_eq!(
            got.and_then(|c| c.note).is_some(),
            dialect == Dialect::Ollama && ctx.is_none()
        );
    }
}
