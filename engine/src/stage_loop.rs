//! The OGR stage loop (paper section IV, DESIGN.md "data flow of one `ogr train`").
//!
//! Each stage: reload the registry → orchestrate (on the orchestrator's cadence) →
//! analyse reward and curriculum → generate N_G reward-curriculum pairs → train every
//! branch from the current best policy on worker threads (curricula regenerated every
//! `curriculum_every` episodes) → test each branch on its hardest task and record clips
//! → score the clips → reflect and keep the chosen branch → checkpoint and mark the
//! stage complete. Everything is written to the memory as it happens; a killed run
//! resumes after its last completed stage ([`resume`]).
//!
//! Faults never stop the run: an agent that gives no usable answer falls back (to the
//! parent's artefact, or a neutral default) and the fault is recorded; a reward that
//! fails mid-training stops its branch, which is marked failed and cannot win.

use crate::agents::{
    file_reviews, AgentError, AgentSettings, Agents, Answer, Call, GeneratedReward, ReviewDraft,
};
use crate::baselines;
use crate::context::*;
use crate::contexts::{load_frames, RunView};
use crate::driving_env::{outcome_name, DrivingEnv, FinishedEpisode, StepTimes};
use crate::glue::sim_catalogue;
use crate::memory::{ClipRecord, EpisodeSummary, Fault, Memory, MemoryError, RunId};
use crate::parse::{Curriculum, Reflection};
use crate::prompts::Prompts;
use crate::run_dir::RunDir;
use crate::train_config::{ControllerName, Method, Target, TrainConfig};
use crate::trial::{self, DecisionTimes, EvalTable, TrialEpisode};
use crate::vlm::Vlm;
use ogr_policy::{Algorithm, Learner, PolicyError, Ppo, VecEnv};
use ogr_sandbox::{Registry, ReviewStore, RewardProgram, ScriptSource};
use ogr_sim::env::Controller;
use ogr_sim::render::ClipRecorder;
use ogr_sim::{Env as SimEnv, EnvConfig, ACTION_DIMS, OBS_LEN};
use serde::Serialize;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The configuration is not usable.
    #[error("{0}")]
    Config(String),
    /// A file of the run could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What failed.
        message: String,
    },
    /// The memory store failed.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The registry does not load (a maintainer's edit broke it); the run can be
    /// resumed once it is fixed.
    #[error("registry: {0}")]
    Registry(String),
    /// The policy could not be created, copied, saved or loaded.
    #[error("policy: {0}")]
    Policy(String),
}

fn io(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Progress reports (the CLI draws bars from them; tests ignore them).
pub trait Observer: Sync {
    /// A stage starts.
    fn stage_started(&self, _stage: u32, _stages: u32, _branches: u32) {}
    /// A branch has trained `episodes` of `target` episodes.
    fn branch_progress(&self, _stage: u32, _branch: u32, _episodes: u32, _target: u32) {}
    /// A branch has finished (trained and tested, or failed).
    fn branch_finished(&self, _stage: u32, _branch: u32, _line: &str) {}
    /// A stage is complete.
    fn stage_finished(&self, _summary: &StageSummary) {}
    /// Something worth telling the user.
    fn note(&self, _message: &str) {}
}

/// An observer that reports nothing.
#[derive(Debug, Default)]
pub struct Quiet;
impl Observer for Quiet {}

/// What a run needs besides its configuration.
pub struct TrainOptions<'a> {
    /// The registry file, reloaded before every stage.
    pub registry_path: PathBuf,
    /// Where review requests are filed.
    pub reviews: ReviewStore,
    /// The VLM backend.
    pub vlm: &'a dyn Vlm,
    /// The prompt templates.
    pub prompts: &'a Prompts,
    /// Wait at a stage boundary while review requests are pending.
    pub pause_for_review: bool,
    /// How often to look at the review store while paused.
    pub review_poll: Duration,
    /// Progress reports.
    pub observer: &'a dyn Observer,
}

/// One branch of a finished stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BranchSummary {
    /// Branch index.
    pub branch: u32,
    /// Test metrics on its hardest task (None when it failed).
    pub test: Option<TaskMetrics>,
    /// Mean clip score.
    pub mean_score: Option<f64>,
    /// Why it failed, when it did.
    pub failure: Option<String>,
    /// Training episodes recorded.
    pub episodes: u32,
}

/// A finished stage, as the one-line summary and the report show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageSummary {
    /// Stage.
    pub stage: u32,
    /// The chosen branch (None when every branch failed).
    pub chosen: Option<u32>,
    /// How the choice was made.
    pub note: String,
    /// Every branch.
    pub branches: Vec<BranchSummary>,
    /// Review requests raised this stage: (variable, request id).
    pub reviews: Vec<(String, String)>,
    /// Faults recorded this stage.
    pub faults: usize,
    /// Wall time of the stage.
    pub seconds: f64,
}

impl StageSummary {
    /// One line: stage, chosen branch and its test figures.
    pub fn line(&self) -> String {
        let chosen = self
            .chosen
            .and_then(|c| self.branches.iter().find(|b| b.branch == c));
        match chosen {
            Some(b) => {
                let t = b.test.as_ref();
                format!(
                    "stage {}: chose branch {} — test on {}: SR {:.0}% CR {:.0}% TOR {:.0}%, score {} ({} failed, {} review request(s), {} fault(s), {:.1} s)",
                    self.stage,
                    b.branch,
                    t.map_or("-", |t| t.task.as_str()),
                    100.0 * t.map_or(0.0, |t| t.success_rate),
                    100.0 * t.map_or(0.0, |t| t.collision_rate),
                    100.0 * t.map_or(0.0, |t| t.timeout_rate),
                    b.mean_score.map_or("-".into(), |s| format!("{s:.1}")),
                    self.branches.iter().filter(|b| b.failure.is_some()).count(),
                    self.reviews.len(),
                    self.faults,
                    self.seconds
                )
            }
            None => format!(
                "stage {}: every branch failed; the previous policy is kept ({} fault(s))",
                self.stage, self.faults
            ),
        }
    }
}

