//! The stage loop end to end on the tiny preset: real simulator, real sandbox, real PPO,
//! a real SQLite file, the embedded heuristic backend (and a loopback HTTP server for
//! the fault-injection run).

use ogr_agents::backend::{Heuristic, OpenAi, OpenAiConfig};
use ogr_agents::glue::RegistrySource;
use ogr_agents::loopback::{read_request, write_response};
use ogr_agents::prompts::Prompts;
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_agents::{Role, Vlm, VlmError, VlmRequest, VlmResponse};
use ogr_engine::branch::FailureKind;
use ogr_engine::memory::Memory;
use ogr_engine::stage_loop::{self, KeptParent, Observer, Quiet, StageSummary, TrainOptions};
use ogr_engine::train_config::{Preset, TrainConfig};
use ogr_sandbox::{ReviewStatus, ReviewStore};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn options<'a>(
    registry: &Path,
    reviews: &Path,
    vlm: &'a dyn Vlm,
    prompts: &'a Prompts,
    observer: &'a dyn Observer,
) -> TrainOptions<'a> {
    TrainOptions {
        registry: RegistrySource::File(registry.to_path_buf()),
        reviews: ReviewStore::new(reviews),
        vlm,
        prompts,
        pause_for_review: false,
        review_poll: Duration::from_millis(50),
        observer,
        executor: &ogr_engine::executor::Local,
    }
}

fn tiny() -> TrainConfig {
    TrainConfig::preset(Preset::Tiny)
}

/// The tiny preset without the reward audit: for the tests whose backend hands in a
/// reward the audit would send back (one that reads a missing variable, or one that
/// blows its budget on the reference episodes), so that the loop trains on it.
fn unaudited() -> TrainConfig {
    TrainConfig {
        reward_audit: false,
        ..tiny()
    }
}

/// An unaudited run of `vlm` in `dir` (its reviews beside it, in `tmp`), quiet.
fn unaudited_run(vlm: &dyn Vlm, tmp: &Path, dir: &Path) -> ogr_engine::stage_loop::RunOutcome {
    let prompts = Prompts::embedded();
    stage_loop::start(
        dir,
        unaudited(),
        &options(
            &root().join("observation_registry.toml"),
            &tmp.join("reviews"),
            vlm,
            &prompts,
            &Quiet,
        ),
    )
    .unwrap()
}

/// Every training episode of a run: (stage, branch, episode, task, outcome, return bits).
fn episodes(memory: &Path) -> Vec<(u32, u32, u32, String, String, u64)> {
    let c = rusqlite::Connection::open(memory).unwrap();
    let mut st = c
        .prepare("SELECT stage, branch, episode, task, outcome, return FROM episodes ORDER BY stage, branch, episode")
        .unwrap();
    st.query_map([], |r| {
        Ok((
            r.get(0)?,
            r.get(1)?,
            r.get(2)?,
            r.get(3)?,
            r.get(4)?,
            r.get::<_, f64>(5)?.to_bits(),
        ))
    })
    .unwrap()
    .map(Result::unwrap)
    .collect()
}

