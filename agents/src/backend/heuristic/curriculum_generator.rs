//! The heuristic curriculum generator: task weights at the verdict's difficulty level
//! (the plan's pace when it sets one — a hold ending once the last curriculum's own
//! numbers say it is mastered, as the analyst applies it — else the analyst's verdict), with the level below
//! kept, the analyst's focus tasks, the plan's focus tasks (each its share, up to one
//! level beyond the target level), the weakest target task and a little rehearsal of
//! every lighter density.

use super::curriculum_analyst::{reading, under_pace};
use super::{json_block, level, task_level, toward, Helper};
use crate::context::{CurriculumGeneratorContext, Verdict};

/// Weight (before normalising) of each lighter density a curriculum rehearses.
const REHEARSAL: f64 = 0.05;

/// Weight (before normalising) of each of the plan's focus tasks.
const PLAN_FOCUS: f64 = 0.3;

/// Weight (before normalising) of the weakest target-test task of the densest traffic.
const WEAKEST_TARGET: f64 = 0.25;

/// The parent's weakest target-test task in the target's densest traffic (success rate
/// below 80 %), when the curriculum's `main` tasks are in that traffic already and it
/// is not one of them.
fn weakest_target_task(ctx: &CurriculumGeneratorContext, main: &[String]) -> Option<String> {
    let density = |t: &str| t.parse::<ogr_sim::Task>().ok().map(|t| t.density.index());
    let densest = ctx
        .scenario
        .task_names()
        .iter()
        .filter_map(|t| density(t))
        .max()?;
    if !main.iter().any(|t| density(t) == Some(densest)) {
        return None;
    }
    ctx.target
        .iter()
        .filter(|m| density(&m.task.to_string()) == Some(densest) && m.success_rate < 0.8)
        .filter(|m| !main.contains(&m.task.to_string()))
        .min_by(|a, b| a.success_rate.total_cmp(&b.success_rate))
        .map(|m| m.task.to_string())
}

pub(super) fn generate_curriculum(ctx: &CurriculumGeneratorContext, h: &mut Helper<'_>) -> String {
    let current = ctx
        .previous_curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .map(|t| task_level(&t.task))
        .max();
    let max_level = ctx
        .scenario
        .task_names()
        .iter()
        .filter_map(|t| level(t))
        .max()
        .unwrap_or(0);
    // The plan's pace, as the analyst applies it: a hold ends once the last
    // curriculum's own numbers say its difficulty is mastered.
    let own = reading(&ctx.metrics, &ctx.previous_curriculum).own;
    let verdict = match ctx.plan.pace {
        Some(p) => under_pace(Some(p), own),
        None => ctx.analysis.verdict,
    };
    let target = match (current, verdict) {
        (None, _) => 0,
        (Some(c), Verdict::Advance) => (c + 1).min(max_level),
        (Some(c), Verdict::Hold) => c,
        (Some(c), Verdict::Retreat) => c.saturating_sub(1),
    };
    let at = |l: usize| -> Vec<String> {
        ctx.scenario
            .task_names()
            .iter()
            .filter(|t| level(t) == Some(l))
            .cloned()
            .collect()
    };
    let mut weights: Vec<(String, f64)> = Vec::new();
    let add = |task: &str, w: f64, weights: &mut Vec<(String, f64)>| {
        if let Some(e) = weights.iter_mut().find(|(t, _)| t == task) {
            e.1 += w;
        } else {
            weights.push((task.to_string(), w));
        }
    };
    // Move from the last curriculum's hardest task in one direction only: harder tasks
    // dominate it in both levels, easier ones are dominated by it, and holding keeps it.
    let hardest: Option<String> = ctx
        .previous_curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .max_by_key(|t| task_level(&t.task))
        .map(|t| t.task.to_string());
    let mut main: Vec<String> = at(target);
    if let Some(h) = &hardest {
        let near: Vec<String> = main
            .iter()
            .filter(|t| toward(h, t, verdict))
            .cloned()
            .collect();
        if !near.is_empty() {
            main = near;
        }
    }
    // The seed decides which tasks of the target level lead (diversity across N_G).
    let first = h.pick(main.len());
    for (i, t) in main.iter().enumerate() {
        let w = if i == first {
            0.5
        } else {
            0.5 / main.len().max(1) as f64
        };
        add(t, h.vary(w), &mut weights);
    }
    if target > 0 {
        // Keep some weight on easier tasks already trained, so earlier skills stay.
        let trained: Vec<String> = ctx
            .previous_curriculum
            .iter()
            .filter(|t| t.weight > 0.0 && task_level(&t.task) < target)
            .map(|t| t.task.to_string())
            .collect();
        let below = if trained.is_empty() {
            at(target - 1)
        } else {
            trained
        };
        let k = h.pick(below.len());
        if let Some(t) = below.get(k) {
            add(t, h.vary(0.25), &mut weights);
        }
    }
    for t in &ctx.analysis.focus_tasks {
        if ctx.scenario.task_names().contains(t) && level(t).is_some_and(|l| l <= target) {
            add(t, h.vary(0.2), &mut weights);
        }
    }
    // The plan's focus tasks, up to one level beyond the target level (the curriculum
    // still moves one step at a time).
    for t in &ctx.plan.focus_tasks {
        if ctx.scenario.task_names().contains(t) && level(t).is_some_and(|l| l <= target + 1) {
            add(t, h.vary(PLAN_FOCUS), &mut weights);
        }
    }
    // Train where the target test fails: once the main tasks are in the target's densest
    // traffic, the weakest target task of that density gets a share even a level beyond
    // (advancing one level at a time, no kept lineage ever trained on high density with
    // slow vehicles ahead, the task its policies failed most).
    if let Some(weak) = weakest_target_task(ctx, &main) {
        add(&weak, h.vary(WEAKEST_TARGET), &mut weights);
    }
    // Rehearse every lighter traffic density a little (its easiest task), so what was
    // learned there is not forgotten once the curriculum has moved on: a policy trained
    // only in dense traffic was measured to stall on the empty road it once mastered.
    let density = |t: &str| t.parse::<ogr_sim::Task>().ok().map(|t| t.density.index());
    let densest = weights.iter().filter_map(|(t, _)| density(t)).max();
    for t in &ctx.scenario.task_names() {
        let Some(d) = density(t) else { continue };
        let covered = weights.iter().any(|(w, _)| density(w) == Some(d));
        let easiest_of_density = ctx
            .scenario
            .task_names()
            .iter()
            .filter(|x| density(x) == Some(d))
            .min_by_key(|x| level(x).unwrap_or(usize::MAX))
            == Some(t);
        if densest.is_some_and(|m| d < m) && !covered && easiest_of_density {
            add(t, REHEARSAL, &mut weights);
        }
    }
    let total: f64 = weights.iter().map(|(_, w)| w).sum();
    let tasks: Vec<serde_json::Value> = weights
        .iter()
        .map(|(t, w)| serde_json::json!({"task": t, "weight": ((w / total) * 1000.0).round() / 1000.0}))
        .collect();
    let mut out = format!(
        "Verdict {verdict:?}{}: the next stage trains at difficulty level {target} (density index + second-level index), with some weight on the level below to keep earlier skills{}.\n\n",
        if ctx.plan.pace.is_some() { " (the plan's pace)" } else { "" },
        if ctx.plan.focus_tasks.is_empty() {
            String::new()
        } else {
            format!(" and a share for the plan's focus tasks {}", ctx.plan.focus_tasks.join(", "))
        }
    );
    out.push_str(&json_block(&serde_json::json!({ "tasks": tasks })));
    out
}
