//! Whole runs through real HTTP against loopback servers that validate like vLLM,
//! Ollama and llama.cpp (the heuristic expert answering behind them): the paper's
//! schedule on a tiny budget with its prompt sizes, a recorded transcript replayed
//! exactly, a backend that is wrong from the start, one that goes away mid-run, one
//! that takes fewer or no images, and rewards that ask for variables.

use ogr_agents::backend::{Heuristic, OpenAi, OpenAiConfig, Record, Replay};
use ogr_agents::glue::RegistrySource;
use ogr_agents::loopback::{Dialect, Fault, LoopbackServer, ServerSpec};
use ogr_agents::prompts::Prompts;
use ogr_agents::vlm::MAX_WIRE_SEED;
use ogr_agents::{Role, Vlm};
use ogr_engine::memory::Memory;
use ogr_engine::stage_loop::{self, BackendFault, Quiet, TrainError, TrainOptions};
use ogr_engine::train_config::{Preset, Schedule, TrainConfig};
use ogr_engine::vlm_usage;
use ogr_sandbox::ReviewStore;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

fn registry() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml")
}

fn options<'a>(tmp: &Path, vlm: &'a dyn Vlm, prompts: &'a Prompts) -> TrainOptions<'a> {
    TrainOptions {
        registry: RegistrySource::File(registry()),
        reviews: ReviewStore::new(tmp.join("reviews")),
        vlm,
        prompts,
        pause_for_review: false,
        review_poll: Duration::from_millis(50),
        observer: &Quiet,
        executor: &ogr_engine::executor::Local,
    }
}

fn client(server: &LoopbackServer, model: &str) -> OpenAi {
    OpenAi::new(OpenAiConfig {
        base_url: server.url.clone(),
        model: model.into(),
        timeout: Duration::from_secs(60),
        max_retries: 1,
        backoff: Duration::from_millis(10),
        ..OpenAiConfig::default()
    })
    .unwrap()
}

/// The paper's schedule (five stages, the orchestrator every stage, five curricula a
/// stage) on the tiny preset's budget: four episodes a stage.
fn paper_schedule_tiny() -> TrainConfig {
    TrainConfig {
        schedule: Schedule {
            total_episodes: 20,
            orchestrate_every: 4,
            reward_every: 4,
            curriculum_every: 2,
        },
        ..TrainConfig::preset(Preset::Tiny)
    }
}

fn run_memory(dir: &Path) -> (Memory, ogr_engine::memory::RunId) {
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, dir).unwrap();
    (memory, run)
}

#[test]
fn a_paper_schedule_run_through_vllm_keeps_its_prompts_small_and_replays_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let server = LoopbackServer::start(
        ServerSpec::new(Dialect::Vllm, "Qwen2.5-VL-7B"),
        Arc::new(Heuristic),
    )
    .unwrap();
    let prompts = Prompts::embedded();
    let recording = tmp.path().join("transcript.jsonl");
    let recorder = Record::new(client(&server, "Qwen2.5-VL-7B"), &recording).unwrap();
    let cfg = paper_schedule_tiny();
    let dir = tmp.path().join("run");
    let out =
        stage_loop::start(&dir, cfg.clone(), &options(tmp.path(), &recorder, &prompts)).unwrap();
    assert_eq!(out.stages.len(), 5);

    // Every request was accepted (vLLM validates the seed as int64), with a seed every
    // server accepts.
    let seen = server.seen();
    assert!(seen.len() > 50, "{} requests", seen.len());
    for s in &seen {
        assert_eq!(s.status, 200, "{}", s.body);
        assert!(s.body["seed"].as_u64().unwrap() <= MAX_WIRE_SEED);
    }

    // No fallbacks, and the reward generator's prompt stays within 1.5× its first size.
    let (memory, run) = run_memory(&dir);
    let usage = vlm_usage::usage(&memory, run).unwrap();
    println!("{}", vlm_usage::table(&usage));
    assert!(
        usage.iter().all(|u| u.fallbacks == 0 && u.errors == 0),
        "{usage:?}"
    );
    let size = |stage: u32| {
        usage
            .iter()
            .find(|u| u.stage == stage && u.role == Some(Role::RewardGenerator))
            .map(|u| u.max_prompt_chars)
            .unwrap()
    };
    assert!(
        size(5) as f64 <= 1.5 * size(1) as f64,
        "reward generator prompt: stage 1 {} chars, stage 5 {} chars",
        size(1),
        size(5)
    );
    for u in &usage {
        assert!(
            u.max_prompt_chars <= cfg.vlm.prompt_chars.get(u.role.unwrap()),
            "{u:?} over the budget"
        );
    }
    assert!(vlm_usage::stage_line(&usage, 5).contains("prompt +"));

    // The recorded transcript reproduces the run exactly, with no server.
    let replay = Replay::open(&recording).unwrap();
    let dir2 = tmp.path().join("replayed");
    stage_loop::start(&dir2, cfg, &options(tmp.path(), &replay, &prompts)).unwrap();
    let (m2, run2) = run_memory(&dir2);
    assert_eq!(
        memory.stage_history(run).unwrap(),
        m2.stage_history(run2).unwrap()
    );
    for stage in 1..=5 {
        for b in 0..2 {
            assert_eq!(
                memory.reward_script(run, stage, b).unwrap(),
                m2.reward_script(run2, stage, b).unwrap()
            );
            assert_eq!(
                memory.task_metrics(run, stage, b, None).unwrap(),
                m2.task_metrics(run2, stage, b, None).unwrap(),
                "stage {stage} branch {b}: the same episodes"
            );
        }
    }
}

