//! The heuristic reflector: the branch the stated rule of [`crate::branch_choice`]
//! picks (target-test merit first; within a binomial 1-σ band the behaviour score
//! decides), answered by its id with one line per branch and the one-sentence why.

use super::{json_block, pct};
use crate::branch_choice::{choose, standing};
use crate::context::ReflectorContext;
use std::fmt::Write as _;

pub(super) fn reflect(ctx: &ReflectorContext) -> String {
    let mut out = String::new();
    for b in &ctx.branches {
        let s = standing(b);
        let m = &s.measured;
        let _ = writeln!(
            out,
            "- branch {}: merit {:.3} ± {:.3} (SR {}, CR {}, TOR {} on {}), behaviour score {}",
            b.branch,
            s.merit,
            s.sigma,
            pct(m.success_rate),
            pct(m.collision_rate),
            pct(m.timeout_rate),
            m.task,
            s.score.map_or("none".into(), |x| format!("{x:.1}"))
        );
    }
    let value = match choose(&ctx.branches) {
        Some(c) => {
            let tied: Vec<String> = c.tied.iter().map(u32::to_string).collect();
            serde_json::json!({
                "chosen": c.chosen,
                "reasons": [
                    format!("branches within the leader's noise: {}", tied.join(", ")),
                    if c.by_score { "the behaviour score decided".to_string() } else { "the merit decided".to_string() },
                ],
                "why": c.why,
            })
        }
        // No branch to choose from: an id nobody offered, which the parser refuses.
        None => {
            serde_json::json!({"chosen": u32::MAX, "reasons": ["no branch was reported"], "why": ""})
        }
    };
    out.push('\n');
    out.push_str(&json_block(&value));
    out
}
