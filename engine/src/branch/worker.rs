//! The branch worker: what a branch job runs, in the job's process, with no stage loop.
//! From the parent policy it trains on the branch's reward and curriculum (the
//! curriculum regenerated every `curriculum_every` episodes by the curriculum agents,
//! under the stage's plan), then plays the in-training test on its curriculum's
//! hardest task, the target test (the same episodes for every branch of the stage) and
//! the clips among the target test's episodes, failures first. Everything it
//! records goes to the job's own memory; the stage loop imports it.

use super::failure::{BranchFailure, FailureKind};
use super::inputs::BranchJob;
use crate::agent_calls::{self, CallLog};
use crate::bridge::Simulation;
use crate::driving_env::{DrivingEnv, FinishedEpisode, RewardFailure, StepTimes};
use crate::files::{write_json, FileError};
use crate::memory::{EpisodeSummary, MemoryError};
use crate::run_dir::RunDir;
use crate::scalars::{BranchLog, ScalarLogError, UpdateRecord};
use crate::seeds::{derive_seed, CallItem, TARGET_TEST_STREAM};
use crate::train_config::{ConfigError, Target, TrainConfig};
use crate::trial::{
    self, Capture, DecisionTimes, Driver, TargetTest, TrialEpisode, TrialError, TrialReward,
};
use ogr_agents::agents::Agents;
use ogr_agents::context::{CurriculumAnalystContext, CurriculumGeneratorContext, ScenarioInfo};
use ogr_agents::tasks::{Curriculum, Scope, TaskMetrics, TaskWeight};
use ogr_policy::{Learner, PolicyError, VecEnv};
use ogr_sandbox::{EvalError, PrepareError, Registry, RewardProgram};
use ogr_sim::render::ClipRecorder;
use ogr_sim::SimError;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Why a branch failed (its text is the branch's recorded failure).
#[derive(Debug, thiserror::Error)]
pub enum BranchError {
    /// The reward does not compile against the registry.
    #[error(transparent)]
    Reward(#[from] PrepareError),
    /// The training environment could not be built (the reward fails on a default frame).
    #[error(transparent)]
    Env(#[from] EvalError),
    /// The simulator could not be built, or a clip not written.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The policy could not be copied or its environments batched.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The memory store failed.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The reward program failed mid-training.
    #[error("reward program failed: {0}")]
    RewardFailed(RewardFailure),
    /// Training failed for another reason.
    #[error("training failed: {0}")]
    Training(#[source] PolicyError),
    /// The branch's scalar logs could not be written.
    #[error(transparent)]
    Log(#[from] ScalarLogError),
    /// A file of the branch could not be written.
    #[error(transparent)]
    File(#[from] FileError),
    /// Regenerating the curriculum failed.
    #[error(transparent)]
    Curriculum(Box<BranchError>),
    /// The curriculum and the target have no task to test on.
    #[error("the target has no task")]
    NoTask,
    /// A test episode could not be played.
    #[error(transparent)]
    Trial(#[from] TrialError),
    /// The clip directory could not be created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The directory.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
}

impl BranchError {
    /// The kind of failure this is for the branch's record: the reward's own
    /// (compiling, building its environments, failing mid-training), else training's.
    pub fn kind(&self) -> FailureKind {
        match self {
            Self::Reward(_) | Self::Env(_) | Self::RewardFailed(_) => FailureKind::Reward,
            Self::Curriculum(inner) => inner.kind(),
            _ => FailureKind::Training,
        }
    }
}

/// What a branch's job returns: its trained policy or its failure, its tests, clips
/// and where its time went.
pub struct BranchRun {
    /// The branch.
    pub branch: u32,
    /// Its trained policy (None when it failed).
    pub policy: Option<Learner>,
    /// Why it failed, if it did.
    pub failure: Option<BranchFailure>,
    /// Training episodes played.
    pub episodes: u32,
    /// The in-training test: greedy episodes on its curriculum's hardest task.
    pub test: Vec<TrialEpisode>,
    /// That task.
    pub test_task: Scope,
    /// The in-training test's mean return under the branch's reward (over the
    /// episodes on which the reward could be evaluated; 0 when none could).
    pub test_return: f64,
    /// The target test, one row per target task (empty without one).
    pub target_test: Vec<TaskMetrics>,
    /// The target test's episodes (the clips are chosen among them).
    pub target_episodes: Vec<TrialEpisode>,
    /// The clips: each episode replayed with the recorder, its GIF and key frames.
    pub clips: Vec<(TrialEpisode, PathBuf, Vec<PathBuf>)>,
    /// Simulation and reward time.
    pub times: StepTimes,
    /// Policy time (inference and updates).
    pub policy_time: Duration,
    /// Of which updates.
    pub update_time: Duration,
    /// Agent time (curriculum regenerations).
    pub agent_time: Duration,
    /// Test time.
    pub test_time: Duration,
    /// Clip rendering time.
    pub render_time: Duration,
}

impl BranchRun {
    /// A branch that has not trained (yet): nothing but `failure`, if any.
    pub fn untrained(branch: u32, failure: Option<BranchFailure>) -> BranchRun {
        BranchRun {
            branch,
            policy: None,
            failure,
            episodes: 0,
            test: Vec::new(),
            test_task: Scope::Untested,
            test_return: 0.0,
            target_test: Vec::new(),
            target_episodes: Vec::new(),
            clips: Vec::new(),
            times: StepTimes::default(),
            policy_time: Duration::ZERO,
            update_time: Duration::ZERO,
            agent_time: Duration::ZERO,
            test_time: Duration::ZERO,
            render_time: Duration::ZERO,
        }
    }
}

/// One branch's worker: the run's configuration, the job's memory and files, the
/// agents that regenerate its curriculum.
pub struct BranchWorker<'a> {
    cfg: &'a TrainConfig,
    target: Target,
    info: ScenarioInfo,
    rd: &'a RunDir,
    log: CallLog<'a>,
    agents: Agents<'a>,
}

impl<'a> BranchWorker<'a> {
    /// A worker writing its files under `rd` (the job's `out/`) and its records to
    /// `log`, calling the agents through `agents`.
    pub fn new(
        cfg: &'a TrainConfig,
        rd: &'a RunDir,
        log: CallLog<'a>,
        agents: Agents<'a>,
    ) -> Result<Self, ConfigError> {
        let target = cfg.target()?;
        let info = target.info(cfg.task_text.as_deref());
        Ok(BranchWorker {
            cfg,
            target,
            info,
            rd,
            log,
            agents,
        })
    }

    /// A simulator of the run's scenario and controller.
    fn sim(&self) -> Result<Simulation, SimError> {
        Simulation::new(
            self.cfg.simulator,
            self.target.scenario,
            self.cfg.sim_config(),
        )
    }

    /// Trains the branch of `job` from `parent` on `registry` and tests it; a failure
    /// (its reward, its training) is the run's `failure`.
    pub fn run(&self, job: &BranchJob, registry: &Registry, parent: &Learner) -> BranchRun {
        let mut out = BranchRun::untrained(job.branch, job.failure.clone());
        match self.train_branch(job, registry, parent, &mut out) {
            Ok(policy) => out.policy = Some(policy),
            Err(why) => out.failure = Some(BranchFailure::new(why.kind(), why.to_string())),
        }
        out
    }

    fn train_branch(
        &self,
        job: &BranchJob,
        registry: &Registry,
        best: &Learner,
        out: &mut BranchRun,
    ) -> Result<Learner, BranchError> {
        let cfg = self.cfg;
        let (s, b) = (job.stage, job.branch);
        let src = job
            .reward_language
            .source(&format!("stage{s}-branch{b}"), &job.reward);
        let mut envs = Vec::new();
        for _ in 0..cfg.envs_per_branch {
            let program = RewardProgram::compile(&src, registry, &cfg.limits)?;
            envs.push(
                DrivingEnv::new(self.sim()?, registry, program, job.curriculum.clone())?
                    .with_decision_interval(cfg.decision_interval),
            );
        }
        let components: Vec<String> = envs[0].components().to_vec();
        let mut policy = best.try_clone()?;
        policy.reseed(job.seed);
        let mut envs = VecEnv::new(envs, job.seed)?;
        let rollout = (cfg.ppo.num_steps * cfg.envs_per_branch) as u64;
        let target = cfg.schedule.reward_every;
        let mut curriculum = job.curriculum.clone();
        let mut seq = 0;
        let mut next_curriculum = cfg.schedule.curriculum_every;
        let mut log = BranchLog::create(&self.rd.logs(s, b), &components, policy.env_steps())?;
        while out.episodes < target {
            let t = Instant::now();
            let mut update = Duration::ZERO;
            let mut last = None;
            let trained = policy.train(&mut envs, rollout, &mut |p| {
                update += p.update_time;
                last = Some(UpdateRecord {
                    env_steps: p.env_steps,
                    stats: p.stats.to_vec(),
                });
                ControlFlow::Continue(())
            });
            let elapsed = t.elapsed();
            out.update_time += update;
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
                        outcome: f.outcome.name().into(),
                        ret: f.ret,
                        length: f.length,
                        components: f.components.clone(),
                    }
                })
                .collect();
            self.log.memory.record_episodes(self.log.run, &rows)?;
            if let Some(u) = &last {
                log.update(u, &rows)?;
            }
            self.log
                .observer
                .branch_progress(s, b, out.episodes.min(target), target);
            if let Err(e) = trained {
                return Err(match envs.envs_mut().find_map(|e| e.failure().cloned()) {
                    Some(f) => BranchError::RewardFailed(f),
                    None => BranchError::Training(e),
                });
            }
            if cfg.method.generates_curricula()
                && out.episodes >= next_curriculum
                && out.episodes < target
            {
                next_curriculum += cfg.schedule.curriculum_every;
                seq += 1;
                let t = Instant::now();
                let regen = self.regenerate_curriculum(job, seq, &curriculum);
                out.agent_time += t.elapsed();
                if let Some(c) = regen.map_err(|e| BranchError::Curriculum(Box::new(e)))? {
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
            .ok_or(BranchError::NoTask)?;
        out.test_task = Scope::Task(task);
        let mut sim = self.sim()?;
        let mut times = DecisionTimes::default();
        let mut scorer = TrialReward::new(
            registry,
            RewardProgram::compile(&src, registry, &cfg.limits)?,
        )?;
        let mut returns = Vec::new();
        for i in 0..cfg.test_episodes {
            let seed = derive_seed(cfg.seed, s, b, CallItem::TestEpisode(i));
            let (episode, ret) = scorer.play(
                &mut Driver::Policy(&mut policy),
                &mut sim,
                task,
                seed,
                cfg.decision_interval,
                &mut times,
            )?;
            out.test.push(episode);
            returns.push(ret);
        }
        out.test_return = trial::mean_return(&returns);
        let target = target_test(cfg, &self.target, s, &mut policy, &mut sim, &mut times)?;
        out.target_test = target.rows;
        out.target_episodes = target.episodes;
        out.test_time += t.elapsed();
        let t = Instant::now();
        let dir = self.rd.clips(s);
        std::fs::create_dir_all(&dir).map_err(|source| BranchError::Io {
            path: dir.clone(),
            source,
        })?;
        let clips = if cfg.method.uses_clips() {
            cfg.clips_per_branch as usize
        } else {
            0
        };
        // The clips represent the branch on the target test's episodes (the same seeds
        // for every branch of the stage), failures first; without a target test,
        // on its own test.
        let pool = if out.target_episodes.is_empty() {
            &out.test
        } else {
            &out.target_episodes
        };
        let picked: Vec<TrialEpisode> = trial::pick_clips(pool, clips)
            .into_iter()
            .map(|i| pool[i].clone())
            .collect();
        for (k, ep) in picked.iter().enumerate() {
            let mut rec = ClipRecorder::new(cfg.clip_stride);
            let again = trial::play(
                &mut Driver::Policy(&mut policy),
                &mut sim,
                ep.task,
                ep.seed,
                cfg.decision_interval,
                Some(Capture {
                    recorder: &mut rec,
                    key_frames: cfg.frames_per_clip,
                }),
                &mut times,
            )?;
            let gif = dir.join(format!("branch{b}-clip{k}.gif"));
            rec.save_gif(&gif, (cfg.clip_stride * 10).min(u16::MAX as usize) as u16)?;
            let mut frames = Vec::new();
            for (j, f) in rec.key_frames(cfg.frames_per_clip).into_iter().enumerate() {
                let png = dir.join(format!("branch{b}-clip{k}-frame{j}.png"));
                f.save_png(&png)?;
                frames.push(png);
            }
            let mut again = again;
            again.info.branch = b;
            write_behaviour(&gif, &again.info)?;
            out.clips.push((again, gif, frames));
        }
        out.render_time += t.elapsed();
        Ok(policy)
    }

    /// The curriculum of a branch regenerated mid-stage from its own recent episodes,
    /// under the stage's `plan`.
    fn regenerate_curriculum(
        &self,
        job: &BranchJob,
        seq: u32,
        current: &Curriculum,
    ) -> Result<Option<Curriculum>, BranchError> {
        let cfg = self.cfg;
        let (s, b, plan) = (job.stage, job.branch, &job.stage_plan);
        let metrics = self.log.memory.task_metrics(
            self.log.run,
            s,
            b,
            Some(cfg.schedule.curriculum_every),
        )?;
        let actx = CurriculumAnalystContext {
            scenario: self.info.clone(),
            stage: s,
            objective: plan.curriculum_objective.clone(),
            plan: plan.clone(),
            metrics: metrics.clone(),
            previous_curriculum: current.tasks.clone(),
            dialogue: Vec::new(),
        };
        let call = agent_calls::call(cfg.seed, s, b, CallItem::RegeneratedAnalysis(seq));
        let a = self
            .agents
            .analyse_curriculum(&actx, self.target.scenario, call);
        let Some(analysis) = self.log.settle(s, Some(b), a, "the curriculum is kept")? else {
            return Ok(None);
        };
        // The parent's target test: of the last earlier stage that chose a branch.
        let target = job.parent_target.clone();
        let gctx = CurriculumGeneratorContext {
            scenario: self.info.clone(),
            stage: s,
            analysis,
            plan: plan.clone(),
            metrics,
            target,
            previous_curriculum: current.tasks.clone(),
            dialogue: Vec::new(),
        };
        let call = agent_calls::call(cfg.seed, s, b, CallItem::RegeneratedCurriculum(seq));
        let g = self
            .agents
            .generate_curriculum(&gctx, self.target.scenario, call);
        let Some(c) = self.log.settle(s, Some(b), g, "the curriculum is kept")? else {
            return Ok(None);
        };
        let c = restrict(&self.target, c);
        self.log
            .memory
            .record_curriculum(self.log.run, s, b, seq, &c)?;
        write_json(&self.rd.curriculum(s, b, seq), &c.tasks)?;
        Ok(Some(c))
    }
}

/// The target test of stage `s` (see [`trial::target_test`]) of `policy`: the same
/// episodes for every branch of the stage and for the policy it started from.
pub fn target_test(
    cfg: &TrainConfig,
    target: &Target,
    s: u32,
    policy: &mut Learner,
    sim: &mut Simulation,
    times: &mut DecisionTimes,
) -> Result<TargetTest, TrialError> {
    if cfg.target_test_episodes == 0 {
        return Ok(TargetTest::default());
    }
    let tasks = target.test_tasks();
    trial::target_test(
        &mut Driver::Policy(policy),
        sim,
        &tasks,
        cfg.target_test_episodes,
        |i| {
            derive_seed(
                cfg.seed,
                s,
                TARGET_TEST_STREAM,
                CallItem::TargetTestEpisode(i),
            )
        },
        cfg.decision_interval,
        times,
    )
}

/// Keeps the tasks of `target` in `c` (renormalised); the easiest task when none
/// is left.
pub fn restrict(target: &Target, c: Curriculum) -> Curriculum {
    let allowed = target.tasks();
    let mut tasks: Vec<TaskWeight> = c
        .tasks
        .into_iter()
        .filter(|t| allowed.contains(&t.task) && t.weight > 0.0)
        .collect();
    let total: f64 = tasks.iter().map(|t| t.weight).sum();
    if tasks.is_empty() {
        tasks = vec![TaskWeight {
            task: allowed[0],
            weight: 1.0,
        }];
    } else {
        tasks.iter_mut().for_each(|t| t.weight /= total);
    }
    Curriculum { tasks }
}

/// The clip's summary numbers and behaviour summary beside its GIF (`….json`), where
/// the next stage's orchestrator and `report.md` read them.
fn write_behaviour(
    gif: &std::path::Path,
    info: &ogr_agents::context::ClipInfo,
) -> Result<(), BranchError> {
    let path = crate::run_view::clip_summary_path(gif);
    let text = serde_json::to_string_pretty(info).unwrap_or_default();
    std::fs::write(&path, text).map_err(|source| BranchError::Io { path, source })
}
