//! The heuristic scorer: a clip judged by its numbers and its behaviour summary (never
//! its frames). The outcome sets the base — a success 7, a timeout 2.5 to 4.5 by the
//! route completed, a collision by who caused it (rear-ended while keeping lane 2.5,
//! into the leader 1, during a lane change 0.5, plus up to 1 for the route completed),
//! leaving the road 0.5 — and the behaviour moves it: on a success up to +1.5 for speed
//! and +0.5 for comfortable margins; near misses −0.75 a second (at most −2.5); a lane
//! change into a rear gap under 8 m −1 (already counted when it caused the collision); lane changes that go straight back −0.5 each
//! (at most −1.5); hesitation behind slow traffic −0.1 a second (at most −1.5); jerky
//! control −1. The score is a function of the clip: the same clip, the same score.

use super::{json_block, pct};
use crate::behaviour::CollisionCause;
use crate::context::ScorerContext;
use ogr_sim::Outcome;

pub(super) fn score(ctx: &ScorerContext) -> String {
    let c = &ctx.clip;
    let b = &c.behaviour;
    let progress = c.progress_ratio.clamp(0.0, 1.0);
    let mut reasons = Vec::new();
    let mut s: f64 = match c.outcome {
        Outcome::Success => {
            reasons.push("the task was completed".to_string());
            7.0
        }
        Outcome::Timeout => {
            reasons.push(format!(
                "the ego ran out of time after {} of the route",
                pct(progress)
            ));
            2.5 + 2.0 * progress
        }
        Outcome::Collision => {
            let cause = b.collision_cause.unwrap_or(CollisionCause::Other);
            reasons.push(format!("the ego {}", cause.phrase()));
            let base = match cause {
                CollisionCause::RearEndedKeepingLane => 2.5,
                CollisionCause::HitLeader | CollisionCause::InJunction => 1.0,
                CollisionCause::DuringLaneChange => 0.5,
                CollisionCause::OffRoad | CollisionCause::Other => 0.75,
            };
            base + progress
        }
        Outcome::OffRoad => {
            reasons.push("the ego left the road".to_string());
            0.5
        }
    };
    if c.outcome == Outcome::Success {
        s += 1.5 * c.mean_speed_ratio.clamp(0.0, 1.0);
        reasons.push(format!(
            "mean speed {} of the limit",
            pct(c.mean_speed_ratio)
        ));
        if b.near_miss_seconds == 0.0 && c.min_ttc > 4.0 {
            s += 0.5;
            reasons.push("comfortable margins to other vehicles".to_string());
        }
    }
    if b.near_miss_seconds > 0.0 {
        s -= (0.75 * b.near_miss_seconds).min(2.5);
        reasons.push(format!(
            "{:.1} s of near misses (time to collision under 1.5 s)",
            b.near_miss_seconds
        ));
    }
    let cut_in_crash = b.collision_cause == Some(CollisionCause::DuringLaneChange);
    if let Some(gap) = b.tightest_rear_gap().filter(|g| *g < 8.0) {
        if !cut_in_crash {
            s -= 1.0;
        }
        reasons.push(format!("cut in with only {gap:.1} m behind"));
    }
    let reversals = b.reversals();
    if reversals > 0 {
        s -= (0.5 * reversals as f64).min(1.5);
        reasons.push(format!(
            "{reversals} needless lane change(s) that went straight back"
        ));
    }
    if b.hesitation_seconds > 0.0 {
        s -= (0.1 * b.hesitation_seconds).min(1.5);
        reasons.push(format!(
            "{:.1} s held back behind slow traffic with a lane free",
            b.hesitation_seconds
        ));
    }
    if c.mean_abs_jerk > 5.0 {
        s -= 1.0;
        reasons.push(format!(
            "jerky control (mean |jerk| {:.1} m/s^3)",
            c.mean_abs_jerk
        ));
    }
    let s = (s.clamp(0.0, 10.0) * 10.0).round() / 10.0;
    json_block(&serde_json::json!({"score": s, "reasons": reasons}))
}
