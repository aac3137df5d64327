//! The heuristic orchestrator: a diagnostician over the stage history. It reads the
//! last chosen branch's per-task SR / CR / TOR (its own test and the target test), its
//! reward components and the behaviour summaries of its clips, names the failure, and
//! writes the plan both generators follow. The rules, first match wins:
//!
//! 1. **No history**: nothing is learned yet; hold on the two easiest tasks, no reward
//!    change.
//! 2. **Collisions or road departures** (CR ≥ 25 % or off-road ≥ 15 %): the clips say
//!    how. Mostly *during lane changes* → gap acceptance ×2, the lane-change cost ×1.5,
//!    the leader's time to collision ×1.2; mostly *into the leader* → leader safety ×2,
//!    headway ×1.5, speed ×0.8; mostly *rear-ended while keeping lane* (too slow for
//!    the traffic behind) → speed ×1.3, progress ×1.2; *off the road* → lane keeping
//!    ×2, comfort ×1.3; no clip says → collision ×1.5, leader safety ×1.5. Pace: retreat
//!    when CR ≥ 50 %, else hold; focus on the two tasks with the highest CR.
//! 3. **Stalling** (TOR ≥ 25 %): hesitation behind slow traffic in the clips → speed
//!    ×1.5, progress ×1.3, headway ×0.7, the lane-change cost ×0.7 (overtake); else speed
//!    ×1.5, progress ×1.5, the timeout cost ×1.3. Hold; focus on the two tasks with the
//!    highest TOR.
//! 4. **Mastery** (SR ≥ 80 %): refine what the clips show — near misses → leader
//!    safety ×1.3, lane changes that go straight back → the lane-change cost ×1.5,
//!    jerk → comfort ×1.5, else comfort ×1.2 — and advance (hold instead when success
//!    dropped by more than 10 points since the stage before); focus on the weakest
//!    tasks below 90 % SR.
//! 5. **Otherwise** the more frequent failure's terms ×1.3 (collision and leader safety,
//!    or progress and speed); hold; focus on the two weakest tasks.
//!
//! "The last chosen branch" is the latest stage's pick, also when that stage kept the
//! policy it started from (its pick did worse on the target test): the plan moves on
//! from what was tried, and the kept policy trains on it.
//!
//! Whatever the rule, the plan scales the terms that decide outcomes by the rates it
//! reads ([`outcome_scales`]): the collision cost ×(1 + 2 CR), the timeout cost and
//! progress ×(1 + TOR) — a shaping term's cost over a whole episode is a fraction of one
//! collision, so a plan that moved only those would not move the policy. A rule that
//! already strengthens one of them keeps the larger factor.
//!
//! Then a shaping component that makes up more than half of the return's magnitude is
//! weakened ×0.7, unless the plan strengthens it; and whatever the rule said of the
//! pace, a curriculum whose own tasks (those it trained on) reach 80 % SR advances — the
//! target test's failures in harder traffic are what advancing is for.

use super::{json_block, pct, rates, task_level, top_level};
use crate::behaviour::CollisionCause;
use crate::context::{ClipInfo, OrchestratorContext, Plan, TermChange, Verdict};
use crate::tasks::{Scope, TaskMetrics};
use std::fmt::Write as _;

/// Success rate on the curriculum's own tasks above which the curriculum advances.
const MASTERED: f64 = 0.8;

/// Components that are scales of the outcome, never weakened for dominating.
const OUTCOME_TERMS: [&str; 3] = ["progress", "terminal", "collision"];

/// What the clips of the last chosen branch show, counted.
#[derive(Debug, Default)]
struct ClipEvidence {
    lane_change_collisions: usize,
    leader_collisions: usize,
    rear_ended: usize,
    off_road: usize,
    near_miss_successes: usize,
    hesitation_seconds: f64,
    reversals: usize,
    jerky: usize,
}

