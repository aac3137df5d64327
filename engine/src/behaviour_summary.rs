//! A clip's behaviour summary computed from the steps of its episode — the very
//! episode the GIF shows (a trial episode is a pure function of policy, task and seed,
//! so the clip is that episode played again with a recorder) — for the scoring agent
//! and the orchestrator: near misses, the closest gap ahead, speed relative to the
//! leader, hesitation behind slow traffic, every lane change with the gap it accepted
//! and whether it went straight back, who caused a collision, and the ego's situation
//! at each key frame.

use ogr_agents::behaviour::{BehaviourSummary, CollisionCause, FrameSample, LaneChange};
use ogr_sim::{Outcome, Signal, Signals};

/// Time to collision under which a moment counts as a near miss, s.
pub const NEAR_MISS_TTC: f64 = 1.5;
/// Near misses this close to a collision are the collision itself, s.
const COLLISION_RUN_UP: f64 = 2.0;
/// A lane change back within this long after the previous one is a reversal, s.
const REVERSAL_WINDOW: f64 = 5.0;
/// A leader within this gap counts for the speed relative to the leader, m.
const LEADER_RANGE: f64 = 50.0;
/// Hesitation: a leader within this gap, m, ...
const SLOW_LEADER_GAP: f64 = 30.0;
/// ... both it and the ego under this share of the limit, with a lane free beside.
const SLOW_SHARE: f64 = 0.8;

/// One step as the summary needs it.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    speed: f64,
    speed_ratio: f64,
    front_gap: f64,
    front_speed: f64,
    rear_gap: f64,
    ttc: f64,
    lane: u32,
    changing: bool,
    command: f64,
    in_junction: bool,
    lane_free: bool,
    target_rear_gap: f64,
    target_rear_closing: f64,
    target_front_gap: f64,
}

impl Sample {
    fn of(s: &Signals) -> Sample {
        let speed = s.get(Signal::EgoSpeed);
        Sample {
            t: s.get(Signal::Time),
            speed,
            speed_ratio: speed / s.get(Signal::SpeedLimit).max(1e-9),
            front_gap: s.get(Signal::FrontGap),
            front_speed: s.get(Signal::FrontSpeed),
            rear_gap: s.get(Signal::RearGap),
            ttc: s.get(Signal::MinTtc),
            lane: s.get(Signal::LaneIndex).max(0.0) as u32,
            changing: s.get(Signal::LaneChange) != 0.0,
            command: s.get(Signal::LaneChangeCmd),
            in_junction: s.get(Signal::InIntersection) != 0.0,
            lane_free: s.get(Signal::LeftLaneFree) != 0.0 || s.get(Signal::RightLaneFree) != 0.0,
            target_rear_gap: s.get(Signal::TargetLaneRearGap),
            target_rear_closing: s.get(Signal::TargetLaneRearClosing),
            target_front_gap: s.get(Signal::TargetLaneFrontGap),
        }
    }
}

/// Collects an episode's steps; [`finish`](BehaviourRecorder::finish) makes the summary.
#[derive(Debug, Clone, Default)]
pub struct BehaviourRecorder {
    samples: Vec<Sample>,
    limit_share: Vec<f64>,
}

impl BehaviourRecorder {
    /// A recorder starting from the reset's signals.
    pub fn new(first: &Signals) -> Self {
        let mut r = BehaviourRecorder::default();
        r.observe(first);
        r
    }

    /// Adds one step's signals.
    pub fn observe(&mut self, s: &Signals) {
        self.samples.push(Sample::of(s));
        self.limit_share
            .push(s.get(Signal::FrontSpeed) / s.get(Signal::SpeedLimit).max(1e-9));
    }