/// Where the time of a run went, by phase (summed over threads, so it can exceed the
/// wall time on several cores).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Simulation steps of training, MPC included.
    pub simulation: Duration,
    /// Of which MPC solves.
    pub mpc: Duration,
    /// Frame filling and reward evaluation.
    pub reward: Duration,
    /// Policy inference during rollouts (the learners' `train` minus environment steps
    /// and updates; for DQN and SAC, whose updates are not timed apart, all of it).
    pub policy_inference: Duration,
    /// PPO updates (the epochs over each rollout).
    pub policy_updates: Duration,
    /// Agent calls.
    pub agents: Duration,
    /// In-training test episodes.
    pub testing: Duration,
    /// Replaying the clip episodes with rendering, writing GIFs and key frames.
    pub rendering: Duration,
    /// Environment steps of training.
    pub steps: u64,
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The run directory.
    pub dir: RunDir,
    /// Every stage run by this process.
    pub stages: Vec<StageSummary>,
    /// The final policy's evaluation table.
    pub final_eval: EvalTable,
    /// The untrained policy's evaluation table (same seeds).
    pub initial_eval: EvalTable,
    /// Time by phase.
    pub phases: PhaseTimes,
    /// Wall time of the run (this process).
    pub seconds: f64,
}

/// A seed for (stage, branch, item) derived from the master seed.
pub fn derive_seed(seed: u64, stage: u32, branch: u32, item: u32) -> u64 {
    let mut z = seed
        ^ (u64::from(stage) << 40)
        ^ (u64::from(branch) << 20)
        ^ u64::from(item)
        ^ 0x0C5A_11D0_0000_0000;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A fresh policy for `cfg` (seeded by the run seed).
pub fn new_policy(cfg: &TrainConfig) -> Result<Learner, TrainError> {
    let p = |e: PolicyError| TrainError::Policy(e.to_string());
    Ok(match cfg.algorithm {
        Algorithm::Ppo => Learner::Ppo(Box::new(
            Ppo::new(cfg.ppo.clone(), OBS_LEN, &ACTION_DIMS, cfg.seed).map_err(p)?,
        )),
        a => Learner::with_defaults(a, OBS_LEN, &ACTION_DIMS, cfg.seed).map_err(p)?,
    })
}

/// The simulator configuration of a run.
pub fn sim_config(cfg: &TrainConfig) -> EnvConfig {
    EnvConfig {
        controller: match cfg.controller {
            ControllerName::Mpc => Controller::Mpc,
            ControllerName::PurePursuit => Controller::PurePursuit,
        },
        ..EnvConfig::default()
    }
}

/// Starts a new run in `dir` (which must not hold a run yet).
pub fn start(
    dir: &Path,
    cfg: TrainConfig,
    opts: &TrainOptions<'_>,
) -> Result<RunOutcome, TrainError> {
    cfg.validate().map_err(TrainError::Config)?;
    let rd = RunDir::new(dir);
    if rd.config().exists() || rd.memory().exists() {
        return Err(TrainError::Config(format!(
            "{} already holds a run; resume it with --resume or choose another directory",
            dir.display()
        )));
    }
    // A registry that does not load stops the run before anything is written.
    Registry::load(&opts.registry_path, &sim_catalogue())
        .map_err(|e| TrainError::Registry(e.to_string()))?;
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let text = cfg.to_toml().map_err(TrainError::Config)?;
    std::fs::write(rd.config(), &text).map_err(|e| io(&rd.config(), e))?;
    let memory = Memory::open(&rd.memory())?;
    let run = memory.start_run(
        &dir.file_name()
            .map_or("run".into(), |n| n.to_string_lossy().to_string()),
        &cfg.scenario,
        cfg.seed,
        &text,
    )?;
    let policy = new_policy(&cfg)?;
    policy
        .save(&rd.initial_policy())
        .map_err(|e| TrainError::Policy(e.to_string()))?;
    Loop::new(rd, cfg, memory, run, opts)?.run(1, policy)
}

/// Reads a run directory's configuration.
pub fn read_config(dir: &Path) -> Result<TrainConfig, TrainError> {
    let path = RunDir::new(dir).config();
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
    TrainConfig::from_toml(&text, &path.display().to_string()).map_err(TrainError::Config)
}

/// The run of a run directory's memory (one run per directory).
pub fn the_run(memory: &Memory, dir: &Path) -> Result<RunId, TrainError> {
    memory
        .runs()?
        .last()
        .map(|r| r.0)
        .ok_or_else(|| TrainError::Config(format!("{} holds no run", dir.display())))
}

/// The policy a run ended a stage with: the chosen branch's checkpoint of the last
/// completed stage that chose one, or the initial policy.
pub fn best_policy_path(memory: &Memory, run: RunId, rd: &RunDir) -> Result<PathBuf, TrainError> {
    for s in memory.stage_statuses(run)?.iter().rev() {
        if let (Some(_), Some(b)) = (&s.completed, s.chosen_branch) {
            if let Some(p) = memory.policy_path(run, s.stage, b)? {
                return Ok(rd.root().join(p));
            }
        }
    }
    Ok(rd.initial_policy())
}

/// Continues the run in `dir` after its last completed stage; what a killed process
/// left of the stage in progress is discarded and that stage is run again.
pub fn resume(dir: &Path, opts: &TrainOptions<'_>) -> Result<RunOutcome, TrainError> {
    let cfg = read_config(dir)?;
    let rd = RunDir::new(dir);
    let memory = Memory::open(&rd.memory())?;
    let run = the_run(&memory, dir)?;
    let done = memory.last_completed_stage(run)?;
    let removed = memory.discard_stages_after(run, done)?;
    opts.observer.note(&format!(
        "resuming {} after stage {done} ({removed} episode(s) of the unfinished stage discarded)",
        dir.display()
    ));
    let path = best_policy_path(&memory, run, &rd)?;
    let policy = Learner::load(&path).map_err(|e| TrainError::Policy(e.to_string()))?;
    Loop::new(rd, cfg, memory, run, opts)?.run(done + 1, policy)
}

/// One branch's pair, ready to train.
struct BranchPlan {
    branch: u32,
    seed: u64,
    reward: Option<String>,
    curriculum: Curriculum,
    failure: Option<String>,
}

/// What a branch's worker returns.
struct BranchRun {
    branch: u32,
    policy: Option<Learner>,
    failure: Option<String>,
    episodes: u32,
    test: Vec<TrialEpisode>,
    test_task: String,
    clips: Vec<(TrialEpisode, PathBuf, Vec<PathBuf>)>,
    times: StepTimes,
    policy_time: Duration,
    update_time: Duration,
    agent_time: Duration,
    test_time: Duration,
    render_time: Duration,
}

struct Loop<'a> {
    rd: RunDir,
    cfg: TrainConfig,
    target: Target,
    memory: Memory,
    run: RunId,
    opts: &'a TrainOptions<'a>,
    agents: Agents<'a>,
    info: ScenarioInfo,
    phases: Mutex<PhaseTimes>,
}