impl ClipEvidence {
    fn of(clips: &[ClipInfo]) -> Self {
        let mut e = ClipEvidence::default();
        for c in clips {
            let b = &c.behaviour;
            match b.collision_cause {
                Some(CollisionCause::DuringLaneChange) => e.lane_change_collisions += 1,
                Some(CollisionCause::HitLeader) => e.leader_collisions += 1,
                Some(CollisionCause::RearEndedKeepingLane) => e.rear_ended += 1,
                Some(CollisionCause::OffRoad) => e.off_road += 1,
                _ => {}
            }
            if c.outcome == ogr_sim::Outcome::Success && b.near_miss_seconds > 0.0 {
                e.near_miss_successes += 1;
            }
            e.hesitation_seconds += b.hesitation_seconds;
            e.reversals += b.reversals();
            if c.mean_abs_jerk > 5.0 {
                e.jerky += 1;
            }
        }
        e
    }
}

/// The `n` rows with the largest `key`, as task names (ties: play order).
fn top_tasks(rows: &[TaskMetrics], n: usize, key: impl Fn(&TaskMetrics) -> f64) -> Vec<String> {
    let mut sorted: Vec<&TaskMetrics> = rows.iter().filter(|m| m.episodes > 0).collect();
    sorted.sort_by(|a, b| key(b).total_cmp(&key(a)));
    let mut out: Vec<String> = Vec::new();
    for m in sorted {
        let name = m.task.to_string();
        if out.len() < n && !out.contains(&name) {
            out.push(name);
        }
    }
    out
}

fn changes(list: &[(&str, f64)]) -> Vec<TermChange> {
    list.iter()
        .map(|(t, f)| TermChange {
            term: (*t).into(),
            factor: *f,
        })
        .collect()
}

/// The factors on the outcome terms that the rates `cr` and `tor` ask for (see the
/// module documentation), rounded to a hundredth; a factor under 1.05 is left out.
fn outcome_scales(cr: f64, tor: f64) -> Vec<(&'static str, f64)> {
    let round = |x: f64| (x * 100.0).round() / 100.0;
    [
        ("collision", round(1.0 + 2.0 * cr)),
        ("terminal", round(1.0 + tor)),
        ("progress", round(1.0 + tor)),
    ]
    .into_iter()
    .filter(|(_, f)| *f >= 1.05)
    .collect()
}

/// The density name of a `density/second` task string.
fn density_of(task: &str) -> &str {
    task.split('/').next().unwrap_or(task)
}

/// The plan of the first stage.
fn first_plan(ctx: &OrchestratorContext) -> Plan {
    Plan {
        reward_objective: "Learn basic driving: steady progress toward the goal at a moderate speed while keeping the lane and avoiding collisions; keep penalties moderate so exploration survives.".into(),
        curriculum_objective: "Start on the easiest tasks (no or low traffic, uniform speeds) so basic control is learned before interaction.".into(),
        diagnosis: "no policy has been trained yet".into(),
        reward_changes: Vec::new(),
        pace: Some(Verdict::Hold),
        focus_tasks: ctx.scenario.task_names().iter().take(2).cloned().collect(),
    }
}