#[test]
fn a_tiny_run_fills_the_memory_and_the_run_directory_and_is_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = root().join("observation_registry.toml");
    let prompts = Prompts::embedded();
    let dir = tmp.path().join("run");
    let cfg = tiny();
    let out = stage_loop::start(
        &dir,
        cfg.clone(),
        &options(
            &registry,
            &tmp.path().join("reviews"),
            &Heuristic,
            &prompts,
            &Quiet,
        ),
    )
    .unwrap();
    let stages = cfg.schedule.stages();
    assert_eq!(out.stages.len() as u32, stages);

    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    assert!(memory.check_consistency().unwrap().is_empty());
    for s in 1..=stages {
        for b in 0..cfg.branches {
            // Every branch trained at least its stage's episodes, logged with components.
            assert!(memory.episode_count(run, s, b).unwrap() >= cfg.schedule.reward_every);
            let comps = memory.reward_components(run, s, b).unwrap();
            assert!(!comps.is_empty());
            let traj = memory.component_trajectories(run, s, b, 1000, 1).unwrap();
            assert_eq!(traj.len(), comps.len());
            // The artefacts are on disk.
            assert!(dir
                .join(format!("rewards/stage{s}-branch{b}.rhai"))
                .is_file());
            assert!(dir
                .join(format!("curricula/stage{s}-branch{b}-0.json"))
                .is_file());
            assert!(
                dir.join(format!("checkpoints/stage{s}/branch{b}/meta.json"))
                    .is_file()
                    || dir.join(format!("checkpoints/stage{s}/branch{b}")).is_dir()
            );
            let evals = memory.evaluations(run, s, b).unwrap();
            assert_eq!(evals.len(), 1);
            assert_eq!(evals[0].0.episodes, cfg.test_episodes);
            // The target test: the episodes dealt in turn over the tasks, densities first.
            let target = memory.target_test(run, s, Some(b)).unwrap();
            let tasks: Vec<String> = target.iter().map(|t| t.task.to_string()).collect();
            assert_eq!(
                tasks,
                ["empty/mode0", "low/mode0", "medium/mode0", "high/mode0"]
            );
            assert_eq!(
                target.iter().map(|t| t.episodes).sum::<u32>(),
                cfg.target_test_episodes
            );
            // Its outcomes, one per episode, agree with the rates.
            let letters = memory.target_outcomes(run, s, Some(b)).unwrap();
            assert_eq!(letters.len() as u32, cfg.target_test_episodes);
            let pooled = TaskMetrics::pooled(Scope::Target, &target).unwrap();
            let successes = letters.chars().filter(|&c| c == 'S').count() as f64;
            assert!((successes / letters.len() as f64 - pooled.success_rate).abs() < 1e-9);
            let clips = memory.clips(run, s, b).unwrap();
            assert_eq!(clips.len() as u32, cfg.clips_per_branch);
            for c in &clips {
                assert!(Path::new(&c.path).is_file(), "{}", c.path);
                assert_eq!(c.frames.len(), cfg.frames_per_clip);
            }
            // Each clip's score is read back beside it (what the reflection weighs).
            let scored = ogr_engine::run_view::scored_clips(&memory, run, s, b).unwrap();
            assert_eq!(scored.len(), clips.len());
            assert!(
                scored.iter().all(|(_, score)| score.is_some()),
                "{scored:?}"
            );
        }
        // Curricula were regenerated within the stage (reward_every / curriculum_every).
        let c = rusqlite::Connection::open(dir.join("memory.sqlite")).unwrap();
        let n: i64 = c
            .query_row(
                "SELECT COUNT(*) FROM curricula WHERE stage = ?1 AND branch = 0",
                [s],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(
            n as u32,
            cfg.schedule.reward_every / cfg.schedule.curriculum_every
        );
    }
    // The reflection's pick is consistent with the metrics: no other branch has a higher
    // success rate and a lower collision rate on the target test and on its own test,
    // and a higher score. Where the parent was kept instead, it beat the pick on the
    // same target-test episodes beyond their sampling error, and nothing of the stage
    // was chosen.
    let pooled = |s: u32, b: Option<u32>| {
        TaskMetrics::pooled(Scope::Target, &memory.target_test(run, s, b).unwrap()).unwrap()
    };
    for (st, summary) in memory.stage_statuses(run).unwrap().iter().zip(&out.stages) {
        assert!(st.completed.is_some());
        assert_eq!(st.chosen_branch, summary.chosen);
        let pick = match (&summary.kept_parent, st.chosen_branch) {
            (Some(k), None) => {
                assert_eq!(k.parent, pooled(st.stage, None));
                assert_eq!(k.pick, pooled(st.stage, Some(k.instead_of)));
                assert!(KeptParent::parent_wins(&k.paired), "{k:?}");
                assert!(k.paired.mean > 0.0 && k.paired.episodes == k.parent.episodes);
                k.instead_of
            }
            (None, Some(c)) => {
                // The parent was tested on the same episodes (and did not win).
                assert_eq!(
                    pooled(st.stage, None).episodes,
                    pooled(st.stage, Some(c)).episodes
                );
                c
            }
            other => panic!("stage {}: {other:?}", st.stage),
        };
        let key = |b: u32| {
            let (m, score) = memory.evaluations(run, st.stage, b).unwrap().pop().unwrap();
            let t = pooled(st.stage, Some(b));
            (
                [
                    t.success_rate,
                    -t.collision_rate,
                    m.success_rate,
                    -m.collision_rate,
                ],
                score.unwrap_or(0.0),
            )
        };
        let c = key(pick);
        for b in 0..cfg.branches {
            let o = key(b);
            assert!(
                !(o.0.iter().zip(&c.0).all(|(x, y)| x > y) && o.1 > c.1),
                "stage {}: branch {b} {o:?} dominates the pick {pick} {c:?}",
                st.stage
            );
        }
    }
    // Every role was called and recorded.
    for role in Role::ALL {
        assert!(memory.call_count(run, role).unwrap() > 0, "{role:?}");
    }
    assert!(dir.join("report.md").is_file());
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("Final policy") && report.contains("| high |"));
    // The report names the checkpoint the final table is of: the run's best policy.
    let best = stage_loop::best_policy_path(&memory, run, &ogr_engine::run_dir::RunDir::new(&dir))
        .unwrap();
    let named = format!(
        "Final policy: `{}`",
        best.strip_prefix(&dir).unwrap().display()
    );
    assert!(report.contains(&named), "{named} not in the report");
    assert!(best.join("meta.json").is_file(), "{}", best.display());
    assert!(dir.join("plots/metrics.png").is_file());
    assert_eq!(out.final_eval.rows.len(), 4);

    // The same seed gives the same run.
    let dir2 = tmp.path().join("again");
    stage_loop::start(
        &dir2,
        cfg,
        &options(
            &registry,
            &tmp.path().join("reviews"),
            &Heuristic,
            &prompts,
            &Quiet,
        ),
    )
    .unwrap();
    assert_eq!(
        episodes(&dir.join("memory.sqlite")),
        episodes(&dir2.join("memory.sqlite"))
    );
    // A directory that holds a run is not overwritten.
    let e = stage_loop::start(
        &dir,
        tiny(),
        &options(
            &registry,
            &tmp.path().join("reviews"),
            &Heuristic,
            &prompts,
            &Quiet,
        ),
    )
    .unwrap_err();
    assert!(e.to_string().contains("already holds a run"), "{e}");
}