#[test]
fn a_backend_that_cannot_answer_stops_the_run_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    // Ollama without the model pulled.
    let server = LoopbackServer::start(
        ServerSpec::new(Dialect::Ollama, "llava:13b"),
        Arc::new(Heuristic),
    )
    .unwrap();
    let c = client(&server, "llava:7b");
    let dir = tmp.path().join("run");
    let e = stage_loop::start(
        &dir,
        paper_schedule_tiny(),
        &options(tmp.path(), &c, &prompts),
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, TrainError::BackendCheck { .. }), "{e:?}");
    for words in [
        "openai:llava:7b",
        &server.url,
        "try pulling it first",
        "ogr vlm check",
    ] {
        assert!(text.contains(words), "`{words}` in: {text}");
    }
    assert!(!dir.exists(), "nothing written");
}

#[test]
fn a_backend_that_goes_away_mid_run_stops_it_at_the_stage_and_resume_finishes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    // The key is revoked after the preflight and stage 1's first calls.
    let server = LoopbackServer::start(
        ServerSpec {
            fail_from: Some((
                30,
                Fault::Status(
                    401,
                    r#"{"error": {"message": "Incorrect API key provided."}}"#.into(),
                ),
            )),
            ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
        },
        Arc::new(Heuristic),
    )
    .unwrap();
    let c = client(&server, "gpt-4o");
    let dir = tmp.path().join("run");
    let cfg = paper_schedule_tiny();
    let e = stage_loop::start(&dir, cfg.clone(), &options(tmp.path(), &c, &prompts)).unwrap_err();
    let TrainError::BackendGone {
        stage,
        failures,
        ref last,
        ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert!(
        failures >= cfg.vlm.stop_after_failures
            && matches!(
                last,
                BackendFault::Vlm(ogr_agents::VlmError::Status { status: 401, .. })
            ),
        "{e}"
    );
    assert!(e.to_string().contains("--resume"), "{e}");
    let (memory, run) = run_memory(&dir);
    assert_eq!(memory.last_completed_stage(run).unwrap(), stage - 1);
    // Calls stopped soon after the key went: the run did not train on fallbacks.
    assert!(
        server.seen().len() < 30 + 3 * 10,
        "{} requests",
        server.seen().len()
    );

    let healthy = LoopbackServer::start(
        ServerSpec::new(Dialect::OpenAi, "gpt-4o"),
        Arc::new(Heuristic),
    )
    .unwrap();
    let c = client(&healthy, "gpt-4o");
    let out = stage_loop::resume(&dir, &options(tmp.path(), &c, &prompts)).unwrap();
    assert_eq!(out.stages.first().map(|s| s.stage), Some(stage));
    assert_eq!(memory.last_completed_stage(run).unwrap(), 5);
}

