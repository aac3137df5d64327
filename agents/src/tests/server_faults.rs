//! The client and the agents against loopback servers that misbehave the way real ones
//! do: answers as tool calls, `Retry-After` as an HTTP date, a spent quota, context
//! limits, empty replies, byte-order marks and lone surrogates, huge replies in repair
//! rounds.

use super::fixtures::{metrics, registry, reward_analyst, reward_generator, scenario};
use crate::agents::{AcceptAll, AgentErrorKind, Agents, Call};
use crate::backend::probe::probe;
use crate::backend::retry::{http_date, retry_after};
use crate::backend::{Heuristic, OpenAi, OpenAiConfig};
use crate::budget::PerRole;
use crate::context::{OrchestratorContext, RewardAnalysis};
use crate::loopback::{Dialect, Fault, LoopbackServer, ServerSpec, Shape};
use crate::prompts::Prompts;
use crate::scripted::Scripted;
use crate::vlm::*;
use ogr_sandbox::Limits;
use ogr_sim::Scenario;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

fn server(spec: ServerSpec) -> LoopbackServer {
    LoopbackServer::start(spec, Arc::new(Heuristic)).unwrap()
}

fn client(url: &str, tweak: impl FnOnce(&mut OpenAiConfig)) -> OpenAi {
    let mut c = OpenAiConfig {
        base_url: url.into(),
        model: "m".into(),
        timeout: Duration::from_secs(20),
        max_retries: 2,
        backoff: Duration::from_millis(10),
        max_backoff: Duration::from_secs(5),
        ..OpenAiConfig::default()
    };
    tweak(&mut c);
    OpenAi::new(c).unwrap()
}

fn text_request() -> VlmRequest {
    VlmRequest {
        role: Role::Orchestrator,
        system: "check".into(),
        messages: vec![Message::user("Reply with ok")],
        sampling: Sampling::default(),
        response_schema: None,
        key: CallKey::default(),
    }
}

fn analysis() -> RewardAnalysis {
    let prompts = Prompts::embedded();
    let a = Agents::new(&Heuristic, &prompts);
    a.analyse_reward(
        &reward_analyst(Scenario::Overtaking, vec![]),
        Call::text(2, 0, 1),
    )
    .unwrap()
    .value
}

pub(super) fn scorer_ctx() -> crate::context::ScorerContext {
    let clip = crate::context::ClipInfo {
        branch: 0,
        task: "medium/mode1".parse().unwrap(),
        outcome: ogr_sim::Outcome::from_name("success").unwrap(),
        steps: 300,
        mean_speed_ratio: 0.8,
        min_ttc: 5.0,
        mean_abs_jerk: 1.0,
        lane_changes: 0,
        progress_ratio: 1.0,
        behaviour: Default::default(),
    };
    crate::context::ScorerContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        behaviour_text: clip.behaviour.describe(),
        clip,
    }
}

