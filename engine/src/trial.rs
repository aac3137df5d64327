//! Trials of a policy without learning: the in-training test of each branch (paper
//! IV-D: M episodes on the hardest task of its curriculum, clips of N_S of them), the
//! target test that compares every branch of a stage on the same episodes of the
//! target's own tasks, and the final evaluation table (SR / CR / TOR per density, the
//! shape of the paper's tables).
//!
//! A trial episode is a pure function of (policy, task, seed): actions are greedy, so an
//! episode chosen for a clip is simply played again with a recorder attached.

use crate::driving_env::outcome_name;
use crate::train_config::Target;
use ogr_agents::context::ClipInfo;
use ogr_agents::tasks::TaskMetrics;
use ogr_policy::{ActMode, Learner, PolicyError};
use ogr_sim::env::lane_keeping_driver;
use ogr_sim::render::ClipRecorder;
use ogr_sim::scenario::Density;
use ogr_sim::{Action, Env as SimEnv, Outcome, Signal, Signals, SimError, Task};
use std::time::{Duration, Instant};

/// Why a trial could not be played.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The policy failed to act.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The simulator refused a reset, a step or an action.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The policy's action has the wrong number of heads.
    #[error("the policy gave {0} action heads, not 3")]
    Heads(usize),
    /// The driver made no decision on the first step.
    #[error("the policy made no decision on the first step")]
    NoDecision,
    /// A target test over no task.
    #[error("the target has no task to test on")]
    NoTask,
}

/// One played episode.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialEpisode {
    /// The task.
    pub task: Task,
    /// Its reset seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// The summary numbers the scoring agent reads (branch left 0).
    pub info: ClipInfo,
}

/// Executor time per control step: the simulator step (MPC included) plus, on the steps
/// where the policy decides, its inference — the paper's Table V (where every control
/// step is a decision). With a `decision_interval` above 1, the mean spreads one
/// inference over the steps its decision is held for, and the maximum includes one.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DecisionTimes {
    /// Control steps timed.
    pub count: u64,
    /// Summed time.
    pub total: Duration,
    /// Longest.
    pub max: Duration,
    /// Shortest.
    pub min: Option<Duration>,
}

impl DecisionTimes {
    fn add(&mut self, d: Duration) {
        self.count += 1;
        self.total += d;
        self.max = self.max.max(d);
        self.min = Some(self.min.map_or(d, |m| m.min(d)));
    }

    /// Mean time per control step.
    pub fn mean(&self) -> Duration {
        if self.count == 0 {
            Duration::ZERO
        } else {
            self.total / self.count as u32
        }
    }
}

/// Who drives a trial episode.
pub enum Driver<'a> {
    /// A policy's greedy actions.
    Policy(&'a mut Learner),
    /// The simulator's built-in rule ([`lane_keeping_driver`]: keep the lane at the
    /// limit, slow to the speed of a slower or close vehicle ahead, wait before an
    /// occupied junction): a reference for what the executor achieves without learning.
    LaneKeepingRule,
}

impl Driver<'_> {
    /// The action for the observation `obs` whose signals are `signals`.
    fn decide(&mut self, obs: &[f32], signals: &Signals) -> Result<Action, TrialError> {
        match self {
            Driver::Policy(p) => {
                let a = p.act(obs, ActMode::Greedy)?;
                match a.as_slice() {
                    [w, s, l] => Ok(Action::from_indices([*w, *s, *l])?),
                    _ => Err(TrialError::Heads(a.len())),
                }
            }
            Driver::LaneKeepingRule => Ok(lane_keeping_driver(signals)),
        }
    }
}

/// Plays one episode of `task` from `seed`, the driver deciding every
/// `decision_interval` simulation steps; renders into `recorder` when given.
pub fn play(
    driver: &mut Driver<'_>,
    sim: &mut SimEnv,
    task: Task,
    seed: u64,
    decision_interval: usize,
    mut recorder: Option<&mut ClipRecorder>,
    times: &mut DecisionTimes,
) -> Result<TrialEpisode, TrialError> {
    let mut obs = vec![0.0f32; sim.observation_len()];
    let first = sim.reset(seed, task, &mut obs)?;
    if let Some(r) = recorder.as_deref_mut() {
        r.record(sim);
    }
    let route = first.get(Signal::RouteLength).max(1e-9);
    let (mut steps, mut speed_ratio, mut jerk, mut lane_changes) = (0u32, 0.0, 0.0, 0u32);
    let mut min_ttc = f64::INFINITY;
    let mut last = first;
    let mut action = None;
    let outcome = loop {
        let t0 = Instant::now();
        if (steps as usize).is_multiple_of(decision_interval.max(1)) {
            action = Some(driver.decide(&obs, &last)?);
        }
        let Some(action) = action else {
            return Err(TrialError::NoDecision);
        };
        let step = sim.step(action, &mut obs)?;
        times.add(t0.elapsed());
        if let Some(r) = recorder.as_deref_mut() {
            r.record(sim);
        }
        let s = &step.signals;
        steps += 1;
        speed_ratio += s.get(Signal::EgoSpeed) / s.get(Signal::SpeedLimit).max(1e-9);
        jerk += s.get(Signal::EgoJerk).abs();
        min_ttc = min_ttc.min(s.get(Signal::MinTtc));
        if s.get(Signal::LaneChangeCmd) != 0.0 && last.get(Signal::LaneChangeCmd) == 0.0 {
            lane_changes += 1;
        }
        last = step.signals;
        if let Some(o) = step.outcome {
            break o;
        }
    };
    let n = f64::from(steps.max(1));
    Ok(TrialEpisode {
        task,
        seed,
        outcome,
        info: ClipInfo {
            branch: 0,
            task: task.to_string(),
            outcome: outcome_name(outcome).to_string(),
            steps,
            mean_speed_ratio: speed_ratio / n,
            min_ttc: if min_ttc.is_finite() { min_ttc } else { 10.0 },
            mean_abs_jerk: jerk / n,
            lane_changes,
            progress_ratio: (last.get(Signal::Progress) / route).clamp(0.0, 1.0),
        },
    })
}

