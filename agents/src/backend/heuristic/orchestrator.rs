//! The heuristic orchestrator: a plan from the last stage's outcomes (collisions and
//! road departures first, then stalling, then refinement once success is high).

use super::{json_block, pct, rates};
use crate::context::OrchestratorContext;
use std::fmt::Write as _;

pub(super) fn orchestrate(ctx: &OrchestratorContext) -> String {
    let mut out = String::new();
    let Some(last) = ctx.history.last() else {
        out.push_str("This is the first stage, so the policy knows nothing yet. It must first learn to move toward the goal, keep its lane and not hit anything; dense traffic would only produce collisions it cannot learn from.\n\n");
        out.push_str(&json_block(&serde_json::json!({
            "reward_objective": "Learn basic driving: steady progress toward the goal at a moderate speed while keeping the lane and avoiding collisions; keep penalties moderate so exploration survives.",
            "curriculum_objective": "Start on the easiest tasks (no or low traffic, uniform speeds) so basic control is learned before interaction."
        })));
        return out;
    };
    let (sr, cr, tor, off) = rates(&last.metrics);
    let _ = writeln!(
        out,
        "After stage {} the chosen branch reached SR {}, CR {}, TOR {} and off-road {}.",
        last.stage,
        pct(sr),
        pct(cr),
        pct(tor),
        pct(off)
    );
    let trend = if ctx.history.len() >= 2 {
        let (prev_sr, ..) = rates(&ctx.history[ctx.history.len() - 2].metrics);
        if sr > prev_sr + 0.05 {
            " Success is improving."
        } else if sr + 0.05 < prev_sr {
            " Success dropped compared with the stage before."
        } else {
            " Success is flat."
        }
    } else {
        ""
    };
    out.push_str(trend);
    out.push('\n');
    let (reward, curriculum) = if cr >= 0.25 || off >= 0.2 {
        ("Reduce collisions and road departures: make safety and headway terms clearly stronger, penalise small time to collision, keep progress so the policy does not learn to stop.",
         "Hold the difficulty and consolidate on the tasks where collisions happen; do not add denser traffic yet.")
    } else if tor >= 0.25 {
        ("Stop stalling: strengthen progress and speed tracking and the timeout penalty, while keeping the safety terms as they are.",
         "Hold traffic density and include tasks whose surrounding vehicles are slow, so overtaking and decisive driving are practised.")
    } else if sr >= 0.8 {
        ("Refine: keep safety and progress, and add comfort and efficiency (smooth acceleration, purposeful lane changes).",
         "Advance: move to denser traffic and harder second-level tasks, keeping some easier tasks to avoid forgetting.")
    } else {
        ("Balance progress and safety: strengthen the terms behind the most frequent failure, and keep the components on comparable scales.",
         "Hold the current difficulty, weighting the tasks with the lowest success rate most.")
    };
    out.push_str("Plan for this stage follows.\n\n");
    out.push_str(&json_block(
        &serde_json::json!({"reward_objective": reward, "curriculum_objective": curriculum}),
    ));
    out
}
