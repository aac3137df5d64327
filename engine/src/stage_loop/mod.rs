//! The OGR stage loop (paper section IV; ARCHITECTURE.md, "Data flow of one stage of
//! `ogr train`").
//!
//! Each stage: reload the registry → orchestrate (on the orchestrator's cadence) →
//! analyse reward and curriculum → generate N_G reward-curriculum pairs → train every
//! branch from the current best policy as jobs of the run's executor (curricula
//! regenerated every `curriculum_every` episodes) → test each branch on its hardest task and record clips
//! → score the clips → reflect and keep the chosen branch → checkpoint and mark the
//! stage complete. Everything is written to the memory as it happens; a killed run
//! resumes after its last completed stage ([`resume`]).
//!
//! Faults do not stop the run: an agent that gives no usable answer falls back (to the
//! parent's artefact, or a neutral default) and the fault is recorded; a reward that
//! fails mid-training stops its branch, which is marked failed and cannot win. A backend
//! that is gone does: it is checked before the first stage ([`Vlm::preflight`]), and
//! `vlm.stop_after_failures` unrecoverable errors in a row (bad key, unknown model,
//! spent quota, no server), a stage most of whose agent calls the backend did not
//! answer, and a stage whose every branch failed stop the run before the stage in
//! progress completes, so `--resume` runs that stage again.

use crate::agent_calls::{self, CallLog};
use crate::branch::JobError;
use crate::bridge::Simulation;
use crate::executor::Executor;
use crate::files::FileError;
use crate::memory::{Memory, MemoryError, RunId};
use crate::own_reward::{OwnReward, OwnRewardError};
use crate::report::{self, ReportError};
use crate::run_dir::RunDir;
use crate::run_view::RunView;
use crate::train_config::{ConfigError, Target, TrainConfig};
use crate::trial::{self, Driver, EvalTable, TrialError};
use ogr_agents::agents::{AgentError, Agents, Answer, Call};
use ogr_agents::context::{variables_of, ScenarioInfo};
use ogr_agents::glue::{RegistryLoadError, RegistrySource};
use ogr_agents::prompts::Prompts;
use ogr_agents::{ImageNeed, Vlm};
use ogr_policy::{Learner, PolicyError};
use ogr_sandbox::review::ReviewError;
use ogr_sandbox::{Registry, ReviewStore};
use ogr_sim::SimError;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod dispatch;
mod generation;
mod health;
pub use health::BackendFault;
mod reflection;