    /// The summary of the episode that ended with `outcome`; `key_frames` are the
    /// indices of the steps the key frames show (0 the reset), see [`key_frame_steps`].
    pub fn finish(&self, outcome: Outcome, key_frames: &[usize]) -> BehaviourSummary {
        let s = &self.samples;
        let Some(last) = s.last() else {
            return BehaviourSummary::default();
        };
        let dt = |i: usize| if i == 0 { 0.0 } else { s[i].t - s[i - 1].t };
        let end = last.t;
        let crashed = matches!(outcome, Outcome::Collision | Outcome::OffRoad);
        let mut summary = BehaviourSummary {
            duration: end,
            min_front_gap: s.iter().map(|x| x.front_gap).fold(f64::INFINITY, f64::min),
            ..BehaviourSummary::default()
        };
        let (mut rel, mut rel_n) = (0.0, 0usize);
        for (i, x) in s.iter().enumerate().skip(1) {
            if x.ttc < NEAR_MISS_TTC && !(crashed && end - x.t <= COLLISION_RUN_UP) {
                summary.near_miss_seconds += dt(i);
            }
            if x.front_gap < LEADER_RANGE {
                rel += x.speed - x.front_speed;
                rel_n += 1;
            }
            if x.front_gap < SLOW_LEADER_GAP
                && self.limit_share[i] < SLOW_SHARE
                && x.speed_ratio < SLOW_SHARE
                && x.lane_free
            {
                summary.hesitation_seconds += dt(i);
            }
            // A lane change begins where the lane-change flag rises.
            if x.changing && !s[i - 1].changing {
                let direction = x.command.signum();
                let reversal = summary
                    .lane_changes
                    .last()
                    .is_some_and(|p: &LaneChange| x.t - p.t <= REVERSAL_WINDOW)
                    && self.last_direction(i) == -direction
                    && direction != 0.0;
                summary.lane_changes.push(LaneChange {
                    t: x.t,
                    rear_gap: x.target_rear_gap,
                    rear_closing: x.target_rear_closing,
                    front_gap: x.target_front_gap,
                    reversal,
                });
            }
        }
        if rel_n > 0 {
            summary.mean_speed_vs_leader = rel / rel_n as f64;
        }
        summary.collision_cause = match outcome {
            Outcome::OffRoad => Some(CollisionCause::OffRoad),
            Outcome::Collision => Some(cause(last, s.iter().rev().take(10).any(|x| x.changing))),
            _ => None,
        };
        summary.frames = key_frames
            .iter()
            .filter_map(|&i| s.get(i))
            .map(|x| FrameSample {
                t: x.t,
                speed_ratio: x.speed_ratio,
                front_gap: x.front_gap,
                rear_gap: x.rear_gap,
                ttc: x.ttc,
                lane: x.lane,
            })
            .collect();
        summary
    }

    /// The direction (−1 left, 1 right) of the lane change before step `i`, 0 if none.
    fn last_direction(&self, i: usize) -> f64 {
        let s = &self.samples;
        (1..i)
            .rev()
            .find(|&j| s[j].changing && !s[j - 1].changing)
            .map_or(0.0, |j| s[j].command.signum())
    }
}

/// Who caused the collision whose last step is `x` (`changing`: a lane change was under
/// way in the last second).
fn cause(x: &Sample, changing: bool) -> CollisionCause {
    if x.in_junction {
        CollisionCause::InJunction
    } else if changing {
        CollisionCause::DuringLaneChange
    } else if x.rear_gap < x.front_gap {
        CollisionCause::RearEndedKeepingLane
    } else if x.front_gap < LEADER_RANGE {
        CollisionCause::HitLeader
    } else {
        CollisionCause::Other
    }
}

/// The step indices (0 the reset) that `n` key frames of a clip recorded every
/// `stride`-th step of an episode of `steps` steps show: the frames are those of
/// [`ogr_sim::render::clip_steps`] (steps 0, stride, 2·stride, … and the last step) and
/// the key frames spread evenly over them, as `ClipRecorder::key_frames` picks them.
pub fn key_frame_steps(steps: usize, stride: usize, n: usize) -> Vec<usize> {
    let frames = ogr_sim::render::clip_steps(steps, stride);
    ogr_sim::render::key_frame_picks(frames.len(), n)
        .into_iter()
        .map(|i| frames[i])
        .collect()
}
