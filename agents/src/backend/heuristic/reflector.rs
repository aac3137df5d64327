//! The heuristic reflector: the branch the stated rule of [`crate::branch_choice`]
//! picks (target-test merit first; among the branches within its sampling error,
//! paired by episode where it can be, behaviour judged within outcomes decides when it
//! is beyond the scores' noise), answered by its id with one line per branch and the
//! one-sentence why.

use super::{json_block, pct};
use crate::branch_choice::{behaviour, choose, standing};
use crate::context::ReflectorContext;
use std::fmt::Write as _;

pub(super) fn reflect(ctx: &ReflectorContext) -> String {
    let mut out = String::new();
    let (conduct, _) = behaviour(&ctx.branches);
    for (b, conduct) in ctx.branches.iter().zip(conduct) {
        let s = standing(b);
        let m = &s.measured;
        let _ = writeln!(
            out,
            "- branch {}: merit {:.3} ± {:.3} (SR {}, CR {}, TOR {} on {}), behaviour score {}, within outcomes {}",
            b.branch,
            s.merit,
            s.sigma,
            pct(m.success_rate),
            pct(m.collision_rate),
            pct(m.timeout_rate),
            m.task.in_words(),
            s.score.map_or("none".into(), |x| format!("{x:.1}")),
            conduct.map_or("none".into(), |(x, n)| format!("{x:+.1} over {n} clip(s)"))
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
