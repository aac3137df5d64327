//! The reflection's stated rule for choosing a stage's branch, shared by the heuristic
//! reflector and the training loop's fallback (and stated in the reflector's prompt):
//!
//! 1. Each branch is measured on its target test (the same episodes for every branch),
//!    or on its own test when the run has none: merit = SR − 1.5 CR − 0.5 TOR.
//! 2. The leader has the highest merit (ties: the lower id).
//! 3. A branch is *within the noise* of the leader when the leader is not better beyond
//!    the sampling error. With both target tests' outcomes (the same episodes, in play
//!    order) the comparison is paired, episode by episode ([`PairedMerit`]): the leader
//!    is better when its mean merit difference per episode exceeds [`PAIRED_Z`]
//!    standard errors. Without them, the branch is within the noise when its merit is no
//!    more than one standard error of the difference below the leader's, √(σ_a² + σ_b²),
//!    σ the binomial standard error of a success rate, √(p(1 − p)/n), with p taken as
//!    (successes + ½)/(n + 1) so that 0 % and 100 % still carry noise.
//! 4. Among the leader and the branches within its noise, behaviour decides — judged
//!    *within an outcome*, so that it adds what the rates do not say: each clip's score
//!    is taken relative to the mean score of the stage's clips with the same outcome,
//!    and a branch's behaviour is the mean of its clips' relative scores
//!    ([`behaviour`]). The best-behaved tied branch is chosen when its edge over the
//!    leader exceeds one standard error of the difference (the spread of the stage's
//!    relative scores over the clips compared); otherwise the leader stays. A branch
//!    without scored clips has no behaviour and is not chosen by it.

use crate::context::BranchReport;
use crate::tasks::{Scope, TaskMetrics};
use ogr_sim::Outcome;

/// How many standard errors a paired merit difference must exceed to count: one-sided
/// 95 % under the normal approximation.
pub const PAIRED_Z: f64 = 1.645;

/// SR − 1.5 CR − 0.5 TOR.
pub fn merit(m: &TaskMetrics) -> f64 {
    m.success_rate - 1.5 * m.collision_rate - 0.5 * m.timeout_rate
}

/// One episode's merit, as [`merit`] weighs the rates: a success 1, a collision or
/// road departure −1.5, a timeout −0.5.
pub fn episode_merit(o: Outcome) -> f64 {
    match o {
        Outcome::Success => 1.0,
        Outcome::Collision | Outcome::OffRoad => -1.5,
        Outcome::Timeout => -0.5,
    }
}

/// The binomial standard error of `m`'s success rate (see the module documentation).
pub fn sigma(m: &TaskMetrics) -> f64 {
    let n = f64::from(m.episodes.max(1));
    let p = (m.success_rate * n + 0.5) / (n + 1.0);
    (p * (1.0 - p) / n).sqrt()
}

/// The merit difference of two policies that played the same episodes, `a` minus `b`:
/// its mean over the pairs and the standard error of that mean (the sample standard
/// deviation of the differences over √n; infinite with fewer than two pairs). Pairing
/// removes the episodes' own difficulty from the comparison: on a 36-episode test two
/// policies 1.5 points of SR apart are not told apart by their rates, but the pairs say
/// whether one wins the episodes the other loses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PairedMerit {
    /// Pairs compared.
    pub episodes: u32,
    /// Mean merit difference per episode.
    pub mean: f64,
    /// Its standard error.
    pub se: f64,
}

impl PairedMerit {
    /// The difference over `pairs` of outcomes (`a`'s, `b`'s) of the same episodes.
    pub fn of_pairs(pairs: impl IntoIterator<Item = (Outcome, Outcome)>) -> PairedMerit {
        let d: Vec<f64> = pairs
            .into_iter()
            .map(|(a, b)| episode_merit(a) - episode_merit(b))
            .collect();
        let n = d.len() as f64;
        let mean = if d.is_empty() {
            0.0
        } else {
            d.iter().sum::<f64>() / n
        };
        let se = if d.len() < 2 {
            f64::INFINITY
        } else {
            (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt()
        };
        PairedMerit {
            episodes: d.len() as u32,
            mean,
            se,
        }
    }

    /// The difference of two tests written as outcome letters in play order
    /// ([`BranchReport::target_outcomes`]); None when their lengths differ or a
    /// character is not an outcome's letter (then they are not the same episodes).
    pub fn of_letters(a: &str, b: &str) -> Option<PairedMerit> {
        let read =
            |s: &str| -> Option<Vec<Outcome>> { s.chars().map(Outcome::from_letter).collect() };
        let (a, b) = (read(a)?, read(b)?);
        (a.len() == b.len()).then(|| PairedMerit::of_pairs(a.into_iter().zip(b)))
    }

    /// Whether `a` is better beyond the sampling error ([`PAIRED_Z`] standard errors).
    pub fn a_is_better(&self) -> bool {
        self.mean > PAIRED_Z * self.se
    }
}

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
    /// Mean behaviour score (as the scores came, outcome and all).
    pub score: Option<f64>,
}

/// The rule's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// The chosen branch id.
    pub chosen: u32,
    /// The branches within the leader's noise, the leader first (one: a clear lead).
    pub tied: Vec<u32>,
    /// Whether behaviour decided: branches were within the noise and the chosen one
    /// drove better than the leader beyond the scores' noise.
    pub by_score: bool,
    /// Why, in one sentence.
    pub why: String,
}

/// How the rule sees `b`.
pub fn standing(b: &BranchReport) -> Standing {
    let measured =
        TaskMetrics::pooled(Scope::Target, &b.target).unwrap_or_else(|| b.metrics.clone());
    Standing {
        branch: b.branch,
        merit: merit(&measured),
        sigma: sigma(&measured),
        score: b.mean_score,
        measured,
    }
}

