//! The heuristic reward generator: a Rhai script writing each blueprint term with a
//! variant the registry can serve (seeded choice and weights) on the library's common
//! scale ([`terms::Scales`]), so that it orders the outcomes by construction; proposing
//! the variables the best form of a term would need; and, when a judge sends the reward
//! back because its outcomes are out of order, moving the scales the way the violation
//! asks. The plan's reward changes are carried out on the blueprint first
//! ([`with_plan`]), so the term weights move as the plan says within that scheme.

use super::{json_block, terms, Helper, Variant};
use crate::context::{Plan, RewardGeneratorContext, TermSpec};
use serde::Deserialize;
use std::fmt::Write as _;

/// One pair of outcomes a judge found out of order (`worse` returned as much as
/// `better`), as the repair block carries it.
#[derive(Debug, Clone, Default, Deserialize)]
pub(super) struct Violation {
    /// The outcome that should return more ("success", "timeout", "stopped").
    #[serde(default)]
    pub better: String,
    /// The outcome that returned as much or more.
    #[serde(default)]
    pub worse: String,
}

/// What the judge's part of a repair block says.
#[derive(Debug, Clone, Default, Deserialize)]
pub(super) struct Judgement {
    /// The pairs out of order.
    #[serde(default)]
    pub violations: Vec<Violation>,
}

/// How the scales move after `judgements` (one per earlier attempt): a collision that
/// pays as much as another outcome doubles the collision cost; a stop or a timeout that
/// pays as much as driving on raises progress (and the timeout cost, when it rivals a
/// success) and halves the shaping. Returns the factors on the collision cost, progress,
/// the timeout cost and the shaping.
fn corrections(judgements: &[Judgement]) -> (f64, f64, f64, f64) {
    let (mut collision, mut progress, mut timeout, mut shaping) = (1.0, 1.0, 1.0, 1.0);
    for j in judgements {
        let v = &j.violations;
        if v.iter().any(|v| v.worse == "collision") {
            collision *= 2.0;
        }
        if v.iter()
            .any(|v| matches!(v.worse.as_str(), "timeout" | "stopped"))
        {
            progress *= 1.5;
            shaping *= 0.5;
        }
        if v.iter()
            .any(|v| v.better == "success" && v.worse == "timeout")
        {
            timeout *= 1.3;
        }
    }
    (collision, progress, timeout, shaping)
}

fn emphasis(terms: &[TermSpec], name: &str) -> f64 {
    terms
        .iter()
        .find(|t| t.name == name)
        .map_or(1.0, |t| t.emphasis)
}

/// The blueprint `terms` with `plan`'s reward changes carried out: a term the plan
/// strengthens gets at least its factor as emphasis, one it weakens at most its factor,
/// and a library term the plan names but the blueprint lacks joins at the plan's factor.
fn with_plan(terms: &[TermSpec], plan: &Plan) -> Vec<TermSpec> {
    let mut out = terms.to_vec();
    for c in &plan.reward_changes {
        match out.iter_mut().find(|t| t.name == c.term) {
            Some(t) => {
                if (c.factor > 1.0 && t.emphasis < c.factor)
                    || (c.factor < 1.0 && t.emphasis > c.factor)
                {
                    t.emphasis = c.factor;
                }
            }
            None => {
                if let Some(term) = terms::term(&c.term) {
                    out.push(TermSpec {
                        name: term.name.into(),
                        meaning: term.meaning.into(),
                        kind: term.kind.name().into(),
                        range: term.range.map(|x| x * term.base_weight * c.factor),
                        emphasis: c.factor,
                    });
                }
            }
        }
    }
    out
}

