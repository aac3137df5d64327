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

use crate::baselines;
use crate::driving_env::{outcome_name, DrivingEnv, FinishedEpisode, StepTimes};
use crate::memory::{ClipRecord, EpisodeSummary, Fault, Memory, MemoryError, RunId};
use crate::run_dir::RunDir;
use crate::run_view::{load_frames, RunView};
use crate::train_config::{ControllerName, Method, Target, TrainConfig};
use crate::trial::{self, DecisionTimes, Driver, EvalTable, TrialEpisode};
use ogr_agents::agents::{
    file_reviews, AgentError, AgentSettings, Agents, Answer, Call, GeneratedReward, ReviewDraft,
};
use ogr_agents::context::*;
use ogr_agents::glue::sim_catalogue;
use ogr_agents::parse::Reflection;
use ogr_agents::prompts::Prompts;
use ogr_agents::tasks::{Curriculum, TaskMetrics, TaskWeight};
use ogr_agents::Vlm;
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

mod branch;
mod generation;
mod reflection;

use branch::{BranchPlan, BranchRun};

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
    /// Its target test pooled over the target's tasks (None without one).
    pub target: Option<TaskMetrics>,
    /// Mean clip score.
    pub mean_score: Option<f64>,
    /// Why it failed, when it did.
    pub failure: Option<String>,
    /// Training episodes recorded.
    pub episodes: u32,
}

/// Why a stage handed on the policy it started from (`keep_parent`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeptParent {
    /// The reflection's pick, which was not kept.
    pub instead_of: u32,
    /// The pick's target test, pooled over the target's tasks.
    pub pick: TaskMetrics,
    /// The same for the policy the stage started from.
    pub parent: TaskMetrics,
}

impl KeptParent {
    /// Whether `parent` beats `pick` on the target test: a higher success rate, or the
    /// same with fewer collisions.
    pub fn parent_wins(parent: &TaskMetrics, pick: &TaskMetrics) -> bool {
        parent.success_rate > pick.success_rate
            || (parent.success_rate == pick.success_rate
                && parent.collision_rate < pick.collision_rate)
    }
}

/// A finished stage, as the one-line summary and the report show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageSummary {
    /// Stage.
    pub stage: u32,
    /// The chosen branch (None when every branch failed or the parent was kept).
    pub chosen: Option<u32>,
    /// Set when the policy the stage started from was kept because it beat the
    /// reflection's pick on the target test.
    pub kept_parent: Option<KeptParent>,
    /// How the choice was made.
    pub note: String,
    /// Every branch.
    pub branches: Vec<BranchSummary>,
    /// Review requests raised this stage, each once: (variable, request id).
    pub reviews: Vec<(String, String)>,
    /// Faults recorded this stage.
    pub faults: usize,
    /// Wall time of the stage.
    pub seconds: f64,
}

impl StageSummary {
    /// The reflection's pick: the chosen branch, or the one the parent was kept over.
    pub fn pick(&self) -> Option<u32> {
        self.chosen
            .or(self.kept_parent.as_ref().map(|k| k.instead_of))
    }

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
            None => match &self.kept_parent {
                Some(k) => format!(
                    "stage {}: kept the policy it started from — target test SR {:.0}% CR {:.0}% against SR {:.0}% CR {:.0}% of branch {}, the reflection's pick ({} fault(s), {:.1} s)",
                    self.stage,
                    100.0 * k.parent.success_rate,
                    100.0 * k.parent.collision_rate,
                    100.0 * k.pick.success_rate,
                    100.0 * k.pick.collision_rate,
                    k.instead_of,
                    self.faults,
                    self.seconds
                ),
                None => format!(
                    "stage {}: every branch failed; the previous policy is kept ({} fault(s))",
                    self.stage, self.faults
                ),
            },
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

/// The branch slot of [`derive_seed`] that target-test seeds use: no branch has it, so
/// the target test's episodes depend on the stage only.
pub const TARGET_TEST_STREAM: u32 = u32::MAX;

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