/// The heuristic, except that the reward generator's first attempt for branch 0 is
/// `script` (what a model that wants a variable would write).
struct Wants {
    script: &'static str,
}

impl Vlm for Wants {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        if req.role == Role::RewardGenerator && req.key.branch == 0 && req.key.attempt == 0 {
            return Ok(VlmResponse {
                text: format!("```rhai\n{}\n```", self.script),
                usage: Default::default(),
                latency: Duration::ZERO,
                truncated: false,
            });
        }
        Heuristic.call(req)
    }
    fn name(&self) -> String {
        "heuristic+wants".into()
    }
}

const WANTS_LATERAL: &str = "// @var lateral_accel: float [m/s^2] lateral acceleration of the ego\nfn reward(obs) {\n    #{ progress: obs.progress_step / 2.5, comfort: -0.05 * abs(obs.lateral_accel) }\n}";

/// After stage 1 (or, with `on_pause`, when the run pauses for review): a maintainer adds
/// the variable to the registry and accepts the request.
struct Maintainer {
    registry: PathBuf,
    reviews: PathBuf,
    on_pause: bool,
    accepted: Mutex<Vec<String>>,
    pauses: Mutex<Vec<String>>,
    notes: Mutex<Vec<String>>,
}

impl Maintainer {
    fn new(registry: &Path, reviews: &Path, on_pause: bool) -> Maintainer {
        Maintainer {
            registry: registry.to_path_buf(),
            reviews: reviews.to_path_buf(),
            on_pause,
            accepted: Mutex::new(Vec::new()),
            pauses: Mutex::new(Vec::new()),
            notes: Mutex::new(Vec::new()),
        }
    }

