//! `ogr vlm check` and `ogr train --vlm openai` as a user runs them against servers on
//! loopback that validate like Ollama, vLLM and llama.cpp.

use ogr_agents::backend::Heuristic;
use ogr_agents::loopback::{Dialect, LoopbackServer, ServerSpec, Shape};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

/// `ogr ARGS` with the OGR_VLM_* / OPENAI_* variables of `env` only.
fn ogr(args: &[&str], env: &[(&str, &str)], cwd: &Path) -> (i32, String, String) {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = Command::new(env!("CARGO_BIN_EXE_ogr"));
    c.args(["--registry", &format!("{root}/observation_registry.toml")])
        .args(args)
        .current_dir(cwd);
    for (k, _) in std::env::vars() {
        if k.starts_with("OGR_VLM_") || k.starts_with("OPENAI_") {
            c.env_remove(k);
        }
    }
    c.envs(env.iter().copied());
    let out = c.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn server(spec: ServerSpec) -> LoopbackServer {
    LoopbackServer::start(spec, Arc::new(Heuristic)).unwrap()
}

#[test]
fn vlm_check_reports_what_the_server_accepts_and_its_exact_error() {
    let tmp = tempfile::tempdir().unwrap();
    // A well-behaved vision server, with structured output on, reached through the
    // ecosystem's usual variables.
    let s = server(ServerSpec {
        shape: Shape::Think,
        ..ServerSpec::new(Dialect::Vllm, "Qwen2.5-VL-7B")
    });
    let (code, out, err) = ogr(
        &["vlm", "check"],
        &[
            ("OPENAI_BASE_URL", &s.url),
            ("OGR_VLM_MODEL", "Qwen2.5-VL-7B"),
            ("OGR_VLM_STRUCTURED", "json_schema"),
        ],
        tmp.path(),
    );
    println!("{out}");
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("openai:Qwen2.5-VL-7B at http://127.0.0.1"),
        "{out}"
    );
    for what in ["text", "image", "structured"] {
        assert!(
            out.lines()
                .any(|l| l.starts_with(what) && l.contains("accepted in")),
            "{what}: {out}"
        );
    }
    assert!(!out.contains("<think>"), "{out}");
    // Ollama without the model: the server's words and a failing exit status.
    let s = server(ServerSpec::new(Dialect::Ollama, "llava:13b"));
    let (code, out, _) = ogr(
        &["vlm", "check"],
        &[("OGR_VLM_BASE_URL", &s.url), ("OGR_VLM_MODEL", "qwen2.5vl")],
        tmp.path(),
    );
    println!("{out}");
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("text        FAILED") && out.contains("try pulling it first"),
        "{out}"
    );
    // A text-only llama.cpp server: text accepted; the frames refused with its words,
    // and what a run does about it.
    let s = server(ServerSpec {
        vision: false,
        context_tokens: Some(4096),
        ..ServerSpec::new(Dialect::LlamaCpp, "m")
    });
    let (code, out, _) = ogr(
        &["vlm", "check"],
        &[("OGR_VLM_BASE_URL", &s.url), ("OGR_VLM_MODEL", "m")],
        tmp.path(),
    );
    println!("{out}");
    assert_eq!(code, 0, "{out}");
    for words in [
        "context     4096 tokens (llama.cpp /props n_ctx)",
        "text        accepted",
        "8 frame(s) of 512x384 px: the model takes no images: clips are scored",
        "mmproj",
        "structured  off",
    ] {
        assert!(out.contains(words), "`{words}` in {out}");
    }
    // vLLM limiting images a request: the check finds the limit a run would hit (its
    // probe holds as many frames as a run's largest request), and the context size.
    let s = server(ServerSpec {
        max_images: Some(4),
        context_tokens: Some(16384),
        ..ServerSpec::new(Dialect::Vllm, "m")
    });
    let (code, out, _) = ogr(
        &["vlm", "check", "--frames", "6"],
        &[("OGR_VLM_BASE_URL", &s.url), ("OGR_VLM_MODEL", "m")],
        tmp.path(),
    );
    println!("{out}");
    assert_eq!(code, 0, "{out}");
    for words in [
        "context     16384 tokens (vLLM /v1/models max_model_len)",
        "6 frame(s) of 512x384 px: at most 4 image(s) a request",
        "At most 4 image(s) may be provided in one prompt",
    ] {
        assert!(out.contains(words), "`{words}` in {out}");
    }
    // OpenAI reports no context size.
    let s = server(ServerSpec::new(Dialect::OpenAi, "gpt-4o"));
    let (_, out, _) = ogr(
        &["vlm", "check", "--no-image"],
        &[("OGR_VLM_BASE_URL", &s.url), ("OGR_VLM_MODEL", "gpt-4o")],
        tmp.path(),
    );
    assert!(out.contains("context     unknown"), "{out}");
}

#[test]
fn train_stops_with_a_clear_message_when_the_key_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let s = server(ServerSpec {
        api_key: Some("sk-right".into()),
        ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
    });
    let (code, out, err) = ogr(
        &[
            "train", "--preset", "tiny", "--vlm", "openai", "--out", "run",
        ],
        &[
            ("OGR_VLM_BASE_URL", &s.url),
            ("OGR_VLM_MODEL", "gpt-4o"),
            ("OPENAI_API_KEY", "sk-wrong"),
        ],
        tmp.path(),
    );
    assert_ne!(code, 0, "{out}{err}");
    for words in ["openai:gpt-4o", "HTTP 401", "Incorrect API key", &s.url] {
        assert!(err.contains(words), "`{words}` in: {err}");
    }
    assert!(!tmp.path().join("run").exists(), "nothing written");
}

