//! The heuristic reflector: the branch whose target test (then own test, score and
//! difficulty) weighs best.

use super::{json_block, level, pct, Helper};
use crate::context::{BranchReport, ReflectorContext};
use crate::tasks::TaskMetrics;
use std::fmt::Write as _;

pub(super) fn reflect(ctx: &ReflectorContext, h: &mut Helper<'_>) -> String {
    let mut best: Option<(f64, &BranchReport)> = None;
    let mut out = String::new();
    let merit = |m: &TaskMetrics| m.success_rate - 1.5 * m.collision_rate - 0.5 * m.timeout_rate;
    for b in &ctx.branches {
        let m = &b.metrics;
        let difficulty = level(&m.task).unwrap_or(0) as f64;
        // The target test is the same episodes for every branch: it leads when present,
        // and each branch's test on its own curriculum's hardest task breaks near-ties.
        let target = TaskMetrics::pooled("the target test", &b.target);
        let own_weight = if target.is_some() { 0.25 } else { 1.0 };
        let value = target.as_ref().map_or(0.0, merit)
            + own_weight * merit(m)
            + 0.05 * b.mean_score.unwrap_or(5.0)
            + 0.03 * difficulty
            + 0.001 * h.vary(1.0);
        let on_target = target.as_ref().map_or(String::new(), |t| {
            format!(
                "; SR {}, CR {}, TOR {} on {}",
                pct(t.success_rate),
                pct(t.collision_rate),
                pct(t.timeout_rate),
                t.task
            )
        });
        let _ = writeln!(
            out,
            "- branch {}: value {value:.3} (SR {}, CR {}, TOR {} on {}{on_target})",
            b.branch,
            pct(m.success_rate),
            pct(m.collision_rate),
            pct(m.timeout_rate),
            m.task
        );
        if best.is_none_or(|(v, _)| value > v) {
            best = Some((value, b));
        }
    }
    let (chosen, reasons) = match best {
        Some((_, b)) => {
            let shown = TaskMetrics::pooled("the target test", &b.target)
                .unwrap_or_else(|| b.metrics.clone());
            (
                b.branch,
                vec![
                    format!(
                        "branch {} has the best balance of safety and success",
                        b.branch
                    ),
                    format!(
                        "SR {} with CR {} on {}",
                        pct(shown.success_rate),
                        pct(shown.collision_rate),
                        shown.task
                    ),
                ],
            )
        }
        None => (0, vec!["no branch reported; defaulting to 0".to_string()]),
    };
    out.push('\n');
    out.push_str(&json_block(
        &serde_json::json!({"chosen": chosen, "reasons": reasons}),
    ));
    out
}