    /// Adds the variable to the registry file (a copy of the embedded registry when
    /// the run started without one) and accepts the request.
    fn answer(&self) {
        let mut text = std::fs::read_to_string(&self.registry)
            .unwrap_or_else(|_| ogr_agents::glue::EMBEDDED_REGISTRY.to_string());
        text.push_str("\n[[variable]]\nname = \"lateral_accel\"\ntype = \"float\"\nunit = \"m/s^2\"\nrange = [-20.0, 20.0]\ndescription = \"Lateral acceleration of the ego.\"\ndefault = 0.0\nsource = \"lateral_accel\"\n");
        std::fs::write(&self.registry, text).unwrap();
        let registry = ogr_agents::glue::load_registry(&self.registry).unwrap();
        let store = ReviewStore::new(&self.reviews);
        for r in store.pending().unwrap() {
            store.accept(&r.id, &registry, Some("added")).unwrap();
            self.accepted.lock().unwrap().push(r.variable);
        }
    }
}

impl Observer for Maintainer {
    fn stage_finished(&self, s: &StageSummary) {
        if s.stage == 1 && !self.on_pause {
            self.answer();
        }
    }

    fn note(&self, message: &str) {
        self.notes.lock().unwrap().push(message.to_string());
        if message.starts_with("paused") {
            self.pauses.lock().unwrap().push(message.to_string());
            if self.on_pause {
                // The loop is waiting at the stage boundary: answer, as a person would.
                self.answer();
            }
        }
    }
}

#[test]
fn a_missing_variable_becomes_a_request_and_once_accepted_the_next_stage_uses_it() {
    human_in_the_loop(false);
}

#[test]
fn pause_for_review_waits_until_the_request_is_answered() {
    let m = human_in_the_loop(true);
    assert_eq!(
        m.pauses.lock().unwrap().len(),
        1,
        "paused once, at the stage-1 boundary"
    );
    assert!(m.pauses.lock().unwrap()[0].contains("lateral_accel"));
}

#[test]
fn a_paused_run_on_the_embedded_registry_takes_up_the_file_written_for_the_review() {
    let m = human_in_the_loop_from(true, true);
    assert_eq!(m.pauses.lock().unwrap().len(), 1);
    let notes = m.notes.lock().unwrap();
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("stage 2 reads the registry ")
                && n.contains("observation_registry.toml")
                && n.contains("before it: embedded")),
        "{notes:#?}"
    );
}

fn human_in_the_loop(pause: bool) -> Maintainer {
    human_in_the_loop_from(pause, false)
}

/// A generated reward asks for `lateral_accel`; the maintainer adds it after stage 1
/// (at the pause, with `pause`) to the registry file, or, with `embedded`, to a copy of
/// the embedded registry written into the directory the run found none in.
fn human_in_the_loop_from(pause: bool, embedded: bool) -> Maintainer {
    let tmp = tempfile::tempdir().unwrap();
    let registry = if embedded {
        tmp.path().join(ogr_agents::glue::REGISTRY_FILE_NAME)
    } else {
        let r = tmp.path().join("registry.toml");
        std::fs::copy(root().join("observation_registry.toml"), &r).unwrap();
        r
    };
    let reviews = tmp.path().join("reviews");
    let maintainer = Maintainer::new(&registry, &reviews, pause);
    let vlm = Wants {
        script: WANTS_LATERAL,
    };
    let prompts = Prompts::embedded();
    let dir = tmp.path().join("run");
    let mut opts = options(&registry, &reviews, &vlm, &prompts, &maintainer);
    if embedded {
        opts.registry = RegistrySource::resolve(None, tmp.path()).unwrap();
        assert_eq!(opts.registry.current(), RegistrySource::Embedded);
    }
    opts.pause_for_review = pause;
    let out = stage_loop::start(&dir, unaudited(), &opts).unwrap();
    // Stage 1: the request was raised and training went on without the variable.
    assert_eq!(out.stages[0].reviews.len(), 1);
    assert_eq!(out.stages[0].reviews[0].0, "lateral_accel");
    assert!(out.stages[0].branches.iter().all(|b| b.failure.is_none()));
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    let s1 = memory.reward_script(run, 1, 0).unwrap().unwrap();
    assert!(!s1.contains("obs.lateral_accel"), "{s1}");
    assert_eq!(*maintainer.accepted.lock().unwrap(), ["lateral_accel"]);
    let store = ReviewStore::new(&reviews);
    let (all, _) = store.list().unwrap();
    assert_eq!(all.len(), 1);
    assert_eq!(all[0].status, ReviewStatus::Accepted);
    // Stage 2 reloaded the registry: the generator's script reads it and trains.
    let s2 = memory.reward_script(run, 2, 0).unwrap().unwrap();
    assert!(s2.contains("obs.lateral_accel"), "{s2}");
    assert_eq!(
        memory.reward_components(run, 2, 0).unwrap(),
        ["progress", "comfort"]
    );
    assert!(memory.episode_count(run, 2, 0).unwrap() >= tiny().schedule.reward_every);
    assert!(out.stages[1].branches[0].failure.is_none());
    assert!(out.stages[1].reviews.is_empty());
    // Each stage's registry is recorded: a switch shows in the memory and the report.
    let registries: Vec<(u32, String)> = memory
        .stage_registries(run)
        .unwrap()
        .into_iter()
        .map(|(s, r)| (s, r.source))
        .collect();
    let file = registry.display().to_string();
    if embedded {
        assert_eq!(registries, [(1, "embedded".to_string()), (2, file.clone())]);
        let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(
            report.contains(&format!("From stage 2 on, the registry read is `{file}`")),
            "{report}"
        );
    } else {
        assert_eq!(registries, [(1, file.clone()), (2, file)]);
    }
    drop(opts);
    maintainer
}