#[test]
fn answers_as_tool_calls_parse_like_content_answers() {
    let prompts = Prompts::embedded();
    let ctx = reward_analyst(
        Scenario::Overtaking,
        vec![metrics("low/mode1", 0.4, 0.3, 0.3)],
    );
    let direct = Agents::new(&Heuristic, &prompts);
    let want = direct.analyse_reward(&ctx, Call::text(2, 0, 5)).unwrap();
    let gen_ctx = reward_generator(Scenario::Overtaking, analysis(), vec![]);
    let gen = |a: &Agents<'_>| {
        a.generate_reward(
            &gen_ctx,
            &registry(),
            &Limits::default(),
            &AcceptAll,
            Call::text(2, 0, 5),
        )
    };
    let want_script = gen(&direct).unwrap().value.script;
    // vLLM (null content) and Ollama (empty content), JSON in `function.arguments`.
    for dialect in [Dialect::Vllm, Dialect::Ollama] {
        let s = server(ServerSpec {
            shape: Shape::ToolCalls,
            ..ServerSpec::new(dialect, "m")
        });
        let c = client(&s.url, |_| {});
        let a = Agents::new(&c, &prompts);
        let got = a
            .analyse_reward(&ctx, Call::text(2, 0, 5))
            .unwrap_or_else(|e| panic!("{dialect:?}: {e}"));
        assert_eq!(got.value, want.value, "{dialect:?}");
        assert_eq!(got.exchanges.len(), 1, "no repair round needed");
        let reward = gen(&a).unwrap_or_else(|e| panic!("{dialect:?}: {e}"));
        assert_eq!(reward.value.script, want_script, "{dialect:?}");
        assert_eq!(reward.exchanges.len(), 1);
        // What the server sent really was a tool call without content.
        let raw: serde_json::Value = ureq::post(c.url())
            .send_json(c.body(&got.exchanges[0].request))
            .unwrap()
            .into_json()
            .unwrap();
        let m = &raw["choices"][0]["message"];
        assert!(m["content"].as_str().unwrap_or("").is_empty(), "{raw}");
        assert!(
            m["tool_calls"][0]["function"]["arguments"].is_string(),
            "{raw}"
        );
        assert_eq!(raw["choices"][0]["finish_reason"], "tool_calls");
        // The probe (what `ogr vlm check` sends) reads such a server's answers too.
        let c = client(&s.url, |c| {
            c.structured = crate::backend::Structured::JsonSchema
        });
        let need = ImageNeed {
            count: 2,
            width: 64,
            height: 48,
        };
        let report = probe(&c, Some(need), true);
        assert!(report.first_error().is_none(), "{report:?}");
    }
    // Ollama's native layer sends the arguments as an object.
    let body = r#"{"choices": [{"message": {"role": "assistant", "content": "",
        "tool_calls": [{"function": {"name": "plan", "arguments": {"ok": true}}}]},
        "finish_reason": "tool_calls"}]}"#;
    let r = crate::backend::reply::decode_completion(body, "u").unwrap();
    assert_eq!(r.text, r#"{"ok":true}"#);
}

#[test]
fn retry_after_as_an_http_date_is_waited_for_within_the_retry_budget() {
    // The three forms RFC 9110 names, and seconds.
    let now = SystemTime::UNIX_EPOCH + Duration::from_secs(784_111_777); // 06 Nov 1994 08:49:37
    assert_eq!(http_date(now), "Sun, 06 Nov 1994 08:49:37 GMT");
    for v in [
        "Sun, 06 Nov 1994 08:49:46 GMT",
        "Sunday, 06-Nov-94 08:49:46 GMT",
        "Sun Nov  6 08:49:46 1994",
        "9",
    ] {
        assert_eq!(retry_after(v, now), Some(Duration::from_secs(9)), "{v}");
    }
    assert_eq!(
        retry_after("Sun, 06 Nov 1994 08:00:00 GMT", now),
        Some(Duration::ZERO)
    );
    assert_eq!(retry_after("soon", now), None);
    // The default budget waits for a server that asks for 9 s.
    let d = OpenAiConfig::default();
    assert!(d.retry_budget >= Duration::from_secs(9) && d.max_backoff >= Duration::from_secs(9));
    // A rate-limited server that names a date two seconds ahead: the client waits for
    // it (not its own 10 ms backoff), then succeeds.
    let limited = || {
        Fault::Raw {
        status: 429,
        headers: vec![(
            "Retry-After".into(),
            http_date(SystemTime::now() + Duration::from_secs(3)),
        )],
        body: r#"{"error": {"message": "Rate limit reached", "type": "requests", "code": "rate_limit_exceeded"}}"#.into(),
    }
    };
    let s = server(ServerSpec {
        faults: vec![(0, limited())],
        ..ServerSpec::new(Dialect::OpenAi, "m")
    });
    let t = Instant::now();
    client(&s.url, |_| {}).call(&text_request()).unwrap();
    assert!(
        t.elapsed() >= Duration::from_millis(1900),
        "{:?}",
        t.elapsed()
    );
    assert_eq!(s.seen().len(), 2);
    // A wait past the budget ends the call at once, saying why.
    let s = server(ServerSpec {
        faults: vec![(0, limited())],
        ..ServerSpec::new(Dialect::OpenAi, "m")
    });
    let t = Instant::now();
    let e = client(&s.url, |c| c.retry_budget = Duration::from_millis(500))
        .call(&text_request())
        .unwrap_err();
    assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
    assert!(
        e.to_string().contains("retry budget") && e.to_string().contains("OGR_VLM_RETRY_BUDGET_S"),
        "{e}"
    );
}