impl<'a> Loop<'a> {
    fn new(
        rd: RunDir,
        cfg: TrainConfig,
        memory: Memory,
        run: RunId,
        opts: &'a TrainOptions<'a>,
    ) -> Result<Self, TrainError> {
        let target = cfg.target().map_err(TrainError::Config)?;
        let mut agents = Agents::new(opts.vlm, opts.prompts);
        agents.settings = AgentSettings {
            repair_rounds: cfg.repair_rounds,
            temperature: cfg.temperature,
            ..AgentSettings::default()
        };
        let info = target.info(cfg.task_text.as_deref());
        Ok(Loop {
            rd,
            cfg,
            target,
            memory,
            run,
            opts,
            agents,
            info,
            phases: Mutex::new(PhaseTimes::default()),
        })
    }

    fn phases(&self) -> std::sync::MutexGuard<'_, PhaseTimes> {
        self.phases.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn fault(
        &self,
        stage: u32,
        branch: Option<u32>,
        kind: &str,
        message: String,
    ) -> Result<(), TrainError> {
        self.opts.observer.note(&format!(
            "stage {stage}{}: {kind}: {message}",
            branch.map_or(String::new(), |b| format!(" branch {b}"))
        ));
        self.memory.record_fault(
            self.run,
            &Fault {
                stage,
                branch,
                kind: kind.into(),
                message,
            },
        )?;
        Ok(())
    }

    /// Records an answer's exchanges (with the parsed value) and returns the value; on
    /// an error records its exchanges and a fault, and returns None.
    fn settle<T: Serialize>(
        &self,
        stage: u32,
        branch: Option<u32>,
        result: Result<Answer<T>, AgentError>,
        fallback: &str,
    ) -> Result<Option<T>, TrainError> {
        match result {
            Ok(a) => {
                let parsed = serde_json::to_value(&a.value).ok();
                self.memory
                    .record_exchanges(self.run, &a.exchanges, parsed.as_ref())?;
                Ok(Some(a.value))
            }
            Err(e) => {
                self.memory.record_exchanges(self.run, &e.exchanges, None)?;
                self.fault(
                    stage,
                    branch,
                    &format!("{}-fallback", e.role.name()),
                    format!("{e}; {fallback}"),
                )?;
                Ok(None)
            }
        }
    }

    fn timed<T>(&self, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let out = f();
        self.phases().agents += t.elapsed();
        out
    }