#[test]
fn a_reward_that_blows_its_budget_mid_training_fails_its_branch_only() {
    // Cheap on every frame the reward is checked on (the reference episodes' trial
    // frames sample no step 44: `ogr reward check` on this script passes), a runaway
    // loop at step 44 of a training episode.
    let vlm = Wants {
        script: "fn reward(obs) {\n    if obs.step == 44 {\n        let i = 0;\n        while i < 100000000 { i += 1; }\n    }\n    #{ progress: obs.progress_step }\n}",
    };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = unaudited_run(&vlm, tmp.path(), &dir);
    for s in &out.stages {
        let b0 = &s.branches[0];
        let failure = b0.failure.as_ref().expect("branch 0 fails");
        assert_eq!(failure.kind, FailureKind::Reward);
        let why = &failure.message;
        assert!(why.contains("budget"), "{why}");
        assert!(s.branches[1].failure.is_none());
        assert_eq!(s.pick(), Some(1), "a failed branch cannot win");
    }
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    let faults = memory.faults(run).unwrap();
    assert!(faults
        .iter()
        .any(|f| f.kind == "branch-failed" && f.branch == Some(0) && f.message.contains("budget")));
    assert!(memory
        .branch_failure(run, 1, 0)
        .unwrap()
        .unwrap()
        .contains("budget"));
}

#[test]
fn an_unaudited_run_judges_generated_rewards_on_real_frames_not_on_the_defaults() {
    // `speed_limit` has no default (0 on the defaults, never 0 on a road): on the
    // defaults alone this reward is NaN; on the reference episodes' frames it is sane.
    let script = "fn reward(obs) {\n    #{ speed: obs.ego_speed / obs.speed_limit }\n}";
    let vlm = Wants { script };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = unaudited_run(&vlm, tmp.path(), &dir);
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    for (s, stage) in (1..).zip(&out.stages) {
        assert!(stage.branches[0].failure.is_none(), "stage {s}");
        let kept = memory.reward_script(run, s, 0).unwrap().unwrap();
        assert!(kept.contains("obs.ego_speed / obs.speed_limit"), "{kept}");
    }
}