#[test]
fn resume_keeps_the_runs_backend_and_stops_while_it_is_dead() {
    use ogr_agents::loopback::Fault;
    let tmp = tempfile::tempdir().unwrap();
    let revoked = || {
        Fault::Status(
            401,
            r#"{"error": {"message": "Incorrect API key provided."}}"#.into(),
        )
    };
    // The key is revoked once the preflight and the first calls have passed.
    let s = server(ServerSpec {
        fail_from: Some((4, revoked())),
        ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
    });
    let env = [
        ("OGR_VLM_BASE_URL", s.url.as_str()),
        ("OGR_VLM_MODEL", "gpt-4o"),
        ("OGR_VLM_STRUCTURED", "json_schema"),
        ("OGR_VLM_MAX_RETRIES", "0"),
    ];
    let train = [
        "train", "--preset", "tiny", "--vlm", "openai", "--out", "run",
    ];
    let (code, out, err) = ogr(&train, &env, tmp.path());
    assert_ne!(code, 0, "{out}{err}");
    assert!(
        err.contains("--resume") && err.contains("openai:gpt-4o"),
        "{err}"
    );
    let config = std::fs::read_to_string(tmp.path().join("run/config.toml")).unwrap();
    for words in [
        "[vlm.backend]",
        "kind = \"openai\"",
        "model = \"gpt-4o\"",
        &s.url,
        "json_schema",
    ] {
        assert!(config.contains(words), "`{words}` in {config}");
    }
    // Resumed as README says, with no backend named and none of the variables set:
    // the run's own backend, which is still dead, so the run stops saying why.
    let resume = ["train", "--resume", "run"];
    let quiet = [("OGR_VLM_MAX_RETRIES", "0")];
    let (code, out, err) = ogr(&resume, &quiet, tmp.path());
    assert_ne!(code, 0, "{out}{err}");
    assert!(
        out.contains(&format!(
            "resuming with the run's backend openai:gpt-4o at {}",
            s.url
        )),
        "{out}"
    );
    assert!(
        err.contains("Incorrect API key") && err.contains("openai:gpt-4o"),
        "{err}"
    );
    // The server comes back: the resumed run finishes through it.
    s.set_fail_from(None);
    let before = s.seen().len();
    let (code, out, err) = ogr(&resume, &quiet, tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    let after = s.seen();
    assert!(
        after.len() > before + 10,
        "{} requests",
        after.len() - before
    );
    assert!(
        after[before..].iter().all(|r| r.status == 200),
        "every call answered"
    );
    assert!(
        after[before..]
            .iter()
            .any(|r| r.body.get("response_format").is_some()),
        "the recorded structured-output mode is used"
    );
    // `ogr inspect` and report.md say which backend and model answered each stage.
    let (code, out, err) = ogr(&["inspect", "run"], &[], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    let lines: Vec<&str> = out.lines().filter(|l| l.starts_with("VLM: ")).collect();
    assert!(!lines.is_empty(), "{out}");
    for l in &lines {
        assert!(l.ends_with("answered by openai:gpt-4o"), "{l}");
    }
    let report = std::fs::read_to_string(tmp.path().join("run/report.md")).unwrap();
    assert!(
        report.contains("- agents: VLM: ") && report.contains("| answered by |"),
        "{report}"
    );
    assert!(!report.contains("heuristic"), "{report}");
    // `--vlm` still chooses another backend, and says so.
    let (code, out, err) = ogr(
        &["train", "--resume", "run", "--vlm", "heuristic"],
        &[],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("resuming with --vlm heuristic"), "{out}");
}

#[test]
fn vlm_check_reads_a_server_that_answers_in_tool_calls() {
    let tmp = tempfile::tempdir().unwrap();
    let s = server(ServerSpec {
        shape: Shape::ToolCalls,
        ..ServerSpec::new(Dialect::Vllm, "Qwen2.5-VL-7B")
    });
    let (code, out, err) = ogr(
        &["vlm", "check"],
        &[
            ("OGR_VLM_BASE_URL", &s.url),
            ("OGR_VLM_MODEL", "Qwen2.5-VL-7B"),
            ("OGR_VLM_STRUCTURED", "json_schema"),
        ],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    for what in ["text", "image", "structured"] {
        assert!(
            out.lines()
                .any(|l| l.starts_with(what) && l.contains("accepted in")),
            "{what}: {out}"
        );
    }
}

#[test]
fn a_seed_past_what_the_configuration_holds_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(
        &[
            "train",
            "--preset",
            "tiny",
            "--seed",
            "9223372036854775808",
            "--out",
            "run",
        ],
        &[],
        tmp.path(),
    );
    assert_ne!(code, 0, "{out}{err}");
    assert!(
        err.contains("--seed 9223372036854775808") && err.contains("2^63"),
        "{err}"
    );
    assert!(!tmp.path().join("run").exists());
}

#[test]
fn vlm_check_on_a_closed_port_answers_at_once() {
    // A port nothing listens on: bound, then closed.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("http://127.0.0.1:{port}/v1");
    let started = std::time::Instant::now();
    let (code, out, err) = ogr(
        &["vlm", "check"],
        &[
            ("OGR_VLM_BASE_URL", url.as_str()),
            ("OGR_VLM_MODEL", "m"),
            ("OGR_VLM_STRUCTURED", "json_schema"),
        ],
        tmp.path(),
    );
    let took = started.elapsed();
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("text        FAILED"), "{out}");
    assert!(out.contains("image       not checked (no server)"), "{out}");
    assert!(out.contains("structured  not checked (no server)"), "{out}");
    // One try and one retry after half a second, then nothing more (it took 15 s
    // with the run's retries on every request).
    assert!(took < std::time::Duration::from_secs(4), "{took:?}\n{out}");
}
