//! Trials of a policy without learning: the in-training test of each branch (paper
//! IV-D: M episodes on the hardest task of its curriculum, clips of N_S of them), the
//! target test that compares every branch of a stage on the same episodes of the
//! target's own tasks, and the final evaluation table (SR / CR / TOR per density, the
//! shape of the paper's tables).
//!
//! A trial episode is a pure function of (policy, task, seed): actions are greedy, so an
//! episode chosen for a clip is simply played again with a recorder attached. The clips
//! of a branch come from its target test — the same seeds for every branch of a stage —
//! failures first ([`pick_clips`]); every episode carries its behaviour summary
//! ([`crate::behaviour_summary`]).

use crate::behaviour_summary::BehaviourRecorder;
use crate::bridge::Simulation;
use crate::train_config::Target;
use ogr_agents::context::ClipInfo;
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_policy::{ActMode, Learner, PolicyError};
use ogr_sandbox::{EvalError, Frame, FrameBuilder, Registry, RewardProgram};
use ogr_sim::env::lane_keeping_driver;
use ogr_sim::render::ClipRecorder;
use ogr_sim::scenario::Density;
use ogr_sim::{Action, Outcome, Signal, Signals, SimError, Task};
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

/// A clip being recorded: the recorder (which knows its stride), and how many key
/// frames will be taken of it (the behaviour summary describes those instants).
pub struct Capture<'a> {
    /// The recorder.
    pub recorder: &'a mut ClipRecorder,
    /// Key frames sent to the agents.
    pub key_frames: usize,
}

/// A reward program that sums the return of trial episodes (a branch's own reward, so
/// that its in-training test reports a mean return): evaluated on every simulation
/// step, as in training, without any effect on the driver's actions.
pub struct TrialReward {
    builder: FrameBuilder,
    frame: Frame,
    program: RewardProgram,
    ret: f64,
    failed: bool,
}

impl TrialReward {
    /// `program`, compiled against `registry`, scoring trial episodes.
    pub fn new(registry: &Registry, program: RewardProgram) -> Result<TrialReward, EvalError> {
        Ok(TrialReward {
            builder: FrameBuilder::new(registry)?,
            frame: Frame::defaults(registry),
            program,
            ret: 0.0,
            failed: false,
        })
    }

    fn observe(&mut self, signals: &Signals) {
        if self.failed {
            return;
        }
        match self
            .builder
            .fill(&signals.0, &mut self.frame)
            .and_then(|()| self.program.evaluate(&self.frame))
        {
            Ok(r) => self.ret += r,
            Err(_) => self.failed = true,
        }
    }

    /// The return summed since the last call, `None` when the reward failed on a step
    /// of it (the episode itself is played out all the same).
    fn take(&mut self) -> Option<f64> {
        let r = (!self.failed).then_some(self.ret);
        (self.ret, self.failed) = (0.0, false);
        r
    }

    /// Plays one episode as [`play`] does and its return under this reward.
    pub fn play(
        &mut self,
        driver: &mut Driver<'_>,
        sim: &mut Simulation,
        task: Task,
        seed: u64,
        decision_interval: usize,
        times: &mut DecisionTimes,
    ) -> Result<(TrialEpisode, Option<f64>), TrialError> {
        self.take();
        let ep = play_with(
            driver,
            sim,
            task,
            seed,
            decision_interval,
            None,
            Some(self),
            times,
        )?;
        Ok((ep, self.take()))
    }
}

/// The mean of the returns that were scored (0 when none was).
pub fn mean_return(returns: &[Option<f64>]) -> f64 {
    let scored: Vec<f64> = returns.iter().flatten().copied().collect();
    if scored.is_empty() {
        0.0
    } else {
        scored.iter().sum::<f64>() / scored.len() as f64
    }
}

/// Plays one episode of `task` from `seed`, the driver deciding every
/// `decision_interval` simulation steps; renders into `capture` when given.
pub fn play(
    driver: &mut Driver<'_>,
    sim: &mut Simulation,
    task: Task,
    seed: u64,
    decision_interval: usize,
    capture: Option<Capture<'_>>,
    times: &mut DecisionTimes,
) -> Result<TrialEpisode, TrialError> {
    play_with(
        driver,
        sim,
        task,
        seed,
        decision_interval,
        capture,
        None,
        times,
    )
}