/// A loopback OpenAI-compatible server: the first requests fail (500, a garbage body,
/// a reply slower than the client's timeout, an unparseable answer), then it answers
/// like the heuristic expert would, from the request's text.
fn flaky_server() -> (String, Arc<AtomicUsize>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let count = Arc::new(AtomicUsize::new(0));
    let seen = count.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { return };
            let seen = seen.clone();
            std::thread::spawn(move || {
                let Some((_, _, body)) = read_request(&stream) else {
                    return;
                };
                let body: serde_json::Value = serde_json::from_slice(&body).unwrap();
                // The run's check before stage 1 names no agent: it gets an answer and
                // leaves the faults to the agents' calls.
                let system = body["messages"][0]["content"].as_str().unwrap_or("");
                if ogr_agents::loopback::role_of_system(system).is_none() {
                    write_response(&mut stream, 200, &[], &completion("ok"));
                    return;
                }
                let n = seen.fetch_add(1, Ordering::SeqCst);
                let (status, text) = match n {
                    0 => (500, "{\"error\": \"overloaded\"}".to_string()),
                    1 => (200, "this is not json".to_string()),
                    2 => {
                        std::thread::sleep(Duration::from_millis(1500));
                        (200, completion("late"))
                    }
                    3 => (200, completion("I would rather not answer that.")),
                    _ => (200, completion(&heuristic_reply(&body))),
                };
                write_response(&mut stream, status, &[], &text);
            });
        }
    });
    (url, count)
}