    fn run(self, first: u32, mut best: Learner) -> Result<RunOutcome, TrainError> {
        let t0 = Instant::now();
        let stages = self.cfg.schedule.stages();
        let mut summaries = Vec::new();
        let initial = Learner::load(&self.rd.initial_policy())
            .map_err(|e| TrainError::Policy(e.to_string()))?;
        for stage in first..=stages {
            let (summary, chosen) = self.stage(stage, stages, &best, &initial)?;
            if let Some(p) = chosen {
                best = p;
            }
            self.opts.observer.stage_finished(&summary);
            summaries.push(summary);
            crate::report::write(&self.rd, &self.memory, self.run, None)
                .map_err(|e| io(&self.rd.report(), e))?;
            if stage < stages {
                self.wait_for_reviews()?;
            }
        }
        let mut sim = SimEnv::new(self.target.scenario, sim_config(&self.cfg))
            .map_err(|e| TrainError::Config(e.to_string()))?;
        let eval = |p: &mut Learner, sim: &mut SimEnv| {
            trial::evaluate(p, sim, &self.target, self.cfg.eval_episodes, self.cfg.seed)
                .map_err(TrainError::Policy)
        };
        let final_eval = eval(&mut best, &mut sim)?;
        let mut initial = Learner::load(&self.rd.initial_policy())
            .map_err(|e| TrainError::Policy(e.to_string()))?;
        let initial_eval = eval(&mut initial, &mut sim)?;
        crate::report::write(
            &self.rd,
            &self.memory,
            self.run,
            Some((&final_eval, &initial_eval)),
        )
        .map_err(|e| io(&self.rd.report(), e))?;
        let phases = *self.phases();
        Ok(RunOutcome {
            dir: self.rd.clone(),
            stages: summaries,
            final_eval,
            initial_eval,
            phases,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }

    fn wait_for_reviews(&self) -> Result<(), TrainError> {
        if !self.opts.pause_for_review {
            return Ok(());
        }
        let mut told = false;
        loop {
            let pending = self
                .opts
                .reviews
                .pending()
                .map_err(|e| TrainError::Config(e.to_string()))?;
            if pending.is_empty() {
                return Ok(());
            }
            if !told {
                let ids: Vec<&str> = pending.iter().map(|r| r.id.as_str()).collect();
                self.opts.observer.note(&format!(
                    "paused: {} review request(s) pending ({}); add the variable to the registry and run `ogr review accept ID`, or `ogr review reject ID --why …`",
                    pending.len(),
                    ids.join(", ")
                ));
                told = true;
            }
            std::thread::sleep(self.opts.review_poll);
        }
    }

    fn load_registry(&self) -> Result<Registry, TrainError> {
        Registry::load(&self.opts.registry_path, &sim_catalogue())
            .map_err(|e| TrainError::Registry(e.to_string()))
    }

    fn stage(
        &self,
        s: u32,
        stages: u32,
        best: &Learner,
        initial: &Learner,
    ) -> Result<(StageSummary, Option<Learner>), TrainError> {
        let t0 = Instant::now();
        let cfg = &self.cfg;
        self.opts.observer.stage_started(s, stages, cfg.branches);
        let registry = self.load_registry()?;
        let view = RunView::new(
            &self.memory,
            self.run,
            self.info.clone(),
            variables_of(&registry),
        );
        let plan = self.plan(s, &view)?;
        self.memory.record_plan(
            self.run,
            s,
            &plan.reward_objective,
            &plan.curriculum_objective,
        )?;
        let call = |branch: u32, item: u32| {
            let mut c = Call::text(s, branch, derive_seed(cfg.seed, s, branch, item));
            c.key.item = item;
            c
        };
        let method = cfg.method;
        let ra = if method.generates_rewards() {
            let a = self.timed(|| {
                view.reward_analyst(s, &plan.reward_objective)
                    .map(|ctx| self.agents.analyse_reward(&ctx, call(0, 1)))
            })?;
            self.settle(s, None, a, "the generators work from the objective alone")?
        } else {
            None
        };
        let analysis = ra.unwrap_or_else(|| RewardAnalysis {
            diagnosis: plan.reward_objective.clone(),
            terms: Vec::new(),
        });
        let ca = if method.generates_curricula() {
            let a = self.timed(|| {
                view.curriculum_analyst(s, &plan.curriculum_objective)
                    .map(|ctx| {
                        self.agents
                            .analyse_curriculum(&ctx, self.target.scenario, call(0, 2))
                    })
            })?;
            self.settle(s, None, a, "the curriculum is held")?
        } else {
            None
        };
        let canalysis = ca.unwrap_or_else(|| CurriculumAnalysis {
            assessment: "No analysis: hold the curriculum.".into(),
            verdict: Verdict::Hold,
            focus_tasks: Vec::new(),
        });
        let parent = view.parent(s)?;
        let mut plans = Vec::new();
        for b in 0..cfg.branches {
            plans.push(self.pair(
                s,
                b,
                &view,
                &registry,
                &analysis,
                &canalysis,
                parent.map(|p| (p.stage, p.branch)),
            )?);
        }
        // Train and test every branch on worker threads.
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<BranchRun>> = Mutex::new(Vec::new());
        let threads = cfg.worker_threads().min(plans.len()).max(1);
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(p) = plans.get(i) else { break };
                    let start = if method.restarts_each_stage() {
                        initial
                    } else {
                        best
                    };
                    let r = self.branch(s, p, &registry, start);
                    results.lock().unwrap_or_else(|e| e.into_inner()).push(r);
                });
            }
        });
        let mut runs = results.into_inner().unwrap_or_else(|e| e.into_inner());
        runs.sort_by_key(|r| r.branch);
        // Record tests, score clips, save policies.
        let mut summaries = Vec::new();
        let mut live = Vec::new();
        for r in &mut runs {
            {
                let mut ph = self.phases();
                ph.simulation += r.times.sim;
                ph.mpc += r.times.mpc;
                ph.reward += r.times.reward;
                ph.steps += r.times.steps;
                ph.policy_inference += r.policy_time.saturating_sub(r.update_time);
                ph.policy_updates += r.update_time;
                ph.agents += r.agent_time;
                ph.testing += r.test_time;
                ph.rendering += r.render_time;
            }
            let mut summary = BranchSummary {
                branch: r.branch,
                test: None,
                mean_score: None,
                failure: r.failure.clone(),
                episodes: r.episodes,
            };
            if let Some(why) = &r.failure {
                self.memory
                    .record_branch_failure(self.run, s, r.branch, why)?;
                self.fault(s, Some(r.branch), "branch-failed", why.clone())?;
            }
            if let (None, Some(policy)) = (&r.failure, &r.policy) {
                let metrics = trial::metrics(&r.test_task, &r.test);
                let mean_score = self.score_clips(s, r)?;
                self.memory
                    .record_evaluation(self.run, s, r.branch, &metrics, mean_score)?;
                let path = self.rd.policy(s, r.branch);
                policy
                    .save(&path)
                    .map_err(|e| TrainError::Policy(e.to_string()))?;
                let plan = &plans[r.branch as usize];
                self.memory.record_branch(
                    self.run,
                    s,
                    r.branch,
                    plan.seed,
                    parent.map(|p| (p.stage, p.branch)),
                    Some(&self.rd.relative(&path)),
                )?;
                summary.test = Some(metrics);
                summary.mean_score = mean_score;
                live.push(r.branch);
            }
            self.opts
                .observer
                .branch_finished(s, r.branch, &branch_line(&summary));
            summaries.push(summary);
        }
        let (chosen, note) = self.reflect(s, &view, &live, &summaries)?;
        if let Some(c) = chosen {
            self.memory.record_choice(self.run, s, c)?;
        }
        self.memory.record_choice_note(self.run, s, &note)?;
        let reviews: Vec<(String, String)> = self
            .memory
            .reviews(self.run)?
            .into_iter()
            .filter(|r| r.stage == s)
            .map(|r| (r.variable, r.request_id.unwrap_or_default()))
            .collect();
        let faults = self
            .memory
            .faults(self.run)?
            .iter()
            .filter(|f| f.stage == s)
            .count();
        self.memory.complete_stage(self.run, s)?;
        let policy = chosen.and_then(|c| {
            runs.iter_mut()
                .find(|r| r.branch == c)
                .and_then(|r| r.policy.take())
        });
        Ok((
            StageSummary {
                stage: s,
                chosen,
                note,
                branches: summaries,
                reviews,
                faults,
                seconds: t0.elapsed().as_secs_f64(),
            },
            policy,
        ))
    }

    fn plan(&self, s: u32, view: &RunView<'_>) -> Result<Plan, TrainError> {
        let previous = self
            .memory
            .stage_history(self.run)?
            .into_iter()
            .rev()
            .find(|h| h.stage < s && !h.reward_objective.is_empty())
            .map(|h| Plan {
                reward_objective: h.reward_objective,
                curriculum_objective: h.curriculum_objective,
            });
        if !self.cfg.method.orchestrates() {
            return Ok(baselines::fixed_plan());
        }
        if let (false, Some(p)) = (self.cfg.schedule.orchestrates_at(s), &previous) {
            return Ok(p.clone());
        }
        let frames = view.parent_frames(s, self.cfg.frames_per_clip * 2)?;
        let (images, missing) = load_frames(&frames);
        for m in missing {
            self.fault(s, None, "frame-missing", m)?;
        }
        let ctx = view.orchestrator(s)?;
        let mut call = Call::text(s, 0, derive_seed(self.cfg.seed, s, 0, 0));
        call.images = &images;
        let answer = self.timed(|| self.agents.orchestrate(&ctx, call));
        let fallback = previous.unwrap_or_else(baselines::fixed_plan);
        Ok(self
            .settle(s, None, answer, "the previous plan is kept")?
            .unwrap_or(fallback))
    }

    /// Generates one branch's reward and curriculum (with fallbacks) and records them.
    #[allow(clippy::too_many_arguments)]
    fn pair(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        registry: &Registry,
        analysis: &RewardAnalysis,
        canalysis: &CurriculumAnalysis,
        parent: Option<(u32, u32)>,
    ) -> Result<BranchPlan, TrainError> {
        let cfg = &self.cfg;
        let seed = derive_seed(cfg.seed, s, b, 100);
        let origin = format!("stage{s}-branch{b}.rhai");
        let (reward, failure) = if cfg.method.generates_rewards() {
            self.generate_reward(s, b, view, registry, analysis, parent)?
        } else {
            match script_reward(&origin, baselines::EXPERT_REWARD, registry, cfg) {
                Ok(r) => (Some(r), None),
                Err(e) => (
                    None,
                    Some(format!("the expert reward does not compile: {e}")),
                ),
            }
        };
        if let Some(r) = &reward {
            let path = self.rd.reward(s, b);
            write_file(&path, &r.script)?;
            self.memory.record_reward(self.run, s, b, r)?;
            self.file_reviews(s, b, &r.reviews, &path)?;
        }
        let curriculum = match cfg.method {
            m if m.generates_curricula() => self.generate_curriculum(s, b, view, canalysis)?,
            Method::CurriculumPpo => baselines::fixed_curriculum(&self.target.expert_curriculum()),
            _ => baselines::fixed_curriculum(&self.target.target_tasks()),
        };
        self.memory
            .record_curriculum(self.run, s, b, 0, &curriculum)?;
        write_json(&self.rd.curriculum(s, b, 0), &curriculum.tasks)?;
        self.memory
            .record_branch(self.run, s, b, seed, parent, None)?;
        Ok(BranchPlan {
            branch: b,
            seed,
            reward: reward.map(|r| r.script),
            curriculum,
            failure,
        })
    }

    /// The reward generator's script for a branch; on failure the parent's reward, or
    /// no reward and the reason (the branch then fails).
    fn generate_reward(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        registry: &Registry,
        analysis: &RewardAnalysis,
        parent: Option<(u32, u32)>,
    ) -> Result<(Option<GeneratedReward>, Option<String>), TrainError> {
        let cfg = &self.cfg;
        let mut call = Call::text(s, b, derive_seed(cfg.seed, s, b, 3));
        call.key.item = 3;
        let ctx = view.reward_generator(s, b, analysis)?;
        let generated = self.timed(|| {
            self.agents
                .generate_reward(&ctx, registry, &cfg.limits, call)
        });
        let e = match generated {
            Ok(a) => {
                self.memory.record_exchanges(self.run, &a.exchanges, None)?;
                return Ok((Some(a.value), None));
            }
            Err(e) => e,
        };
        self.memory.record_exchanges(self.run, &e.exchanges, None)?;
        let fallback = match parent {
            Some((ps, pb)) => self.memory.reward_script(self.run, ps, pb)?,
            None => None,
        };
        let Some(script) = fallback else {
            return Ok((None, Some(format!("no usable reward: {e}"))));
        };
        self.fault(
            s,
            Some(b),
            "reward-generator-fallback",
            format!("{e}; the parent's reward is reused"),
        )?;
        Ok(
            match script_reward(&format!("stage{s}-branch{b}.rhai"), &script, registry, cfg) {
                Ok(r) => (Some(r), None),
                Err(err) => (
                    None,
                    Some(format!(
                        "no usable reward: {e}; the parent's reward no longer compiles: {err}"
                    )),
                ),
            },
        )
    }

    /// The curriculum generator's curriculum for a branch; on failure the parent's (or
    /// the easiest task).
    fn generate_curriculum(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        canalysis: &CurriculumAnalysis,
    ) -> Result<Curriculum, TrainError> {
        let mut ccall = Call::text(s, b, derive_seed(self.cfg.seed, s, b, 4));
        ccall.key.item = 4;
        let cctx = view.curriculum_generator(s, b, canalysis)?;
        let c = self.timed(|| {
            self.agents
                .generate_curriculum(&cctx, self.target.scenario, ccall)
        });
        Ok(
            match self.settle(
                s,
                Some(b),
                c,
                "the parent's curriculum (or the easiest tasks) is used",
            )? {
                Some(c) => self.restrict(c),
                None => self.restrict(Curriculum {
                    tasks: cctx.previous_curriculum.clone(),
                }),
            },
        )
    }

    /// Files the variables a generated reward asked for as review requests. A variable
    /// that already has a pending request is not filed again (a maintainer answers each
    /// variable once); the branch's row points at the existing request.
    fn file_reviews(
        &self,
        s: u32,
        b: u32,
        drafts: &[ReviewDraft],
        script: &Path,
    ) -> Result<(), TrainError> {
        if drafts.is_empty() {
            return Ok(());
        }
        let store = &self.opts.reviews;
        let err =
            |e: ogr_sandbox::review::ReviewError| TrainError::Config(format!("review store: {e}"));
        let pending = store.pending().map_err(err)?;
        for d in drafts {
            let id = match pending.iter().find(|r| r.variable == d.variable) {
                Some(r) => r.id.clone(),
                None => {
                    let filed =
                        file_reviews(store, std::slice::from_ref(d), &self.rd.relative(script))
                            .map_err(err)?;
                    filed
                        .into_iter()
                        .next()
                        .map(|(r, _)| r.id)
                        .unwrap_or_default()
                }
            };
            self.memory.record_review(self.run, s, b, d, Some(&id))?;
        }
        Ok(())
    }

    /// Keeps the tasks of this run's target (renormalised); the easiest task when none
    /// is left.
    fn restrict(&self, c: Curriculum) -> Curriculum {
        let allowed: Vec<String> = self.target.tasks().iter().map(|t| t.to_string()).collect();
        let mut tasks: Vec<TaskWeight> = c
            .tasks
            .into_iter()
            .filter(|t| allowed.contains(&t.task) && t.weight > 0.0)
            .collect();
        let total: f64 = tasks.iter().map(|t| t.weight).sum();
        if tasks.is_empty() {
            tasks = vec![TaskWeight {
                task: allowed[0].clone(),
                weight: 1.0,
            }];
        } else {
            tasks.iter_mut().for_each(|t| t.weight /= total);
        }
        Curriculum { tasks }
    }

    /// Trains one branch from `best` and tests it (runs on a worker thread).
    fn branch(&self, s: u32, plan: &BranchPlan, registry: &Registry, best: &Learner) -> BranchRun {
        let mut out = BranchRun {
            branch: plan.branch,
            policy: None,
            failure: plan.failure.clone(),
            episodes: 0,
            test: Vec::new(),
            test_task: String::new(),
            clips: Vec::new(),
            times: StepTimes::default(),
            policy_time: Duration::ZERO,
            update_time: Duration::ZERO,
            agent_time: Duration::ZERO,
            test_time: Duration::ZERO,
            render_time: Duration::ZERO,
        };
        let Some(script) = &plan.reward else {
            self.opts
                .observer
                .branch_finished(s, plan.branch, "no reward");
            return out;
        };
        match self.train_branch(s, plan, script, registry, best, &mut out) {
            Ok(policy) => out.policy = Some(policy),
            Err(why) => out.failure = Some(why),
        }
        out
    }

    fn train_branch(
        &self,
        s: u32,
        plan: &BranchPlan,
        script: &str,
        registry: &Registry,
        best: &Learner,
        out: &mut BranchRun,
    ) -> Result<Learner, String> {
        let cfg = &self.cfg;
        let b = plan.branch;
        let src = ScriptSource::rhai(format!("stage{s}-branch{b}.rhai"), script.to_string());
        let mut envs = Vec::new();
        for _ in 0..cfg.envs_per_branch {
            let program =
                RewardProgram::compile(&src, registry, &cfg.limits).map_err(|e| e.to_string())?;
            let sim =
                SimEnv::new(self.target.scenario, sim_config(cfg)).map_err(|e| e.to_string())?;
            envs.push(
                DrivingEnv::new(sim, registry, program, plan.curriculum.clone())
                    .map_err(|e| e.to_string())?,
            );
        }
        let components: Vec<String> = envs[0].components().to_vec();
        let mut policy = best.try_clone().map_err(|e| e.to_string())?;
        policy.reseed(plan.seed);
        let mut envs = VecEnv::new(envs, plan.seed).map_err(|e| e.to_string())?;
        let rollout = (cfg.ppo.num_steps * cfg.envs_per_branch) as u64;
        let target = cfg.schedule.reward_every;
        let mut curriculum = plan.curriculum.clone();
        let mut seq = 0;
        let mut next_curriculum = cfg.schedule.curriculum_every;
        while out.episodes < target {
            let t = Instant::now();
            let mut update = 0.0;
            let trained = policy.train(&mut envs, rollout, &mut |p| {
                update += p
                    .stats
                    .iter()
                    .find(|(k, _)| *k == "update_seconds")
                    .map_or(0.0, |s| s.1);
                ControlFlow::Continue(())
            });
            let elapsed = t.elapsed();
            out.update_time += Duration::from_secs_f64(update);
            let mut finished: Vec<FinishedEpisode> = Vec::new();
            let mut env_time = Duration::ZERO;
            for e in envs.envs_mut() {
                finished.append(&mut e.drain_finished());
                let st = e.take_times();
                env_time += st.sim + st.reward;
                out.times.add(&st);
            }
            out.policy_time += elapsed.saturating_sub(env_time);
            let rows: Vec<EpisodeSummary> = finished
                .iter()
                .map(|f| {
                    out.episodes += 1;
                    EpisodeSummary {
                        stage: s,
                        branch: b,
                        episode: out.episodes,
                        task: f.task.to_string(),
                        outcome: outcome_name(f.outcome).into(),
                        ret: f.ret,
                        length: f.length,
                        components: components
                            .iter()
                            .cloned()
                            .zip(f.components.iter().copied())
                            .collect(),
                    }
                })
                .collect();
            self.memory
                .record_episodes(self.run, &rows)
                .map_err(|e| e.to_string())?;
            self.opts
                .observer
                .branch_progress(s, b, out.episodes.min(target), target);
            if let Err(e) = trained {
                let why = match envs.envs_mut().find_map(|e| e.failure().cloned()) {
                    Some(f) => format!("reward program failed: {f}"),
                    None => format!("training failed: {e}"),
                };
                return Err(why);
            }
            if cfg.method.generates_curricula()
                && out.episodes >= next_curriculum
                && out.episodes < target
            {
                next_curriculum += cfg.schedule.curriculum_every;
                seq += 1;
                let t = Instant::now();
                let regen = self.regenerate_curriculum(s, b, seq, &curriculum);
                out.agent_time += t.elapsed();
                if let Some(c) = regen.map_err(|e| e.to_string())? {
                    curriculum = c;
                    for e in envs.envs_mut() {
                        e.set_curriculum(curriculum.clone());
                    }
                }
            }
        }
        // In-training test: M greedy episodes on the hardest task, clips of N_S of them.
        let t = Instant::now();
        let task = curriculum
            .hardest()
            .or_else(|| self.target.tasks().first().copied())
            .ok_or("the target has no task")?;
        out.test_task = task.to_string();
        let mut sim =
            SimEnv::new(self.target.scenario, sim_config(cfg)).map_err(|e| e.to_string())?;
        let mut times = DecisionTimes::default();
        for i in 0..cfg.test_episodes {
            let seed = derive_seed(cfg.seed, s, b, 1000 + i);
            out.test.push(trial::play(
                &mut policy,
                &mut sim,
                task,
                seed,
                None,
                &mut times,
            )?);
        }
        out.test_time += t.elapsed();
        let t = Instant::now();
        let dir = self.rd.clips(s);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let clips = if cfg.method.uses_clips() {
            cfg.clips_per_branch as usize
        } else {
            0
        };
        for (k, i) in trial::pick_clips(&out.test, clips).into_iter().enumerate() {
            let ep = &out.test[i];
            let mut rec = ClipRecorder::new(cfg.clip_stride);
            let again = trial::play(
                &mut policy,
                &mut sim,
                ep.task,
                ep.seed,
                Some(&mut rec),
                &mut times,
            )?;
            let gif = dir.join(format!("branch{b}-clip{k}.gif"));
            rec.save_gif(&gif, (cfg.clip_stride * 10).min(u16::MAX as usize) as u16)
                .map_err(|e| e.to_string())?;
            let mut frames = Vec::new();
            for (j, f) in rec.key_frames(cfg.frames_per_clip).into_iter().enumerate() {
                let png = dir.join(format!("branch{b}-clip{k}-frame{j}.png"));
                f.save_png(&png).map_err(|e| e.to_string())?;
                frames.push(png);
            }
            let mut again = again;
            again.info.branch = b;
            out.clips.push((again, gif, frames));
        }
        out.render_time += t.elapsed();
        Ok(policy)
    }

    /// The curriculum of a branch regenerated mid-stage from its own recent episodes.
    fn regenerate_curriculum(
        &self,
        s: u32,
        b: u32,
        seq: u32,
        current: &Curriculum,
    ) -> Result<Option<Curriculum>, TrainError> {
        let cfg = &self.cfg;
        let metrics =
            self.memory
                .task_metrics(self.run, s, b, Some(cfg.schedule.curriculum_every))?;
        let actx = CurriculumAnalystContext {
            scenario: self.info.clone(),
            stage: s,
            objective: self
                .memory
                .stage_history(self.run)?
                .into_iter()
                .find(|h| h.stage == s)
                .map(|h| h.curriculum_objective)
                .unwrap_or_default(),
            metrics: metrics.clone(),
            previous_curriculum: current.tasks.clone(),
            dialogue: Vec::new(),
        };
        let item = 10 * seq;
        let mut call = Call::text(s, b, derive_seed(cfg.seed, s, b, item + 5));
        call.key.item = item + 5;
        let a = self
            .agents
            .analyse_curriculum(&actx, self.target.scenario, call);
        let Some(analysis) = self.settle(s, Some(b), a, "the curriculum is kept")? else {
            return Ok(None);
        };
        let gctx = CurriculumGeneratorContext {
            scenario: self.info.clone(),
            stage: s,
            analysis,
            metrics,
            previous_curriculum: current.tasks.clone(),
            dialogue: Vec::new(),
        };
        let mut call = Call::text(s, b, derive_seed(cfg.seed, s, b, item + 6));
        call.key.item = item + 6;
        let g = self
            .agents
            .generate_curriculum(&gctx, self.target.scenario, call);
        let Some(c) = self.settle(s, Some(b), g, "the curriculum is kept")? else {
            return Ok(None);
        };
        let c = self.restrict(c);
        self.memory.record_curriculum(self.run, s, b, seq, &c)?;
        write_json(&self.rd.curriculum(s, b, seq), &c.tasks)?;
        Ok(Some(c))
    }

    /// Records a branch's clips, scores each, and returns the mean score.
    fn score_clips(&self, s: u32, r: &BranchRun) -> Result<Option<f64>, TrainError> {
        let mut scores = Vec::new();
        for (k, (ep, gif, frames)) in r.clips.iter().enumerate() {
            let frame_paths: Vec<String> = frames.iter().map(|p| p.display().to_string()).collect();
            self.memory.record_clip(
                self.run,
                &ClipRecord {
                    stage: s,
                    branch: r.branch,
                    task: ep.task.to_string(),
                    outcome: outcome_name(ep.outcome).into(),
                    path: gif.display().to_string(),
                    frames: frame_paths.clone(),
                },
            )?;
            let (images, missing) = load_frames(&frame_paths);
            for m in missing {
                self.fault(s, Some(r.branch), "frame-missing", m)?;
            }
            let ctx = ScorerContext {
                scenario: self.info.clone(),
                stage: s,
                clip: ep.info.clone(),
            };
            let item = 200 + k as u32;
            let mut call = Call::text(s, r.branch, derive_seed(self.cfg.seed, s, r.branch, item));
            call.key.item = item;
            call.images = &images;
            let a = self.timed(|| self.agents.score(&ctx, call));
            if let Some(score) = self.settle(s, Some(r.branch), a, "the clip goes unscored")? {
                scores.push(score.score);
            }
        }
        Ok((!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64))
    }

    /// The reflection agent's choice among the live branches, or the fallback (best
    /// success rate, then lowest collision rate, then best score).
    fn reflect(
        &self,
        s: u32,
        view: &RunView<'_>,
        live: &[u32],
        summaries: &[BranchSummary],
    ) -> Result<(Option<u32>, String), TrainError> {
        if live.is_empty() {
            self.fault(
                s,
                None,
                "no-branch",
                "every branch failed; the previous policy is kept".into(),
            )?;
            return Ok((None, "every branch failed".into()));
        }
        let fixed = !self.cfg.method.generates_rewards();
        let ctx = view.reflector(s, live)?;
        let choice: Option<Reflection> = if fixed {
            None
        } else {
            let call = Call::text(s, 0, derive_seed(self.cfg.seed, s, 0, 300));
            let a = self.timed(|| self.agents.reflect(&ctx, call));
            self.settle(s, None, a, "the branch with the best success rate is kept")?
        };
        if let Some(r) = choice {
            if let Some(b) = ctx.branches.get(r.chosen as usize).map(|b| b.branch) {
                return Ok((Some(b), format!("reflection: {}", r.reasons.join(" "))));
            }
            self.fault(
                s,
                None,
                "reflection-invalid",
                format!(
                    "chosen index {} is not one of {} live branches",
                    r.chosen,
                    live.len()
                ),
            )?;
        }
        let best = summaries
            .iter()
            .filter(|b| live.contains(&b.branch))
            .max_by(|x, y| {
                let key = |b: &BranchSummary| {
                    let t = b.test.as_ref();
                    (
                        t.map_or(0.0, |t| t.success_rate),
                        -t.map_or(1.0, |t| t.collision_rate),
                        b.mean_score.unwrap_or(0.0),
                    )
                };
                let (a, b) = (key(x), key(y));
                a.0.total_cmp(&b.0)
                    .then(a.1.total_cmp(&b.1))
                    .then(a.2.total_cmp(&b.2))
                    .then(y.branch.cmp(&x.branch))
            })
            .map(|b| b.branch);
        let note = if fixed {
            "no reflection agent in this method: best test success rate"
        } else {
            "fallback: best test success rate"
        };
        Ok((best, note.into()))
    }
}