#[allow(clippy::too_many_arguments)]
fn play_with(
    driver: &mut Driver<'_>,
    sim: &mut Simulation,
    task: Task,
    seed: u64,
    decision_interval: usize,
    mut capture: Option<Capture<'_>>,
    mut reward: Option<&mut TrialReward>,
    times: &mut DecisionTimes,
) -> Result<TrialEpisode, TrialError> {
    let mut obs = vec![0.0f32; sim.observation_len()];
    let first = sim.reset(seed, task, &mut obs)?;
    if let Some(c) = capture.as_mut() {
        c.recorder.record(sim);
    }
    let mut behaviour = BehaviourRecorder::new(&first);
    let route = first.get(Signal::RouteLength).max(1e-9);
    let (mut steps, mut speed_ratio, mut jerk) = (0u32, 0.0, 0.0);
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
        if let Some(c) = capture.as_mut() {
            c.recorder.record(sim);
        }
        let s = &step.signals;
        if let Some(r) = reward.as_deref_mut() {
            r.observe(s);
        }
        steps += 1;
        speed_ratio += s.get(Signal::EgoSpeed) / s.get(Signal::SpeedLimit).max(1e-9);
        jerk += s.get(Signal::EgoJerk).abs();
        min_ttc = min_ttc.min(s.get(Signal::MinTtc));
        behaviour.observe(s);
        last = step.signals;
        if let Some(o) = step.outcome {
            break o;
        }
    };
    let n = f64::from(steps.max(1));
    // The clip ends on the step that ended the episode, whatever the stride.
    let key_frames = capture.as_mut().map_or(Vec::new(), |c| {
        c.recorder.finish(sim);
        c.recorder.key_frame_steps(c.key_frames)
    });
    let behaviour = behaviour.finish(outcome, &key_frames);
    Ok(TrialEpisode {
        task,
        seed,
        outcome,
        info: ClipInfo {
            branch: 0,
            task,
            outcome,
            steps,
            mean_speed_ratio: speed_ratio / n,
            min_ttc: if min_ttc.is_finite() { min_ttc } else { 10.0 },
            mean_abs_jerk: jerk / n,
            lane_changes: behaviour.lane_changes.len() as u32,
            progress_ratio: (last.get(Signal::Progress) / route).clamp(0.0, 1.0),
            behaviour,
        },
    })
}

pub use ogr_agents::branch_choice::{episode_merit, PairedMerit, PAIRED_Z};

/// The merit difference of `a` against `b` on the episodes both played (paired by task
/// and seed; see [`PairedMerit`]).
pub fn paired_merit(a: &[TrialEpisode], b: &[TrialEpisode]) -> PairedMerit {
    PairedMerit::of_pairs(a.iter().filter_map(|x| {
        let y = b.iter().find(|y| y.task == x.task && y.seed == x.seed)?;
        Some((x.outcome, y.outcome))
    }))
}

/// The outcomes of `episodes` as one letter each, in order (see
/// [`ogr_agents::context::BranchReport::target_outcomes`]).
pub fn outcome_letters(episodes: &[TrialEpisode]) -> String {
    episodes.iter().map(|e| e.outcome.letter()).collect()
}

/// SR / CR / TOR of `episodes` under the name `task` (off-road counts as a collision in
/// CR, as in the paper, and is also reported on its own).
pub fn metrics(task: Scope, episodes: &[TrialEpisode]) -> TaskMetrics {
    let n = episodes.len().max(1) as f64;
    let count = |o: Outcome| episodes.iter().filter(|e| e.outcome == o).count() as f64;
    TaskMetrics {
        task,
        episodes: episodes.len() as u32,
        success_rate: count(Outcome::Success) / n,
        collision_rate: (count(Outcome::Collision) + count(Outcome::OffRoad)) / n,
        timeout_rate: count(Outcome::Timeout) / n,
        off_road_rate: count(Outcome::OffRoad) / n,
        mean_return: 0.0,
    }
}

/// A played target test.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TargetTest {
    /// One row of metrics per task, in the tasks' order.
    pub rows: Vec<TaskMetrics>,
    /// Every episode, in play order.
    pub episodes: Vec<TrialEpisode>,
}

/// The target test: `episodes` greedy episodes spread in turn over `tasks`, episode `i`
/// from `seed_of(i)`; one row of metrics per task, in `tasks` order (a task that got no
/// episode has no row), and the episodes. With seeds that depend on the stage only,
/// every policy tested in a stage plays the very same episodes.
pub fn target_test(
    driver: &mut Driver<'_>,
    sim: &mut Simulation,
    tasks: &[Task],
    episodes: u32,
    seed_of: impl Fn(u32) -> u64,
    decision_interval: usize,
    times: &mut DecisionTimes,
) -> Result<TargetTest, TrialError> {
    if tasks.is_empty() {
        return Err(TrialError::NoTask);
    }
    let mut played: Vec<Vec<TrialEpisode>> = vec![Vec::new(); tasks.len()];
    let mut all = Vec::new();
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
        played[k].push(ep.clone());
        all.push(ep);
    }
    Ok(TargetTest {
        rows: tasks
            .iter()
            .zip(&played)
            .filter(|(_, eps)| !eps.is_empty())
            .map(|(t, eps)| metrics(Scope::Task(*t), eps))
            .collect(),
        episodes: all,
    })
}

