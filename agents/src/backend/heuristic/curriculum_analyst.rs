//! The heuristic curriculum analyst: advance, hold or retreat, and the tasks to focus
//! on. With a plan that sets a pace (an orchestrator's), the verdict is that pace and
//! the plan's focus tasks lead the focus; without one (the ablation), the verdict is its
//! own reading of the success rate on the last curriculum's hardest task.

use super::{json_block, level, pct, rates, task_level, top_level, toward};
use crate::context::{CurriculumAnalysis, CurriculumAnalystContext, Verdict};
use crate::tasks::{TaskMetrics, TaskWeight};

/// What the numbers of the last curriculum say on their own.
pub(super) struct Reading {
    /// The curriculum's hardest trained task.
    pub hardest: String,
    /// The success rate there (the overall one when it has no row).
    pub hard_sr: f64,
    /// Advance when that task is mastered (SR ≥ 80 % with CR < 15 % overall), retreat
    /// when the curriculum overall succeeds under 30 %, else hold.
    pub own: Verdict,
}

/// The reading of `metrics` (the episodes of the last curriculum) for `curriculum`.
pub(super) fn reading(metrics: &[TaskMetrics], curriculum: &[TaskWeight]) -> Reading {
    let hardest = curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .max_by_key(|t| task_level(&t.task))
        .map(|t| t.task.to_string())
        .unwrap_or_default();
    let (sr, cr, _, _) = rates(metrics);
    let hard_sr = metrics
        .iter()
        .find(|m| m.task.to_string() == hardest)
        .map_or(sr, |m| m.success_rate);
    let own = if hard_sr >= 0.8 && cr < 0.15 {
        Verdict::Advance
    } else if sr < 0.3 {
        Verdict::Retreat
    } else {
        Verdict::Hold
    };
    Reading {
        hardest,
        hard_sr,
        own,
    }
}

/// The verdict a curriculum follows under `pace` (the plan's, if it sets one) when the
/// numbers alone say `own`: a plan that holds, holds while the difficulty is being
/// learned — once it is mastered the curriculum moves on within the stage instead of
/// spending the rest of it on tasks it already drives; any other pace stands.
pub(super) fn under_pace(pace: Option<Verdict>, own: Verdict) -> Verdict {
    match pace {
        Some(Verdict::Hold) if own == Verdict::Advance => Verdict::Advance,
        Some(p) => p,
        None => own,
    }
}