fn branch_line(b: &BranchSummary) -> String {
    match (&b.failure, &b.test) {
        (Some(f), _) => format!("failed: {f}"),
        (None, Some(t)) => format!(
            "{} episodes; test {}: SR {:.0}% CR {:.0}% TOR {:.0}%",
            b.episodes,
            t.task,
            100.0 * t.success_rate,
            100.0 * t.collision_rate,
            100.0 * t.timeout_rate
        ),
        (None, None) => "no test".into(),
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), TrainError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| io(d, e))?;
    }
    std::fs::write(path, text).map_err(|e| io(path, e))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| io(path, e))?;
    write_file(path, &text)
}

/// A script compiled against the registry, as the loop records rewards.
fn script_reward(
    origin: &str,
    script: &str,
    registry: &Registry,
    cfg: &TrainConfig,
) -> Result<GeneratedReward, ogr_sandbox::PrepareError> {
    let src = ScriptSource::rhai(origin, script);
    let p = RewardProgram::compile(&src, registry, &cfg.limits)?;
    Ok(GeneratedReward {
        hash: src.hash(),
        components: p.components().to_vec(),
        reads: p.reads().iter().map(|r| r.name.clone()).collect(),
        script: script.to_string(),
        origin: origin.to_string(),
        reviews: Vec::new(),
    })
}
