//! After training: each branch's outcome is recorded (its test, its clips scored by the
//! scoring agent, its checkpoint, or its failure), the reflection agent picks the branch
//! that seeds the next stage (or the fallback does), and with `keep_parent` the policy
//! the stage started from stays when the target test says it is better than the pick.

use super::dispatch::BranchPlan;
use super::{BranchSummary, CallItem, KeptParent, Loop, TrainError};
use crate::branch::{target_test, BranchRun};
use crate::memory::{BranchId, ClipRecord};
use crate::run_view::{load_frames, RunView};
use crate::summary::branch_line;
use crate::trial::{self, DecisionTimes};
use ogr_agents::branch_choice;
use ogr_agents::context::ScorerContext;
use ogr_agents::parse::Reflection;
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_policy::Learner;
use std::time::Instant;

impl Loop<'_> {
    /// Records every branch of stage `s`: its times, its failure, or its test, scored
    /// clips, checkpoint and target test. Returns the branches' summaries in branch
    /// order (a branch with a test is live: it can be chosen).
    pub(super) fn record(
        &self,
        s: u32,
        runs: &mut [BranchRun],
        plans: &[BranchPlan],
        parent: Option<BranchId>,
    ) -> Result<Vec<BranchSummary>, TrainError> {
        let mut summaries = Vec::new();
        for r in runs {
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
                    .record_branch_failure(self.run, s, r.branch, &why.message)?;
                self.fault(s, Some(r.branch), "branch-failed", why.message.clone())?;
            }
            if let (None, Some(policy)) = (&r.failure, &r.policy) {
                let metrics = TaskMetrics {
                    mean_return: r.test_return,
                    ..trial::metrics(r.test_task, &r.test)
                };
                let mean_score = self.score_clips(s, r)?;
                self.memory
                    .record_evaluation(self.run, s, r.branch, &metrics, mean_score)?;
                let path = self.rd.policy(s, r.branch);
                policy.save(&path)?;
                let plan = &plans[r.branch as usize];
                self.memory.record_branch(
                    self.run,
                    s,
                    r.branch,
                    plan.seed,
                    parent,
                    Some(&self.rd.relative(&path)),
                )?;
                if !r.target_test.is_empty() {
                    self.memory.record_target_test(
                        self.run,
                        s,
                        Some(r.branch),
                        &r.target_test,
                        &r.target_episodes,
                    )?;
                }
                summary.test = Some(metrics);
                summary.target = TaskMetrics::pooled(Scope::Target, &r.target_test);
                summary.mean_score = mean_score;
            }
            self.opts
                .observer
                .branch_finished(s, r.branch, &branch_line(&summary));
            summaries.push(summary);
        }
        Ok(summaries)
    }

    /// The choice of stage `s` among its live branches, recorded with its note: the
    /// reflection's pick (or the fallback's), or none when every branch failed or the
    /// policy the stage started from (`start`) is kept over the pick.
    pub(super) fn choose(
        &self,
        s: u32,
        view: &RunView<'_>,
        start: &Learner,
        summaries: &[BranchSummary],
        runs: &[BranchRun],
    ) -> Result<(Option<u32>, Option<KeptParent>, String), TrainError> {
        let live: Vec<u32> = summaries
            .iter()
            .filter(|b| b.test.is_some())
            .map(|b| b.branch)
            .collect();
        let (mut chosen, mut note) = self.reflect(s, view, &live)?;
        if let Some(c) = chosen {
            self.memory.record_pick(self.run, s, c)?;
        }
        let kept_parent = self.keep_parent(s, start, chosen, summaries, runs)?;
        if let Some(k) = &kept_parent {
            note = format!(
                "{note} — but the policy the stage started from did better on the target test beyond its sampling error (SR {:.0}% CR {:.0}% against {:.0}% / {:.0}% over {} episodes; paired merit difference {:+.3} ± {:.3}), so it is kept",
                100.0 * k.parent.success_rate,
                100.0 * k.parent.collision_rate,
                100.0 * k.pick.success_rate,
                100.0 * k.pick.collision_rate,
                k.parent.episodes,
                k.paired.mean,
                k.paired.se
            );
            chosen = None;
        }
        if let Some(c) = chosen {
            self.memory.record_choice(self.run, s, c)?;
        }
        self.memory.record_choice_note(self.run, s, &note)?;
        Ok((chosen, kept_parent, note))
    }

    /// Records a branch's clips, scores each (unless the method does without clip
    /// scores), and returns the mean score.
    pub(super) fn score_clips(&self, s: u32, r: &BranchRun) -> Result<Option<f64>, TrainError> {
        let mut scores = Vec::new();
        for (k, (ep, gif, frames)) in r.clips.iter().enumerate() {
            let frame_paths: Vec<String> = frames.iter().map(|p| p.display().to_string()).collect();
            self.memory.record_clip(
                self.run,
                &ClipRecord {
                    stage: s,
                    branch: r.branch,
                    task: ep.task,
                    outcome: ep.outcome,
                    path: gif.display().to_string(),
                    frames: frame_paths.clone(),
                },
            )?;
            if !self.cfg.method.uses_clip_scores() {
                continue;
            }
            let (images, missing) = load_frames(&frame_paths);
            for m in missing {
                self.fault(s, Some(r.branch), "frame-missing", m)?;
            }
            let ctx = ScorerContext {
                scenario: self.info.clone(),
                stage: s,
                behaviour_text: ep.info.behaviour.describe(),
                clip: ep.info.clone(),
            };
            let mut call = self.call(s, r.branch, CallItem::Score(k as u32));
            call.images = &images;
            let a = self.timed(|| self.agents.score(&ctx, call));
            if let Some(score) = self.settle(s, Some(r.branch), a, "the clip goes unscored")? {
                scores.push(score.score);
            }
        }
        Ok((!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64))
    }

    /// The reflection agent's choice among the live branches (by the branch ids its
    /// prompt lists), or the fallback: the stated rule of
    /// [`ogr_agents::branch_choice`] (target-test merit; within the noise, the
    /// behaviour score). The note says why in one sentence.
    pub(super) fn reflect(
        &self,
        s: u32,
        view: &RunView<'_>,
        live: &[u32],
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
            let call = self.call(s, 0, CallItem::Reflection);
            let a = self.timed(|| self.agents.reflect(&ctx, call));
            self.settle(s, None, a, "the stated rule chooses")?
        };
        if let Some(r) = choice {
            // The parser accepted only an id it offered, i.e. a live branch.
            if live.contains(&r.chosen) {
                let why = if r.why.trim().is_empty() {
                    r.reasons.join(" ")
                } else {
                    r.why.clone()
                };
                return Ok((Some(r.chosen), format!("reflection: {why}")));
            }
        }
        let rule = branch_choice::choose(&ctx.branches);
        let chosen = rule.as_ref().map(|c| c.chosen);
        let why = rule.map_or(String::new(), |c| c.why);
        let note = if fixed {
            format!("no reflection agent in this method; the stated rule: {why}")
        } else {
            format!("fallback, the stated rule: {why}")
        };
        Ok((chosen, note))
    }

    /// With `keep_parent` (and a method that does not restart every stage): plays the
    /// target test of `start`, the policy stage `s` started from, records it, and says
    /// so when it beats the `chosen` branch there beyond the sampling error, paired
    /// over the same episodes ([`KeptParent::parent_wins`]).
    pub(super) fn keep_parent(
        &self,
        s: u32,
        start: &Learner,
        chosen: Option<u32>,
        summaries: &[BranchSummary],
        runs: &[BranchRun],
    ) -> Result<Option<KeptParent>, TrainError> {
        let cfg = &self.cfg;
        if !cfg.keep_parent || cfg.method.restarts_each_stage() {
            return Ok(None);
        }
        let Some((instead_of, pick)) = chosen
            .and_then(|c| summaries.iter().find(|b| b.branch == c))
            .and_then(|b| Some((b.branch, b.target.clone()?)))
        else {
            return Ok(None);
        };
        let pick_episodes = runs
            .iter()
            .find(|r| r.branch == instead_of)
            .map_or(&[][..], |r| &r.target_episodes[..]);
        let t = Instant::now();
        let mut policy = start.try_clone()?;
        let mut sim = self.sim()?;
        let played = target_test(
            &self.cfg,
            &self.target,
            s,
            &mut policy,
            &mut sim,
            &mut DecisionTimes::default(),
        )?;
        self.phases().testing += t.elapsed();
        self.memory
            .record_target_test(self.run, s, None, &played.rows, &played.episodes)?;
        let Some(parent) = TaskMetrics::pooled(Scope::Target, &played.rows) else {
            return Ok(None);
        };
        let paired = trial::paired_merit(&played.episodes, pick_episodes);
        Ok(KeptParent::parent_wins(&paired).then_some(KeptParent {
            instead_of,
            pick,
            parent,
            paired,
        }))
    }
}
