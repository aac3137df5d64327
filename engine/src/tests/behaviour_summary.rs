//! Behaviour summaries of recorded episodes, and the scores the scorer gives them: a
//! clean success, a success with near misses and a collision differ, and so do the
//! causes of collisions.

use crate::audit::{Library, ReferenceDriver, ReferenceEpisode};
use crate::behaviour_summary::{key_frame_steps, BehaviourRecorder};
use crate::report::clip_report::spread;
use crate::train_config::Target;
use crate::trial::{pick_clips, TrialEpisode};
use ogr_agents::agents::{Agents, Call};
use ogr_agents::backend::Heuristic;
use ogr_agents::behaviour::{BehaviourSummary, CollisionCause};
use ogr_agents::context::{ClipInfo, ScenarioInfo, ScorerContext};
use ogr_agents::prompts::Prompts;
use ogr_sim::env::Controller;
use ogr_sim::{Outcome, Scenario, Signal};

/// The summary of a recorded episode.
fn summary(e: &ReferenceEpisode) -> BehaviourSummary {
    let mut r = BehaviourRecorder::new(&e.steps[0]);
    for s in &e.steps[1..] {
        r.observe(s);
    }
    r.finish(e.outcome, &key_frame_steps(e.steps.len() - 1, 4, 4))
}

fn clip(e: &ReferenceEpisode) -> ClipInfo {
    let n = e.steps.len() as f64;
    let mean = |f: &dyn Fn(&ogr_sim::Signals) -> f64| e.steps.iter().map(f).sum::<f64>() / n;
    let behaviour = summary(e);
    ClipInfo {
        branch: 0,
        task: e.task,
        outcome: e.outcome,
        steps: e.steps.len() as u32,
        mean_speed_ratio: mean(&|s| s.get(Signal::EgoSpeed) / s.get(Signal::SpeedLimit).max(1e-9)),
        min_ttc: e
            .steps
            .iter()
            .map(|s| s.get(Signal::MinTtc))
            .fold(10.0, f64::min),
        mean_abs_jerk: mean(&|s| s.get(Signal::EgoJerk).abs()),
        lane_changes: behaviour.lane_changes.len() as u32,
        progress_ratio: e.progress,
        behaviour,
    }
}

fn score(agents: &Agents<'_>, c: &ClipInfo) -> (f64, Vec<String>) {
    let ctx = ScorerContext {
        scenario: ScenarioInfo::with_default_text(Scenario::Overtaking),
        stage: 1,
        behaviour_text: c.behaviour.describe(),
        clip: c.clone(),
    };
    let s = agents
        .score(&ctx, Call::text(1, 0, 9))
        .expect("score")
        .value;
    (s.score, s.reasons)
}

fn find<'a>(lib: &'a Library, driver: ReferenceDriver, task: &str) -> &'a ReferenceEpisode {
    lib.episodes
        .iter()
        .find(|e| e.driver == driver && e.task.to_string() == task)
        .unwrap_or_else(|| panic!("{driver:?} on {task}"))
}

#[test]
fn recorded_episodes_get_summaries_and_scores_that_tell_them_apart() {
    let target = Target::parse("overtaking").unwrap();
    let lib = Library::cached(&target, Controller::Mpc).unwrap();
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    // The lane-keeping rule on a light road: a clean success.
    let clean = clip(find(&lib, ReferenceDriver::Rule, "low/mode0"));
    assert_eq!(clean.outcome, ogr_sim::Outcome::Success);
    assert_eq!(clean.behaviour.near_miss_seconds, 0.0);
    assert!(clean.behaviour.lane_changes.is_empty());
    // The rule in faster mixed traffic: it succeeds, with vehicles closing in on it.
    let near = clip(find(&lib, ReferenceDriver::Rule, "low/mode2"));
    assert_eq!(near.outcome, ogr_sim::Outcome::Success);
    assert!(
        near.behaviour.near_miss_seconds > 1.0,
        "{:?}",
        near.behaviour
    );
    // The reckless driver cuts in and is hit; in medium traffic it runs into the leader.
    let cut_in = clip(find(&lib, ReferenceDriver::Reckless, "low/mode0"));
    assert_eq!(cut_in.outcome, ogr_sim::Outcome::Collision);
    assert_eq!(
        cut_in.behaviour.collision_cause,
        Some(CollisionCause::DuringLaneChange)
    );
    assert!(!cut_in.behaviour.lane_changes.is_empty());
    let into_leader = clip(find(&lib, ReferenceDriver::Reckless, "medium/mode0"));
    assert_eq!(
        into_leader.behaviour.collision_cause,
        Some(CollisionCause::HitLeader)
    );
    assert_eq!(into_leader.behaviour.min_front_gap, 0.0);
    // Behind slow traffic without ever changing lanes, the rule hesitates.
    let slow = clip(find(&lib, ReferenceDriver::Rule, "high/mode0"));
    assert!(
        slow.behaviour.hesitation_seconds > 5.0,
        "{:?}",
        slow.behaviour
    );
    // Random lane changes go straight back.
    let random = clip(find(&lib, ReferenceDriver::Random, "empty/mode0"));
    assert!(random.behaviour.reversals() > 0);
    // The key frames describe the instants the GIF's key frames show.
    assert_eq!(clean.behaviour.frames.len(), 4);
    assert!(
        clean.behaviour.frames[0].t < 0.15,
        "the first frame is the start"
    );
    assert!(clean.behaviour.frames.windows(2).all(|w| w[0].t < w[1].t));

    let (s_clean, s_near, s_cut) = (
        score(&agents, &clean),
        score(&agents, &near),
        score(&agents, &cut_in),
    );
    assert!(
        s_clean.0 > s_near.0 && s_near.0 > s_cut.0,
        "{s_clean:?} {s_near:?} {s_cut:?}"
    );
    assert!(s_cut.0 > 0.0, "{s_cut:?}");
    assert!(
        s_cut.1.iter().any(|r| r.contains("changing lanes")),
        "{s_cut:?}"
    );
    // Over the whole library the scores spread.
    let all: Vec<f64> = lib
        .episodes
        .iter()
        .map(|e| score(&agents, &clip(e)).0)
        .collect();
    let (min, _, max, sd) = spread(&all).unwrap();
    assert!(max - min > 6.0 && sd > 1.5, "{all:?}");
}