    /// The call of (stage, branch, item): its key and its seed derived from the run's.
    fn call(&self, stage: u32, branch: u32, item: u32) -> Call<'static> {
        let mut c = Call::text(
            stage,
            branch,
            derive_seed(self.cfg.seed, stage, branch, item),
        );
        c.key.item = item;
        c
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
            crate::experiment::report::write(&self.rd, &self.memory, self.run, None)
                .map_err(|e| io(&self.rd.report(), e))?;
            if stage < stages {
                self.wait_for_reviews()?;
            }
        }
        let mut sim = SimEnv::new(self.target.scenario, sim_config(&self.cfg))
            .map_err(|e| TrainError::Config(e.to_string()))?;
        let eval = |p: &mut Learner, sim: &mut SimEnv| {
            trial::evaluate(
                &mut Driver::Policy(p),
                sim,
                &self.target,
                self.cfg.eval_episodes,
                self.cfg.seed,
                self.cfg.decision_interval,
            )
            .map_err(TrainError::Policy)
        };
        let final_eval = eval(&mut best, &mut sim)?;
        let mut initial = Learner::load(&self.rd.initial_policy())
            .map_err(|e| TrainError::Policy(e.to_string()))?;
        let initial_eval = eval(&mut initial, &mut sim)?;
        crate::experiment::report::write(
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
        let method = cfg.method;
        let ra = if method.generates_rewards() {
            let a = self.timed(|| {
                view.reward_analyst(s, &plan.reward_objective)
                    .map(|ctx| self.agents.analyse_reward(&ctx, self.call(s, 0, 1)))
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
                        self.agents.analyse_curriculum(
                            &ctx,
                            self.target.scenario,
                            self.call(s, 0, 2),
                        )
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
        let start = if method.restarts_each_stage() {
            initial
        } else {
            best
        };
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<BranchRun>> = Mutex::new(Vec::new());
        let threads = cfg.worker_threads().min(plans.len()).max(1);
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(p) = plans.get(i) else { break };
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
                target: None,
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
                if !r.target_test.is_empty() {
                    self.memory
                        .record_target_test(self.run, s, Some(r.branch), &r.target_test)?;
                }
                summary.test = Some(metrics);
                summary.target = TaskMetrics::pooled("target", &r.target_test);
                summary.mean_score = mean_score;
                live.push(r.branch);
            }
            self.opts
                .observer
                .branch_finished(s, r.branch, &branch_line(&summary));
            summaries.push(summary);
        }
        let (mut chosen, mut note) = self.reflect(s, &view, &live, &summaries)?;
        let kept_parent = self.keep_parent(s, start, chosen, &summaries)?;
        if let Some(k) = &kept_parent {
            note = format!(
                "{note} — but the policy the stage started from did better on the target test (SR {:.0}% CR {:.0}% against {:.0}% / {:.0}% over {} episodes), so it is kept",
                100.0 * k.parent.success_rate,
                100.0 * k.parent.collision_rate,
                100.0 * k.pick.success_rate,
                100.0 * k.pick.collision_rate,
                k.parent.episodes
            );
            chosen = None;
        }
        if let Some(c) = chosen {
            self.memory.record_choice(self.run, s, c)?;
        }
        self.memory.record_choice_note(self.run, s, &note)?;
        let mut reviews: Vec<(String, String)> = Vec::new();
        for r in self
            .memory
            .reviews(self.run)?
            .into_iter()
            .filter(|r| r.stage == s)
        {
            let entry = (r.variable, r.request_id.unwrap_or_default());
            if !reviews.contains(&entry) {
                reviews.push(entry);
            }
        }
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
                kept_parent,
                note,
                branches: summaries,
                reviews,
                faults,
                seconds: t0.elapsed().as_secs_f64(),
            },
            policy,
        ))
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
