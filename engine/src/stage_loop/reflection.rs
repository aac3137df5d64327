//! After training: the scoring agent scores each branch's clips and the reflection
//! agent picks the branch that seeds the next stage (or the fallback does).

use super::*;

impl Loop<'_> {
    /// Records a branch's clips, scores each, and returns the mean score.
    pub(super) fn score_clips(&self, s: u32, r: &BranchRun) -> Result<Option<f64>, TrainError> {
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
            let mut call = self.call(s, r.branch, item);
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
    pub(super) fn reflect(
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
            let call = self.call(s, 0, 300);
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