#[test]
fn a_backend_that_answers_no_call_stops_the_run_naming_the_cause_and_the_model() {
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    let cfg = paper_schedule_tiny();
    // A proxy that answers 502 with an HTML page once the preflight has passed (two
    // requests): every call is retried and fails.
    let proxy = Fault::Raw {
        status: 502,
        headers: vec![("Content-Type".into(), "text/html".into())],
        body: "<html><body><h1>502 Bad Gateway</h1></body></html>".into(),
    };
    // OpenAI's spent quota: a 429 that no wait fixes.
    let quota = Fault::Status(
        429,
        r#"{"error": {"message": "You exceeded your current quota, please check your plan and billing details.", "type": "insufficient_quota", "param": null, "code": "insufficient_quota"}}"#.into(),
    );
    for (name, fault) in [("proxy", proxy), ("quota", quota)] {
        let server = LoopbackServer::start(
            ServerSpec {
                fail_from: Some((2, fault)),
                ..ServerSpec::new(Dialect::OpenAi, "gpt-4o")
            },
            Arc::new(Heuristic),
        )
        .unwrap();
        let c = client(&server, "gpt-4o");
        let dir = tmp.path().join(name);
        let e =
            stage_loop::start(&dir, cfg.clone(), &options(tmp.path(), &c, &prompts)).unwrap_err();
        let text = e.to_string();
        match (name, &e) {
            (
                "proxy",
                TrainError::BackendFailing {
                    stage: 1,
                    failed,
                    calls,
                    ..
                },
            ) => {
                assert!(2 * failed > *calls, "{text}")
            }
            (
                "quota",
                TrainError::BackendGone {
                    stage: 1, failures, ..
                },
            ) => {
                assert!(*failures >= cfg.vlm.stop_after_failures, "{text}")
            }
            _ => panic!("{name}: {e:?}"),
        }
        for words in ["openai:gpt-4o", "stage 1 is not complete", "--resume"] {
            assert!(text.contains(words), "{name}: `{words}` in {text}");
        }
        assert!(
            text.contains(if name == "proxy" {
                "502"
            } else {
                "insufficient_quota"
            }),
            "{text}"
        );
        let (memory, run) = run_memory(&dir);
        assert_eq!(memory.last_completed_stage(run).unwrap(), 0, "{name}");
        // The quota stop comes after a few calls, not after every retry of them.
        if name == "quota" {
            assert!(server.seen().len() < 2 + 10, "{}", server.seen().len());
        }
    }
}

/// A model that answers every role as the heuristic does but writes no reward.
struct NoRewards;

impl Vlm for NoRewards {
    fn call(
        &self,
        req: &ogr_agents::VlmRequest,
    ) -> Result<ogr_agents::VlmResponse, ogr_agents::VlmError> {
        let mut r = Heuristic.call(req)?;
        if req.role == Role::RewardGenerator {
            r.text = "I would reward progress and punish collisions.".into();
        }
        Ok(r)
    }
    fn name(&self) -> String {
        "no-rewards".into()
    }
}

#[test]
fn a_stage_whose_every_branch_fails_stops_the_run_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    let server = LoopbackServer::start(
        ServerSpec::new(Dialect::LlamaCpp, "qwen"),
        Arc::new(NoRewards),
    )
    .unwrap();
    let c = client(&server, "qwen");
    let dir = tmp.path().join("run");
    let e = stage_loop::start(
        &dir,
        paper_schedule_tiny(),
        &options(tmp.path(), &c, &prompts),
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(e, TrainError::NoBranchTrained { stage: 1, .. }),
        "{e:?}"
    );
    for words in [
        "every branch failed",
        "branch 0: no usable reward",
        "branch 1: no usable reward",
        "no ```rhai code block",
        "openai:qwen",
        "--resume",
    ] {
        assert!(text.contains(words), "`{words}` in {text}");
    }
    let (memory, run) = run_memory(&dir);
    assert_eq!(memory.last_completed_stage(run).unwrap(), 0);
}

/// A model that answers as the heuristic does, except that its first reward reads two
/// variables the registry lacks; asked to do without them it asks again (`complies`
/// false) or writes the heuristic's reward.
struct AsksForTwo {
    complies: bool,
}

const ASKING_REWARD: &str = "```rhai\nfn reward(obs) {\n    #{ progress: 0.1 * obs.ego_speed - obs.lateral_accel, comfort: -0.01 * obs.jerk_norm }\n}\n```\n";

impl Vlm for AsksForTwo {
    fn call(
        &self,
        req: &ogr_agents::VlmRequest,
    ) -> Result<ogr_agents::VlmResponse, ogr_agents::VlmError> {
        let mut r = Heuristic.call(req)?;
        if req.role == Role::RewardGenerator && (req.key.attempt == 0 || !self.complies) {
            r.text = ASKING_REWARD.into();
        }
        Ok(r)
    }
    fn name(&self) -> String {
        "asks-for-two".into()
    }
}

