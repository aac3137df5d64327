//! The embedded default backend: a seeded, rule-based design expert for every role.
//!
//! It reads exactly what a VLM is sent — the prompt text — and works from the
//! ```` ```json context ```` block every prompt ends with (the numbers: metrics, component
//! trajectories, variables, task set). It does **not** look at images: clip frames are
//! ignored, and the scorer judges a clip by its summary numbers instead. It answers in the
//! same form a model would (reasoning text plus a fenced Rhai script or JSON block), so
//! the shared parsers run on its replies. The same request and seed give the same reply;
//! different seeds give the N_G parallel samples their diversity, scaled by temperature.

mod terms;

pub use terms::{Term, Variant, TERMS};

use crate::context::*;
use crate::parse::code_blocks;
use crate::prompts::CONTEXT_TAG;
use crate::vlm::{Role, Speaker, Usage, Vlm, VlmError, VlmRequest, VlmResponse};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::fmt::Write as _;
use std::time::Instant;

/// The heuristic backend (stateless; all randomness comes from the request's seed).
#[derive(Debug, Clone, Copy, Default)]
pub struct Heuristic;

/// The tag of the block a repair request carries (`{"error": ..., "missing": [...]}`).
pub const REPAIR_TAG: &str = "repair";

#[derive(Debug, Default, Deserialize)]
struct RepairData {
    #[serde(default)]
    missing: Vec<String>,
}

impl Vlm for Heuristic {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        let start = Instant::now();
        let salt = (req.role as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng =
            ChaCha8Rng::seed_from_u64(req.sampling.seed ^ salt ^ ((req.key.attempt as u64) << 48));
        let jitter = 0.25 * req.sampling.temperature.clamp(0.0, 2.0);
        let mut h = Helper {
            rng: &mut rng,
            jitter,
        };
        let text = match req.role {
            Role::Orchestrator => orchestrate(&context(req)?),
            Role::RewardAnalyst => analyse_reward(&context(req)?),
            Role::CurriculumAnalyst => analyse_curriculum(&context(req)?),
            Role::RewardGenerator => {
                let repair: RepairData = block(req, REPAIR_TAG).unwrap_or_default();
                generate_reward(&context(req)?, &repair.missing, req.sampling.seed, &mut h)
            }
            Role::CurriculumGenerator => generate_curriculum(&context(req)?, &mut h),
            Role::Scorer => score(&context(req)?, &mut h),
            Role::Reflector => reflect(&context(req)?, &mut h),
        };
        Ok(VlmResponse {
            text,
            usage: Usage::default(),
            latency: start.elapsed(),
        })
    }

    fn name(&self) -> String {
        "heuristic".into()
    }
}

struct Helper<'a> {
    rng: &'a mut ChaCha8Rng,
    jitter: f64,
}

impl Helper<'_> {
    /// `x` scaled by a random factor in [1 - jitter, 1 + jitter].
    fn vary(&mut self, x: f64) -> f64 {
        if self.jitter == 0.0 {
            return x;
        }
        x * (1.0 + self.rng.random_range(-self.jitter..=self.jitter))
    }
    fn pick(&mut self, n: usize) -> usize {
        if n <= 1 || self.jitter == 0.0 {
            0
        } else {
            self.rng.random_range(0..n)
        }
    }
}

fn block<T: DeserializeOwned>(req: &VlmRequest, tag: &str) -> Option<T> {
    for m in req
        .messages
        .iter()
        .rev()
        .filter(|m| m.role == Speaker::User)
    {
        if let Ok(blocks) = code_blocks(&m.text()) {
            if let Some(b) = blocks
                .iter()
                .rev()
                .find(|b| b.lang == "json" && b.tag == tag)
            {
                return serde_json::from_str(&b.body).ok();
            }
        }
    }
    None
}

fn context<T: DeserializeOwned>(req: &VlmRequest) -> Result<T, VlmError> {
    for m in req
        .messages
        .iter()
        .rev()
        .filter(|m| m.role == Speaker::User)
    {
        let Ok(blocks) = code_blocks(&m.text()) else {
            continue;
        };
        if let Some(b) = blocks
            .iter()
            .rev()
            .find(|b| b.lang == "json" && b.tag == CONTEXT_TAG)
        {
            return serde_json::from_str(&b.body).map_err(|e| VlmError::Unanswerable {
                backend: "heuristic",
                role: req.role,
                message: format!(
                    "the context block does not match the {} context: {e}",
                    req.role
                ),
            });
        }
    }
    Err(VlmError::Unanswerable {
        backend: "heuristic",
        role: req.role,
        message: "the prompt has no ```json context block to work from".into(),
    })
}

/// Episode-weighted SR, CR, TOR, off-road rate over `metrics` (zeros when empty).
fn rates(metrics: &[TaskMetrics]) -> (f64, f64, f64, f64) {
    TaskMetrics::pooled("", metrics).map_or((0.0, 0.0, 0.0, 0.0), |m| {
        (
            m.success_rate,
            m.collision_rate,
            m.timeout_rate,
            m.off_road_rate,
        )
    })
}

fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

fn json_block(value: &serde_json::Value) -> String {
    format!(
        "```json\n{}\n```\n",
        serde_json::to_string_pretty(value).unwrap_or_default()
    )
}

/// Difficulty level of a task: density index + second-level index (0..=5).
fn level(task: &str) -> Option<usize> {
    let t: ogr_sim::Task = task.parse().ok()?;
    Some(t.density.index() + t.mode.index())
}

/// Whether `task` lies in the `verdict`'s direction from `from`: harder tasks dominate
/// it in both levels, easier ones are dominated by it, holding keeps it.
fn toward(from: &str, task: &str, verdict: Verdict) -> bool {
    let (Ok(h), Ok(x)) = (from.parse::<ogr_sim::Task>(), task.parse::<ogr_sim::Task>()) else {
        return false;
    };
    let (hd, hm, d, m) = (
        h.density.index(),
        h.mode.index(),
        x.density.index(),
        x.mode.index(),
    );
    match verdict {
        Verdict::Advance => d >= hd && m >= hm,
        Verdict::Retreat => d <= hd && m <= hm,
        Verdict::Hold => (d, m) == (hd, hm),
    }
}

// ---------------------------------------------------------------- orchestrator

fn orchestrate(ctx: &OrchestratorContext) -> String {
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

// ---------------------------------------------------------------- reward analyst

fn analyse_reward(ctx: &RewardAnalystContext) -> String {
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
    let mut names: Vec<&str> = vec![
        "progress",
        "speed",
        "safety",
        "headway",
        "lane_keeping",
        "comfort",
        "terminal",
    ];
    if ctx.scenario.name == "intersection" {
        names.push("yielding");
    } else {
        names.push("lane_change");
    }
    if sr >= 0.8 || mentions(&["comfort", "smooth"]) {
        names.push("lateral_comfort");
    }
    let mut terms_out = Vec::new();
    for name in names {
        let Some(t) = terms::term(name) else { continue };
        let mut e: f64 = 1.0;
        match name {
            "progress" | "speed" => {
                e *= 1.0 + 2.0 * tor;
                if mentions(&["stall", "progress", "timeout"]) {
                    e *= 1.3;
                }
            }
            "safety" | "headway" | "yielding" => {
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
        if let Some(c) = ctx.trajectories.iter().find(|c| c.name == name) {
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
            kind: t.kind.into(),
            range: [
                t.range[0] * t.base_weight * e,
                t.range[1] * t.base_weight * e,
            ]
            .map(|x| (x * 1000.0).round() / 1000.0),
            emphasis: (e.clamp(0.1, 10.0) * 100.0).round() / 100.0,
        });
    }
    if cr >= 0.25 {
        diagnosis.push_str("Collisions are the main failure: safety, headway and the collision penalty get more weight. ");
    }
    if tor >= 0.25 {
        diagnosis.push_str("Timeouts show the policy stalls: progress, speed and the timeout penalty get more weight. ");
    }
    if off >= 0.2 {
        diagnosis.push_str("The ego leaves the road: lane keeping gets more weight. ");
    }
    let analysis = RewardAnalysis {
        diagnosis: diagnosis.trim().to_string(),
        terms: terms_out,
    };
    let mut out = format!("Objective: {}\n\n{}\n\n", ctx.objective, analysis.diagnosis);
    out.push_str(&json_block(
        &serde_json::to_value(&analysis).unwrap_or_default(),
    ));
    out
}

// ---------------------------------------------------------------- reward generator

fn generate_reward(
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

// ---------------------------------------------------------------- curriculum analyst

fn analyse_curriculum(ctx: &CurriculumAnalystContext) -> String {
    let trained: Vec<&TaskWeight> = ctx
        .previous_curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .collect();
    let easiest: Vec<String> = ctx.scenario.tasks.iter().take(2).cloned().collect();
    if ctx.metrics.is_empty() || trained.is_empty() {
        let a = CurriculumAnalysis {
            assessment: "No curriculum has been trained yet; begin with the easiest tasks.".into(),
            verdict: Verdict::Hold,
            focus_tasks: easiest,
        };
        return format!(
            "{}\n\n{}",
            a.assessment,
            json_block(&serde_json::to_value(&a).unwrap_or_default())
        );
    }
    let hardest = trained
        .iter()
        .max_by_key(|t| level(&t.task).unwrap_or(0))
        .map(|t| t.task.clone())
        .unwrap_or_default();
    let hard_metrics = ctx.metrics.iter().find(|m| m.task == hardest);
    let (sr, cr, tor, _) = rates(&ctx.metrics);
    let hard_sr = hard_metrics.map_or(sr, |m| m.success_rate);
    let verdict = if hard_sr >= 0.8 && cr < 0.15 {
        Verdict::Advance
    } else if sr < 0.3 {
        Verdict::Retreat
    } else {
        Verdict::Hold
    };
    let mut worst: Vec<&TaskMetrics> = ctx.metrics.iter().collect();
    worst.sort_by(|a, b| a.success_rate.total_cmp(&b.success_rate));
    let focus: Vec<String> = match verdict {
        Verdict::Hold => worst.iter().take(2).map(|m| m.task.clone()).collect(),
        Verdict::Advance | Verdict::Retreat => {
            let current = level(&hardest).unwrap_or(0) as i64;
            let target = if verdict == Verdict::Advance {
                current + 1
            } else {
                current - 1
            }
            .max(0) as usize;
            ctx.scenario
                .tasks
                .iter()
                .filter(|t| level(t) == Some(target) && toward(&hardest, t, verdict))
                .cloned()
                .collect()
        }
    };
    let assessment = format!(
        "On the last curriculum the policy reached SR {}, CR {}, TOR {} overall and SR {} on its hardest task {}. {}",
        pct(sr),
        pct(cr),
        pct(tor),
        pct(hard_sr),
        hardest,
        match verdict {
            Verdict::Advance => "It has mastered this difficulty: advance.",
            Verdict::Retreat => "The difficulty is beyond it: retreat to easier tasks.",
            Verdict::Hold => "It is still learning this difficulty: hold and focus on the weakest tasks.",
        }
    );
    let a = CurriculumAnalysis {
        assessment,
        verdict,
        focus_tasks: focus,
    };
    format!(
        "{}\n\n{}",
        a.assessment,
        json_block(&serde_json::to_value(&a).unwrap_or_default())
    )
}

// ---------------------------------------------------------------- curriculum generator

/// Weight (before normalising) of each lighter density a curriculum rehearses.
const REHEARSAL: f64 = 0.05;

/// Weight (before normalising) of the weakest target-test task of the densest traffic.
const WEAKEST_TARGET: f64 = 0.25;

/// The parent's weakest target-test task in the target's densest traffic (success rate
/// below 80 %), when the curriculum's `main` tasks are in that traffic already and it
/// is not one of them.
fn weakest_target_task(ctx: &CurriculumGeneratorContext, main: &[String]) -> Option<String> {
    let density = |t: &str| t.parse::<ogr_sim::Task>().ok().map(|t| t.density.index());
    let densest = ctx.scenario.tasks.iter().filter_map(|t| density(t)).max()?;
    if !main.iter().any(|t| density(t) == Some(densest)) {
        return None;
    }
    ctx.target
        .iter()
        .filter(|m| density(&m.task) == Some(densest) && m.success_rate < 0.8)
        .filter(|m| !main.contains(&m.task))
        .min_by(|a, b| a.success_rate.total_cmp(&b.success_rate))
        .map(|m| m.task.clone())
}

fn generate_curriculum(ctx: &CurriculumGeneratorContext, h: &mut Helper<'_>) -> String {
    let current = ctx
        .previous_curriculum
        .iter()
        .filter(|t| t.weight > 0.0)
        .filter_map(|t| level(&t.task))
        .max();
    let max_level = ctx
        .scenario
        .tasks
        .iter()
        .filter_map(|t| level(t))
        .max()
        .unwrap_or(0);
    let target = match (current, ctx.analysis.verdict) {
        (None, _) => 0,
        (Some(c), Verdict::Advance) => (c + 1).min(max_level),
        (Some(c), Verdict::Hold) => c,
        (Some(c), Verdict::Retreat) => c.saturating_sub(1),
    };
    let at = |l: usize| -> Vec<String> {
        ctx.scenario
            .tasks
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
        .max_by_key(|t| level(&t.task).unwrap_or(0))
        .map(|t| t.task.clone());
    let mut main: Vec<String> = at(target);
    if let Some(h) = &hardest {
        let near: Vec<String> = main
            .iter()
            .filter(|t| toward(h, t, ctx.analysis.verdict))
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
            .filter(|t| t.weight > 0.0 && level(&t.task).is_some_and(|l| l < target))
            .map(|t| t.task.clone())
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
        if ctx.scenario.tasks.contains(t) && level(t).is_some_and(|l| l <= target) {
            add(t, h.vary(0.2), &mut weights);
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
    for t in &ctx.scenario.tasks {
        let Some(d) = density(t) else { continue };
        let covered = weights.iter().any(|(w, _)| density(w) == Some(d));
        let easiest_of_density = ctx
            .scenario
            .tasks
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
        "Verdict {:?}: the next stage trains at difficulty level {target} (density index + second-level index), with some weight on the level below to keep earlier skills.\n\n",
        ctx.analysis.verdict
    );
    out.push_str(&json_block(&serde_json::json!({ "tasks": tasks })));
    out
}

// ---------------------------------------------------------------- scorer

fn score(ctx: &ScorerContext, h: &mut Helper<'_>) -> String {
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

// ---------------------------------------------------------------- reflector

fn reflect(ctx: &ReflectorContext, h: &mut Helper<'_>) -> String {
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
