//! What a stage generates before training: the plan, the reward and curriculum
//! analyses, each branch's reward and curriculum (with their fallbacks), review
//! requests, and the curricula regenerated within a stage.

use super::dispatch::BranchPlan;
use super::{write_file, write_json, CallItem, Loop, TrainError};
use crate::audit::{AuditJudge, FramesJudge, Library};
use crate::baselines;
use crate::branch::{restrict, BranchFailure, FailureKind};
use crate::memory::BranchId;
use crate::reward_file::RewardLanguage;
use crate::run_view::{load_frames, RunView};
use crate::train_config::{Method, TrainConfig};
use ogr_agents::agents::{file_reviews, AgentErrorKind, GeneratedReward, ReviewDraft, RewardJudge};
use ogr_agents::context::{CurriculumAnalysis, Plan, RewardAnalysis, Verdict};
use ogr_agents::tasks::Curriculum;
use ogr_agents::Role;
use ogr_sandbox::{Registry, RewardProgram, ScriptSource};
use std::path::PathBuf;

/// What a stage's generators work from: the plan and the two analyses.
#[derive(Debug, Clone)]
pub(super) struct Analyses {
    /// The stage's plan.
    pub(super) plan: Plan,
    /// The reward analyst's blueprint.
    pub(super) reward: RewardAnalysis,
    /// The curriculum analyst's assessment.
    pub(super) curriculum: CurriculumAnalysis,
}

