//! One branch on its worker thread: training from a copy of the best policy on the
//! branch's reward and curriculum, then the in-training test and its clips.

use super::*;

/// One branch's pair, ready to train.
pub(super) struct BranchPlan {
    pub(super) branch: u32,
    pub(super) seed: u64,
    pub(super) reward: Option<String>,
    pub(super) curriculum: Curriculum,
    pub(super) failure: Option<String>,
}

/// What a branch's worker returns.
pub(super) struct BranchRun {
    pub(super) branch: u32,
    pub(super) policy: Option<Learner>,
    pub(super) failure: Option<String>,
    pub(super) episodes: u32,
    pub(super) test: Vec<TrialEpisode>,
    pub(super) test_task: String,
    /// The target test, one row per target task (empty without one).
    pub(super) target_test: Vec<TaskMetrics>,
    pub(super) clips: Vec<(TrialEpisode, PathBuf, Vec<PathBuf>)>,
    pub(super) times: StepTimes,
    pub(super) policy_time: Duration,
    pub(super) update_time: Duration,
    pub(super) agent_time: Duration,
    pub(super) test_time: Duration,
    pub(super) render_time: Duration,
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
    ) -> Result<Vec<TaskMetrics>, String> {
        let cfg = &self.cfg;
        if cfg.target_test_episodes == 0 {
            return Ok(Vec::new());
        }
        let tasks = self.target.test_tasks();
        trial::target_test(
            &mut Driver::Policy(policy),
            sim,
            &tasks,
            cfg.target_test_episodes,
            |i| derive_seed(cfg.seed, s, TARGET_TEST_STREAM, i),
            cfg.decision_interval,
            times,
        )
    }

    /// Trains one branch from `best` and tests it (runs on a worker thread).
    pub(super) fn branch(
        &self,
        s: u32,
        plan: &BranchPlan,
        registry: &Registry,
        best: &Learner,
    ) -> BranchRun {
        let mut out = BranchRun {
            branch: plan.branch,
            policy: None,
            failure: plan.failure.clone(),
            episodes: 0,
            test: Vec::new(),
            test_task: String::new(),
            target_test: Vec::new(),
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

    pub(super) fn train_branch(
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
                    .map_err(|e| e.to_string())?
                    .with_decision_interval(cfg.decision_interval),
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
            let mut update = Duration::ZERO;
            let trained = policy.train(&mut envs, rollout, &mut |p| {
                update += p.update_time;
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
                &mut Driver::Policy(&mut policy),
                &mut sim,
                task,
                seed,
                cfg.decision_interval,
                None,
                &mut times,
            )?);
        }
        out.target_test = self.target_test(s, &mut policy, &mut sim, &mut times)?;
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
                &mut Driver::Policy(&mut policy),
                &mut sim,
                ep.task,
                ep.seed,
                cfg.decision_interval,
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
}