/// Each branch's behaviour judged within outcomes, in `branches` order: the mean of its
/// clips' scores, each relative to the mean score of the stage's clips with the same
/// outcome (None for a branch without scored clips), with the number of its clips; and
/// the standard deviation of every relative score of the stage (0 with fewer than two).
pub fn behaviour(branches: &[BranchReport]) -> (Vec<Option<(f64, usize)>>, f64) {
    let all: Vec<&crate::context::ClipScore> =
        branches.iter().flat_map(|b| &b.clip_scores).collect();
    let outcome_mean = |o: Outcome| {
        let same: Vec<f64> = all
            .iter()
            .filter(|c| c.outcome == o)
            .map(|c| c.score)
            .collect();
        same.iter().sum::<f64>() / same.len().max(1) as f64
    };
    let relative: Vec<Vec<f64>> = branches
        .iter()
        .map(|b| {
            b.clip_scores
                .iter()
                .map(|c| c.score - outcome_mean(c.outcome))
                .collect()
        })
        .collect();
    let pooled: Vec<f64> = relative.iter().flatten().copied().collect();
    let sd = if pooled.len() < 2 {
        0.0
    } else {
        let n = pooled.len() as f64;
        let m = pooled.iter().sum::<f64>() / n;
        (pooled.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    };
    let per_branch = relative
        .iter()
        .map(|r| (!r.is_empty()).then(|| (r.iter().sum::<f64>() / r.len() as f64, r.len())))
        .collect();
    (per_branch, sd)
}

/// Whether `b` is within the noise of `leader` (rule 3), and whether the comparison was
/// paired by episode.
fn within_noise(leader: (&BranchReport, &Standing), b: (&BranchReport, &Standing)) -> (bool, bool) {
    if leader.1.branch == b.1.branch {
        return (true, true);
    }
    match PairedMerit::of_letters(&leader.0.target_outcomes, &b.0.target_outcomes)
        .filter(|p| p.episodes >= 2)
    {
        Some(p) => (!p.a_is_better(), true),
        None => (
            b.1.merit >= leader.1.merit - (leader.1.sigma.powi(2) + b.1.sigma.powi(2)).sqrt(),
            false,
        ),
    }
}

/// The branch the rule chooses among `branches` (None when there is none).
pub fn choose(branches: &[BranchReport]) -> Option<Choice> {
    let all: Vec<Standing> = branches.iter().map(standing).collect();
    let li = (0..all.len()).max_by(|&a, &b| {
        all[a]
            .merit
            .total_cmp(&all[b].merit)
            .then(all[b].branch.cmp(&all[a].branch))
    })?;
    let (conduct, sd) = behaviour(branches);
    let noise: Vec<(bool, bool)> = (0..all.len())
        .map(|i| within_noise((&branches[li], &all[li]), (&branches[i], &all[i])))
        .collect();
    let paired = noise.iter().all(|n| n.1);
    let mut tied: Vec<usize> = (0..all.len()).filter(|&i| noise[i].0).collect();
    tied.sort_by(|&a, &b| {
        all[b]
            .merit
            .total_cmp(&all[a].merit)
            .then(all[a].branch.cmp(&all[b].branch))
    });
    // The best-behaved tied branch, and whether its edge over the leader is beyond the
    // scores' noise (the leader without scored clips counts as the stage's average).
    let best = tied
        .iter()
        .copied()
        .filter(|&i| conduct[i].is_some())
        .max_by(|&a, &b| {
            let key = |i: usize| conduct[i].map_or(f64::NEG_INFINITY, |c| c.0);
            key(a)
                .total_cmp(&key(b))
                .then(all[a].merit.total_cmp(&all[b].merit))
                .then(all[b].branch.cmp(&all[a].branch))
        });
    let decided = best.filter(|&i| i != li).and_then(|i| {
        let (bv, bn) = conduct[i]?;
        let (lv, inv_ln) = conduct[li].map_or((0.0, 0.0), |(v, n)| (v, 1.0 / n as f64));
        let se = sd * (1.0 / bn as f64 + inv_ln).sqrt();
        (bv - lv > se).then_some((i, bv - lv, se))
    });
    let chosen = decided.map_or(li, |d| d.0);
    let m = &all[chosen].measured;
    let on = m.task.in_words();
    let figures = format!(
        "SR {:.0}%, CR {:.0}%, TOR {:.0}% on {on}",
        100.0 * m.success_rate,
        100.0 * m.collision_rate,
        100.0 * m.timeout_rate,
    );
    let noise = if paired {
        "paired by episode on the target test"
    } else {
        "one standard error"
    };
    let why = if tied.len() == 1 {
        format!(
            "Branch {} leads on merit beyond the noise of every other branch ({noise}; {figures}).",
            all[chosen].branch
        )
    } else if let Some((_, edge, se)) = decided {
        format!(
            "Branch {} is within the noise of the best merit ({noise}; {figures}) and drove better within the same outcomes in its clips than the leader, branch {} (behaviour {edge:+.1} beyond the scores' noise of {se:.1}).",
            all[chosen].branch, all[li].branch
        )
    } else {
        let others: Vec<String> = tied
            .iter()
            .filter(|&&i| i != li)
            .map(|&i| all[i].branch.to_string())
            .collect();
        format!(
            "Branch {} has the best merit ({figures}); branch(es) {} are within its noise ({noise}) but drove no better within the same outcomes beyond the scores' noise.",
            all[chosen].branch,
            others.join(", ")
        )
    };
    Some(Choice {
        chosen: all[chosen].branch,
        tied: tied.iter().map(|&i| all[i].branch).collect(),
        by_score: decided.is_some(),
        why,
    })
}