impl Loop<'_> {
    /// The plan of the latest stage before `s` that has one: the orchestrator's parsed
    /// answer (all its fields), else the objectives the stage recorded.
    pub(super) fn previous_plan(&self, s: u32) -> Result<Option<Plan>, TrainError> {
        let history = self.memory.stage_history(self.run)?;
        let Some(h) = history
            .into_iter()
            .rev()
            .find(|h| h.stage < s && !h.reward_objective.is_empty())
        else {
            return Ok(None);
        };
        let parsed = self
            .memory
            .parsed_answers(self.run, h.stage, Role::Orchestrator)?
            .into_iter()
            .filter_map(|(_, _, v)| serde_json::from_value::<Plan>(v).ok())
            .next_back();
        Ok(Some(parsed.unwrap_or(Plan {
            reward_objective: h.reward_objective,
            curriculum_objective: h.curriculum_objective,
            ..Plan::default()
        })))
    }

    /// The plan of stage `s`: the fixed plan without an orchestrator; the previous plan
    /// off the orchestrator's cadence; else the orchestrator's (or, when it gives no
    /// usable answer, the previous plan or the fixed one).
    pub(super) fn plan(&self, s: u32, view: &RunView<'_>) -> Result<Plan, TrainError> {
        if !self.cfg.method.orchestrates() {
            return Ok(baselines::fixed_plan());
        }
        let previous = self.previous_plan(s)?;
        if let (false, Some(p)) = (self.cfg.schedule.orchestrates_at(s), &previous) {
            return Ok(p.clone());
        }
        let frames = view.attempt_frames(s, self.cfg.frames_per_clip * 2)?;
        let (images, missing) = load_frames(&frames);
        for m in missing {
            self.fault(s, None, "frame-missing", m)?;
        }
        let ctx = view.orchestrator(s)?;
        let mut call = self.call(s, 0, CallItem::Plan);
        call.images = &images;
        let answer = self.timed(|| self.agents.orchestrate(&ctx, self.target.scenario, call));
        let fallback = previous.unwrap_or_else(baselines::fixed_plan);
        Ok(self
            .settle(s, None, answer, "the previous plan is kept")?
            .unwrap_or(fallback))
    }

    /// The reward analysis and the curriculum analysis of stage `s` under `plan` (each
    /// skipped by a method that does not generate what it analyses, and replaced by the
    /// plan's objective or a hold when the agent gives no usable answer).
    pub(super) fn analyse(
        &self,
        s: u32,
        view: &RunView<'_>,
        plan: Plan,
    ) -> Result<Analyses, TrainError> {
        let method = self.cfg.method;
        let ra = if self.fixed_reward(s, 0).is_none() {
            let a = self.timed(|| {
                view.reward_analyst(s, &plan).map(|ctx| {
                    self.agents
                        .analyse_reward(&ctx, self.call(s, 0, CallItem::RewardAnalysis))
                })
            })?;
            self.settle(s, None, a, "the generators work from the objective alone")?
        } else {
            None
        };
        let analysis = ra.unwrap_or_else(|| RewardAnalysis {
            diagnosis: plan.reward_objective.clone(),
            terms: Vec::new(),
            serves_plan: String::new(),
        });
        let ca = if method.generates_curricula() {
            let a = self.timed(|| {
                view.curriculum_analyst(s, &plan).map(|ctx| {
                    self.agents.analyse_curriculum(
                        &ctx,
                        self.target.scenario,
                        self.call(s, 0, CallItem::CurriculumAnalysis),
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
            serves_plan: String::new(),
        });
        Ok(Analyses {
            plan,
            reward: analysis,
            curriculum: canalysis,
        })
    }

    /// Generates one branch's reward and curriculum (with fallbacks) and records them.
    pub(super) fn pair(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        registry: &Registry,
        analyses: &Analyses,
        parent: Option<BranchId>,
    ) -> Result<BranchPlan, TrainError> {
        let cfg = &self.cfg;
        let seed = self.seed(s, b, CallItem::Branch);
        let (reward, failure) = match self.fixed_reward(s, b) {
            None => self.generate_reward(s, b, view, registry, analyses, parent)?,
            Some((src, what)) => match script_reward(&src, registry, cfg) {
                Ok(r) => (Some(r), None),
                Err(e) => (
                    None,
                    Some(BranchFailure::new(
                        FailureKind::Reward,
                        format!("{what} does not compile: {e}"),
                    )),
                ),
            },
        };
        if let Some(r) = &reward {
            let path = self.rd.reward(s, b, self.reward_language());
            write_file(&path, &r.script)?;
            self.memory.record_reward(self.run, s, b, r)?;
            self.file_reviews(s, b, &r.reviews, Some(r))?;
        }
        let curriculum = match cfg.method {
            m if m.generates_curricula() => self.generate_curriculum(s, b, view, analyses)?,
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
            stage_plan: analyses.plan.clone(),
        })
    }

    /// The reward branch `b` of stage `s` trains on when none is generated, and what it
    /// is in words: the user's reward file (`ogr train --reward`), else the expert reward
    /// of a method that generates none.
    pub(super) fn fixed_reward(&self, s: u32, b: u32) -> Option<(ScriptSource, &'static str)> {
        let stem = format!("stage{s}-branch{b}");
        match &self.own_reward {
            Some(own) => Some((own.script(&stem), "the reward file")),
            None if !self.cfg.method.generates_rewards() => Some((
                ScriptSource::rhai(format!("{stem}.rhai"), baselines::EXPERT_REWARD),
                "the expert reward",
            )),
            None => None,
        }
    }

    /// The language of the run's rewards: the reward file's, else Rhai.
    pub(super) fn reward_language(&self) -> RewardLanguage {
        self.own_reward
            .as_ref()
            .map_or(RewardLanguage::Rhai, |o| o.language)
    }

    /// The reward generator's script for a branch; on failure the parent's reward, or
    /// no reward and the reason (the branch then fails).
    pub(super) fn generate_reward(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        registry: &Registry,
        analyses: &Analyses,
        parent: Option<BranchId>,
    ) -> Result<(Option<GeneratedReward>, Option<BranchFailure>), TrainError> {
        let cfg = &self.cfg;
        let call = self.call(s, b, CallItem::Reward);
        let ctx = view.reward_generator(s, b, &analyses.reward, &analyses.plan)?;
        // Checked on the reference episodes' frames either way; ordered by outcome only
        // with the audit on.
        let library = Library::cached(&self.target, cfg.sim_config().controller)?;
        let judge: Box<dyn RewardJudge> = if cfg.reward_audit {
            Box::new(AuditJudge::new(registry, library)?)
        } else {
            Box::new(FramesJudge::new(registry, &library)?)
        };
        let judge = judge.as_ref();
        let attempt = self.timed(|| {
            self.agents
                .attempt_reward(&ctx, registry, &cfg.limits, judge, call)
        });
        self.health.observe(attempt.answer.as_ref().err());
        let e = match attempt.answer {
            Ok(mut a) => {
                self.memory.record_exchanges(self.run, &a.exchanges, None)?;
                a.value.reviews = attempt.reviews;
                return Ok((Some(a.value), None));
            }
            Err(e) => e,
        };
        self.memory.record_exchanges(self.run, &e.exchanges, None)?;
        // What the failed attempts asked for is filed all the same.
        self.file_reviews(s, b, &attempt.reviews, None)?;
        // A reward the audit kept rejecting fails its branch: an older reward is no
        // answer to a plan that asked for a new one, and training on a reward that pays
        // crashing is worse than not training.
        if let AgentErrorKind::Rejected { .. } = e.kind {
            self.fault(s, Some(b), "reward-audit", e.to_string())?;
            return Ok((
                None,
                Some(BranchFailure::new(
                    FailureKind::NoReward,
                    format!("no reward passed the audit: {e}"),
                )),
            ));
        }
        let fallback = match parent {
            Some(p) => self.memory.reward_script(self.run, p.stage, p.branch)?,
            None => None,
        };
        let Some(script) = fallback else {
            return Ok((
                None,
                Some(BranchFailure::new(
                    FailureKind::NoReward,
                    format!("no usable reward: {e}"),
                )),
            ));
        };
        self.fault(
            s,
            Some(b),
            "reward-generator-fallback",
            format!(
                "{e} (backend {}); the parent's reward is reused",
                self.opts.vlm.name()
            ),
        )?;
        Ok(
            match script_reward(
                &ScriptSource::rhai(format!("stage{s}-branch{b}.rhai"), script),
                registry,
                cfg,
            ) {
                Ok(r) => (Some(r), None),
                Err(err) => (
                    None,
                    Some(BranchFailure::new(
                        FailureKind::NoReward,
                        format!(
                            "no usable reward: {e}; the parent's reward no longer compiles: {err}"
                        ),
                    )),
                ),
            },
        )
    }

    /// The curriculum generator's curriculum for a branch; on failure the parent's (or
    /// the easiest task).
    pub(super) fn generate_curriculum(
        &self,
        s: u32,
        b: u32,
        view: &RunView<'_>,
        analyses: &Analyses,
    ) -> Result<Curriculum, TrainError> {
        let ccall = self.call(s, b, CallItem::Curriculum);
        let cctx = view.curriculum_generator(s, b, &analyses.curriculum, &analyses.plan)?;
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
                Some(c) => restrict(&self.target, c),
                None => restrict(
                    &self.target,
                    Curriculum {
                        tasks: cctx.previous_curriculum.clone(),
                    },
                ),
            },
        )
    }

    /// Files the variables a branch's reward generator asked for as review requests,
    /// whether or not it ended with a reward (`last`). Each request points at the
    /// script that asked: the final reward when that is the one, else a copy kept
    /// beside it ([`crate::run_dir::RunDir::asking_script`]). A variable that already
    /// has a pending request is not filed again (a maintainer answers each variable
    /// once); the branch's row points at the existing request.
    pub(super) fn file_reviews(
        &self,
        s: u32,
        b: u32,
        drafts: &[ReviewDraft],
        last: Option<&GeneratedReward>,
    ) -> Result<(), TrainError> {
        if drafts.is_empty() {
            return Ok(());
        }
        let store = &self.opts.reviews;
        let pending = store.pending()?;
        for d in drafts {
            let id = match pending.iter().find(|r| r.variable == d.variable) {
                Some(r) => r.id.clone(),
                None => {
                    let script = self.asking_script(s, b, d, last)?;
                    let filed =
                        file_reviews(store, std::slice::from_ref(d), &self.rd.relative(&script))?;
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
}

impl Loop<'_> {
    /// Where the script that asked for `d` lies: the branch's reward when it is that
    /// script, else a copy written under `rewards/` (once: the name holds its hash).
    fn asking_script(
        &self,
        s: u32,
        b: u32,
        d: &ReviewDraft,
        last: Option<&GeneratedReward>,
    ) -> Result<PathBuf, TrainError> {
        let hash = ScriptSource::rhai(d.origin.clone(), d.script.clone()).hash();
        if last.is_some_and(|r| r.hash == hash) {
            return Ok(self.rd.reward(s, b, self.reward_language()));
        }
        let path = self.rd.asking_script(s, b, &hash);
        if !path.exists() {
            write_file(&path, &d.script)?;
        }
        Ok(path)
    }
}

/// A script compiled against the registry, as the loop records rewards.
fn script_reward(
    src: &ScriptSource,
    registry: &Registry,
    cfg: &TrainConfig,
) -> Result<GeneratedReward, ogr_sandbox::PrepareError> {
    let p = RewardProgram::compile(src, registry, &cfg.limits)?;
    Ok(GeneratedReward {
        hash: src.hash(),
        components: p.components().to_vec(),
        reads: p.reads().iter().map(|r| r.name.clone()).collect(),
        script: src.text().unwrap_or_default().to_string(),
        origin: src.origin.clone(),
        reviews: Vec::new(),
    })
}
