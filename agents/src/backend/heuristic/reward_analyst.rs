//! The heuristic reward analyst: a blueprint of terms from the term library. With a
//! plan that directs (an orchestrator's), each term's emphasis is the plan's factor for
//! it (1 when the plan does not name it, damped then when it dominates or never
//! varies), and every term the plan names joins the blueprint. Without one (the
//! ablation), it works from its own reading of the outcomes: each term emphasised by
//! the failure it addresses, and damped when it dominates or never varies.

use super::{json_block, pct, rates, terms};
use crate::context::{RewardAnalysis, RewardAnalystContext, TermSpec};
use std::fmt::Write as _;

pub(super) fn analyse_reward(ctx: &RewardAnalystContext) -> String {
    let (sr, cr, tor, off) = rates(&ctx.metrics);
    let objective = ctx.objective.to_ascii_lowercase();
    let mentions = |words: &[&str]| words.iter().any(|w| objective.contains(w));
    let mut diagnosis = String::new();
    if ctx.trajectories.is_empty() {
        diagnosis.push_str("No reward has been trained with yet; start from a balanced reward with dense progress and safety shaping. ");
    } else {
        let _ = write!(
            diagnosis,
            "Outcomes: SR {}, CR {}, TOR {}, off-road {}. ",
            pct(sr),
            pct(cr),
            pct(tor),
            pct(off)
        );
    }
    let total_abs: f64 = ctx.trajectories.iter().map(|c| c.mean.abs()).sum();
    let mut names: Vec<&str> = terms::core_names().collect();
    if ctx.scenario.name == "intersection" {
        names.push("yielding");
    } else {
        // Multi-lane roads: lane changes are purposeful and accept only safe gaps.
        names.push("lane_change");
        names.push("gap_acceptance");
    }
    if sr >= 0.8 || mentions(&["comfort", "smooth"]) {
        names.push("lateral_comfort");
    }
    let plan = &ctx.plan;
    let directed = plan.directs();
    for c in &plan.reward_changes {
        if let Some(t) = terms::term(&c.term) {
            if !names.contains(&t.name) {
                names.push(t.name);
            }
        }
    }
    let mut terms_out = Vec::new();
    for name in names {
        let Some(t) = terms::term(name) else { continue };
        let planned = plan.factor(name);
        let mut e: f64 = planned.unwrap_or(1.0);
        match name {
            _ if directed => {}
            "progress" | "speed" => {
                e *= 1.0 + 2.0 * tor;
                if mentions(&["stall", "progress", "timeout"]) {
                    e *= 1.3;
                }
            }
            "collision" | "leader_safety" | "headway" | "yielding" | "gap_acceptance" => {
                e *= 1.0 + 3.0 * cr;
                if mentions(&["collision", "safety", "safe"]) {
                    e *= 1.3;
                }
            }
            "lane_keeping" => e *= 1.0 + 3.0 * off,
            "comfort" | "lateral_comfort" => {
                e *= if sr >= 0.8 { 1.5 } else { 0.7 };
            }
            "terminal" => e *= 1.0 + tor + cr,
            _ => {}
        }
        if let Some(c) = ctx
            .trajectories
            .iter()
            .find(|c| c.name == name && planned.is_none())
        {
            let share = if total_abs > 0.0 {
                c.mean.abs() / total_abs
            } else {
                0.0
            };
            if share > 0.6 && ctx.trajectories.len() > 2 {
                e *= 0.5;
                let _ = write!(
                    diagnosis,
                    "`{name}` dominates the return ({} of its magnitude); scale it down. ",
                    pct(share)
                );
            } else if (c.max - c.min).abs() < 1e-9 && c.episodes > 1 {
                e *= 0.7;
                let _ = write!(
                    diagnosis,
                    "`{name}` never varies across episodes, so it teaches little. "
                );
            }
        }
        terms_out.push(TermSpec {
            name: name.into(),
            meaning: t.meaning.into(),
            kind: t.kind.name().into(),
            range: [
                t.range[0] * t.base_weight * e,
                t.range[1] * t.base_weight * e,
            ]
            .map(|x| (x * 1000.0).round() / 1000.0),
            emphasis: (e.clamp(0.1, 10.0) * 100.0).round() / 100.0,
        });
    }
    if directed {
        let _ = write!(
            diagnosis,
            "The plan diagnoses {}; its reward changes set the emphases. ",
            if plan.diagnosis.is_empty() {
                "no failure by name"
            } else {
                &plan.diagnosis
            }
        );
    } else if cr >= 0.25 {
        diagnosis.push_str("Collisions are the main failure: the collision cost, the leader's time to collision, headway and gap acceptance get more weight. ");
    }
    if tor >= 0.25 && !directed {
        diagnosis.push_str("Timeouts show the policy stalls: progress, speed and the timeout penalty get more weight. ");
    }
    if off >= 0.2 && !directed {
        diagnosis.push_str("The ego leaves the road: lane keeping gets more weight. ");
    }
    let serves_plan = if directed {
        let carried: Vec<String> = plan
            .reward_changes
            .iter()
            .filter(|c| terms_out.iter().any(|t| t.name == c.term))
            .map(|c| format!("{} ×{}", c.term, c.factor))
            .collect();
        format!(
            "It carries the plan's changes ({}); the terms the plan does not name keep emphasis 1.",
            if carried.is_empty() {
                "none".to_string()
            } else {
                carried.join(", ")
            }
        )
    } else {
        String::new()
    };
    let analysis = RewardAnalysis {
        diagnosis: diagnosis.trim().to_string(),
        terms: terms_out,
        serves_plan,
    };
    let mut out = format!("Objective: {}\n\n{}\n\n", ctx.objective, analysis.diagnosis);
    out.push_str(&json_block(
        &serde_json::to_value(&analysis).unwrap_or_default(),
    ));
    out
}