pub(super) fn analyse_curriculum(ctx: &CurriculumAnalystContext) -> String {
    let trained: Vec<&TaskWeight> = ctx
        .previous_curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .collect();
    let easiest: Vec<String> = ctx.scenario.task_names().iter().take(2).cloned().collect();
    let plan = &ctx.plan;
    let planned_focus: Vec<String> = plan
        .focus_tasks
        .iter()
        .filter(|t| ctx.scenario.task_names().contains(t))
        .cloned()
        .collect();
    let serves = |verdict: Verdict| {
        if plan.directs() && plan.pace.is_some_and(|p| p != verdict) {
            format!(
                "The plan's pace is {:?}, but {}: {verdict:?}{}.",
                plan.pace.unwrap_or(verdict),
                if verdict == Verdict::Advance {
                    "it holds only until the difficulty is mastered, and it is"
                } else {
                    "the curriculum already trains on the hardest tasks"
                },
                if planned_focus.is_empty() {
                    String::new()
                } else {
                    format!(
                        ", with its focus tasks {} leading",
                        planned_focus.join(", ")
                    )
                }
            )
        } else if plan.directs() {
            format!(
                "The verdict {verdict:?} follows the plan's pace{}{}.",
                if plan.diagnosis.is_empty() {
                    String::new()
                } else {
                    format!(" against {}", plan.diagnosis)
                },
                if planned_focus.is_empty() {
                    String::new()
                } else {
                    format!(", and its focus tasks {} lead", planned_focus.join(", "))
                }
            )
        } else {
            String::new()
        }
    };
    if ctx.metrics.is_empty() || trained.is_empty() {
        let verdict = plan.pace.unwrap_or(Verdict::Hold);
        let mut focus_tasks = planned_focus.clone();
        focus_tasks.extend(easiest.into_iter().filter(|t| !planned_focus.contains(t)));
        let a = CurriculumAnalysis {
            assessment: "No curriculum has been trained yet; begin with the easiest tasks.".into(),
            verdict,
            focus_tasks,
            serves_plan: serves(verdict),
        };
        return format!(
            "{}\n\n{}",
            a.assessment,
            json_block(&serde_json::to_value(&a).unwrap_or_default())
        );
    }
    let Reading {
        hardest,
        hard_sr,
        own,
    } = reading(&ctx.metrics, &ctx.previous_curriculum);
    let (sr, cr, tor, _) = rates(&ctx.metrics);
    // The hardest task already at the task set's top level has nowhere to advance to.
    let top = top_level(&ctx.scenario);
    let at_top = level(&hardest).is_some() && level(&hardest) >= top;
    let asked = under_pace(plan.pace, own);
    let verdict = if asked == Verdict::Advance && at_top {
        Verdict::Hold
    } else {
        asked
    };
    let mut worst: Vec<&TaskMetrics> = ctx.metrics.iter().collect();
    worst.sort_by(|a, b| a.success_rate.total_cmp(&b.success_rate));
    let focus: Vec<String> = match verdict {
        Verdict::Hold => worst.iter().take(2).map(|m| m.task.to_string()).collect(),
        Verdict::Advance | Verdict::Retreat => {
            let current = level(&hardest).unwrap_or(0) as i64;
            let target = if verdict == Verdict::Advance {
                current + 1
            } else {
                current - 1
            }
            .max(0) as usize;
            ctx.scenario
                .task_names()
                .iter()
                .filter(|t| level(t) == Some(target) && toward(&hardest, t, verdict))
                .cloned()
                .collect()
        }
    };
    let mut focus_tasks = planned_focus.clone();
    focus_tasks.extend(focus.into_iter().filter(|t| !planned_focus.contains(t)));
    // What the numbers say, and whose pace the verdict is when it is not that.
    let reading = match own {
        Verdict::Advance => "it has mastered this difficulty",
        Verdict::Retreat => "the difficulty is beyond it",
        Verdict::Hold => "it is still learning this difficulty",
    };
    let word = |v: Verdict| match v {
        Verdict::Advance => "advance",
        Verdict::Retreat => "retreat to easier tasks",
        Verdict::Hold => "hold and focus on the weakest tasks",
    };
    let conclusion = if asked == Verdict::Advance && at_top {
        format!(
            "By its numbers {reading}; it already trains on the hardest tasks, so there is nothing to advance to: {}.",
            word(Verdict::Hold)
        )
    } else if verdict == own && plan.pace == Some(Verdict::Hold) && own == Verdict::Advance {
        format!(
            "It has mastered this difficulty, and the plan holds only until then: {}.",
            word(verdict)
        )
    } else if verdict == own {
        let mut c = format!("{reading}: {}.", word(verdict));
        if let Some(first) = c.get_mut(0..1) {
            first.make_ascii_uppercase();
        }
        c
    } else {
        format!(
            "By its numbers {reading}, but the plan sets the pace: {}.",
            word(verdict)
        )
    };
    let assessment = format!(
        "On the last curriculum the policy reached SR {}, CR {}, TOR {} overall and SR {} on its hardest task {}. {conclusion}",
        pct(sr),
        pct(cr),
        pct(tor),
        pct(hard_sr),
        hardest,
    );
    let a = CurriculumAnalysis {
        assessment,
        verdict,
        focus_tasks,
        serves_plan: serves(verdict),
    };
    format!(
        "{}\n\n{}",
        a.assessment,
        json_block(&serde_json::to_value(&a).unwrap_or_default())
    )
}
