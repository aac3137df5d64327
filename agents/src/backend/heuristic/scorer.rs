//! The heuristic scorer: a clip judged by its summary numbers (outcome, time to
//! collision, speed, jerk, lane changes), never its frames.

use super::{json_block, pct, Helper};
use crate::context::ScorerContext;

pub(super) fn score(ctx: &ScorerContext, h: &mut Helper<'_>) -> String {
    let c = &ctx.clip;
    let mut reasons = Vec::new();
    let mut s: f64 = match c.outcome.as_str() {
        "success" => {
            reasons.push("the task was completed".to_string());
            7.0
        }
        "timeout" => {
            reasons.push("the ego ran out of time".to_string());
            2.5 + 2.0 * c.progress_ratio.clamp(0.0, 1.0)
        }
        "collision" => {
            reasons.push("the ego collided".to_string());
            0.5 + c.progress_ratio.clamp(0.0, 1.0)
        }
        _ => {
            reasons.push("the ego left the road".to_string());
            0.5
        }
    };
    if c.outcome == "success" {
        let eff = c.mean_speed_ratio.clamp(0.0, 1.0);
        s += 1.5 * eff;
        reasons.push(format!(
            "mean speed {} of the limit",
            pct(c.mean_speed_ratio)
        ));
    }
    if c.min_ttc < 1.5 {
        s -= 1.5;
        reasons.push(format!(
            "a near miss (time to collision {:.1} s)",
            c.min_ttc
        ));
    } else if c.min_ttc > 4.0 {
        s += 0.5;
        reasons.push("comfortable margins to other vehicles".to_string());
    }
    if c.mean_abs_jerk > 5.0 {
        s -= 1.0;
        reasons.push(format!(
            "jerky control (mean |jerk| {:.1} m/s^3)",
            c.mean_abs_jerk
        ));
    }
    if c.lane_changes > 4 {
        s -= 0.5;
        reasons.push(format!("{} lane changes, more than needed", c.lane_changes));
    }
    let s = (h.vary(s).clamp(0.0, 10.0) * 10.0).round() / 10.0;
    json_block(&serde_json::json!({"score": s, "reasons": reasons}))
}