fn completion(content: &str) -> String {
    serde_json::json!({"id": "x", "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]}).to_string()
}

/// What the heuristic answers to the request in an OpenAI body (the role from the
/// system text, the context from the user text).
fn heuristic_reply(body: &serde_json::Value) -> String {
    let req = ogr_agents::loopback::request_of(body).expect("an agent's request");
    Heuristic.call(&req).unwrap().text
}

#[test]
fn a_flaky_http_backend_is_survived_and_its_faults_recorded() {
    let (url, count) = flaky_server();
    let vlm = OpenAi::new(OpenAiConfig {
        base_url: url,
        model: "flaky".into(),
        timeout: Duration::from_millis(700),
        max_retries: 0,
        backoff: Duration::from_millis(10),
        max_backoff: Duration::from_millis(20),
        ..OpenAiConfig::default()
    })
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    let dir = tmp.path().join("run");
    let cfg = TrainConfig {
        repair_rounds: 1,
        ..tiny()
    };
    let out = stage_loop::start(
        &dir,
        cfg,
        &options(
            &root().join("observation_registry.toml"),
            &tmp.path().join("reviews"),
            &vlm,
            &prompts,
            &Quiet,
        ),
    )
    .unwrap();
    assert!(count.load(Ordering::SeqCst) > 10);
    assert_eq!(out.stages.len(), 2);
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    let faults = memory.faults(run).unwrap();
    // The 500 and the garbage body cost the orchestrator and the reward analyst their
    // answers; the slow reply and the refusal cost the curriculum analyst its.
    let kinds: Vec<&str> = faults.iter().map(|f| f.kind.as_str()).collect();
    assert!(kinds.contains(&"orchestrator-fallback"), "{kinds:?}");
    assert!(kinds.contains(&"reward-analyst-fallback"), "{kinds:?}");
    assert!(
        faults.iter().any(|f| f.message.contains("500")),
        "{faults:?}"
    );
    // Every exchange is in the memory, failed ones with their error.
    let c = rusqlite::Connection::open(dir.join("memory.sqlite")).unwrap();
    let errors: i64 = c
        .query_row(
            "SELECT COUNT(*) FROM agent_calls WHERE error IS NOT NULL",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert!(errors >= 3, "{errors}");
    // And the run still trained: later calls were answered, branches trained and one won.
    assert!(out.stages.iter().all(|s| s.pick().is_some()));
}

#[test]
fn a_cluster_that_does_not_answer_fails_every_branch_and_the_run_stops_saying_why() {
    // A real Ray executor pointed at a loopback port nothing listens on: every job is
    // refused at submission, every branch fails with a fault, and the run stops at the
    // stage (which trained nothing, so is not complete) with each branch's reason.
    use ogr_engine::executor::{Ray, RaySettings};
    let ray = Ray::new(RaySettings {
        address: "http://127.0.0.1:1".into(),
        program: vec!["ogr".into(), "branch".into(), "run".into()],
        args: Vec::new(),
        cpus: 1.0,
        gpus: 0.0,
        poll: Duration::from_millis(10),
        patience: Duration::ZERO,
    });
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Prompts::embedded();
    let dir = tmp.path().join("run");
    let mut opts = options(
        &root().join("observation_registry.toml"),
        &tmp.path().join("reviews"),
        &Heuristic,
        &prompts,
        &Quiet,
    );
    opts.executor = &ray;
    let e = stage_loop::start(&dir, tiny(), &opts).unwrap_err();
    let ogr_engine::stage_loop::TrainError::NoBranchTrained {
        stage, ref reasons, ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert_eq!(stage, 1);
    for b in 0..2 {
        let line = reasons
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("branch {b}: ")))
            .unwrap_or_else(|| panic!("{reasons}"));
        assert!(line.contains("job unreachable: "), "{line}");
        assert!(line.contains("127.0.0.1:1/api/jobs/"), "{line}");
    }
    assert!(e.to_string().contains("--resume"), "{e}");
    let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
    let run = stage_loop::the_run(&memory, &dir).unwrap();
    assert_eq!(memory.last_completed_stage(run).unwrap(), 0);
    let failed = memory
        .faults(run)
        .unwrap()
        .into_iter()
        .filter(|f| f.kind == "branch-failed" && f.message.starts_with("job unreachable"))
        .count();
    assert_eq!(failed, 2, "one fault per branch of the stage");
}

/// Keeps the notes a run says.
#[derive(Default)]
struct Notes(Mutex<Vec<String>>);

impl Observer for Notes {
    fn note(&self, message: &str) {
        self.0.lock().unwrap().push(message.to_string());
    }
}

#[test]
fn every_registry_switch_of_a_resumed_run_is_recorded_at_the_stage_that_reads_it() {
    let tmp = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(root().join("observation_registry.toml")).unwrap();
    let registry = |name: &str| {
        let path = tmp.path().join(name);
        std::fs::write(&path, format!("{shipped}\n# {name}\n")).unwrap();
        path
    };
    let (a, b) = (registry("a.toml"), registry("b.toml"));
    let (reviews, prompts) = (tmp.path().join("reviews"), Prompts::embedded());
    let dir = tmp.path().join("run");
    stage_loop::start(
        &dir,
        tiny(),
        &options(&a, &reviews, &Heuristic, &prompts, &Quiet),
    )
    .unwrap();
    let sources = || {
        let memory = Memory::open(&dir.join("memory.sqlite")).unwrap();
        let run = stage_loop::the_run(&memory, &dir).unwrap();
        let s: Vec<(u32, String)> = memory
            .stage_registries(run)
            .unwrap()
            .into_iter()
            .map(|(s, r)| (s, r.source))
            .collect();
        (memory, run, s)
    };
    let name = |p: &Path| p.display().to_string();
    assert_eq!(sources().2, [(1, name(&a)), (2, name(&a))]);
    // As if killed in stage 2, resumed on b, then killed again and resumed on a: each
    // resume's stage records the registry it read and says the switch.
    for to in [&b, &a] {
        let (memory, run, _) = sources();
        memory.discard_stages_after(run, 1).unwrap();
        drop(memory);
        let notes = Notes::default();
        stage_loop::resume(&dir, &options(to, &reviews, &Heuristic, &prompts, &notes)).unwrap();
        assert_eq!(sources().2, [(1, name(&a)), (2, name(to))]);
        let said = notes.0.lock().unwrap();
        let switches: Vec<&String> = said
            .iter()
            .filter(|n| n.starts_with("stage 2 reads the registry"))
            .collect();
        if to == &a {
            // Back on a: stage 1 read a, so stage 2 on a is no switch.
            assert!(switches.is_empty(), "{said:#?}");
        } else {
            assert_eq!(switches.len(), 1, "{said:#?}");
            assert!(
                switches[0].contains(&name(to))
                    && switches[0].contains(&format!("before it: {}", name(&a))),
                "{said:#?}"
            );
        }
        let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert_eq!(
            report.contains(&format!(
                "From stage 2 on, the registry read is `{}`",
                name(&b)
            )),
            to == &b,
            "{report}"
        );
    }
}