pub use crate::branch::job;
pub use crate::observer::{Observer, Quiet};
pub use crate::seeds::{derive_seed, CallItem, TARGET_TEST_STREAM};
pub use crate::summary::{AgentCallTally, BranchSummary, KeptParent, PhaseTimes, StageSummary};

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The configuration is not usable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A new run was asked for in a directory that holds one.
    #[error("{} already holds a run; resume it with --resume or choose another directory", .0.display())]
    Occupied(PathBuf),
    /// Another process writes the run directory.
    #[error(transparent)]
    Locked(#[from] crate::run_dir::LockError),
    /// A run directory without a run in its memory.
    #[error("{} holds no run", .0.display())]
    NoRun(PathBuf),
    /// A directory without a memory: not a run directory.
    #[error("{} holds no memory.sqlite: not a run directory", .0.display())]
    NotARun(PathBuf),
    /// A file of the run could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The memory store failed.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The registry does not load (a maintainer's edit broke it, or a named file is
    /// missing); the run can be resumed once it is fixed.
    #[error("registry: {0}")]
    Registry(#[from] RegistryLoadError),
    /// The policy could not be created, copied, saved or loaded.
    #[error("policy: {0}")]
    Policy(#[from] PolicyError),
    /// The simulator could not be built for the run's scenario.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The registry's derived variables fail on a recorded reference episode, so no
    /// reward can be checked on its frames.
    #[error("the registry fails on a reference episode: {0}")]
    Reference(#[from] ogr_sandbox::EvalError),
    /// The user's reward file cannot train the run (`ogr train --reward`).
    #[error(transparent)]
    OwnReward(#[from] OwnRewardError),
    /// A test or evaluation episode could not be played.
    #[error("trial: {0}")]
    Trial(#[from] TrialError),
    /// A branch job's files could not be written or imported.
    #[error(transparent)]
    Job(#[from] JobError),
    /// The review store could not be read or written.
    #[error("review store: {0}")]
    Review(#[from] ReviewError),
    /// `report.md` could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The VLM backend did not answer the check before the first stage.
    #[error("the VLM backend {backend} does not answer: {error}\n(nothing was trained; check the server with `ogr vlm check`)")]
    BackendCheck {
        /// The backend's name (`openai:<model>`).
        backend: String,
        /// The server's words.
        error: ogr_agents::VlmError,
    },
    /// The VLM backend failed too many calls in a row for good; the stage was not
    /// completed.
    #[error("stage {stage}: the VLM backend {backend} failed {failures} calls in a row with errors retrying cannot fix; last: {last}\nThe run stops here (stage {stage} is not complete); fix the backend (`ogr vlm check`), then continue with `ogr train --resume`.")]
    BackendGone {
        /// The stage in progress.
        stage: u32,
        /// The backend's name.
        backend: String,
        /// Failures in a row.
        failures: u32,
        /// The last error.
        #[source]
        last: BackendFault,
    },
    /// Most of a stage's agent calls got no answer from the backend (every call
    /// retried to exhaustion: a dead proxy, a server that keeps failing); the stage was
    /// not completed.
    #[error("stage {stage}: the VLM backend {backend} gave no answer to {failed} of the stage's {calls} agent calls (last: {last})\nThe run stops here: a stage run on fallbacks trains nothing the agents designed (stage {stage} is not complete); fix the backend (`ogr vlm check`), then continue with `ogr train --resume`.")]
    BackendFailing {
        /// The stage in progress.
        stage: u32,
        /// The backend's name (`openai:<model>`).
        backend: String,
        /// Calls without an answer.
        failed: u32,
        /// The stage's agent calls so far.
        calls: u32,
        /// The last error.
        #[source]
        last: BackendFault,
    },
    /// Every branch of a stage failed: the stage trained nothing; it was not
    /// completed.
    #[error("stage {stage}: every branch failed, so nothing was trained (backend {backend}):\n{reasons}\nThe run stops here (stage {stage} is not complete); fix the cause, then continue with `ogr train --resume`.")]
    NoBranchTrained {
        /// The stage.
        stage: u32,
        /// The backend's name.
        backend: String,
        /// Each branch's failure, one line each.
        reasons: String,
    },
}

fn io(path: &Path, source: std::io::Error) -> TrainError {
    crate::files::io(path, source).into()
}

impl From<FileError> for TrainError {
    fn from(e: FileError) -> Self {
        TrainError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

/// What a run needs besides its configuration.
pub struct TrainOptions<'a> {
    /// Where the registry comes from; a file is reloaded before every stage.
    pub registry: RegistrySource,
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
    /// Who runs the branch jobs (`executor::Local` on this machine's threads, or
    /// `executor::Ray`).
    pub executor: &'a dyn Executor,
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

/// Checks that the backend answers (with an image when the run's scorer will be sent
/// clips) before anything is written or trained.
/// The probe is the run's largest image request (the orchestrator's two clips of
/// frames, else one clip's, at the rendered size); what the server does not take of it
/// is said, and the run's requests are cut to fit.
fn preflight(cfg: &TrainConfig, opts: &TrainOptions<'_>) -> Result<(), TrainError> {
    let images = (cfg.method.uses_clips() && cfg.clips_per_branch > 0).then(|| ImageNeed {
        count: cfg.frames_per_clip * if cfg.method.orchestrates() { 2 } else { 1 },
        width: ogr_sim::render::WIDTH as u32,
        height: ogr_sim::render::HEIGHT as u32,
    });
    let warnings = opts
        .vlm
        .preflight(images)
        .map_err(|error| TrainError::BackendCheck {
            backend: opts.vlm.name(),
            error,
        })?;
    for w in warnings {
        opts.observer.note(&format!("warning: {w}"));
    }
    // An outside simulator that does not start stops the run before anything is
    // written (its adapter is then kept for the first environment).
    if !cfg.simulator.is_own() {
        let target = cfg.target()?;
        Simulation::new(cfg.simulator, target.scenario, cfg.sim_config())?;
    }
    Ok(())
}

/// Starts a new run in `dir` (which must not hold a run yet).
pub fn start(
    dir: &Path,
    cfg: TrainConfig,
    opts: &TrainOptions<'_>,
) -> Result<RunOutcome, TrainError> {
    cfg.validate()?;
    let rd = RunDir::new(dir);
    // A live run in `dir` is refused with its writer's PID before anything is read.
    let held = dir.is_dir().then(|| rd.lock()).transpose()?;
    let occupied = || rd.config().exists() || rd.memory().exists();
    if occupied() {
        return Err(TrainError::Occupied(dir.to_path_buf()));
    }
    // A registry that does not load, or a backend that does not answer, stops the run
    // before anything is written; the configuration records which registry it started
    // with.
    let (registry, record) = opts.registry.load_recorded()?;
    let registry = match cfg.simulator.is_own() {
        true => registry,
        false => crate::bridge::catalogue::registry_for(cfg.simulator, &registry).0,
    };
    // The user's reward file is checked and audited before anything is trained.
    let own = cfg
        .reward_file
        .as_ref()
        .map(|r| OwnReward::read(Path::new(&r.source)));
    let own = own.transpose()?;
    if let Some(o) = &own {
        o.check(&registry, &cfg)?;
    }
    preflight(&cfg, opts)?;
    let cfg = TrainConfig {
        registry: Some(record),
        reward_file: own.as_ref().map(OwnReward::record),
        ..cfg
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let _lock = match held {
        Some(lock) => lock,
        None => rd.lock()?,
    };
    if occupied() {
        return Err(TrainError::Occupied(dir.to_path_buf()));
    }
    if let Some(o) = &own {
        o.keep(&rd)?;
    }
    let text = cfg.to_toml()?;
    std::fs::write(rd.config(), &text).map_err(|e| io(&rd.config(), e))?;
    let memory = Memory::open(&rd.memory())?;
    let run = memory.start_run(
        &dir.file_name()
            .map_or("run".into(), |n| n.to_string_lossy().to_string()),
        &cfg.scenario,
        cfg.seed,
        &text,
    )?;
    let policy = cfg.new_policy()?;
    policy.save(&rd.initial_policy())?;
    Loop::new(rd, cfg, memory, run, opts)?.run(1, policy)
}

/// Reads a run directory's configuration.
pub fn read_config(dir: &Path) -> Result<TrainConfig, TrainError> {
    let path = RunDir::new(dir).config();
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
    Ok(TrainConfig::from_toml(&text, &path.display().to_string())?)
}

/// The run of a run directory's memory (one run per directory).
pub fn the_run(memory: &Memory, dir: &Path) -> Result<RunId, TrainError> {
    memory
        .runs()?
        .last()
        .map(|r| r.0)
        .ok_or_else(|| TrainError::NoRun(dir.to_path_buf()))
}

/// The policy a run ended a stage with: the chosen branch's checkpoint of the last
/// completed stage that chose one, or the initial policy.
pub fn best_policy_path(memory: &Memory, run: RunId, rd: &RunDir) -> Result<PathBuf, TrainError> {
    Ok(rd.best_policy(memory, run)?)
}

/// Continues the run in `dir` after its last completed stage; what a killed process
/// left of the stage in progress is discarded and that stage is run again.
pub fn resume(dir: &Path, opts: &TrainOptions<'_>) -> Result<RunOutcome, TrainError> {
    let rd = RunDir::new(dir);
    let cfg = read_config(dir)?;
    // Held until the run returns; refused at once while another process writes it.
    let _lock = rd.lock()?;
    preflight(&cfg, opts)?;
    // A registry that does not load stops the resume before anything is discarded;
    // one other than the last stage's is said by the stage that reads it.
    opts.registry.load_recorded()?;
    let memory = Memory::open(&rd.memory())?;
    let run = the_run(&memory, dir)?;
    let done = memory.last_completed_stage(run)?;
    let removed = memory.discard_stages_after(run, done)?;
    opts.observer.note(&format!(
        "resuming {} after stage {done} ({removed} episode(s) of the unfinished stage discarded)",
        dir.display()
    ));
    let path = best_policy_path(&memory, run, &rd)?;
    let policy = Learner::load(&path)?;
    Loop::new(rd, cfg, memory, run, opts)?.run(done + 1, policy)
}

/// One run of the loop: its configuration, memory and agents.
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
    health: health::Health,
    /// The user's reward file, trained on instead of generated rewards.
    own_reward: Option<OwnReward>,
}

impl<'a> Loop<'a> {
    fn new(
        rd: RunDir,
        cfg: TrainConfig,
        memory: Memory,
        run: RunId,
        opts: &'a TrainOptions<'a>,
    ) -> Result<Self, TrainError> {
        let target = cfg.target()?;
        let agents = agent_calls::agents(&cfg, opts.vlm, opts.prompts);
        let info = target.info(cfg.task_text.as_deref());
        let own_reward = cfg.reward_file.as_ref();
        let own_reward = own_reward.map(|r| OwnReward::kept(&rd, r)).transpose()?;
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
            health: health::Health::default(),
            own_reward,
        })
    }

    fn phases(&self) -> std::sync::MutexGuard<'_, PhaseTimes> {
        self.phases.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Where this run's agent calls and faults are recorded.
    fn log(&self) -> CallLog<'_> {
        CallLog {
            memory: &self.memory,
            run: self.run,
            observer: self.opts.observer,
            vlm: self.opts.vlm,
        }
    }

    fn fault(
        &self,
        stage: u32,
        branch: Option<u32>,
        kind: &str,
        message: String,
    ) -> Result<(), TrainError> {
        Ok(self.log().fault(stage, branch, kind, message)?)
    }

    /// Records an answer (see [`CallLog::settle`]), counting its backend error toward
    /// the run's health.
    fn settle<T: Serialize>(
        &self,
        stage: u32,
        branch: Option<u32>,
        result: Result<Answer<T>, AgentError>,
        fallback: &str,
    ) -> Result<Option<T>, TrainError> {
        self.health.observe(result.as_ref().err());
        Ok(self.log().settle(stage, branch, result, fallback)?)
    }

    /// The seed of (stage, branch, item), derived from the run's.
    fn seed(&self, stage: u32, branch: u32, item: CallItem) -> u64 {
        derive_seed(self.cfg.seed, stage, branch, item)
    }

    /// The call of (stage, branch, item): its key and its seed (an HTTP backend sends
    /// it folded into 0..2^31−1, `Sampling::wire_seed`).
    fn call(&self, stage: u32, branch: u32, item: CallItem) -> Call<'static> {
        agent_calls::call(self.cfg.seed, stage, branch, item)
    }

    fn timed<T>(&self, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let out = f();
        self.phases().agents += t.elapsed();
        out
    }

    /// A simulator of the run's scenario and controller.
    fn sim(&self) -> Result<Simulation, SimError> {
        Simulation::new(
            self.cfg.simulator,
            self.target.scenario,
            self.cfg.sim_config(),
        )
    }

    /// Stops the run when the backend has failed `vlm.stop_after_failures` calls in a
    /// row for good (stage `s` is left incomplete, for `--resume`).
    /// Also stops it when most of the stage's agent calls got no answer.
    fn check_backend(&self, s: u32) -> Result<(), TrainError> {
        // What the backend changed mid-stage (fewer, smaller or no frames) is said.
        for w in self.opts.vlm.take_warnings() {
            self.opts.observer.note(&format!("warning: {w}"));
            self.fault(s, None, "vlm-images", w)?;
        }
        if let Some((failures, last)) = self.health.gone(self.cfg.vlm.stop_after_failures) {
            return Err(TrainError::BackendGone {
                stage: s,
                backend: self.opts.vlm.name(),
                failures,
                last,
            });
        }
        match self.health.mostly_unanswered() {
            Some((failed, calls, last)) => Err(TrainError::BackendFailing {
                stage: s,
                backend: self.opts.vlm.name(),
                failed,
                calls,
                last,
            }),
            None => Ok(()),
        }
    }

    /// Stops the run when every branch of stage `s` failed (the stage is left
    /// incomplete, for `--resume`).
    fn check_trained(&self, s: u32, branches: &[BranchSummary]) -> Result<(), TrainError> {
        if branches.iter().any(|b| b.test.is_some()) {
            return Ok(());
        }
        let reasons: Vec<String> = branches
            .iter()
            .map(|b| {
                format!(
                    "  branch {}: {}",
                    b.branch,
                    b.failure.as_ref().map_or("no test", |f| f.message.as_str())
                )
            })
            .collect();
        self.fault(
            s,
            None,
            "no-branch",
            "every branch failed; the run stops".into(),
        )?;
        Err(TrainError::NoBranchTrained {
            stage: s,
            backend: self.opts.vlm.name(),
            reasons: reasons.join("\n"),
        })
    }

    fn run(self, first: u32, mut best: Learner) -> Result<RunOutcome, TrainError> {
        let t0 = Instant::now();
        let stages = self.cfg.schedule.stages();
        let mut summaries = Vec::new();
        let initial = Learner::load(&self.rd.initial_policy())?;
        for stage in first..=stages {
            let (summary, chosen) = self.stage(stage, stages, &best, &initial)?;
            if let Some(p) = chosen {
                best = p;
            }
            self.opts.observer.stage_finished(&summary);
            summaries.push(summary);
            report::write(&self.rd, &self.memory, self.run, None)?;
            if stage < stages {
                self.wait_for_reviews()?;
            }
        }
        // The final and the untrained policy are evaluated side by side, each on its own
        // simulator (an outside one is a process of its own): the same seeded episodes
        // as one after the other, in the wall time of the longer of the two (the
        // untrained policy's, whose episodes mostly run to the time limit).
        let (target, cfg) = (&self.target, &self.cfg);
        let eval = |mut p: Learner, mut sim: Simulation| {
            trial::evaluate(
                &mut Driver::Policy(&mut p),
                &mut sim,
                target,
                cfg.eval_episodes,
                cfg.seed,
                cfg.decision_interval,
            )
        };
        let initial = Learner::load(&self.rd.initial_policy())?;
        let (final_sim, initial_sim) = (self.sim()?, self.sim()?);
        let (final_eval, initial_eval) = std::thread::scope(|scope| {
            let untrained = scope.spawn(|| eval(initial, initial_sim));
            let final_eval = eval(best, final_sim);
            let untrained = untrained
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p));
            (final_eval, untrained)
        });
        let (final_eval, initial_eval) = (final_eval?, initial_eval?);
        let checkpoint = self
            .rd
            .relative(&self.rd.best_policy(&self.memory, self.run)?);
        let untrained = self.rd.relative(&self.rd.initial_policy());
        self.memory.record_final_evaluation(
            self.run,
            &[
                ("final", &checkpoint, &final_eval.rows),
                ("untrained", &untrained, &initial_eval.rows),
            ],
        )?;
        report::write(
            &self.rd,
            &self.memory,
            self.run,
            Some((&final_eval, &initial_eval)),
        )?;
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
            let pending = self.opts.reviews.pending()?;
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

    /// The registry stage `s` reads, recorded with the stage; a registry other than
    /// the one the stage before read (or the run started with) is said, so that every
    /// switch of a run shows, in the memory (`stages.registry_*`), `report.md` and
    /// the terminal.
    fn load_registry(&self, s: u32) -> Result<Registry, TrainError> {
        let (registry, record) = self.opts.registry.load_recorded()?;
        let before = self
            .memory
            .stage_registries(self.run)?
            .into_iter()
            .rfind(|(stage, _)| *stage < s)
            .map(|(_, r)| r)
            .or_else(|| self.cfg.registry.clone());
        if let Some(b) = before.filter(|b| *b != record) {
            self.opts.observer.note(&format!(
                "stage {s} reads the registry {} (sha256 {}); before it: {} (sha256 {})",
                record.source,
                short(&record.sha256),
                b.source,
                short(&b.sha256)
            ));
        }
        self.memory.record_stage_registry(self.run, s, &record)?;
        Ok(self.for_simulator(registry))
    }

    /// `registry` without the variables the run's simulator cannot fill (said once per
    /// stage): a reward that reads one is a review request, as for any missing variable.
    fn for_simulator(&self, registry: Registry) -> Registry {
        if self.cfg.simulator.is_own() {
            return registry;
        }
        let (kept, dropped) = crate::bridge::catalogue::registry_for(self.cfg.simulator, &registry);
        if !dropped.is_empty() {
            self.opts.observer.note(&format!(
                "{} cannot fill the registry variables {} (`ogr registry signals --simulator {}`): \
                 a reward reading them is a review request",
                self.cfg.simulator,
                dropped.join(", "),
                self.cfg.simulator
            ));
        }
        kept
    }

    /// One stage, phase by phase; returns its summary and the chosen branch's policy.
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
        self.health.begin_stage();
        // 1. Reload the registry: a maintainer may have added variables since the last
        //    stage.
        let registry = self.load_registry(s)?;
        let view = RunView::new(
            &self.memory,
            self.run,
            self.info.clone(),
            variables_of(&registry),
        );
        // 2. Analyse: the plan, then the reward and curriculum analyses of the parent.
        let plan = self.plan(s, &view)?;
        self.memory.record_plan(
            self.run,
            s,
            &plan.reward_objective,
            &plan.curriculum_objective,
        )?;
        let analyses = self.analyse(s, &view, plan)?;
        // 3. Pair: N_G reward-curriculum pairs, each branch starting from the parent.
        let parent = view.parent(s)?;
        let plans = (0..cfg.branches)
            .map(|b| self.pair(s, b, &view, &registry, &analyses, parent))
            .collect::<Result<Vec<_>, _>>()?;
        self.check_backend(s)?;
        // 4. Train and test every branch as a job of the executor, from the best policy
        //    (or the untrained one, for a method that restarts every stage).
        let start = if cfg.method.restarts_each_stage() {
            initial
        } else {
            best
        };
        let mut runs = self.train(s, &plans, start)?;
        // 5. Record each branch: its test, scored clips and checkpoint, or its failure.
        let summaries = self.record(s, &mut runs, &plans, parent)?;
        self.check_backend(s)?;
        self.check_trained(s, &summaries)?;
        // 6. Choose the branch that seeds the next stage (or keep the parent).
        let (chosen, kept_parent, note) = self.choose(s, &view, start, &summaries, &runs)?;
        self.rd.mark_chosen_logs(s, chosen)?;
        self.check_backend(s)?;
        // 7. Close the stage: what it raised, and its completion.
        let reviews = self.stage_reviews(s)?;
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
        let usage =
            crate::vlm_usage::stage_total(&crate::vlm_usage::usage(&self.memory, self.run)?, s);
        let agent_calls = AgentCallTally {
            repaired: usage.repairs,
            fallbacks: usage.fallbacks,
        };
        Ok((
            StageSummary {
                stage: s,
                chosen,
                kept_parent,
                note,
                branches: summaries,
                reviews,
                faults,
                agent_calls: Some(agent_calls),
                seconds: t0.elapsed().as_secs_f64(),
            },
            policy,
        ))
    }

    /// The review requests raised in stage `s`, each once: (variable, request id).
    fn stage_reviews(&self, s: u32) -> Result<Vec<(String, String)>, TrainError> {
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
        Ok(reviews)
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), TrainError> {
    Ok(crate::files::write_file(path, text)?)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    Ok(crate::files::write_json(path, value)?)
}

/// The first 12 hex digits of a SHA-256, enough to tell registries apart in a line.
fn short(sha256: &str) -> &str {
    &sha256[..sha256.len().min(12)]
}