/// SR / CR / TOR of `episodes` under the name `task` (off-road counts as a collision in
/// CR, as in the paper, and is also reported on its own).
pub fn metrics(task: &str, episodes: &[TrialEpisode]) -> TaskMetrics {
    let n = episodes.len().max(1) as f64;
    let count = |o: Outcome| episodes.iter().filter(|e| e.outcome == o).count() as f64;
    TaskMetrics {
        task: task.to_string(),
        episodes: episodes.len() as u32,
        success_rate: count(Outcome::Success) / n,
        collision_rate: (count(Outcome::Collision) + count(Outcome::OffRoad)) / n,
        timeout_rate: count(Outcome::Timeout) / n,
        off_road_rate: count(Outcome::OffRoad) / n,
        mean_return: 0.0,
    }
}

/// The target test: `episodes` greedy episodes spread in turn over `tasks`, episode `i`
/// from `seed_of(i)`; one row of metrics per task, in `tasks` order (a task that got no
/// episode has no row). With seeds that depend on the stage only, every policy tested
/// in a stage plays the very same episodes.
pub fn target_test(
    driver: &mut Driver<'_>,
    sim: &mut SimEnv,
    tasks: &[Task],
    episodes: u32,
    seed_of: impl Fn(u32) -> u64,
    decision_interval: usize,
    times: &mut DecisionTimes,
) -> Result<Vec<TaskMetrics>, TrialError> {
    if tasks.is_empty() {
        return Err(TrialError::NoTask);
    }
    let mut played: Vec<Vec<TrialEpisode>> = vec![Vec::new(); tasks.len()];
    for i in 0..episodes {
        let k = i as usize % tasks.len();
        let ep = play(
            driver,
            sim,
            tasks[k],
            seed_of(i),
            decision_interval,
            None,
            times,
        )?;
        played[k].push(ep);
    }
    Ok(tasks
        .iter()
        .zip(&played)
        .filter(|(_, eps)| !eps.is_empty())
        .map(|(t, eps)| metrics(&t.to_string(), eps))
        .collect())
}

/// Which `n` of `episodes` become clips: failures first (collisions, off-road, then
/// timeouts), then successes, each group in play order.
pub fn pick_clips(episodes: &[TrialEpisode], n: usize) -> Vec<usize> {
    let rank = |o: Outcome| match o {
        Outcome::Collision => 0,
        Outcome::OffRoad => 1,
        Outcome::Timeout => 2,
        Outcome::Success => 3,
    };
    let mut idx: Vec<usize> = (0..episodes.len()).collect();
    idx.sort_by_key(|&i| (rank(episodes[i].outcome), i));
    idx.truncate(n);
    idx
}

/// The evaluation table: one row per density, each averaged over that density's
/// tasks in turn.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalTable {
    /// The target evaluated.
    pub target: String,
    /// Rows: density name and its metrics.
    pub rows: Vec<TaskMetrics>,
    /// Executor time per control step over the whole evaluation.
    pub times: DecisionTimes,
}

impl EvalTable {
    /// The table as markdown, in the paper's shape (percentages).
    pub fn markdown(&self, title: &str) -> String {
        let mut s =
            format!("| {title} | SR % | CR % | TOR % | episodes |\n|---|---:|---:|---:|---:|\n");
        for r in &self.rows {
            s.push_str(&format!(
                "| {} | {:.1} | {:.1} | {:.1} | {} |\n",
                r.task,
                100.0 * r.success_rate,
                100.0 * r.collision_rate,
                100.0 * r.timeout_rate,
                r.episodes
            ));
        }
        s
    }
}

/// Seeds of evaluation episodes: disjoint from training seeds (which derive from the
/// run seed through other streams) and the same for every policy compared.
pub fn eval_seed(base: u64, density: usize, i: u32) -> u64 {
    0xE7A1_0000_0000_0000 ^ base.wrapping_mul(1_000_003) ^ ((density as u64) << 32) ^ u64::from(i)
}

/// Evaluates `driver` on `target`: `episodes` per density spread over its tasks, each
/// decision held for `decision_interval` simulation steps.
pub fn evaluate(
    driver: &mut Driver<'_>,
    sim: &mut SimEnv,
    target: &Target,
    episodes: u32,
    seed: u64,
    decision_interval: usize,
) -> Result<EvalTable, TrialError> {
    let mut rows = Vec::new();
    let mut times = DecisionTimes::default();
    for d in Density::ALL {
        let tasks = target.tasks_at(d);
        let mut played = Vec::new();
        for i in 0..episodes {
            let task = tasks[i as usize % tasks.len()];
            played.push(play(
                driver,
                sim,
                task,
                eval_seed(seed, d.index(), i),
                decision_interval,
                None,
                &mut times,
            )?);
        }
        rows.push(metrics(d.name(), &played));
    }
    Ok(EvalTable {
        target: target.name(),
        rows,
        times,
    })
}