#[test]
fn a_spent_quota_is_no_rate_limit() {
    let quota = r#"{"error": {"message": "You exceeded your current quota, please check your plan and billing details.", "type": "insufficient_quota", "param": null, "code": "insufficient_quota"}}"#;
    let s = server(ServerSpec {
        fail_from: Some((0, Fault::Status(429, quota.into()))),
        ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
    });
    let e = client(&s.url, |c| c.model = "gpt-4o".into())
        .call(&text_request())
        .unwrap_err();
    assert!(
        matches!(e, VlmError::Status { status: 429, .. }) && e.is_unrecoverable(),
        "{e:?}"
    );
    assert!(e.to_string().contains("exceeded your current quota"), "{e}");
    assert_eq!(s.seen().len(), 1, "not retried");
    // A real rate limit still is retried, and is not unrecoverable.
    let s = server(ServerSpec {
        fail_from: Some((
            0,
            Fault::Status(429, r#"{"error": {"code": "rate_limit_exceeded"}}"#.into()),
        )),
        ..ServerSpec::new(Dialect::OpenAi, "m")
    });
    let e = client(&s.url, |_| {}).call(&text_request()).unwrap_err();
    assert!(matches!(e, VlmError::Exhausted { attempts: 3, .. }) && !e.is_unrecoverable());
}

#[test]
fn empty_replies_byte_order_marks_and_lone_surrogates_are_retried_or_read() {
    let prompts = Prompts::embedded();
    let ctx = OrchestratorContext {
        scenario: scenario(Scenario::Overtaking),
        stage: 1,
        history: vec![],
        components: vec![],
        clips: vec![],
        dialogue: vec![],
    };
    let want = Agents::new(&Heuristic, &prompts)
        .orchestrate(&ctx, Scenario::Overtaking, Call::text(1, 0, 0))
        .unwrap()
        .value;
    // An empty reply gets a repair round, which the model answers.
    let s = server(ServerSpec {
        faults: vec![(0, Fault::Content(String::new()))],
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let c = client(&s.url, |_| {});
    let got = Agents::new(&c, &prompts)
        .orchestrate(&ctx, Scenario::Overtaking, Call::text(1, 0, 0))
        .unwrap();
    assert_eq!(got.value, want);
    assert_eq!(got.exchanges.len(), 2);
    assert!(got.exchanges[0]
        .problem
        .as_deref()
        .unwrap()
        .contains("no text content"));
    let last = got.exchanges[1].request.messages.last().unwrap().text();
    assert!(last.contains("Your reply was empty"), "{last}");
    // A body behind a byte-order mark, and one with a lone surrogate in its text, are
    // read (the surrogate as U+FFFD).
    let completion = |content: &str| {
        format!(
            r#"{{"choices": [{{"message": {{"role": "assistant", "content": "{content}"}}, "finish_reason": "stop"}}]}}"#
        )
    };
    for (body, want) in [
        (format!("\u{feff}{}", completion("ok")), "ok"),
        (completion(r"ok \ud800 there"), "ok \u{fffd} there"),
        (completion(r"pair \ud83d\ude00"), "pair \u{1f600}"),
        (completion(r"\ufeffok"), "ok"),
    ] {
        let s = server(ServerSpec {
            faults: vec![(
                0,
                Fault::Raw {
                    status: 200,
                    headers: vec![],
                    body,
                },
            )],
            ..ServerSpec::new(Dialect::LlamaCpp, "m")
        });
        let r = client(&s.url, |_| {}).call(&text_request()).unwrap();
        assert_eq!(r.text, want);
    }
    // A body that is still bad names the byte-order mark it starts with.
    let e = crate::backend::reply::decode_completion("\u{feff}\u{feff}<html>", "u").unwrap_err();
    assert!(e.to_string().contains("BOM U+FEFF"), "{e}");
}

#[test]
fn token_counts_a_server_does_not_send_stay_unknown() {
    let body = r#"{"choices": [{"message": {"content": "ok"}, "finish_reason": "stop"}]}"#;
    let r = crate::backend::reply::decode_completion(body, "u").unwrap();
    assert_eq!(r.usage, Usage::default());
    assert_eq!(r.usage.prompt_tokens, None);
}

#[test]
fn a_context_limit_shrinks_the_request_and_tries_again() {
    // A llama.cpp server with a small context: the scorer's request with its frames is
    // refused; sent again without them, it fits.
    let png = crate::backend::probe::test_png();
    let frames = vec![png.clone(), png.clone(), png];
    let prompts = Prompts::embedded();
    let ctx = scorer_ctx();
    // The prompt's tokens as the loopback counts them (4 characters a token), and a
    // context that holds the text and the reply but not the frames (256 tokens each).
    let rendered = prompts.render(Role::Scorer, &ctx).unwrap();
    let tokens = (rendered.system.len() + rendered.user.len()) / 4;
    for (dialect, context) in [
        (Dialect::LlamaCpp, tokens + 100),
        (Dialect::Vllm, tokens + 512 + 100),
    ] {
        let s = server(ServerSpec {
            context_tokens: Some(context),
            ..ServerSpec::new(dialect, "m")
        });
        let c = client(&s.url, |_| {});
        let mut a = Agents::new(&c, &prompts);
        a.settings.max_tokens = PerRole::uniform(512);
        let call = Call {
            images: &frames,
            ..Call::text(1, 0, 0)
        };
        let got = a
            .score(&ctx, call)
            .unwrap_or_else(|e| panic!("{dialect:?}: {e}"));
        let seen = s.seen();
        assert_eq!(seen[0].status, 400, "{dialect:?}: {}", seen[0].body);
        assert_eq!(seen.len(), 2, "{dialect:?}");
        assert_eq!(got.exchanges.len(), 2);
        let note = got.exchanges[0].problem.as_deref().unwrap();
        assert!(note.contains("without its images"), "{note}");
        assert_eq!(got.exchanges[1].request.image_count(), 0);
    }
}

#[test]
fn no_request_exceeds_its_budget_and_a_repair_resends_an_excerpt_of_a_huge_reply() {
    // Two huge replies that do not parse, then a good one: every request, repair
    // rounds included, stays within the role's budget.
    let huge = format!("```json\n{{\"score\": {}\n```", "9".repeat(1 << 20));
    let good = r#"{"score": 7, "reasons": ["kept its lane"]}"#;
    let vlm = Scripted::new(&[huge.as_str(), huge.as_str(), good]);
    let prompts = Prompts::embedded();
    let mut a = Agents::new(&vlm, &prompts);
    let ctx = scorer_ctx();
    let rendered = prompts.render(Role::Scorer, &ctx).unwrap();
    let floor = rendered.system.len() + rendered.user.len();
    let budget = floor + 3000;
    a.settings.prompt_chars = PerRole::uniform(budget);
    let got = a.score(&ctx, Call::text(1, 0, 0)).unwrap();
    assert_eq!(got.exchanges.len(), 3);
    for x in &got.exchanges {
        let size = x.request.system.len()
            + x.request
                .messages
                .iter()
                .map(|m| m.text().len())
                .sum::<usize>();
        assert!(size <= budget, "{size} > {budget}");
    }
    let resent = got.exchanges[2].request.messages[1].text();
    assert!(
        resent.contains("left out") && resent.len() < 3000,
        "{}",
        resent.len()
    );
    // A budget the smallest prompt cannot meet sends nothing and says what it needs.
    a.settings.prompt_chars = PerRole::uniform(floor - 1);
    let e = a.score(&ctx, Call::text(1, 0, 0)).unwrap_err();
    assert!(
        matches!(e.kind, AgentErrorKind::OverBudget { needed, budget } if needed == floor && budget == floor - 1),
        "{e}"
    );
    assert!(e.to_string().contains("raise the budget"), "{e}");
    assert!(e.exchanges.is_empty());
}