pub(super) fn orchestrate(ctx: &OrchestratorContext) -> String {
    let Some(last) = ctx.history.last() else {
        let mut out = String::from("This is the first stage, so the policy knows nothing yet. It must first learn to move toward the goal, keep its lane and not hit anything; dense traffic would only produce collisions it cannot learn from.\n\n");
        out.push_str(&json_block(
            &serde_json::to_value(first_plan(ctx)).unwrap_or_default(),
        ));
        return out;
    };
    let rows = &last.metrics;
    let (sr, cr, tor, off) = rates(rows);
    let evidence = ClipEvidence::of(&ctx.clips);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "After stage {} the chosen branch reached SR {}, CR {}, TOR {} and off-road {} over {} task row(s); its {} clip(s) show {} lane-change collision(s), {} into the leader, {} rear-ended, {:.1} s of hesitation, {} near-miss success(es).",
        last.stage,
        pct(sr),
        pct(cr),
        pct(tor),
        pct(off),
        rows.len(),
        ctx.clips.len(),
        evidence.lane_change_collisions,
        evidence.leader_collisions,
        evidence.rear_ended,
        evidence.hesitation_seconds,
        evidence.near_miss_successes
    );
    if last.chosen_branch.is_none() {
        let _ = writeln!(
            out,
            "That branch did worse on the target test than the policy the stage started from, which was kept; this plan moves on from what the stage tried, so the next attempt is not the same one again."
        );
    }
    let dropped = ctx.history.len() >= 2 && {
        let (prev_sr, ..) = rates(&ctx.history[ctx.history.len() - 2].metrics);
        sr + 0.10 < prev_sr
    };
    let worst_cr = top_tasks(rows, 2, |m| m.collision_rate);
    let worst_tor = top_tasks(rows, 2, |m| m.timeout_rate);
    let weakest = top_tasks(rows, 2, |m| -m.success_rate);
    let traffic = |tasks: &[String]| {
        tasks
            .first()
            .map_or("the tested".to_string(), |t| density_of(t).to_string())
    };
    let mastered = !(cr >= 0.25 || off >= 0.15) && tor < 0.25 && sr >= 0.8;
    let (diagnosis, mut reward_changes, pace, focus_tasks) = if cr >= 0.25 || off >= 0.15 {
        let e = &evidence;
        let most = [
            e.lane_change_collisions,
            e.leader_collisions,
            e.rear_ended,
            e.off_road,
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        let (what, list): (&str, &[(&str, f64)]) =
            if (off >= 0.15 && cr < 0.25) || (most > 0 && most == e.off_road) {
                (
                    "road departures",
                    &[("lane_keeping", 2.0), ("comfort", 1.3)],
                )
            } else if most > 0 && most == e.lane_change_collisions {
                (
                    "collisions during lane changes",
                    &[
                        ("gap_acceptance", 2.0),
                        ("lane_change", 1.5),
                        ("leader_safety", 1.2),
                    ],
                )
            } else if most > 0 && most == e.leader_collisions {
                (
                    "collisions with the vehicle ahead",
                    &[("leader_safety", 2.0), ("headway", 1.5), ("speed", 0.8)],
                )
            } else if most > 0 && most == e.rear_ended {
                (
                    "being rear-ended while driving too slowly in its lane",
                    &[("speed", 1.3), ("progress", 1.2)],
                )
            } else {
                ("collisions", &[("collision", 1.5), ("leader_safety", 1.5)])
            };
        let pace = if cr >= 0.5 {
            Verdict::Retreat
        } else {
            Verdict::Hold
        };
        (
            format!("{what} in {} traffic (CR {})", traffic(&worst_cr), pct(cr)),
            changes(list),
            pace,
            worst_cr,
        )
    } else if tor >= 0.25 {
        let list: &[(&str, f64)] = if evidence.hesitation_seconds > 0.0 {
            &[
                ("speed", 1.5),
                ("progress", 1.3),
                ("headway", 0.7),
                ("lane_change", 0.7),
            ]
        } else {
            &[("speed", 1.5), ("progress", 1.5), ("terminal", 1.3)]
        };
        let what = if evidence.hesitation_seconds > 0.0 {
            "hesitation behind slow traffic"
        } else {
            "stalling"
        };
        (
            format!(
                "{what} in {} traffic (TOR {})",
                traffic(&worst_tor),
                pct(tor)
            ),
            changes(list),
            Verdict::Hold,
            worst_tor,
        )
    } else if sr >= 0.8 {
        let mut list: Vec<(&str, f64)> = Vec::new();
        if evidence.near_miss_successes > 0 {
            list.push(("leader_safety", 1.3));
        }
        if evidence.reversals > 0 {
            list.push(("lane_change", 1.5));
        }
        if evidence.jerky > 0 {
            list.push(("comfort", 1.5));
        }
        if list.is_empty() {
            list.push(("comfort", 1.2));
        }
        let focus: Vec<String> = top_tasks(rows, 2, |m| -m.success_rate)
            .into_iter()
            .filter(|t| {
                rows.iter()
                    .any(|m| m.task.to_string() == *t && m.success_rate < 0.9)
            })
            .collect();
        (
            format!(
                "the current difficulty is mastered (SR {}){}",
                pct(sr),
                if dropped {
                    ", though success dropped since the stage before"
                } else {
                    ""
                }
            ),
            changes(&list),
            if dropped {
                Verdict::Hold
            } else {
                Verdict::Advance
            },
            focus,
        )
    } else {
        let list: &[(&str, f64)] = if cr >= tor {
            &[("collision", 1.3), ("leader_safety", 1.3)]
        } else {
            &[("progress", 1.3), ("speed", 1.3)]
        };
        (
            format!(
                "mixed failures (CR {}, TOR {}) on the weakest tasks",
                pct(cr),
                pct(tor)
            ),
            changes(list),
            Verdict::Hold,
            weakest,
        )
    };
    // The outcome terms follow the rates; a rule's own larger factor stands.
    for (term, factor) in outcome_scales(cr, tor) {
        match reward_changes.iter_mut().find(|c| c.term == term) {
            Some(c) if c.factor >= 1.0 => c.factor = c.factor.max(factor),
            Some(_) => {}
            None => reward_changes.push(TermChange {
                term: term.into(),
                factor,
            }),
        }
    }
    // A shaping component that drowns the others is weakened, unless strengthened above.
    let total: f64 = ctx.components.iter().map(|c| c.mean.abs()).sum();
    for c in &ctx.components {
        let shaping = !OUTCOME_TERMS.contains(&c.name.as_str());
        if shaping
            && total > 0.0
            && c.mean.abs() / total > 0.5
            && !reward_changes.iter().any(|r| r.term == c.name)
        {
            reward_changes.push(TermChange {
                term: c.name.clone(),
                factor: 0.7,
            });
            let _ = writeln!(
                out,
                "`{}` makes up {} of the return's magnitude: weakened.",
                c.name,
                pct(c.mean.abs() / total)
            );
        }
    }
    let moves: Vec<String> = reward_changes
        .iter()
        .map(|c| {
            format!(
                "{} {} ×{}",
                if c.factor >= 1.0 {
                    "strengthen"
                } else {
                    "weaken"
                },
                c.term,
                c.factor
            )
        })
        .collect();
    // The pace follows the curriculum's own tasks: failures on the target test's harder
    // tasks are what advancing is for, so a curriculum that has mastered what it trains
    // on moves on whatever the diagnosis (holding there would never reach the traffic
    // where the failures are).
    let own: Vec<TaskMetrics> = rows
        .iter()
        .filter(|m| {
            last.curriculum
                .iter()
                .any(|w| Scope::Task(w.task) == m.task)
        })
        .cloned()
        .collect();
    let pace = match pace {
        Verdict::Advance => Verdict::Advance,
        _ if !own.is_empty() && rates(&own).0 >= MASTERED => {
            let _ = writeln!(
                out,
                "The curriculum's own tasks are mastered (SR {}): advance, so the focus tasks come within reach.",
                pct(rates(&own).0)
            );
            Verdict::Advance
        }
        other => other,
    };
    // Advancing needs somewhere to go: a curriculum already on the task set's hardest
    // level holds there.
    let top = top_level(&ctx.scenario);
    let hardest_trained = last
        .curriculum
        .iter()
        .filter(|w| w.weight > 0.0)
        .map(|w| task_level(&w.task))
        .max();
    let pace = if pace == Verdict::Advance && hardest_trained.is_some() && hardest_trained >= top {
        let _ = writeln!(
            out,
            "The curriculum already trains on the hardest tasks: it holds there."
        );
        Verdict::Hold
    } else {
        pace
    };
    let pace_word = match pace {
        Verdict::Advance => "advance to harder tasks",
        Verdict::Hold => "hold the difficulty",
        Verdict::Retreat => "retreat to easier tasks",
    };
    let mut pace_word = pace_word.to_string();
    if let Some(c) = pace_word.get_mut(0..1) {
        c.make_ascii_uppercase();
    }
    let plan = Plan {
        reward_objective: format!(
            "{} {diagnosis}: {}, keeping the outcome order (success > timeout > collision).",
            if mastered {
                "Refine the driving now that"
            } else {
                "Address"
            },
            moves.join(", ")
        ),
        curriculum_objective: if focus_tasks.is_empty() {
            format!("{pace_word}.")
        } else {
            format!(
                "{pace_word} and give the focus tasks ({}) their share, so the reward's change is practised where the failure happens.",
                focus_tasks.join(", ")
            )
        },
        diagnosis,
        reward_changes,
        pace: Some(pace),
        focus_tasks,
    };
    let _ = writeln!(
        out,
        "Diagnosis: {}.\n\nPlan for this stage follows.\n",
        plan.diagnosis
    );
    out.push_str(&json_block(
        &serde_json::to_value(&plan).unwrap_or_default(),
    ));
    out
}