/// Which `n` of `episodes` become clips, failures first, so that the clips show how the
/// branch fails (its success rate is already in the numbers): one success is kept when
/// the branch has any and `n` ≥ 2 (how it drives when it gets through); the other clips
/// go to its failures — each kind that occurred (collision, off-road, timeout, in that
/// order) one clip while they last, the rest in proportion to the kinds' counts
/// (highest count per clip already taken first) — and successes fill what the failures
/// cannot. Within an outcome the clips are spread evenly over its episodes in play
/// order; the clips come failures first, then successes.
pub fn pick_clips(episodes: &[TrialEpisode], n: usize) -> Vec<usize> {
    let order = [
        Outcome::Collision,
        Outcome::OffRoad,
        Outcome::Timeout,
        Outcome::Success,
    ];
    let groups: Vec<Vec<usize>> = order
        .iter()
        .map(|o| {
            (0..episodes.len())
                .filter(|&i| episodes[i].outcome == *o)
                .collect()
        })
        .collect();
    let n = n.min(episodes.len());
    let failures: usize = groups[..3].iter().map(Vec::len).sum();
    let successes = groups[3].len();
    let kept_success = usize::from(successes > 0 && n >= 2);
    let mut budget = (n - kept_success).min(failures);
    let mut take = [0usize; 4];
    // One clip of each failure kind, then by count per clip taken.
    for k in 0..3 {
        if budget > 0 && !groups[k].is_empty() {
            take[k] = 1;
            budget -= 1;
        }
    }
    while budget > 0 {
        let Some(k) = (0..3)
            .filter(|&k| take[k] < groups[k].len())
            .max_by(|&a, &b| {
                let share = |k: usize| groups[k].len() as f64 / (take[k] + 1) as f64;
                share(a).total_cmp(&share(b)).then(b.cmp(&a))
            })
        else {
            break;
        };
        take[k] += 1;
        budget -= 1;
    }
    take[3] = n - take[..3].iter().sum::<usize>();
    groups
        .iter()
        .zip(&take)
        .flat_map(|(g, &k)| (0..k).map(move |j| g[j * g.len() / k]))
        .collect()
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
    sim: &mut Simulation,
    target: &Target,
    episodes: u32,
    seed: u64,
    decision_interval: usize,
) -> Result<EvalTable, TrialError> {
    let mut rows = Vec::new();
    let mut times = DecisionTimes::default();
    for d in Density::ALL {
        let tasks = target.tasks_at(d);
        if tasks.is_empty() {
            // A scenario file's target may leave a density out.
            continue;
        }
        let deal = Deal {
            tasks: &tasks,
            episodes,
            seed,
            density: d,
        };
        let played = deal.play(driver, sim, decision_interval, &mut times)?;
        rows.push(metrics(Scope::Density(d), &played));
    }
    Ok(EvalTable {
        target: target.name(),
        rows,
        times,
    })
}

/// Evaluates `driver` on one task of `target` (`ogr eval --task`): `episodes` episodes
/// from the seeds of its density's row in [`evaluate`], one row named for the task.
pub fn evaluate_task(
    driver: &mut Driver<'_>,
    sim: &mut Simulation,
    target: &Target,
    task: Task,
    episodes: u32,
    seed: u64,
    decision_interval: usize,
) -> Result<EvalTable, TrialError> {
    let mut times = DecisionTimes::default();
    let deal = Deal {
        tasks: &[task],
        episodes,
        seed,
        density: task.density,
    };
    let played = deal.play(driver, sim, decision_interval, &mut times)?;
    Ok(EvalTable {
        target: target.name(),
        rows: vec![metrics(Scope::Task(task), &played)],
        times,
    })
}

/// Evaluation episodes of one row: `episodes` dealt over `tasks` in turn, from the
/// seeds of `density`.
struct Deal<'t> {
    tasks: &'t [Task],
    episodes: u32,
    seed: u64,
    density: Density,
}

impl Deal<'_> {
    fn play(
        &self,
        driver: &mut Driver<'_>,
        sim: &mut Simulation,
        decision_interval: usize,
        times: &mut DecisionTimes,
    ) -> Result<Vec<TrialEpisode>, TrialError> {
        (0..self.episodes)
            .map(|i| {
                play(
                    driver,
                    sim,
                    self.tasks[i as usize % self.tasks.len()],
                    eval_seed(self.seed, self.density.index(), i),
                    decision_interval,
                    None,
                    times,
                )
            })
            .collect()
    }
}
