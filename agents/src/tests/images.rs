//! What a server accepts of a request's images: a text-only model, a limit of images a
//! request (vLLM's `--limit-mm-per-prompt`), a proxy's body limit. The check finds each
//! with the run's frames and warns; every clip is still scored.

use super::server_faults::scorer_ctx;
use crate::agents::{Agents, Call};
use crate::backend::images::{png_size, refusal, shrink_png, ImageRefusal, NO_FRAMES_NOTE};
use crate::backend::probe::test_frame;
use crate::backend::{Heuristic, OpenAi, OpenAiConfig};
use crate::budget::PerRole;
use crate::loopback::{Dialect, LoopbackServer, ServerSpec};
use crate::prompts::Prompts;
use crate::vlm::*;
use base64::Engine as _;
use std::sync::Arc;
use std::time::Duration;

/// A default run's largest image request: the orchestrator's two clips of four frames.
const NEED: ImageNeed = ImageNeed {
    count: 8,
    width: 512,
    height: 384,
};

fn server(spec: ServerSpec) -> LoopbackServer {
    LoopbackServer::start(spec, Arc::new(Heuristic)).unwrap()
}

fn client(url: &str) -> OpenAi {
    OpenAi::new(OpenAiConfig {
        base_url: url.into(),
        model: "m".into(),
        timeout: Duration::from_secs(20),
        max_retries: 2,
        backoff: Duration::from_millis(10),
        max_backoff: Duration::from_millis(50),
        ..OpenAiConfig::default()
    })
    .unwrap()
}

fn frames(n: usize) -> Vec<Vec<u8>> {
    (0..n).map(|k| test_frame(512, 384, k)).collect()
}

