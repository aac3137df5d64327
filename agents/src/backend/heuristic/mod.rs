//! The embedded default backend: a seeded, rule-based design expert for every role.
//!
//! It reads exactly what a VLM is sent — the prompt text — and works from the
//! ```` ```json context ```` block every prompt ends with (the numbers: metrics, component
//! trajectories, variables, task set). It does **not** look at images: clip frames are
//! ignored, and the scorer judges a clip by its behaviour summary instead. It answers in the
//! same form a model would (reasoning text plus a fenced Rhai script or JSON block), so
//! the shared parsers run on its replies. The same request and seed give the same reply;
//! different seeds give the N_G parallel samples their diversity, scaled by temperature.

mod curriculum_analyst;
mod curriculum_generator;
mod orchestrator;
mod reflector;
mod reward_analyst;
mod reward_generator;
mod scorer;
mod terms;

pub use terms::{core_names, Term, Variant, TERMS};

use crate::context::Verdict;
use crate::parse::code_blocks;
use crate::prompts::{CONTEXT_TAG, REPAIR_TAG};
use crate::tasks::{Scope, TaskMetrics};
use crate::vlm::{Role, Speaker, Usage, Vlm, VlmError, VlmRequest, VlmResponse};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::time::Instant;

/// The heuristic backend (stateless; all randomness comes from the request's seed).
#[derive(Debug, Clone, Copy, Default)]
pub struct Heuristic;

/// A repair block (`{"error": ..., "missing": [...], "judge": {...}}`).
#[derive(Debug, Default, Deserialize)]
struct RepairData {
    #[serde(default)]
    missing: Vec<String>,
    #[serde(default)]
    judge: Option<reward_generator::Judgement>,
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
            Role::Orchestrator => orchestrator::orchestrate(&context(req)?),
            Role::RewardAnalyst => reward_analyst::analyse_reward(&context(req)?),
            Role::CurriculumAnalyst => curriculum_analyst::analyse_curriculum(&context(req)?),
            Role::RewardGenerator => {
                // Every repair of this conversation: the variables to do without and the
                // judge's verdicts on earlier replies.
                let repairs: Vec<RepairData> = blocks(req, REPAIR_TAG);
                let missing: Vec<String> = repairs.iter().flat_map(|r| r.missing.clone()).collect();
                let judged: Vec<reward_generator::Judgement> =
                    repairs.into_iter().filter_map(|r| r.judge).collect();
                reward_generator::generate_reward(
                    &context(req)?,
                    &missing,
                    &judged,
                    req.sampling.seed,
                    &mut h,
                )
            }
            Role::CurriculumGenerator => {
                curriculum_generator::generate_curriculum(&context(req)?, &mut h)
            }
            Role::Scorer => scorer::score(&context(req)?),
            Role::Reflector => reflector::reflect(&context(req)?),
        };
        Ok(VlmResponse {
            text,
            usage: Usage::default(),
            latency: start.elapsed(),
            truncated: false,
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

/// Every ```` ```json TAG ```` block of the user messages that parses, oldest first.
fn blocks<T: DeserializeOwned>(req: &VlmRequest, tag: &str) -> Vec<T> {
    let mut out = Vec::new();
    for m in req.messages.iter().filter(|m| m.role == Speaker::User) {
        if let Ok(found) = code_blocks(&m.text()) {
            out.extend(
                found
                    .iter()
                    .filter(|b| b.lang == "json" && b.tag == tag)
                    .filter_map(|b| serde_json::from_str(&b.body).ok()),
            );
        }
    }
    out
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
    TaskMetrics::pooled(Scope::Untested, metrics).map_or((0.0, 0.0, 0.0, 0.0), |m| {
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

/// Difficulty level of a task named in a prompt: density index + second-level index
/// The level of the scenario's hardest task (None for a task set of no levels).
fn top_level(scenario: &crate::context::ScenarioInfo) -> Option<usize> {
    scenario.tasks.iter().map(task_level).max()
}

/// (0..=5).
fn level(task: &str) -> Option<usize> {
    task.parse().ok().map(|t| task_level(&t))
}

/// Difficulty level of a task: density index + second-level index (0..=5).
fn task_level(t: &ogr_sim::Task) -> usize {
    t.density.index() + t.mode.index()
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