fn episode(outcome: Outcome, i: u64) -> TrialEpisode {
    super::fixtures::episode("low/mode0", outcome, i)
}

/// Episodes that ended in `outcomes`, seeds 0, 1, … in order.
fn play(outcomes: &[Outcome]) -> Vec<TrialEpisode> {
    outcomes
        .iter()
        .enumerate()
        .map(|(i, o)| episode(*o, i as u64))
        .collect()
}

#[test]
fn clips_show_the_failures_first_and_one_success() {
    use Outcome::*;
    let outcomes = [
        Success, Collision, Success, Success, Timeout, Collision, Success, Success, Collision,
        Success,
    ];
    let eps = play(&outcomes);
    let of =
        |picked: &[usize]| -> Vec<Outcome> { picked.iter().map(|&i| eps[i].outcome).collect() };
    // A mostly successful branch (60 %): its one clip is a failure; two are a failure
    // and a success; three, one of each failure kind and a success.
    assert_eq!(of(&pick_clips(&eps, 1)), [Collision]);
    assert_eq!(of(&pick_clips(&eps, 2)), [Collision, Success]);
    assert_eq!(of(&pick_clips(&eps, 3)), [Collision, Timeout, Success]);
    // Five: every failure, and one success.
    let five = pick_clips(&eps, 5);
    assert_eq!(
        of(&five),
        [Collision, Collision, Collision, Timeout, Success]
    );
    // Spread over each outcome's episodes in play order, never repeated.
    assert_eq!(five, [1, 5, 8, 4, 0]);
    // Successes fill what the failures cannot.
    let mut all = pick_clips(&eps, 10);
    assert_eq!(of(&all[..4]), [Collision, Collision, Collision, Timeout]);
    all.sort_unstable();
    assert_eq!(all, (0..10).collect::<Vec<_>>());
    assert!(pick_clips(&eps, 0).is_empty());
    assert!(pick_clips(&[], 3).is_empty());
    // Without failures every clip is a success; without successes every clip a failure,
    // the kinds in proportion to their counts after one each.
    let succeeding = play(&[Success; 5]);
    let picked: Vec<usize> = pick_clips(&succeeding, 3);
    assert!(picked.iter().all(|&i| succeeding[i].outcome == Success) && picked.len() == 3);
    let failing = play(&[
        Collision, Collision, Collision, Collision, Timeout, Collision, Collision, Timeout,
    ]);
    let picked: Vec<Outcome> = pick_clips(&failing, 4)
        .iter()
        .map(|&i| failing[i].outcome)
        .collect();
    assert_eq!(picked, [Collision, Collision, Collision, Timeout]);
}

#[test]
fn key_frames_fall_on_recorded_steps() {
    // Frames at steps 0, 4, 8 and the last one, 10: the clip ends on the last step.
    assert_eq!(key_frame_steps(10, 4, 3), [0, 4, 10]);
    assert_eq!(key_frame_steps(10, 4, 2), [0, 10]);
    assert_eq!(key_frame_steps(10, 4, 1), [10]);
    assert_eq!(key_frame_steps(10, 4, 9), [0, 4, 8, 10]);
    assert_eq!(key_frame_steps(8, 4, 9), [0, 4, 8]);
    assert!(key_frame_steps(10, 4, 0).is_empty());
}

/// The keep-or-advance rule compares two policies episode by episode: a rate edge
/// within the noise of the same 36 episodes keeps nothing, a consistent edge does.
#[test]
fn a_paired_edge_counts_only_beyond_its_sampling_error() {
    use crate::trial::paired_merit;
    use Outcome::{Collision, Success, Timeout};
    // 36 episodes, both crash in the first; then a crashes in two that b wins, b in
    // three that a wins (SR 0.92 against 0.89): an edge within the noise either way.
    let mut a = vec![Success; 36];
    let mut b = vec![Success; 36];
    a[..3].fill(Collision);
    b[0] = Collision;
    b[3] = Collision;
    b[4] = Timeout;
    b[5] = Collision;
    let (a, b) = (play(&a), play(&b));
    let d = paired_merit(&a, &b);
    assert_eq!(d.episodes, 36);
    assert!(d.mean > 0.0 && !d.a_is_better(), "{d:?}: within the noise");
    assert!(!paired_merit(&b, &a).a_is_better());
    // Ten episodes b wins and a loses, none the other way: beyond it.
    let a2 = play(&[vec![Collision; 10], vec![Success; 26]].concat());
    let b2 = play(&[Success; 36]);
    let d = paired_merit(&b2, &a2);
    assert!(d.a_is_better() && d.mean > 0.0, "{d:?}");
    assert!(!paired_merit(&a2, &b2).a_is_better());
    // Identical play: no edge; unpaired episodes are not compared.
    assert!(!paired_merit(&b2, &b2).a_is_better());
    assert_eq!(paired_merit(&b2, &[]).episodes, 0);
    assert!(!paired_merit(&b2, &[]).a_is_better());
}