/// The images of a chat-completions body as PNG bytes.
fn sent_images(body: &serde_json::Value) -> Vec<Vec<u8>> {
    body["messages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|m| m["content"].as_array())
        .flatten()
        .filter_map(|p| p["image_url"]["url"].as_str())
        .filter_map(|u| u.split_once("base64,"))
        .map(|(_, b)| base64::engine::general_purpose::STANDARD.decode(b).unwrap())
        .collect()
}

/// A scorer's call with `frames` through `c`: its score.
fn score(c: &OpenAi, frames: &[Vec<u8>]) -> f64 {
    let prompts = Prompts::embedded();
    let mut a = Agents::new(c, &prompts);
    a.settings.max_tokens = PerRole::uniform(512);
    let call = Call {
        images: frames,
        ..Call::text(1, 0, 0)
    };
    let got = a.score(&scorer_ctx(), call).unwrap();
    assert!(
        got.exchanges.iter().all(|x| x.problem.is_none()),
        "{:?}",
        got.exchanges
    );
    got.value.score
}

#[test]
fn a_text_only_model_is_found_by_the_check_and_its_clips_are_scored_from_text() {
    for dialect in [
        Dialect::Vllm,
        Dialect::Ollama,
        Dialect::LlamaCpp,
        Dialect::OpenAi,
    ] {
        let s = server(ServerSpec {
            vision: false,
            ..ServerSpec::new(dialect, "m")
        });
        let c = client(&s.url);
        let warnings = c
            .preflight(Some(NEED))
            .unwrap_or_else(|e| panic!("{dialect:?}: {e}"));
        assert!(c.image_limits().text_only(), "{dialect:?}");
        assert_eq!(warnings.len(), 1, "{dialect:?}: {warnings:?}");
        for words in [
            "openai:m",
            "takes no images",
            "behaviour summaries",
            "server said",
        ] {
            assert!(
                warnings[0].contains(words),
                "{dialect:?}: `{words}` in {}",
                warnings[0]
            );
        }
        // A refusal of images is not retried (llama.cpp's and Ollama's are 500s): the
        // text probe, the refused image probe, the image probe without its frames.
        let seen = s.seen();
        assert_eq!(seen.len(), 3, "{dialect:?}");
        assert!(
            seen[1].status >= 400 && seen[2].status == 200,
            "{dialect:?}"
        );
        // The run's scorer call goes out once, without frames and saying so.
        score(&c, &frames(4));
        let last = &s.seen()[3..];
        assert_eq!(last.len(), 1, "{dialect:?}");
        assert_eq!(last[0].status, 200);
        assert!(sent_images(&last[0].body).is_empty());
        assert!(last[0].body.to_string().contains(NO_FRAMES_NOTE));
    }
}

#[test]
fn a_server_limiting_images_a_request_gets_that_many_the_first_and_the_last() {
    let s = server(ServerSpec {
        max_images: Some(2),
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let c = client(&s.url);
    let warnings = c.preflight(Some(NEED)).unwrap();
    assert_eq!(c.image_limits().max_images, Some(2));
    assert!(
        warnings[0].contains("at most 2 image(s) a request")
            && warnings[0].contains("At most 2 image(s) may be provided in one prompt"),
        "{warnings:?}"
    );
    let before = s.seen().len();
    let f = frames(4);
    score(&c, &f);
    let seen = &s.seen()[before..];
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].status, 200);
    assert_eq!(sent_images(&seen[0].body), vec![f[0].clone(), f[3].clone()]);
}

#[test]
fn a_proxy_limiting_the_body_gets_smaller_frames_and_a_run_without_the_check_adapts_too() {
    let full: usize = frames(8).iter().map(|f| f.len() * 4 / 3).sum();
    let half: usize = frames(8)
        .iter()
        .map(|f| shrink_png(f, 256).unwrap().len() * 4 / 3)
        .sum();
    let limit = half + 4_000;
    assert!(full > limit, "{full} {limit}");
    let s = server(ServerSpec {
        max_body_bytes: Some(limit),
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let c = client(&s.url);
    let warnings = c.preflight(Some(NEED)).unwrap();
    assert_eq!(c.image_limits().max_side, Some(256), "{warnings:?}");
    assert!(warnings[0].contains("shrunk to 256 px"), "{warnings:?}");
    assert!(s.seen().iter().any(|x| x.status == 413));
    // Without the check, the first refusal teaches the client as well: the scorer's
    // call is answered, with frames that fit.
    let s = server(ServerSpec {
        max_body_bytes: Some(limit),
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let c = client(&s.url);
    score(&c, &frames(8));
    let warnings = c.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("openai:m refused a request's frames: frames shrunk to"));
    assert!(c.take_warnings().is_empty(), "said once");
    let seen = s.seen();
    assert_eq!(seen[0].status, 413);
    let last = seen.last().unwrap();
    assert_eq!(last.status, 200);
    for png in sent_images(&last.body) {
        let (w, h) = png_size(&png).unwrap();
        assert!(w.max(h) <= 256, "{w}x{h}");
    }
}

#[test]
fn each_servers_refusal_of_images_is_read_and_a_context_refusal_is_not() {
    for (status, body, want) in [
        (400, "Qwen2.5-7B is not a multimodal model", Some(ImageRefusal::NoImages)),
        (500, r#"{"error":{"message":"this model is missing data required for image input"}}"#, Some(ImageRefusal::NoImages)),
        (500, "image input is not supported - hint: if this is unexpected, you may need to provide the mmproj", Some(ImageRefusal::NoImages)),
        (400, "Invalid content type. image_url is only supported by certain models.", Some(ImageRefusal::NoImages)),
        (400, "At most 0 image(s) may be provided in one prompt.", Some(ImageRefusal::NoImages)),
        (400, "At most 4 image(s) may be provided in one prompt.", Some(ImageRefusal::TooMany(Some(4)))),
        (400, "At most 2 image(s) may be provided in one request.", Some(ImageRefusal::TooMany(Some(2)))),
        (413, "<html><title>413 Request Entity Too Large</title></html>", Some(ImageRefusal::TooLarge)),
        (400, "request (9000 tokens) exceeds the available context size (8192 tokens)", None),
        (413, "This model's maximum context length is 8192 tokens", None),
        (429, "image too large, slow down", None),
        (400, "messages[1]: bad role", None),
    ] {
        assert_eq!(refusal(status, body), want, "{status} {body}");
    }
}

#[test]
fn a_shrunk_frame_keeps_its_picture_at_a_whole_fraction_of_the_size() {
    let png = test_frame(512, 384, 0);
    assert_eq!(shrink_png(&png, 512), None);
    let small = shrink_png(&png, 200).unwrap();
    assert_eq!(png_size(&small), Some((171, 128)));
    let mut d = png::Decoder::new(std::io::Cursor::new(small.as_slice()));
    d.set_transformations(png::Transformations::normalize_to_color8());
    let mut r = d.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let px = |x: usize, y: usize| {
        let at = y * info.line_size + x * 3;
        [buf[at], buf[at + 1], buf[at + 2]]
    };
    // The four quadrants' colours (the palette's 1 to 4), away from their edges.
    let palette = ogr_sim::render::PALETTE;
    assert_eq!(px(40, 30), palette[1]);
    assert_eq!(px(130, 30), palette[2]);
    assert_eq!(px(40, 100), palette[3]);
    assert_eq!(px(130, 100), palette[4]);
}
