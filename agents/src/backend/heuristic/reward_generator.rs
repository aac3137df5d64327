//! The heuristic reward generator: a Rhai script writing each blueprint term with a
//! variant the registry can serve (seeded choice and weights), proposing the variables
//! an ideal form would need.

use super::{json_block, terms, Helper, Variant};
use crate::context::RewardGeneratorContext;
use std::fmt::Write as _;

pub(super) fn generate_reward(
    ctx: &RewardGeneratorContext,
    missing: &[String],
    seed: u64,
    h: &mut Helper<'_>,
) -> String {
    let available =
        |v: &str| ctx.variables.iter().any(|x| x.name == v) && !missing.iter().any(|m| m == v);
    let progress_emphasis = ctx
        .analysis
        .terms
        .iter()
        .find(|t| t.name == "progress")
        .map_or(1.0, |t| t.emphasis);
    let mut components = Vec::new();
    let mut skipped = Vec::new();
    let mut proposals = Vec::new();
    for spec in &ctx.analysis.terms {
        let Some(term) = terms::term(&spec.name) else {
            skipped.push(format!("`{}` (no expression known for it)", spec.name));
            continue;
        };
        let usable: Vec<&Variant> = term
            .variants
            .iter()
            .filter(|v| v.reads.iter().all(|r| available(r)))
            .collect();
        if usable.is_empty() {
            if let Some([name, ty, unit, meaning, compute]) = term.wants {
                if !ctx.variables.iter().any(|x| x.name == name) {
                    proposals.push(serde_json::json!({"name": name, "type": ty, "unit": unit, "meaning": meaning, "compute": compute}));
                }
            }
            skipped.push(format!(
                "`{}` (needs a variable the registry lacks)",
                spec.name
            ));
            continue;
        }
        let variant = usable[h.pick(usable.len())];
        let w = h.vary(term.base_weight * spec.emphasis);
        let time_w = h.vary(progress_emphasis);
        components.push((term.name, terms::fill(variant, w, time_w), spec.emphasis));
    }
    if components.is_empty() {
        // Nothing in the blueprint can be written over these variables: fall back to
        // the plainest shaping the registry allows.
        for name in ["progress", "safety", "terminal"] {
            if let Some(term) = terms::term(name) {
                if let Some(v) = term
                    .variants
                    .iter()
                    .find(|v| v.reads.iter().all(|r| available(r)))
                {
                    components.push((term.name, terms::fill(v, term.base_weight, 1.0), 1.0));
                }
            }
        }
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "I went through the {} proposed terms.",
        ctx.analysis.terms.len()
    );
    for (name, _, e) in &components {
        let _ = writeln!(out, "- include `{name}` (emphasis {e})");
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
    for (name, expr, _) in &components {
        let _ = writeln!(out, "        {name}: {expr},");
    }
    out.push_str("    }\n}\n```\n");
    if !proposals.is_empty() {
        out.push_str(
            "\nA term I would like needs an observation the registry does not have yet:\n\n",
        );
        out.push_str(&json_block(
            &serde_json::json!({ "new_variables": proposals }),
        ));
    }
    out
}
