//! The branches: each is written as a job and run by the run's executor ([`super::job`],
//! `crate::executor`); in the job's process it trains from the parent policy on its
//! reward and curriculum, then plays the in-training test, the target test and its
//! clips.

use super::job::{self, BranchJob};
use super::{derive_seed, CallItem, Loop, TrainError, TARGET_TEST_STREAM};
use crate::driving_env::{outcome_name, DrivingEnv, FinishedEpisode, RewardFailure, StepTimes};
use crate::executor::InProcess;
use crate::memory::{EpisodeSummary, MemoryError};
use crate::scalars::{BranchLog, ScalarLogError, UpdateRecord};
use crate::trial::{self, Capture, DecisionTimes, Driver, TargetTest, TrialEpisode, TrialError};
use ogr_agents::context::Plan;
use ogr_agents::tasks::{Curriculum, TaskMetrics};
use ogr_policy::{Learner, PolicyError, VecEnv};
use ogr_sandbox::{EvalError, PrepareError, Registry, RewardProgram, ScriptSource};
use ogr_sim::render::ClipRecorder;
use ogr_sim::{Env as SimEnv, SimError};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Why a branch failed (its text is the branch's recorded failure).
#[derive(Debug, thiserror::Error)]
pub(super) enum BranchError {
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
    /// Regenerating the curriculum failed.
    #[error(transparent)]
    Curriculum(Box<TrainError>),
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

/// One branch's pair, ready to train.
pub(super) struct BranchPlan {
    pub(super) branch: u32,
    pub(super) seed: u64,
    pub(super) reward: Option<String>,
    pub(super) curriculum: Curriculum,
    pub(super) failure: Option<String>,
    /// The stage's plan (the curricula regenerated within the stage follow it too).
    pub(super) stage_plan: Plan,
}

/// What a branch's job returns.
pub(super) struct BranchRun {
    pub(super) branch: u32,
    pub(super) policy: Option<Learner>,
    pub(super) failure: Option<String>,
    pub(super) episodes: u32,
    pub(super) test: Vec<TrialEpisode>,
    pub(super) test_task: String,
    /// The target test, one row per target task (empty without one).
    pub(super) target_test: Vec<TaskMetrics>,
    /// The target test's episodes (the clips are chosen among them).
    pub(super) target_episodes: Vec<TrialEpisode>,
    pub(super) clips: Vec<(TrialEpisode, PathBuf, Vec<PathBuf>)>,
    pub(super) times: StepTimes,
    pub(super) policy_time: Duration,
    pub(super) update_time: Duration,
    pub(super) agent_time: Duration,
    pub(super) test_time: Duration,
    pub(super) render_time: Duration,
}

impl BranchRun {
    /// A branch that has not trained (yet): nothing but `failure`, if any.
    pub(super) fn untrained(branch: u32, failure: Option<String>) -> BranchRun {
        BranchRun {
            branch,
            policy: None,
            failure,
            episodes: 0,
            test: Vec::new(),
            test_task: String::new(),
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

impl Loop<'_> {
    /// The target test of stage `s` (see [`trial::target_test`]) of `policy`: the same
    /// episodes for every branch of the stage and for the policy it started from.
    pub(super) fn target_test(
        &self,
        s: u32,
        policy: &mut Learner,
        sim: &mut SimEnv,
        times: &mut DecisionTimes,
    ) -> Result<TargetTest, TrialError> {
        let cfg = &self.cfg;
        if cfg.target_test_episodes == 0 {
            return Ok(TargetTest::default());
        }
        let tasks = self.target.test_tasks();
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

    /// Trains and tests every branch of `plans` from `start`: each with a reward is
    /// written as a job ([`super::job`]), the run's executor runs the jobs, and what
    /// they wrote is imported in branch order. The results in branch order.
    pub(super) fn train(
        &self,
        s: u32,
        plans: &[BranchPlan],
        start: &Learner,
    ) -> Result<Vec<BranchRun>, TrainError> {
        // What a curriculum regeneration reads of the run, the same for every branch.
        let parent_target = match self.memory.parent_of(self.run, s)? {
            Some(p) => self.memory.target_test(self.run, p.stage, Some(p.branch))?,
            None => Vec::new(),
        };
        let t = Instant::now();
        let mut dirs = Vec::new();
        for p in plans {
            let Some(reward) = &p.reward else { continue };
            let job = BranchJob {
                stage: s,
                branch: p.branch,
                seed: p.seed,
                reward: reward.clone(),
                curriculum: p.curriculum.clone(),
                failure: p.failure.clone(),
                parent_target: parent_target.clone(),
                stage_plan: p.stage_plan.clone(),
            };
            let dir = self.rd.job(s, p.branch);
            job::prepare(&dir, &job, &self.cfg, &self.opts.registry, start)?;
            dirs.push((p.branch, dir));
        }
        let paths: Vec<PathBuf> = dirs.iter().map(|(_, d)| d.clone()).collect();
        let opts = self.opts;
        let worker = |dir: &std::path::Path| {
            job::run_job(dir, opts.vlm, opts.prompts, opts.observer)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        let in_process = InProcess {
            threads: self.cfg.worker_threads(),
            run: &worker,
        };
        let mut files = t.elapsed();
        let t = Instant::now();
        let results = opts.executor.execute(&paths, &in_process);
        let executor_wall = t.elapsed();
        let t = Instant::now();
        let mut longest = Duration::ZERO;
        let mut results = dirs.into_iter().zip(results);
        let mut runs = Vec::new();
        for p in plans {
            if p.reward.is_none() {
                self.opts.observer.branch_finished(s, p.branch, "no reward");
                runs.push(BranchRun::untrained(p.branch, p.failure.clone()));
                continue;
            }
            let Some(((b, dir), result)) = results.next() else {
                break;
            };
            let (run, wall) = self.import(b, &dir, result)?;
            longest = longest.max(wall);
            runs.push(run);
        }
        files += t.elapsed();
        let mut ph = self.phases();
        ph.job_files += files;
        ph.executor_wall += executor_wall;
        ph.longest_branch += longest;
        Ok(runs)
    }

    /// Trains one branch of a job from `best` and tests it (in the job's process).
    pub(super) fn branch(&self, job: &BranchJob, registry: &Registry, best: &Learner) -> BranchRun {
        let mut out = BranchRun::untrained(job.branch, job.failure.clone());
        match self.train_branch(job, registry, best, &mut out) {
            Ok(policy) => out.policy = Some(policy),
            Err(why) => out.failure = Some(why.to_string()),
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
        let cfg = &self.cfg;
        let (s, b) = (job.stage, job.branch);
        let src = ScriptSource::rhai(format!("stage{s}-branch{b}.rhai"), job.reward.clone());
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
        let mut log = BranchLog::create(&self.rd.logs(s, b), &components)?;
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
                        outcome: outcome_name(f.outcome).into(),
                        ret: f.ret,
                        length: f.length,
                        components: f.components.clone(),
                    }
                })
                .collect();
            self.memory.record_episodes(self.run, &rows)?;
            if let Some(u) = &last {
                log.update(u, &rows)?;
            }
            self.opts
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
        out.test_task = task.to_string();
        let mut sim = self.sim()?;
        let mut times = DecisionTimes::default();
        for i in 0..cfg.test_episodes {
            let seed = self.seed(s, b, CallItem::TestEpisode(i));
            out.test.push(trial::play(
                &mut Driver::Policy(&mut policy),
                &mut sim,
                task,
                seed,
                cfg.decision_interval,
                None,
                &mut times,
            )?);
        }
        let target = self.target_test(s, &mut policy, &mut sim, &mut times)?;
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
        // for every branch of the stage), stratified by outcome; without a target test,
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
