//! The reflection's stated rule for choosing a stage's branch, shared by the heuristic
//! reflector and the training loop's fallback (and stated in the reflector's prompt):
//!
//! 1. Each branch is measured on its target test (the same episodes for every branch),
//!    or on its own test when the run has none: merit = SR − 1.5 CR − 0.5 TOR.
//! 2. The leader has the highest merit (ties: the lower id).
//! 3. A branch is *within the noise* of the leader when its merit is no more than one
//!    standard error of the difference below the leader's: √(σ_a² + σ_b²), σ the
//!    binomial standard error of a success rate, √(p(1 − p)/n), with p taken as
//!    (successes + ½)/(n + 1) so that 0 % and 100 % still carry noise.
//! 4. Among the leader and the branches within its noise, the highest mean behaviour
//!    score decides (an unscored branch ranks below any scored one); equal scores go to
//!    the higher merit (then the lower id).

use crate::context::BranchReport;
use crate::tasks::TaskMetrics;

/// How the rule sees one branch.
#[derive(Debug, Clone, PartialEq)]
pub struct Standing {
    /// Branch id.
    pub branch: u32,
    /// The metrics it is measured on (pooled target test, else its own test).
    pub measured: TaskMetrics,
    /// SR − 1.5 CR − 0.5 TOR on them.
    pub merit: f64,
    /// Binomial standard error of the success rate there.
    pub sigma: f64,
    /// Mean behaviour score.
    pub score: Option<f64>,
}

/// The rule's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// The chosen branch id.
    pub chosen: u32,
    /// The branches within the leader's noise, the leader first (one: a clear lead).
    pub tied: Vec<u32>,
    /// Whether the behaviour score decided: branches were within the noise and the
    /// chosen one's score is strictly the best among them.
    pub by_score: bool,
    /// Why, in one sentence.
    pub why: String,
}

/// SR − 1.5 CR − 0.5 TOR.
pub fn merit(m: &TaskMetrics) -> f64 {
    m.success_rate - 1.5 * m.collision_rate - 0.5 * m.timeout_rate
}

/// The binomial standard error of `m`'s success rate (see the module documentation).
pub fn sigma(m: &TaskMetrics) -> f64 {
    let n = f64::from(m.episodes.max(1));
    let p = (m.success_rate * n + 0.5) / (n + 1.0);
    (p * (1.0 - p) / n).sqrt()
}

/// How the rule sees `b`.
pub fn standing(b: &BranchReport) -> Standing {
    let measured =
        TaskMetrics::pooled("the target test", &b.target).unwrap_or_else(|| b.metrics.clone());
    Standing {
        branch: b.branch,
        merit: merit(&measured),
        sigma: sigma(&measured),
        score: b.mean_score,
        measured,
    }
}

/// The branch the rule chooses among `branches` (None when there is none).
pub fn choose(branches: &[BranchReport]) -> Option<Choice> {
    let all: Vec<Standing> = branches.iter().map(standing).collect();
    let leader = all
        .iter()
        .max_by(|a, b| a.merit.total_cmp(&b.merit).then(b.branch.cmp(&a.branch)))?;
    let mut tied: Vec<&Standing> = all
        .iter()
        .filter(|s| {
            s.branch == leader.branch
                || s.merit >= leader.merit - (leader.sigma.powi(2) + s.sigma.powi(2)).sqrt()
        })
        .collect();
    tied.sort_by(|a, b| b.merit.total_cmp(&a.merit).then(a.branch.cmp(&b.branch)));
    let best = tied
        .iter()
        .max_by(|a, b| {
            let key = |s: &Standing| s.score.unwrap_or(f64::NEG_INFINITY);
            key(a)
                .total_cmp(&key(b))
                .then(a.merit.total_cmp(&b.merit))
                .then(b.branch.cmp(&a.branch))
        })
        .copied()
        .unwrap_or(leader);
    // The score decided when it is strictly the best among the tied (otherwise equal
    // or missing scores left it to the merit).
    let key = |s: &Standing| s.score.unwrap_or(f64::NEG_INFINITY);
    let by_score = tied.len() > 1
        && best.score.is_some()
        && tied
            .iter()
            .all(|s| s.branch == best.branch || key(s) < key(best));
    let m = &best.measured;
    let figures = format!(
        "SR {:.0}%, CR {:.0}%, TOR {:.0}% on {}",
        100.0 * m.success_rate,
        100.0 * m.collision_rate,
        100.0 * m.timeout_rate,
        m.task
    );
    let why = if tied.len() == 1 {
        format!(
            "Branch {} leads on merit beyond the noise of every other branch ({figures}).",
            best.branch
        )
    } else if by_score {
        let others: Vec<String> = tied
            .iter()
            .filter(|s| s.branch != best.branch)
            .map(|s| {
                format!(
                    "{} ({})",
                    s.branch,
                    s.score
                        .map_or("unscored".into(), |x| format!("score {x:.1}"))
                )
            })
            .collect();
        format!(
            "Branch {} is within one standard error of the best merit ({figures}) and drove best in its clips (score {:.1} against {}).",
            best.branch,
            best.score.unwrap_or(0.0),
            others.join(", ")
        )
    } else {
        format!(
            "Branch {} has the best merit ({figures}); the branches within its noise drove no better in their clips (equal or no behaviour scores).",
            best.branch
        )
    };
    Some(Choice {
        chosen: best.branch,
        tied: tied.iter().map(|s| s.branch).collect(),
        by_score,
        why,
    })
}