/// The review requests of `reviews`, each checked to point at the script that asked:
/// a file of the run whose SHA-256 is the request's `script_hash` and which reads the
/// variable.
fn requests_point_at_their_scripts(reviews: &Path, run: &Path) -> Vec<String> {
    let (requests, bad) = ReviewStore::new(reviews).list().unwrap();
    assert!(bad.is_empty(), "{bad:?}");
    for r in &requests {
        let path = run.join(&r.script_path);
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} ({r:?})", path.display()));
        let hash = ogr_sandbox::ScriptSource::rhai("x", text.clone()).hash();
        assert_eq!(hash, r.script_hash, "{r:?}");
        assert!(
            text.contains(&format!("obs.{}", r.variable)),
            "{r:?}: {text}"
        );
    }
    let mut vars: Vec<String> = requests.into_iter().map(|r| r.variable).collect();
    vars.sort();
    vars
}

#[test]
fn every_variable_a_failed_or_repaired_reward_asked_for_is_filed_pointing_at_the_asking_script() {
    for complies in [false, true] {
        let tmp = tempfile::tempdir().unwrap();
        let prompts = Prompts::embedded();
        let server = LoopbackServer::start(
            ServerSpec::new(Dialect::Vllm, "qwen"),
            Arc::new(AsksForTwo { complies }),
        )
        .unwrap();
        let c = client(&server, "qwen");
        let dir = tmp.path().join("run");
        let cfg = TrainConfig {
            schedule: Schedule {
                total_episodes: 4,
                ..paper_schedule_tiny().schedule
            },
            ..paper_schedule_tiny()
        };
        let out = stage_loop::start(&dir, cfg, &options(tmp.path(), &c, &prompts));
        // Without a reward every branch fails; with the repaired one the stage trains.
        assert_eq!(out.is_ok(), complies, "{:?}", out.err());
        assert_eq!(
            requests_point_at_their_scripts(&tmp.path().join("reviews"), &dir),
            ["jerk_norm", "lateral_accel"],
            "complies: {complies}"
        );
        let (memory, run) = run_memory(&dir);
        let rows = memory.reviews(run).unwrap();
        assert!(rows.iter().all(|r| r.request_id.is_some()), "{rows:?}");
        assert!(rows.len() >= 2, "{rows:?}");
    }
}

/// Every note a run gives.
#[derive(Default)]
struct Notes(std::sync::Mutex<Vec<String>>);

impl ogr_engine::observer::Observer for Notes {
    fn note(&self, message: &str) {
        self.0.lock().unwrap().push(message.to_string());
    }
}

#[test]
fn a_run_against_a_server_that_takes_fewer_or_no_images_warns_and_scores_every_clip() {
    for (spec, limit, words) in [
        (
            ServerSpec {
                vision: false,
                ..ServerSpec::new(Dialect::Ollama, "qwen")
            },
            0,
            "takes no images",
        ),
        (
            ServerSpec {
                max_images: Some(1),
                ..ServerSpec::new(Dialect::Vllm, "qwen")
            },
            1,
            "at most 1 image(s) a request",
        ),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let prompts = Prompts::embedded();
        let server = LoopbackServer::start(spec, Arc::new(Heuristic)).unwrap();
        let c = client(&server, "qwen");
        let notes = Notes::default();
        let opts = TrainOptions {
            observer: &notes,
            ..options(tmp.path(), &c, &prompts)
        };
        let cfg = TrainConfig::preset(Preset::Tiny);
        let dir = tmp.path().join("run");
        stage_loop::start(&dir, cfg, &opts).unwrap();
        let notes = notes.0.into_inner().unwrap();
        assert!(
            notes
                .iter()
                .any(|n| n.starts_with("warning: openai:qwen") && n.contains(words)),
            "{notes:?}"
        );
        // After the check, every request is answered and holds at most the limit.
        let seen = server.seen();
        let probes = seen
            .iter()
            .position(|s| s.status == 200 && s.body.to_string().contains("frames are attached"))
            .unwrap();
        let mut scored = 0;
        for s in &seen[probes + 1..] {
            assert_eq!(s.status, 200, "{}", s.body);
            let images = s.body.to_string().matches(r#""type":"image_url""#).count();
            assert!(images <= limit, "{images} images");
            let system = s.body["messages"][0]["content"].as_str().unwrap_or("");
            scored +=
                usize::from(ogr_agents::loopback::role_of_system(system) == Some(Role::Scorer));
        }
        assert!(scored > 0);
        let (memory, run) = run_memory(&dir);
        let usage = vlm_usage::usage(&memory, run).unwrap();
        assert!(
            usage.iter().all(|u| u.fallbacks == 0 && u.errors == 0),
            "{usage:?}"
        );
    }
}
