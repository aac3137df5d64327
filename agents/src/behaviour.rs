//! What a test clip shows of the ego's driving, as numbers: the behaviour summary the
//! scoring agent judges (the heuristic scorer from it alone, a VLM beside the frames) and
//! the orchestrator diagnoses from. The training loop computes it from the recorded
//! steps of the very episode the clip's GIF shows; this module only holds its shape and
//! its one-paragraph text.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// What the ego hit, and how, when the episode ended in a collision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionCause {
    /// Hit from behind while keeping its lane: the vehicle behind closed in on it.
    RearEndedKeepingLane,
    /// Ran into the vehicle ahead in its own lane.
    HitLeader,
    /// Collided while changing lanes (cut in, or a vehicle was beside it).
    DuringLaneChange,
    /// Collided inside an intersection.
    InJunction,
    /// Left the drivable surface.
    OffRoad,
    /// A collision none of the above describes.
    Other,
}

impl CollisionCause {
    /// A short phrase for the cause.
    pub fn phrase(self) -> &'static str {
        match self {
            CollisionCause::RearEndedKeepingLane => "rear-ended while keeping its lane",
            CollisionCause::HitLeader => "ran into the vehicle ahead",
            CollisionCause::DuringLaneChange => "collided while changing lanes",
            CollisionCause::InJunction => "collided in the intersection",
            CollisionCause::OffRoad => "left the road",
            CollisionCause::Other => "collided",
        }
    }
}

/// One lane change the ego made, with the gap it accepted in the lane it moved into.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaneChange {
    /// When it began, s after the start.
    pub t: f64,
    /// Gap to the vehicle behind in the target lane when it began, m (100: none).
    pub rear_gap: f64,
    /// How fast that vehicle closed in, m/s (positive: closing).
    pub rear_closing: f64,
    /// Gap to the vehicle ahead in the target lane, m (100: none).
    pub front_gap: f64,
    /// Whether it went back the way it came within 5 s of the previous change (a
    /// needless change).
    pub reversal: bool,
}

/// The ego's situation at one key frame (the instants the frames sent show).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameSample {
    /// Time, s after the start.
    pub t: f64,
    /// Speed over the limit.
    pub speed_ratio: f64,
    /// Gap to the vehicle ahead, m (100: none).
    pub front_gap: f64,
    /// Gap to the vehicle behind, m (100: none).
    pub rear_gap: f64,
    /// Smallest time to collision with any vehicle, s (10: none).
    pub ttc: f64,
    /// Lane index, 0 = leftmost.
    pub lane: u32,
}

/// The behaviour summary of one episode.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BehaviourSummary {
    /// Episode length, s.
    pub duration: f64,
    /// Seconds with a time to collision under 1.5 s (near misses) before the end.
    pub near_miss_seconds: f64,
    /// Smallest gap to the vehicle ahead, m.
    pub min_front_gap: f64,
    /// Mean ego speed minus the leader's while a leader was within 50 m, m/s (0: never).
    pub mean_speed_vs_leader: f64,
    /// Seconds spent behind a slow leader (within 30 m, under 80 % of the limit) while
    /// itself under 80 % of the limit with a free lane beside: hesitation.
    pub hesitation_seconds: f64,
    /// Every lane change, in order.
    #[serde(default)]
    pub lane_changes: Vec<LaneChange>,
    /// The cause of a collision or road departure.
    #[serde(default)]
    pub collision_cause: Option<CollisionCause>,
    /// The situation at each key frame.
    #[serde(default)]
    pub frames: Vec<FrameSample>,
}

impl BehaviourSummary {
    /// Lane changes that went straight back (see [`LaneChange::reversal`]).
    pub fn reversals(&self) -> usize {
        self.lane_changes.iter().filter(|c| c.reversal).count()
    }

    /// The smallest rear gap accepted by a lane change, m (None without one).
    pub fn tightest_rear_gap(&self) -> Option<f64> {
        self.lane_changes
            .iter()
            .map(|c| c.rear_gap)
            .min_by(f64::total_cmp)
    }

    /// The summary as a paragraph of plain sentences (what a prompt shows).
    pub fn describe(&self) -> String {
        let mut s = String::new();
        if let Some(c) = self.collision_cause {
            let _ = write!(s, "The ego {}. ", c.phrase());
        }
        let _ = write!(
            s,
            "Near misses (time to collision under 1.5 s): {:.1} s. Closest gap ahead: {:.1} m. ",
            self.near_miss_seconds, self.min_front_gap
        );
        if self.mean_speed_vs_leader != 0.0 {
            let _ = write!(
                s,
                "Speed relative to the leader: {:+.1} m/s on average. ",
                self.mean_speed_vs_leader
            );
        }
        if self.hesitation_seconds > 0.0 {
            let _ = write!(
                s,
                "Held back behind slow traffic with a lane free beside it for {:.1} s. ",
                self.hesitation_seconds
            );
        }
        for c in &self.lane_changes {
            let _ = write!(
                s,
                "Lane change at {:.1} s into a gap of {:.1} m behind (closing at {:.1} m/s) and {:.1} m ahead{}. ",
                c.t,
                c.rear_gap,
                c.rear_closing,
                c.front_gap,
                if c.reversal { ", going straight back" } else { "" }
            );
        }
        for f in &self.frames {
            let _ = write!(
                s,
                "[t {:.1} s: lane {}, speed {:.0}% of the limit, gap ahead {:.1} m, behind {:.1} m, TTC {:.1} s] ",
                f.t,
                f.lane,
                100.0 * f.speed_ratio,
                f.front_gap,
                f.rear_gap,
                f.ttc
            );
        }
        s.trim_end().to_string()
    }
}