pub(super) fn generate_reward(
    ctx: &RewardGeneratorContext,
    missing: &[String],
    judgements: &[Judgement],
    seed: u64,
    h: &mut Helper<'_>,
) -> String {
    let available =
        |v: &str| ctx.variables.iter().any(|x| x.name == v) && !missing.iter().any(|m| m == v);
    let known = |v: &str| ctx.variables.iter().any(|x| x.name == v);
    let (fix_collision, fix_progress, fix_timeout, fix_shaping) = corrections(judgements);
    let spec = &with_plan(&ctx.analysis.terms, &ctx.plan);
    let scales = terms::Scales::new(
        h.vary(emphasis(spec, "progress")) * fix_progress,
        emphasis(spec, "terminal") * fix_timeout,
        emphasis(spec, "collision") * fix_collision,
    );
    // Choose a variant and a weight for every term, then fit the shaping to its budget.
    let mut chosen: Vec<(&terms::Term, &Variant, f64, f64)> = Vec::new();
    let mut skipped = Vec::new();
    let mut proposals = Vec::new();
    for s in spec {
        let Some(term) = terms::term(&s.name) else {
            skipped.push(format!("`{}` (no expression known for it)", s.name));
            continue;
        };
        for [name, ty, unit, meaning, compute] in term.wants {
            if !known(name)
                && !proposals
                    .iter()
                    .any(|p: &serde_json::Value| p["name"] == *name)
            {
                proposals.push(serde_json::json!({"name": name, "type": ty, "unit": unit, "meaning": meaning, "compute": compute}));
            }
        }
        let usable: Vec<&Variant> = term
            .variants
            .iter()
            .filter(|v| v.reads.iter().all(|r| available(r)))
            .collect();
        if usable.is_empty() {
            skipped.push(format!(
                "`{}` (needs a variable the registry lacks)",
                s.name
            ));
            continue;
        }
        // The best usable form when the best form is usable, else a seeded choice.
        let variant = if std::ptr::eq(usable[0], &term.variants[0]) {
            usable[0]
        } else {
            usable[h.pick(usable.len())]
        };
        let w = h.vary(term.base_weight * s.emphasis);
        chosen.push((term, variant, w, s.emphasis));
    }
    if chosen.is_empty() {
        // Nothing in the blueprint can be written over these variables: the plainest
        // reward the registry allows.
        for name in ["progress", "collision", "terminal"] {
            if let Some(term) = terms::term(name) {
                if let Some(v) = term
                    .variants
                    .iter()
                    .find(|v| v.reads.iter().all(|r| available(r)))
                {
                    chosen.push((term, v, term.base_weight, 1.0));
                }
            }
        }
    }
    let shaping: f64 = chosen
        .iter()
        .filter(|c| c.0.kind.shapes())
        .map(|c| c.2)
        .sum();
    let fit = (terms::DENSE_BUDGET / shaping.max(1e-9)).min(1.0) * fix_shaping;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "I went through the {} proposed terms. Scales: progress {} over the route, success {}, timeout -{}, collision -{}; shaping weights scaled by {:.2} to stay within their budget.",
        spec.len(),
        terms::lit(scales.progress),
        terms::lit(scales.success),
        terms::lit(scales.timeout),
        terms::lit(scales.collision),
        fit
    );
    if !ctx.plan.reward_changes.is_empty() {
        let moves: Vec<String> = ctx
            .plan
            .reward_changes
            .iter()
            .map(|c| format!("{} ×{}", c.term, c.factor))
            .collect();
        let _ = writeln!(
            out,
            "The plan ({}) asks for {}; the weights below carry it out.",
            if ctx.plan.diagnosis.is_empty() {
                "no diagnosis"
            } else {
                &ctx.plan.diagnosis
            },
            moves.join(", ")
        );
    }
    if !judgements.is_empty() {
        out.push_str("The last reward ordered the outcomes wrongly, so I moved the scales as the violations ask.\n");
    }
    for (term, _, _, e) in &chosen {
        let _ = writeln!(out, "- include `{}` (emphasis {e})", term.name);
    }
    for s in &skipped {
        let _ = writeln!(out, "- leave out {s}");
    }
    out.push_str("\n```rhai\n");
    let _ = writeln!(
        out,
        "// Reward for stage {} (sample seed {seed}).",
        ctx.stage
    );
    let _ = writeln!(out, "// {}", ctx.analysis.diagnosis.replace('\n', " "));
    out.push_str("fn reward(obs) {\n    #{\n");
    for (term, variant, w, _) in &chosen {
        let w = if term.kind.shapes() { w * fit } else { *w };
        let _ = writeln!(
            out,
            "        {}: {},",
            term.name,
            terms::fill(variant, w, &scales)
        );
    }
    out.push_str("    }\n}\n```\n");
    if !proposals.is_empty() {
        out.push_str(
            "\nThe best form of some terms needs observations the registry does not have yet:\n\n",
        );
        out.push_str(&json_block(
            &serde_json::json!({ "new_variables": proposals }),
        ));
    }
    out
}
